//! The Vulkan compute backend: device setup, volume, table and empty-space
//! upload, frames as one compute dispatch per tile (large images are split
//! into several submissions) with one readback and GPU timing; generic storage-buffer
//! kernels (`Gpu::kernel`, `Gpu::run_kernel`) for shader test benches and utilities.
//!
//! Ownership: every handle holds an `Arc` to the device owner (`context::Context`),
//! so nothing outlives the device; the owner waits for the device to go idle and
//! then destroys device, messenger and instance, in that order.
//!
//! Modules, each using only those after it (`module_graph` checks that there
//! is no cycle): `raycast` (scenes, on top of `Gpu`); this one (`Gpu`);
//! `frame` (the frame types and a frame's recording) and `kernel`;
//! `resources` (buffers, images, uploads); `commands` (submission, barriers,
//! timestamps); `pipeline` (the shader interfaces and pipelines); `context`
//! (instance and device); `options`.

pub mod bricked;
pub mod quads;
pub mod raycast;

mod commands;
mod context;
mod frame;
mod host_pages;
#[cfg(test)]
mod interface_tests;
mod kernel;
#[cfg(test)]
mod module_graph;
mod options;
mod pipeline;
mod resources;
#[cfg(test)]
mod tests;

use std::sync::{Arc, Mutex};

use ash::vk;

use crate::preintegration::IntervalTable;
use crate::scene::Interpolation;
use crate::volume::VoxelType;
use crate::{Error, Result};
use commands::Commands;
use context::Context;
pub use context::{
    automatic_choice, choose as choose_device, DeviceInfo, DeviceLimits, DEVICE_TYPE_PREFERENCE,
};
use frame::Targets;
pub use frame::{
    target_bytes, ClearCellsImage, EmptySpaceImage, Frame, FrameInputs, FramePlan, Pass,
    TableImage, VolumeImage,
};
pub use kernel::{Kernel, KernelOutput};
pub use options::{parse_timeout, DeviceSelector, GpuOptions, Validation, DEFAULT_FENCE_TIMEOUT};
pub use pipeline::{ExecutableStatistics, Pipeline};
use resources::{Image, Sampler};

/// `upload_image`'s usage beyond storage and transfer, for images the shader only loads.
const NO_MORE_USAGE: vk::ImageUsageFlags = vk::ImageUsageFlags::empty();

/// All Vulkan devices, in loader order. Creates only an instance (no validation).
pub fn list_devices() -> Result<Vec<DeviceInfo>> {
    let instance = context::Instance::new(&Validation::Off)?;
    Ok(instance.candidates()?.into_iter().map(|c| c.info).collect())
}

/// A Vulkan device with a compute queue, ready to upload and render.
pub struct Gpu {
    /// One submission (upload, frame or kernel run) at a time.
    state: Mutex<QueueState>,
    ctx: Arc<Context>,
}

/// What the submissions share, behind `Gpu`'s lock.
struct QueueState {
    commands: Commands,
    /// The last frame's output image and buffers, kept for the next frame
    /// of the same size.
    targets: Option<Targets>,
}

