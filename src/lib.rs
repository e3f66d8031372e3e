//! voxcast: a headless volume ray caster on Vulkan, built around Lee &
//! Newman's opacity correction for oversampled ray casting, with a CPU
//! reference that every GPU result can be checked against.
//!
//! A [`Scene`] (volume, transfer function, camera, sampling plan) renders on
//! the GPU with [`gpu::raycast::render`] or on the CPU with [`cpu::render`];
//! [`metrics::difference`] compares the two.

pub mod adaptive;
pub mod camera;
pub mod compare;
pub mod composite;
pub mod correction;
pub mod correction_bench;
pub mod cpu;
pub mod error;
pub mod fit_error;
pub mod gpu;
pub mod gpu_check;
pub mod gradient_opacity;
pub mod image;
pub mod metrics;
pub mod params;
pub mod paraview;
pub mod partition;
pub mod preintegration;
pub mod report;
pub mod scene;
pub mod scene_file;
pub mod shader;
pub mod shader_cache;
pub mod skip;
pub mod study;
#[doc(hidden)]
pub mod testing;
pub mod transfer;
pub mod volume;

pub use camera::{Camera, Projection};
pub use correction::Correction;
pub use error::{Error, Result};
pub use image::Image;
pub use scene::{Blend, Interpolation, Lighting, Sampling, Scene, Settings};
pub use transfer::TransferFunction;
pub use volume::{Volume, VoxelType, Voxels};
