//! Volumes: a grid of voxels in their native type, with spacing.

/// The native type of a volume's voxels. On the GPU each maps to a storage
/// image format (uint8 -> R8_UNORM, uint16 -> R16_UNORM, int8 -> R8_SNORM,
/// int16 -> R16_SNORM, float32 -> R32_SFLOAT), so integer volumes are read as
/// normalised values: unsigned in [0, 1], signed in [-1, 1].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VoxelType {
    /// 8-bit unsigned, read as value / 255.
    U8,
    /// 16-bit unsigned, read as value / 65535.
    U16,
    /// 8-bit signed, read as max(value / 127, -1) (Vulkan's SNORM rule: -128
    /// and -127 both read as -1).
    I8,
    /// 16-bit signed, read as max(value / 32767, -1).
    I16,
    /// 32-bit IEEE float, read as is.
    F32,
}

impl VoxelType {
    /// Every voxel type.
    pub const ALL: [VoxelType; 5] = [
        VoxelType::U8,
        VoxelType::U16,
        VoxelType::I8,
        VoxelType::I16,
        VoxelType::F32,
    ];

    /// Bytes per voxel.
    pub fn size(self) -> usize {
        match self {
            VoxelType::U8 | VoxelType::I8 => 1,
            VoxelType::U16 | VoxelType::I16 => 2,
            VoxelType::F32 => 4,
        }
    }
}

mod data;
mod nrrd;
mod ranges;
mod raw;
mod source;
mod stream;
mod synthetic;

pub use data::VoxelData;
pub use nrrd::{read_nrrd, read_nrrd_bytes};
pub use raw::{read_raw, RawLayout};
pub use source::{slabs, Grid, ReadByBox, Slab, VolumeSource};
pub use stream::{cache_dir, VolumeFile};
pub use synthetic::{marschner_lobb, marschner_lobb_as, marschner_lobb_value, MarschnerLobb};

use crate::{Error, Result};

/// The largest number of voxels along one axis that voxcast accepts before
/// asking a device (Vulkan guarantees only 256 for 3D images; lavapipe has 4096).
pub const MAX_DIM: u32 = 16384;
/// The most voxels in a volume (8 GiB of uint8), checked before any allocation.
pub const MAX_VOXELS: u64 = 1 << 33;

/// Reads a volume file, recognising the format from its first bytes: NRRD
/// (magic `NRRD`) reads its own header; anything else is a raw file and needs
/// `raw` to say what it holds.
pub fn read_volume(path: &std::path::Path, raw: Option<&RawLayout>) -> Result<Volume> {
    use std::io::Read;
    let shown = path.display();
    let mut magic = [0u8; 4];
    let mut file = std::fs::File::open(path).map_err(|source| Error::Io {
        path: shown.to_string(),
        cause: source,
    })?;
    let read = file.read(&mut magic).map_err(|source| Error::Io {
        path: shown.to_string(),
        cause: source,
    })?;
    let is_nrrd = read == 4 && &magic == b"NRRD";
    match (is_nrrd, raw) {
        (true, None) => read_nrrd(path),
        (true, Some(_)) => Err(Error::input(format!(
            "{shown} is a NRRD file, which describes itself: drop --dims and --type"
        ))),
        (false, Some(layout)) => read_raw(path, layout),
        (false, None) => Err(Error::input(format!(
            "{shown} is not a NRRD file; for a raw file give --dims XxYxZ and --type uint8|uint16|int8|int16|float32"
        ))),
    }
}

impl std::str::FromStr for VoxelType {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "uint8" | "u8" => Ok(VoxelType::U8),
            "uint16" | "u16" => Ok(VoxelType::U16),
            "int8" | "i8" => Ok(VoxelType::I8),
            "int16" | "i16" => Ok(VoxelType::I16),
            "float32" | "f32" | "float" => Ok(VoxelType::F32),
            other => Err(Error::input(format!(
                "unknown voxel type '{other}' (expected uint8, uint16, int8, int16 or float32)"
            ))),
        }
    }
}

