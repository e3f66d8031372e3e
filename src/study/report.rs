//! The study's tables (Markdown) and difference images.

use std::fmt::Write;

use super::{short, ErrorRow, Series, SpeedRow, Study, Timing};
use crate::adaptive::MAX_AUTO_OVERSAMPLE;
use crate::correction::Correction;
use crate::gpu::DeviceInfo;
use crate::image::Image;
use crate::metrics::ImageError;
use crate::scene::Interpolation;

/// A heat map of |image - reference| (largest over RGB): black at 0, through
/// red and yellow to white at `full_scale` and above.
pub fn heat_map(image: &Image, reference: &Image, full_scale: f32) -> image::RgbImage {
    let mut out = image::RgbImage::new(image.width, image.height);
    for (pixel, (p, q)) in out
        .pixels_mut()
        .zip(image.pixels.iter().zip(&reference.pixels))
    {
        let d = (0..3).map(|c| (p[c] - q[c]).abs()).fold(0.0f32, f32::max);
        let t = (d / full_scale).clamp(0.0, 1.0) * 3.0;
        let channel = |x: f32| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
        *pixel = image::Rgb([channel(t), channel(t - 1.0), channel(t - 2.0)]);
    }
    out
}

/// A Markdown table with a header row; `rows` are already formatted cells.
pub fn write_markdown(out: &mut String, header: &[&str], rows: &[Vec<String>]) {
    let _ = writeln!(out, "| {} |", header.join(" | "));
    let _ = writeln!(out, "|{}", "---|".repeat(header.len()));
    for row in rows {
        let _ = writeln!(out, "| {} |", row.join(" | "));
    }
    let _ = writeln!(out);
}

/// The trade plot's lines: per method, (median GPU ms, RMSE against the
/// converged reference, N) for each factor; and hardware interpolation's,
/// where the study measured it.
pub fn trade_series(study: &Study) -> Vec<Series> {
    let hardware: Vec<(f64, f64, u32)> = study
        .interpolation
        .iter()
        .filter(|r| r.interpolation == Interpolation::Hardware)
        .map(|r| (r.median_ms, r.vs_converged.rmse, r.oversample))
        .collect();
    let hardware = (!hardware.is_empty()).then(|| ("table, hardware filter".to_string(), hardware));
    // Adaptive sampling: a point per target (its N: the cap).
    let adaptive = study.adaptive.iter().filter_map(|r| {
        let target = r.target?;
        let point = (r.median_ms, r.vs_converged.rmse, MAX_AUTO_OVERSAMPLE);
        Some((format!("{} auto:{target}", r.method.name()), vec![point]))
    });
    study
        .methods
        .iter()
        .map(|&m| {
            let points = study
                .factors
                .iter()
                .filter_map(|&n| {
                    let t = study
                        .timings
                        .iter()
                        .find(|t| t.method == m && t.oversample == n)?;
                    let e = study
                        .errors
                        .iter()
                        .find(|e| e.method == m && e.oversample == n)?;
                    Some((t.median_ms, e.vs_converged.rmse, n))
                })
                .collect();
            (m.name().to_string(), points)
        })
        .chain(hardware)
        .chain(adaptive)
        .collect()
}

fn sci(x: f64) -> String {
    format!("{x:.2e}")
}

