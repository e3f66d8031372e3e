//! Synthetic volumes with known content.

use rayon::prelude::*;

use super::{Grid, Volume, VolumeSource, VoxelType, Voxels};
use crate::{Error, Result};

/// The largest synthetic volume voxcast builds in memory (a 1024^3 float volume).
pub const MAX_SYNTHETIC_BYTES: u64 = 1 << 32;

/// The Marschner-Lobb test signal (Marschner & Lobb 1994) on an n^3 float grid
/// over [-1, 1]^3, with f_M = 6 and alpha = 0.25:
/// `rho = ((1 - sin(pi z / 2)) + alpha (1 + cos(2 pi f_M cos(pi r / 2)))) / (2 (1 + alpha))`,
/// `r = sqrt(x^2 + y^2)`. Values lie in [0, 1].
pub fn marschner_lobb(n: u32) -> Result<Volume> {
    marschner_lobb_as(n, VoxelType::F32)
}

/// The Marschner-Lobb signal made directly in a voxel type (the same values
/// as `marschner_lobb(n).converted(voxel_type)`, without the float volume in
/// between: a 1024^3 uint8 volume takes 1 GiB, not 5).
pub fn marschner_lobb_as(n: u32, voxel_type: VoxelType) -> Result<Volume> {
    MarschnerLobb::new(n, voxel_type)?.volume()
}

/// The Marschner-Lobb volume as a `VolumeSource`: any box of it made on
/// demand, so that a render that streams its volume (`PreparedScene::streamed`)
/// never holds all of it in host memory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarschnerLobb {
    n: u32,
    voxel_type: VoxelType,
}

impl MarschnerLobb {
    /// The n^3 volume (n at least 2) in `voxel_type`, as `marschner_lobb_as`.
    pub fn new(n: u32, voxel_type: VoxelType) -> Result<Self> {
        super::checked_voxel_count([n, n, n])?;
        if n < 2 {
            return Err(Error::input(format!(
                "a Marschner-Lobb volume needs at least 2 voxels a side, not {n}"
            )));
        }
        Ok(MarschnerLobb { n, voxel_type })
    }

    /// The whole volume in memory (up to `MAX_SYNTHETIC_BYTES`; a file's
    /// size bounds a read volume, nothing bounds this one).
    pub fn volume(&self) -> Result<Volume> {
        let bytes = self.grid().bytes();
        if bytes > MAX_SYNTHETIC_BYTES {
            return Err(Error::input(format!(
                "a {}^3 {} volume needs {} GiB; voxcast makes synthetic volumes up to {} GiB",
                self.n,
                self.voxel_type.name(),
                bytes >> 30,
                MAX_SYNTHETIC_BYTES >> 30
            )));
        }
        self.read_box([0; 3], [self.n; 3])
    }

    /// The coordinate in [-1, 1] of voxel `i` along an axis.
    fn coordinate(&self, i: u32) -> f64 {
        -1.0 + 2.0 * i as f64 / (self.n - 1) as f64
    }
}

impl VolumeSource for MarschnerLobb {
    fn grid(&self) -> Grid {
        Grid {
            dims: [self.n; 3],
            spacing: [1.0; 3],
            voxel_type: self.voxel_type,
        }
    }

    fn read_box(&self, origin: [u32; 3], size: [u32; 3]) -> Result<Volume> {
        let [ox, oy, oz] = origin;
        let [sx, sy, sz] = size;
        if (0..3).any(|a| origin[a] as u64 + size[a] as u64 > self.n as u64) {
            return Err(Error::input(format!(
                "box {origin:?} + {size:?} is outside the {}^3 volume",
                self.n
            )));
        }
        super::checked_voxel_count(size)?;
        // The signal is a term of z plus a term of (x, y): each made once,
        // with the same operations as `marschner_lobb_value` (the same bits).
        let radial: Vec<f64> = (0..sy)
            .flat_map(|j| (0..sx).map(move |i| (ox + i, oy + j)))
            .map(|(i, j)| radial_term(self.coordinate(i), self.coordinate(j)))
            .collect();
        let axial: Vec<f64> = (0..sz)
            .map(|k| axial_term(self.coordinate(oz + k)))
            .collect();
        let (a, r) = (&axial[..], &radial[..]);
        let unit = |v: f32| v.clamp(0.0, 1.0);
        let voxels = match self.voxel_type {
            VoxelType::F32 => Voxels::F32(slices(a, r, |v| v).into()),
            VoxelType::U8 => Voxels::U8(slices(a, r, |v| (unit(v) * 255.0).round() as u8).into()),
            VoxelType::U16 => {
                Voxels::U16(slices(a, r, |v| (unit(v) * 65535.0).round() as u16).into())
            }
            VoxelType::I8 => Voxels::I8(slices(a, r, |v| (unit(v) * 127.0).round() as i8).into()),
            VoxelType::I16 => {
                Voxels::I16(slices(a, r, |v| (unit(v) * 32767.0).round() as i16).into())
            }
        };
        Volume::new(size, [1.0; 3], voxels)
    }
}

