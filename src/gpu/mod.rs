//! The Vulkan compute backend: device setup, volume, table and empty-space
//! upload, frames as one compute dispatch per tile (large images are split
//! into several submissions) with one readback and GPU timing; generic storage-buffer
//! kernels (`Gpu::kernel`, `Gpu::run_kernel`) for shader test benches and utilities.
//!
//! Ownership: every handle holds an `Arc` to the device owner (`context::Context`),
//! so nothing outlives the device; the owner waits for the device to go idle and
//! then destroys device, messenger and instance, in that order.

pub mod raycast;

mod context;
mod dispatch;
mod kernel;
mod pipeline;
mod resources;
#[cfg(test)]
mod tests;

use std::sync::{Arc, Mutex};

use ash::vk;

use crate::skip::screen_rect::PixelRect;
use crate::volume::VoxelType;
use crate::{Error, Result};
use context::Context;
use dispatch::{Commands, Targets};
pub use kernel::{Kernel, KernelOutput};
pub use pipeline::Pipeline;
use resources::Image;

/// Whether to enable the Khronos validation layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Validation {
    /// Enable VK_LAYER_KHRONOS_validation when the layer is installed.
    #[default]
    Auto,
    /// Enable it, or fail with `Error::Unsupported` if it is not installed.
    Required,
    /// Never enable it.
    Off,
}

/// Picks a device instead of the automatic choice.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceSelector {
    /// The device's index in `list_devices()`.
    Index(usize),
    /// The first device whose name contains this, ignoring case.
    Name(String),
}

/// How to set up the GPU.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct GpuOptions {
    /// The device to use; `None` prefers discrete, integrated, virtual, CPU, other.
    pub device: Option<DeviceSelector>,
    /// Validation layer use.
    pub validation: Validation,
}

impl GpuOptions {
    /// Automatic device choice; validation from `VOXCAST_VALIDATION`
    /// (1: required, 0: off, unset: auto; anything else: auto, with a warning).
    pub fn from_env() -> Self {
        GpuOptions {
            device: None,
            validation: Validation::from_var(std::env::var("VOXCAST_VALIDATION")),
        }
    }
}

impl Validation {
    /// Parses the value of `VOXCAST_VALIDATION` (see `GpuOptions::from_env`).
    fn from_var(value: std::result::Result<String, std::env::VarError>) -> Self {
        match value.as_deref() {
            Ok("1") => Validation::Required,
            Ok("0") => Validation::Off,
            Err(std::env::VarError::NotPresent) => Validation::Auto,
            Ok(other) => {
                eprintln!(
                    "voxcast: warning: VOXCAST_VALIDATION={other:?} is not 0 or 1; using auto"
                );
                Validation::Auto
            }
            Err(_) => {
                eprintln!("voxcast: warning: VOXCAST_VALIDATION is not valid UTF-8; using auto");
                Validation::Auto
            }
        }
    }
}

/// A Vulkan physical device, as reported by the driver.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceInfo {
    /// Position in the loader's device list (what `DeviceSelector::Index` means).
    pub index: usize,
    /// deviceName, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)".
    pub name: String,
    /// "discrete", "integrated", "virtual", "cpu" or "other".
    pub device_type: String,
    /// VkPhysicalDeviceDriverProperties::driverName; empty when unavailable.
    pub driver_name: String,
    /// VkPhysicalDeviceDriverProperties::driverInfo; empty when unavailable.
    pub driver_info: String,
    /// The device's Vulkan version, e.g. "1.3.230".
    pub api_version: String,
    /// PCI vendor id (0x10de NVIDIA, 0x10005 Mesa).
    pub vendor_id: u32,
    /// Vendor-specific device id.
    pub device_id: u32,
}

/// All Vulkan devices, in loader order. Creates only an instance (no validation).
pub fn list_devices() -> Result<Vec<DeviceInfo>> {
    let instance = context::Instance::new(&Validation::Off)?;
    Ok(instance.candidates()?.into_iter().map(|c| c.info).collect())
}

