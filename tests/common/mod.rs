//! Shared set-up for the integration tests.
#![allow(dead_code, unused_imports)] // each test binary uses a different part of this module

pub mod bounds;
pub mod scenes;

pub use scenes::scene;

use voxcast::gpu::Gpu;

/// The library's test GPU and validation check, shared with its unit tests.
pub use voxcast::testing::{assert_no_validation_errors, gpu};

/// The oversampling factors the foundation's tests cover.
pub const FACTORS: [u32; 6] = [1, 2, 3, 5, 8, 16];

/// True on Mesa's lavapipe, where the shader's arithmetic is IEEE and unfused.
pub fn is_lavapipe(gpu: &Gpu) -> bool {
    gpu.info().name.starts_with("llvmpipe")
}
