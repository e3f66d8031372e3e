//! Ray-caster frames: what a frame binds (the device images and the frame's
//! inputs and plan), the per-size frame targets, and one frame's recording,
//! as one submission per tile of rows and one readback.

use std::sync::Arc;
use std::time::Instant;

use ash::vk;
use vk::{AccessFlags as A, ImageLayout as L, PipelineStageFlags as S};

use super::commands::{barrier, Commands, Timestamps};
use super::context::Context;
use super::pipeline::{
    Binding, Pipeline, CLEAR_CELLS, DEPTHS, EMPTY_SPACE, INTERVALS, OUTPUT, SAMPLE_COUNTS, TABLE,
    TILE_PUSH_BYTES, UNIFORMS, VOLUME, VOLUME_SAMPLER, VOLUME_TEXTURE,
};
use super::resources::{Buffer, Image, Sampler, DEVICE, READBACK, UNIFORM};
use crate::scene::Interpolation;
use crate::skip::screen_rect::PixelRect;
use crate::volume::VoxelType;
use crate::{Error, Result};

/// A 3D volume on the device (binding 0), ready for `Gpu::dispatch`.
pub struct VolumeImage {
    pub(super) image: Image,
    pub(super) voxel_type: VoxelType,
    /// Its texels are quads (src/gpu/quads.rs), not voxels.
    pub(super) quads: bool,
    /// The device's trilinear filter over the image (bindings 7 and 8),
    /// where it was uploaded for hardware interpolation.
    pub(super) sampler: Option<Sampler>,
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
    /// Whether its texels are quads (src/gpu/quads.rs), not voxels.
    pub fn quads(&self) -> bool {
        self.quads
    }
}

/// A transfer-function table on the device (binding 1) and, for
/// pre-integration, its interval table (binding 10).
pub struct TableImage {
    pub(super) image: Image,
    pub(super) intervals: Option<Image>,
}

impl TableImage {
    /// Device memory the images occupy.
    pub fn device_bytes(&self) -> u64 {
        self.image.device_bytes + self.intervals.as_ref().map_or(0, |i| i.device_bytes)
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
    pub(super) image: Image,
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
    pub(super) image: Image,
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
    /// Rows per submission, rounded up to a multiple of the workgroup height
    /// (the first submission's, where `target_ms` is set).
    pub tile_rows: u32,
    /// Where set, each later band is sized by the time the one before took,
    /// to take about this many milliseconds (display watchdogs end longer
    /// submissions).
    pub target_ms: Option<f64>,
    /// Spread each run of workgroup ids over its band (see
    /// `shaders/raycast.comp`, `main`): only the order in which the device
    /// renders the workgroups changes.
    pub permute_rows: bool,
    /// The pixels the shader renders (`skip::screen_rect::rendered_rect`).
    pub rect: PixelRect,
    /// The value of every other pixel (their sample counts are 0); used only
    /// where `rect` is not the whole image.
    pub fill: [f32; 4],
    /// Where set, the frame is one pass of several over the same image
    /// (BRICKED: a brick each), which continue from one another.
    pub pass: Option<Pass>,
    /// The pipeline writes each pixel's depth (DEPTH, binding 9), which
    /// the frame reads back (`Frame::depths`).
    pub depth: bool,
}

/// Where a pass lies among the passes of a frame: the first clears the whole
/// image to `FramePlan::fill` and the sample counts to 0 (the shader reads
/// them), the others continue from what the one before left, and only the
/// last reads the image back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pass {
    /// The first pass of the frame.
    pub first: bool,
    /// The last pass of the frame.
    pub last: bool,
    /// The band of rows the passes cover, first and one past the last: each
    /// renders its `FramePlan::rect`'s pixels in them only, and the last
    /// reads back only them (`Frame::pixels` holds these rows).
    pub rows: [u32; 2],
}

impl FramePlan {
    /// The whole image of `size` pixels in one submission, rows permuted.
    pub fn whole(size: [u32; 2]) -> Self {
        FramePlan {
            tile_rows: size[1],
            target_ms: None,
            permute_rows: true,
            rect: PixelRect::full(size),
            fill: [0.0; 4],
            pass: None,
            depth: false,
        }
    }
}

/// Device memory a frame of `size` pixels takes for its own targets (output
/// image, sample counts, readback, uniforms), besides its inputs.
pub fn target_bytes(size: [u32; 2], uniform_len: u64) -> u64 {
    let pixels = size[0] as u64 * size[1] as u64;
    pixels * (16 + 4 + 20) + uniform_len.div_ceil(16) * 16
}

