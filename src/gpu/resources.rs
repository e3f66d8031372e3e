//! Buffers and images with their own memory, plus the staging upload.
//! Each handle keeps an `Arc<Context>` so it cannot outlive the device, and its
//! `Drop` destroys whatever was created, so a failure halfway leaks nothing.

use std::sync::Arc;

use ash::vk;

use super::commands::{barrier, Commands};
use super::context::Context;
use super::{host_pages, quads};
use crate::error::VkContext;
use crate::{Error, Result};

type Flags = vk::MemoryPropertyFlags;

/// Where a resource lives: the memory properties it needs, and those it
/// would rather have as well (used where a memory type has them all).
#[derive(Clone, Copy)]
pub(crate) struct Placement {
    required: Flags,
    preferred: Flags,
}

/// Device-only data (images, the sample-count buffer).
pub(crate) const DEVICE: Placement = Placement {
    required: Flags::DEVICE_LOCAL,
    preferred: Flags::empty(),
};
/// Host writes once, device reads (staging).
pub(crate) const UPLOAD: Placement = Placement {
    required: Flags::HOST_VISIBLE,
    preferred: Flags::HOST_COHERENT,
};
/// Host writes, shader reads every invocation: device-local if the host can map it.
pub(crate) const UNIFORM: Placement = Placement {
    required: Flags::HOST_VISIBLE,
    preferred: Flags::from_raw(Flags::HOST_COHERENT.as_raw() | Flags::DEVICE_LOCAL.as_raw()),
};
/// Device writes, host reads: cached memory reads much faster on the host.
pub(crate) const READBACK: Placement = Placement {
    required: Flags::HOST_VISIBLE,
    preferred: Flags::HOST_CACHED,
};

/// Device memory as `allocate` made it.
struct Allocation {
    memory: vk::DeviceMemory,
    /// Host writes and device writes are visible to each other without
    /// flushing or invalidating the mapped range.
    coherent: bool,
}

/// Allocates memory for `req`, checking heap size and maxMemoryAllocationSize first.
fn allocate(
    ctx: &Context,
    req: vk::MemoryRequirements,
    placement: Placement,
    what: &str,
) -> Result<Allocation> {
    let Placement {
        required,
        preferred,
    } = placement;
    let mem = &ctx.memory;
    let types = &mem.memory_types[..mem.memory_type_count as usize];
    let heap_of = |i: usize| mem.memory_heaps[types[i].heap_index as usize].size;
    let matching = |flags: Flags| {
        (0..types.len()).filter(move |&i| {
            req.memory_type_bits & (1 << i) != 0 && types[i].property_flags.contains(flags)
        })
    };
    let found = matching(required | preferred)
        .chain(matching(required))
        .find(|&i| heap_of(i) >= req.size);
    let Some(index) = found else {
        return Err(match matching(required).map(heap_of).max() {
            None => Error::Unsupported(format!("{what}: no memory type with {required:?}")),
            Some(heap) => Error::OutOfMemory(format!(
                "{what} needs {} bytes, the largest {required:?} heap has {heap}",
                req.size
            )),
        });
    };
    let info = vk::MemoryAllocateInfo::default()
        .allocation_size(req.size)
        .memory_type_index(index as u32);
    // maxMemoryAllocationSize is advice: several drivers allocate more. Try,
    // and where the driver refuses past it, say so.
    let memory = match unsafe { ctx.device.allocate_memory(&info, None) } {
        Err(e) if req.size > ctx.max_allocation => {
            return Err(Error::OutOfMemory(format!(
                "{what} needs {} bytes, over maxMemoryAllocationSize {}, and the driver \
                 refused them ({e}); use a smaller volume or image",
                req.size, ctx.max_allocation
            )))
        }
        result => result.vk_context(&format!("allocating {} bytes for {what}", req.size))?,
    };
    let flags = types[index].property_flags;
    let large = req.size >= host_pages::HUGE_PAGES_FROM_BYTES;
    if ctx.info.is_cpu() && flags.contains(Flags::HOST_VISIBLE) && large {
        host_pages::advise(&ctx.device, memory, req.size);
    }
    let coherent = flags.contains(Flags::HOST_COHERENT);
    Ok(Allocation { memory, coherent })
}