impl VoxelType {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            VoxelType::U8 => "uint8",
            VoxelType::U16 => "uint16",
            VoxelType::I8 => "int8",
            VoxelType::I16 => "int16",
            VoxelType::F32 => "float32",
        }
    }

    /// The value a voxel reads as in a shader: UNORM formats give value / (2^bits - 1),
    /// SNORM formats value / (2^(bits-1) - 1) (clamped at -1).
    pub fn normalisation(self) -> f32 {
        match self {
            VoxelType::U8 => 255.0,
            VoxelType::U16 => 65535.0,
            VoxelType::I8 => 127.0,
            VoxelType::I16 => 32767.0,
            VoxelType::F32 => 1.0,
        }
    }
}

/// Voxels in their native type, x fastest, then y, then z; cloning shares
/// them ([`VoxelData`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Voxels {
    /// 8-bit unsigned voxels.
    U8(VoxelData<u8>),
    /// 16-bit unsigned voxels.
    U16(VoxelData<u16>),
    /// 8-bit signed voxels.
    I8(VoxelData<i8>),
    /// 16-bit signed voxels.
    I16(VoxelData<i16>),
    /// 32-bit float voxels (finite: checked on construction).
    F32(VoxelData<f32>),
}

impl Voxels {
    /// The native type.
    pub fn voxel_type(&self) -> VoxelType {
        match self {
            Voxels::U8(_) => VoxelType::U8,
            Voxels::U16(_) => VoxelType::U16,
            Voxels::I8(_) => VoxelType::I8,
            Voxels::I16(_) => VoxelType::I16,
            Voxels::F32(_) => VoxelType::F32,
        }
    }

    /// Number of voxels.
    pub fn len(&self) -> usize {
        match self {
            Voxels::U8(v) => v.len(),
            Voxels::U16(v) => v.len(),
            Voxels::I8(v) => v.len(),
            Voxels::I16(v) => v.len(),
            Voxels::F32(v) => v.len(),
        }
    }

    /// True when there are no voxels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Voxel `i` as the shader reads it: normalised for UNORM and SNORM types.
    pub fn normalised(&self, i: usize) -> f32 {
        match self {
            Voxels::U8(v) => unorm8(v[i]),
            Voxels::U16(v) => unorm16(v[i]),
            Voxels::I8(v) => snorm8(v[i]),
            Voxels::I16(v) => snorm16(v[i]),
            Voxels::F32(v) => v[i],
        }
    }

    /// Voxels `range` as the shader reads them (`normalised`), each through
    /// `f`: one match for the whole run, so the loop is tight.
    pub fn map_normalised<T>(
        &self,
        range: std::ops::Range<usize>,
        mut f: impl FnMut(f32) -> T,
    ) -> Vec<T> {
        match self {
            Voxels::U8(v) => v[range].iter().map(|&x| f(unorm8(x))).collect(),
            Voxels::U16(v) => v[range].iter().map(|&x| f(unorm16(x))).collect(),
            Voxels::I8(v) => v[range].iter().map(|&x| f(snorm8(x))).collect(),
            Voxels::I16(v) => v[range].iter().map(|&x| f(snorm16(x))).collect(),
            Voxels::F32(v) => v[range].iter().map(|&x| f(x)).collect(),
        }
    }

    /// `map_normalised` of the voxels from `start` into `out` (one per
    /// element): the same values, without allocating.
    pub fn map_normalised_into<T>(&self, start: usize, out: &mut [T], mut f: impl FnMut(f32) -> T) {
        fn fill<V: Copy, T>(v: &[V], out: &mut [T], mut f: impl FnMut(V) -> T) {
            for (o, &x) in out.iter_mut().zip(v) {
                *o = f(x);
            }
        }
        let range = start..start + out.len();
        match self {
            Voxels::U8(v) => fill(&v[range], out, |x| f(unorm8(x))),
            Voxels::U16(v) => fill(&v[range], out, |x| f(unorm16(x))),
            Voxels::I8(v) => fill(&v[range], out, |x| f(snorm8(x))),
            Voxels::I16(v) => fill(&v[range], out, |x| f(snorm16(x))),
            Voxels::F32(v) => fill(&v[range], out, &mut f),
        }
    }

