//! `render --orbit K`: a turntable, K frames evenly around the scene's up
//! axis through its target, from one prepared scene (the volume, table,
//! skipping structures and pipeline built once; a frame changes only the
//! camera's constants and the culled rectangle), written as numbered PNGs
//! into a folder or as one animated GIF.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use serde_json::json;

use super::{check_validation, median, Backend, FrameBar, RenderArgs};
use voxcast::camera::Camera;
use voxcast::cpu;
use voxcast::gpu;
use voxcast::image::Image;
use voxcast::scene::Scene;

/// Where a turntable goes.
enum Output {
    /// `DIR/frame-0000.png`, ...
    Frames(PathBuf),
    /// One animated GIF, written once complete.
    Gif(PathBuf),
}

impl Output {
    /// `--out`: a folder (an existing one, or a path ending in `/`) or a
    /// `.gif`; WebP is refused (the `image` crate writes no animated WebP).
    fn of(out: &Path) -> Result<Output> {
        let extension = out
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_lowercase);
        let folder = out.is_dir() || out.as_os_str().to_string_lossy().ends_with('/');
        match extension.as_deref() {
            _ if folder => {
                std::fs::create_dir_all(out)
                    .with_context(|| format!("creating {}", out.display()))?;
                Ok(Output::Frames(out.to_path_buf()))
            }
            Some("gif") => Ok(Output::Gif(out.to_path_buf())),
            Some("webp") => bail!(
                "--orbit --out {}: the image crate writes no animated WebP; give a .gif or a folder (DIR/)",
                out.display()
            ),
            _ => bail!(
                "--orbit writes frames into a folder (--out DIR/) or one animated .gif, not {}",
                out.display()
            ),
        }
    }
}

/// The frames' cameras: `turns` evenly around the up axis, the scene's
/// own first.
fn cameras(camera: &Camera, turns: u32) -> Vec<Camera> {
    (0..turns)
        .map(|i| camera.turned(360.0 * i as f32 / turns as f32))
        .collect()
}

/// Renders the turntable of `scene` in `turns` frames.
pub(super) fn render(args: &RenderArgs, mut scene: Scene, turns: u32) -> Result<ExitCode> {
    let single = args.out_float.is_some() || args.out_depth.is_some();
    if args.probe || single || args.count_reads || args.frames > 1 {
        bail!(
            "--orbit takes none of --probe, --out-float, --out-depth, --count-reads and --frames"
        );
    }
    let output = Output::of(&args.out)?;
    let cameras = cameras(&scene.camera, turns);
    let bar = FrameBar::new(cameras.len(), 8);
    let mut frame_ms = Vec::with_capacity(cameras.len());
    let mut camera_ms = Vec::with_capacity(cameras.len());
    let mut gif_frames = Vec::new();
    let mut keep = |image: Image, i: usize| -> Result<()> {
        match &output {
            Output::Frames(dir) => image.save_png(&dir.join(format!("frame-{i:04}.png")))?,
            Output::Gif(_) => gif_frames.push(image.to_rgb8()),
        }
        bar.0.inc(1);
        Ok(())
    };
    let prepare_started = Instant::now();
    let mut prepare_ms = 0.0;
    let started;
    let device = match args.backend {
        Backend::Gpu => {
            let gpu = args.device.open()?;
            let settings = scene.settings();
            if gpu::bricked::needs_bricks(&gpu, &settings, &scene.volume, None)? {
                bail!("--orbit renders a volume that fits one device; this one needs bricks");
            }
            let tuning = gpu::raycast::Tuning {
                cull: !args.no_cull,
                quads: args.quads.tuning_for(cameras.len()),
                ..Default::default()
            };
            let mut prepared = gpu::raycast::PreparedScene::with_tuning(&gpu, &scene, tuning)?;
            prepare_ms = prepare_started.elapsed().as_secs_f64() * 1e3;
            bar.0.set_message("orbit");
            started = Instant::now();
            for (i, camera) in cameras.iter().enumerate() {
                let clock = Instant::now();
                prepared.set_camera(camera)?;
                camera_ms.push(clock.elapsed().as_secs_f64() * 1e3);
                let frame = prepared.frame(&gpu)?;
                frame_ms.push(clock.elapsed().as_secs_f64() * 1e3);
                keep(frame.image, i)?;
            }
            check_validation(&gpu)?;
            Some(gpu.info().clone())
        }
        Backend::Cpu | Backend::CpuF64 => {
            started = Instant::now();
            for (i, camera) in cameras.iter().enumerate() {
                let clock = Instant::now();
                scene.camera = camera.clone();
                let frame = match args.backend {
                    Backend::Cpu => cpu::render::<f32>(&scene)?,
                    _ => cpu::render::<f64>(&scene)?,
                };
                frame_ms.push(clock.elapsed().as_secs_f64() * 1e3);
                keep(frame.image, i)?;
            }
            None
        }
    };
    let seconds = started.elapsed().as_secs_f64();
    bar.finish();
    if let Output::Gif(path) = &output {
        write_gif(path, gif_frames)?;
    }
    let fps = cameras.len() as f64 / seconds;
    let [width, height] = [scene.camera.width, scene.camera.height];
    eprintln!(
        "voxcast: wrote {} frames of {width}x{height} to {} ({fps:.1} frames/s after {prepare_ms:.0} ms preparing)",
        cameras.len(),
        args.out.display(),
    );
    if args.json {
        let line = json!({
            "command": "render",
            "orbit": cameras.len(),
            "backend": format!("{:?}", args.backend).to_lowercase(),
            "device": device,
            "prepare_ms": prepare_ms,
            "frames_per_second": fps,
            "frame_ms": frame_ms,
            "median_frame_ms": median(&frame_ms),
            "median_camera_change_ms": (!camera_ms.is_empty()).then(|| median(&camera_ms)),
            "out": args.out.display().to_string(),
        });
        out!("{line}");
    }
    Ok(ExitCode::SUCCESS)
}

/// Writes `frames` as one looping GIF at 25 frames a second, into a file
/// beside `path` renamed when complete (no half-written animation).
fn write_gif(path: &Path, frames: Vec<image::RgbImage>) -> Result<()> {
    use image::codecs::gif::{GifEncoder, Repeat};
    let partial = path.with_extension("gif.partial");
    let write = || -> Result<()> {
        let file = std::io::BufWriter::new(std::fs::File::create(&partial)?);
        let mut encoder = GifEncoder::new_with_speed(file, 10);
        encoder.set_repeat(Repeat::Infinite)?;
        let delay = image::Delay::from_numer_denom_ms(40, 1);
        for rgb in frames {
            let rgba = image::DynamicImage::ImageRgb8(rgb).into_rgba8();
            encoder.encode_frame(image::Frame::from_parts(rgba, 0, 0, delay))?;
        }
        drop(encoder);
        std::fs::rename(&partial, path)?;
        Ok(())
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&partial);
        e.context(format!("writing {}", path.display()))
    })
}
