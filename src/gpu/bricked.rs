//! Bricked frames on one device: a volume too large for one 3D image or for
//! a memory budget, split by `crate::partition`, rendered one brick at a
//! time in visibility order (BRICKED passes, each continuing from the image
//! the last left), with one brick's voxels on the device and in host memory
//! at a time. The image equals the unbricked one: every ray keeps the whole
//! volume's segments, each brick composites those it owns, and the passes
//! run in the order the ray meets them.

use super::raycast::{device_variant_of, spec_constants_of, variant_of, DeviceSkipping, Tuning};
use super::{target_bytes, FrameInputs, FramePlan, Gpu, Pass, Pipeline, TableImage};
use crate::camera::Projection;
use crate::correction::MAX_OVERSAMPLE;
use crate::image::Image;
use crate::params::RaycastParams;
use crate::partition::{Brick, BrickLimits, Partition};
use crate::scene::{Sampling, Settings};
use crate::shader::{self, RaycastVariant};
use crate::skip::screen_rect::cells_rect;
use crate::skip::{PixelRect, Reach};
use crate::volume::{Grid, Volume, VolumeSource};
use crate::{Error, Result};

/// What one brick's pass took, for `render --json`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct BrickReport {
    /// The brick (`Partition::bricks` order).
    pub index: usize,
    /// Its cells, first and one past the last per axis.
    pub cells: [[u32; 3]; 2],
    /// The voxels it holds, ghosts included.
    pub voxels: [u32; 3],
    /// Device memory of its volume image and skipping structures.
    pub device_bytes: u64,
    /// Reading its voxels from the source.
    pub read_ms: f64,
    /// Uploading them, with its skipping structures built and uploaded.
    pub upload_ms: f64,
    /// Its pass, wall clock (submission to fence).
    pub render_ms: f64,
    /// Its pass on the device (timestamps), where the queue has them.
    pub gpu_ms: Option<f64>,
    /// Pixels its pass rendered (the rest cannot see its cells).
    pub pixels: u64,
    /// It was on the device already, kept from an earlier frame (nothing
    /// read or uploaded).
    pub resident: bool,
}

/// What the passes of a frame leave, before the background: premultiplied
/// colour and opacity per pixel, and the samples taken.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameState {
    /// RGBA, row-major, premultiplied, without the background.
    pub pixels: Vec<[f32; 4]>,
    /// Samples per pixel, row-major.
    pub sample_counts: Vec<u32>,
}

/// Some passes of a frame (`BrickedScene::passes`).
#[derive(Debug, Clone)]
pub struct Passes {
    /// What they leave.
    pub state: FrameState,
    /// Each pass's figures, in visibility order.
    pub bricks: Vec<BrickReport>,
    /// The most device memory held at once.
    pub peak_device_bytes: u64,
    /// Dispatch time summed over the passes, where the queue has timestamps.
    pub gpu_ms: Option<f64>,
}

/// A bricked frame: the image, the samples per pixel and what each brick took.
#[derive(Debug, Clone)]
pub struct BrickedFrame {
    /// The image, the background composited behind the last brick.
    pub image: Image,
    /// Samples per pixel, row-major, summed over the bricks.
    pub sample_counts: Vec<u32>,
    /// The passes, in visibility order.
    pub bricks: Vec<BrickReport>,
    /// The most device memory the frame held at once: the largest brick's
    /// with the table and the frame's targets.
    pub peak_device_bytes: u64,
    /// Dispatch time summed over the passes, where the queue has timestamps.
    pub gpu_ms: Option<f64>,
}

/// The module of a bricked pass for `scene` on `gpu` over `source`.
pub fn bricked_variant(gpu: &Gpu, scene: &Settings, source: &dyn VolumeSource) -> RaycastVariant {
    let base = variant_of(scene, source.grid().voxel_type);
    RaycastVariant {
        bricked: true,
        ..device_variant_of(gpu, base, &Tuning::default())
    }
}

