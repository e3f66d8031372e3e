//! How frame time grows: against pixels, against N and against volume size,
//! with the device memory each volume takes. The ray caster's work is pixels
//! x samples per ray, so the figure to watch is the time per sample: flat
//! where the cost is linear, rising where something else (cache misses on
//! large volumes, dispatch overhead on tiny images) takes over.

use serde::Serialize;

use crate::camera::{Camera, Projection};
use crate::correction::Correction;
use crate::gpu::raycast::PreparedScene;
use crate::gpu::Gpu;
use crate::scene::{Sampling, Scene};
use crate::study::Progress;
use crate::transfer::TransferFunction;
use crate::volume::{marschner_lobb_as, VoxelType};
use crate::Result;

/// What to sweep. Every point renders the Marschner-Lobb signal in uint8 with
/// the `rings` transfer function from the built-in camera, early termination
/// off (so every point's samples are known and its cost is pixels x samples).
#[derive(Debug, Clone, Serialize)]
pub struct ScalingOptions {
    /// The correction.
    pub correction: Correction,
    /// Timed frames per point (after one untimed frame that compiles the pipeline).
    pub frames: usize,
    /// Image sides of the pixel sweep (square images; N and volume at their base).
    pub image_sides: Vec<u32>,
    /// N of the oversampling sweep.
    pub factors: Vec<u32>,
    /// Volume sides of the size sweep (cubes).
    pub volume_sides: Vec<u32>,
    /// The base point: image side, N, volume side.
    pub base: [u32; 3],
}

impl ScalingOptions {
    /// The full sweep: 64^2 to 1024^2 pixels, N = 1 to 32, volumes 64^3 to 512^3.
    pub fn full() -> Self {
        ScalingOptions {
            correction: Correction::Polyfit,
            frames: 5,
            image_sides: vec![64, 128, 256, 512, 1024],
            factors: vec![1, 2, 3, 5, 8, 16, 32],
            volume_sides: vec![64, 128, 256, 512],
            base: [256, 5, 128],
        }
    }

    /// A quick sweep (smoke tests, slow devices).
    pub fn quick() -> Self {
        ScalingOptions {
            correction: Correction::Polyfit,
            frames: 2,
            image_sides: vec![32, 64, 128],
            factors: vec![1, 2, 5],
            volume_sides: vec![16, 32, 64],
            base: [64, 2, 32],
        }
    }

    /// Frames rendered in all (for a progress bar).
    pub fn frame_count(&self) -> usize {
        (self.frames + 1) * (self.image_sides.len() + self.factors.len() + self.volume_sides.len())
    }
}

/// One measured point.
#[derive(Debug, Clone, Serialize)]
pub struct ScalingPoint {
    /// "pixels", "oversample" or "volume".
    pub sweep: &'static str,
    /// Image side (square).
    pub image_side: u32,
    /// N.
    pub oversample: u32,
    /// Volume side (cube).
    pub volume_side: u32,
    /// Median GPU time per frame (timestamp queries; wall clock where the queue has none), ms.
    pub median_ms: f64,
    /// Fastest and slowest frame, ms.
    pub range_ms: [f64; 2],
    /// Samples per frame.
    pub samples: u64,
    /// Median time per sample, ns.
    pub ns_per_sample: f64,
    /// Device memory of the volume image.
    pub volume_bytes: u64,
    /// Device memory of everything the frame binds (volume, table, output, buffers).
    pub device_bytes: u64,
    /// The probe's median time per sample on the same scene, ns
    /// (`PreparedScene::probe`: every sample's 8 loads and a max).
    pub probe_ns_per_sample: f64,
    /// The ray caster's samples per second as a share of the probe's.
    pub probe_share: f64,
}

/// The base scene at one point of a sweep.
fn scene(
    options: &ScalingOptions,
    image_side: u32,
    oversample: u32,
    volume_side: u32,
) -> Result<Scene> {
    let volume = marschner_lobb_as(volume_side, VoxelType::U8)?;
    let camera = Camera::orbit(
        volume.extent(),
        crate::scene::DEFAULT_AZIMUTH,
        crate::scene::DEFAULT_ELEVATION,
        Projection::Perspective,
        image_side,
        image_side,
    );
    Ok(Scene {
        transfer: TransferFunction::preset("rings", [0.0, 255.0])?,
        volume,
        camera,
        sampling: Sampling {
            oversample,
            adaptive: None,
            correction: options.correction,
            termination: Sampling::NO_TERMINATION,
            jitter: None,
            skip_empty: true,
            interpolation: Default::default(),
            blend: Default::default(),
            depth_threshold: Sampling::DEFAULT_DEPTH_THRESHOLD,
            cutaway: Default::default(),
        },
        lighting: None,
    })
}

/// A frame's GPU time (timestamps; wall clock where the queue has none), ms.
fn timed_frame(gpu: &Gpu, prepared: &PreparedScene) -> Result<f64> {
    let started = std::time::Instant::now();
    let frame = prepared.frame(gpu)?;
    Ok(frame
        .gpu_ms
        .unwrap_or(started.elapsed().as_secs_f64() * 1e3))
}

