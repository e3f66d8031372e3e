//! How a GPU frame is held against the CPU reference on any device: the
//! bounds, and the accounting of pixels whose sample count differs.
//!
//! A pixel's sample count truncates its ray's length in samples. The ray
//! geometry is `precise` and, orthographic, made of correctly rounded
//! operations only (bit-identical everywhere), but a perspective ray needs a
//! square root and a reciprocal, which Vulkan lets a device approximate
//! (division to 2.5 ulp, sqrt as 1 / inversesqrt). Where a ray's length in
//! samples lies within that rounding of a whole number, the device may take
//! one sample more or fewer than the CPU: such pixels are counted and their
//! share bounded, and the image bounds hold on all the others.

use crate::cpu::CpuFrame;
use crate::gpu::raycast::GpuFrame;
use crate::image::Image;
use crate::metrics::{difference_where, Difference};
use crate::{Error, Result};

/// Bounds on the per-channel |GPU - CPU| of an image: the largest, and the
/// largest channel mean.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ImageBound {
    /// The largest |GPU - CPU| of any channel of any pixel.
    pub max_abs: f64,
    /// The largest mean |GPU - CPU| of a channel.
    pub mean_abs: f64,
}

impl ImageBound {
    /// Whether `diff` lies within both bounds (a NaN does not).
    pub fn admits(&self, diff: &Difference) -> bool {
        diff.max() <= self.max_abs && diff.mean() <= self.mean_abs
    }
}

/// What a GPU frame must meet against the CPU reference.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FrameBound {
    /// On the pixels whose sample counts agree.
    pub image: ImageBound,
    /// The largest share of pixels whose sample count may differ.
    pub count_mismatch_share: f64,
}

/// The bar on any Vulkan device. Images: devices may fuse multiply-adds
/// outside the precise geometry and approximate pow, exp, log, sqrt and
/// division. Sample counts: a pixel's count moves only where its ray's length
/// in samples is within the device's rounding of a whole number. The CPU's
/// legal reordering (`cpu::Arithmetic::Reordered`, divisions and square
/// roots at 2 ulp) moves 16 of the 403,200 perspective pixels of
/// tests/integration/gpu_matches_cpu.rs's reordering test (4e-5), at worst
/// 1.6e-4 of a 160x120 frame (3 pixels, N = 32, where rays are longest in
/// samples); 1e-3 of a frame, plus 4 pixels, leaves 6x over that.
pub const ANY_DEVICE: FrameBound = FrameBound {
    image: ImageBound {
        max_abs: 1e-3,
        mean_abs: 1e-5,
    },
    count_mismatch_share: 1e-3,
};

/// `--interpolation hardware` against the exact CPU reference, on the
/// check's Marschner-Lobb scene (`gpu_check::matrix::hardware_cases`).
/// Filters weigh the 8 voxels with a few fractional bits (8 documented by
/// NVIDIA; lavapipe's for uint8 texels likewise, for the other types in
/// f32), which moves a value by up to 3 x 2^-9 of its cell's range, 0.6% of
/// the window. `rings` raises opacity by 0.7 over 0.12 of the window (a slope
/// of about 6), so a sample's opacity moves by up to about 0.035 and a pixel,
/// summing them, by a few of those: max 0.1 (0.031 measured on lavapipe,
/// uint8), mean 5e-3 (9e-4 measured). Early termination is off in those
/// cases, so sample counts move only as `ANY_DEVICE` lets them.
pub const HARDWARE_FILTER: FrameBound = FrameBound {
    image: ImageBound {
        max_abs: 0.1,
        mean_abs: 5e-3,
    },
    count_mismatch_share: ANY_DEVICE.count_mismatch_share,
};

/// A GPU frame against a CPU frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FrameComparison {
    /// Pixels in the frame.
    pub pixels: usize,
    /// Pixels whose sample counts differ.
    pub count_mismatches: usize,
    /// The first of them (x, y), if any.
    pub first_mismatch: Option<[u32; 2]>,
    /// The image difference over the pixels whose counts agree.
    pub matched: Difference,
}

impl FrameComparison {
    /// Compares the images pixel by pixel where the sample counts agree, and
    /// counts the pixels where they do not.
    pub fn new(
        gpu: &Image,
        gpu_counts: &[u32],
        cpu: &Image,
        cpu_counts: &[u32],
    ) -> Result<FrameComparison> {
        let pixels = gpu.pixels.len();
        if gpu_counts.len() != pixels || cpu_counts.len() != cpu.pixels.len() {
            return Err(Error::input(
                "sample counts do not cover the frames' pixels",
            ));
        }
        let agrees = |i: usize| gpu_counts[i] == cpu_counts[i];
        let matched = difference_where(gpu, cpu, agrees)?;
        let mismatched: Vec<usize> = (0..pixels).filter(|&i| !agrees(i)).collect();
        Ok(FrameComparison {
            pixels,
            count_mismatches: mismatched.len(),
            first_mismatch: mismatched
                .first()
                .map(|&i| [i as u32 % gpu.width, i as u32 / gpu.width]),
            matched,
        })
    }
}