/// The limits a brick of `scene` on `gpu` must keep within: the device's
/// longest 3D image side and, from `budget` (bytes of device memory for the
/// whole frame), what the table and the frame's targets leave; without a
/// budget, the device's largest allocation.
pub fn brick_limits(gpu: &Gpu, scene: &Settings, budget: Option<u64>) -> Result<BrickLimits> {
    let limits = &gpu.info().limits;
    let size = [scene.camera.width, scene.camera.height];
    // Each table entry is 16 bytes (RGBA32F); a pre-integrating scene's
    // interval table has the table's length squared.
    let entries = scene.table().len() as u64;
    let intervals = match scene.sampling.correction.is_preintegrated() {
        true => entries * entries,
        false => 0,
    };
    let fixed = target_bytes(size, std::mem::size_of::<RaycastParams>() as u64)
        + (entries + intervals) * 16;
    let max_bytes = match budget {
        None => limits.max_memory_allocation_size,
        Some(budget) => budget.checked_sub(fixed).filter(|&b| b > 0).ok_or_else(|| {
            Error::input(format!(
                "memory budget {budget} bytes is below the {fixed} bytes the {}x{} frame takes itself (its output image, sample counts, readback and table), before any brick",
                size[0], size[1]
            ))
        })?,
    };
    Ok(BrickLimits {
        max_side: limits.max_image_dimension_3d,
        max_bytes,
    })
}

/// The device memory of a brick of `size` voxels of `source`'s type for
/// `scene` on `gpu`: its image and skipping structures, as the driver counts
/// them.
fn brick_bytes(
    gpu: &Gpu,
    scene: &Settings,
    source: &dyn VolumeSource,
    size: [u32; 3],
) -> Result<u64> {
    let sampling = &scene.sampling;
    let skip = sampling.skip_empty.then_some(Tuning::default().brick_size);
    gpu.volume_bytes(size, source.grid().voxel_type, sampling.interpolation, skip)
}

/// Whether a volume of `source`'s shape needs bricks on `gpu` under `budget`:
/// it is longer than the device's 3D images or larger than the limits allow.
pub fn needs_bricks(
    gpu: &Gpu,
    scene: &Settings,
    source: &dyn VolumeSource,
    budget: Option<u64>,
) -> Result<bool> {
    let dims = source.grid().dims;
    let limits = brick_limits(gpu, scene, budget)?;
    Ok(dims.iter().any(|&d| d > limits.max_side)
        || brick_bytes(gpu, scene, source, dims)? > limits.max_bytes)
}

/// A scene prepared for bricked frames: its partition, pipeline and table
/// (the bricks' voxels are read and uploaded by each frame).
pub struct BrickedScene {
    grid: Grid,
    sampling: Sampling,
    projection: Projection,
    /// The transfer-function table, as bound (the bricks' skipping reads it).
    table_entries: Vec<[f32; 4]>,
    partition: Partition,
    pipeline: Pipeline,
    table: TableImage,
    params: RaycastParams,
    order: Vec<usize>,
    tuning: Tuning,
    /// Bricks kept on the device between frames (the same transfer
    /// function), by index, with their pass's constants and pixels.
    resident: std::cell::RefCell<std::collections::HashMap<usize, Kept>>,
    /// The device bytes resident bricks may take, leaving room for one
    /// more brick streamed through (the budget less the frame's own).
    resident_limit: u64,
    /// The device bytes of each brick, as the driver counts them.
    brick_bytes: Vec<u64>,
    /// The largest of them.
    largest_brick: u64,
    /// The device bytes of the frame's own targets and the table.
    fixed_bytes: u64,
}

/// A brick kept on the device: its images, its pass's constants, its pixels.
struct Kept {
    resident: Resident,
    params: RaycastParams,
    rect: PixelRect,
}

impl BrickedScene {
    /// Partitions `source`'s volume for `gpu` under `budget` (device bytes
    /// for the whole frame; `None`: the device's limits alone) and builds the
    /// pipeline and the table for `scene`'s transfer function, camera and
    /// sampling (its own volume is not used).
    pub fn new(
        gpu: &Gpu,
        scene: &Settings,
        source: &dyn VolumeSource,
        budget: Option<u64>,
    ) -> Result<Self> {
        Self::in_regions(gpu, scene, source, budget, 1)
    }

