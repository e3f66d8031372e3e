//! Volumes split into bricks, for volumes larger than one 3D image or than a
//! memory budget: a k-d partition of the volume's cells, each brick with the
//! ghost voxels its samples read, and the order in which rays meet them.
//!
//! - **Ownership.** A voxel segment belongs to the brick that holds the cell
//!   of its unit sample (`cell_of` in shaders/raycast.comp: the clamped
//!   position, truncated, at most `dims - 2`). Bricks are boxes of whole
//!   cells, half-open per axis, so a unit sample on a face between two
//!   bricks lies in the cell that starts there and belongs to the brick
//!   above the face. Every ray keeps the whole volume's box entry and
//!   segments, and each brick composites all N samples of the segments it
//!   owns: every correction sees the samples it sees without bricks.
//! - **Ghosts.** A segment's samples lie less than one voxel from its unit
//!   sample on every axis (a segment is one unit step d0, the smallest
//!   spacing), so they read the cells next to the unit sample's: a brick
//!   holds one more voxel on every side of its cells (two for
//!   pre-integration at N = 1) and lighting's central differences one more
//!   (`Partition::ghost`), clamped to the volume.
//! - **Order.** Along a ray the cells of the unit samples are monotone in k
//!   on every axis (each step of `sample_position` rounds monotonically), so
//!   the segments a brick owns are one run of k, and the k-d tree orders the
//!   runs: at a split, rays cross from the side the ray starts on to the
//!   other. Orthographic rays start on the side the view direction leaves;
//!   perspective rays all start at the eye, so the side of the eye's cell
//!   decides for every pixel at once.
//! - **Regions.** For K processes the tree's first splits cut the cells into
//!   K regions (`Partition::in_regions`), each then split into bricks: a
//!   region's bricks are one subtree, so they come one after another in
//!   every visibility order, and a process holding a region renders one
//!   run of the order and composites one layer of the image.

use crate::camera::Projection;
use crate::params::RaycastParams;
use crate::skip::Reach;
use crate::{Error, Result};

/// The fewest cells a brick keeps along an axis that is split: smaller
/// bricks would hold more ghost voxels than their own.
pub const MIN_BRICK_CELLS: u32 = 8;

/// The most bricks a partition makes: past it a budget is too small for
/// the volume to be worth the passes (each pass costs a submission and a
/// read of every pixel it covers).
pub const MAX_BRICKS: usize = 4096;

/// One brick: the cells whose segments it owns, and the voxels it holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Brick {
    /// Its cells per axis: `cells[0][a]..cells[1][a]`.
    pub cells: [[u32; 3]; 2],
    /// The first voxel it holds: its first cell's, less the ghosts.
    pub origin: [u32; 3],
    /// The voxels it holds per axis: its cells' voxels and the ghosts.
    pub size: [u32; 3],
}

impl Brick {
    /// The voxels it holds.
    pub fn voxels(&self) -> u64 {
        self.size.iter().map(|&s| s as u64).product()
    }

    /// Writes its ownership and its voxels' place into a frame's `params`.
    pub fn describe(&self, params: &mut RaycastParams) {
        params.volume_origin = self.origin.map(|o| o as i32);
        params.volume_size = self.size.map(|s| s as i32);
        params.owned_lo = self.cells[0].map(|c| c as i32);
        params.owned_hi = self.cells[1].map(|c| c as i32);
    }
}

/// A node of the k-d tree: a brick, or a split of the cells at `plane`
/// along `axis` into those below and those at or above it.
#[derive(Debug, Clone)]
enum Node {
    Brick(usize),
    Split {
        axis: usize,
        plane: u32,
        below: Box<Node>,
        above: Box<Node>,
    },
}

/// What limits a brick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BrickLimits {
    /// The most voxels along any axis (the device's maxImageDimension3D).
    pub max_side: u32,
    /// The most bytes a brick's voxels and skipping structures may take.
    pub max_bytes: u64,
}

/// The memory a brick of `size` voxels takes, as a renderer counts it.
pub type BrickBytes<'a> = &'a dyn Fn([u32; 3]) -> Result<u64>;

/// A volume's cells split into bricks.
#[derive(Debug, Clone)]
pub struct Partition {
    dims: [u32; 3],
    ghost: u32,
    bricks: Vec<Brick>,
    /// The region of each brick.
    regions: Vec<usize>,
    root: Node,
}

