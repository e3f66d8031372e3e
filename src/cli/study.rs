//! `voxcast study`: the speed/accuracy trade of every method, side by side.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;

use super::scene_args::{Defaults, SceneArgs};
use super::{check_validation, settings_json, DeviceArgs};
use voxcast::gpu::raycast::GpuFrame;
use voxcast::metrics::{image_error, ImageError};
use voxcast::study::{
    analytic_marschner_lobb, converged_reference, heat_map, time_methods, trade_plot,
    unit_reference, write_markdown, ErrorRow, ReferenceCheck, Series, SpeedRow, Timing,
};
use voxcast::{Correction, Sampling};

/// Arguments of `voxcast study`.
#[derive(clap::Args)]
pub struct StudyArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    device: DeviceArgs,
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
    /// The factor whose images and difference maps are written.
    #[arg(long, default_value_t = 5)]
    image_n: u32,
    /// More volume files timed with the same settings, for the min / avg / max
    /// of the speed figures (errors are measured on the main scene).
    #[arg(long, value_delimiter = ',')]
    scenes: Vec<PathBuf>,
    /// Output folder: study.json, study.md, trade.png, images/.
    #[arg(long, default_value = "study")]
    out: PathBuf,
}

/// The study's own defaults: a smaller image (references cost N = 128 and 256
/// on the CPU) and no early termination (it would add its own error).
const STUDY_DEFAULTS: Defaults = Defaults {
    size: [256, 256],
    termination: Sampling::NO_TERMINATION,
};