    /// `new` with the cells first cut into `regions` regions, one a process
    /// of a distributed render (`Partition::in_regions`); an error where the
    /// volume has too few cells for them.
    pub fn in_regions(
        gpu: &Gpu,
        scene: &Settings,
        source: &dyn VolumeSource,
        budget: Option<u64>,
        regions: usize,
    ) -> Result<Self> {
        let limits = brick_limits(gpu, scene, budget)?;
        let ghost = Partition::ghost(scene.needs_gradient(), Reach::of(&scene.sampling));
        let bytes = |size| brick_bytes(gpu, scene, source, size);
        let dims = source.grid().dims;
        let partition = Partition::in_regions(dims, ghost, limits, &bytes, regions)?;
        let mut bricked = Self::with_partition(gpu, scene, source, partition)?;
        bricked.resident_limit = bricked.resident_limit.min(limits.max_bytes);
        Ok(bricked)
    }

    /// `new` with a partition of the caller's (bricks stay resident within
    /// the device's memory, less the frame's own).
    pub fn with_partition(
        gpu: &Gpu,
        scene: &Settings,
        source: &dyn VolumeSource,
        partition: Partition,
    ) -> Result<Self> {
        scene.check_bricks()?;
        let grid = source.grid();
        if partition.dims() != grid.dims {
            return Err(Error::input("the partition is of another volume"));
        }
        if scene.sampling.oversample > MAX_OVERSAMPLE {
            return Err(Error::input(format!(
                "oversampling {} exceeds the GPU's {MAX_OVERSAMPLE} (larger N renders with --backend cpu or cpu-f64)",
                scene.sampling.oversample
            )));
        }
        let params = RaycastParams::with_grid(scene, grid)?;
        let tuning = Tuning::default();
        let variant = bricked_variant(gpu, scene, source);
        let spirv = shader::raycast(variant)?;
        let spec = spec_constants_of(scene, tuning.workgroup);
        let pipeline =
            gpu.raycast_pipeline(&spirv, &spec, tuning.workgroup, variant.interpolation)?;
        let table_entries = scene.table();
        let table = gpu.upload_tables(&table_entries, scene.interval_table().as_ref())?;
        let order = partition.visibility_order(&params, scene.camera.projection);
        let size = [scene.camera.width, scene.camera.height];
        let fixed =
            target_bytes(size, std::mem::size_of::<RaycastParams>() as u64) + table.device_bytes();
        let heap = gpu.info().limits.device_local_heap_bytes;
        let sizes = partition
            .bricks()
            .iter()
            .map(|b| brick_bytes(gpu, scene, source, b.size));
        let brick_bytes = sizes.collect::<Result<Vec<u64>>>()?;
        let largest_brick = brick_bytes.iter().copied().max().unwrap_or(0);
        Ok(BrickedScene {
            grid,
            sampling: scene.sampling,
            projection: scene.camera.projection,
            table_entries,
            partition,
            pipeline,
            table,
            params,
            order,
            tuning,
            resident: Default::default(),
            resident_limit: heap.saturating_sub(fixed),
            fixed_bytes: fixed,
            brick_bytes,
            largest_brick,
        })
    }

    /// The partition.
    pub fn partition(&self) -> &Partition {
        &self.partition
    }

    /// The bricks in the order every ray meets them.
    pub fn order(&self) -> &[usize] {
        &self.order
    }

    /// Whether `bricks` (indices), once streamed, all stay on the device for
    /// the next passes: then passes over bands of rows read and upload each
    /// brick once, not once a band.
    pub fn keeps(&self, bricks: impl IntoIterator<Item = usize>) -> bool {
        let total: u64 = bricks.into_iter().map(|b| self.brick_bytes[b]).sum();
        total + self.largest_brick <= self.resident_limit
    }

