//! The JSON reports that `voxcast ... --json` prints and the Python package
//! returns as dicts: one definition for both.

use serde::Serialize;
use serde_json::{json, Value};

use crate::gpu::Gpu;
use crate::metrics::Difference;
use crate::volume::Grid;
use crate::{cpu, gpu, metrics, Result, Scene, Settings};

/// A scene's settings, as every report gives them.
pub fn settings(scene: &Scene) -> Value {
    settings_of(&scene.settings(), scene.volume.grid())
}

/// `settings` of `settings` over a volume of shape `v`.
pub fn settings_of(settings: &Settings, v: Grid) -> Value {
    let c = &settings.camera;
    json!({
        "volume_dims": v.dims,
        "voxel_type": v.voxel_type.name(),
        "spacing": v.spacing,
        "window": settings.transfer.window,
        "projection": c.projection,
        "size": [c.width, c.height],
        "oversample": settings.sampling.oversample,
        // Adaptive sampling's error target (`oversample` is then the largest N).
        "auto_error": settings.sampling.adaptive.map(|a| a.error),
        "correction": settings.sampling.correction,
        "termination": settings.sampling.termination,
        "jitter_seed": settings.sampling.jitter,
        "interpolation": settings.sampling.interpolation.name(),
        "gradient_opacity": settings.transfer.gradient_opacity.as_ref().map(|g| g.points()),
        "lighting": settings.lighting.map(|l| json!({
            "ambient": l.ambient, "diffuse": l.diffuse, "specular": l.specular, "shininess": l.shininess,
        })),
    })
}

/// `voxcast fit-error --json`: the fit error of the fast corrections over
/// the segments the scene's rays traverse.
pub fn fit_error(scene: &Scene) -> Result<Value> {
    let report = crate::fit_error::fit_error(scene)?;
    Ok(json!({ "command": "fit-error", "settings": settings(scene), "fit_error": report }))
}

/// The bounds `voxcast compare` holds a GPU frame to against the CPU's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tolerance {
    /// Largest allowed |GPU - CPU| in any channel of the float image.
    pub max_tolerance: f64,
    /// Largest allowed mean |GPU - CPU| in any channel.
    pub mean_tolerance: f64,
}

impl Tolerance {
    /// `voxcast compare`'s defaults.
    pub const DEFAULT: Tolerance = Tolerance {
        max_tolerance: 1e-3,
        mean_tolerance: 1e-5,
    };
}

/// `voxcast compare --json`: one frame on the GPU and on the CPU reference
/// (f32), and how far apart they are.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// "compare".
    pub command: &'static str,
    /// The GPU's name.
    pub device: String,
    /// The scene's settings (`settings`).
    pub settings: Value,
    /// Per channel, GPU against CPU.
    pub difference: Difference,
    /// Pixels whose rays took a different number of samples.
    pub sample_count_mismatches: usize,
    /// The bounds.
    #[serde(flatten)]
    pub tolerance: Tolerance,
    /// Whether the difference is within them.
    pub pass: bool,
    /// The frame's pixels.
    #[serde(skip)]
    pub pixels: usize,
}

/// Renders `scene` on `gpu` and on the CPU and compares the frames.
pub fn compare(gpu: &Gpu, scene: &Scene, tolerance: Tolerance) -> Result<Comparison> {
    let on_gpu = gpu::raycast::render(gpu, scene)?;
    let on_cpu = cpu::render::<f32>(scene)?;
    let difference = metrics::difference(&on_gpu.image, &on_cpu.image)?;
    let sample_count_mismatches = on_gpu
        .sample_counts
        .iter()
        .zip(&on_cpu.sample_counts)
        .filter(|(a, b)| a != b)
        .count();
    let pass = difference.max() <= tolerance.max_tolerance
        && difference.mean() <= tolerance.mean_tolerance;
    Ok(Comparison {
        command: "compare",
        device: gpu.info().name.clone(),
        settings: settings(scene),
        difference,
        sample_count_mismatches,
        tolerance,
        pass,
        pixels: on_gpu.image.pixels.len(),
    })
}