pub fn run(args: StudyArgs) -> Result<ExitCode> {
    let started = Instant::now();
    let methods = if args.methods.is_empty() {
        Correction::ALL.to_vec()
    } else {
        args.methods.clone()
    };
    if args.factors.is_empty() || args.frames == 0 {
        bail!("the study needs at least one factor and one frame");
    }
    let scene = args.scene.build_with(STUDY_DEFAULTS)?;
    let extra = args
        .scenes
        .iter()
        .map(|p| {
            Ok((
                p.display().to_string(),
                args.scene
                    .with_volume(p.clone())
                    .build_with(STUDY_DEFAULTS)?,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    let main_label = args
        .scene
        .volume_path()
        .map_or("built-in Marschner-Lobb".to_string(), |p| {
            p.display().to_string()
        });
    let gpu = args.device.open()?;
    std::fs::create_dir_all(args.out.join("images"))
        .with_context(|| format!("creating {}", args.out.display()))?;

    let per_scene = ((args.warmup + args.frames) * methods.len() * args.factors.len()) as u64;
    let bar = ProgressBar::new(per_scene * (1 + extra.len() as u64));
    bar.set_style(
        ProgressStyle::with_template("{msg:28} [{bar:40}] {pos}/{len} frames, {elapsed}")
            .expect("valid template"),
    );
    let tick = || bar.inc(1);

    // Timing, interleaved within each factor; the last frames are kept for errors.
    let mut timings: Vec<Timing> = Vec::new();
    let mut frames: Vec<(Correction, u32, GpuFrame)> = Vec::new();
    for &n in &args.factors {
        bar.set_message(format!("timing x{n}"));
        let mut s = scene.clone();
        s.sampling.oversample = n;
        let (t, f) = time_methods(&gpu, &s, &methods, args.frames, args.warmup, &tick)?;
        timings.extend(t);
        frames.extend(methods.iter().zip(f).map(|(&m, f)| (m, n, f)));
    }
    let mut speed: Vec<SpeedRow> = args
        .factors
        .iter()
        .map(|&n| SpeedRow::from_timings(&main_label, n, &timings))
        .collect();
    let mut extra_timings = Vec::new();
    for (label, s) in &extra {
        let mut all = Vec::new();
        for &n in &args.factors {
            bar.set_message(format!("timing {} x{n}", short(label)));
            let mut s = s.clone();
            s.sampling.oversample = n;
            all.extend(time_methods(&gpu, &s, &methods, args.frames, args.warmup, &tick)?.0);
        }
        speed.extend(
            args.factors
                .iter()
                .map(|&n| SpeedRow::from_timings(label, n, &all)),
        );
        extra_timings.push((label.clone(), all));
    }
    check_validation(&gpu)?;

    // References, on the CPU in f64.
    bar.set_message("references (CPU, f64)");
    let unit = unit_reference(&scene)?;
    let converged = converged_reference(&scene, args.reference_n)?;
    let double = converged_reference(&scene, 2 * args.reference_n)?;
    let check = ReferenceCheck {
        oversample: args.reference_n,
        vs_double: image_error(&converged, &double)?,
    };
    let analytic = match args.scene.is_built_in() {
        true => Some(analytic_marschner_lobb(&scene, args.reference_n)?),
        false => None,
    };
    bar.finish_and_clear();

    let errors = frames
        .iter()
        .map(|(method, n, f)| {
            Ok(ErrorRow {
                method: *method,
                oversample: *n,
                vs_unit: image_error(&f.image, &unit)?,
                vs_converged: image_error(&f.image, &converged)?,
                vs_analytic: analytic
                    .as_ref()
                    .map(|a| image_error(&f.image, a))
                    .transpose()?,
            })
        })
        .collect::<voxcast::Result<Vec<_>>>()?;
    let worst_method_error = errors
        .iter()
        .map(|e| e.vs_converged.rmse)
        .fold(f64::INFINITY, f64::min);
    let reference_converged = check.vs_double.rmse < worst_method_error;

    // Images at one factor, and difference maps against the converged reference.
    let images = args.out.join("images");
    unit.save_png(&images.join("unit-reference.png"))?;
    converged.save_png(&images.join("converged-reference.png"))?;
    if let Some(a) = &analytic {
        a.save_png(&images.join("analytic-reference.png"))?;
    }
    let full_scale = 0.05;
    for (method, n, f) in frames.iter().filter(|(_, n, _)| *n == args.image_n) {
        f.image
            .save_png(&images.join(format!("{method}-x{n}.png")))?;
        heat_map(&f.image, &converged, full_scale)
            .save(images.join(format!("{method}-x{n}-difference.png")))?;
    }

    let series: Vec<Series> = methods
        .iter()
        .map(|&m| {
            let points = args
                .factors
                .iter()
                .filter_map(|&n| {
                    let t = timings
                        .iter()
                        .find(|t| t.method == m && t.oversample == n)?;
                    let e = errors.iter().find(|e| e.method == m && e.oversample == n)?;
                    Some((t.median_ms, e.vs_converged.rmse, n))
                })
                .collect();
            (m.name().to_string(), points)
        })
        .collect();
    let info = gpu.info().clone();
    let title = format!(
        "error vs time, {} ({} {})",
        short(&main_label),
        info.name,
        info.driver_info
    );
    trade_plot(
        &args.out.join("trade.png"),
        &title,
        "RMSE vs converged reference",
        &series,
    )?;

    let report = json!({
        "command": "study",
        "device": info.name,
        "device_type": info.device_type,
        "driver": format!("{} {}", info.driver_name, info.driver_info),
        "api_version": info.api_version,
        "cpus": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        "scene": main_label,
        "settings": settings_json(&scene),
        "methods": methods,
        "factors": args.factors,
        "frames": args.frames,
        "warmup": args.warmup,
        "timings": timings,
        "extra_scenes": extra_timings.iter().map(|(l, t)| json!({"scene": l, "timings": t})).collect::<Vec<_>>(),
        "speed": speed,
        "errors": errors,
        "reference_check": check,
        "reference_converged": reference_converged,
        "full_scale_of_difference_maps": full_scale,
        "seconds": started.elapsed().as_secs_f64(),
    });
    std::fs::write(
        args.out.join("study.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    let markdown = markdown(
        &args,
        &main_label,
        &info,
        &methods,
        &timings,
        &speed,
        &errors,
        &check,
        reference_converged,
        started.elapsed().as_secs_f64(),
    );
    std::fs::write(args.out.join("study.md"), &markdown)?;
    println!("{markdown}");
    eprintln!(
        "voxcast: wrote {}/study.json, study.md, trade.png, images/",
        args.out.display()
    );
    Ok(if reference_converged {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// The file name of a path-like label.
fn short(label: &str) -> &str {
    label.rsplit('/').next().unwrap_or(label)
}

fn sci(x: f64) -> String {
    format!("{x:.2e}")
}

#[allow(clippy::too_many_arguments)]
fn markdown(
    args: &StudyArgs,
    label: &str,
    info: &voxcast::gpu::DeviceInfo,
    methods: &[Correction],
    timings: &[Timing],
    speed: &[SpeedRow],
    errors: &[ErrorRow],
    check: &ReferenceCheck,
    converged: bool,
    seconds: f64,
) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# voxcast study: {label}\n");
    let _ = writeln!(
        md,
        "Device: {} ({}; {} {}; Vulkan {}); {} CPUs. {} timed frames per method and factor after {} warm-up rounds, methods interleaved frame by frame; GPU times from timestamp queries. {:.0} s in all.\n",
        info.name, info.device_type, info.driver_name, info.driver_info, info.api_version,
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1), args.frames, args.warmup, seconds
    );
    let header: Vec<String> = std::iter::once("method".to_string())
        .chain(args.factors.iter().map(|n| format!("x{n}")))
        .collect();
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    let cell = |m: Correction, n: u32, f: &dyn Fn(&Timing, &ErrorRow) -> String| match (
        timings.iter().find(|t| t.method == m && t.oversample == n),
        errors.iter().find(|e| e.method == m && e.oversample == n),
    ) {
        (Some(t), Some(e)) => f(t, e),
        (Some(t), None) => f(t, &errors[0]),
        _ => "-".into(),
    };
    let table = |md: &mut String, title: &str, f: &dyn Fn(&Timing, &ErrorRow) -> String| {
        let _ = writeln!(md, "## {title}\n");
        let rows: Vec<Vec<String>> = methods
            .iter()
            .map(|&m| {
                std::iter::once(m.name().to_string())
                    .chain(args.factors.iter().map(|&n| cell(m, n, f)))
                    .collect()
            })
            .collect();
        write_markdown(md, &header, &rows);
    };
    table(
        &mut md,
        "GPU time per frame: median ms (quartiles)",
        &|t, _| {
            format!(
                "{:.2} ({:.2}-{:.2})",
                t.median_ms, t.quartiles_ms[0], t.quartiles_ms[1]
            )
        },
    );
    table(
        &mut md,
        "Frame time relative to `none` at the same N: median of per-round ratios (range over the rounds)",
        &|t, _| match (t.ratio_to_none, t.ratio_range) {
            (Some(r), Some(q)) => format!("{r:.3} ({:.3}-{:.3})", q[0], q[1]),
            _ => "-".into(),
        },
    );
    table(&mut md, "Samples per second (millions)", &|t, _| {
        format!("{:.0}", t.samples_per_second / 1e6)
    });
    table(&mut md, "RMSE against the converged reference", &|_, e| {
        sci(e.vs_converged.rmse)
    });
    table(
        &mut md,
        "RMSE against the unit-sampling image (N = 1, no correction)",
        &|_, e| sci(e.vs_unit.rmse),
    );
    if errors.iter().any(|e| e.vs_analytic.is_some()) {
        table(
            &mut md,
            "RMSE against the analytically integrated Marschner-Lobb signal",
            &|_, e| e.vs_analytic.map_or("-".into(), |a| sci(a.rmse)),
        );
    }
    let at: Vec<&ErrorRow> = errors
        .iter()
        .filter(|e| e.oversample == args.image_n)
        .collect();
    if !at.is_empty() {
        let _ = writeln!(
            md,
            "## All metrics at x{} against the converged reference\n",
            args.image_n
        );
        let rows: Vec<Vec<String>> = at
            .iter()
            .map(|e| {
                let ImageError {
                    rmse,
                    max_abs,
                    psnr,
                    ssim,
                } = e.vs_converged;
                vec![
                    e.method.name().into(),
                    sci(rmse),
                    sci(max_abs),
                    format!("{psnr:.1}"),
                    format!("{ssim:.5}"),
                ]
            })
            .collect();
        write_markdown(
            &mut md,
            &["method", "RMSE", "max abs", "PSNR dB", "SSIM"],
            &rows,
        );
    }
    let _ = writeln!(
        md,
        "## The paper's speed figures (ratios of median GPU frame times)\n"
    );
    let fmt = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.2}"));
    let rows: Vec<Vec<String>> = speed
        .iter()
        .map(|s| {
            vec![
                short(&s.scene).into(),
                format!("x{}", s.oversample),
                fmt(s.correction_speedup),
                fmt(s.frame_speedup_vs_pow),
                fmt(s.frame_speedup_vs_table),
            ]
        })
        .collect();
    write_markdown(
        &mut md,
        &[
            "scene",
            "N",
            "correction cost: pow / polyfit",
            "frame: pow / polyfit",
            "frame: table / polyfit",
        ],
        &rows,
    );
    let scenes: std::collections::BTreeSet<&str> = speed.iter().map(|s| s.scene.as_str()).collect();
    if scenes.len() > 1 {
        let _ = writeln!(md, "Over {} scenes (min / avg / max):\n", scenes.len());
        let rows: Vec<Vec<String>> = args
            .factors
            .iter()
            .map(|&n| {
                let stat = |f: &dyn Fn(&SpeedRow) -> Option<f64>| {
                    let v: Vec<f64> = speed
                        .iter()
                        .filter(|s| s.oversample == n)
                        .filter_map(f)
                        .collect();
                    if v.is_empty() {
                        return "-".into();
                    }
                    let (lo, hi) = v
                        .iter()
                        .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
                    format!(
                        "{lo:.2} / {:.2} / {hi:.2}",
                        v.iter().sum::<f64>() / v.len() as f64
                    )
                };
                vec![
                    format!("x{n}"),
                    stat(&|s| s.correction_speedup),
                    stat(&|s| s.frame_speedup_vs_pow),
                    stat(&|s| s.frame_speedup_vs_table),
                ]
            })
            .collect();
        write_markdown(
            &mut md,
            &[
                "N",
                "correction cost: pow / polyfit",
                "frame: pow / polyfit",
                "frame: table / polyfit",
            ],
            &rows,
        );
    }
    let _ = writeln!(
        md,
        "Converged reference: CPU, f64, pow at N = {}, no early termination; its RMSE against N = {} is {} ({}: every method's error is {}).\n",
        check.oversample,
        2 * check.oversample,
        sci(check.vs_double.rmse),
        if converged { "converged" } else { "NOT converged" },
        if converged { "larger" } else { "not all larger" }
    );
    md
}
