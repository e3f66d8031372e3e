//! Image error metrics.

use crate::image::Image;
use crate::{Error, Result};

/// Per-channel differences between two images of the same size.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Difference {
    /// Largest |a - b| per channel (R, G, B, A).
    pub max_abs: [f64; 4],
    /// Mean |a - b| per channel.
    pub mean_abs: [f64; 4],
    /// Where the largest difference over all channels is: (x, y).
    pub worst_pixel: [u32; 2],
    /// Pixels where some channel differs at all.
    pub differing_pixels: usize,
}

impl Difference {
    /// The largest max_abs over the channels.
    pub fn max(&self) -> f64 {
        self.max_abs.iter().copied().fold(0.0, f64::max)
    }
    /// The largest mean_abs over the channels.
    pub fn mean(&self) -> f64 {
        self.mean_abs.iter().copied().fold(0.0, f64::max)
    }
}

/// Compares two images channel by channel. A NaN anywhere counts as an
/// infinite difference, so it cannot hide.
pub fn difference(a: &Image, b: &Image) -> Result<Difference> {
    difference_where(a, b, |_| true)
}

/// `difference` over the pixels (row-major indices) that `include` admits:
/// means are over those pixels (0 where there are none).
pub fn difference_where(
    a: &Image,
    b: &Image,
    include: impl Fn(usize) -> bool,
) -> Result<Difference> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(Error::input(format!(
            "cannot compare a {}x{} image with a {}x{} one",
            a.width, a.height, b.width, b.height
        )));
    }
    let mut max_abs = [0.0f64; 4];
    let mut sum = [0.0f64; 4];
    let mut worst = (0.0f64, 0usize);
    let mut differing = 0;
    let mut included = 0usize;
    for (i, (pa, pb)) in a.pixels.iter().zip(&b.pixels).enumerate() {
        if !include(i) {
            continue;
        }
        included += 1;
        let mut differs = false;
        for c in 0..4 {
            let d = (pa[c] as f64 - pb[c] as f64).abs();
            let d = if d.is_nan() { f64::INFINITY } else { d };
            differs |= d != 0.0;
            max_abs[c] = max_abs[c].max(d);
            sum[c] += d;
            if d > worst.0 {
                worst = (d, i);
            }
        }
        differing += differs as usize;
    }
    let n = included.max(1) as f64;
    Ok(Difference {
        max_abs,
        mean_abs: sum.map(|s| s / n),
        worst_pixel: [worst.1 as u32 % a.width, worst.1 as u32 / a.width],
        differing_pixels: differing,
    })
}

/// How far an image is from a reference, over the RGB channels (the colour
/// composited over the background: what a viewer sees).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ImageError {
    /// Root mean square error.
    pub rmse: f64,
    /// Largest absolute error.
    pub max_abs: f64,
    /// Peak signal-to-noise ratio in dB for a peak of 1 (infinite for identical images).
    pub psnr: f64,
    /// Structural similarity of the 8-bit images (1 = identical), from `image-compare`.
    pub ssim: f64,
}

/// The error of `image` against `reference`.
pub fn image_error(image: &Image, reference: &Image) -> Result<ImageError> {
    if (image.width, image.height) != (reference.width, reference.height) {
        return Err(Error::input(format!(
            "cannot compare a {}x{} image with a {}x{} reference",
            image.width, image.height, reference.width, reference.height
        )));
    }
    let mut sum_sq = 0.0f64;
    let mut max_abs = 0.0f64;
    for (p, q) in image.pixels.iter().zip(&reference.pixels) {
        for c in 0..3 {
            let d = p[c] as f64 - q[c] as f64;
            sum_sq += d * d;
            max_abs = max_abs.max(d.abs());
        }
    }
    let rmse = (sum_sq / (3 * image.pixels.len().max(1)) as f64).sqrt();
    let ssim = image_compare::rgb_similarity_structure(
        &image_compare::Algorithm::MSSIMSimple,
        &image.to_rgb8(),
        &reference.to_rgb8(),
    )
    .map_err(|e| Error::input(format!("SSIM: {e}")))?
    .score;
    Ok(ImageError {
        rmse,
        max_abs,
        psnr: -20.0 * rmse.log10(),
        ssim,
    })
}