/// A buffer bound to its own allocation.
pub(crate) struct Buffer {
    ctx: Arc<Context>,
    pub buffer: vk::Buffer,
    memory: vk::DeviceMemory,
    /// Requested size in bytes.
    pub size: u64,
    /// Bytes of device memory allocated.
    pub device_bytes: u64,
    coherent: bool,
}

impl Buffer {
    /// The whole buffer as a descriptor's buffer info.
    pub fn descriptor(&self) -> [vk::DescriptorBufferInfo; 1] {
        [vk::DescriptorBufferInfo::default()
            .buffer(self.buffer)
            .range(self.size)]
    }

    pub fn new(
        ctx: &Arc<Context>,
        size: u64,
        usage: vk::BufferUsageFlags,
        placement: Placement,
        what: &str,
    ) -> Result<Buffer> {
        let d = &ctx.device;
        let mut b = Buffer {
            ctx: ctx.clone(),
            buffer: vk::Buffer::null(),
            memory: vk::DeviceMemory::null(),
            size,
            device_bytes: 0,
            coherent: true,
        };
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        b.buffer = unsafe { d.create_buffer(&info, None) }
            .vk_context(&format!("creating {what} ({size} bytes)"))?;
        let req = unsafe { d.get_buffer_memory_requirements(b.buffer) };
        let Allocation { memory, coherent } = allocate(ctx, req, placement, what)?;
        (b.memory, b.coherent) = (memory, coherent);
        b.device_bytes = req.size;
        unsafe { d.bind_buffer_memory(b.buffer, b.memory, 0) }
            .vk_context(&format!("binding {what}"))?;
        Ok(b)
    }

    /// Maps the whole allocation for `f` (host-visible buffers only): a
    /// pointer to at least `self.size` bytes (the allocation is at least as
    /// large as the buffer), valid until `f` returns. `&mut self`: one mapping
    /// at a time, as vkMapMemory requires.
    fn mapped<T>(&mut self, f: impl FnOnce(&ash::Device, *mut u8) -> Result<T>) -> Result<T> {
        let d = &self.ctx.device;
        let ptr =
            unsafe { d.map_memory(self.memory, 0, vk::WHOLE_SIZE, vk::MemoryMapFlags::empty()) }
                .vk_context("vkMapMemory")?;
        let result = f(d, ptr.cast());
        unsafe { d.unmap_memory(self.memory) };
        result
    }

    /// The whole mapped range, for flush / invalidate of non-coherent memory.
    fn range(&self) -> [vk::MappedMemoryRange<'static>; 1] {
        [vk::MappedMemoryRange::default()
            .memory(self.memory)
            .size(vk::WHOLE_SIZE)]
    }

    /// Copies `data` to the start of the buffer and makes it visible to the device.
    pub fn write(&mut self, data: &[u8]) -> Result<()> {
        self.write_with(data.len(), |bytes| bytes.copy_from_slice(data))
    }

    /// Lets `fill` write the first `len` bytes of the buffer in place and
    /// makes them visible to the device.
    pub fn write_with(&mut self, len: usize, fill: impl FnOnce(&mut [u8])) -> Result<()> {
        if len as u64 > self.size {
            return Err(Error::input("buffer write past the end"));
        }
        let (coherent, range) = (self.coherent, self.range());
        self.mapped(|d, ptr| {
            // SAFETY: the mapping holds `self.size` >= `len` bytes (checked
            // above); nothing else points into it while `fill` runs; no
            // submission is in flight to touch it (`Commands::submit` waits
            // for each).
            fill(unsafe { std::slice::from_raw_parts_mut(ptr, len) });
            if !coherent {
                unsafe { d.flush_mapped_memory_ranges(&range) }
                    .vk_context("vkFlushMappedMemoryRanges")?;
            }
            Ok(())
        })
    }