impl Partition {
    /// The ghost voxels a brick needs on every side: 1 for a segment's
    /// samples, or as many as the cells the skipping's `reach` vouches for
    /// (2 for pre-integration's intervals at N = 1, which reach back a whole
    /// voxel, and rounding may put them two cells back), and 1 more for the
    /// gradient's central differences (`Settings::needs_gradient`: lighting,
    /// gradient opacity).
    pub fn ghost(gradient: bool, reach: Reach) -> u32 {
        reach.cells().max(1) as u32 + gradient as u32
    }

    /// Splits the cells of a `dims` volume by a k-d partition, the longest
    /// axis (in cells) in halves first, until every brick with its `ghost`
    /// voxels fits `limits`, its memory as `bytes` counts it. An error where
    /// a brick of MIN_BRICK_CELLS a side (or the volume's own) still does not,
    /// or where it would take more than MAX_BRICKS bricks.
    pub fn new(dims: [u32; 3], ghost: u32, limits: BrickLimits, bytes: BrickBytes) -> Result<Self> {
        Self::in_regions(dims, ghost, limits, bytes, 1)
    }

    /// `new`, the cells first cut into `regions` regions (one a process):
    /// the longest axis at the plane that leaves half the regions (rounded
    /// down) on the side below, in proportion to their count, then each side
    /// in turn; each region is then split as `new` splits. Regions are
    /// numbered in the tree's order, those below a plane first. An error
    /// where a region would be thinner than MIN_BRICK_CELLS.
    pub fn in_regions(
        dims: [u32; 3],
        ghost: u32,
        limits: BrickLimits,
        bytes: BrickBytes,
        regions: usize,
    ) -> Result<Self> {
        if regions == 0 {
            return Err(Error::input("a partition into no regions"));
        }
        if dims.iter().any(|&d| d < 2) {
            return Err(Error::input(format!(
                "volume size {}x{}x{}: every axis needs at least 2 voxels",
                dims[0], dims[1], dims[2]
            )));
        }
        let mut partition = Partition {
            dims,
            ghost,
            bricks: Vec::new(),
            regions: Vec::new(),
            root: Node::Brick(0),
        };
        let all = [[0; 3], dims.map(|d| d - 1)];
        partition.root = partition.cut(all, 0..regions, limits, bytes)?;
        Ok(partition)
    }

    /// The subtree of `cells`, cut into the regions `regions` first.
    fn cut(
        &mut self,
        cells: [[u32; 3]; 2],
        regions: std::ops::Range<usize>,
        limits: BrickLimits,
        bytes: BrickBytes,
    ) -> Result<Node> {
        if regions.len() == 1 {
            let first = self.bricks.len();
            let node = self.split(cells, limits, bytes)?;
            self.regions.resize(self.bricks.len(), regions.start);
            debug_assert!(self.regions[first..].iter().all(|&r| r == regions.start));
            return Ok(node);
        }
        let extent: [u32; 3] = std::array::from_fn(|a| cells[1][a] - cells[0][a]);
        let axis = longest(extent);
        let below = regions.len() / 2;
        let plane =
            cells[0][axis] + (extent[axis] as u64 * below as u64 / regions.len() as u64) as u32;
        let thinnest = (plane - cells[0][axis]).min(cells[1][axis] - plane);
        if thinnest < MIN_BRICK_CELLS {
            return Err(Error::input(format!(
                "{} processes, but the volume's {}x{}x{} voxels cut into that many regions leave one thinner than {MIN_BRICK_CELLS} cells: run fewer",
                regions.end, self.dims[0], self.dims[1], self.dims[2]
            )));
        }
        let (mut lower, mut upper) = (cells, cells);
        lower[1][axis] = plane;
        upper[0][axis] = plane;
        let middle = regions.start + below;
        Ok(Node::Split {
            axis,
            plane,
            below: Box::new(self.cut(lower, regions.start..middle, limits, bytes)?),
            above: Box::new(self.cut(upper, middle..regions.end, limits, bytes)?),
        })
    }

    /// The brick of `cells` with its ghosts, clamped to the volume.
    fn brick(&self, cells: [[u32; 3]; 2]) -> Brick {
        let origin: [u32; 3] = std::array::from_fn(|a| cells[0][a].saturating_sub(self.ghost));
        // Its last cell's upper voxel is cells[1] (one past the last cell).
        let size = std::array::from_fn(|a| {
            (cells[1][a] + self.ghost).min(self.dims[a] - 1) - origin[a] + 1
        });
        Brick {
            cells,
            origin,
            size,
        }
    }

