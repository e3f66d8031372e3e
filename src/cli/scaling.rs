//! `voxcast scaling`: frame time against pixels, N and volume size, and the
//! device memory of each volume; writes a report folder.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};

use super::{check_validation, BenchDeviceArgs, FrameBar};
use voxcast::study::{scaling, scaling_plot, ScalingOptions};
use voxcast::Correction;

/// Arguments of `voxcast scaling`.
#[derive(clap::Args)]
pub struct ScalingArgs {
    #[command(flatten)]
    device: BenchDeviceArgs,
    /// The correction every point uses.
    #[arg(long, value_enum, default_value_t = Correction::Polyfit)]
    correction: Correction,
    /// Timed frames per point.
    #[arg(long)]
    frames: Option<usize>,
    /// The largest volume side of the size sweep (powers of two from 64; 1024 needs 1 GiB).
    #[arg(long, default_value_t = 512)]
    max_volume: u32,
    /// A small, fast sweep (smoke tests, slow devices).
    #[arg(long)]
    quick: bool,
    /// Output folder: scaling.json, scaling.md, scaling.png.
    #[arg(long, default_value = "scaling")]
    out: PathBuf,
}

pub fn run(args: ScalingArgs) -> Result<ExitCode> {
    let mut options = if args.quick {
        ScalingOptions::quick()
    } else {
        ScalingOptions::full()
    };
    options.correction = args.correction;
    if let Some(frames) = args.frames {
        if frames == 0 {
            bail!("--frames must be at least 1");
        }
        options.frames = frames;
    }
    if !args.quick {
        if !(64..=2048).contains(&args.max_volume) {
            bail!("--max-volume {} is outside 64..=2048", args.max_volume);
        }
        options.volume_sides = (6..=11)
            .map(|k| 1u32 << k)
            .filter(|&s| s <= args.max_volume)
            .collect();
    }
    let gpu = args.device.open()?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let bar = FrameBar::new(options.frame_count(), 14);
    let points = scaling::run(&gpu, &options, &bar)?;
    bar.finish();
    check_validation(&gpu)?;
    let info = gpu.info();
    let device = format!(
        "{} ({} {}, Vulkan {})",
        info.name, info.driver_name, info.driver_info, info.api_version
    );
    let md = scaling::markdown(&points, &options, &device);
    std::fs::write(args.out.join("scaling.md"), &md)?;
    let report = serde_json::json!({
        "command": "scaling",
        "device": info.name,
        "driver": format!("{} {}", info.driver_name, info.driver_info),
        "api_version": info.api_version,
        "options": options,
        "points": points,
    });
    std::fs::write(
        args.out.join("scaling.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    scaling_plot(
        &args.out.join("scaling.png"),
        &format!("voxcast scaling on {}", info.name),
        &points,
    )?;
    out!("{md}");
    eprintln!(
        "voxcast: wrote {}/scaling.json, scaling.md, scaling.png",
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