/// One rendered frame, read back to the host.
#[derive(Debug, Clone)]
pub struct Frame {
    /// RGBA, row-major, y down, width * height (a pass's: its rows only;
    /// empty for a pass that is not the last, which reads nothing back; so
    /// are the counts).
    pub pixels: Vec<[f32; 4]>,
    /// Samples taken per pixel, width * height (a pass's: its rows).
    pub sample_counts: Vec<u32>,
    /// Each pixel's depth where the plan asked for it (`FramePlan::depth`),
    /// width * height; else empty.
    pub depths: Vec<f32>,
    /// Dispatch time from GPU timestamps, summed over the tiles; None if the
    /// queue has none.
    pub gpu_ms: Option<f64>,
    /// Device memory of everything the frame used: volume, table, empty space,
    /// output image, sample-count, uniform and readback buffers.
    pub device_bytes: u64,
    /// Submissions (tiles) the frame took.
    pub tiles: u32,
}

/// Per-size outputs, kept between frames of the same size and uniform length.
pub(crate) struct Targets {
    size: [u32; 2],
    output: Image,
    samples: Buffer,
    uniforms: Buffer,
    /// Each pixel's depth (f32), for pipelines with DEPTH.
    depths: Option<Buffer>,
    /// Output pixels, then sample counts, then (with `depths`) depths.
    readback: Buffer,
}

impl Targets {
    fn new(ctx: &Arc<Context>, size: [u32; 2], uniform_len: u64, depth: bool) -> Result<Targets> {
        let format = const { OUTPUT.fixed_format() };
        use vk::FormatFeatureFlags as F;
        let features = F::STORAGE_IMAGE | F::TRANSFER_SRC | F::TRANSFER_DST;
        ctx.check_format(format, features, "output image")?;
        let pixels = size[0] as u64 * size[1] as u64;
        // TRANSFER_DST: the pixels a culled frame does not render are cleared.
        use vk::ImageUsageFlags as I;
        let usage = I::STORAGE | I::TRANSFER_SRC | I::TRANSFER_DST;
        let extent = vk::Extent3D {
            width: size[0],
            height: size[1],
            depth: 1,
        };
        let output = Image::new(
            ctx,
            vk::ImageType::TYPE_2D,
            format,
            extent,
            usage,
            "output image",
        )?;
        use vk::BufferUsageFlags as U;
        let depths = match depth {
            true => Some(Buffer::new(
                ctx,
                pixels * 4,
                U::STORAGE_BUFFER | U::TRANSFER_SRC,
                DEVICE,
                "depth buffer",
            )?),
            false => None,
        };
        Ok(Targets {
            size,
            output,
            depths,
            samples: Buffer::new(
                ctx,
                pixels * 4,
                U::STORAGE_BUFFER | U::TRANSFER_SRC | U::TRANSFER_DST,
                DEVICE,
                "sample-count buffer",
            )?,
            uniforms: Buffer::new(
                ctx,
                uniform_len,
                U::UNIFORM_BUFFER,
                UNIFORM,
                "uniform buffer",
            )?,
            readback: Buffer::new(
                ctx,
                pixels * if depth { 24 } else { 20 },
                U::TRANSFER_DST,
                READBACK,
                "readback buffer",
            )?,
        })
    }

    /// The targets kept in `targets` where they have this size and uniform
    /// length, else new ones (the old ones freed first).
    fn ensure<'a>(
        targets: &'a mut Option<Targets>,
        ctx: &Arc<Context>,
        size: [u32; 2],
        uniform_len: u64,
        depth: bool,
    ) -> Result<&'a mut Targets> {
        let reuse = matches!(targets, Some(t) if t.size == size
            && t.uniforms.size == uniform_len
            && (t.depths.is_some() || !depth));
        if !reuse {
            *targets = None;
        }
        match targets {
            Some(t) => Ok(t),
            None => Ok(targets.insert(Targets::new(ctx, size, uniform_len, depth)?)),
        }
    }

    /// Pixels in the image.
    fn pixels(&self) -> usize {
        self.size[0] as usize * self.size[1] as usize
    }

    /// Where the sample counts start in the readback buffer, after the pixels
    /// (RGBA32F).
    fn counts_offset(&self) -> u64 {
        self.pixels() as u64 * 16
    }

    /// Where the depths start in the readback buffer, after the counts.
    fn depths_offset(&self) -> u64 {
        self.pixels() as u64 * 20
    }

    fn device_bytes(&self) -> u64 {
        let buffers = [&self.samples, &self.uniforms, &self.readback];
        let depths = self.depths.as_ref().map_or(0, |b| b.device_bytes);
        self.output.device_bytes + buffers.iter().map(|b| b.device_bytes).sum::<u64>() + depths
    }
}

