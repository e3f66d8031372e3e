//! The CPU reference renderer: the shader's algorithm in Rust, one pixel per
//! rayon task, in f32 (to compare with the GPU) or f64 (for references).

pub mod raycast;
pub mod real;

use rayon::prelude::*;

/// Where a frame is computed: the command line's `--backend`, the Python
/// package's `backend=` (both spelled gpu, cpu, cpu-f64).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// The Vulkan compute shader.
    #[default]
    Gpu,
    /// The CPU reference in f32.
    Cpu,
    /// The CPU reference in f64.
    CpuF64,
}

use crate::camera::Projection;
use crate::image::Image;
use crate::params::RaycastParams;
use crate::partition::{Brick, Partition};
use crate::scene::{Scene, Settings};
use crate::skip::{ClearCells, Reach, Skipping, BRICK_SIZE};
use crate::volume::{Volume, VolumeSource};
use crate::Result;
pub use raycast::{Arithmetic, Reads};
use raycast::{Params, Raycaster, Spec};
use real::Real;

/// A CPU frame: the image and the samples each pixel took.
#[derive(Debug, Clone)]
pub struct CpuFrame {
    /// The image.
    pub image: Image,
    /// Samples per pixel, row-major.
    pub sample_counts: Vec<u32>,
    /// The image reads all rays made, as the shader makes them.
    pub reads: Reads,
}

/// A scene's data as the CPU ray caster binds it, in precision R: what the
/// GPU gets as images, buffers and constants.
pub struct Bound<R> {
    params: Params<R>,
    spec: Spec,
    volume: Vec<R>,
    table: Vec<[R; 4]>,
    /// The interval table's entries (none but for `preintegrated`).
    intervals: Vec<[R; 4]>,
    /// The empty-space grid's distances (none without `skip_empty`).
    empty_space: Vec<u8>,
    /// The clear-cell bits (none without `skip_empty`).
    clear_cells: Option<ClearCells>,
    size: [u32; 2],
}

impl<R: Real> Bound<R> {
    /// Normalises the voxels as the GPU reads them, builds the table and
    /// (with `skip_empty`) the empty-space grid, as the GPU's `PreparedScene`.
    pub fn new(scene: &Scene) -> Result<Self> {
        Self::with_brick_size(scene, BRICK_SIZE)
    }

    /// `new` with bricks of `brick_size` cells per axis.
    pub fn with_brick_size(scene: &Scene, brick_size: u32) -> Result<Self> {
        let mut constants = RaycastParams::new(scene)?;
        let voxels = scene.volume.voxels();
        let table = scene.table();
        let (mut empty_space, mut clear_cells) = (Vec::new(), None);
        if scene.sampling.skips_empty() {
            let skipping = Skipping::new(scene, brick_size)?;
            let maps = skipping.build(&scene.volume, &table, &mut constants);
            let plain = scene.transfer.table();
            let adaptive = scene
                .sampling
                .adaptive
                .map(|target| (target, plain.as_slice()));
            empty_space = skipping.bound_grid(&maps, adaptive, &constants);
            clear_cells = Some(maps.clear_cells);
        }
        Ok(Bound {
            params: Params::of(&constants),
            spec: Spec::of(&scene.settings()),
            volume: voxels.map_normalised(0..voxels.len(), R::of),
            table: scene.bound_table().iter().map(|e| e.map(R::of)).collect(),
            intervals: intervals_of(&scene.settings()),
            empty_space,
            clear_cells,
            size: constants.image_size,
        })
    }

