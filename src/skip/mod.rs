//! Empty-space skipping and screen-space culling, built once per scene for
//! both renderers:
//!
//! - `bricks`: per-brick value ranges over the volume (once per volume) and,
//!   under a transfer function, the empty-space grid the ray caster leaps
//!   over whole empty bricks with;
//! - `clear_cells`: one bit per cell, set where a segment whose unit sample
//!   lies in it composites nothing (single segments inside occupied bricks);
//! - `screen_rect`: the rectangle of pixels whose rays can reach an occupied
//!   brick (the GPU clears the others instead of ray casting them).
//!
//! The image is bit for bit the one without skipping: only the sample counts
//! change.

pub mod bricks;
pub mod clear_cells;
pub mod screen_rect;

use bricks::OpaqueEntries;
pub use bricks::{BrickRanges, EmptySpace, BRICK_SIZE};
pub use clear_cells::{ClearCells, Reach};
pub use screen_rect::PixelRect;

use crate::adaptive::{self, Adaptive};
use crate::params::RaycastParams;
use crate::scene::Scene;
use crate::volume::{slabs, Slab, Volume, VolumeSource};
use crate::Result;

/// How far a leap past an empty brick stays inside it, in voxels: a bound on
/// the rounding of sample positions (about 1e-3 voxels at 8192 voxels).
pub const LEAP_MARGIN: f32 = 0.0625;

/// What skipping keeps of a volume for a correction: its bricks' value
/// ranges and the reach of its clear cells. Built once per volume; `build`
/// makes the structures for each transfer function.
#[derive(Debug, Clone)]
pub struct Skipping {
    ranges: BrickRanges,
    /// `clear_cells::slice_ranges` of the volume.
    slice_ranges: Vec<[f32; 2]>,
    reach: Reach,
}

/// The structures the ray caster skips with under one transfer function.
#[derive(Debug, Clone)]
pub struct SkipMaps {
    /// The empty-space grid (binding 5).
    pub empty_space: EmptySpace,
    /// The clear-cell bits (binding 6).
    pub clear_cells: ClearCells,
}

impl Skipping {
    /// The brick ranges (bricks of `brick_size` cells per axis) and the reach
    /// that `scene`'s volume and sampling need.
    pub fn new(scene: &Scene, brick_size: u32) -> Result<Self> {
        Self::of(&scene.volume, Reach::of(&scene.sampling), brick_size)
    }

    /// `new` for `volume` (a brick's) and `reach`.
    pub fn of(volume: &Volume, reach: Reach, brick_size: u32) -> Result<Self> {
        Ok(Skipping {
            ranges: BrickRanges::for_reach(volume, brick_size, reach)?,
            slice_ranges: clear_cells::slice_ranges(volume),
            reach,
        })
    }

    /// What the structures `build` makes of a transfer-function `table`
    /// depend on: the same value for two tables, the same structures.
    pub(crate) fn depends_on(&self, table: &[[f32; 4]], params: &RaycastParams) -> OpaqueEntries {
        OpaqueEntries::new(table, params)
    }

    /// The bytes of the grid the ray caster binds (binding 5) of `maps`:
    /// the empty-space grid's distances, or with adaptive sampling for a
    /// target under the plain (uncorrected) table, each brick's distance
    /// and level (`crate::adaptive::encode`).
    pub fn bound_grid(
        &self,
        maps: &SkipMaps,
        adaptive: Option<(Adaptive, &[[f32; 4]])>,
        params: &RaycastParams,
    ) -> Vec<u8> {
        let distances = maps.empty_space.distances();
        match adaptive {
            None => distances.to_vec(),
            Some((target, plain)) => {
                let levels = adaptive::levels(&self.ranges, plain, params, target);
                adaptive::encode(distances, &levels)
            }
        }
    }