/// Checks the frame (tiles of `tile_rows` rows) against the device limits
/// before anything is allocated.
fn check(
    ctx: &Context,
    pipeline: &Pipeline,
    uniform_len: usize,
    size: [u32; 2],
    tile_rows: u32,
) -> Result<u64> {
    let l = &ctx.limits;
    let [w, h] = size;
    if w == 0 || h == 0 {
        return Err(Error::input(format!("output size {w}x{h} has a zero side")));
    }
    if uniform_len == 0 {
        return Err(Error::input("the uniform buffer is empty"));
    }
    let padded = (uniform_len as u64).div_ceil(16) * 16;
    let unsupported = |what: String| Err(Error::Unsupported(what));
    if w.max(h) > l.max_image_dimension2_d {
        return unsupported(format!(
            "output {w}x{h} exceeds maxImageDimension2D {}",
            l.max_image_dimension2_d
        ));
    }
    if padded > l.max_uniform_buffer_range as u64 {
        return unsupported(format!(
            "{padded} uniform bytes exceed maxUniformBufferRange {}",
            l.max_uniform_buffer_range
        ));
    }
    // Tiles bind their range of the counts: a row and the alignment must fit.
    let row = w as u64 * 4 + l.min_storage_buffer_offset_alignment;
    if row > l.max_storage_buffer_range as u64 {
        return unsupported(format!(
            "a row of {w} sample counts exceeds maxStorageBufferRange {}",
            l.max_storage_buffer_range
        ));
    }
    let groups = groups([w, tile_rows.min(h)], pipeline.workgroup);
    let max = l.max_compute_work_group_count;
    if groups[0] > max[0] || groups[1] > max[1] {
        return unsupported(format!(
            "{groups:?} workgroups exceed maxComputeWorkGroupCount {max:?}"
        ));
    }
    Ok(padded)
}

fn groups([w, h]: [u32; 2], [x, y]: [u32; 2]) -> [u32; 2] {
    [w.div_ceil(x), h.div_ceil(y)]
}

/// The stride of the shader's permutation of workgroup rows (`main` in
/// shaders/raycast.comp): row r of the dispatch renders row r * stride mod
/// `rows` of its tile. Lavapipe hands each of its threads one contiguous run
/// of workgroup ids (a half of the dispatch on two cores, in row order), so
/// without it the thread with the busy half of the image sets the frame
/// time. The stride is coprime to `rows` (a permutation) and the nearest such
/// to rows / phi, so any contiguous run of ids covers rows spread evenly over
/// the tile. Beyond 65535 rows (more than Vulkan guarantees a dispatch) the
/// shader's product r * stride could overflow 32 bits: the rows stay in order.
pub(crate) fn row_stride(rows: u32) -> u32 {
    if rows > 65535 {
        return 1;
    }
    let golden = (f64::from(rows) * 0.618_033_988_75).round() as i64;
    (0..i64::from(rows))
        .flat_map(|d| [golden - d, golden + d])
        .find(|&s| s >= 1 && s < i64::from(rows) && gcd(s as u32, rows) == 1)
        .map_or(1, |s| s as u32)
}

fn gcd(mut a: u32, mut b: u32) -> u32 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// The rows per tile: `rows` rounded up to a multiple of the workgroup height
/// (so tiles meet at workgroup boundaries), at least one workgroup, at most the image.
pub(crate) fn tile_rows(rows: u32, workgroup: [u32; 2], height: u32) -> u32 {
    let wy = workgroup[1].max(1);
    rows.max(1)
        .div_ceil(wy)
        .saturating_mul(wy)
        .min(height.div_ceil(wy) * wy)
}

/// The next band's rows after one of `rows` rows took `ms`: as many as
/// `target_ms` allows at that pace, at most 4x more or fewer (a band's time
/// varies with what its rays see).
pub(crate) fn timed_rows(rows: u32, ms: f64, target_ms: f64) -> u32 {
    let scale = if ms > 0.0 { target_ms / ms } else { 4.0 };
    (rows as f64 * scale.clamp(0.25, 4.0))
        .round()
        .clamp(1.0, u32::MAX as f64) as u32
}

/// The most rows of `width` pixels whose sample counts one tile may bind
/// (a range of at most `max_range` bytes from an offset aligned down to
/// `alignment`), in whole workgroup rows; at least one workgroup row.
pub(crate) fn rows_per_counts_range(
    width: u32,
    workgroup: [u32; 2],
    max_range: u64,
    alignment: u64,
) -> u32 {
    let wy = workgroup[1].max(1) as u64;
    let rows = max_range.saturating_sub(alignment) / (width as u64 * 4).max(1);
    ((rows / wy).max(1) * wy).min(u32::MAX as u64) as u32
}

