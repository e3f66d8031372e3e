//! The integration tests' harness: the GPU, the bounds GPU images are held
//! to, the scenes, and test files written on the fly.

pub mod bounds;
pub mod files;
pub mod scenes;

pub use scenes::scene;

use voxcast::gpu::raycast::GpuFrame;
use voxcast::gpu::Gpu;
use voxcast::gpu_check::Section;

/// The library's test GPU and validation check, shared with its unit tests.
pub use voxcast::testing::{assert_no_validation_errors, gpu};

/// True on Mesa's lavapipe, where the shader's arithmetic is IEEE and unfused.
pub fn is_lavapipe(gpu: &Gpu) -> bool {
    gpu.info().name.starts_with("llvmpipe")
}

/// A check section that ran all its `cases`, over some pixels, and passed
/// without a validation error.
pub fn assert_section_passed(gpu: &Gpu, section: &Section, cases: usize) {
    assert!(section.passed(), "{:#?}", section.failures);
    assert_eq!(section.cases, cases);
    assert!(section.pixels > 0);
    assert_no_validation_errors(gpu);
}

/// Two frames that must be the same frame: every pixel bit for bit, and
/// every pixel's sample count.
pub fn assert_same_frame(a: &GpuFrame, b: &GpuFrame, label: &str) {
    assert_eq!(a.image.pixels, b.image.pixels, "{label}");
    assert_eq!(a.sample_counts, b.sample_counts, "{label}");
}
