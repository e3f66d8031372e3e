//! The GPU of the tests, for the library's unit tests and the integration
//! tests (`tests/`) alike: one definition of how a test gets its device and
//! of how it fails on validation errors. Not part of the API (hidden from the
//! docs); it panics rather than returning errors, because a test that cannot
//! get what it needs must fail, not skip.

use std::io::Write;
use std::sync::Once;

use crate::gpu::{Gpu, GpuOptions, Validation};

/// The validation the tests ask for: required where `VOXCAST_VALIDATION=1`
/// (CI sets it: `.ci/run`), else on where the layer is installed. A stock GPU
/// machine has no layer; its tests still run, and say so once.
pub fn validation() -> Validation {
    match GpuOptions::from_env().validation {
        Validation::Required => Validation::Required,
        _ => Validation::Auto,
    }
}

/// The first Vulkan device (discrete first), with validation as
/// [`validation`] says. A missing device or loader fails the test with the
/// reason, as does a missing layer where validation is required: CI's
/// lavapipe and layer are installed by `scripts/setup.sh`, so their absence
/// there is a broken machine, never a pass.
#[track_caller]
pub fn gpu() -> Gpu {
    let options = GpuOptions {
        device: None,
        validation: validation(),
        ..Default::default()
    };
    let gpu = match Gpu::new(&options) {
        Ok(gpu) => gpu,
        Err(e) => panic!(
            "GPU tests need a Vulkan device (bash scripts/setup.sh installs lavapipe and \
             the validation layer): {e}"
        ),
    };
    if !gpu.validation_enabled() {
        static SAID: Once = Once::new();
        // Straight to stderr: the test harness captures `eprintln!`.
        SAID.call_once(|| {
            let _ = writeln!(
                std::io::stderr(),
                "voxcast tests: validation is off (VK_LAYER_KHRONOS_validation is not \
                 installed); VOXCAST_VALIDATION=1 requires it"
            );
        });
    }
    gpu
}

/// Fails the test if the validation layer reported an error on `gpu` since
/// its creation or the last call (the call drains them). Without the layer
/// there is nothing to check.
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