/// The bytes of the sample-count buffer a tile binds, from its first row
/// `first` for `rows` rows of `width`: (offset aligned down to `alignment`,
/// range), and the pixel index at the offset (the shader's `counts_base`).
pub(crate) fn counts_range(width: u32, first: u32, rows: u32, alignment: u64) -> (u64, u64, u32) {
    let start = first as u64 * width as u64 * 4;
    let offset = start - start % alignment.max(1);
    let end = (first as u64 + rows as u64) * width as u64 * 4;
    (offset, end - offset, (offset / 4) as u32)
}

/// Binds everything, dispatches `plan.rect` of the image in tiles of
/// `plan.tile_rows` rows (one submission each; the rest of the image is
/// cleared), copies the results back after the last and reads them.
pub(crate) fn render(
    commands: &mut Commands,
    targets: &mut Option<Targets>,
    pipeline: &Pipeline,
    inputs: FrameInputs,
    uniforms: &[u8],
    size: [u32; 2],
    plan: FramePlan,
) -> Result<Frame> {
    let FramePlan {
        tile_rows,
        target_ms,
        permute_rows,
        rect,
        fill,
        pass,
        depth,
    } = plan;
    let full = PixelRect::full(size);
    let (begins, ends) = pass.map_or((true, true), |p| (p.first, p.last));
    let rows = pass.map_or([0, size[1]], |p| p.rows);
    if rect.x[1] > size[0] || rect.y[1] > size[1] || rows[0] >= rows[1] || rows[1] > size[1] {
        return Err(Error::input(format!(
            "the pixels to render, {rect:?} in rows {rows:?}, leave the {}x{} image",
            size[0], size[1]
        )));
    }
    let band = rows;
    let rect = rect.within_rows(band);
    // A pass's shader reads the image, so the first pass clears all of it.
    let clear = (rect != full && begins) || pass.is_some_and(|p| p.first);
    let rect = if rect.is_empty() {
        PixelRect::EMPTY
    } else {
        rect
    };
    let ctx = commands.ctx().clone();
    let alignment = ctx.limits.min_storage_buffer_offset_alignment;
    let max_range = ctx.limits.max_storage_buffer_range as u64;
    let range_rows = rows_per_counts_range(size[0], pipeline.workgroup, max_range, alignment);
    // The most rows a band may take, and the first band's.
    let max_rows = self::tile_rows(range_rows, pipeline.workgroup, size[1]);
    let mut rows = self::tile_rows(tile_rows.min(max_rows), pipeline.workgroup, size[1]);
    let padded = check(&ctx, pipeline, uniforms.len(), size, max_rows)?;
    let t = Targets::ensure(targets, &ctx, size, padded, depth)?;
    let mut bytes = uniforms.to_vec();
    bytes.resize(padded as usize, 0);
    t.uniforms.write(&bytes)?;
    let (volume, table) = (inputs.volume, inputs.table);
    let views = [
        volume.image.view,
        table.image.view,
        t.output.view,
        inputs
            .empty_space
            .map_or(vk::ImageView::null(), |e| e.image.view),
        inputs
            .clear_cells
            .map_or(vk::ImageView::null(), |c| c.image.view),
        table
            .intervals
            .as_ref()
            .map_or(vk::ImageView::null(), |i| i.view),
    ];
    let sampler = match pipeline.interpolation {
        Interpolation::Exact => None,
        Interpolation::Hardware => {
            Some(volume.sampler.as_ref().map(|s| s.sampler).ok_or_else(|| {
                Error::input("a hardware-interpolation pipeline needs a volume uploaded for it")
            })?)
        }
    };
    let recording = Recording {
        targets: t,
        pipeline,
        timestamps: commands.timestamps(),
    };
    let mut gpu_ms = Some(0.0);
    let (mut tiles, mut next_row) = (0, rect.y[0]);
    // A frame with nothing to render still clears and reads back, in one submission.
    loop {
        let first = tiles == 0;
        let offset = [rect.x[0], next_row];
        let height = rows.min(rect.y[1].saturating_sub(offset[1]));
        let last = offset[1] + height >= rect.y[1];
        let groups = groups([rect.width(), height], pipeline.workgroup);
        let stride = if permute_rows {
            row_stride(groups[1])
        } else {
            1
        };
        let dispatch = match height > 0 {
            true => {
                // The workgroups may reach past the band's last row (where the
                // rectangle ends mid-workgroup): the range covers their rows too.
                let covered = (groups[1] * pipeline.workgroup[1]).min(size[1] - offset[1]);
                let (start, range, base) = counts_range(size[0], offset[1], covered, alignment);
                let set = bind(
                    &ctx,
                    commands,
                    pipeline,
                    (views, sampler),
                    t,
                    (start, range, depth),
                )?;
                Some(TileDispatch {
                    push: [offset[0], offset[1], stride, base],
                    groups,
                    set,
                })
            }
            false => None,
        };
        // The clear, where there is one, counts in the GPU time too.
        let clears = first && clear;
        let started = Instant::now();
        commands.submit(|d, cb| {
            recording.timestamps.reset(d, cb);
            match (first, begins) {
                (true, true) => recording.begin_output(d, cb, clears),
                (true, false) => recording.continue_output(d, cb),
                (false, _) => {}
            }
            if clears {
                recording.clear(d, cb, fill, dispatch.is_none());
            }
            // Later tiles write other pixels than the earlier ones, and each
            // submission finishes before the next starts (the host waits).
            if let Some(tile) = &dispatch {
                recording.dispatch(d, cb, tile, !clears);
            } else if !clears {
                // A pass that sees nothing (BRICKED: a brick no pixel sees)
                // still times its submission, at no time.
                recording.timestamps.start(d, cb, S::COMPUTE_SHADER);
                recording.timestamps.end(d, cb, S::COMPUTE_SHADER);
            }
            if last && ends {
                recording.read_back(d, cb, band, depth);
            }
        })?;
        let wall_ms = started.elapsed().as_secs_f64() * 1e3;
        gpu_ms = match (gpu_ms, commands.elapsed_ms()?) {
            (Some(sum), Some(ms)) => Some(sum + ms),
            _ => None,
        };
        tiles += u32::from(height > 0);
        next_row += height;
        if last {
            break;
        }
        if let Some(target) = target_ms {
            rows = self::tile_rows(
                timed_rows(height, wall_ms, target),
                pipeline.workgroup,
                max_rows,
            );
        }
    }

    let inputs_bytes = volume.image.device_bytes
        + table.device_bytes()
        + inputs.empty_space.map_or(0, |e| e.device_bytes())
        + inputs.clear_cells.map_or(0, |c| c.device_bytes());
    // A pass before the last reads nothing back.
    let band_pixels = (band[1] - band[0]) as usize * size[0] as usize;
    let count = if ends { band_pixels } else { 0 };
    let first_pixel = band[0] as u64 * size[0] as u64;
    let depths = match depth {
        true => t
            .readback
            .read(t.depths_offset() + first_pixel * 4, count)?,
        false => Vec::new(),
    };
    Ok(Frame {
        pixels: t.readback.read(first_pixel * 16, count)?,
        sample_counts: t
            .readback
            .read(t.counts_offset() + first_pixel * 4, count)?,
        depths,
        gpu_ms,
        device_bytes: inputs_bytes + t.device_bytes(),
        tiles,
    })
}

