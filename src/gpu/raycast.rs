//! The ray caster on the GPU: a scene becomes a pipeline specialised to it
//! (a module compiled for its voxel format, correction, lighting, jitter and
//! empty-space skipping; specialization constants for N and the projection),
//! its resources (volume, table, empty-space grid), and frames, split into
//! submissions of bounded work.

pub use super::pipeline::SpecId;
use super::{
    quads, ClearCellsImage, EmptySpaceImage, ExecutableStatistics, FrameInputs, FramePlan, Gpu,
    Pipeline, TableImage, VolumeImage,
};
use crate::adaptive::Adaptive;
use crate::camera::{Camera, Projection};
use crate::correction::{Correction, MAX_OVERSAMPLE};
use crate::image::Image;
use crate::params::RaycastParams;
use crate::scene::{Interpolation, Scene, Settings};
use crate::shader::{self, ModuleSource, RaycastVariant};
use crate::skip::bricks::OpaqueEntries;
use crate::skip::screen_rect::rendered_rect;
use crate::skip::{
    EmptySpace, PixelRect, Reach, SkipMaps, Skipping, BRICK_SIZE, STREAM_SLAB_BYTES,
};
use crate::volume::{self, Grid, Slab, Volume, VolumeSource, VoxelType};
use crate::{Error, Result};

/// Workgroup shape (pixels), chosen by measurement on lavapipe (README,
/// "Speed"): lavapipe runs 8 consecutive invocations along x as one SIMD
/// vector, so widths below 8 waste lanes (4x8 takes 1.9x the time of 8x8),
/// and larger groups cost a little less per group.
pub const WORKGROUP: [u32; 2] = [8, 8];

/// The most samples the first submission of a frame may take where the
/// device may drive a display, estimated as pixels x the samples of a ray
/// along the box's diagonal (no early termination, no skipping, so real
/// frames take far fewer): 2^27, under 70 ms at 2 billion samples per second.
/// The bands after it are sized by the time the one before took.
pub const MAX_SAMPLES_PER_SUBMISSION: u64 = 1 << 27;

/// The time a submission aims at where the device may drive a display:
/// display watchdogs end submissions after about 2 s (Windows' TDR) and
/// compositors stutter long before; 30 ms keeps the desktop responsive,
/// and at that length the fence round trip per band costs little.
pub const SUBMISSION_MS: f64 = 30.0;

/// How a frame is split into submissions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Submissions {
    /// One submission where the device drives no display (no watchdog, and
    /// on a fast GPU a fence round trip per band would cost more than the
    /// band); elsewhere bands of about SUBMISSION_MS each, the first sized
    /// by MAX_SAMPLES_PER_SUBMISSION.
    Auto,
    /// Bands of at most this many estimated samples each (see
    /// MAX_SAMPLES_PER_SUBMISSION), whatever the device.
    Budget(u64),
}

/// The module a scene needs: only the features it uses are compiled in.
pub fn variant(scene: &Scene) -> RaycastVariant {
    variant_of(&scene.settings(), scene.volume.voxel_type())
}

/// The module `settings` need over a volume of `voxel_type`.
pub fn variant_of(settings: &Settings, voxel_type: VoxelType) -> RaycastVariant {
    let sampling = &settings.sampling;
    // At N = 1 every correction of samples is the identity (bit for bit,
    // tested): the `none` module does the same work without a per-segment
    // method's bookkeeping (measured 1.7x the frame time of `none` at x1).
    // Pre-integration composites intervals at every N.
    let identity = sampling.correction.is_identity_at_unit_sampling();
    let correction = match sampling.oversample {
        1 if identity => Correction::None,
        _ => sampling.correction,
    };
    RaycastVariant {
        voxel_type,
        correction,
        lighting: settings.lighting.is_some(),
        jitter: sampling.jitter.is_some(),
        // The projections cannot skip by opacity (an average may land on
        // opacity where no sample has it): they sample every segment.
        skip_empty: sampling.skips_empty(),
        probe: false,
        interpolation: sampling.interpolation,
        quads: false,
        compact_segments: false,
        bricked: false,
        blend: sampling.blend,
        depth: false,
        clip: sampling.cutaway.is_active(),
        // Composited samples only (the projections refuse it).
        gradient_opacity: settings.transfer.gradient_opacity.is_some(),
        adaptive: sampling.adaptive.is_some(),
    }
}

