//! The ray caster on the GPU: a scene becomes a pipeline specialised to it
//! (voxel format, N, correction, projection), its resources, and frames.

use std::io::Cursor;

use super::{Gpu, Pipeline, TableImage, VolumeImage};
use crate::camera::Projection;
use crate::correction::MAX_OVERSAMPLE;
use crate::image::Image;
use crate::params::RaycastParams;
use crate::scene::Scene;
use crate::volume::VoxelType;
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
    /// CORRECTION: `Correction::shader_code`.
    Correction = 3,
    /// PERSPECTIVE: 0 orthographic, 1 perspective.
    Perspective = 4,
}

/// Workgroup shape (pixels). 8x8 is a common good default on GPUs and on
/// lavapipe (whose subgroups are 8 wide).
pub const WORKGROUP: [u32; 2] = [8, 8];

/// The SPIR-V of the ray caster for a voxel type (compiled and validated by build.rs).
/// Keep in sync with build.rs (VARIANTS).
pub fn shader_for(voxel_type: VoxelType) -> Result<Vec<u32>> {
    let bytes: &[u8] = match voxel_type {
        VoxelType::U8 => include_bytes!(concat!(env!("OUT_DIR"), "/raycast_r8.spv")),
        VoxelType::U16 => include_bytes!(concat!(env!("OUT_DIR"), "/raycast_r16.spv")),
        VoxelType::I8 => include_bytes!(concat!(env!("OUT_DIR"), "/raycast_r8_snorm.spv")),
        VoxelType::I16 => include_bytes!(concat!(env!("OUT_DIR"), "/raycast_r16_snorm.spv")),
        VoxelType::F32 => include_bytes!(concat!(env!("OUT_DIR"), "/raycast_r32f.spv")),
    };
    ash::util::read_spv(&mut Cursor::new(bytes))
        .map_err(|e| Error::input(format!("embedded SPIR-V is malformed: {e}")))
}

/// The specialization constants of a scene's pipeline.
pub fn spec_constants(scene: &Scene) -> Vec<(u32, u32)> {
    let perspective = scene.camera.projection == Projection::Perspective;
    vec![
        (SpecId::WorkgroupX as u32, WORKGROUP[0]),
        (SpecId::WorkgroupY as u32, WORKGROUP[1]),
        (SpecId::Oversample as u32, scene.sampling.oversample),
        (
            SpecId::Correction as u32,
            scene.sampling.correction.shader_code(),
        ),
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
            &shader_for(volume.voxel_type())?,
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