    /// For 8- and 16-bit voxels, `f` of every raw value's normalised value,
    /// indexed by the value's bits (`map_through_into` looks voxels up in
    /// it); None for float voxels, whose values are too many.
    pub fn lookup_table<T>(&self, mut f: impl FnMut(f32) -> T) -> Option<Vec<T>> {
        match self {
            Voxels::U8(_) => Some((0..=u8::MAX).map(|x| f(unorm8(x))).collect()),
            Voxels::U16(_) => Some((0..=u16::MAX).map(|x| f(unorm16(x))).collect()),
            Voxels::I8(_) => Some((0..=u8::MAX).map(|x| f(snorm8(x as i8))).collect()),
            Voxels::I16(_) => Some((0..=u16::MAX).map(|x| f(snorm16(x as i16))).collect()),
            Voxels::F32(_) => None,
        }
    }

    /// The voxels from `start` into `out`, each looked up in `table` (from
    /// `lookup_table`): `map_normalised_into` at one load a voxel.
    pub fn map_through_into<T: Copy>(&self, start: usize, out: &mut [T], table: &[T]) {
        fn fill<V: Copy, T: Copy>(v: &[V], out: &mut [T], index: impl Fn(V) -> usize, table: &[T]) {
            for (o, &x) in out.iter_mut().zip(v) {
                *o = table[index(x)];
            }
        }
        let range = start..start + out.len();
        match self {
            Voxels::U8(v) => fill(&v[range], out, |x| x as usize, table),
            Voxels::U16(v) => fill(&v[range], out, |x| x as usize, table),
            Voxels::I8(v) => fill(&v[range], out, |x| x as u8 as usize, table),
            Voxels::I16(v) => fill(&v[range], out, |x| x as u16 as usize, table),
            Voxels::F32(_) => panic!("float voxels have no lookup table"),
        }
    }

    /// Per box of voxels (a window per axis; x fastest, then y, then z),
    /// the (min, max) normalised value inside it (`ranges::box_ranges`).
    /// Every window is non-empty and inside the volume of `dims`.
    pub fn box_ranges(
        &self,
        dims: [u32; 3],
        windows: [&[std::ops::RangeInclusive<usize>]; 3],
    ) -> Vec<[f32; 2]> {
        let dims = dims.map(|d| d as usize);
        match self {
            Voxels::U8(v) => ranges::box_ranges(v, unorm8, dims, windows),
            Voxels::U16(v) => ranges::box_ranges(v, unorm16, dims, windows),
            Voxels::I8(v) => ranges::box_ranges(v, snorm8, dims, windows),
            Voxels::I16(v) => ranges::box_ranges(v, snorm16, dims, windows),
            Voxels::F32(v) => ranges::box_ranges(v, |x| x, dims, windows),
        }
    }

    /// The (min, max) normalised value of the voxels `range` (not empty).
    pub fn normalised_range(&self, range: std::ops::Range<usize>) -> [f32; 2] {
        match self {
            Voxels::U8(v) => ranges::value_range(&v[range], unorm8),
            Voxels::U16(v) => ranges::value_range(&v[range], unorm16),
            Voxels::I8(v) => ranges::value_range(&v[range], snorm8),
            Voxels::I16(v) => ranges::value_range(&v[range], snorm16),
            Voxels::F32(v) => ranges::value_range(&v[range], |x| x),
        }
    }