    /// `of` and `build` in one pass over a volume that `source` reads a slab
    /// of voxel slices at a time (`volume::slabs`), each of about
    /// `slab_bytes` (`STREAM_SLAB_BYTES` unless measuring), so that the
    /// volume is never all in host memory. `each` is handed every slab
    /// beside its share of the structures (the upload takes the slices the
    /// slab owns).
    pub fn streamed(
        source: &dyn VolumeSource,
        reach: Reach,
        brick_size: u32,
        table: &[[f32; 4]],
        params: &mut RaycastParams,
        slab_bytes: u64,
        mut each: impl FnMut(&Slab) -> Result<()> + Send,
    ) -> Result<(Self, SkipMaps)> {
        let dims = source.grid().dims;
        let margin = reach.cells();
        let mut ranges = BrickRanges::unfilled(dims, brick_size)?;
        let mut slice_ranges = Vec::with_capacity(dims[2] as usize);
        let mut clear_cells = ClearCells::unfilled(dims);
        // Slabs of whole bricks and whole tasks of the clear-cell pass.
        let align = (brick_size as usize).max(clear_cells::SLAB_CELLS);
        slabs(source, align, margin, slab_bytes, |slab| {
            let build = || {
                let voxels = slab.volume.voxels();
                let bricks = slab.cells.start / brick_size as usize
                    ..slab.cells.end.div_ceil(brick_size as usize);
                ranges.fill(voxels, dims, slab.first, bricks, margin);
                let held_ranges = clear_cells::slice_ranges(&slab.volume);
                let held = held_slices(slab, &held_ranges);
                clear_cells.fill(&held, slab.cells.clone(), table, params, reach);
                slice_ranges.extend_from_slice(&held_ranges[slab.owned_here()]);
            };
            let ((), uploaded) = rayon::join(build, || each(slab));
            uploaded
        })?;
        let skipping = Skipping {
            ranges,
            slice_ranges,
            reach,
        };
        let maps = skipping.maps(clear_cells, table, params);
        Ok((skipping, maps))
    }

    /// `build` for the volume `source` reads (the one `new`, `of` or
    /// `streamed` saw): from the volume itself where it is in memory, else
    /// in one more pass a slab (of about `slab_bytes`) at a time.
    pub fn build_from(
        &self,
        source: &dyn VolumeSource,
        table: &[[f32; 4]],
        params: &mut RaycastParams,
        slab_bytes: u64,
    ) -> Result<SkipMaps> {
        if let Some(volume) = source.as_volume() {
            return Ok(self.build(volume, table, params));
        }
        let mut clear_cells = ClearCells::unfilled(source.grid().dims);
        let align = (self.ranges.brick_size() as usize).max(clear_cells::SLAB_CELLS);
        slabs(source, align, self.reach.cells(), slab_bytes, |slab| {
            let held_ranges = clear_cells::slice_ranges(&slab.volume);
            let held = held_slices(slab, &held_ranges);
            clear_cells.fill(&held, slab.cells.clone(), table, params, self.reach);
            Ok(())
        })?;
        Ok(self.maps(clear_cells, table, params))
    }

    /// The structures with `clear_cells`: the empty-space grid from the
    /// brick ranges under `table`; writes the grid's shape into `params`.
    fn maps(
        &self,
        clear_cells: ClearCells,
        table: &[[f32; 4]],
        params: &mut RaycastParams,
    ) -> SkipMaps {
        let empty_space = self.ranges.empty_space(table, params);
        self.ranges.describe(params);
        SkipMaps {
            empty_space,
            clear_cells,
        }
    }

    /// Writes the brick grid's shape into `params` (as `build` does).
    pub(crate) fn describe(&self, params: &mut RaycastParams) {
        self.ranges.describe(params);
    }

    /// The empty-space grid and the clear-cell bits of `volume` (the one
    /// `new` saw) under a transfer-function `table`; writes the grid's shape
    /// into `params`.
    pub fn build(
        &self,
        volume: &Volume,
        table: &[[f32; 4]],
        params: &mut RaycastParams,
    ) -> SkipMaps {
        let slices = &self.slice_ranges;
        let clear_cells = ClearCells::with_slice_ranges(volume, slices, table, params, self.reach);
        self.maps(clear_cells, table, params)
    }
}