/// Writes a frame's state, `pixels` (RGBA) and `counts` of rows
/// `rows[0]..rows[1]` of a `size` frame, into the targets a frame of
/// `uniform_len` uniform bytes renders into, so that a pass that does not
/// begin the frame (`Pass::first` false) over those rows continues from it:
/// what another process's passes left (src/cli/ranks.rs). The image's other
/// rows are left undefined: passes over a band read only its rows.
pub(crate) fn write_state(
    commands: &mut Commands,
    targets: &mut Option<Targets>,
    (size, rows): ([u32; 2], [u32; 2]),
    uniform_len: usize,
    pixels: &[[f32; 4]],
    counts: &[u32],
) -> Result<()> {
    let ctx = commands.ctx().clone();
    if rows[0] >= rows[1] || rows[1] > size[1] {
        return Err(Error::input(format!(
            "rows {rows:?} of a {}x{} frame",
            size[0], size[1]
        )));
    }
    let count = size[0] as usize * (rows[1] - rows[0]) as usize;
    if pixels.len() != count || counts.len() != count {
        return Err(Error::input(format!(
            "rows {rows:?} of a {}x{} frame's state need {count} pixels and counts, got {} and {}",
            size[0],
            size[1],
            pixels.len(),
            counts.len()
        )));
    }
    let padded = (uniform_len as u64).div_ceil(16) * 16;
    let t = Targets::ensure(targets, &ctx, size, padded, false)?;
    // One staging buffer: the pixels, then the counts.
    let (colour, samples): (&[u8], &[u8]) =
        (bytemuck::cast_slice(pixels), bytemuck::cast_slice(counts));
    let usage = vk::BufferUsageFlags::TRANSFER_SRC;
    let mut staging = Buffer::new(
        &ctx,
        (colour.len() + samples.len()) as u64,
        usage,
        super::resources::UPLOAD,
        "staging buffer for a frame state",
    )?;
    staging.write(&[colour, samples].concat())?;
    let first_pixel = rows[0] as u64 * size[0] as u64;
    let copy = vk::BufferCopy {
        src_offset: colour.len() as u64,
        dst_offset: first_pixel * 4,
        size: samples.len() as u64,
    };
    let region = [t.output.region_of_rows(0, rows)];
    let (from, to, out) = (staging.buffer, t.samples.buffer, &t.output);
    commands.submit(|d, cb| {
        let dst = L::TRANSFER_DST_OPTIMAL;
        // TRANSFER/COMPUTE in the first scope: the previous frame's copies,
        // clears and shaders are done with the image and the counts.
        let earlier = A::SHADER_WRITE | A::TRANSFER_WRITE;
        let to_dst = out.barrier((earlier, A::TRANSFER_WRITE), (L::UNDEFINED, dst));
        let before = (S::HOST | S::TRANSFER | S::COMPUTE_SHADER, S::TRANSFER);
        let access = (
            A::HOST_WRITE | earlier,
            A::TRANSFER_READ | A::TRANSFER_WRITE,
        );
        barrier(d, cb, before, access, &[to_dst]);
        unsafe { d.cmd_copy_buffer_to_image(cb, from, out.image, dst, &region) };
        unsafe { d.cmd_copy_buffer(cb, from, to, &[copy]) };
        let written = (A::TRANSFER_WRITE, A::SHADER_READ | A::SHADER_WRITE);
        let to_general = out.barrier(written, (dst, L::GENERAL));
        barrier(
            d,
            cb,
            (S::TRANSFER, S::COMPUTE_SHADER),
            written,
            &[to_general],
        );
    })
}

