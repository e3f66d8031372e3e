//! The speed/accuracy trade study: every method at every N, timed on the GPU
//! side by side (interleaved frame by frame) and measured against stated
//! references.

mod front;
mod plot;
mod reference;
mod report;
pub mod scaling;
mod timing;

pub use front::{pareto_front, FrontPoint, ERROR_RESOLUTION};
pub use plot::{scaling_plot, trade_plot, Series};
pub use reference::{analytic_marschner_lobb, converged_reference, unit_reference};
pub use report::{heat_map, markdown, trade_series, write_markdown};
pub use scaling::{ScalingOptions, ScalingPoint};
pub use timing::{time_interleaved, time_methods, Progress, Timing};

use serde::Serialize;

use crate::adaptive::{LEVELS, MAX_AUTO_OVERSAMPLE};
use crate::correction::Correction;
use crate::gpu::Gpu;
use crate::image::Image;
use crate::metrics::{image_error, ImageError};
use crate::preintegration::{resolution_error, IntervalTable};
use crate::scene::{Interpolation, Sampling, Scene};
use crate::{Error, Result};

/// A scene to study, with the label the reports give it.
#[derive(Debug, Clone)]
pub struct StudyScene {
    /// How reports name it (a file path, or the built-in scene's name).
    pub label: String,
    /// The scene (its N and correction are replaced by the study's).
    pub scene: Scene,
    /// The volume is the built-in Marschner-Lobb signal: measure against the
    /// analytically integrated signal too.
    pub marschner_lobb: bool,
}

/// One extra scene's timings.
#[derive(Debug, Clone, Serialize)]
pub struct SceneTimings {
    /// The scene's label.
    pub scene: String,
    /// Its timings.
    pub timings: Vec<Timing>,
}

/// The images a study compared, for writing out.
#[derive(Debug, Clone)]
pub struct StudyImages {
    /// The unit-sampling reference.
    pub unit: Image,
    /// The converged reference.
    pub converged: Image,
    /// The analytic reference (Marschner-Lobb only).
    pub analytic: Option<Image>,
    /// The last GPU frame of every method at every N.
    pub frames: Vec<MethodImage>,
}

/// A method's image at one N.
pub type MethodImage = (Correction, u32, Image);

/// Everything a study measured.
#[derive(Debug, Clone, Serialize)]
pub struct Study {
    /// The main scene's label.
    pub scene: String,
    /// The methods, in timing order.
    pub methods: Vec<Correction>,
    /// The oversampling factors.
    pub factors: Vec<u32>,
    /// Timed frames per method and factor.
    pub frames: usize,
    /// Untimed rounds first.
    pub warmup: usize,
    /// The main scene's timings.
    pub timings: Vec<Timing>,
    /// Timings of the extra scenes.
    pub extra_scenes: Vec<SceneTimings>,
    /// The paper's speed figures, per scene and N.
    pub speed: Vec<SpeedRow>,
    /// The main scene's errors, per method and N.
    pub errors: Vec<ErrorRow>,
    /// Hardware interpolation against exact, per N (`StudyOptions::interpolation_method`).
    pub interpolation: Vec<InterpolationRow>,
    /// The converged reference against twice its N.
    pub reference_check: ReferenceCheck,
    /// Pre-integration's interval tables, per N (where `preintegrated` is
    /// among the methods): their build time and resolution.
    pub interval_tables: Vec<IntervalTableRow>,
    /// Adaptive sampling's series (`StudyOptions::adaptive_targets`): its
    /// method at uniform N = `MAX_AUTO_OVERSAMPLE`, then at each target.
    pub adaptive: Vec<AdaptiveRow>,
    /// For each frame time, the most accurate (method, N) measured (against
    /// the converged reference): every point of the trade plot that no
    /// other beats in both.
    pub front: Vec<FrontPoint>,
    /// Whether that error is below every method's.
    pub reference_converged: bool,
    /// The images (not serialised).
    #[serde(skip)]
    pub images: StudyImages,
}