/// Whether `PreparedScene::set_transfer_with` rebuilds the skipping
/// structures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rebuild {
    /// Only where the new table's transparent entries (or the window) differ
    /// from those they were built for; otherwise they are the same structures.
    WhereNeeded,
    /// Always.
    Always,
}

/// The module a scene needs on `gpu` with `tuning`: `variant`, with
/// compact segments where the tuning or the device asks for them.
pub fn device_variant(gpu: &Gpu, scene: &Scene, tuning: &Tuning) -> RaycastVariant {
    device_variant_of(gpu, variant(scene), tuning)
}

/// `base` on `gpu` with `tuning` (see `device_variant`).
pub fn device_variant_of(gpu: &Gpu, base: RaycastVariant, tuning: &Tuning) -> RaycastVariant {
    let compact = tuning.compact_segments.unwrap_or(!gpu.info().is_cpu());
    RaycastVariant {
        compact_segments: compact && base.correction.is_per_segment(),
        depth: tuning.depth,
        ..base
    }
}

/// The probe's module for a scene's volume (see `PreparedScene::probe`).
pub fn probe_variant(scene: &Scene) -> RaycastVariant {
    RaycastVariant::probe(scene.volume.voxel_type())
}

/// The specialization constants of a scene's pipeline with a workgroup shape
/// (`WORKGROUP` unless a `Tuning` says otherwise).
pub fn spec_constants(scene: &Scene, workgroup: [u32; 2]) -> Vec<(u32, u32)> {
    spec_constants_of(&scene.settings(), workgroup)
}

/// `spec_constants` of `settings`.
pub fn spec_constants_of(settings: &Settings, workgroup: [u32; 2]) -> Vec<(u32, u32)> {
    let perspective = settings.camera.projection == Projection::Perspective;
    vec![
        (SpecId::WorkgroupX as u32, workgroup[0]),
        (SpecId::WorkgroupY as u32, workgroup[1]),
        (SpecId::Oversample as u32, settings.sampling.oversample),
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
    /// Bands of rows the frame was dispatched in (a submission each; 0
    /// where no pixel can see an occupied brick).
    pub tiles: u32,
    /// The pixels the shader rendered; the others were cleared to the
    /// background (see `Tuning::cull`).
    pub rect: PixelRect,
    /// Each pixel's depth, with `Tuning::depth`: the ray distance in world
    /// units (from the eye, or the orthographic view plane) of the sample
    /// after which its accumulated opacity first reached the depth
    /// threshold, +inf where it never did.
    pub depths: Option<Vec<f32>>,
}

/// The knobs of a prepared scene that shape its speed, not its image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tuning {
    /// Workgroup shape in pixels.
    pub workgroup: [u32; 2],
    /// Empty-space brick size in cells per axis (a power of two).
    pub brick_size: u32,
    /// How frames are split into submissions.
    pub submissions: Submissions,
    /// Permute workgroup rows so that each of lavapipe's threads (one
    /// contiguous run of workgroup ids each) gets rows from all over the
    /// image. `None`: on CPU devices only. A GPU hands workgroups to its
    /// compute units in id order, a few at a time, so no unit holds a long
    /// run of rows, and neighbouring workgroups in flight together share the
    /// volume's cache lines; the permutation would scatter them.
    pub permute_rows: Option<bool>,
    /// Render only the rectangle of pixels whose rays can reach an occupied
    /// brick (without skipping: the volume box) and clear the others to the
    /// background (src/skip/screen_rect.rs): the same image and sample counts.
    pub cull: bool,
    /// Per-segment methods keep only each sample's opacity and table
    /// coordinate and classify again when they composite (COMPACT_SEGMENTS:
    /// the same image). `None`: on GPUs, where 5N live floats a segment
    /// lower occupancy at large N (and spill at 64); off on CPU devices,
    /// whose threads hold no registers for others, so the second
    /// classification is pure cost (on lavapipe 1.45x the frame at N = 32,
    /// equal at N = 5 and 16; docs/speed.md).
    pub compact_segments: Option<bool>,
    /// Each ray's depth too (DEPTH; `GpuFrame::depths`): the same image,
    /// with a depth buffer and its readback.
    pub depth: bool,
    /// Voxel bytes a streamed volume (`PreparedScene::streamed`) passes
    /// through host memory at a time, about.
    pub slab_bytes: u64,
    /// The volume image's texels are quads (src/gpu/quads.rs): a cell in 2
    /// loads, not 8, for 4 times the device memory; the same image. `None`:
    /// on CPU devices, where loads are most of a frame, for volumes whose
    /// quads stay within `quads::QUADS_MAX_BYTES`, unless the volume is
    /// streamed (to save memory). A GPU loads only for the lanes that leave
    /// their cell, and filters in its texture units; it is not measured
    /// there yet. Exact interpolation only.
    pub quads: Option<bool>,
}