/// A 3D volume on the device (binding 0), ready for `Gpu::dispatch`.
pub struct VolumeImage {
    image: Image,
    voxel_type: VoxelType,
}

impl VolumeImage {
    /// Device memory the image occupies.
    pub fn device_bytes(&self) -> u64 {
        self.image.device_bytes
    }
    /// Voxels along x, y, z.
    pub fn dims(&self) -> [u32; 3] {
        let e = self.image.extent;
        [e.width, e.height, e.depth]
    }
    /// The voxel type it was uploaded as.
    pub fn voxel_type(&self) -> VoxelType {
        self.voxel_type
    }
}

/// A transfer-function table on the device (binding 1).
pub struct TableImage {
    image: Image,
}

impl TableImage {
    /// Device memory the image occupies.
    pub fn device_bytes(&self) -> u64 {
        self.image.device_bytes
    }
    /// Number of entries.
    pub fn len(&self) -> usize {
        self.image.extent.width as usize
    }
    /// Always false (tables have at least two entries); for clippy's `len_without_is_empty`.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The empty-space grid on the device (binding 5), for empty-space
/// skipping: a 3D R8_UINT image, one texel per brick holding its distance to
/// the nearest occupied brick (`crate::skip::bricks::EmptySpace::distances`). An
/// image rather than a storage buffer: lavapipe's image loads are much
/// cheaper than its indexed buffer loads.
pub struct EmptySpaceImage {
    image: Image,
}

impl EmptySpaceImage {
    /// Device memory the image occupies.
    pub fn device_bytes(&self) -> u64 {
        self.image.device_bytes
    }
    /// Bricks along x, y, z.
    pub fn dims(&self) -> [u32; 3] {
        let e = self.image.extent;
        [e.width, e.height, e.depth]
    }
}

/// The clear-cell bits on the device (binding 6), for empty-space skipping:
/// a 3D R32_UINT image of 4x4x2 cells per texel
/// (`crate::skip::clear_cells::ClearCells::words`).
pub struct ClearCellsImage {
    image: Image,
}

impl ClearCellsImage {
    /// Device memory the image occupies.
    pub fn device_bytes(&self) -> u64 {
        self.image.device_bytes
    }
    /// Words along x, y, z.
    pub fn dims(&self) -> [u32; 3] {
        let e = self.image.extent;
        [e.width, e.height, e.depth]
    }
}

/// What a ray-caster frame binds besides its targets.
#[derive(Clone, Copy)]
pub struct FrameInputs<'a> {
    /// Binding 0.
    pub volume: &'a VolumeImage,
    /// Binding 1.
    pub table: &'a TableImage,
    /// Binding 5, which pipelines with SKIP_EMPTY read; `None` leaves it
    /// unwritten (for pipelines without, which do not declare it).
    pub empty_space: Option<&'a EmptySpaceImage>,
    /// Binding 6, which pipelines with SKIP_EMPTY read; `None` leaves it
    /// unwritten.
    pub clear_cells: Option<&'a ClearCellsImage>,
}

/// How `Gpu::dispatch_tiled` renders a frame. The image is the same for any
/// `tile_rows` and `permute_rows`, and for any `rect` that holds every pixel
/// whose value differs from `fill` or whose sample count is not 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramePlan {
    /// Rows per submission, rounded up to a multiple of the workgroup height.
    pub tile_rows: u32,
    /// Spread each run of workgroup ids over its band (see
    /// `shaders/raycast.comp`, `main`): only the order in which the device
    /// renders the workgroups changes.
    pub permute_rows: bool,
    /// The pixels the shader renders (`screen_rect::occupied_rect`).
    pub rect: PixelRect,
    /// The value of every other pixel (their sample counts are 0); used only
    /// where `rect` is not the whole image.
    pub fill: [f32; 4],
}