    /// Reads `count` values starting at byte `offset`, after the device's writes.
    pub fn read<T: bytemuck::Pod>(&mut self, offset: u64, count: usize) -> Result<Vec<T>> {
        let len = count.checked_mul(size_of::<T>()).filter(|&len| {
            offset
                .checked_add(len as u64)
                .is_some_and(|end| end <= self.size)
        });
        let Some(len) = len else {
            return Err(Error::input("buffer read past the end"));
        };
        let (coherent, range) = (self.coherent, self.range());
        self.mapped(|d, ptr| {
            if !coherent {
                unsafe { d.invalidate_mapped_memory_ranges(&range) }
                    .vk_context("vkInvalidateMappedMemoryRanges")?;
            }
            // SAFETY: the mapping holds `self.size` >= `offset + len` bytes
            // (checked above), and they stay unchanged while the slice
            // lives: no submission is in flight (`Commands::submit` waits for
            // each) and `&mut self` keeps other host access out.
            let bytes = unsafe { std::slice::from_raw_parts(ptr.add(offset as usize), len) };
            Ok(bytemuck::pod_collect_to_vec(bytes))
        })
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        if !self.ctx.may_destroy() {
            return; // the device may still use it (Context::abandon)
        }
        // Destroying a null handle is a no-op, so partial construction is fine.
        unsafe {
            self.ctx.device.destroy_buffer(self.buffer, None);
            self.ctx.device.free_memory(self.memory, None);
        }
    }
}

/// A trilinear sampler, clamped to the edge, of normalised coordinates and
/// one mip level (hardware interpolation of the volume).
pub(crate) struct Sampler {
    ctx: Arc<Context>,
    pub sampler: vk::Sampler,
}

impl Sampler {
    pub fn trilinear(ctx: &Arc<Context>) -> Result<Sampler> {
        let clamp = vk::SamplerAddressMode::CLAMP_TO_EDGE;
        let info = vk::SamplerCreateInfo::default()
            .mag_filter(vk::Filter::LINEAR)
            .min_filter(vk::Filter::LINEAR)
            .mipmap_mode(vk::SamplerMipmapMode::NEAREST)
            .address_mode_u(clamp)
            .address_mode_v(clamp)
            .address_mode_w(clamp)
            .max_lod(0.0);
        let sampler = unsafe { ctx.device.create_sampler(&info, None) }
            .vk_context("creating the volume's sampler")?;
        Ok(Sampler {
            ctx: ctx.clone(),
            sampler,
        })
    }
}

impl Drop for Sampler {
    fn drop(&mut self) {
        if self.ctx.may_destroy() {
            unsafe { self.ctx.device.destroy_sampler(self.sampler, None) };
        }
    }
}

/// A device-local, optimally tiled image with one mip level, one layer and a view.
pub(crate) struct Image {
    ctx: Arc<Context>,
    pub image: vk::Image,
    memory: vk::DeviceMemory,
    pub view: vk::ImageView,
    pub extent: vk::Extent3D,
    /// Bytes of device memory allocated.
    pub device_bytes: u64,
}

/// How `Image` creates its images: one level, one layer, optimal tiling.
fn image_info(
    image_type: vk::ImageType,
    format: vk::Format,
    extent: vk::Extent3D,
    usage: vk::ImageUsageFlags,
) -> vk::ImageCreateInfo<'static> {
    vk::ImageCreateInfo::default()
        .image_type(image_type)
        .format(format)
        .extent(extent)
        .mip_levels(1)
        .array_layers(1)
        .samples(vk::SampleCountFlags::TYPE_1)
        .tiling(vk::ImageTiling::OPTIMAL)
        .usage(usage)
        .sharing_mode(vk::SharingMode::EXCLUSIVE)
        .initial_layout(vk::ImageLayout::UNDEFINED)
}

