//! Synthetic volumes with known content.

use super::{Volume, Voxels};
use crate::{Error, Result};

/// The largest synthetic volume voxcast builds in memory (a 1024^3 float volume).
pub const MAX_SYNTHETIC_BYTES: u64 = 1 << 32;

/// The Marschner-Lobb test signal (Marschner & Lobb 1994) on an n^3 float grid
/// over [-1, 1]^3, with f_M = 6 and alpha = 0.25:
/// `rho = ((1 - sin(pi z / 2)) + alpha (1 + cos(2 pi f_M cos(pi r / 2)))) / (2 (1 + alpha))`,
/// `r = sqrt(x^2 + y^2)`. Values lie in [0, 1].
pub fn marschner_lobb(n: u32) -> Result<Volume> {
    let count = super::checked_voxel_count([n, n, n])?;
    // Float voxels: 4 bytes each, made in memory (a file's size bounds a read volume).
    if count * 4 > MAX_SYNTHETIC_BYTES {
        return Err(Error::input(format!(
            "a {n}^3 float volume needs {} GiB; voxcast makes synthetic volumes up to {} GiB",
            (count * 4) >> 30,
            MAX_SYNTHETIC_BYTES >> 30
        )));
    }
    let count = count as usize;
    let mut voxels = Vec::with_capacity(count);
    let coordinate = |i: u32| -1.0 + 2.0 * i as f64 / (n - 1) as f64;
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let v = marschner_lobb_value(coordinate(i), coordinate(j), coordinate(k));
                voxels.push(v as f32);
            }
        }
    }
    Volume::new([n, n, n], [1.0; 3], Voxels::F32(voxels))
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
}