impl FramePlan {
    /// The whole image of `size` pixels in one submission, rows permuted.
    pub fn whole(size: [u32; 2]) -> Self {
        FramePlan {
            tile_rows: size[1],
            permute_rows: true,
            rect: PixelRect::full(size),
            fill: [0.0; 4],
        }
    }
}

/// One rendered frame, read back to the host.
#[derive(Debug, Clone)]
pub struct Frame {
    /// RGBA, row-major, y down, width * height.
    pub pixels: Vec<[f32; 4]>,
    /// Samples taken per pixel, width * height.
    pub sample_counts: Vec<u32>,
    /// Dispatch time from GPU timestamps, summed over the tiles; None if the
    /// queue has none.
    pub gpu_ms: Option<f64>,
    /// Device memory of everything the frame used: volume, table, empty space,
    /// output image, sample-count, uniform and readback buffers.
    pub device_bytes: u64,
    /// Submissions (tiles) the frame took.
    pub tiles: u32,
}

/// A Vulkan device with a compute queue, ready to upload and render.
pub struct Gpu {
    /// Submission state and the cached frame targets; one frame at a time.
    state: Mutex<(Commands, Option<Targets>)>,
    ctx: Arc<Context>,
}

impl Gpu {
    /// Creates the instance (with validation per `options`), picks the device and
    /// creates it. Prints nothing; report the choice from `info()`.
    pub fn new(options: &GpuOptions) -> Result<Gpu> {
        let ctx = Arc::new(Context::new(options)?);
        let commands = Commands::new(&ctx)?;
        Ok(Gpu {
            state: Mutex::new((commands, None)),
            ctx,
        })
    }

    /// The chosen device.
    pub fn info(&self) -> &DeviceInfo {
        &self.ctx.info
    }

    /// Whether the validation layer and its messenger are active.
    pub fn validation_enabled(&self) -> bool {
        self.ctx.instance.validation_enabled()
    }

    /// All ERROR-severity validation messages recorded since the last call (drains them).
    pub fn take_validation_errors(&self) -> Vec<String> {
        self.ctx.instance.take_errors()
    }

    fn state(&self) -> std::sync::MutexGuard<'_, (Commands, Option<Targets>)> {
        // A panic while holding the lock leaves nothing half-done on the device side.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The error log itself, which outlives the Gpu (to check teardown in tests).
    #[cfg(test)]
    fn error_log(&self) -> Arc<Mutex<Vec<String>>> {
        self.ctx.instance.errors.clone()
    }

    /// Uploads a volume: `bytes` x-fastest, tightly packed, little-endian,
    /// dims product * voxel size long. Becomes R8_UNORM / R16_UNORM / R32_SFLOAT.
    pub fn upload_volume(
        &self,
        dims: [u32; 3],
        voxel_type: VoxelType,
        bytes: &[u8],
    ) -> Result<VolumeImage> {
        let [x, y, z] = dims;
        if dims.contains(&0) {
            return Err(Error::input(format!(
                "volume dims {x}x{y}x{z} have a zero side"
            )));
        }
        let expected = (x as u64)
            .checked_mul(y as u64)
            .and_then(|n| n.checked_mul(z as u64))
            .and_then(|n| n.checked_mul(voxel_type.size() as u64))
            .ok_or_else(|| Error::input(format!("volume dims {x}x{y}x{z} overflow")))?;
        let max = self.ctx.limits.max_image_dimension3_d;
        if x.max(y).max(z) > max {
            return Err(Error::Unsupported(format!(
                "volume {x}x{y}x{z} exceeds maxImageDimension3D {max}"
            )));
        }
        if bytes.len() as u64 != expected {
            return Err(Error::input(format!(
                "volume {x}x{y}x{z} of {voxel_type:?} needs {expected} bytes, got {}",
                bytes.len()
            )));
        }
        let format = match voxel_type {
            VoxelType::U8 => vk::Format::R8_UNORM,
            VoxelType::U16 => vk::Format::R16_UNORM,
            VoxelType::I8 => vk::Format::R8_SNORM,
            VoxelType::I16 => vk::Format::R16_SNORM,
            VoxelType::F32 => vk::Format::R32_SFLOAT,
        };
        if voxel_type != VoxelType::F32 && !self.ctx.extended_formats {
            return Err(Error::Unsupported(format!(
                "{voxel_type:?} volumes need shaderStorageImageExtendedFormats"
            )));
        }
        let extent = vk::Extent3D {
            width: x,
            height: y,
            depth: z,
        };
        let image = self.upload_image(vk::ImageType::TYPE_3D, format, extent, bytes, "volume")?;
        Ok(VolumeImage { image, voxel_type })
    }