impl Image {
    pub fn new(
        ctx: &Arc<Context>,
        image_type: vk::ImageType,
        format: vk::Format,
        extent: vk::Extent3D,
        usage: vk::ImageUsageFlags,
        what: &str,
    ) -> Result<Image> {
        let d = &ctx.device;
        let mut img = Image {
            ctx: ctx.clone(),
            image: vk::Image::null(),
            memory: vk::DeviceMemory::null(),
            view: vk::ImageView::null(),
            extent,
            device_bytes: 0,
        };
        let info = image_info(image_type, format, extent, usage);
        let limits = image_format_limits(ctx, &info, what)?;
        let (e, max) = (extent, limits.max_extent);
        if e.width > max.width || e.height > max.height || e.depth > max.depth {
            return Err(Error::Unsupported(format!(
                "{what}: {}x{}x{} texels of {format:?} exceed the device's {}x{}x{} for that format",
                e.width, e.height, e.depth, max.width, max.height, max.depth
            )));
        }
        img.image = unsafe { d.create_image(&info, None) }
            .vk_context(&format!("creating {what} ({extent:?}, {format:?})"))?;
        let req = unsafe { d.get_image_memory_requirements(img.image) };
        if req.size > limits.max_resource_size {
            return Err(Error::Unsupported(format!(
                "{what}: {} bytes exceed the device's maxResourceSize {} for {format:?}",
                req.size, limits.max_resource_size
            )));
        }
        img.memory = allocate(ctx, req, DEVICE, what)?.memory;
        img.device_bytes = req.size;
        unsafe { d.bind_image_memory(img.image, img.memory, 0) }
            .vk_context(&format!("binding {what}"))?;
        let view_type = match image_type {
            vk::ImageType::TYPE_1D => vk::ImageViewType::TYPE_1D,
            vk::ImageType::TYPE_2D => vk::ImageViewType::TYPE_2D,
            _ => vk::ImageViewType::TYPE_3D,
        };
        let view = vk::ImageViewCreateInfo::default()
            .image(img.image)
            .view_type(view_type)
            .format(format)
            .subresource_range(COLOR);
        img.view = unsafe { d.create_image_view(&view, None) }
            .vk_context(&format!("creating the view of {what}"))?;
        Ok(img)
    }

    pub fn ctx(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// The device memory an image `new` would make takes (the driver's
    /// figure, padding and tiling included), from an image created and
    /// destroyed without memory.
    pub fn required_bytes(
        ctx: &Arc<Context>,
        format: vk::Format,
        extent: vk::Extent3D,
        usage: vk::ImageUsageFlags,
        what: &str,
    ) -> Result<u64> {
        let d = &ctx.device;
        let info = image_info(vk::ImageType::TYPE_3D, format, extent, usage);
        let image = unsafe { d.create_image(&info, None) }
            .vk_context(&format!("creating {what} ({extent:?}, {format:?})"))?;
        let req = unsafe { d.get_image_memory_requirements(image) };
        unsafe { d.destroy_image(image, None) };
        Ok(req.size)
    }

    /// A barrier for the whole image.
    pub fn barrier(
        &self,
        (src, dst): (vk::AccessFlags, vk::AccessFlags),
        (old, new): (vk::ImageLayout, vk::ImageLayout),
    ) -> vk::ImageMemoryBarrier<'static> {
        vk::ImageMemoryBarrier::default()
            .src_access_mask(src)
            .dst_access_mask(dst)
            .old_layout(old)
            .new_layout(new)
            .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .image(self.image)
            .subresource_range(COLOR)
    }

    /// The whole image's subresource range (its one level and layer).
    pub fn range(&self) -> vk::ImageSubresourceRange {
        COLOR
    }

