//! `voxcast check`: the proof on one device that voxcast is right there. The
//! GPU = CPU matrix, the golden examples and the extreme scenes
//! (`voxcast::gpu_check`, under the any-device bounds), then the study on
//! the built-in scene and on the engine, and the scaling sweep; writes
//! `report.md` and `results.json`. scripts/gpu-check.sh installs, builds
//! and runs it on a bare machine.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Parser;
use serde_json::json;

use super::{scaling, study, CpuDeviceRefused, DeviceArgs};
use voxcast::compare::ANY_DEVICE;
use voxcast::gpu::DeviceInfo;
use voxcast::gpu_check::{self, extremes, goldens, matrix, Section};

/// Arguments of `voxcast check`.
#[derive(clap::Args)]
pub struct CheckArgs {
    #[command(flatten)]
    device: DeviceArgs,
    /// Fewer factors, voxel types, examples and frames: under two minutes on lavapipe.
    #[arg(long)]
    quick: bool,
    /// Check a CPU device (lavapipe) too; without it a CPU device is refused
    /// with exit code 2.
    #[arg(long)]
    allow_cpu: bool,
    /// Output folder: report.md, results.json, study-*/, scaling/.
    #[arg(long, default_value = "target/gpu-check")]
    out: PathBuf,
}

/// A subcommand's arguments parsed from words, to run it inside the check.
#[derive(Parser)]
struct Sub<T: clap::Args> {
    #[command(flatten)]
    args: T,
}