    /// One frame: each brick read from `source` (the volume `new` was given),
    /// uploaded with its skipping structures and rendered in a pass of its
    /// own over the pixels that can see it, front to back; the background
    /// composited on the host after the last.
    pub fn frame(&self, gpu: &Gpu, source: &dyn VolumeSource) -> Result<BrickedFrame> {
        let rows = [0, self.params.image_size[1]];
        let passes = self.passes(gpu, source, 0..self.order.len(), rows, None)?;
        Ok(BrickedFrame {
            image: self.finish(&passes.state),
            sample_counts: passes.state.sample_counts,
            bricks: passes.bricks,
            peak_device_bytes: passes.peak_device_bytes,
            gpu_ms: passes.gpu_ms,
        })
    }

    /// The passes of the bricks at `steps` of the visibility order (`order`),
    /// front to back, over the image's rows `rows[0]..rows[1]` (a band of
    /// them, or all), continuing from `before` (what the passes of the steps
    /// before left in those rows, in another process; `None`: from the
    /// start, the first step's). The state they leave is of those rows, and
    /// not finished: see `finish`.
    pub fn passes(
        &self,
        gpu: &Gpu,
        source: &dyn VolumeSource,
        steps: std::ops::Range<usize>,
        rows: [u32; 2],
        before: Option<&FrameState>,
    ) -> Result<Passes> {
        if source.grid() != self.grid {
            return Err(Error::input(
                "the source is not the volume the bricked scene was made for",
            ));
        }
        if steps.is_empty() || steps.end > self.order.len() {
            return Err(Error::input(format!(
                "passes {steps:?} of a frame of {} bricks",
                self.order.len()
            )));
        }
        let size = self.params.image_size;
        let uniform_len = std::mem::size_of::<RaycastParams>();
        // A band's passes from the start continue from an empty band: the
        // first pass's clear is of the whole image.
        let empty;
        let before = match before {
            None if rows != [0, size[1]] => {
                let pixels = size[0] as usize * rows[1].saturating_sub(rows[0]) as usize;
                empty = FrameState {
                    pixels: vec![[0.0; 4]; pixels],
                    sample_counts: vec![0; pixels],
                };
                Some(&empty)
            }
            before => before,
        };
        if let Some(state) = before {
            let (pixels, counts) = (&state.pixels, &state.sample_counts);
            gpu.write_frame_state((size, rows), uniform_len, pixels, counts)?;
        }
        let perspective = self.projection == Projection::Perspective;
        let mut reports = Vec::with_capacity(steps.len());
        let mut last = None;
        let mut gpu_ms = Some(0.0);
        let mut peak = 0;
        let (first_step, end) = (steps.start, steps.end);
        let mut kept = self.resident.borrow_mut();
        for step in steps {
            let index = self.order[step];
            let brick = &self.partition.bricks()[index];
            let mut clock = std::time::Instant::now();
            let (mut read_ms, mut upload_ms, mut streamed) = (0.0, 0.0, None);
            if !kept.contains_key(&index) {
                let voxels = source.read_box(brick.origin, brick.size)?;
                read_ms = lap(&mut clock);
                let (params, resident, rect) = self.upload(gpu, brick, &voxels, perspective)?;
                drop(voxels);
                upload_ms = lap(&mut clock);
                streamed = Some(Kept {
                    resident,
                    params,
                    rect,
                });
            }
            let was_kept = streamed.is_none();
            let Kept {
                resident,
                params,
                rect,
            } = match &streamed {
                Some(brick) => brick,
                None => &kept[&index],
            };
            let (params, rect) = (*params, *rect);
            let inputs = FrameInputs {
                volume: &resident.volume,
                table: &self.table,
                empty_space: resident.skipping.as_ref().map(|s| &s.grid),
                clear_cells: resident.skipping.as_ref().map(|s| &s.cells),
            };
            let plan = FramePlan {
                tile_rows: u32::MAX,
                target_ms: None,
                permute_rows: self.tuning.permute_rows.unwrap_or(gpu.info().is_cpu()),
                rect,
                fill: [0.0; 4], // nothing composited yet: premultiplied zero
                pass: Some(Pass {
                    first: step == first_step && before.is_none(),
                    last: step + 1 == end,
                    rows,
                }),
                depth: false,
            };
            let frame = gpu.dispatch_tiled(
                &self.pipeline,
                inputs,
                bytemuck::bytes_of(&params),
                size,
                plan,
            )?;
            let render_ms = lap(&mut clock);
            let device_bytes = resident.device_bytes();
            let kept_bytes: u64 = kept.values().map(|k| k.resident.device_bytes()).sum();
            let transient = if streamed.is_some() { device_bytes } else { 0 };
            peak = peak.max(self.fixed_bytes + kept_bytes + transient);
            // Kept for the next frames where the bricks kept and one more
            // streamed through still fit.
            if let Some(brick) = streamed.take() {
                if kept_bytes + device_bytes + self.largest_brick <= self.resident_limit {
                    kept.insert(index, brick);
                }
            }
            gpu_ms = gpu_ms.zip(frame.gpu_ms).map(|(a, b)| a + b);
            reports.push(BrickReport {
                index,
                cells: brick.cells,
                voxels: brick.size,
                device_bytes,
                read_ms,
                upload_ms,
                render_ms,
                gpu_ms: frame.gpu_ms,
                pixels: rect.within_rows(rows).pixels(),
                resident: was_kept,
            });
            last = Some(frame);
        }
        let Some(frame) = last else {
            return Err(Error::input("a partition without bricks"));
        };
        Ok(Passes {
            state: FrameState {
                pixels: frame.pixels,
                sample_counts: frame.sample_counts,
            },
            bricks: reports,
            peak_device_bytes: peak,
            gpu_ms,
        })
    }