    fn split(
        &mut self,
        cells: [[u32; 3]; 2],
        limits: BrickLimits,
        bytes: BrickBytes,
    ) -> Result<Node> {
        let brick = self.brick(cells);
        // Sides first: a device is asked only about images it can make.
        let sides_fit = brick.size.iter().all(|&s| s <= limits.max_side);
        let brick_bytes = match sides_fit {
            true => bytes(brick.size)?,
            false => u64::MAX,
        };
        let fits = sides_fit && brick_bytes <= limits.max_bytes;
        if fits {
            if self.bricks.len() == MAX_BRICKS {
                return Err(Error::input(format!(
                    "the volume would take more than {MAX_BRICKS} bricks of at most {} bytes: raise --memory-budget",
                    limits.max_bytes
                )));
            }
            self.bricks.push(brick);
            return Ok(Node::Brick(self.bricks.len() - 1));
        }
        let extent: [u32; 3] = std::array::from_fn(|a| cells[1][a] - cells[0][a]);
        let axis = longest(extent);
        if extent[axis] < 2 * MIN_BRICK_CELLS {
            return Err(Error::input(format!(
                "a brick of {}x{}x{} voxels (its cells and {} ghost voxels a side) takes {} bytes, past the limit of {} bytes (and {} voxels a side): raise --memory-budget",
                brick.size[0],
                brick.size[1],
                brick.size[2],
                self.ghost,
                brick_bytes,
                limits.max_bytes,
                limits.max_side
            )));
        }
        let plane = cells[0][axis] + extent[axis] / 2;
        let (mut lower, mut upper) = (cells, cells);
        lower[1][axis] = plane;
        upper[0][axis] = plane;
        Ok(Node::Split {
            axis,
            plane,
            below: Box::new(self.split(lower, limits, bytes)?),
            above: Box::new(self.split(upper, limits, bytes)?),
        })
    }

    /// The bricks, in the order the partition made them.
    pub fn bricks(&self) -> &[Brick] {
        &self.bricks
    }

    /// The region of brick `index` (`in_regions`; 0 for `new`'s).
    pub fn region_of(&self, index: usize) -> usize {
        self.regions[index]
    }

    /// The regions in the order every ray meets them, front to back, given
    /// the bricks' `visibility_order`.
    pub fn region_order(&self, brick_order: &[usize]) -> Vec<usize> {
        let mut order: Vec<usize> = brick_order.iter().map(|&b| self.regions[b]).collect();
        order.dedup();
        order
    }

    /// The volume's size in voxels.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// The ghost voxels each brick holds on every side (within the volume).
    pub fn ghost_voxels(&self) -> u32 {
        self.ghost
    }

    /// The bricks (indices into `bricks`) in the order every ray of a frame
    /// of `params` meets them, front to back (see the module's head).
    pub fn visibility_order(&self, params: &RaycastParams, projection: Projection) -> Vec<usize> {
        let below_first = |axis: usize, plane: u32| match projection {
            Projection::Orthographic => params.forward[axis] >= 0.0,
            Projection::Perspective => eye_cell(params)[axis] < plane as i32,
        };
        let mut order = Vec::with_capacity(self.bricks.len());
        let mut stack = vec![&self.root];
        while let Some(node) = stack.pop() {
            match node {
                Node::Brick(i) => order.push(*i),
                Node::Split {
                    axis,
                    plane,
                    below,
                    above,
                } => {
                    // The stack pops the near side first.
                    match below_first(*axis, *plane) {
                        true => stack.extend([above.as_ref(), below.as_ref()]),
                        false => stack.extend([below.as_ref(), above.as_ref()]),
                    }
                }
            }
        }
        order
    }
}

/// The longest axis of `extent` (the first of equals).
fn longest(extent: [u32; 3]) -> usize {
    (0..3).fold(0, |best, a| if extent[a] > extent[best] { a } else { best })
}

/// The cell of the eye, as the shader's `cell_of` computes a sample's (f32,
/// the same operations): every perspective ray starts there, and its unit
/// samples' cells move away from it monotonically.
fn eye_cell(params: &RaycastParams) -> [i32; 3] {
    std::array::from_fn(|a| {
        let v = (params.eye[a] - params.box_min[a]) * params.inv_spacing[a];
        let c = v.max(0.0).min((params.dims[a] - 1) as f32);
        (c as i32).min(params.dims[a] - 2)
    })
}

