//! `render` in bricks (src/partition.rs): with `--memory-budget`, or where
//! the volume is longer than the device's 3D images or larger than one
//! allocation. A volume file is then read a brick at a time (never whole);
//! the image is the unbricked one.

use std::io::Write;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use serde_json::json;

use super::{check_validation, median, peak_host_bytes, Backend, RenderArgs};
use voxcast::gpu::bricked::{BrickReport, BrickedScene};
use voxcast::partition::{BrickLimits, Partition};
use voxcast::scene_file::{Defaults, SceneFile};
use voxcast::skip::Reach;
use voxcast::volume::{VolumeFile, VolumeSource, MAX_DIM};
use voxcast::{cpu, Image, Scene, Settings};

/// Where the bricks come from: the scene's volume, in memory, or its file.
pub(super) enum Source {
    /// A scene already read (the built-in volume, or one too long for the device).
    Loaded(Box<Scene>),
    /// A scene file whose volume is read a brick at a time.
    File(Box<SceneFile>),
}

impl Source {
    /// The scene's settings, and its volume to read bricks from: a file's
    /// header only (its default window from one pass over it), the built-in
    /// volume generated, a loaded scene's as it is.
    pub(super) fn open(self) -> Result<(Settings, Box<dyn VolumeSource>)> {
        self.open_with(VolumeFile::range)
    }

    /// `open`, a file's value range from `range` where no window is set.
    pub(super) fn open_with(
        self,
        range: impl FnOnce(&VolumeFile) -> voxcast::Result<(f64, f64)>,
    ) -> Result<(Settings, Box<dyn VolumeSource>)> {
        Ok(match self {
            Source::Loaded(scene) => (scene.settings(), Box::new(scene.volume)),
            Source::File(file) => match file.build_streamed_with(Defaults::RENDER, range)? {
                Some((volume, settings)) => (settings, Box::new(volume)),
                None => {
                    let scene = file.build(Defaults::RENDER)?;
                    (scene.settings(), Box::new(scene.volume))
                }
            },
        })
    }
}

/// Renders `source` in bricks under `budget` (device bytes per process;
/// `None`: the device's limits alone) as `args` say, writes the PNG and
/// (with --json) a line with the bricks' figures.
pub(super) fn render(args: &RenderArgs, source: Source, budget: Option<u64>) -> Result<ExitCode> {
    if args.probe {
        bail!("the probe renders whole volumes only: drop --memory-budget, or --probe");
    }
    if args.quads == super::Quads::On {
        bail!("bricks take a voxel a texel: drop --quads on, or --memory-budget and mpirun");
    }
    let read_started = Instant::now();
    let (settings, volume) = source.open()?;
    let read_ms = read_started.elapsed().as_secs_f64() * 1e3;
    let volume = volume.as_ref();
    let grid = volume.grid();
    let started = Instant::now();
    let mut frame_ms = Vec::new();
    let mut device = None;
    let (image, sample_counts, passes, peak_device_bytes, bricks) = match args.backend {
        Backend::Gpu => {
            let gpu = args.device.open()?;
            let name = gpu.info().name.clone();
            let prepared = BrickedScene::new(&gpu, &settings, volume, budget)
                .with_context(|| format!("bricks for {name}"))?;
            let mut last = None;
            for _ in 0..args.frames {
                let frame_started = Instant::now();
                last = Some(prepared.frame(&gpu, volume)?);
                frame_ms.push(frame_started.elapsed().as_secs_f64() * 1e3);
            }
            check_validation(&gpu)?;
            device = Some(gpu.info().clone());
            let frame = last.context("at least one frame")?;
            let bricks = prepared.partition().bricks().len();
            let peak = Some(frame.peak_device_bytes);
            (frame.image, frame.sample_counts, frame.bricks, peak, bricks)
        }
        Backend::Cpu | Backend::CpuF64 => {
            let partition = cpu_partition(&settings, volume, budget, args.backend)?;
            let mut last = None;
            for _ in 0..args.frames {
                let frame_started = Instant::now();
                last = Some(match args.backend {
                    Backend::Cpu => cpu::render_bricked::<f32>(&settings, volume, &partition)?,
                    _ => cpu::render_bricked::<f64>(&settings, volume, &partition)?,
                });
                frame_ms.push(frame_started.elapsed().as_secs_f64() * 1e3);
            }
            let frame = last.context("at least one frame")?;
            let bricks = partition.bricks().len();
            (frame.image, frame.sample_counts, Vec::new(), None, bricks)
        }
    };
    let wall_ms = started.elapsed().as_secs_f64() * 1e3;
    let samples = write_png(&image, &sample_counts, args, &format!("{bricks} bricks"))?;
    if args.json {
        let steady = if frame_ms.len() > 1 {
            &frame_ms[1..]
        } else {
            &frame_ms[..]
        };
        let line = json!({
            "command": "render",
            "backend": format!("{:?}", args.backend).to_lowercase(),
            "device": device.as_ref().map(|d| d.name.clone()),
            "driver": device.as_ref().map(|d| format!("{} {}", d.driver_name, d.driver_info)),
            "settings": voxcast::report::settings_of(&settings, grid),
            "read_ms": read_ms,
            "wall_ms": wall_ms,
            "frames": args.frames,
            "frame_ms": frame_ms,
            "median_frame_ms": median(steady),
            "samples": samples,
            "image_digest": image.digest(),
            "bricks": json!({
                "count": bricks,
                "memory_budget": budget,
                "volume_bytes": grid.bytes(),
                "peak_device_bytes": peak_device_bytes,
                "passes": passes.iter().map(pass_json).collect::<Vec<_>>(),
            }),
            "peak_host_bytes": peak_host_bytes(),
            "out": args.out.display().to_string(),
        });
        out!("{line}");
    }
    Ok(ExitCode::SUCCESS)
}