    /// The image of a frame whose every pass has run: the shader's last step
    /// of `march`, once for every pixel, the background behind what the
    /// bricks composited.
    pub fn finish(&self, state: &FrameState) -> Image {
        let bg = self.params.background;
        let pixels = state
            .pixels
            .iter()
            .map(|&[r, g, b, a]| {
                let rest = 1.0 - a;
                [r + rest * bg[0], g + rest * bg[1], b + rest * bg[2], a]
            })
            .collect();
        let [width, height] = self.params.image_size;
        Image {
            width,
            height,
            pixels,
        }
    }

    /// Uploads one brick's voxels and (with skipping) its own structures;
    /// its pass's constants and the pixels that can see it.
    fn upload(
        &self,
        gpu: &Gpu,
        brick: &Brick,
        voxels: &Volume,
        perspective: bool,
    ) -> Result<(RaycastParams, Resident, PixelRect)> {
        let mut params = self.params;
        brick.describe(&mut params);
        let bytes = voxels.voxels().as_le_bytes();
        let interpolation = self.sampling.interpolation;
        let volume = gpu.upload_volume_as(
            brick.size,
            voxels.voxel_type(),
            &bytes,
            interpolation,
            false,
        )?;
        drop(bytes);
        let sampling = &self.sampling;
        let skipping = match sampling.skip_empty {
            true => Some(DeviceSkipping::new(
                gpu,
                voxels,
                Reach::of(sampling),
                &self.table_entries,
                None, // bricked renders refuse adaptive sampling
                &mut params,
                self.tuning.brick_size,
            )?),
            false => None,
        };
        let rect = match self.tuning.cull {
            true => {
                let grid = skipping.as_ref().map(|s| &s.empty_space);
                cells_rect(&params, brick.cells, grid, perspective)
            }
            false => PixelRect::full(params.image_size),
        };
        Ok((params, Resident { volume, skipping }, rect))
    }
}

/// One brick's images on the device, while its pass renders.
struct Resident {
    volume: super::VolumeImage,
    skipping: Option<DeviceSkipping>,
}

impl Resident {
    fn device_bytes(&self) -> u64 {
        self.volume.device_bytes()
            + self
                .skipping
                .as_ref()
                .map_or(0, |s| s.grid.device_bytes() + s.cells.device_bytes())
    }
}

/// Milliseconds since `start`, and restarts it.
fn lap(start: &mut std::time::Instant) -> f64 {
    let ms = start.elapsed().as_secs_f64() * 1e3;
    *start = std::time::Instant::now();
    ms
}