pub fn run(args: CheckArgs) -> Result<ExitCode> {
    let started = Instant::now();
    let gpu = args.device.open()?;
    let info = gpu.info().clone();
    if info.is_cpu() && !args.allow_cpu {
        let why = "this check proves voxcast on a GPU";
        return Err(CpuDeviceRefused(info.name, why).into());
    }
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let quick = args.quick;

    let mut sections = Vec::new();
    eprintln!("voxcast check: the GPU = CPU matrix");
    sections.push(gpu_check::compare_scenes(
        "matrix",
        &gpu,
        matrix::cases(quick),
        &ANY_DEVICE,
    ));
    eprintln!("voxcast check: the extreme scenes");
    sections.push(gpu_check::compare_scenes(
        "extremes",
        &gpu,
        extremes::cases(quick),
        &ANY_DEVICE,
    ));
    eprintln!("voxcast check: the golden examples");
    let (goldens_section, golden_results) = golden_examples(&gpu, quick);
    sections.push(goldens_section);
    let validation = gpu.validation_enabled();
    drop(gpu); // the study and the sweep open the device themselves

    let device = [
        "--device".to_string(),
        info.index.to_string(),
        "--allow-cpu".into(),
    ];
    let mut measurements = serde_json::Map::new();
    let mut measurement_failures = Vec::new();
    for (name, words) in measurement_runs(out, quick) {
        eprintln!("voxcast check: {name}");
        let words: Vec<String> = words.into_iter().chain(device.iter().cloned()).collect();
        let result = match name.starts_with("study") {
            true => Sub::<study::StudyArgs>::try_parse_from(&words)
                .map_err(anyhow::Error::from)
                .and_then(|s| study::run(s.args)),
            false => Sub::<scaling::ScalingArgs>::try_parse_from(&words)
                .map_err(anyhow::Error::from)
                .and_then(|s| scaling::run(s.args)),
        };
        let json_name = if name.starts_with("study") {
            "study.json"
        } else {
            "scaling.json"
        };
        match result {
            Ok(code) if code == ExitCode::SUCCESS => {
                let path = out.join(&name).join(json_name);
                let text = std::fs::read_to_string(&path)
                    .with_context(|| format!("reading {}", path.display()))?;
                measurements.insert(name.clone(), serde_json::from_str(&text)?);
            }
            Ok(_) => measurement_failures.push(format!("{name}: did not converge or pass")),
            Err(e) => measurement_failures.push(format!("{name}: {e:#}")),
        }
    }

    // The VTK comparison, where scripts/gpu-check.sh ran it (python3 with vtk).
    let vtk_path = out.join("vtk").join("results.json");
    if let Ok(text) = std::fs::read_to_string(&vtk_path) {
        measurements.insert("vtk".into(), serde_json::from_str(&text)?);
    }

    let passed = sections.iter().all(Section::passed) && measurement_failures.is_empty();
    let commit = commit();
    let seconds = started.elapsed().as_secs_f64();
    let results = json!({
        "command": "check",
        "commit": commit,
        "quick": quick,
        "device": info,
        "validation": validation,
        "bound": ANY_DEVICE,
        "passed": passed,
        "sections": sections,
        "goldens": golden_results,
        "measurements": measurements,
        "measurement_failures": measurement_failures,
        "seconds": seconds,
    });
    let json_path = out.join("results.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&results)?)
        .with_context(|| format!("writing {}", json_path.display()))?;
    let md = report(
        out,
        &info,
        &commit,
        validation,
        quick,
        &sections,
        &golden_results,
        &measurements,
        &measurement_failures,
        passed,
        seconds,
    );
    let md_path = out.join("report.md");
    std::fs::write(&md_path, &md).with_context(|| format!("writing {}", md_path.display()))?;
    out!("{md}");
    eprintln!(
        "voxcast check: {} on {}; wrote {} and {}",
        if passed { "passed" } else { "FAILED" },
        info.name,
        md_path.display(),
        json_path.display()
    );
    Ok(if passed {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// Every example against its golden image (`--quick`: the first two).
fn golden_examples(gpu: &voxcast::gpu::Gpu, quick: bool) -> (Section, Vec<goldens::GoldenResult>) {
    let started = Instant::now();
    let scenes = match quick {
        true => &goldens::SCENES[..2],
        false => goldens::SCENES,
    };
    let mut failures = Vec::new();
    let mut results = Vec::new();
    for &(name, min_ssim, max_rmse) in scenes {
        match goldens::check(gpu, name, min_ssim, max_rmse) {
            Ok(r) => {
                if !r.passed {
                    failures.push(format!(
                        "{name}: SSIM {:.4} (min {min_ssim}), RMSE {:.4} (max {max_rmse})",
                        r.error.ssim, r.error.rmse
                    ));
                }
                results.push(r);
            }
            Err(e) => failures.push(format!("{name}: {e}")),
        }
        failures.extend(
            gpu.take_validation_errors()
                .into_iter()
                .map(|e| format!("{name}: validation: {e}")),
        );
    }
    let section = Section {
        name: "goldens".into(),
        cases: scenes.len(),
        failures,
        worst_max: (0.0, String::new()),
        worst_mean: (0.0, String::new()),
        count_mismatches: 0,
        pixels: 0,
        seconds: started.elapsed().as_secs_f64(),
    };
    (section, results)
}

/// The study and scaling runs, as (output folder name, command words).
fn measurement_runs(out: &Path, quick: bool) -> Vec<(String, Vec<String>)> {
    let engine = goldens::repository("../shared/data/engine.nrrd");
    let words = |name: &str, command: &str, flags: &[&str]| {
        let mut w = vec![command.to_string()];
        w.extend(flags.iter().map(|f| f.to_string()));
        w.push("--out".into());
        w.push(out.join(name).display().to_string());
        (name.to_string(), w)
    };
    if quick {
        return vec![
            words(
                "study-builtin",
                "study",
                &[
                    "--ml-size",
                    "24",
                    "--size",
                    "48x48",
                    "--factors",
                    "1,5",
                    "--frames",
                    "2",
                    "--warmup",
                    "1",
                    "--reference-n",
                    "16",
                    "--image-n",
                    "5",
                ],
            ),
            words("scaling", "scaling", &["--quick", "--frames", "2"]),
        ];
    }
    let mut runs = vec![words("study-builtin", "study", &[])];
    if engine.exists() {
        let engine = engine.display().to_string();
        runs.push(words(
            "study-engine",
            "study",
            &["--volume", &engine, "--size", "192x192", "--frames", "7"],
        ));
    }
    runs.push(words("scaling", "scaling", &[]));
    runs
}

/// The commit voxcast was run from (`git describe`), or "unknown".
fn commit() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(goldens::repository("."))
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "--short=7", "HEAD"]) {
        Some(sha) => match git(&["status", "--porcelain", "--untracked-files=no"]) {
            Some(changes) if !changes.is_empty() => format!("{sha} (with local changes)"),
            _ => sha,
        },
        None => "unknown".into(),
    }
}

/// report.md: the device, every section's figures and failures, the study's
/// and the sweep's reports by link.
#[allow(clippy::too_many_arguments)]
fn report(
    out: &Path,
    info: &DeviceInfo,
    commit: &str,
    validation: bool,
    quick: bool,
    sections: &[Section],
    goldens: &[goldens::GoldenResult],
    measurements: &serde_json::Map<String, serde_json::Value>,
    measurement_failures: &[String],
    passed: bool,
    seconds: f64,
) -> String {
    let mut md = String::new();
    let mut line = |s: String| {
        md.push_str(&s);
        md.push('\n');
    };
    line(format!(
        "# voxcast check: {}",
        if passed { "passed" } else { "FAILED" }
    ));
    line(String::new());
    line(format!(
        "- Device: {} ({}), vendor 0x{:04x} device 0x{:04x}",
        info.name, info.device_type, info.vendor_id, info.device_id
    ));
    line(format!(
        "- Driver: {} {}; Vulkan {}",
        info.driver_name, info.driver_info, info.api_version
    ));
    line(format!(
        "- Commit: {commit}; validation {}; {}",
        if validation { "on" } else { "off" },
        if quick { "--quick" } else { "full" }
    ));
    line(format!(
        "- Bounds: |GPU - CPU| at most {:.0e} per channel, mean at most {:.0e}, on the pixels whose sample counts agree; at most {:.0e} of a frame's pixels (plus 4) may take another number of samples",
        ANY_DEVICE.image.max_abs, ANY_DEVICE.image.mean_abs, ANY_DEVICE.count_mismatch_share
    ));
    line(format!("- Took {seconds:.0} s"));
    line(String::new());
    line(
        "| part | cases | failed | worst max | worst mean | count-mismatched pixels | seconds |"
            .into(),
    );
    line("|---|---|---|---|---|---|---|".into());
    for s in sections {
        line(format!(
            "| {} | {} | {} | {:.2e} ({}) | {:.2e} ({}) | {} of {} | {:.1} |",
            s.name,
            s.cases,
            s.failures.len(),
            s.worst_max.0,
            s.worst_max.1,
            s.worst_mean.0,
            s.worst_mean.1,
            s.count_mismatches,
            s.pixels,
            s.seconds
        ));
    }
    if !goldens.is_empty() {
        line(String::new());
        line("| example | SSIM | RMSE | passed |".into());
        line("|---|---|---|---|".into());
        for g in goldens {
            line(format!(
                "| {} | {:.5} | {:.2e} | {} |",
                g.name, g.error.ssim, g.error.rmse, g.passed
            ));
        }
    }
    line(String::new());
    line("## Measurements".into());
    line(String::new());
    for failure in measurement_failures {
        line(format!("- FAILED: {failure}"));
    }
    if !measurements.contains_key("vtk") {
        line(
            "- VTK: not run (scripts/gpu-check.sh runs it where python3 imports vtk and numpy)"
                .into(),
        );
    }
    for name in measurements.keys() {
        let file = match name.as_str() {
            "vtk" => "report.md",
            study if study.starts_with("study") => "study.md",
            _ => "scaling.md",
        };
        let text = std::fs::read_to_string(out.join(name).join(file)).unwrap_or_default();
        line(String::new());
        line(format!("### {name} ([{name}/{file}]({name}/{file}))"));
        line(String::new());
        // One level down: the included report's headings sit under this one.
        for l in text.lines() {
            line(if l.starts_with('#') {
                format!("###{l}")
            } else {
                l.to_string()
            });
        }
    }
    let failures: Vec<&String> = sections.iter().flat_map(|s| &s.failures).collect();
    if !failures.is_empty() {
        line(String::new());
        line(format!("## Failures ({})", failures.len()));
        line(String::new());
        for f in failures.iter().take(100) {
            line(format!("- {f}"));
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every study and sweep the check runs, quick and full, parses: a typo
    /// there would only show on the device.
    #[test]
    fn the_measurement_commands_parse() {
        for quick in [true, false] {
            for (name, words) in measurement_runs(Path::new("out"), quick) {
                let parsed = match name.starts_with("study") {
                    true => Sub::<study::StudyArgs>::try_parse_from(&words).map(|_| ()),
                    false => Sub::<scaling::ScalingArgs>::try_parse_from(&words).map(|_| ()),
                };
                assert!(parsed.is_ok(), "{words:?}: {parsed:?}");
            }
        }
    }
}