/// Times one point, the ray caster's frames interleaved with the probe's.
fn measure(
    gpu: &Gpu,
    scene: &Scene,
    sweep: &'static str,
    frames: usize,
    progress: &dyn Progress,
) -> Result<ScalingPoint> {
    let prepared = PreparedScene::new(gpu, scene)?;
    let probe = PreparedScene::probe(gpu, scene)?;
    let first = prepared.frame(gpu)?; // compiles the pipelines on lavapipe
    let probe_samples: u64 = probe
        .frame(gpu)?
        .sample_counts
        .iter()
        .map(|&s| s as u64)
        .sum();
    progress.tick();
    let samples: u64 = first.sample_counts.iter().map(|&s| s as u64).sum();
    let mut times = Vec::with_capacity(frames);
    let mut probe_times = Vec::with_capacity(frames);
    for _ in 0..frames.max(1) {
        times.push(timed_frame(gpu, &prepared)?);
        probe_times.push(timed_frame(gpu, &probe)?);
        progress.tick();
    }
    times.sort_by(f64::total_cmp);
    probe_times.sort_by(f64::total_cmp);
    let median_ms = times[times.len() / 2];
    let ns_per_sample = median_ms * 1e6 / samples.max(1) as f64;
    let probe_ns_per_sample =
        probe_times[probe_times.len() / 2] * 1e6 / probe_samples.max(1) as f64;
    Ok(ScalingPoint {
        sweep,
        image_side: scene.camera.width,
        oversample: scene.sampling.oversample,
        volume_side: scene.volume.dims()[0],
        median_ms,
        range_ms: [times[0], times[times.len() - 1]],
        samples,
        ns_per_sample,
        volume_bytes: prepared.volume_bytes(),
        device_bytes: first.device_bytes,
        probe_ns_per_sample,
        probe_share: probe_ns_per_sample / ns_per_sample,
    })
}

/// Runs the three sweeps, in the order pixels, N, volume size.
pub fn run(
    gpu: &Gpu,
    options: &ScalingOptions,
    progress: &dyn Progress,
) -> Result<Vec<ScalingPoint>> {
    let [side, n, volume] = options.base;
    let mut points = Vec::new();
    progress.phase("pixels");
    for &s in &options.image_sides {
        let scene = scene(options, s, n, volume)?;
        points.push(measure(gpu, &scene, "pixels", options.frames, progress)?);
    }
    progress.phase("oversampling");
    for &f in &options.factors {
        let scene = scene(options, side, f, volume)?;
        points.push(measure(
            gpu,
            &scene,
            "oversample",
            options.frames,
            progress,
        )?);
    }
    progress.phase("volume size");
    for &v in &options.volume_sides {
        let scene = scene(options, side, n, v)?;
        points.push(measure(gpu, &scene, "volume", options.frames, progress)?);
    }
    Ok(points)
}

/// The markdown report: a table per sweep, time per sample against the
/// sweep's base point.
pub fn markdown(points: &[ScalingPoint], options: &ScalingOptions, device: &str) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let [side, n, volume] = options.base;
    let _ = writeln!(
        out,
        "# Scaling\n\nDevice: {device}. Marschner-Lobb signal in uint8, `rings`, perspective, \
         `{}`, early termination off; base point {side}x{side} pixels, N = {n}, {volume}^3 voxels. \
         Median of {} frames after one untimed frame (GPU timestamps). \
         `ns/sample` relative to the sweep's base point: 1.00 is linear in pixels x samples. \
         `probe`: the probe's ns/sample on the same scene, its frames interleaved (every \
         sample's 8 volume loads and a max; no skipping or termination), and `share` the ray \
         caster's samples/s as a share of the probe's.\n",
        options.correction, options.frames
    );
    for (sweep, title) in [
        ("pixels", "Time against pixels"),
        ("oversample", "Time against N"),
        ("volume", "Time and memory against volume size"),
    ] {
        let rows: Vec<&ScalingPoint> = points.iter().filter(|p| p.sweep == sweep).collect();
        let base = rows
            .iter()
            .find(|p| p.image_side == side && p.oversample == n && p.volume_side == volume)
            .or(rows.first())
            .map_or(1.0, |p| p.ns_per_sample);
        let _ = writeln!(
            out,
            "## {title}\n\n| pixels | N | volume | ms (median) | min-max ms | samples | ns/sample | vs base | probe ns/sample | share | volume MiB | device MiB |\n|---|---|---|---|---|---|---|---|---|---|---|---|"
        );
        for p in rows {
            let _ = writeln!(
                out,
                "| {0}x{0} | {1} | {2}^3 | {3:.2} | {4:.2}-{5:.2} | {6} | {7:.3} | {8:.2} | {11:.3} | {12:.0}% | {9:.1} | {10:.1} |",
                p.image_side,
                p.oversample,
                p.volume_side,
                p.median_ms,
                p.range_ms[0],
                p.range_ms[1],
                p.samples,
                p.ns_per_sample,
                p.ns_per_sample / base,
                p.volume_bytes as f64 / (1 << 20) as f64,
                p.device_bytes as f64 / (1 << 20) as f64,
                p.probe_ns_per_sample,
                100.0 * p.probe_share,
            );
        }
        out.push('\n');
    }
    out
}