/// What each submission of a frame records with.
struct Recording<'a> {
    targets: &'a Targets,
    pipeline: &'a Pipeline,
    timestamps: Timestamps,
}

/// One tile's dispatch.
struct TileDispatch {
    /// `Tile` in shaders/raycast.comp: the tile's first pixel, the row
    /// stride, the pixel index where its range of the sample counts starts.
    push: [u32; 4],
    /// Workgroups along x and y.
    groups: [u32; 2],
    /// The tile's bindings (its range of the sample counts).
    set: vk::DescriptorSet,
}

impl Recording<'_> {
    /// The first submission's barrier: the output image's previous contents
    /// are discarded, and it becomes GENERAL for the shader's (and the
    /// clear's, where `clears`) writes.
    fn begin_output(&self, d: &ash::Device, cb: vk::CommandBuffer, clears: bool) {
        // TRANSFER in the first scope orders the shader's (and the clear's)
        // writes after the previous frame's copies (write-after-read).
        let (dst_stages, dst_access) = match clears {
            true => (
                S::COMPUTE_SHADER | S::TRANSFER,
                A::SHADER_WRITE | A::TRANSFER_WRITE,
            ),
            false => (S::COMPUTE_SHADER, A::SHADER_WRITE),
        };
        let out = &self.targets.output;
        let to_general = out.barrier((A::empty(), dst_access), (L::UNDEFINED, L::GENERAL));
        let stages = (S::HOST | S::TRANSFER, dst_stages);
        barrier(
            d,
            cb,
            stages,
            (A::HOST_WRITE, A::UNIFORM_READ),
            &[to_general],
        );
    }

    /// A later pass's barrier: the pass before it wrote the image and the
    /// sample counts (in GENERAL), which this one's shader reads and writes.
    fn continue_output(&self, d: &ash::Device, cb: vk::CommandBuffer) {
        let stages = (S::HOST | S::COMPUTE_SHADER, S::COMPUTE_SHADER);
        let access = (
            A::HOST_WRITE | A::SHADER_WRITE,
            A::UNIFORM_READ | A::SHADER_READ | A::SHADER_WRITE,
        );
        barrier(d, cb, stages, access, &[]);
    }

    /// Clears the image to `fill` and the sample counts to 0: what a ray
    /// without samples leaves (the background, opacity 0). Starts the GPU
    /// time, and ends it too where `ends_timing` (nothing is dispatched).
    fn clear(&self, d: &ash::Device, cb: vk::CommandBuffer, fill: [f32; 4], ends_timing: bool) {
        let (out, samples) = (&self.targets.output, self.targets.samples.buffer);
        self.timestamps.start(d, cb, S::TRANSFER);
        let color = vk::ClearColorValue { float32: fill };
        unsafe { d.cmd_clear_color_image(cb, out.image, L::GENERAL, &color, &[out.range()]) };
        unsafe { d.cmd_fill_buffer(cb, samples, 0, vk::WHOLE_SIZE, 0) };
        // SHADER_READ: a pass's shader reads what the clear wrote.
        let written = (
            A::TRANSFER_WRITE,
            A::SHADER_READ | A::SHADER_WRITE | A::TRANSFER_READ,
        );
        barrier(
            d,
            cb,
            (S::TRANSFER, S::COMPUTE_SHADER | S::TRANSFER),
            written,
            &[],
        );
        if ends_timing {
            self.timestamps.end(d, cb, S::TRANSFER);
        }
    }

    /// Binds everything and dispatches one tile; starts the GPU time where
    /// `starts_timing` (no clear started it).
    fn dispatch(
        &self,
        d: &ash::Device,
        cb: vk::CommandBuffer,
        tile: &TileDispatch,
        starts_timing: bool,
    ) {
        let bind = vk::PipelineBindPoint::COMPUTE;
        let handles = &self.pipeline.handles;
        unsafe { d.cmd_bind_pipeline(cb, bind, handles.pipeline) };
        unsafe { d.cmd_bind_descriptor_sets(cb, bind, handles.layout, 0, &[tile.set], &[]) };
        let push: &[u8] = bytemuck::cast_slice(&tile.push);
        debug_assert_eq!(push.len() as u32, TILE_PUSH_BYTES);
        let stage = vk::ShaderStageFlags::COMPUTE;
        unsafe { d.cmd_push_constants(cb, handles.layout, stage, 0, push) };
        // COMPUTE_SHADER: the first stamp waits for the barrier's first scope too.
        if starts_timing {
            self.timestamps.start(d, cb, S::COMPUTE_SHADER);
        }
        let [gx, gy] = tile.groups;
        unsafe { d.cmd_dispatch(cb, gx, gy, 1) };
        self.timestamps.end(d, cb, S::COMPUTE_SHADER);
    }

    /// The last submission's copies of the image's and the sample counts'
    /// `rows` into the readback buffer (where the whole image's would lie),
    /// made visible to the host.
    fn read_back(&self, d: &ash::Device, cb: vk::CommandBuffer, rows: [u32; 2], depth: bool) {
        let t = self.targets;
        let out = &t.output;
        // The shader's writes, and the clear's where nothing was dispatched.
        let written = A::SHADER_WRITE | A::TRANSFER_WRITE;
        let (read, src) = ((written, A::TRANSFER_READ), L::TRANSFER_SRC_OPTIMAL);
        let to_src = out.barrier(read, (L::GENERAL, src));
        let stages = (S::COMPUTE_SHADER | S::TRANSFER, S::TRANSFER);
        barrier(d, cb, stages, read, &[to_src]);
        let readback = t.readback.buffer;
        let first_pixel = rows[0] as u64 * t.size[0] as u64;
        let region = [out.region_of_rows(first_pixel * 16, rows)];
        unsafe { d.cmd_copy_image_to_buffer(cb, out.image, src, readback, &region) };
        let copy = vk::BufferCopy {
            src_offset: first_pixel * 4,
            dst_offset: t.counts_offset() + first_pixel * 4,
            size: (rows[1] - rows[0]) as u64 * t.size[0] as u64 * 4,
        };
        unsafe { d.cmd_copy_buffer(cb, t.samples.buffer, readback, &[copy]) };
        if let (true, Some(depths)) = (depth, &t.depths) {
            let copy = vk::BufferCopy {
                dst_offset: t.depths_offset() + copy.src_offset,
                ..copy
            };
            unsafe { d.cmd_copy_buffer(cb, depths.buffer, readback, &[copy]) };
        }
        let host = (A::TRANSFER_WRITE, A::HOST_READ);
        barrier(d, cb, (S::TRANSFER, S::HOST), host, &[]);
    }
}