    /// A copy region covering the whole image, tightly packed at `offset` in the buffer.
    pub fn region(&self, offset: u64) -> vk::BufferImageCopy {
        vk::BufferImageCopy::default()
            .buffer_offset(offset)
            .image_subresource(LAYERS)
            .image_extent(self.extent)
    }

    /// A copy region covering rows `rows[0]..rows[1]` of a 2D image, tightly
    /// packed at `offset` in the buffer.
    pub fn region_of_rows(&self, offset: u64, rows: [u32; 2]) -> vk::BufferImageCopy {
        self.region(offset)
            .image_offset(vk::Offset3D {
                x: 0,
                y: rows[0] as i32,
                z: 0,
            })
            .image_extent(vk::Extent3D {
                height: rows[1] - rows[0],
                ..self.extent
            })
    }
}

impl Drop for Image {
    fn drop(&mut self) {
        if !self.ctx.may_destroy() {
            return; // the device may still use it (Context::abandon)
        }
        unsafe {
            self.ctx.device.destroy_image_view(self.view, None);
            self.ctx.device.destroy_image(self.image, None);
            self.ctx.device.free_memory(self.memory, None);
        }
    }
}

/// vkGetPhysicalDeviceImageFormatProperties for an image about to be
/// created: its format, type, tiling and usage must be supported.
fn image_format_limits(
    ctx: &Context,
    info: &vk::ImageCreateInfo,
    what: &str,
) -> Result<vk::ImageFormatProperties> {
    let result = unsafe {
        ctx.instance
            .instance
            .get_physical_device_image_format_properties(
                ctx.physical,
                info.format,
                info.image_type,
                info.tiling,
                info.usage,
                info.flags,
            )
    };
    match result {
        Err(vk::Result::ERROR_FORMAT_NOT_SUPPORTED) => Err(Error::Unsupported(format!(
            "{what}: the device has no {:?} {:?} image with usage {:?}",
            info.image_type, info.format, info.usage
        ))),
        result => result.vk_context("vkGetPhysicalDeviceImageFormatProperties"),
    }
}

const COLOR: vk::ImageSubresourceRange = vk::ImageSubresourceRange {
    aspect_mask: vk::ImageAspectFlags::COLOR,
    base_mip_level: 0,
    level_count: 1,
    base_array_layer: 0,
    layer_count: 1,
};
const LAYERS: vk::ImageSubresourceLayers = vk::ImageSubresourceLayers {
    aspect_mask: vk::ImageAspectFlags::COLOR,
    mip_level: 0,
    base_array_layer: 0,
    layer_count: 1,
};

/// The most bytes an upload stages at once: larger images are filled in
/// chunks of whole slices or rows (a 4 GiB volume needs no 4 GiB staging
/// buffer), each a submission the host waits for. One buffer serves every
/// chunk, so a smaller one takes fewer page faults where it is fresh host
/// memory (lavapipe; docs/speed.md, "Quad texels"); a GPU's fence round
/// trip a chunk (tens of microseconds) is small beside 8 MiB of copying.
pub(crate) const STAGING_BYTES: u64 = 8 << 20;

/// Fills `image` from `bytes` (x fastest, tightly packed) through a staging
/// buffer of at most STAGING_BYTES and leaves it in GENERAL, visible to
/// compute shaders. Waits for completion.
pub(crate) fn upload(
    ctx: &Arc<Context>,
    commands: &mut Commands,
    image: &Image,
    bytes: &[u8],
    what: &str,
) -> Result<()> {
    upload_chunked(ctx, commands, image, bytes, what, STAGING_BYTES)
}

/// A box of an image's texels that one staging chunk fills: whole rows
/// `y..y + rows` of slices `z..z + depth` (several slices only when whole).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Chunk {
    pub z: u32,
    pub depth: u32,
    pub y: u32,
    pub rows: u32,
}