/// Voxel bytes a slab of a streamed pass owns, about: large enough that a
/// read of the source is long next to its overhead, small next to volumes
/// that need streaming. 16 MiB prepared a 512^3 float volume in about the
/// time 32 MiB and 8 MiB took, with a smaller peak.
pub const STREAM_SLAB_BYTES: u64 = 16 << 20;

/// A slab's voxels as a pass over cells reads them, with `slice_ranges`
/// of the slices it holds.
fn held_slices<'a>(slab: &'a Slab, slice_ranges: &'a [[f32; 2]]) -> clear_cells::HeldSlices<'a> {
    clear_cells::HeldSlices {
        voxels: slab.volume.voxels(),
        first: slab.first,
        slice_ranges,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transfer::TransferFunction;
    use crate::volume::{marschner_lobb_as, MarschnerLobb, VoxelType};

    #[test]
    fn streamed_structures_equal_those_of_the_volume_in_memory() {
        // 37 slices: slabs of 16 or 32 cell slices leave a short last one.
        let side = 37;
        for (voxel_type, reach, brick_size) in [
            (VoxelType::U8, Reach::Cell, 4),
            (VoxelType::F32, Reach::Neighbourhood, 8),
            (VoxelType::U16, Reach::Intervals, 32),
        ] {
            let volume = marschner_lobb_as(side, voxel_type).unwrap();
            let mut scene = crate::scene::Scene::default_scene().unwrap();
            scene.volume = volume.clone();
            scene.camera = crate::camera::Camera::orbit(
                volume.extent(),
                30.0,
                45.0,
                crate::camera::Projection::Orthographic,
                16,
                16,
            );
            scene.transfer = TransferFunction::preset("rings", [0.0, 1.0]).unwrap();
            let table = scene.table();
            let mut expected_params = RaycastParams::new(&scene).unwrap();
            let whole = Skipping::of(&volume, reach, brick_size).unwrap();
            let expected = whole.build(&volume, &table, &mut expected_params);
            // Not in memory: read a box at a time.
            let source = MarschnerLobb::new(side, voxel_type).unwrap();
            // Two slices' bytes: slabs of the alignment's minimum.
            let slab_bytes = 2 * side as u64 * side as u64 * voxel_type.size() as u64;
            let mut params = RaycastParams::new(&scene).unwrap();
            // Each slab's owned slices are the volume's next ones.
            let (mut slabs, mut next) = (0, 0);
            let slice = (side * side) as usize;
            let (streamed, maps) = Skipping::streamed(
                &source,
                reach,
                brick_size,
                &table,
                &mut params,
                slab_bytes,
                |slab| {
                    let held = slab.volume.voxels();
                    assert_eq!(slab.owned.start, next, "{voxel_type:?}");
                    for (k, z) in slab.owned_here().enumerate() {
                        let (at, was) = ((next + k) * slice, z * slice);
                        assert_eq!(held.normalised(was), volume.voxels().normalised(at));
                    }
                    (slabs, next) = (slabs + 1, slab.owned.end);
                    Ok(())
                },
            )
            .unwrap();
            let case = format!("{voxel_type:?} {reach:?} bricks of {brick_size}");
            assert!(slabs > 1, "{case}: one slab");
            assert_eq!(next, side as usize, "{case}");
            assert_eq!(streamed.ranges, whole.ranges, "{case}");
            assert_eq!(streamed.slice_ranges, whole.slice_ranges, "{case}");
            assert_eq!(maps.clear_cells, expected.clear_cells, "{case}");
            assert_eq!(
                maps.empty_space.distances(),
                expected.empty_space.distances(),
                "{case}"
            );
            assert_eq!(params.brick_dims, expected_params.brick_dims, "{case}");
            let rebuilt = streamed
                .build_from(&source, &table, &mut params, slab_bytes)
                .unwrap();
            assert_eq!(rebuilt.clear_cells, expected.clear_cells, "{case}");
            assert!(
                expected.clear_cells.clear_fraction() > 0.0,
                "{case}: no clear cells"
            );
        }
    }
}