/// Parses a memory size: bytes, or a number with KiB, MiB, GiB (or kB, MB,
/// GB) as `parse-size` reads them.
pub fn parse_budget(text: &str) -> Result<u64> {
    parse_size::parse_size(text).map_err(|e| {
        Error::input(format!(
            "memory budget '{text}' is not a size ({e}): give bytes, or a number with KiB, MiB or GiB"
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(max_side: u32, max_bytes: u64) -> BrickLimits {
        BrickLimits {
            max_side,
            max_bytes,
        }
    }

    /// A byte a voxel (uint8 voxels, no more).
    fn uint8(size: [u32; 3]) -> Result<u64> {
        Ok(size.iter().map(|&s| s as u64).product())
    }

    /// The bricks' cells tile the volume's cells exactly once, and each
    /// brick holds its cells' voxels with the ghosts (clamped to the volume).
    #[test]
    fn bricks_tile_the_cells_and_hold_their_ghosts() {
        let dims = [67, 40, 33];
        for ghost in [1, 2] {
            let p = Partition::new(dims, ghost, limits(4096, 20_000), &uint8).unwrap();
            assert!(p.bricks().len() >= 8, "{} bricks", p.bricks().len());
            let mut owner = vec![0u32; 66 * 39 * 32];
            for b in p.bricks() {
                assert!(b.voxels() <= 20_000);
                for z in b.cells[0][2]..b.cells[1][2] {
                    for y in b.cells[0][1]..b.cells[1][1] {
                        for x in b.cells[0][0]..b.cells[1][0] {
                            owner[((z * 39 + y) * 66 + x) as usize] += 1;
                        }
                    }
                }
                for (a, &d) in dims.iter().enumerate() {
                    let lo = b.cells[0][a].saturating_sub(ghost);
                    let hi = (b.cells[1][a] + ghost).min(d - 1);
                    assert_eq!((b.origin[a], b.origin[a] + b.size[a] - 1), (lo, hi));
                }
            }
            assert!(owner.iter().all(|&o| o == 1));
        }
    }

    /// The device's longest side splits a long volume, and a budget below
    /// the smallest brick is refused with the sizes.
    #[test]
    fn sides_split_and_small_budgets_are_refused() {
        let p = Partition::new([4200, 16, 16], 1, limits(4096, u64::MAX), &uint8).unwrap();
        assert_eq!(p.bricks().len(), 2);
        assert!(p.bricks().iter().all(|b| b.size[0] <= 4096));
        let e = Partition::new([64, 64, 64], 1, limits(4096, 1000), &uint8).unwrap_err();
        assert!(e.to_string().contains("raise --memory-budget"), "{e}");
    }

    /// A budget that would cut a volume into more than MAX_BRICKS bricks is
    /// refused rather than rendered in thousands of passes.
    #[test]
    fn too_many_bricks_are_refused() {
        let e = Partition::new([2049, 2049, 2], 1, limits(4096, 700), &uint8).unwrap_err();
        assert!(e.to_string().contains("more than 4096 bricks"), "{e}");
    }

    /// Regions tile the cells with whole bricks: a region's bricks come one
    /// after another in every visibility order, and too many regions for
    /// the cells are refused.
    #[test]
    fn regions_are_runs_of_every_visibility_order() {
        let dims = [67, 40, 33];
        for regions in [1, 2, 3, 4, 5] {
            let p = Partition::in_regions(dims, 1, limits(4096, 9_000), &uint8, regions).unwrap();
            let mut params: RaycastParams = bytemuck::Zeroable::zeroed();
            params.dims = dims.map(|d| d as i32);
            params.inv_spacing = [1.0; 3];
            for forward in [[1.0, -1.0, 0.5], [-1.0, 1.0, -0.5], [0.3, 0.2, -1.0]] {
                params.forward = forward;
                let order = p.visibility_order(&params, Projection::Orthographic);
                let runs = p.region_order(&order);
                let mut sorted = runs.clone();
                sorted.sort();
                assert_eq!(sorted, (0..regions).collect::<Vec<_>>(), "{runs:?}");
            }
        }
        let e = Partition::in_regions([20, 20, 20], 1, limits(4096, u64::MAX), &uint8, 3);
        assert!(e.unwrap_err().to_string().contains("run fewer"));
    }

    #[test]
    fn budgets_parse_with_binary_units() {
        assert_eq!(parse_budget("256MiB").unwrap(), 256 << 20);
        assert_eq!(parse_budget("1 GiB").unwrap(), 1 << 30);
        assert_eq!(parse_budget("4096").unwrap(), 4096);
        assert!(parse_budget("lots").is_err());
    }
}