/// The voxels of `axial.len()` slices, one per task, each voxel the signal
/// of its slice's axial term and its place's `radial` term, converted as
/// `Volume::converted` does.
fn slices<T: Send + Default + Clone>(
    axial: &[f64],
    radial: &[f64],
    convert: impl Fn(f32) -> T + Sync,
) -> Vec<T> {
    let mut voxels = vec![T::default(); axial.len() * radial.len()];
    voxels
        .par_chunks_mut(radial.len().max(1))
        .zip(axial)
        .for_each(|(out, &a)| {
            for (v, &r) in out.iter_mut().zip(radial) {
                *v = convert(combine(a, r) as f32);
            }
        });
    voxels
}

const F_M: f64 = 6.0;
const ALPHA: f64 = 0.25;

/// The signal's term of z: `1 - sin(pi z / 2)`.
fn axial_term(z: f64) -> f64 {
    1.0 - (std::f64::consts::PI * z / 2.0).sin()
}

/// The signal's term of (x, y): `alpha (1 + rho_r(r))`.
fn radial_term(x: f64, y: f64) -> f64 {
    use std::f64::consts::PI;
    let r = (x * x + y * y).sqrt();
    let rho_r = (2.0 * PI * F_M * (PI * r / 2.0).cos()).cos();
    ALPHA * (1.0 + rho_r)
}

/// The signal from its two terms.
fn combine(axial: f64, radial: f64) -> f64 {
    (axial + radial) / (2.0 * (1.0 + ALPHA))
}

/// The continuous Marschner-Lobb signal at (x, y, z) in [-1, 1]^3.
pub fn marschner_lobb_value(x: f64, y: f64, z: f64) -> f64 {
    combine(axial_term(z), radial_term(x, y))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signal_range_and_known_values() {
        // At the centre: r = 0, cos(2 pi 6) = 1, z = 0: (1 + 0.25 * 2) / 2.5 = 0.6.
        assert!((marschner_lobb_value(0.0, 0.0, 0.0) - 0.6).abs() < 1e-12);
        // Top of the ramp (z = 1): 1 - sin(pi/2) = 0, so rho = alpha (1 + ...) / 2.5.
        assert!((marschner_lobb_value(0.0, 0.0, 1.0) - 0.2).abs() < 1e-12);
        let v = marschner_lobb(16).unwrap();
        let (lo, hi) = v.voxels().range();
        assert!(lo >= 0.0 && hi <= 1.0, "{lo} {hi}");
    }

    #[test]
    fn a_box_of_the_source_is_the_crop_of_the_volume() {
        let whole = marschner_lobb_as(11, VoxelType::U16).unwrap();
        let source = MarschnerLobb::new(11, VoxelType::U16).unwrap();
        let (origin, size) = ([1, 3, 4], [9, 2, 7]);
        assert_eq!(
            source.read_box(origin, size).unwrap(),
            whole.read_box(origin, size).unwrap()
        );
        assert!(source.read_box([5, 0, 0], [7, 2, 2]).is_err());
    }

    #[test]
    fn typed_signal_equals_the_converted_float_signal() {
        let float = marschner_lobb(9).unwrap();
        for voxel_type in VoxelType::ALL {
            assert_eq!(
                marschner_lobb_as(9, voxel_type).unwrap(),
                float.converted(voxel_type),
                "{voxel_type:?}"
            );
        }
    }
}