impl Default for Tuning {
    fn default() -> Self {
        Tuning {
            workgroup: WORKGROUP,
            brick_size: BRICK_SIZE,
            submissions: Submissions::Auto,
            permute_rows: None,
            cull: true,
            compact_segments: None,
            depth: false,
            slab_bytes: STREAM_SLAB_BYTES,
            quads: None,
        }
    }
}

/// Rows per submission for a frame of `params` under a work budget: pixels x
/// the samples of a ray along the box's diagonal, at least one row.
pub fn tile_rows(params: &RaycastParams, oversample: u32, budget: u64) -> u32 {
    let extent: f64 = (0..3)
        .map(|a| (params.box_max[a] - params.box_min[a]) as f64)
        .map(|e| e * e)
        .sum::<f64>()
        .sqrt();
    let per_ray = ((extent / params.unit_step as f64).ceil() as u64 + 1) * oversample as u64;
    let per_row = per_ray * params.image_size[0] as u64;
    (budget / per_row.max(1)).clamp(1, u32::MAX as u64) as u32
}

/// The first band's rows and the time later bands aim at, for a frame of
/// `params` on `gpu` (see `Submissions`).
fn submission_plan(
    gpu: &Gpu,
    params: &RaycastParams,
    oversample: u32,
    submissions: Submissions,
) -> (u32, Option<f64>) {
    match submissions {
        Submissions::Budget(budget) => (tile_rows(params, oversample, budget), None),
        Submissions::Auto if !gpu.info().may_drive_a_display() => (u32::MAX, None),
        Submissions::Auto => (
            tile_rows(params, oversample, MAX_SAMPLES_PER_SUBMISSION),
            Some(SUBMISSION_MS),
        ),
    }
}

/// Empty-space skipping on the device: what the volume keeps for new
/// transfer functions, and the empty-space grid and the clear-cell bits.
pub(super) struct DeviceSkipping {
    skipping: Skipping,
    pub(super) grid: EmptySpaceImage,
    pub(super) cells: ClearCellsImage,
    /// What the structures on the device were built for, and their grid: a
    /// transfer function that changes no table entry's transparency (new
    /// colours, other non-zero opacities) keeps them.
    built_for: OpaqueEntries,
    pub(super) empty_space: EmptySpace,
}

impl DeviceSkipping {
    /// Builds (`Skipping::build`) and uploads the structures of `volume`
    /// (a scene's, or a brick's) for `reach` under the
    /// transfer-function `table`; writes the grid's shape into `params`.
    pub(super) fn new(
        gpu: &Gpu,
        volume: &Volume,
        reach: Reach,
        table: &[[f32; 4]],
        adaptive: Option<(Adaptive, &[[f32; 4]])>,
        params: &mut RaycastParams,
        brick_size: u32,
    ) -> Result<Self> {
        let skipping = Skipping::of(volume, reach, brick_size)?;
        let maps = skipping.build(volume, table, params);
        Self::upload(gpu, skipping, maps, table, adaptive, params)
    }

    /// Uploads the structures `maps` that `skipping` built under the
    /// transfer-function `table`.
    fn upload(
        gpu: &Gpu,
        skipping: Skipping,
        maps: SkipMaps,
        table: &[[f32; 4]],
        adaptive: Option<(Adaptive, &[[f32; 4]])>,
        params: &RaycastParams,
    ) -> Result<Self> {
        let bound = skipping.bound_grid(&maps, adaptive, params);
        let SkipMaps {
            empty_space,
            clear_cells,
        } = maps;
        let grid = gpu.upload_empty_space(empty_space.dims(), &bound)?;
        let cells = gpu.upload_clear_cells(clear_cells.dims(), clear_cells.words())?;
        Ok(DeviceSkipping {
            built_for: skipping.depends_on(table, params),
            skipping,
            grid,
            cells,
            empty_space,
        })
    }

