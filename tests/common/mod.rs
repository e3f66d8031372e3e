//! Shared set-up for the integration tests.
#![allow(dead_code)] // each test binary uses a different part of this module

pub mod bounds;

use voxcast::gpu::Gpu;
use voxcast::transfer::TransferFunction;
use voxcast::volume::marschner_lobb;
use voxcast::{Camera, Correction, Projection, Sampling, Scene, VoxelType};

/// The library's test GPU and validation check, shared with its unit tests.
pub use voxcast::testing::{assert_no_validation_errors, gpu};

/// The oversampling factors the foundation's tests cover.
pub const FACTORS: [u32; 6] = [1, 2, 3, 5, 8, 16];

/// True on Mesa's lavapipe, where the shader's arithmetic is IEEE and unfused.
pub fn is_lavapipe(gpu: &Gpu) -> bool {
    gpu.info().name.starts_with("llvmpipe")
}

/// A small Marschner-Lobb scene: 32^3 in the given voxel type, 61x47 pixels
/// (not a multiple of the 8x8 workgroup), a background that is not black.
pub fn scene(
    voxel_type: VoxelType,
    projection: Projection,
    oversample: u32,
    correction: Correction,
) -> Scene {
    let volume = marschner_lobb(32).unwrap().converted(voxel_type);
    let (lo, hi) = volume.voxels().range();
    let mut camera = Camera::orbit(volume.extent(), 30.0, 40.0, projection, 61, 47);
    camera.background = [0.1, 0.2, 0.3];
    Scene {
        transfer: TransferFunction::preset("rings", [lo, hi]).unwrap(),
        volume,
        camera,
        sampling: Sampling {
            oversample,
            correction,
            termination: 0.99,
            jitter: None,
            skip_empty: true,
        },
        lighting: None,
    }
}
