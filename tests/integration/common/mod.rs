//! The integration tests' harness: the GPU, the bounds GPU images are held
//! to, the scenes, and test files written on the fly.

pub mod bounds;
pub mod files;
pub mod scenes;

pub use scenes::scene;

use voxcast::gpu::Gpu;

/// The library's test GPU and validation check, shared with its unit tests.
pub use voxcast::testing::{assert_no_validation_errors, gpu};

/// True on Mesa's lavapipe, where the shader's arithmetic is IEEE and unfused.
pub fn is_lavapipe(gpu: &Gpu) -> bool {
    gpu.info().name.starts_with("llvmpipe")
}