    /// Rebuilds the structures under a new transfer-function `table` (the
    /// same volume) and overwrites them on the device, unless `rebuild`
    /// lets them stay where they were built for the same transparent entries.
    fn update(
        &mut self,
        gpu: &Gpu,
        (scene, volume, slab_bytes): (&Settings, &dyn VolumeSource, u64),
        table: &[[f32; 4]],
        params: &mut RaycastParams,
        rebuild: Rebuild,
    ) -> Result<()> {
        let built_for = self.skipping.depends_on(table, params);
        // Adaptive levels follow every entry's opacity and colour, not only
        // which are transparent.
        let adaptive = scene.sampling.adaptive.is_some();
        if rebuild == Rebuild::WhereNeeded && built_for == self.built_for && !adaptive {
            self.skipping.describe(params);
            return Ok(());
        }
        let maps = self
            .skipping
            .build_from(volume, table, params, slab_bytes)?;
        let plain = scene.transfer.table();
        let levels = scene
            .sampling
            .adaptive
            .map(|target| (target, plain.as_slice()));
        let bound = self.skipping.bound_grid(&maps, levels, params);
        let SkipMaps {
            empty_space,
            clear_cells,
        } = maps;
        gpu.update_empty_space(&self.grid, &bound)?;
        gpu.update_clear_cells(&self.cells, clear_cells.words())?;
        self.built_for = built_for;
        self.empty_space = empty_space;
        Ok(())
    }
}

/// Where preparing a scene spends its time, in milliseconds, on three
/// threads at once: the conversion then the upload; the skipping
/// structures; the module then the pipeline.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct PrepareTimes {
    /// The voxels as the bytes of their native type (little-endian; a view,
    /// no copy, on a little-endian host).
    pub convert_ms: f64,
    /// The volume's and the table's uploads (the table built first); for a
    /// streamed volume the one pass: the reads, the skipping structures
    /// built beside the upload.
    pub upload_ms: f64,
    /// The empty-space grid, the clear-cell bits and the culled rectangle
    /// (for a streamed volume: their upload, after the pass).
    pub skipping_ms: f64,
    /// The module's SPIR-V (compiled by glslang, or read from the disk
    /// cache; on the pipeline's thread, while the others run).
    pub shader_ms: f64,
    /// Where the module came from.
    pub shader_source: ModuleSource,
    /// The driver's pipeline creation, after the module (on the same thread).
    pub pipeline_ms: f64,
}

/// What preparing a scene needs to upload its volume and build its
/// skipping structures (`PreparedScene::build`).
struct VolumeJob<'a> {
    gpu: &'a Gpu,
    variant: RaycastVariant,
    tuning: Tuning,
    reach: Reach,
    /// The transfer-function table the structures are built for.
    table: &'a [[f32; 4]],
    adaptive: Option<(Adaptive, &'a [[f32; 4]])>,
}