/// The study's tables as Markdown: timings, ratios, samples per second,
/// errors against each reference, all metrics at `image_n`, the paper's speed
/// figures (with min / avg / max over several scenes) and the reference check.
pub fn markdown(study: &Study, info: &DeviceInfo, image_n: u32, seconds: f64) -> String {
    let (label, methods, timings, speed, errors) = (
        &study.scene,
        &study.methods,
        &study.timings,
        &study.speed,
        &study.errors,
    );
    let (check, converged) = (&study.reference_check, study.reference_converged);
    let mut md = String::new();
    let _ = writeln!(md, "# voxcast study: {label}\n");
    let _ = writeln!(
        md,
        "Device: {} ({}; {} {}; Vulkan {}); {} CPUs. {} timed frames per method and factor after {} warm-up rounds, methods interleaved frame by frame; GPU times from timestamp queries. {:.0} s in all.\n",
        info.name, info.device_type, info.driver_name, info.driver_info, info.api_version,
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1), study.frames, study.warmup, seconds
    );
    front_table(&mut md, study);
    let header: Vec<String> = std::iter::once("method".to_string())
        .chain(study.factors.iter().map(|n| format!("x{n}")))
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
                    .chain(study.factors.iter().map(|&n| cell(m, n, f)))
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
    let at: Vec<&ErrorRow> = errors.iter().filter(|e| e.oversample == image_n).collect();
    if !at.is_empty() {
        let _ = writeln!(
            md,
            "## All metrics at x{} against the converged reference\n",
            image_n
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
        let rows: Vec<Vec<String>> = study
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
    interpolation_table(&mut md, study);
    adaptive_table(&mut md, study);
    interval_tables(&mut md, study);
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

/// The section on adaptive sampling's series (none where the study did
/// not measure it).
fn adaptive_table(md: &mut String, study: &Study) {
    let Some(uniform) = study.adaptive.first() else {
        return;
    };
    let _ = writeln!(
        md,
        "## Adaptive sampling (`--oversample auto:E`, `{}`)\n\n\
         N = 1, 2, 4 or 8 per brick of the empty-space grid, from the variation of extinction and \
         emission over the brick's values (src/adaptive.rs), interleaved frame by frame with \
         uniform x{MAX_AUTO_OVERSAMPLE}. Ratio: median of the per-round ratios of GPU frame times \
         to uniform x{MAX_AUTO_OVERSAMPLE}'s; the error ratio is to its RMSE against the converged \
         reference. RMSE / E: the error against its target; a target below uniform \
         x{MAX_AUTO_OVERSAMPLE}'s own RMSE cannot be met, since N stops there. Bricks: the \
         occupied bricks at N = 1 / 2 / 4 / 8.\n",
        uniform.method.name()
    );
    let rows: Vec<Vec<String>> = study
        .adaptive
        .iter()
        .map(|r| {
            let b = r.bricks_per_level;
            vec![
                r.target
                    .map_or(format!("x{MAX_AUTO_OVERSAMPLE}"), |e| format!("auto:{e}")),
                format!("{:.2}", r.median_ms),
                format!("{:.2}", r.ratio_to_uniform),
                format!("{:.1}", r.samples_per_pixel),
                sci(r.vs_converged.rmse),
                format!("{:.2}", r.vs_converged.rmse / uniform.vs_converged.rmse),
                r.target.map_or("".into(), |e| {
                    format!("{:.2}", r.vs_converged.rmse / e as f64)
                }),
                r.target.map_or("".into(), |_| {
                    format!("{} / {} / {} / {}", b[0], b[1], b[2], b[3])
                }),
            ]
        })
        .collect();
    write_markdown(
        md,
        &[
            "sampling",
            "GPU ms",
            "/ uniform",
            "samples per pixel",
            "RMSE vs converged",
            "/ uniform",
            "RMSE / E",
            "bricks",
        ],
        &rows,
    );
    md.push('\n');
}

/// The section on pre-integration's interval tables (none where the study
/// has no `preintegrated`).
fn interval_tables(md: &mut String, study: &Study) {
    if study.interval_tables.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "## Pre-integration's interval tables\n\n\
         Built on the host for each N (and each transfer function) in O(n^2), with all of this \
         machine's cores; their bilinear look-up against a table of twice the resolution at the \
         same 20000 random (front, back) pairs: what the resolution costs, per interval.\n"
    );
    let rows: Vec<Vec<String>> = study
        .interval_tables
        .iter()
        .map(|r| {
            vec![
                format!("x{}", r.oversample),
                format!("{0}x{0}", r.size),
                format!("{:.1}", r.build_ms),
                sci(r.resolution_max),
                sci(r.resolution_rms),
            ]
        })
        .collect();
    write_markdown(
        md,
        &["N", "entries", "build ms", "max vs finer", "RMS vs finer"],
        &rows,
    );
    md.push('\n');
}

/// The section on `--interpolation hardware` against exact (none where the
/// study did not measure it).
fn interpolation_table(md: &mut String, study: &Study) {
    if study.interpolation.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "## Hardware interpolation against exact (`table`)\n\n\
         The device's trilinear filter (`--interpolation hardware`) in place of 8 loads and f32 \
         weights, interleaved frame by frame with exact. Ratio: median of the per-round ratios of \
         GPU frame times (below 1, the filter is faster). Errors against the converged reference, \
         and against exact's image: what the filter's few fractional bits of weight change.\n"
    );
    let rows: Vec<Vec<String>> = study
        .interpolation
        .iter()
        .map(|r| {
            vec![
                format!("x{}", r.oversample),
                r.interpolation.name().into(),
                format!("{:.2}", r.median_ms),
                format!("{:.2}", r.ratio_to_exact),
                sci(r.vs_converged.rmse),
                sci(r.vs_exact.rmse),
                sci(r.vs_exact.max_abs),
            ]
        })
        .collect();
    write_markdown(
        md,
        &[
            "N",
            "interpolation",
            "GPU ms",
            "/ exact",
            "RMSE vs converged",
            "RMSE vs exact",
            "max abs vs exact",
        ],
        &rows,
    );
}

/// The study's opening table: its Pareto front.
fn front_table(md: &mut String, study: &Study) {
    let _ = writeln!(
        md,
        "## The frontier: for each frame time, the most accurate method found\n\n\
         Every (method, N) measured that no other is both at least as fast as and at least as \
         accurate as (RMSE over RGB against the converged reference; median GPU ms), fastest first. \
         Each is the method to choose for its time; any other point is slower, less accurate, or both.\n"
    );
    let rows: Vec<Vec<String>> = study
        .front
        .iter()
        .map(|p| {
            vec![
                format!("{:.2}", p.median_ms),
                p.method.clone(),
                format!("x{}", p.oversample),
                sci(p.rmse),
            ]
        })
        .collect();
    write_markdown(
        md,
        &["ms per frame", "method", "N", "RMSE vs converged"],
        &rows,
    );
}