impl Gpu {
    /// Creates the instance (with validation per `options`), picks the device and
    /// creates it. Prints nothing; report the choice from `info()`.
    pub fn new(options: &GpuOptions) -> Result<Gpu> {
        let ctx = Arc::new(Context::new(options)?);
        let commands = Commands::new(&ctx)?;
        Ok(Gpu {
            state: Mutex::new(QueueState {
                commands,
                targets: None,
            }),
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

    fn state(&self) -> std::sync::MutexGuard<'_, QueueState> {
        // A panic while holding the lock leaves nothing half-done on the device side.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The error log itself, which outlives the Gpu (to check teardown in tests).
    #[cfg(test)]
    fn error_log(&self) -> Arc<Mutex<Vec<String>>> {
        self.ctx.instance.errors.clone()
    }

    /// Uploads a volume: `bytes` x-fastest, tightly packed, little-endian,
    /// dims product * voxel size long. Becomes an image of R8_UNORM, R16_UNORM,
    /// R8_SNORM, R16_SNORM or R32_SFLOAT texels, by `voxel_type`.
    pub fn upload_volume(
        &self,
        dims: [u32; 3],
        voxel_type: VoxelType,
        bytes: &[u8],
    ) -> Result<VolumeImage> {
        self.upload_volume_as(dims, voxel_type, bytes, Interpolation::Exact, false)
    }

    /// `upload_volume` for `interpolation`: `Hardware` makes the image a
    /// sampled one too, with a trilinear sampler (bindings 7 and 8), where
    /// the device filters the format linearly. With `quads` (exact
    /// interpolation only) its texels are quads (src/gpu/quads.rs).
    pub fn upload_volume_as(
        &self,
        dims: [u32; 3],
        voxel_type: VoxelType,
        bytes: &[u8],
        interpolation: Interpolation,
        quads: bool,
    ) -> Result<VolumeImage> {
        let expected = self.volume_shape(dims, voxel_type)?;
        if bytes.len() as u64 != expected {
            let [x, y, z] = dims;
            return Err(Error::input(format!(
                "volume {x}x{y}x{z} of {voxel_type:?} needs {expected} bytes, got {}",
                bytes.len()
            )));
        }
        let filled =
            self.upload_volume_in_slabs(dims, voxel_type, interpolation, quads, |upload| {
                upload.push(bytes)
            });
        filled.map(|(image, ())| image)
    }

    /// The bytes of a volume of `dims` voxels of `voxel_type`, or why it is
    /// none this device can hold in one image.
    fn volume_shape(&self, dims: [u32; 3], voxel_type: VoxelType) -> Result<u64> {
        let [x, y, z] = dims;
        if dims.contains(&0) {
            return Err(Error::input(format!(
                "volume dims {x}x{y}x{z} have a zero side"
            )));
        }
        let bytes = (x as u64)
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
        Ok(bytes)
    }

    /// `upload_volume_as` for voxels that arrive a slab of whole z slices at
    /// a time (a volume streamed from its source): `fill` pushes them into
    /// the upload, in order, through one bounded staging buffer, and must
    /// push every slice. Returns the image and what `fill` returned.
    pub fn upload_volume_in_slabs<T>(
        &self,
        dims: [u32; 3],
        voxel_type: VoxelType,
        interpolation: Interpolation,
        quads: bool,
        fill: impl FnOnce(&mut VolumeUpload) -> Result<T>,
    ) -> Result<(VolumeImage, T)> {
        let [x, y, z] = dims;
        self.volume_shape(dims, voxel_type)?;
        if quads && (interpolation == Interpolation::Hardware || !quads::holds_cells(dims)) {
            return Err(Error::input(
                "quad texels need exact interpolation and a volume of at least 2 voxels a side",
            ));
        }
        let format = pipeline::voxel_format(voxel_type, quads);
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
        let filtered = interpolation == Interpolation::Hardware;
        if filtered {
            use vk::FormatFeatureFlags as F;
            let what = "hardware interpolation of the volume";
            self.ctx.check_format(
                format,
                F::SAMPLED_IMAGE | F::SAMPLED_IMAGE_FILTER_LINEAR,
                what,
            )?;
        }
        let sampled = match filtered {
            true => vk::ImageUsageFlags::SAMPLED,
            false => vk::ImageUsageFlags::empty(),
        };
        let what = "volume";
        let image = self.upload_target(vk::ImageType::TYPE_3D, format, extent, what, sampled)?;
        let voxel_bytes = voxel_type.size();
        let texel_bytes = match quads {
            true => voxel_bytes as u64 * quads::VOXELS_PER_QUAD,
            false => voxel_bytes as u64,
        };
        let staging = resources::STAGING_BYTES;
        let slices =
            resources::SliceUpload::new(&self.ctx, &image, x as u64 * texel_bytes, what, staging)?;
        let slices = match quads {
            true => slices.packing_quads_of(voxel_bytes),
            false => slices,
        };
        let mut upload = VolumeUpload { gpu: self, slices };
        let filled = fill(&mut upload)?;
        let uploaded = upload.slices.filled();
        if uploaded != z {
            return Err(Error::input(format!(
                "volume {x}x{y}x{z}: {uploaded} of its {z} slices were uploaded"
            )));
        }
        drop(upload);
        let sampler = match filtered {
            true => Some(Sampler::trilinear(&self.ctx)?),
            false => None,
        };
        let image = VolumeImage {
            image,
            voxel_type,
            quads,
            sampler,
        };
        Ok((image, filled))
    }

    /// The device memory `upload_volume_as` takes for a volume of `dims`
    /// voxels of `voxel_type` with `interpolation`, and (with `skip_empty`)
    /// its empty-space grid of `brick_size` cells a brick and its clear-cell
    /// bits: the driver's figures, asked without allocating.
    pub fn volume_bytes(
        &self,
        dims: [u32; 3],
        voxel_type: VoxelType,
        interpolation: Interpolation,
        skip: Option<u32>,
    ) -> Result<u64> {
        let usage = vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::TRANSFER_DST;
        let extent = |[width, height, depth]: [u32; 3]| vk::Extent3D {
            width,
            height,
            depth,
        };
        let sampled = match interpolation {
            Interpolation::Hardware => vk::ImageUsageFlags::SAMPLED,
            Interpolation::Exact => vk::ImageUsageFlags::empty(),
        };
        let format = pipeline::voxel_format(voxel_type, false);
        let mut bytes =
            Image::required_bytes(&self.ctx, format, extent(dims), usage | sampled, "volume")?;
        if let Some(brick_size) = skip {
            let grid = dims.map(|d| crate::skip::bricks::bricks_along(d, brick_size));
            let words = crate::skip::clear_cells::word_dims(dims.map(|d| d - 1));
            let formats = [
                (const { pipeline::EMPTY_SPACE.fixed_format() }, grid),
                (const { pipeline::CLEAR_CELLS.fixed_format() }, words),
            ];
            for (format, dims) in formats {
                bytes += Image::required_bytes(&self.ctx, format, extent(dims), usage, "grid")?;
            }
        }
        Ok(bytes)
    }

    /// Uploads an empty-space grid: `distances` x-fastest, one byte per brick
    /// of a grid of `dims` bricks.
    pub fn upload_empty_space(&self, dims: [u32; 3], distances: &[u8]) -> Result<EmptySpaceImage> {
        let what = "empty-space grid";
        let format = const { pipeline::EMPTY_SPACE.fixed_format() };
        let image = self.upload_grid(dims, format, distances.len(), distances, what)?;
        Ok(EmptySpaceImage { image })
    }

    /// Overwrites an empty-space grid of the same size (a new transfer function).
    pub fn update_empty_space(&self, grid: &EmptySpaceImage, distances: &[u8]) -> Result<()> {
        self.update_grid(&grid.image, distances.len(), distances, "empty-space grid")
    }

    /// Uploads clear-cell bits: `words` x-fastest, a grid of `dims` words.
    pub fn upload_clear_cells(&self, dims: [u32; 3], words: &[u32]) -> Result<ClearCellsImage> {
        let format = const { pipeline::CLEAR_CELLS.fixed_format() };
        let bytes = bytemuck::cast_slice(words);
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
        self.upload_image(
            vk::ImageType::TYPE_3D,
            format,
            extent,
            bytes,
            what,
            NO_MORE_USAGE,
        )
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
        resources::upload(&self.ctx, &mut self.state().commands, image, bytes, what)
    }

    /// Uploads a transfer-function table (at least 2 RGBA entries) as a 1D RGBA32F image.
    pub fn upload_table(&self, table: &[[f32; 4]]) -> Result<TableImage> {
        self.upload_tables(table, None)
    }

    /// `upload_table`, with the interval table of a pre-integrating scene
    /// (`Scene::interval_table`) as a 2D RGBA32F image beside it.
    pub fn upload_tables(
        &self,
        table: &[[f32; 4]],
        intervals: Option<&IntervalTable>,
    ) -> Result<TableImage> {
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
        let format = const { pipeline::TABLE.fixed_format() };
        let bytes = bytemuck::cast_slice(table);
        let ty = vk::ImageType::TYPE_1D;
        let image = self.upload_image(ty, format, extent, bytes, "table", NO_MORE_USAGE)?;
        let intervals = match intervals {
            None => None,
            Some(t) => {
                let max = self.ctx.limits.max_image_dimension2_d;
                let side = u32::try_from(t.size()).unwrap_or(u32::MAX);
                if side > max {
                    return Err(Error::Unsupported(format!(
                        "an interval table of {side}x{side} entries exceeds maxImageDimension2D {max}"
                    )));
                }
                let extent = vk::Extent3D {
                    width: side,
                    height: side,
                    depth: 1,
                };
                let format = const { pipeline::INTERVALS.fixed_format() };
                let bytes = bytemuck::cast_slice(t.entries());
                let ty = vk::ImageType::TYPE_2D;
                let what = "interval table";
                Some(self.upload_image(ty, format, extent, bytes, what, NO_MORE_USAGE)?)
            }
        };
        Ok(TableImage { image, intervals })
    }

    /// An image of `bytes`, a storage image and a transfer destination, and
    /// `usage` besides.
    fn upload_image(
        &self,
        ty: vk::ImageType,
        format: vk::Format,
        extent: vk::Extent3D,
        bytes: &[u8],
        what: &str,
        usage: vk::ImageUsageFlags,
    ) -> Result<Image> {
        let image = self.upload_target(ty, format, extent, what, usage)?;
        resources::upload(&self.ctx, &mut self.state().commands, &image, bytes, what)?;
        Ok(image)
    }

    /// A storage image that uploads fill (a transfer destination), with
    /// `usage` beyond those; refused where the format cannot be both.
    fn upload_target(
        &self,
        ty: vk::ImageType,
        format: vk::Format,
        extent: vk::Extent3D,
        what: &str,
        usage: vk::ImageUsageFlags,
    ) -> Result<Image> {
        let features = vk::FormatFeatureFlags::STORAGE_IMAGE | vk::FormatFeatureFlags::TRANSFER_DST;
        self.ctx.check_format(format, features, what)?;
        let usage = usage | vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::TRANSFER_DST;
        Image::new(&self.ctx, ty, format, extent, usage, what)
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

    /// `pipeline` for a ray-caster module of `interpolation` (see
    /// `upload_volume_as`: the volume it binds must be uploaded alike).
    pub fn raycast_pipeline(
        &self,
        spirv: &[u32],
        spec: &[(u32, u32)],
        workgroup: [u32; 2],
        interpolation: Interpolation,
    ) -> Result<Pipeline> {
        Pipeline::with_interpolation(&self.ctx, spirv, spec, workgroup, interpolation)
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
        let QueueState { commands, targets } = &mut *self.state();
        frame::render(commands, targets, pipeline, inputs, uniforms, size, plan)
    }

    /// Writes a frame's state (RGBA pixels and sample counts of rows
    /// `rows[0]..rows[1]` of a `size` frame with `uniform_len` bytes of
    /// uniforms), for a frame plan whose first pass over those rows
    /// continues from it (`Pass { first: false, rows, .. }`).
    pub fn write_frame_state(
        &self,
        (size, rows): ([u32; 2], [u32; 2]),
        uniform_len: usize,
        pixels: &[[f32; 4]],
        counts: &[u32],
    ) -> Result<()> {
        let QueueState { commands, targets } = &mut *self.state();
        frame::write_state(commands, targets, (size, rows), uniform_len, pixels, counts)
    }

    /// Creates a kernel (see `Kernel`). `spec`: (constant_id, u32) pairs; the shader
    /// declares `layout(local_size_x_id = 0) in;` (1-D) and id 0 is filled from
    /// `workgroup` when missing (if given, it must equal `workgroup`). Ids other
    /// than 0 are the shader's own. `push_constant_bytes` (a multiple of 4, 0 for
    /// none) is the size of the shader's push-constant block.
    pub fn kernel(
        &self,
        spirv: &[u32],
        spec: &[(u32, u32)],
        workgroup: u32,
        push_constant_bytes: u32,
    ) -> Result<Kernel> {
        Kernel::new(&self.ctx, spirv, spec, workgroup, push_constant_bytes)
    }

    /// Uploads `input` (non-empty) to binding 0, zero-fills binding 1 (`output_len`
    /// bytes, non-zero), dispatches enough workgroups for `invocations` (at least 1),
    /// and reads binding 1 back. Lengths are multiples of 4; `push_constants` is
    /// exactly `kernel.push_constant_bytes()` long. Everything is checked against the
    /// device limits before anything is allocated; the four buffers (staging, input,
    /// output, readback) live for this call only.
    ///
    /// The grid: ceil(invocations / workgroup) groups in one row while that fits
    /// `maxComputeWorkGroupCount[0]`, else in as few rows (y) as needed (more than
    /// `maxComputeWorkGroupCount[1]` rows: `Error::Unsupported`). So the shader's
    /// flat index is `gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x
    /// + gl_GlobalInvocationID.x` (just `.x` for small runs), and since the grid is
    /// rounded up, the shader must skip indices past its own count (from a push
    /// constant or `.length()` of a buffer).
    pub fn run_kernel(
        &self,
        kernel: &Kernel,
        input: &[u8],
        output_len: usize,
        push_constants: &[u8],
        invocations: u32,
    ) -> Result<KernelOutput> {
        if !Arc::ptr_eq(kernel.ctx(), &self.ctx) {
            return Err(Error::input("the kernel must come from this Gpu"));
        }
        // Allocated and staged before the lock is taken.
        let run = kernel::Run::new(
            &self.ctx,
            kernel,
            input,
            output_len,
            push_constants,
            invocations,
        )?;
        run.submit(&mut self.state().commands)
    }
}

/// A volume image being filled a slab at a time (`Gpu::upload_volume_in_slabs`).
pub struct VolumeUpload<'a> {
    gpu: &'a Gpu,
    slices: resources::SliceUpload<'a>,
}

impl VolumeUpload<'_> {
    /// Uploads the next whole z slices: `bytes` x fastest, tightly packed,
    /// little-endian (`Voxels::as_le_bytes`).
    pub fn push(&mut self, bytes: &[u8]) -> Result<()> {
        self.slices.push(&mut self.gpu.state().commands, bytes)
    }
}