impl VolumeJob<'_> {
    /// A volume in memory: the upload (memory copies and, on lavapipe, page
    /// faults) on a thread of its own, while this one builds the skipping
    /// structures.
    fn whole(
        &self,
        volume: &Volume,
        params: &mut RaycastParams,
        times: &mut PrepareTimes,
    ) -> Result<(VolumeImage, Option<DeviceSkipping>)> {
        let (gpu, interpolation, quads) =
            (self.gpu, self.variant.interpolation, self.variant.quads);
        std::thread::scope(|threads| {
            let uploading = threads.spawn(|| -> Result<(VolumeImage, [f64; 2])> {
                let mut clock = std::time::Instant::now();
                let bytes = volume.voxels().as_le_bytes();
                let convert_ms = lap(&mut clock);
                let (dims, voxel_type) = (volume.dims(), volume.voxel_type());
                let volume_image =
                    gpu.upload_volume_as(dims, voxel_type, &bytes, interpolation, quads)?;
                Ok((volume_image, [convert_ms, lap(&mut clock)]))
            });
            let mut clock = std::time::Instant::now();
            let skipping = match self.variant.skip_empty {
                true => Some(DeviceSkipping::new(
                    gpu,
                    volume,
                    self.reach,
                    self.table,
                    self.adaptive,
                    params,
                    self.tuning.brick_size,
                )?),
                false => None,
            };
            times.skipping_ms = lap(&mut clock);
            let (volume_image, [convert_ms, upload_ms]) = uploading
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))?;
            (times.convert_ms, times.upload_ms) = (convert_ms, upload_ms);
            Ok((volume_image, skipping))
        })
    }

    /// A volume that `source` reads: one pass, a slab at a time, each slab
    /// read, its share of the skipping structures built and its slices
    /// uploaded (`Skipping::streamed`).
    fn streamed(
        &self,
        source: &dyn VolumeSource,
        params: &mut RaycastParams,
        times: &mut PrepareTimes,
    ) -> Result<(VolumeImage, Option<DeviceSkipping>)> {
        let mut clock = std::time::Instant::now();
        let grid = source.grid();
        let slice_bytes = grid.bytes() / grid.dims[2] as u64;
        let interpolation = self.variant.interpolation;
        let slabs = self.tuning.slab_bytes;
        let (volume_image, built) = self.gpu.upload_volume_in_slabs(
            grid.dims,
            grid.voxel_type,
            interpolation,
            self.variant.quads,
            |upload| {
                // Each slab's own slices (a slab holds some of its neighbours' too).
                let push = |slab: &Slab| {
                    let bytes = slab.volume.voxels().as_le_bytes();
                    let owned = slab.owned_here();
                    let [start, end] =
                        [owned.start, owned.end].map(|z| (z as u64 * slice_bytes) as usize);
                    upload.push(&bytes[start..end])
                };
                if !self.variant.skip_empty {
                    volume::slabs(source, 1, 0, slabs, push)?;
                    return Ok(None);
                }
                let brick_size = self.tuning.brick_size;
                let table = self.table;
                Skipping::streamed(source, self.reach, brick_size, table, params, slabs, push)
                    .map(Some)
            },
        )?;
        times.upload_ms = lap(&mut clock);
        let skipping = match built {
            Some((skipping, maps)) => {
                let (table, adaptive) = (self.table, self.adaptive);
                let s = DeviceSkipping::upload(self.gpu, skipping, maps, table, adaptive, params)?;
                Some(s)
            }
            None => None,
        };
        times.skipping_ms = lap(&mut clock);
        Ok((volume_image, skipping))
    }
}

/// Whether the volume of `grid` (`streamed` or in memory) takes quad texels
/// for `variant` on `gpu` (`Tuning::quads`).
fn takes_quads(
    gpu: &Gpu,
    variant: &RaycastVariant,
    grid: &Grid,
    tuning: &Tuning,
    streamed: bool,
) -> bool {
    let by_default = gpu.info().is_cpu()
        && !streamed
        && !variant.bricked
        && !variant.probe
        && variant.interpolation == Interpolation::Exact
        && quads::quads_by_default(grid.dims, grid.voxel_type);
    tuning.quads.unwrap_or(by_default)
}

/// Milliseconds since `start`, and restarts it.
fn lap(start: &mut std::time::Instant) -> f64 {
    let ms = start.elapsed().as_secs_f64() * 1e3;
    *start = std::time::Instant::now();
    ms
}

/// A scene uploaded and compiled, ready to render any number of frames.
pub struct PreparedScene {
    volume: VolumeImage,
    table: TableImage,
    /// With `skip_empty`.
    skipping: Option<DeviceSkipping>,
    pipeline: Pipeline,
    params: RaycastParams,
    variant: RaycastVariant,
    spec: Vec<(u32, u32)>,
    tuning: Tuning,
    tile_rows: u32,
    /// Where set, later bands are sized to take about this long.
    target_ms: Option<f64>,
    /// The pixels a frame renders (`Tuning::cull`).
    rect: PixelRect,
    prepare_times: PrepareTimes,
}

impl PreparedScene {
    /// Uploads the volume (in its native type), the table and (with
    /// `skip_empty`) the empty-space grid, builds the pipeline.
    pub fn new(gpu: &Gpu, scene: &Scene) -> Result<Self> {
        Self::with_tuning(gpu, scene, Tuning::default())
    }

    /// `new` with another workgroup, brick size or submission budget (for
    /// measurements; the image is the same for any tuning).
    pub fn with_tuning(gpu: &Gpu, scene: &Scene, tuning: Tuning) -> Result<Self> {
        let variant = device_variant(gpu, scene, &tuning);
        Self::build(gpu, &scene.settings(), &scene.volume, tuning, variant)
    }