impl FrameComparison {
    /// A GPU frame against a CPU frame of the same scene.
    pub fn of(on_gpu: &GpuFrame, on_cpu: &CpuFrame) -> Result<FrameComparison> {
        FrameComparison::new(
            &on_gpu.image,
            &on_gpu.sample_counts,
            &on_cpu.image,
            &on_cpu.sample_counts,
        )
    }
}

impl FrameBound {
    /// The count-mismatched pixels a frame of `pixels` may have: the share,
    /// plus a few pixels (a share of a small frame rounds to nothing).
    pub fn allowed_mismatches(&self, pixels: usize) -> usize {
        if self.count_mismatch_share == 0.0 {
            return 0;
        }
        (self.count_mismatch_share * pixels as f64).floor() as usize + 4
    }

    /// `Ok` where `c` meets the bound, else what fails: the worst pixel and
    /// its difference, or the mismatched pixels' share and the first of them.
    pub fn check(&self, c: &FrameComparison) -> std::result::Result<(), String> {
        let allowed = self.allowed_mismatches(c.pixels);
        if c.count_mismatches > allowed {
            return Err(format!(
                "{} of {} pixels take another number of samples (at most {allowed} may), \
                 the first at {:?}",
                c.count_mismatches, c.pixels, c.first_mismatch
            ));
        }
        let d = &c.matched;
        if !self.image.admits(d) {
            return Err(format!(
                "|GPU - CPU| max {:.3e} at pixel {:?}, mean {:.3e} (bounds {:.0e} and {:.0e}, over \
                 the {} pixels whose sample counts agree)",
                d.max(),
                d.worst_pixel,
                d.mean(),
                self.image.max_abs,
                self.image.mean_abs,
                c.pixels - c.count_mismatches
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame held against itself with `moved` pixels' counts raised by one.
    fn with_moved_counts(moved: usize) -> FrameComparison {
        let image = Image {
            width: 100,
            height: 50,
            pixels: (0..5000)
                .map(|i| [i as f32 / 5000.0, 0.5, 0.25, 1.0])
                .collect(),
        };
        let counts: Vec<u32> = (0..5000).map(|i| i % 97).collect();
        let mut other = counts.clone();
        for c in &mut other[3..3 + moved] {
            *c += 1;
        }
        FrameComparison::new(&image, &other, &image, &counts).unwrap()
    }

    #[test]
    fn mismatched_counts_are_counted_and_bounded() {
        let allowed = ANY_DEVICE.allowed_mismatches(5000);
        assert_eq!(allowed, 9); // 1e-3 of 5000 pixels, plus 4
        let within = with_moved_counts(allowed);
        assert_eq!(within.count_mismatches, allowed);
        assert_eq!(within.first_mismatch, Some([3, 0]));
        assert_eq!(ANY_DEVICE.check(&within), Ok(()));
        let over = with_moved_counts(allowed + 1);
        let message = ANY_DEVICE.check(&over).unwrap_err();
        assert!(message.contains("10 of 5000 pixels"), "{message}");
        let strict = FrameBound {
            count_mismatch_share: 0.0,
            ..ANY_DEVICE
        };
        assert!(strict.check(&with_moved_counts(1)).is_err());
        assert_eq!(strict.check(&with_moved_counts(0)), Ok(()));
    }

    /// The image bound holds on the matched pixels only, and names the worst.
    #[test]
    fn the_image_bound_skips_mismatched_pixels_and_names_the_worst() {
        let mut gpu = Image {
            width: 4,
            height: 1,
            pixels: vec![[0.5; 4]; 4],
        };
        let cpu = gpu.clone();
        gpu.pixels[1][2] += 0.25; // far off, but its count differs
        gpu.pixels[2][0] += 2e-3; // over the bound
        let compared = FrameComparison::new(&gpu, &[1, 2, 3, 4], &cpu, &[1, 9, 3, 4]).unwrap();
        assert_eq!(compared.count_mismatches, 1);
        assert_eq!(compared.matched.worst_pixel, [2, 0]);
        let message = ANY_DEVICE.check(&compared).unwrap_err();
        assert!(message.contains("at pixel [2, 0]"), "{message}");
        gpu.pixels[2][0] = 0.5;
        let compared = FrameComparison::new(&gpu, &[1, 2, 3, 4], &cpu, &[1, 9, 3, 4]).unwrap();
        assert_eq!(ANY_DEVICE.check(&compared), Ok(()));
    }
}