    /// Uploads an empty-space grid: `distances` x-fastest, one byte per brick
    /// of a grid of `dims` bricks.
    pub fn upload_empty_space(&self, dims: [u32; 3], distances: &[u8]) -> Result<EmptySpaceImage> {
        let what = "empty-space grid";
        let image =
            self.upload_grid(dims, vk::Format::R8_UINT, distances.len(), distances, what)?;
        Ok(EmptySpaceImage { image })
    }

    /// Overwrites an empty-space grid of the same size (a new transfer function).
    pub fn update_empty_space(&self, grid: &EmptySpaceImage, distances: &[u8]) -> Result<()> {
        self.update_grid(&grid.image, distances.len(), distances, "empty-space grid")
    }

    /// Uploads clear-cell bits: `words` x-fastest, a grid of `dims` words.
    pub fn upload_clear_cells(&self, dims: [u32; 3], words: &[u32]) -> Result<ClearCellsImage> {
        let (format, bytes) = (vk::Format::R32_UINT, bytemuck::cast_slice(words));
        let image = self.upload_grid(dims, format, words.len(), bytes, "clear-cell bits")?;
        Ok(ClearCellsImage { image })
    }

    /// Overwrites clear-cell bits of the same size (a new transfer function).
    pub fn update_clear_cells(&self, cells: &ClearCellsImage, words: &[u32]) -> Result<()> {
        let bytes = bytemuck::cast_slice(words);
        self.update_grid(&cells.image, words.len(), bytes, "clear-cell bits")
    }

    /// Uploads a 3D grid of `dims` texels of `format`, the `texels` of
    /// `bytes` x-fastest: one for every cell of the grid, within
    /// maxImageDimension3D.
    fn upload_grid(
        &self,
        dims: [u32; 3],
        format: vk::Format,
        texels: usize,
        bytes: &[u8],
        what: &str,
    ) -> Result<Image> {
        let count = dims.iter().map(|&d| d as u64).product::<u64>();
        if count == 0 || count != texels as u64 {
            return Err(Error::input(format!(
                "a {what} of {dims:?} needs {count} texels, got {texels}"
            )));
        }
        let max = self.ctx.limits.max_image_dimension3_d;
        if dims.iter().any(|&d| d > max) {
            return Err(Error::Unsupported(format!(
                "{what} {dims:?} exceeds maxImageDimension3D {max}"
            )));
        }
        let extent = vk::Extent3D {
            width: dims[0],
            height: dims[1],
            depth: dims[2],
        };
        self.upload_image(vk::ImageType::TYPE_3D, format, extent, bytes, what)
    }

    /// Overwrites a grid `upload_grid` made with as many texels.
    fn update_grid(&self, image: &Image, texels: usize, bytes: &[u8], what: &str) -> Result<()> {
        let e = image.extent;
        let count = [e.width, e.height, e.depth]
            .iter()
            .map(|&d| d as usize)
            .product::<usize>();
        if texels != count {
            return Err(Error::input(format!(
                "{texels} texels for a {what} of {count}"
            )));
        }
        resources::upload(&self.ctx, &mut self.state().0, image, bytes, what)
    }