    /// `with_tuning` for a volume that stays in `source`: read a slab of
    /// slices at a time (`Tuning::slab_bytes`) into the upload and the skipping
    /// structures, so that host memory holds a slab, never the volume.
    /// A transfer-function change (`set_transfer_from`) reads it once more.
    pub fn streamed(
        gpu: &Gpu,
        settings: &Settings,
        source: &dyn VolumeSource,
        tuning: Tuning,
    ) -> Result<Self> {
        let base = variant_of(settings, source.grid().voxel_type);
        let variant = device_variant_of(gpu, base, &tuning);
        Self::build(gpu, settings, source, tuning, variant)
    }

    /// The probe for `scene`: a limit to measure the ray caster against. Its
    /// frames cast the same rays, take every sample from the box entry to
    /// the exit at the same positions, each with the 8 volume loads of a
    /// fresh cell, and keep their maximum where the ray caster classifies and
    /// composites (no skipping, no early termination; the image is the
    /// maximum value in grey). Its samples per second are what the device
    /// gives the loads and the loop alone.
    pub fn probe(gpu: &Gpu, scene: &Scene) -> Result<Self> {
        Self::probe_with_tuning(gpu, scene, Tuning::default())
    }

    /// `probe` with `tuning`: with `Tuning::quads` on, its fresh cells are
    /// the 2 loads of quad texels (it takes voxel texels unless told).
    pub fn probe_with_tuning(gpu: &Gpu, scene: &Scene, tuning: Tuning) -> Result<Self> {
        let variant = probe_variant(scene);
        Self::build(gpu, &scene.settings(), &scene.volume, tuning, variant)
    }