    /// The raw bytes, little-endian, as uploaded to the GPU: the voxels themselves on a
    /// little-endian host (no copy of a volume that may be gigabytes), a
    /// byte-swapped copy elsewhere.
    pub fn as_le_bytes(&self) -> std::borrow::Cow<'_, [u8]> {
        use std::borrow::Cow;
        if cfg!(target_endian = "little") {
            return Cow::Borrowed(match self {
                Voxels::U8(v) => &v[..],
                Voxels::U16(v) => bytemuck::cast_slice(v),
                Voxels::I8(v) => bytemuck::cast_slice(v),
                Voxels::I16(v) => bytemuck::cast_slice(v),
                Voxels::F32(v) => bytemuck::cast_slice(v),
            });
        }
        Cow::Owned(match self {
            Voxels::U8(v) => v.to_vec(),
            Voxels::U16(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Voxels::I8(v) => v.iter().map(|&x| x as u8).collect(),
            Voxels::I16(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Voxels::F32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        })
    }

    /// The smallest and largest raw value.
    pub fn range(&self) -> (f64, f64) {
        use rayon::prelude::*;
        // Integers by comparisons that vectorise, in chunks on every core
        // (every value is exact in f32); floats by f64::min and max, which
        // pass over NaN (refused later, with its place).
        const CHUNK: usize = 1 << 16;
        fn integers<T: Copy + PartialOrd + Sync + Into<f32>>(v: &[T]) -> (f64, f64) {
            v.par_chunks(CHUNK)
                .map(|c| ranges::value_range(c, |x| x.into()))
                .map(|[lo, hi]| (lo as f64, hi as f64))
                .reduce(|| (f64::INFINITY, f64::NEG_INFINITY), union)
        }
        fn union(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
            (a.0.min(b.0), a.1.max(b.1))
        }
        match self {
            Voxels::U8(v) => integers(v),
            Voxels::U16(v) => integers(v),
            Voxels::I8(v) => integers(v),
            Voxels::I16(v) => integers(v),
            Voxels::F32(v) => v
                .par_chunks(CHUNK)
                .map(|c| {
                    c.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |r, &x| {
                        union(r, (x as f64, x as f64))
                    })
                })
                .reduce(|| (f64::INFINITY, f64::NEG_INFINITY), union),
        }
    }
}

/// A volume: voxels on a regular grid, with the world distance between voxel
/// centres along each axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Volume {
    dims: [u32; 3],
    spacing: [f32; 3],
    voxels: Voxels,
}

impl Volume {
    /// Checks the sizes and the values: every axis has at least 2 voxels (the
    /// trilinear reconstruction needs a cell), the voxel count matches, spacings
    /// are finite and positive, float voxels are finite.
    pub fn new(dims: [u32; 3], spacing: [f32; 3], voxels: Voxels) -> Result<Self> {
        let count = checked_voxel_count(dims)?;
        if voxels.len() as u64 != count {
            return Err(Error::input(format!(
                "volume of {}x{}x{} needs {count} voxels, got {}",
                dims[0],
                dims[1],
                dims[2],
                voxels.len()
            )));
        }
        if spacing.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(Error::input(format!(
                "voxel spacing must be finite and positive, got {spacing:?}"
            )));
        }
        if let Voxels::F32(v) = &voxels {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                let [nx, ny, _] = dims.map(|d| d as usize);
                let (x, y, z) = (i % nx, i / nx % ny, i / (nx * ny));
                return Err(Error::input(format!(
                    "float volume holds a non-finite voxel ({}) at index {i} (x {x}, y {y}, z {z}); voxcast refuses NaN and infinite voxels",
                    v[i]
                )));
            }
        }
        Ok(Volume {
            dims,
            spacing,
            voxels,
        })
    }

    /// Voxels along x, y, z.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// World distance between voxel centres along x, y, z.
    pub fn spacing(&self) -> [f32; 3] {
        self.spacing
    }

    /// The voxels.
    pub fn voxels(&self) -> &Voxels {
        &self.voxels
    }

    /// The native voxel type.
    pub fn voxel_type(&self) -> VoxelType {
        self.voxels.voxel_type()
    }

    /// The voxels, given up.
    pub fn into_voxels(self) -> Voxels {
        self.voxels
    }

    /// The unit step d0: one voxel length, the smallest spacing.
    pub fn unit_step(&self) -> f32 {
        self.spacing.iter().copied().fold(f32::INFINITY, f32::min)
    }

    /// The box spanned by the voxel centres, centred on the origin: from
    /// `-extent / 2` to `extent / 2` with `extent = (dims - 1) * spacing`.
    pub fn extent(&self) -> [f32; 3] {
        std::array::from_fn(|i| (self.dims[i] - 1) as f32 * self.spacing[i])
    }

    /// This volume with its voxels converted to another type, rescaled so the
    /// normalised values agree (for tests across formats): integer values map
    /// to [0, 1] (signed types use their non-negative half); from `F32`, values
    /// are clamped to [0, 1] first.
    pub fn converted(&self, to: VoxelType) -> Volume {
        let n = self.voxels.len();
        let value = |i: usize| self.voxels.normalised(i).clamp(0.0, 1.0);
        let voxels = match (to, &self.voxels) {
            (_, v) if v.voxel_type() == to => v.clone(),
            (VoxelType::U8, _) => {
                Voxels::U8((0..n).map(|i| (value(i) * 255.0).round() as u8).collect())
            }
            (VoxelType::U16, _) => Voxels::U16(
                (0..n)
                    .map(|i| (value(i) * 65535.0).round() as u16)
                    .collect(),
            ),
            (VoxelType::I8, _) => {
                Voxels::I8((0..n).map(|i| (value(i) * 127.0).round() as i8).collect())
            }
            (VoxelType::I16, _) => Voxels::I16(
                (0..n)
                    .map(|i| (value(i) * 32767.0).round() as i16)
                    .collect(),
            ),
            (VoxelType::F32, _) => Voxels::F32(self.voxels.map_normalised(0..n, |v| v).into()),
        };
        Volume {
            dims: self.dims,
            spacing: self.spacing,
            voxels,
        }
    }
}

