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

use super::{scaling, study, CpuDeviceRefused, DeviceArgs};
use voxcast::compare::{FrameBound, ANY_DEVICE, HARDWARE_FILTER};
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

/// The measurements the check runs as subcommands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Study,
    Scaling,
}

/// A measurement's subcommand, its arguments parsed.
enum Parsed {
    Study(Box<study::StudyArgs>),
    Scaling(scaling::ScalingArgs),
}

impl Kind {
    /// The subcommand's name, and the JSON and Markdown files it writes.
    fn files(self) -> (&'static str, &'static str, &'static str) {
        match self {
            Kind::Study => ("study", "study.json", "study.md"),
            Kind::Scaling => ("scaling", "scaling.json", "scaling.md"),
        }
    }

    /// `words` (the subcommand's name first) as its arguments.
    fn parse(self, words: &[String]) -> Result<Parsed, clap::Error> {
        Ok(match self {
            Kind::Study => Parsed::Study(Box::new(Sub::try_parse_from(words)?.args)),
            Kind::Scaling => Parsed::Scaling(Sub::try_parse_from(words)?.args),
        })
    }
}

impl Parsed {
    fn run(self) -> Result<ExitCode> {
        match self {
            Parsed::Study(args) => study::run(*args),
            Parsed::Scaling(args) => scaling::run(args),
        }
    }
}

/// One measurement: its output folder's name under `--out`, and its words.
struct Run {
    name: String,
    kind: Kind,
    words: Vec<String>,
}

