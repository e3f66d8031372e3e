//! The bounds on GPU images against the f32 CPU reference that several test
//! files hold, each defined once with its reason. A bound that belongs to one
//! test stays beside it.

use voxcast::gpu::Gpu;
use voxcast::metrics::Difference;

/// Bounds on the per-channel |GPU - CPU| of an image: the largest, and the
/// largest channel mean.
#[derive(Debug, Clone, Copy)]
pub struct ImageBound {
    pub max_abs: f64,
    pub mean_abs: f64,
}

impl ImageBound {
    /// Whether `diff` lies within both bounds (a NaN does not).
    pub fn admits(&self, diff: &Difference) -> bool {
        diff.max() <= self.max_abs && diff.mean() <= self.mean_abs
    }
}

/// The foundation's bar for any device: real GPUs may fuse multiply-adds and
/// approximate pow, sqrt and division.
pub const ANY_DEVICE: ImageBound = ImageBound {
    max_abs: 1e-3,
    mean_abs: 1e-5,
};

/// The bar on lavapipe, which rounds like the CPU except in pow, sqrt,
/// division and UNORM conversion: measured worst cases 1.6e-6 (max, uint16
/// perspective N=16 pow) and 5.9e-8 (mean, uint16 orthographic N=16 pow) over
/// gpu_matches_cpu's matrix; these bounds leave 6-17x headroom.
pub const LAVAPIPE: ImageBound = ImageBound {
    max_abs: 1e-5,
    mean_abs: 1e-6,
};

/// The bar for `gpu`: lavapipe's on lavapipe, the foundation's elsewhere.
pub fn gpu_against_cpu(gpu: &Gpu) -> ImageBound {
    if super::is_lavapipe(gpu) {
        LAVAPIPE
    } else {
        ANY_DEVICE
    }
}

/// polyfit against exact at N = 2, in f32 (an image's channels or a
/// segment's opacity): F is quadratic there, so the fit is exact and the two
/// differ by rounding only.
pub const QUADRATIC_FIT_F32: f64 = 1e-5;