/// Writes a fresh descriptor set for one tile, binding `counts` (offset,
/// range) of the sample counts (the previous submission has finished, so
/// the pool can be reset).
fn bind(
    ctx: &Context,
    commands: &Commands,
    pipeline: &Pipeline,
    (views, sampler): ([vk::ImageView; 6], Option<vk::Sampler>),
    t: &Targets,
    (offset, range, depth): (u64, u64, bool),
) -> Result<vk::DescriptorSet> {
    let d = &ctx.device;
    let set = commands.fresh_set(pipeline.handles.set_layout)?;
    let images = views.map(|view| {
        [vk::DescriptorImageInfo::default()
            .image_view(view)
            .image_layout(L::GENERAL)]
    });
    let uniforms = t.uniforms.descriptor();
    let samples = [vk::DescriptorBufferInfo::default()
        .buffer(t.samples.buffer)
        .offset(offset)
        .range(range)];
    let write = |binding: &Binding| binding.descriptor_write(set);
    let mut writes = vec![
        write(&VOLUME).image_info(&images[0]),
        write(&TABLE).image_info(&images[1]),
        write(&OUTPUT).image_info(&images[2]),
        write(&UNIFORMS).buffer_info(&uniforms),
        write(&SAMPLE_COUNTS).buffer_info(&samples),
    ];
    // Bindings 5 and 6 only where there is an empty-space grid and clear-cell
    // bits: pipelines without SKIP_EMPTY do not use them, and need not have
    // them written.
    // Binding 10 only where there is an interval table: only PREINTEGRATED
    // pipelines use it.
    for (binding, i) in [(&EMPTY_SPACE, 3), (&CLEAR_CELLS, 4), (&INTERVALS, 5)] {
        if views[i] != vk::ImageView::null() {
            writes.push(write(binding).image_info(&images[i]));
        }
    }
    // Bindings 7 and 8 only for hardware interpolation: the volume again,
    // sampled, and its sampler.
    let filtered = sampler.map(|s| {
        let image = [vk::DescriptorImageInfo::default()
            .image_view(views[0])
            .image_layout(L::GENERAL)];
        (image, [vk::DescriptorImageInfo::default().sampler(s)])
    });
    if let Some((image, sampler)) = &filtered {
        writes.push(write(&VOLUME_TEXTURE).image_info(image));
        writes.push(write(&VOLUME_SAMPLER).image_info(sampler));
    }
    // Binding 9 where the pipeline writes depths: the counts' range of them.
    let depths = t.depths.as_ref().filter(|_| depth).map(|b| {
        [vk::DescriptorBufferInfo::default()
            .buffer(b.buffer)
            .offset(offset)
            .range(range)]
    });
    if let Some(depths) = &depths {
        writes.push(write(&DEPTHS).buffer_info(depths));
    }
    unsafe { d.update_descriptor_sets(&writes, &[]) };
    Ok(set)
}

