//! The ray caster on the GPU: a scene becomes a pipeline specialised to it
//! (a module compiled for its voxel format, correction, lighting and jitter;
//! specialization constants for N and the projection), its resources, and frames.

use super::{Gpu, Pipeline, TableImage, VolumeImage};
use crate::camera::Projection;
use crate::correction::MAX_OVERSAMPLE;
use crate::image::Image;
use crate::params::RaycastParams;
use crate::scene::Scene;
use crate::shader::{self, RaycastVariant};
use crate::{Error, Result};

/// Specialization-constant ids. Keep in sync with shaders/raycast.comp.
#[derive(Debug, Clone, Copy)]
#[repr(u32)]
pub enum SpecId {
    /// local_size_x_id.
    WorkgroupX = 0,
    /// local_size_y_id.
    WorkgroupY = 1,
    /// OVERSAMPLE: N.
    Oversample = 2,
    /// PERSPECTIVE: 0 orthographic, 1 perspective.
    Perspective = 4,
}

/// Workgroup shape (pixels). 8x8 is a common good default on GPUs and on
/// lavapipe (whose subgroups are 8 wide).
pub const WORKGROUP: [u32; 2] = [8, 8];

/// The module a scene needs: only the features it uses are compiled in.
pub fn variant(scene: &Scene) -> RaycastVariant {
    RaycastVariant {
        voxel_type: scene.volume.voxel_type(),
        correction: scene.sampling.correction,
        lighting: scene.lighting.is_some(),
        jitter: scene.sampling.jitter.is_some(),
    }
}

/// The specialization constants of a scene's pipeline.
pub fn spec_constants(scene: &Scene) -> Vec<(u32, u32)> {
    let perspective = scene.camera.projection == Projection::Perspective;
    vec![
        (SpecId::WorkgroupX as u32, WORKGROUP[0]),
        (SpecId::WorkgroupY as u32, WORKGROUP[1]),
        (SpecId::Oversample as u32, scene.sampling.oversample),
        (SpecId::Perspective as u32, perspective as u32),
    ]
}

/// A GPU frame: the image, the samples per pixel, the GPU time and memory.
#[derive(Debug, Clone)]
pub struct GpuFrame {
    /// The image.
    pub image: Image,
    /// Samples per pixel, row-major.
    pub sample_counts: Vec<u32>,
    /// Dispatch time from timestamp queries, when the queue has them.
    pub gpu_ms: Option<f64>,
    /// Device memory used by the frame's resources.
    pub device_bytes: u64,
}

/// A scene uploaded and compiled, ready to render any number of frames.
pub struct PreparedScene {
    volume: VolumeImage,
    table: TableImage,
    pipeline: Pipeline,
    params: RaycastParams,
}

impl PreparedScene {
    /// Uploads the volume (in its native type) and the table, builds the pipeline.
    pub fn new(gpu: &Gpu, scene: &Scene) -> Result<Self> {
        let params = RaycastParams::new(scene)?;
        // The shader unrolls its sample loops N times (constant trip count):
        // beyond MAX_OVERSAMPLE the pipeline would take minutes to compile.
        // Larger N (converged references) is for the CPU renderer.
        if scene.sampling.oversample > MAX_OVERSAMPLE {
            return Err(Error::input(format!(
                "oversampling {} exceeds the GPU's {MAX_OVERSAMPLE} (larger N renders with --backend cpu or cpu-f64)",
                scene.sampling.oversample
            )));
        }
        let volume = &scene.volume;
        let volume_image = gpu.upload_volume(
            volume.dims(),
            volume.voxel_type(),
            &volume.voxels().to_le_bytes(),
        )?;
        let table = gpu.upload_table(&scene.table())?;
        let pipeline = gpu.pipeline(
            &shader::raycast(variant(scene))?,
            &spec_constants(scene),
            WORKGROUP,
        )?;
        Ok(PreparedScene {
            volume: volume_image,
            table,
            pipeline,
            params,
        })
    }

    /// Device memory the volume occupies (in its native voxel type).
    pub fn volume_bytes(&self) -> u64 {
        self.volume.device_bytes()
    }

    /// Renders one frame.
    pub fn frame(&self, gpu: &Gpu) -> Result<GpuFrame> {
        let size = self.params.image_size;
        let frame = gpu.dispatch(
            &self.pipeline,
            &self.volume,
            &self.table,
            bytemuck::bytes_of(&self.params),
            size,
        )?;
        Ok(GpuFrame {
            image: Image {
                width: size[0],
                height: size[1],
                pixels: frame.pixels,
            },
            sample_counts: frame.sample_counts,
            gpu_ms: frame.gpu_ms,
            device_bytes: frame.device_bytes,
        })
    }
}

/// Renders one frame of a scene on the GPU.
pub fn render(gpu: &Gpu, scene: &Scene) -> Result<GpuFrame> {
    PreparedScene::new(gpu, scene)?.frame(gpu)
}