    /// The ray caster over this data, in the shader's order of operations.
    pub fn raycaster(&self) -> Raycaster<'_, R> {
        self.raycaster_in(Arithmetic::Shader)
    }

    /// The ray caster over this data, in the given order of operations.
    pub fn raycaster_in(&self, arithmetic: Arithmetic) -> Raycaster<'_, R> {
        Raycaster {
            params: self.params,
            spec: self.spec,
            arithmetic,
            volume: &self.volume,
            table: &self.table,
            intervals: &self.intervals,
            empty_space: &self.empty_space,
            clear_cells: self.clear_cells.as_ref(),
        }
    }

    /// One brick of a bricked render (src/partition.rs) of `scene`, whose
    /// volume's shape `params` were made for: `voxels`, the brick's, bound
    /// as the BRICKED shader binds them, with skipping structures of their own.
    pub fn for_brick(
        scene: &Settings,
        params: &RaycastParams,
        brick: &Brick,
        voxels: &Volume,
    ) -> Result<Self> {
        let mut constants = *params;
        brick.describe(&mut constants);
        let table = scene.table();
        let (mut empty_space, mut clear_cells) = (Vec::new(), None);
        let sampling = &scene.sampling;
        if sampling.skip_empty {
            let skipping = Skipping::of(voxels, Reach::of(sampling), BRICK_SIZE)?;
            let maps = skipping.build(voxels, &table, &mut constants);
            empty_space = maps.empty_space.distances().to_vec();
            clear_cells = Some(maps.clear_cells);
        }
        let values = voxels.voxels();
        Ok(Bound {
            params: Params::of(&constants),
            spec: Spec {
                bricked: true,
                ..Spec::of(scene)
            },
            volume: values.map_normalised(0..values.len(), R::of),
            table: table.iter().map(|e| e.map(R::of)).collect(),
            intervals: intervals_of(scene),
            empty_space,
            clear_cells,
            size: constants.image_size,
        })
    }

    /// Image width and height.
    pub fn size(&self) -> [u32; 2] {
        self.size
    }

    /// Casts as the shader's COMPACT_SEGMENTS does (the same image; the
    /// per-segment methods read the table twice).
    pub fn set_compact_segments(&mut self, on: bool) {
        self.spec.compact_segments = on;
    }

    /// A frame of this data, every pixel, in the shader's order of operations.
    pub fn render(&self) -> CpuFrame {
        self.render_in(Arithmetic::Shader)
    }

    /// A frame of this data, every pixel, in the given order of operations.
    pub fn render_in(&self, arithmetic: Arithmetic) -> CpuFrame {
        let caster = self.raycaster_in(arithmetic);
        every_pixel(&caster, self.size, |ray, pixel| {
            caster.march_counted(ray, pixel)
        })
    }
}

/// The interval table's entries in precision R, where `scene` pre-integrates.
fn intervals_of<R: Real>(scene: &Settings) -> Vec<[R; 4]> {
    scene.interval_table().map_or(Vec::new(), |t| {
        t.entries().iter().map(|e| e.map(R::of)).collect()
    })
}

impl Spec {
    /// The variant of an unbricked frame of `scene`.
    fn of(scene: &Settings) -> Spec {
        Spec {
            oversample: scene.sampling.oversample as usize,
            correction: scene.sampling.correction,
            perspective: scene.camera.projection == Projection::Perspective,
            lighting: scene.lighting.is_some(),
            jitter: scene.sampling.jitter.is_some(),
            // As the GPU's module.
            skip_empty: scene.sampling.skips_empty(),
            compact_segments: false,
            bricked: false,
            blend: scene.sampling.blend,
            clip: scene.sampling.cutaway.is_active(),
            gradient_opacity: scene.transfer.gradient_opacity.is_some(),
            adaptive: scene.sampling.adaptive.is_some(),
        }
    }
}

/// Renders `scene`'s camera, transfer function and sampling over the volume
/// of `source` brick by brick (`partition`'s bricks of it), in visibility
/// order, each pass continuing from the last (BRICKED, as the GPU's bricked
/// render): the image of the whole volume, with at most one brick's voxels
/// in memory.
pub fn render_bricked<R: Real>(
    scene: &Settings,
    source: &dyn VolumeSource,
    partition: &Partition,
) -> Result<CpuFrame> {
    scene.check_bricks()?;
    let grid = source.grid();
    let params = RaycastParams::with_grid(scene, grid)?;
    let [width, height] = params.image_size;
    let mut state = vec![([R::zero(); 4], 0u32); (width * height) as usize];
    for i in partition.visibility_order(&params, scene.camera.projection) {
        let brick = &partition.bricks()[i];
        let voxels = source.read_box(brick.origin, brick.size)?;
        let bound = Bound::<R>::for_brick(scene, &params, brick, &voxels)?;
        drop(voxels);
        let caster = bound.raycaster();
        state.par_iter_mut().enumerate().for_each(|(i, before)| {
            let pixel = [i as u32 % width, i as u32 / width];
            *before = caster.march_from(&caster.camera_ray(pixel), pixel, *before);
        });
    }
    let bg = params.background.map(R::of);
    let (pixels, sample_counts) = state
        .into_iter()
        .map(|([r, g, b, a], samples)| {
            // The shader's last step of `march`: the background once, behind.
            let rest = R::one() - a;
            let rgba = [r + rest * bg[0], g + rest * bg[1], b + rest * bg[2], a];
            (rgba.map(R::as_f32), samples)
        })
        .unzip();
    Ok(CpuFrame {
        image: Image {
            width,
            height,
            pixels,
        },
        sample_counts,
        reads: Reads::default(),
    })
}