/// The chunks of an image of `extent` with `row_bytes` to a row, each at
/// most `staging` bytes where a row fits (at least one row each).
pub(crate) fn chunks(extent: vk::Extent3D, row_bytes: u64, staging: u64) -> Vec<Chunk> {
    let (h, d) = (extent.height, extent.depth);
    let slice_bytes = row_bytes * h as u64;
    let mut out = Vec::new();
    if slice_bytes <= staging {
        let per = (staging / slice_bytes.max(1)).clamp(1, d as u64) as u32;
        for z in (0..d).step_by(per as usize) {
            out.push(Chunk {
                z,
                depth: per.min(d - z),
                y: 0,
                rows: h,
            });
        }
    } else {
        let per = (staging / row_bytes.max(1)).clamp(1, h as u64) as u32;
        for z in 0..d {
            for y in (0..h).step_by(per as usize) {
                out.push(Chunk {
                    z,
                    depth: 1,
                    y,
                    rows: per.min(h - y),
                });
            }
        }
    }
    out
}

/// `upload` with a staging buffer of at most `staging` bytes.
pub(crate) fn upload_chunked(
    ctx: &Arc<Context>,
    commands: &mut Commands,
    image: &Image,
    bytes: &[u8],
    what: &str,
    staging: u64,
) -> Result<()> {
    let e = image.extent;
    let rows = e.height as u64 * e.depth as u64;
    let row_bytes = bytes.len() as u64 / rows.max(1);
    if row_bytes * rows != bytes.len() as u64 || row_bytes % e.width as u64 != 0 {
        return Err(Error::input(format!(
            "{} bytes do not fill the {}x{}x{} {what}",
            bytes.len(),
            e.width,
            e.height,
            e.depth
        )));
    }
    let mut upload = SliceUpload::new(ctx, image, row_bytes, what, staging)?;
    upload.push(commands, bytes)
}

/// An image filled a run of whole z slices at a time, in order, through
/// one staging buffer: `upload` for texels that arrive in pieces (a volume
/// read a slab at a time). The first piece moves the image into
/// TRANSFER_DST; the one that fills its last slice leaves it in GENERAL,
/// visible to compute shaders.
pub(crate) struct SliceUpload<'a> {
    image: &'a Image,
    buffer: Buffer,
    /// Bytes of a row of the image's texels.
    row_bytes: u64,
    staging: u64,
    /// Where the image's texels are quads (src/gpu/quads.rs), packed from
    /// pieces of voxels of this many bytes.
    quads_of: Option<usize>,
    /// The first slice the next piece fills.
    next_z: u32,
    what: String,
}

impl<'a> SliceUpload<'a> {
    /// An upload into `image`, whose rows are `row_bytes` long, through a
    /// staging buffer of at most `staging` bytes (at least a row).
    pub(crate) fn new(
        ctx: &Arc<Context>,
        image: &'a Image,
        row_bytes: u64,
        what: &str,
        staging: u64,
    ) -> Result<Self> {
        let largest = chunks(image.extent, row_bytes, staging)
            .iter()
            .map(|c| c.depth as u64 * c.rows as u64 * row_bytes)
            .max()
            .unwrap_or(0);
        let name = format!("staging buffer for {what}");
        let usage = vk::BufferUsageFlags::TRANSFER_SRC;
        let buffer = Buffer::new(ctx, largest.max(1), usage, UPLOAD, &name)?;
        Ok(SliceUpload {
            image,
            buffer,
            row_bytes,
            staging,
            quads_of: None,
            next_z: 0,
            what: what.to_string(),
        })
    }

    /// Pieces are voxels of `size` bytes, packed into the image's quad
    /// texels (`4 * size` bytes each) on their way into the staging buffer.
    pub(crate) fn packing_quads_of(self, size: usize) -> Self {
        SliceUpload {
            quads_of: Some(size),
            ..self
        }
    }