    fn build(
        gpu: &Gpu,
        scene: &Settings,
        volume: &dyn VolumeSource,
        tuning: Tuning,
        variant: RaycastVariant,
    ) -> Result<Self> {
        let grid = volume.grid();
        let mut params = RaycastParams::with_grid(scene, grid)?;
        if variant.depth && scene.sampling.blend.is_projection() {
            return Err(crate::cpu::depth_of_a_projection(scene.sampling.blend));
        }
        // The shader unrolls its sample loops N times (constant trip count):
        // beyond MAX_OVERSAMPLE the pipeline would take minutes to compile.
        // Larger N (converged references) is for the CPU renderer.
        if scene.sampling.oversample > MAX_OVERSAMPLE {
            return Err(Error::input(format!(
                "oversampling {} exceeds the GPU's {MAX_OVERSAMPLE} (larger N renders with --backend cpu or cpu-f64)",
                scene.sampling.oversample
            )));
        }
        let streamed = volume.as_volume().is_none();
        let variant = RaycastVariant {
            quads: takes_quads(gpu, &variant, &grid, &tuning, streamed),
            ..variant
        };
        let mut times = PrepareTimes::default();
        let spec = spec_constants_of(scene, tuning.workgroup);
        let perspective = scene.camera.projection == Projection::Perspective;
        let table_entries = scene.table();
        let plain = scene.transfer.table();
        let adaptive = scene.sampling.adaptive.map(|t| (t, plain.as_slice()));
        let reach = Reach::of(&scene.sampling);
        // The module and the pipeline (glslang's first compilation in a
        // process: 0.3 s, unless the module is on disk) on a thread of their
        // own, while this one uploads the volume and builds the skipping
        // structures.
        let (pipeline, volume_image, table, skipping, rect) = std::thread::scope(|threads| {
            let compiling = threads.spawn(|| -> Result<(Pipeline, [f64; 2], ModuleSource)> {
                let mut clock = std::time::Instant::now();
                let (spirv, source) = shader::raycast_from(variant)?;
                let shader_ms = lap(&mut clock);
                let interpolation = variant.interpolation;
                let pipeline =
                    gpu.raycast_pipeline(&spirv, &spec, tuning.workgroup, interpolation)?;
                Ok((pipeline, [shader_ms, lap(&mut clock)], source))
            });
            let job = VolumeJob {
                gpu,
                variant,
                tuning,
                reach,
                table: &table_entries,
                adaptive,
            };
            let (volume_image, skipping) = match volume.as_volume() {
                Some(volume) => job.whole(volume, &mut params, &mut times)?,
                None => job.streamed(volume, &mut params, &mut times)?,
            };
            let mut clock = std::time::Instant::now();
            let bound = scene.bound_table();
            let table = gpu.upload_tables(&bound, scene.interval_table().as_ref())?;
            times.upload_ms += lap(&mut clock);
            let empty_space = skipping.as_ref().map(|s| &s.empty_space);
            let rect = rendered_rect(&params, perspective, tuning.cull, empty_space);
            times.skipping_ms += lap(&mut clock);
            let (pipeline, [shader_ms, pipeline_ms], source) = compiling
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))?;
            times.shader_ms = shader_ms;
            times.shader_source = source;
            times.pipeline_ms = pipeline_ms;
            Ok((pipeline, volume_image, table, skipping, rect))
        })?;
        let oversample = scene.sampling.oversample;
        let (tile_rows, target_ms) = submission_plan(gpu, &params, oversample, tuning.submissions);
        Ok(PreparedScene {
            volume: volume_image,
            table,
            skipping,
            pipeline,
            tile_rows,
            target_ms,
            params,
            variant,
            spec,
            tuning,
            rect,
            prepare_times: times,
        })
    }

    /// The module its pipeline was compiled from.
    pub fn variant(&self) -> RaycastVariant {
        self.variant
    }

    /// Where `new` spent its time.
    pub fn prepare_times(&self) -> PrepareTimes {
        self.prepare_times
    }

    /// The driver's statistics of the pipeline's compiled code
    /// (`Pipeline::driver_statistics`; `None` without the extension).
    pub fn driver_statistics(&self) -> Result<Option<Vec<ExecutableStatistics>>> {
        self.pipeline.driver_statistics()
    }

    /// Replaces the transfer function (and the camera and the constants that
    /// shape no code) with `scene`'s, whose volume, variant and
    /// specialization constants (N, projection) must be this one's: uploads
    /// the new table and rebuilds the empty-space grid from the volume's brick
    /// ranges, without touching the volume or the pipeline.
    pub fn set_transfer(&mut self, gpu: &Gpu, scene: &Scene) -> Result<()> {
        self.set_transfer_with(gpu, scene, Rebuild::WhereNeeded)
    }

    /// `set_transfer`; `Rebuild::Always` rebuilds the skipping structures
    /// even where the transparent table entries did not change (to measure
    /// what a change that moves them costs).
    pub fn set_transfer_with(&mut self, gpu: &Gpu, scene: &Scene, rebuild: Rebuild) -> Result<()> {
        self.set_transfer_from(gpu, &scene.settings(), &scene.volume, rebuild)
    }

    /// `set_transfer_with` for a scene of `settings` over the volume that
    /// `source` reads (the one it was prepared with: `streamed`'s source).
    pub fn set_transfer_from(
        &mut self,
        gpu: &Gpu,
        settings: &Settings,
        source: &dyn VolumeSource,
        rebuild: Rebuild,
    ) -> Result<()> {
        let grid = source.grid();
        let base = variant_of(settings, grid.voxel_type);
        let variant = RaycastVariant {
            quads: self.volume.quads(),
            ..device_variant_of(gpu, base, &self.tuning)
        };
        let same_pipeline = variant == self.variant
            && spec_constants_of(settings, self.tuning.workgroup) == self.spec;
        if !same_pipeline || grid.dims != self.volume.dims() {
            return Err(Error::input(
                "set_transfer needs a scene with the same volume and pipeline",
            ));
        }
        let mut params = RaycastParams::with_grid(settings, grid)?;
        let table_entries = settings.table();
        let table =
            gpu.upload_tables(&settings.bound_table(), settings.interval_table().as_ref())?;
        if let Some(s) = &mut self.skipping {
            let slab_bytes = self.tuning.slab_bytes;
            let volume = (settings, source, slab_bytes);
            s.update(gpu, volume, &table_entries, &mut params, rebuild)?;
        }
        let empty_space = self.skipping.as_ref().map(|s| &s.empty_space);
        let cull = self.tuning.cull;
        let perspective = settings.camera.projection == Projection::Perspective;
        self.rect = rendered_rect(&params, perspective, cull, empty_space);
        self.table = table;
        (self.tile_rows, self.target_ms) = submission_plan(
            gpu,
            &params,
            settings.sampling.oversample,
            self.tuning.submissions,
        );
        self.params = params;
        Ok(())
    }

    /// Replaces the camera with `camera`, whose projection and image size
    /// must be this one's (the pipeline's constant and the frame's targets):
    /// only the constants and the culled rectangle change; the volume, the
    /// table, the skipping structures and the pipeline are kept.
    pub fn set_camera(&mut self, camera: &Camera) -> Result<()> {
        camera.validate()?;
        let size = [camera.width, camera.height];
        let perspective = camera.projection == Projection::Perspective;
        let was_perspective = self.spec.contains(&(SpecId::Perspective as u32, 1));
        if size != self.params.image_size || perspective != was_perspective {
            return Err(Error::input(
                "set_camera needs a camera of the same projection and image size",
            ));
        }
        self.params.aim(camera);
        let empty_space = self.skipping.as_ref().map(|s| &s.empty_space);
        self.rect = rendered_rect(&self.params, perspective, self.tuning.cull, empty_space);
        Ok(())
    }

    /// The constants the frames are rendered with.
    pub fn params(&self) -> &RaycastParams {
        &self.params
    }

    /// The pixels a frame renders; the others are the background.
    pub fn rect(&self) -> PixelRect {
        self.rect
    }

    /// Rows of the first submission (u32::MAX: the whole frame in one).
    pub fn tile_rows(&self) -> u32 {
        self.tile_rows
    }

    /// Device memory the volume occupies (in its native voxel type).
    pub fn volume_bytes(&self) -> u64 {
        self.volume.device_bytes()
    }

    /// Renders one frame, in submissions as the tuning's `Submissions` say.
    pub fn frame(&self, gpu: &Gpu) -> Result<GpuFrame> {
        self.frame_planned(gpu, self.tile_rows, self.target_ms)
    }

    /// Renders one frame in submissions of `rows` rows (rounded up to whole
    /// workgroups): the same image for any `rows`.
    pub fn frame_tiled(&self, gpu: &Gpu, rows: u32) -> Result<GpuFrame> {
        self.frame_planned(gpu, rows, None)
    }

    /// Renders one frame in bands of `rows` rows, each later one sized to
    /// take about `target_ms` where set: the same image for any plan.
    pub fn frame_planned(&self, gpu: &Gpu, rows: u32, target_ms: Option<f64>) -> Result<GpuFrame> {
        let size = self.params.image_size;
        let inputs = FrameInputs {
            volume: &self.volume,
            table: &self.table,
            empty_space: self.skipping.as_ref().map(|s| &s.grid),
            clear_cells: self.skipping.as_ref().map(|s| &s.cells),
        };
        let uniforms = bytemuck::bytes_of(&self.params);
        let [r, g, b] = self.params.background;
        let plan = FramePlan {
            tile_rows: rows,
            target_ms,
            permute_rows: self.tuning.permute_rows.unwrap_or(gpu.info().is_cpu()),
            rect: self.rect,
            fill: [r, g, b, 0.0], // `march` without samples: the background, opacity 0
            pass: None,
            depth: self.variant.depth,
        };
        let frame = gpu.dispatch_tiled(&self.pipeline, inputs, uniforms, size, plan)?;
        Ok(GpuFrame {
            image: Image {
                width: size[0],
                height: size[1],
                pixels: frame.pixels,
            },
            sample_counts: frame.sample_counts,
            gpu_ms: frame.gpu_ms,
            device_bytes: frame.device_bytes,
            tiles: frame.tiles,
            rect: self.rect,
            depths: self.variant.depth.then(|| {
                // Not reached (the shader's -1), and the pixels outside the
                // rendered rectangle, which see nothing: +inf.
                let [width, _] = size;
                let mut depths = frame.depths;
                let r = self.rect;
                for (i, d) in depths.iter_mut().enumerate() {
                    let (x, y) = ((i as u32) % width, (i as u32) / width);
                    let outside = x < r.x[0] || x >= r.x[1] || y < r.y[0] || y >= r.y[1];
                    if outside || *d < 0.0 {
                        *d = f32::INFINITY;
                    }
                }
                depths
            }),
        })
    }
}

/// Renders one frame of a scene on the GPU.
pub fn render(gpu: &Gpu, scene: &Scene) -> Result<GpuFrame> {
    PreparedScene::new(gpu, scene)?.frame(gpu)
}
