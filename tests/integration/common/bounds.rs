//! The bounds on GPU images against the f32 CPU reference that several test
//! files hold, each defined once with its reason. A bound that belongs to one
//! test stays beside it.

use voxcast::compare::{FrameBound, ImageBound};
use voxcast::gpu::Gpu;
use voxcast::metrics::difference;
use voxcast::Image;

/// The foundation's image bar for any device (`voxcast::compare::ANY_DEVICE`).
pub const ANY_DEVICE: ImageBound = voxcast::compare::ANY_DEVICE.image;

/// The bar on lavapipe, which rounds like the CPU except in pow, sqrt,
/// division and UNORM conversion: measured worst cases 2.3e-6 (max, uint16
/// perspective N=32 pow) and 7.1e-8 (mean, float32 orthographic N=32 pow)
/// over gpu_matches_cpu's matrix (docs/tests.md); these bounds leave 4-14x
/// headroom.
pub const LAVAPIPE: ImageBound = ImageBound {
    max_abs: 1e-5,
    mean_abs: 1e-6,
};

/// The image bar for `gpu`: lavapipe's on lavapipe, the foundation's elsewhere.
pub fn gpu_against_cpu(gpu: &Gpu) -> ImageBound {
    frame_bound(gpu).image
}

/// The frame bar for `gpu`: on lavapipe, which computes the CPU's ray
/// geometry bit for bit, no pixel may take another number of samples and
/// the image bar is lavapipe's; elsewhere `voxcast::compare::ANY_DEVICE`.
pub fn frame_bound(gpu: &Gpu) -> FrameBound {
    if super::is_lavapipe(gpu) {
        FrameBound {
            image: LAVAPIPE,
            count_mismatch_share: 0.0,
        }
    } else {
        voxcast::compare::ANY_DEVICE
    }
}

/// polyfit against exact at N = 2, in f32 (an image's channels or a
/// segment's opacity): F is quadratic there, so the fit is exact and the two
/// differ by rounding only.
pub const QUADRATIC_FIT_F32: f64 = 1e-5;

/// Two GPU images of one scene from two shader modules (with and without
/// skipping): lavapipe compiles both alike, so they agree bit for bit;
/// another device may contract each module's arithmetic outside the precise
/// geometry differently, so they agree within the any-device bound.
#[track_caller]
pub fn assert_same_image_across_modules(gpu: &Gpu, a: &Image, b: &Image, label: &str) {
    if super::is_lavapipe(gpu) {
        assert_eq!(a.pixels, b.pixels, "{label}");
    } else {
        let diff = difference(a, b).unwrap();
        assert!(ANY_DEVICE.admits(&diff), "{label}: {diff:?}");
    }
}
