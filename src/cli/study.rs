//! `voxcast study`: the speed/accuracy trade of every method, side by side.
//! The measuring is `voxcast::study`; this writes the report folder.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};

use super::scene_args::SceneArgs;
use super::{check_validation, BenchDeviceArgs, FrameBar};
use voxcast::scene_file::Defaults;
use voxcast::study::{
    self, heat_map, markdown, trade_plot, trade_series, StudyOptions, StudyScene,
};
use voxcast::{Correction, Sampling};

/// Arguments of `voxcast study`.
#[derive(clap::Args)]
pub struct StudyArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    device: BenchDeviceArgs,
    /// Methods to compare, comma separated [default: all].
    #[arg(long, value_enum, value_delimiter = ',')]
    methods: Vec<Correction>,
    /// Oversampling factors, comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = [1u32, 2, 3, 5, 8, 16])]
    factors: Vec<u32>,
    /// Timed frames per method and factor (median and quartiles over them).
    #[arg(long, default_value_t = 15)]
    frames: usize,
    /// Untimed frames first.
    #[arg(long, default_value_t = 3)]
    warmup: usize,
    /// N of the converged reference (CPU, f64, pow); checked against twice that.
    #[arg(long, default_value_t = 128)]
    reference_n: u32,
    /// Error targets E of adaptive sampling's series (`auto:E`), comma
    /// separated; none: no series.
    #[arg(long, value_delimiter = ',', default_values_t = [0.01f32, 0.003, 0.001, 0.0003])]
    auto_targets: Vec<f32>,
    /// The method of adaptive sampling's series (timed against it at
    /// uniform N = 8).
    #[arg(long, value_enum, default_value_t = Correction::Table)]
    auto_method: Correction,
    /// The factor whose images and difference maps are written.
    #[arg(long, default_value_t = 5)]
    image_n: u32,
    /// More volume files timed with the same settings, for the min / avg / max
    /// of the speed figures (errors are measured on the main scene).
    #[arg(long, value_delimiter = ',')]
    scenes: Vec<PathBuf>,
    /// Output folder: study.json, study.md, trade.png, images/ (each image
    /// as a PNG and as its float values, .npy; each method's depths too).
    #[arg(long, default_value = "study")]
    out: PathBuf,
}

/// The study's own defaults: a smaller image (references cost N = 128 and 256
/// on the CPU) and no early termination (it would add its own error).
const STUDY_DEFAULTS: Defaults = Defaults {
    size: [256, 256],
    termination: Sampling::NO_TERMINATION,
};

/// Black to white in the difference maps: |difference| of 0.05 and above.
const DIFFERENCE_FULL_SCALE: f32 = 0.05;

pub fn run(args: StudyArgs) -> Result<ExitCode> {
    let started = Instant::now();
    let options = StudyOptions {
        methods: if args.methods.is_empty() {
            Correction::ALL.to_vec()
        } else {
            args.methods.clone()
        },
        factors: args.factors.clone(),
        frames: args.frames,
        warmup: args.warmup,
        reference_n: args.reference_n,
        // The baked table: the accuracy frontier's method, and as fast as `none`.
        interpolation_method: Some(Correction::Table),
        adaptive_method: Some(args.auto_method),
        adaptive_targets: args.auto_targets.clone(),
    };
    // The scene file is read once; the label and the built-in test come from it.
    let file = args.scene.file()?;
    let main = StudyScene {
        label: file
            .volume
            .path
            .as_ref()
            .map_or("built-in Marschner-Lobb".into(), |p| {
                p.display().to_string()
            }),
        scene: file.build(STUDY_DEFAULTS)?,
        marschner_lobb: file.volume.path.is_none(),
    };
    let extra = args
        .scenes
        .iter()
        .map(|p| {
            let scene = args
                .scene
                .with_volume(p.clone())
                .build_with(STUDY_DEFAULTS)?;
            Ok(StudyScene {
                label: p.display().to_string(),
                scene,
                marschner_lobb: false,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let gpu = args.device.open()?;
    let images = args.out.join("images");
    std::fs::create_dir_all(&images).with_context(|| format!("creating {}", images.display()))?;

    let frames = (options.warmup + options.frames) * options.methods.len() * options.factors.len();
    let filtered = (options.warmup + options.frames) * 2 * options.factors.len();
    let adaptive = (options.warmup + options.frames) * (1 + options.adaptive_targets.len());
    let bar = FrameBar::new(frames * (1 + extra.len()) + filtered + adaptive, 28);
    let result = study::run(&gpu, &main, &extra, &options, &bar)?;
    bar.finish();
    check_validation(&gpu)?;

    let imgs = &result.images;
    // Each image as a PNG and as its float values (.npy), for comparisons.
    let save = |image: &voxcast::image::Image, name: &str| -> Result<()> {
        image.save_png(&images.join(format!("{name}.png")))?;
        image.save_npy(&images.join(format!("{name}.npy")))?;
        Ok(())
    };
    save(&imgs.unit, "unit-reference")?;
    save(&imgs.converged, "converged-reference")?;
    if let Some(a) = &imgs.analytic {
        save(a, "analytic-reference")?;
    }
    for (method, n, image) in imgs.frames.iter().filter(|(_, n, _)| *n == args.image_n) {
        save(image, &format!("{method}-x{n}"))?;
        // Its depths, from one more frame with them (the study's frames
        // take none, so that depth costs nothing in their timings).
        let mut scene = main.scene.clone();
        (scene.sampling.correction, scene.sampling.oversample) = (*method, *n);
        let tuning = voxcast::gpu::raycast::Tuning {
            depth: true,
            ..Default::default()
        };
        let frame =
            voxcast::gpu::raycast::PreparedScene::with_tuning(&gpu, &scene, tuning)?.frame(&gpu)?;
        let depths = frame.depths.context("a depth frame without depths")?;
        let shape = [image.height as u64, image.width as u64];
        voxcast::image::write_npy(
            &images.join(format!("{method}-x{n}-depth.npy")),
            &shape,
            &depths,
        )?;
        heat_map(image, &imgs.converged, DIFFERENCE_FULL_SCALE)
            .save(images.join(format!("{method}-x{n}-difference.png")))?;
    }
    let info = gpu.info().clone();
    let short = main.label.rsplit('/').next().unwrap_or(&main.label);
    let title = format!(
        "error vs time, {short} ({} {})",
        info.name, info.driver_info
    );
    trade_plot(
        &args.out.join("trade.png"),
        &title,
        "RMSE vs converged reference",
        &trade_series(&result),
        &result.front,
    )?;

    let seconds = started.elapsed().as_secs_f64();
    let mut report = serde_json::to_value(&result)?;
    let extra_fields = serde_json::json!({
        "command": "study",
        "device": info.name,
        "device_type": info.device_type,
        "driver": format!("{} {}", info.driver_name, info.driver_info),
        "api_version": info.api_version,
        "cpus": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        "settings": voxcast::report::settings(&main.scene),
        "full_scale_of_difference_maps": DIFFERENCE_FULL_SCALE,
        "seconds": seconds,
    });
    if let (Some(map), serde_json::Value::Object(fields)) = (report.as_object_mut(), extra_fields) {
        map.extend(fields);
    }
    std::fs::write(
        args.out.join("study.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    let md = markdown(&result, &info, args.image_n, seconds);
    std::fs::write(args.out.join("study.md"), &md)?;
    out!("{md}");
    eprintln!(
        "voxcast: wrote {}/study.json, study.md, trade.png, images/",
        args.out.display()
    );
    Ok(if result.reference_converged {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