#[cfg(test)]
mod tests {
    use super::{counts_range, row_stride, rows_per_counts_range, timed_rows};

    #[test]
    fn bands_follow_the_time_they_took_within_a_factor_of_four() {
        assert_eq!(timed_rows(100, 15.0, 30.0), 200);
        assert_eq!(timed_rows(100, 60.0, 30.0), 50);
        assert_eq!(timed_rows(100, 1.0, 30.0), 400);
        assert_eq!(timed_rows(100, 1e9, 30.0), 25);
        assert_eq!(timed_rows(100, 0.0, 30.0), 400);
        assert_eq!(timed_rows(1, 1e9, 30.0), 1);
    }

    /// A tile's range of the counts starts at an aligned offset at or before
    /// its first pixel and ends after its last; the range rows fit the limit.
    #[test]
    fn counts_ranges_are_aligned_and_cover_their_rows() {
        let (offset, range, base) = counts_range(61, 8, 16, 64);
        assert_eq!(offset % 64, 0);
        assert!(offset <= 8 * 61 * 4 && (8 * 61 * 4 - offset) < 64);
        assert_eq!(offset + range, 24 * 61 * 4);
        assert_eq!(base as u64 * 4, offset);
        let rows = rows_per_counts_range(8192, [8, 8], 1 << 27, 64);
        assert_eq!(rows, 4088); // whole workgroup rows: (2^27 - 64) / 32768 = 4095.99
        assert!(rows as u64 * 8192 * 4 + 64 <= 1 << 27);
        assert_eq!(rows_per_counts_range(16384, [8, 8], 1 << 10, 64), 8);
    }

    /// The shader's row permutation is a bijection (checked up to 1100 rows of
    /// workgroups, 8800 pixels at 8x8), and it spreads the first half of the
    /// ids (one of lavapipe's two threads) over both halves of the tile.
    #[test]
    fn row_stride_permutes_and_spreads() {
        for rows in 1..=1100u32 {
            let stride = row_stride(rows);
            let mut seen = vec![false; rows as usize];
            for r in 0..rows {
                let p = (r * stride % rows) as usize;
                assert!(!seen[p], "rows {rows}: stride {stride} repeats row {p}");
                seen[p] = true;
            }
            // Half of the first half's rows, within 1 row + 10%: a golden-ratio
            // stride spreads any run of ids evenly, up to a discrepancy that
            // grows like log(rows), and the nearest coprime stride can sit a
            // few rows off the golden one (at 198 rows: 59 of 99, 9.5 off).
            let first_half = rows / 2;
            let upper = (0..first_half)
                .filter(|r| r * stride % rows < rows / 2)
                .count() as f64;
            let off = (upper - first_half as f64 / 2.0).abs();
            assert!(
                off <= 1.0 + 0.1 * first_half as f64,
                "rows {rows}: stride {stride} puts {upper} of the first {first_half} ids in the upper half"
            );
        }
        // The shader's product stays in 32 bits up to 65535 rows; beyond, no
        // permutation.
        assert!(u64::from(row_stride(65535)) * 65535 < 1 << 32);
        assert_eq!(row_stride(65536), 1);
    }
}