/// Renders a scene on the CPU in precision R.
pub fn render<R: Real>(scene: &Scene) -> Result<CpuFrame> {
    render_in::<R>(scene, Arithmetic::Shader)
}

/// Renders a scene on the CPU in precision R and the given order of
/// operations (`Arithmetic::Reordered` is for testing comparisons only).
pub fn render_in<R: Real>(scene: &Scene, arithmetic: Arithmetic) -> Result<CpuFrame> {
    Ok(Bound::<R>::new(scene)?.render_in(arithmetic))
}

/// A frame of a composited scene on the CPU in precision R with each
/// pixel's depth (the shader's DEPTH; `gpu::raycast::GpuFrame::depths`),
/// row-major, +inf where the opacity never reaches the threshold.
pub fn render_with_depths<R: Real>(scene: &Scene) -> Result<(CpuFrame, Vec<f32>)> {
    if scene.sampling.blend.is_projection() {
        return Err(depth_of_a_projection(scene.sampling.blend));
    }
    let bound = Bound::<R>::new(scene)?;
    let caster = bound.raycaster();
    let [width, height] = bound.size();
    let results: Vec<([f32; 4], u32, f32)> = (0..width * height)
        .into_par_iter()
        .map(|i| {
            let pixel = [i % width, i / width];
            let (rgba, samples, depth) = caster.march_with_depth(&caster.camera_ray(pixel), pixel);
            (rgba.map(R::as_f32), samples, depth.as_f32())
        })
        .collect();
    let frame = CpuFrame {
        image: Image {
            width,
            height,
            pixels: results.iter().map(|r| r.0).collect(),
        },
        sample_counts: results.iter().map(|r| r.1).collect(),
        reads: Reads::default(),
    };
    Ok((frame, results.iter().map(|r| r.2).collect()))
}

/// Why a projection has no depth image.
pub fn depth_of_a_projection(blend: crate::scene::Blend) -> crate::Error {
    crate::Error::input(format!(
        "a depth image is where a composited ray's opacity reaches the threshold; the {} projection composites nothing",
        blend.name()
    ))
}

/// The probe's frame (`gpu::raycast::PreparedScene::probe`) on the CPU.
pub fn probe<R: Real>(scene: &Scene) -> Result<CpuFrame> {
    let bound = Bound::<R>::new(scene)?;
    let caster = bound.raycaster();
    Ok(every_pixel(&caster, bound.size(), |ray, _| {
        caster.probe_march(ray)
    }))
}

/// A frame of `march`'s results for every pixel's ray, one rayon task each.
fn every_pixel<R: Real>(
    caster: &Raycaster<'_, R>,
    [width, height]: [u32; 2],
    march: impl Fn(&raycast::Ray<R>, [u32; 2]) -> ([R; 4], u32, Reads) + Sync,
) -> CpuFrame {
    let results: Vec<([f32; 4], u32, Reads)> = (0..width * height)
        .into_par_iter()
        .map(|i| {
            let pixel = [i % width, i / width];
            let (rgba, samples, reads) = march(&caster.camera_ray(pixel), pixel);
            (rgba.map(R::as_f32), samples, reads)
        })
        .collect();
    let mut frame = CpuFrame {
        image: Image {
            width,
            height,
            pixels: Vec::with_capacity(results.len()),
        },
        sample_counts: Vec::with_capacity(results.len()),
        reads: Reads::default(),
    };
    for (rgba, samples, reads) in results {
        frame.image.pixels.push(rgba);
        frame.sample_counts.push(samples);
        frame.reads += reads;
    }
    frame
}

/// The image reads and samples of every `stride`-th pixel of every
/// `stride`-th row, as the shader makes them (the CPU port, in f32), with
/// COMPACT_SEGMENTS where `compact_segments`: a GPU render's reads per
/// sample without a whole CPU frame.
pub fn count_reads(scene: &Scene, stride: u32, compact_segments: bool) -> Result<(Reads, u64)> {
    let mut bound = Bound::<f32>::new(scene)?;
    bound.set_compact_segments(compact_segments);
    let caster = bound.raycaster();
    let [width, height] = bound.size();
    let stride = stride.max(1);
    let (columns, rows) = (width.div_ceil(stride), height.div_ceil(stride));
    Ok((0..columns * rows)
        .into_par_iter()
        .map(|i| {
            let pixel = [i % columns * stride, i / columns * stride];
            let (_, samples, reads) = caster.march_counted(&caster.camera_ray(pixel), pixel);
            (reads, samples as u64)
        })
        .reduce(
            || (Reads::default(), 0),
            |(mut a, n), (b, m)| {
                a += b;
                (a, n + m)
            },
        ))
}