    /// The slices filled so far (the first `filled` of the image).
    pub(crate) fn filled(&self) -> u32 {
        self.next_z
    }

    /// Fills the next slices with `bytes`, whole slices of texels (of
    /// voxels, where they are packed into quads).
    pub(crate) fn push(&mut self, commands: &mut Commands, bytes: &[u8]) -> Result<()> {
        let e = self.image.extent;
        let per_texel = match self.quads_of {
            Some(_) => quads::VOXELS_PER_QUAD,
            None => 1,
        };
        let slice_bytes = self.row_bytes / per_texel * e.height as u64;
        let depth = bytes.len() as u64 / slice_bytes.max(1);
        if depth * slice_bytes != bytes.len() as u64 || self.next_z as u64 + depth > e.depth as u64
        {
            return Err(Error::input(format!(
                "{} bytes are not whole slices of the {}x{}x{} {} from slice {} on",
                bytes.len(),
                e.width,
                e.height,
                e.depth,
                self.what,
                self.next_z
            )));
        }
        let piece = vk::Extent3D {
            depth: depth as u32,
            ..e
        };
        let plan = chunks(piece, self.row_bytes, self.staging);
        let image = self.image;
        for (k, chunk) in plan.iter().enumerate() {
            let z = self.next_z + chunk.z;
            let (first, last) = (
                z == 0 && chunk.y == 0,
                k + 1 == plan.len() && self.next_z + piece.depth == e.depth,
            );
            let len = (chunk.depth as u64 * chunk.rows as u64 * self.row_bytes) as usize;
            match self.quads_of {
                None => {
                    let start =
                        (chunk.z as u64 * e.height as u64 + chunk.y as u64) * self.row_bytes;
                    self.buffer
                        .write(&bytes[start as usize..start as usize + len])?
                }
                Some(size) => self.buffer.write_with(len, |out| {
                    let shape = [e.width as usize, e.height as usize];
                    let (z, y) = (chunk.z as usize, chunk.y as usize);
                    let (slices, rows) = (z..z + chunk.depth as usize, y..y + chunk.rows as usize);
                    quads::pack_box(bytes, shape, size, slices, rows, out)
                })?,
            }
            let region = [vk::BufferImageCopy::default()
                .image_subresource(LAYERS)
                .image_offset(vk::Offset3D {
                    x: 0,
                    y: chunk.y as i32,
                    z: z as i32,
                })
                .image_extent(vk::Extent3D {
                    width: e.width,
                    height: chunk.rows,
                    depth: chunk.depth,
                })];
            let buffer = self.buffer.buffer;
            commands.submit(|d, cb| {
                use vk::{AccessFlags as A, ImageLayout as L, PipelineStageFlags as S};
                let layout = L::TRANSFER_DST_OPTIMAL;
                // The first chunk's barrier also moves the image into TRANSFER_DST;
                // later chunks keep it there (the host waits between submissions).
                let to_dst = image.barrier((A::empty(), A::TRANSFER_WRITE), (L::UNDEFINED, layout));
                let transitions = if first { &[to_dst][..] } else { &[] };
                barrier(
                    d,
                    cb,
                    (S::HOST, S::TRANSFER),
                    (A::HOST_WRITE, A::TRANSFER_READ),
                    transitions,
                );
                unsafe { d.cmd_copy_buffer_to_image(cb, buffer, image.image, layout, &region) };
                if last {
                    let to_general =
                        image.barrier((A::TRANSFER_WRITE, A::SHADER_READ), (layout, L::GENERAL));
                    barrier(
                        d,
                        cb,
                        (S::TRANSFER, S::COMPUTE_SHADER),
                        (A::TRANSFER_WRITE, A::SHADER_READ),
                        &[to_general],
                    );
                }
            })?;
        }
        self.next_z += piece.depth;
        Ok(())
    }
}
