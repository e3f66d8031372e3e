//! The GPU of the tests, for the library's unit tests and the integration
//! tests (`tests/`) alike: one definition of how a test gets its device and
//! of how it fails on validation errors. Not part of the API (hidden from the
//! docs); it panics rather than returning errors, because a test that cannot
//! get what it needs must fail, not skip.

use crate::gpu::{Gpu, GpuOptions, Validation};

/// The first Vulkan device with the Khronos validation layer required. A
/// missing device, loader or layer fails the test with the reason: CI's
/// lavapipe and layer are installed by `scripts/setup.sh`, so their absence is
/// a broken machine, never a pass.
#[track_caller]
pub fn gpu() -> Gpu {
    let options = GpuOptions {
        device: None,
        validation: Validation::Required,
    };
    let gpu = match Gpu::new(&options) {
        Ok(gpu) => gpu,
        Err(e) => panic!(
            "GPU tests need a Vulkan device and the validation layer \
             (bash scripts/setup.sh installs lavapipe and the layer): {e}"
        ),
    };
    assert!(
        gpu.validation_enabled(),
        "validation was required but is not active"
    );
    gpu
}

/// Fails the test if the validation layer reported an error on `gpu` since
/// its creation or the last call (the call drains them).
#[track_caller]
pub fn assert_no_validation_errors(gpu: &Gpu) {
    assert_no_errors_in(&gpu.take_validation_errors());
}

/// Fails the test if `errors` holds a validation error: for a log read after
/// its [`Gpu`] is gone (errors at teardown).
#[track_caller]
pub fn assert_no_errors_in(errors: &[String]) {
    assert!(errors.is_empty(), "Vulkan validation errors: {errors:#?}");
}