// How the shader reads each integer type: UNORM and SNORM formats (SNORM
// clamps the most negative value to -1).
fn unorm8(x: u8) -> f32 {
    x as f32 / 255.0
}
fn unorm16(x: u16) -> f32 {
    x as f32 / 65535.0
}
fn snorm8(x: i8) -> f32 {
    (x as f32 / 127.0).max(-1.0)
}
fn snorm16(x: i16) -> f32 {
    (x as f32 / 32767.0).max(-1.0)
}

/// The voxel count of `dims`, or an error for zero, single-voxel or absurd sizes.
pub fn checked_voxel_count(dims: [u32; 3]) -> Result<u64> {
    if dims.iter().any(|&d| d < 2) {
        return Err(Error::input(format!(
            "volume size {}x{}x{}: every axis needs at least 2 voxels",
            dims[0], dims[1], dims[2]
        )));
    }
    if let Some(&d) = dims.iter().find(|&&d| d > MAX_DIM) {
        return Err(Error::input(format!(
            "volume size {}x{}x{}: {d} voxels along an axis exceeds voxcast's limit of {MAX_DIM}",
            dims[0], dims[1], dims[2]
        )));
    }
    let count = dims.iter().map(|&d| d as u64).product::<u64>();
    if count > MAX_VOXELS {
        return Err(Error::input(format!(
            "volume size {}x{}x{} = {count} voxels exceeds voxcast's limit of {MAX_VOXELS}",
            dims[0], dims[1], dims[2]
        )));
    }
    Ok(count)
}

#[cfg(test)]
mod tests {
    use super::Voxels;

    /// Every type's bytes are its values in little-endian order, as the GPU
    /// reads them, whether viewed or copied.
    #[test]
    fn le_bytes_are_the_values_little_endian() {
        let cases = [
            (Voxels::U8(vec![1, 255].into()), vec![1, 255]),
            (Voxels::I8(vec![-1, 5].into()), vec![255, 5]),
            (
                Voxels::U16(vec![0x0102, 0xfffe].into()),
                vec![2, 1, 0xfe, 0xff],
            ),
            (Voxels::I16(vec![-2, 0x0304].into()), vec![0xfe, 0xff, 4, 3]),
            (Voxels::F32(vec![1.0].into()), 1.0f32.to_le_bytes().to_vec()),
        ];
        for (voxels, expected) in cases {
            assert_eq!(
                *voxels.as_le_bytes(),
                expected[..],
                "{:?}",
                voxels.voxel_type()
            );
        }
    }
}