/// Everything the check found: results.json, and what report.md shows.
#[derive(serde::Serialize)]
struct Outcome {
    command: &'static str,
    commit: String,
    quick: bool,
    device: DeviceInfo,
    validation: bool,
    bound: FrameBound,
    passed: bool,
    sections: Vec<Section>,
    goldens: Vec<goldens::GoldenResult>,
    /// Each measurement's JSON report by its folder's name.
    measurements: serde_json::Map<String, serde_json::Value>,
    measurement_failures: Vec<String>,
    seconds: f64,
    /// (folder, Markdown report) of each measurement, for report.md.
    #[serde(skip)]
    reports: Vec<(String, &'static str)>,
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
    for (name, cases) in [
        ("matrix", matrix::cases(quick)),
        ("adaptive sampling", matrix::adaptive_cases(quick)),
        ("extremes", extremes::cases(quick)),
    ] {
        eprintln!("voxcast check: {name}");
        sections.push(gpu_check::compare_scenes(name, &gpu, cases, &ANY_DEVICE));
    }
    // The device's filter: its own bound.
    eprintln!("voxcast check: hardware interpolation");
    let cases = matrix::hardware_cases(quick);
    let name = "hardware interpolation";
    sections.push(gpu_check::compare_scenes(
        name,
        &gpu,
        cases,
        &HARDWARE_FILTER,
    ));
    // The volume streamed a slab at a time: the frames of the volume read whole.
    eprintln!("voxcast check: streamed volumes");
    let cases = matrix::streamed_cases(quick);
    sections.push(gpu_check::streamed_scenes("streamed volumes", &gpu, cases));
    // Quad texels: the frames of voxel texels.
    eprintln!("voxcast check: quad texels");
    let cases = matrix::quad_cases(quick);
    sections.push(gpu_check::quad_scenes("quad texels", &gpu, cases));
    eprintln!("voxcast check: goldens");
    let (goldens_section, golden_results) = goldens::section(&gpu, quick);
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
    let mut reports = Vec::new();
    for Run { name, kind, words } in measurement_runs(out, quick) {
        eprintln!("voxcast check: {name}");
        let words: Vec<String> = words.into_iter().chain(device.iter().cloned()).collect();
        let (_, json_file, md_file) = kind.files();
        match kind
            .parse(&words)
            .map_err(anyhow::Error::from)
            .and_then(Parsed::run)
        {
            Ok(code) if code == ExitCode::SUCCESS => {
                let path = out.join(&name).join(json_file);
                let text = std::fs::read_to_string(&path)
                    .with_context(|| format!("reading {}", path.display()))?;
                measurements.insert(name.clone(), serde_json::from_str(&text)?);
                reports.push((name, md_file));
            }
            Ok(_) => measurement_failures.push(format!("{name}: did not converge or pass")),
            Err(e) => measurement_failures.push(format!("{name}: {e:#}")),
        }
    }
    // The VTK comparison, where scripts/gpu-check.sh ran it (python3 with vtk).
    if let Ok(text) = std::fs::read_to_string(out.join("vtk").join("results.json")) {
        measurements.insert("vtk".into(), serde_json::from_str(&text)?);
        reports.push(("vtk".into(), "report.md"));
    }

    let outcome = Outcome {
        command: "check",
        commit: commit(),
        quick,
        passed: sections.iter().all(Section::passed) && measurement_failures.is_empty(),
        device: info,
        validation,
        bound: ANY_DEVICE,
        sections,
        goldens: golden_results,
        measurements,
        measurement_failures,
        seconds: started.elapsed().as_secs_f64(),
        reports,
    };
    let json_path = out.join("results.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&outcome)?)
        .with_context(|| format!("writing {}", json_path.display()))?;
    let md = report(out, &outcome);
    let md_path = out.join("report.md");
    std::fs::write(&md_path, &md).with_context(|| format!("writing {}", md_path.display()))?;
    out!("{md}");
    eprintln!(
        "voxcast check: {} on {}; wrote {} and {}",
        if outcome.passed { "passed" } else { "FAILED" },
        outcome.device.name,
        md_path.display(),
        json_path.display()
    );
    Ok(if outcome.passed {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// The study and scaling runs.
fn measurement_runs(out: &Path, quick: bool) -> Vec<Run> {
    let engine = goldens::repository("../shared/data/engine.nrrd");
    let run = |name: &str, kind: Kind, flags: &[&str]| {
        let mut words = vec![kind.files().0.to_string()];
        words.extend(flags.iter().map(|f| f.to_string()));
        words.push("--out".into());
        words.push(out.join(name).display().to_string());
        Run {
            name: name.into(),
            kind,
            words,
        }
    };
    if quick {
        return vec![
            run(
                "study-builtin",
                Kind::Study,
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
            run("scaling", Kind::Scaling, &["--quick", "--frames", "2"]),
        ];
    }
    let mut runs = vec![run("study-builtin", Kind::Study, &[])];
    if engine.exists() {
        let engine = engine.display().to_string();
        runs.push(run(
            "study-engine",
            Kind::Study,
            &["--volume", &engine, "--size", "192x192", "--frames", "7"],
        ));
    }
    runs.push(run("scaling", Kind::Scaling, &[]));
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

/// report.md: the device, every section's figures and failures, the
/// measurements' reports inlined.
fn report(out: &Path, outcome: &Outcome) -> String {
    let Outcome {
        commit,
        quick,
        device: info,
        validation,
        passed,
        sections,
        goldens,
        measurement_failures,
        seconds,
        reports,
        ..
    } = outcome;
    let mut md = String::new();
    let mut line = |s: String| {
        md.push_str(&s);
        md.push('\n');
    };
    line(format!(
        "# voxcast check: {}",
        if *passed { "passed" } else { "FAILED" }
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
        if *validation { "on" } else { "off" },
        if *quick { "--quick" } else { "full" }
    ));
    line(format!(
        "- Bounds: |GPU - CPU| at most {:.0e} per channel, mean at most {:.0e}, on the pixels whose sample counts agree; at most {:.0e} of a frame's pixels (plus 4) may take another number of samples",
        ANY_DEVICE.image.max_abs, ANY_DEVICE.image.mean_abs, ANY_DEVICE.count_mismatch_share
    ));
    line(format!(
        "- Hardware interpolation against the exact CPU: at most {:.0e} per channel, mean at most {:.0e} (the filter's few fractional bits of weight)",
        HARDWARE_FILTER.image.max_abs, HARDWARE_FILTER.image.mean_abs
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
    if !reports.iter().any(|(name, _)| name == "vtk") {
        line(
            "- VTK: not run (scripts/gpu-check.sh runs it where python3 imports vtk and numpy)"
                .into(),
        );
    }
    for (name, file) in reports {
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
            for Run { kind, words, .. } in measurement_runs(Path::new("out"), quick) {
                let parsed = kind.parse(&words).map(|_| ());
                assert!(parsed.is_ok(), "{words:?}: {parsed:?}");
            }
        }
    }
}
