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

impl Volume {
    /// Its shape.
    pub fn grid(&self) -> Grid {
        VolumeSource::grid(self)
    }
}