/// Runs a study: times every method at every N on `main` and the `extra`
/// scenes (GPU), then measures the main scene's frames against the references
/// (CPU, f64).
pub fn run(
    gpu: &Gpu,
    main: &StudyScene,
    extra: &[StudyScene],
    options: &StudyOptions,
    progress: &dyn Progress,
) -> Result<Study> {
    if options.factors.is_empty() || options.frames == 0 || options.methods.is_empty() {
        return Err(Error::input(
            "the study needs at least one method, one factor and one frame",
        ));
    }
    let time_scene = |s: &StudyScene| -> Result<(Vec<Timing>, Vec<MethodImage>)> {
        let (mut timings, mut frames) = (Vec::new(), Vec::new());
        for &n in &options.factors {
            progress.phase(&format!("timing {} x{n}", short(&s.label)));
            let mut scene = s.scene.clone();
            scene.sampling.oversample = n;
            let (t, f) = time_methods(
                gpu,
                &scene,
                &options.methods,
                options.frames,
                options.warmup,
                progress,
            )?;
            timings.extend(t);
            frames.extend(options.methods.iter().zip(f).map(|(&m, f)| (m, n, f.image)));
        }
        Ok((timings, frames))
    };
    let (timings, frames) = time_scene(main)?;
    // Exact and hardware interpolation, interleaved, for one method at each N.
    let mut filtered = Vec::new(); // (n, per-round ms of exact and hardware, their last images)
    if let Some(method) = options.interpolation_method {
        for &n in &options.factors {
            progress.phase(&format!("interpolation x{n}"));
            let scenes = Interpolation::ALL.map(|interpolation| {
                let mut scene = main.scene.clone();
                scene.sampling.oversample = n;
                scene.sampling.correction = method;
                scene.sampling.interpolation = interpolation;
                scene
            });
            let (times, last) =
                time_interleaved(gpu, &scenes, options.frames, options.warmup, progress)?;
            filtered.push((n, times, last));
        }
    }
    // Adaptive sampling: its method at uniform N = the cap and at each
    // target, interleaved frame by frame.
    let mut adaptive_frames = None;
    if let (Some(method), false) = (options.adaptive_method, options.adaptive_targets.is_empty()) {
        progress.phase("adaptive sampling");
        let mut uniform = main.scene.clone();
        uniform.sampling.oversample = MAX_AUTO_OVERSAMPLE;
        uniform.sampling.adaptive = None;
        uniform.sampling.correction = method;
        let mut scenes = vec![uniform.clone()];
        for &target in &options.adaptive_targets {
            let mut scene = uniform.clone();
            (scene.sampling.oversample, scene.sampling.adaptive) = Sampling::auto(target)?;
            scenes.push(scene);
        }
        let (times, last) =
            time_interleaved(gpu, &scenes, options.frames, options.warmup, progress)?;
        adaptive_frames = Some((scenes, times, last));
    }
    let mut speed: Vec<SpeedRow> = options
        .factors
        .iter()
        .map(|&n| SpeedRow::from_timings(&main.label, n, &timings))
        .collect();
    let mut extra_scenes = Vec::new();
    for s in extra {
        let (t, _) = time_scene(s)?;
        speed.extend(
            options
                .factors
                .iter()
                .map(|&n| SpeedRow::from_timings(&s.label, n, &t)),
        );
        extra_scenes.push(SceneTimings {
            scene: s.label.clone(),
            timings: t,
        });
    }

    progress.phase("references (CPU, f64)");
    let unit = unit_reference(&main.scene)?;
    let converged = converged_reference(&main.scene, options.reference_n)?;
    let double = converged_reference(&main.scene, 2 * options.reference_n)?;
    let reference_check = ReferenceCheck {
        oversample: options.reference_n,
        vs_double: image_error(&converged, &double)?,
    };
    let analytic = match main.marschner_lobb {
        true => Some(analytic_marschner_lobb(&main.scene, options.reference_n)?),
        false => None,
    };
    let errors = frames
        .iter()
        .map(|(method, n, image)| {
            Ok(ErrorRow {
                method: *method,
                oversample: *n,
                vs_unit: image_error(image, &unit)?,
                vs_converged: image_error(image, &converged)?,
                vs_analytic: analytic
                    .as_ref()
                    .map(|a| image_error(image, a))
                    .transpose()?,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let mut interpolation = Vec::new();
    for (n, times, last) in filtered {
        let ratios: Vec<f64> = times[1].iter().zip(&times[0]).map(|(h, e)| h / e).collect();
        for (i, mode) in Interpolation::ALL.into_iter().enumerate() {
            interpolation.push(InterpolationRow {
                interpolation: mode,
                oversample: n,
                median_ms: timing::median(&times[i]),
                ratio_to_exact: match mode {
                    Interpolation::Exact => 1.0,
                    Interpolation::Hardware => timing::median(&ratios),
                },
                vs_converged: image_error(&last[i].image, &converged)?,
                vs_exact: image_error(&last[i].image, &last[0].image)?,
            });
        }
    }
    let mut adaptive = Vec::new();
    if let Some((scenes, times, last)) = adaptive_frames {
        for (i, scene) in scenes.iter().enumerate() {
            let ratios: Vec<f64> = times[i].iter().zip(&times[0]).map(|(a, u)| a / u).collect();
            let counts = &last[i].sample_counts;
            adaptive.push(AdaptiveRow {
                method: scene.sampling.correction,
                target: scene.sampling.adaptive.map(|t| t.error),
                median_ms: timing::median(&times[i]),
                ratio_to_uniform: timing::median(&ratios),
                samples_per_pixel: counts.iter().map(|&c| c as f64).sum::<f64>()
                    / counts.len() as f64,
                bricks_per_level: crate::adaptive::bricks_per_level(scene)?,
                vs_converged: image_error(&last[i].image, &converged)?,
            });
        }
    }
    let smallest = errors
        .iter()
        .map(|e| e.vs_converged.rmse)
        .fold(f64::INFINITY, f64::min);
    let interval_tables = match options.methods.contains(&Correction::Preintegrated) {
        true => {
            progress.phase("interval tables");
            let table = main.scene.transfer.table();
            options
                .factors
                .iter()
                .map(|&n| IntervalTableRow::measure(&table, n))
                .collect()
        }
        false => Vec::new(),
    };
    let mut study = Study {
        scene: main.label.clone(),
        methods: options.methods.clone(),
        factors: options.factors.clone(),
        frames: options.frames,
        warmup: options.warmup,
        timings,
        extra_scenes,
        speed,
        errors,
        interpolation,
        reference_converged: reference_check.vs_double.rmse < smallest,
        reference_check,
        interval_tables,
        adaptive,
        front: Vec::new(),
        images: StudyImages {
            unit,
            converged,
            analytic,
            frames,
        },
    };
    study.front = pareto_front(&trade_series(&study));
    Ok(study)
}

/// The file name of a path-like label.
pub(crate) fn short(label: &str) -> &str {
    label.rsplit('/').next().unwrap_or(label)
}

/// What to measure.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    /// The methods, timed in this order within each round.
    pub methods: Vec<Correction>,
    /// The oversampling factors.
    pub factors: Vec<u32>,
    /// Timed frames per method and N (after the warm-up).
    pub frames: usize,
    /// Untimed frames per method and N first.
    pub warmup: usize,
    /// N of the converged reference (its own error is checked against 2N).
    pub reference_n: u32,
    /// The method hardware interpolation is timed with against exact (on
    /// the main scene, at every N); `None`: not measured.
    pub interpolation_method: Option<Correction>,
    /// The method adaptive sampling is timed and measured with, at each of
    /// `adaptive_targets` and at uniform N = `MAX_AUTO_OVERSAMPLE` (on the
    /// main scene); `None` (or no targets): not measured.
    pub adaptive_method: Option<Correction>,
    /// The error targets E of `auto:E`.
    pub adaptive_targets: Vec<f32>,
}

/// One point of adaptive sampling's series: a method at `auto:E`, or at
/// uniform N = `MAX_AUTO_OVERSAMPLE` (what the targets are timed against).
#[derive(Debug, Clone, Serialize)]
pub struct AdaptiveRow {
    /// The method.
    pub method: Correction,
    /// E; `None`: uniform N = `MAX_AUTO_OVERSAMPLE`.
    pub target: Option<f32>,
    /// Median GPU frame time, ms.
    pub median_ms: f64,
    /// Median of the per-round ratios to uniform N's frame time.
    pub ratio_to_uniform: f64,
    /// Mean samples per pixel.
    pub samples_per_pixel: f64,
    /// Occupied bricks at N = 1, 2, 4, 8 (uniform N: none counted).
    pub bricks_per_level: [usize; LEVELS],
    /// Against the converged reference.
    pub vs_converged: ImageError,
}

/// One interpolation mode at one N (`StudyOptions::interpolation_method`).
#[derive(Debug, Clone, Serialize)]
pub struct InterpolationRow {
    /// Exact or hardware.
    pub interpolation: Interpolation,
    /// N.
    pub oversample: u32,
    /// Median GPU frame time, ms.
    pub median_ms: f64,
    /// Median of the per-round ratios to exact's frame time.
    pub ratio_to_exact: f64,
    /// Against the converged reference.
    pub vs_converged: ImageError,
    /// Against exact interpolation's image (what the filter alone changes).
    pub vs_exact: ImageError,
}

/// The error of one method at one N against each reference.
#[derive(Debug, Clone, Serialize)]
pub struct ErrorRow {
    /// The method.
    pub method: Correction,
    /// N.
    pub oversample: u32,
    /// Against the unit-sampling image (N = 1, no correction): what the paper's
    /// correction tries to preserve.
    pub vs_unit: ImageError,
    /// Against the converged reference (CPU, f64, pow at `reference_n`).
    pub vs_converged: ImageError,
    /// Against the continuous signal integrated along each ray (Marschner-Lobb only).
    pub vs_analytic: Option<ImageError>,
}

/// One N's interval table (`crate::preintegration`): how long it takes to
/// build, and how far its bilinear look-up lies from a table of twice the
/// resolution, at 20000 random (front, back) pairs.
#[derive(Debug, Clone, Serialize)]
pub struct IntervalTableRow {
    /// N.
    pub oversample: u32,
    /// Entries per axis.
    pub size: usize,
    /// Wall time of one build (all of this machine's cores), ms.
    pub build_ms: f64,
    /// Largest |difference| over the channels against the finer table.
    pub resolution_max: f64,
    /// Root-mean-square difference against the finer table.
    pub resolution_rms: f64,
}

impl IntervalTableRow {
    /// Builds and measures the interval table of `table` (a transfer
    /// function's plain table) for N.
    fn measure(table: &[[f32; 4]], oversample: u32) -> IntervalTableRow {
        let started = std::time::Instant::now();
        let built = IntervalTable::new(table, oversample);
        let build_ms = started.elapsed().as_secs_f64() * 1e3;
        let (resolution_max, resolution_rms) = resolution_error(table, oversample, 2, 20_000);
        IntervalTableRow {
            oversample,
            size: built.size(),
            build_ms,
            resolution_max,
            resolution_rms,
        }
    }
}

/// The converged reference's own error, against the reference at twice its N.
#[derive(Debug, Clone, Serialize)]
pub struct ReferenceCheck {
    /// N of the reference.
    pub oversample: u32,
    /// Its error against the reference at 2N.
    pub vs_double: ImageError,
}

/// The paper's speed figures for one scene at one N (ratios of median GPU times).
#[derive(Debug, Clone, Serialize)]
pub struct SpeedRow {
    /// The scene's label.
    pub scene: String,
    /// N.
    pub oversample: u32,
    /// pow's correction cost over polyfit's: (pow - none) / (polyfit - none).
    pub correction_speedup: Option<f64>,
    /// Whole frame: pow / polyfit.
    pub frame_speedup_vs_pow: Option<f64>,
    /// Whole frame: table / polyfit.
    pub frame_speedup_vs_table: Option<f64>,
}

impl SpeedRow {
    /// The paper's figures from one scene's timings at N.
    pub fn from_timings(scene: &str, n: u32, timings: &[Timing]) -> SpeedRow {
        let median = |m: Correction| {
            timings
                .iter()
                .find(|t| t.method == m && t.oversample == n)
                .map(|t| t.median_ms)
        };
        let (none, pow, table, polyfit) = (
            median(Correction::None),
            median(Correction::Pow),
            median(Correction::Table),
            median(Correction::Polyfit),
        );
        let ratio = |a: Option<f64>, b: Option<f64>| Some(a? / b?);
        let cost = |m: Option<f64>| Some(m? - none?);
        SpeedRow {
            scene: scene.to_string(),
            oversample: n,
            correction_speedup: ratio(cost(pow), cost(polyfit)),
            frame_speedup_vs_pow: ratio(pow, polyfit),
            frame_speedup_vs_table: ratio(table, polyfit),
        }
    }
}