/// Writes the PNG and any float image (only once the whole frame is
/// rendered) and says so,
/// with the samples `counts` add up to (returned) and `what` rendered it.
pub(super) fn write_png(
    image: &Image,
    counts: &[u32],
    args: &RenderArgs,
    what: &str,
) -> Result<u64> {
    super::save_images(image, args)?;
    let samples = counts.iter().map(|&s| s as u64).sum();
    let [width, height] = [image.width, image.height];
    let out = args.out.display();
    eprintln!("voxcast: wrote {out} ({width}x{height}, {samples} samples, {what})");
    Ok(samples)
}

/// The CPU renderer's bricks: its budget holds each brick's voxels in their
/// type and as the renderer's floats, beside the frame's state.
fn cpu_partition(
    settings: &Settings,
    volume: &dyn VolumeSource,
    budget: Option<u64>,
    backend: Backend,
) -> Result<Partition> {
    let grid = volume.grid();
    let real = if backend == Backend::Cpu { 4 } else { 8 };
    let pixels = settings.camera.width as u64 * settings.camera.height as u64;
    let state = pixels * (4 * real + 4);
    let max_bytes = match budget {
        None => u64::MAX,
        Some(budget) => budget.checked_sub(state).filter(|&b| b > 0).with_context(|| {
            format!("memory budget {budget} bytes is below the {state} bytes the frame takes itself, before any brick")
        })?,
    };
    // A brick's voxels in their type, and as the renderer's floats.
    let per_voxel = grid.voxel_type.size() as u64 + real;
    let bytes = |size: [u32; 3]| Ok(size.iter().map(|&s| s as u64).product::<u64>() * per_voxel);
    let limits = BrickLimits {
        max_side: MAX_DIM,
        max_bytes,
    };
    let ghost = Partition::ghost(settings.needs_gradient(), Reach::of(&settings.sampling));
    Ok(Partition::new(grid.dims, ghost, limits, &bytes)?)
}

/// One pass's figures.
fn pass_json(r: &BrickReport) -> serde_json::Value {
    json!({
        "brick": r.index,
        "cells": r.cells,
        "voxels": r.voxels,
        "device_bytes": r.device_bytes,
        "read_ms": r.read_ms,
        "upload_ms": r.upload_ms,
        "render_ms": r.render_ms,
        "gpu_ms": r.gpu_ms,
        "pixels": r.pixels,
        "resident": r.resident,
    })
}
