//! Where a bricked render reads its bricks' voxels: a volume in memory, or
//! a file read brick by brick (`stream`).

use super::{Volume, VoxelType, Voxels};
use crate::Result;

/// A volume's shape: what the ray caster's geometry needs of it, without
/// its voxels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Voxels along x, y, z.
    pub dims: [u32; 3],
    /// World distance between voxel centres along x, y, z.
    pub spacing: [f32; 3],
    /// The voxels' native type.
    pub voxel_type: VoxelType,
}

impl Grid {
    /// The unit step d0: one voxel length, the smallest spacing.
    pub fn unit_step(&self) -> f32 {
        self.spacing.iter().copied().fold(f32::INFINITY, f32::min)
    }

    /// The box spanned by the voxel centres: `(dims - 1) * spacing`.
    pub fn extent(&self) -> [f32; 3] {
        std::array::from_fn(|i| (self.dims[i] - 1) as f32 * self.spacing[i])
    }

    /// Bytes of all voxels.
    pub fn bytes(&self) -> u64 {
        self.dims.iter().map(|&d| d as u64).product::<u64>() * self.voxel_type.size() as u64
    }
}

/// Voxels read a box at a time.
pub trait VolumeSource: Send + Sync {
    /// The volume's shape.
    fn grid(&self) -> Grid;

    /// The voxels `origin .. origin + size` (within the volume, at least 2 a
    /// side) as a volume of their own, with the same spacing.
    fn read_box(&self, origin: [u32; 3], size: [u32; 3]) -> Result<Volume>;

    /// The whole volume, where it is in memory: passes over it then read it
    /// in place instead of a box at a time.
    fn as_volume(&self) -> Option<&Volume> {
        None
    }
}

impl VolumeSource for Volume {
    fn grid(&self) -> Grid {
        Grid {
            dims: self.dims(),
            spacing: self.spacing(),
            voxel_type: self.voxel_type(),
        }
    }

    fn read_box(&self, origin: [u32; 3], size: [u32; 3]) -> Result<Volume> {
        let [nx, ny, _] = self.dims().map(|d| d as usize);
        let [ox, oy, oz] = origin.map(|o| o as usize);
        let [sx, sy, sz] = size.map(|s| s as usize);
        // The rows of the box, x fastest, then y, then z.
        let rows = (0..sz).flat_map(|z| (0..sy).map(move |y| ((oz + z) * ny + oy + y) * nx + ox));
        fn crop<T: Copy>(v: &[T], rows: impl Iterator<Item = usize>, width: usize) -> Vec<T> {
            rows.flat_map(|start| v[start..start + width].iter().copied())
                .collect()
        }
        let voxels = match self.voxels() {
            Voxels::U8(v) => Voxels::U8(crop(v, rows, sx).into()),
            Voxels::U16(v) => Voxels::U16(crop(v, rows, sx).into()),
            Voxels::I8(v) => Voxels::I8(crop(v, rows, sx).into()),
            Voxels::I16(v) => Voxels::I16(crop(v, rows, sx).into()),
            Voxels::F32(v) => Voxels::F32(crop(v, rows, sx).into()),
        };
        Volume::new(size, self.spacing(), voxels)
    }

    fn as_volume(&self) -> Option<&Volume> {
        Some(self)
    }
}

/// A volume in memory read a box at a time, as a file is (never in place):
/// what checks the streamed path (`PreparedScene::streamed`) against the
/// volume read whole.
pub struct ReadByBox<'a>(pub &'a Volume);

impl VolumeSource for ReadByBox<'_> {
    fn grid(&self) -> Grid {
        self.0.grid()
    }

    fn read_box(&self, origin: [u32; 3], size: [u32; 3]) -> Result<Volume> {
        self.0.read_box(origin, size)
    }
}

/// A slab of a pass over a volume read a slab of slices at a time
/// (`slabs`).
pub struct Slab {
    /// The voxels held: the slices `first..` of the volume.
    pub volume: Volume,
    /// The volume's index of the first slice held.
    pub first: usize,
    /// The voxel slices the slab owns: each slice is owned by one slab (the
    /// last slab also owns the last slice, which starts no cell).
    pub owned: std::ops::Range<usize>,
    /// The cell slices the slab owns; it holds every voxel slice within the
    /// pass's margin of them.
    pub cells: std::ops::Range<usize>,
}

impl Slab {
    /// The slices it owns, counted from the first it holds.
    pub fn owned_here(&self) -> std::ops::Range<usize> {
        self.owned.start - self.first..self.owned.end - self.first
    }
}

/// Reads the volume of `source` a slab at a time, in order along z, and
/// hands each to `each`; the next slab is read on another thread meanwhile
/// (two slabs in memory). Each slab owns about `slab_bytes` of voxels in
/// a multiple of `align` cell slices (its cell slices start at multiples of
/// `align`), and holds the voxel slices within `margin` cells of them.
pub fn slabs(
    source: &dyn VolumeSource,
    align: usize,
    margin: usize,
    slab_bytes: u64,
    mut each: impl FnMut(&Slab) -> Result<()>,
) -> Result<()> {
    let grid = source.grid();
    let [nx, ny, nz] = grid.dims;
    let cell_slices = nz as usize - 1;
    let slice_bytes = grid.bytes() / nz as u64;
    let per = ((slab_bytes / slice_bytes.max(1)) as usize)
        .max(1)
        .next_multiple_of(align.max(1));
    let read = |start: usize| -> Result<Slab> {
        let cells = start..(start + per).min(cell_slices);
        let first = start.saturating_sub(margin);
        let end = (cells.end + margin).min(cell_slices) + 1;
        let last_slab = cells.end == cell_slices;
        let owned = start..if last_slab { nz as usize } else { cells.end };
        let depth = (end - first) as u32;
        let volume = source.read_box([0, 0, first as u32], [nx, ny, depth])?;
        Ok(Slab {
            volume,
            first,
            owned,
            cells,
        })
    };
    std::thread::scope(|threads| {
        let (ready, slabs) = std::sync::mpsc::sync_channel(0);
        let reader = threads.spawn(move || {
            for start in (0..cell_slices).step_by(per) {
                let slab = read(start);
                let failed = slab.is_err();
                if ready.send(slab).is_err() || failed {
                    break;
                }
            }
        });
        let mut outcome = Ok(());
        for slab in slabs.iter() {
            outcome = slab.and_then(|slab| each(&slab));
            if outcome.is_err() {
                break;
            }
        }
        // Dropping the receiver ends the reader's next send.
        drop(slabs);
        reader
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        outcome
    })
}

impl Volume {
    /// Its shape.
    pub fn grid(&self) -> Grid {
        VolumeSource::grid(self)
    }
}