    /// Uploads a transfer-function table (at least 2 RGBA entries) as a 1D RGBA32F image.
    pub fn upload_table(&self, table: &[[f32; 4]]) -> Result<TableImage> {
        if table.len() < 2 {
            return Err(Error::input(format!(
                "a table needs at least 2 entries, got {}",
                table.len()
            )));
        }
        let max = self.ctx.limits.max_image_dimension1_d;
        let width = u32::try_from(table.len()).unwrap_or(u32::MAX);
        if width > max {
            return Err(Error::Unsupported(format!(
                "table of {} entries exceeds maxImageDimension1D {max}",
                table.len()
            )));
        }
        let extent = vk::Extent3D {
            width,
            height: 1,
            depth: 1,
        };
        let format = vk::Format::R32G32B32A32_SFLOAT;
        let bytes = bytemuck::cast_slice(table);
        let image = self.upload_image(vk::ImageType::TYPE_1D, format, extent, bytes, "table")?;
        Ok(TableImage { image })
    }

    fn upload_image(
        &self,
        ty: vk::ImageType,
        format: vk::Format,
        extent: vk::Extent3D,
        bytes: &[u8],
        what: &str,
    ) -> Result<Image> {
        let features = vk::FormatFeatureFlags::STORAGE_IMAGE | vk::FormatFeatureFlags::TRANSFER_DST;
        self.ctx.check_format(format, features, what)?;
        let usage = vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::TRANSFER_DST;
        let image = Image::new(&self.ctx, ty, format, extent, usage, what)?;
        resources::upload(&self.ctx, &mut self.state().0, &image, bytes, what)?;
        Ok(image)
    }

    /// Creates a compute pipeline. `spec` holds (constant_id, 32-bit value) pairs; the
    /// shader uses local_size_x_id = 0 and local_size_y_id = 1, and the caller passes
    /// those two ids in `spec` too (they are added from `workgroup` if missing, and
    /// must agree with it).
    pub fn pipeline(
        &self,
        spirv: &[u32],
        spec: &[(u32, u32)],
        workgroup: [u32; 2],
    ) -> Result<Pipeline> {
        Pipeline::new(&self.ctx, spirv, spec, workgroup)
    }

    /// One frame in one submission: binds everything (no empty-space grid),
    /// dispatches ceil(w/wx) x ceil(h/wy) workgroups, reads back. The output
    /// image and buffers are kept for the next frame of the same size.
    pub fn dispatch(
        &self,
        pipeline: &Pipeline,
        volume: &VolumeImage,
        table: &TableImage,
        uniforms: &[u8],
        size: [u32; 2],
    ) -> Result<Frame> {
        let inputs = FrameInputs {
            volume,
            table,
            empty_space: None,
            clear_cells: None,
        };
        self.dispatch_tiled(pipeline, inputs, uniforms, size, FramePlan::whole(size))
    }

    /// One frame as `plan` says: its rectangle of pixels split into bands of
    /// rows, each dispatched in a submission of its own (with a fence the
    /// host waits for), so that no submission runs long; the pixels outside
    /// the rectangle cleared; the image read back once, after the last.
    pub fn dispatch_tiled(
        &self,
        pipeline: &Pipeline,
        inputs: FrameInputs,
        uniforms: &[u8],
        size: [u32; 2],
        plan: FramePlan,
    ) -> Result<Frame> {
        let mut ours = vec![
            pipeline.ctx(),
            inputs.volume.image.ctx(),
            inputs.table.image.ctx(),
        ];
        if let Some(e) = inputs.empty_space {
            ours.push(e.image.ctx());
        }
        if let Some(c) = inputs.clear_cells {
            ours.push(c.image.ctx());
        }
        if !ours.iter().all(|c| Arc::ptr_eq(c, &self.ctx)) {
            return Err(Error::input(
                "pipeline, volume, table, empty-space grid and clear-cell bits must come from this Gpu",
            ));
        }
        let (commands, targets) = &mut *self.state();
        dispatch::frame(commands, targets, pipeline, inputs, uniforms, size, plan)
    }
}
