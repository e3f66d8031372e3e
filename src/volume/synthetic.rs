//! Synthetic volumes with known content.

use rayon::prelude::*;

use super::{Volume, VoxelType, Voxels};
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
    let count = super::checked_voxel_count([n, n, n])?;
    // Made in memory (a file's size bounds a read volume).
    let bytes = count * voxel_type.size() as u64;
    if bytes > MAX_SYNTHETIC_BYTES {
        return Err(Error::input(format!(
            "a {n}^3 {} volume needs {} GiB; voxcast makes synthetic volumes up to {} GiB",
            voxel_type.name(),
            bytes >> 30,
            MAX_SYNTHETIC_BYTES >> 30
        )));
    }
    let coordinate = |i: u32| -1.0 + 2.0 * i as f64 / (n - 1) as f64;
    let slice = |k: u32| -> Vec<f32> {
        let mut values = Vec::with_capacity((n * n) as usize);
        for j in 0..n {
            for i in 0..n {
                let v = marschner_lobb_value(coordinate(i), coordinate(j), coordinate(k));
                values.push(v as f32);
            }
        }
        values
    };
    // One z slice per task; each slice is converted as `Volume::converted` does.
    fn collect<T: Send>(n: u32, make: impl Fn(u32) -> Vec<T> + Sync + Send) -> Vec<T> {
        let slices: Vec<Vec<T>> = (0..n).into_par_iter().map(make).collect();
        slices.into_iter().flatten().collect()
    }
    let unit = |v: f32| v.clamp(0.0, 1.0);
    let voxels = match voxel_type {
        VoxelType::F32 => Voxels::F32(collect(n, slice).into()),
        VoxelType::U8 => Voxels::U8(
            collect(n, |k| {
                slice(k)
                    .into_iter()
                    .map(|v| (unit(v) * 255.0).round() as u8)
                    .collect()
            })
            .into(),
        ),
        VoxelType::U16 => Voxels::U16(
            collect(n, |k| {
                slice(k)
                    .into_iter()
                    .map(|v| (unit(v) * 65535.0).round() as u16)
                    .collect()
            })
            .into(),
        ),
        VoxelType::I8 => Voxels::I8(
            collect(n, |k| {
                slice(k)
                    .into_iter()
                    .map(|v| (unit(v) * 127.0).round() as i8)
                    .collect()
            })
            .into(),
        ),
        VoxelType::I16 => Voxels::I16(
            collect(n, |k| {
                slice(k)
                    .into_iter()
                    .map(|v| (unit(v) * 32767.0).round() as i16)
                    .collect()
            })
            .into(),
        ),
    };
    Volume::new([n, n, n], [1.0; 3], voxels)
}

/// The continuous Marschner-Lobb signal at (x, y, z) in [-1, 1]^3.
pub fn marschner_lobb_value(x: f64, y: f64, z: f64) -> f64 {
    use std::f64::consts::PI;
    const F_M: f64 = 6.0;
    const ALPHA: f64 = 0.25;
    let r = (x * x + y * y).sqrt();
    let rho_r = (2.0 * PI * F_M * (PI * r / 2.0).cos()).cos();
    ((1.0 - (PI * z / 2.0).sin()) + ALPHA * (1.0 + rho_r)) / (2.0 * (1.0 + ALPHA))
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
