//! Command-line parsing (clap) and the subcommands.

/// `println!` that returns an error instead of panicking when stdout is
/// closed (e.g. piped into `head`).
macro_rules! out {
    ($($arg:tt)*) => {
        writeln!(std::io::stdout().lock(), $($arg)*).context("writing to stdout")?
    };
}

mod bricked;
mod check;
mod orbit;
#[cfg(feature = "mpi")]
mod ranks;
mod scaling;
mod scene_args;
mod study;

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use serde_json::json;

use scene_args::SceneArgs;
use voxcast::cpu::Backend;
use voxcast::gpu::{self, DeviceSelector, Gpu, GpuOptions};
use voxcast::volume::VolumeSource;
use voxcast::{cpu, report};

/// Headless Vulkan volume ray caster with oversampling and opacity correction.
#[derive(Parser)]
#[command(name = "voxcast", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene to a PNG (with no flags: the built-in Marschner-Lobb scene).
    Render(RenderArgs),
    /// Render on the GPU and on the CPU and report the difference per channel.
    Compare(CompareArgs),
    /// List the Vulkan devices (the automatic choice marked).
    Devices(DevicesArgs),
    /// The fit error of the fast corrections over every voxel segment the rays traverse.
    FitError(FitErrorArgs),
    /// Time and error of every method at every N, side by side; writes a report folder.
    Study(study::StudyArgs),
    /// Frame time against pixels, N and volume size, and device memory; writes a report folder.
    Scaling(scaling::ScalingArgs),
    /// Prove voxcast on this device: GPU against CPU, goldens, extremes, study, scaling.
    Check(check::CheckArgs),
}

/// The device `--device` asks for: an index, or part of a name.
fn selector(device: Option<&str>) -> Option<DeviceSelector> {
    device.map(|d| match d.parse::<usize>() {
        Ok(i) => DeviceSelector::Index(i),
        Err(_) => DeviceSelector::Name(d.to_string()),
    })
}

#[derive(clap::Args)]
pub(crate) struct DeviceArgs {
    /// Vulkan device: an index from `voxcast devices`, or part of its name.
    #[arg(long, value_name = "NAME|INDEX")]
    device: Option<String>,
    /// The longest wait for one GPU submission, in seconds; past it the run
    /// ends with an error naming the device [default: VOXCAST_FENCE_TIMEOUT, else two minutes].
    #[arg(long, value_name = "SECONDS", value_parser = gpu::parse_timeout)]
    fence_timeout: Option<std::time::Duration>,
}

impl DeviceArgs {
    pub(crate) fn open(&self) -> Result<Gpu> {
        self.open_with(GpuOptions::from_env())
    }

    fn open_with(&self, mut options: GpuOptions) -> Result<Gpu> {
        options.device = selector(self.device.as_deref());
        if let Some(timeout) = self.fence_timeout {
            options.fence_timeout = timeout;
        }
        let gpu = Gpu::new(&options)?;
        let info = gpu.info();
        eprintln!(
            "voxcast: device {}: {} ({}; {} {}; Vulkan {}; validation {})",
            info.index,
            info.name,
            info.device_type,
            info.driver_name,
            info.driver_info,
            info.api_version,
            if gpu.validation_enabled() {
                "on"
            } else {
                "off"
            }
        );
        Ok(gpu)
    }
}

/// The device of a measurement: validation off (it would be timed too), and
/// a CPU device (lavapipe) only where asked for, since its figures say
/// nothing about a GPU.
#[derive(clap::Args)]
pub(crate) struct BenchDeviceArgs {
    #[command(flatten)]
    device: DeviceArgs,
    /// Measure on a CPU device (lavapipe) too; without it a CPU device is
    /// refused with exit code 2.
    #[arg(long)]
    allow_cpu: bool,
}

/// A CPU device was chosen where a GPU is wanted, without `--allow-cpu`:
/// exit code 2. The device's name, and why a GPU is wanted.
#[derive(Debug, thiserror::Error)]
#[error("the device is {0}, a CPU device: {1} (--allow-cpu takes it anyway)")]
pub(crate) struct CpuDeviceRefused(String, &'static str);

/// Why a measurement refuses a CPU device.
const TIMINGS_OF_A_CPU: &str = "its timings say nothing about a GPU";

impl BenchDeviceArgs {
    pub(crate) fn open(&self) -> Result<Gpu> {
        let options = GpuOptions {
            validation: gpu::Validation::Off,
            ..GpuOptions::from_env()
        };
        let gpu = self.device.open_with(options)?;
        if gpu.info().is_cpu() && !self.allow_cpu {
            return Err(CpuDeviceRefused(gpu.info().name.clone(), TIMINGS_OF_A_CPU).into());
        }
        Ok(gpu)
    }
}

/// How the ranks composite their layers (src/cli/ranks.rs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
enum Compositing {
    /// Binary swap where the scene has no early termination and the ranks
    /// are a power of two; the chain otherwise.
    #[default]
    Auto,
    /// Front to back through the ranks, in bands of rows: one process's
    /// image bit for bit.
    Chain,
    /// Binary swap: the layers at once, then log2 K rounds of trades.
    BinarySwap,
}

/// Whether the volume's texels are quads (`Tuning::quads`, src/gpu/quads.rs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
enum Quads {
    /// On CPU devices (lavapipe), for more than one frame of a volume whose
    /// quads take at most 256 MiB, unless streamed; off on GPUs, and for
    /// --probe.
    #[default]
    Auto,
    /// Quads (exact interpolation only).
    On,
    /// A voxel a texel.
    Off,
}

impl Quads {
    /// `Tuning::quads` for a scene that renders `frames` frames: `auto`
    /// leaves one frame a voxel a texel, since packing the quads costs more
    /// than one frame gains (the engine CT on lavapipe: about 40-80 ms more
    /// to prepare, 10-25 ms less a frame; docs/speed.md, "Quad texels").
    fn tuning_for(self, frames: usize) -> Option<bool> {
        match self {
            Quads::Auto if frames == 1 => Some(false),
            Quads::Auto => None,
            Quads::On => Some(true),
            Quads::Off => Some(false),
        }
    }
}

#[derive(clap::Args)]
struct RenderArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    device: DeviceArgs,
    /// Where the frame is computed.
    #[arg(long, value_enum, default_value_t = Backend::Gpu)]
    backend: Backend,
    /// Output PNG.
    #[arg(long, default_value = "voxcast.png")]
    out: PathBuf,
    /// Also the float image, as NumPy's .npy (float32, height x width x 4,
    /// RGBA, top row first): the values the PNG rounds, for comparisons.
    #[arg(long, value_name = "FILE.npy")]
    out_float: Option<PathBuf>,
    /// Also each ray's depth, as NumPy's .npy (float32, height x width, top
    /// row first): the distance in world units from the eye (orthographic:
    /// the view plane) of the sample after which the ray's opacity first
    /// reached --depth-threshold, +inf where it never did.
    #[arg(long, value_name = "FILE.npy")]
    out_depth: Option<PathBuf>,
    /// Print one line of JSON on stdout: device, settings, timings, samples, bytes.
    #[arg(long)]
    json: bool,
    /// Frames to render of the same scene (GPU: uploaded and compiled once);
    /// the PNG is the last one. With --json: each frame's wall-clock and GPU
    /// ms, and their medians over frames 2..K (lavapipe compiles pipelines
    /// lazily, so the first frame can take seconds).
    #[arg(long, value_name = "K", default_value_t = 1,
          value_parser = clap::value_parser!(u32).range(1..=100_000))]
    frames: u32,
    /// GPU: run the shader on every pixel, also where no ray can reach an
    /// occupied brick (for comparisons: the same image, more work).
    #[arg(long)]
    no_cull: bool,
    /// GPU, with --json: count the shader's image reads per sample with the
    /// CPU port on every 4th pixel of every 4th row (a CPU pass of its own;
    /// the CPU backends count theirs over the whole frame anyway).
    #[arg(long)]
    count_reads: bool,
    /// A turntable: K frames evenly around the scene's up axis through its
    /// target, from one prepared scene, into `--out DIR/` (frame-0000.png,
    /// ...) or `--out FILE.gif` (one looping animation); reports frames per
    /// second.
    #[arg(long, value_name = "K",
          value_parser = clap::value_parser!(u32).range(1..=3600))]
    orbit: Option<u32>,
    /// With mpirun: the frame's state passes from rank to rank in N bands of
    /// rows, so that the ranks render different bands at once (default: 4
    /// bands a rank, where each rank's bricks stay on its device; 1: the
    /// whole image at a time, one rank after another).
    #[arg(long, value_name = "N",
          value_parser = clap::value_parser!(u32).range(1..=65_536))]
    bands: Option<u32>,
    /// With mpirun: how the ranks composite their layers of the image.
    #[arg(long, value_enum, default_value_t = Compositing::Auto)]
    compositing: Compositing,
    /// Render the probe instead: the same rays, every sample's 8 volume
    /// loads and their maximum, no classification, compositing, skipping or
    /// early termination (a limit to measure the ray caster's samples per
    /// second against; the image is the maximum value in grey).
    #[arg(long)]
    probe: bool,
    /// GPU: stream the volume from its file (or the built-in signal) into
    /// the device a slab of slices at a time, the skipping structures built
    /// along the way, so that host memory holds two slabs (about 16 MiB
    /// each), never the whole volume (lavapipe's device memory is host
    /// memory: without this the volume is there twice). The same image.
    #[arg(long)]
    stream: bool,
    /// GPU: the volume image's texels: quads hold a voxel and the three
    /// after it in x and y, so that a cell's 8 voxels are 2 loads, for 4
    /// times the device memory. The same image.
    #[arg(long, value_enum, default_value_t = Quads::Auto)]
    quads: Quads,
}

/// The pixel stride of `--count-reads`.
const COUNT_READS_STRIDE: u32 = 4;

#[derive(clap::Args)]
struct CompareArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    device: DeviceArgs,
    /// Largest allowed |GPU - CPU| in any channel of the float image.
    #[arg(long, default_value_t = report::Tolerance::DEFAULT.max_tolerance)]
    max_tolerance: f64,
    /// Largest allowed mean |GPU - CPU| in any channel.
    #[arg(long, default_value_t = report::Tolerance::DEFAULT.mean_tolerance)]
    mean_tolerance: f64,
    /// Print one line of JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct FitErrorArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Print one line of JSON on stdout instead of the table.
    #[arg(long)]
    json: bool,
}

/// Parses the command line, runs it, and maps errors to a message and exit code 1.
pub fn run() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(args) => render(args),
        Command::Compare(args) => compare(args),
        Command::Devices(args) => devices(args),
        Command::FitError(args) => fit_error(args),
        Command::Study(args) => study::run(args),
        Command::Scaling(args) => scaling::run(args),
        Command::Check(args) => check::run(args),
    };
    match result {
        Ok(code) => code,
        Err(error) => {
            eprintln!("voxcast: error: {error:#}");
            match error.downcast_ref::<CpuDeviceRefused>() {
                Some(_) => ExitCode::from(2),
                None => ExitCode::FAILURE,
            }
        }
    }
}

/// Fails when the validation layer reported errors during the run.
pub(crate) fn check_validation(gpu: &Gpu) -> Result<()> {
    let errors = gpu.take_validation_errors();
    if !errors.is_empty() {
        bail!(
            "{} Vulkan validation error(s), first: {}",
            errors.len(),
            errors[0]
        );
    }
    Ok(())
}

/// Writes a render's PNG and, where asked, its float image.
fn save_images(image: &voxcast::image::Image, args: &RenderArgs) -> Result<()> {
    image.save_png(&args.out)?;
    if let Some(path) = &args.out_float {
        image.save_npy(path)?;
    }
    Ok(())
}

fn render(args: RenderArgs) -> Result<ExitCode> {
    let file = args.scene.file()?;
    let budget = file.memory_budget()?;
    if args.out_depth.is_some() && (args.probe || launched_by_mpi() || budget.is_some()) {
        bail!("--out-depth renders a composited volume on one device: without --probe, mpirun and --memory-budget");
    }
    if args.quads != Quads::Auto && args.backend != Backend::Gpu {
        bail!("--quads lays out the GPU's volume image: it takes --backend gpu");
    }
    if args.stream && (args.backend != Backend::Gpu || args.probe || args.count_reads) {
        bail!("--stream renders on the GPU backend, without --probe and --count-reads (which need the volume in memory)");
    }
    if args.stream && (args.orbit.is_some() || launched_by_mpi() || budget.is_some()) {
        bail!("--stream renders frames of one scene on one device: without --orbit, and without mpirun and --memory-budget, whose bricks stream from the file already");
    }
    if let Some(turns) = args.orbit {
        if launched_by_mpi() || budget.is_some() {
            bail!("--orbit renders on one device: without mpirun and --memory-budget");
        }
        let scene = file.build(voxcast::scene_file::Defaults::RENDER)?;
        return orbit::render(&args, scene, turns);
    }
    if launched_by_mpi() {
        #[cfg(feature = "mpi")]
        return ranks::render(&args, bricked::Source::File(Box::new(file)), budget);
        #[cfg(not(feature = "mpi"))]
        bail!("started by mpirun, but this voxcast was built without MPI: build it with `cargo build --release --features mpi`");
    }
    if args.bands.is_some() || args.compositing != Compositing::Auto {
        bail!("--bands and --compositing are for ranks started by mpirun");
    }
    if let Some(budget) = budget {
        return bricked::render(&args, bricked::Source::File(Box::new(file)), Some(budget));
    }
    // Named in errors that come after the volume is read (a device limit).
    let volume_name = file.volume.path.as_ref().map_or_else(
        || "the built-in volume".to_string(),
        |p| p.display().to_string(),
    );
    let read_started = Instant::now();
    // A streamed volume's source, and otherwise the volume read.
    let (settings, streamed, scene) = match args.stream {
        true => {
            let (settings, source) = file.build_source(voxcast::scene_file::Defaults::RENDER)?;
            (settings, Some(source), None)
        }
        false => {
            let scene = file.build(voxcast::scene_file::Defaults::RENDER)?;
            (scene.settings(), None, Some(scene))
        }
    };
    let volume: &dyn VolumeSource = match (&streamed, &scene) {
        (Some(source), _) => source.as_ref(),
        (None, Some(scene)) => &scene.volume,
        (None, None) => unreachable!("a volume read or streamed"),
    };
    let read_ms = read_started.elapsed().as_secs_f64() * 1e3;
    let frames = args.frames as usize;
    let started = Instant::now();
    // Per frame: wall-clock ms (dispatch, wait and readback; the CPU
    // renderers: the whole render) and GPU timestamp ms where the queue has them.
    let mut frame_ms = Vec::with_capacity(frames);
    let mut frame_gpu_ms = Vec::with_capacity(frames);
    let mut prepare_ms = None;
    let mut prepare_times = None;
    let mut volume_bytes = None;
    let mut rendered_pixels = None;
    let mut bands = None;
    let mut reads = None; // (reads, the samples they were counted over, pixel stride)
    let mut transfer_change_ms = None;
    let mut driver_statistics = None;
    let mut variant = None; // the GPU's module
    let mut depths = None; // with --out-depth
    let (image, samples, device_bytes, device) = match args.backend {
        Backend::Gpu => {
            let gpu = args.device.open()?;
            if !args.probe && gpu::bricked::needs_bricks(&gpu, &settings, volume, None)? {
                // Longer than the device's 3D images, or past one allocation.
                if args.out_depth.is_some() {
                    bail!(
                        "--out-depth renders a volume that fits one device; this one needs bricks"
                    );
                }
                drop(gpu);
                let source = match scene {
                    Some(scene) => bricked::Source::Loaded(Box::new(scene)),
                    None => bricked::Source::File(Box::new(file)),
                };
                return bricked::render(&args, source, None);
            }
            let prepare_started = Instant::now();
            let tuning = gpu::raycast::Tuning {
                cull: !args.no_cull,
                depth: args.out_depth.is_some(),
                quads: args.quads.tuning_for(frames),
                ..Default::default()
            };
            let mut prepared = match (&scene, args.probe) {
                (Some(scene), true) => {
                    let quads = gpu::raycast::Tuning {
                        quads: tuning.quads,
                        ..Default::default()
                    };
                    gpu::raycast::PreparedScene::probe_with_tuning(&gpu, scene, quads)
                }
                (Some(scene), false) => {
                    gpu::raycast::PreparedScene::with_tuning(&gpu, scene, tuning)
                }
                (None, _) => gpu::raycast::PreparedScene::streamed(&gpu, &settings, volume, tuning),
            }
            .with_context(|| format!("{volume_name} on {}", gpu.info().name))?;
            rendered_pixels = Some(prepared.rect().pixels());
            prepare_ms = Some(prepare_started.elapsed().as_secs_f64() * 1e3);
            prepare_times = Some(prepared.prepare_times());
            volume_bytes = Some(prepared.volume_bytes());
            driver_statistics = prepared.driver_statistics()?;
            variant = Some(prepared.variant());
            if args.json && !args.probe {
                // What a new transfer function costs, here the same one
                // again: the table's upload and what depends on it (the
                // empty-space grid, the clear-cell bits, the culled
                // rectangle) rebuilt, as for a function whose transparent
                // entries move; then kept, as for one whose do not.
                let mut timed = |rebuild| -> Result<f64> {
                    let started = Instant::now();
                    prepared.set_transfer_from(&gpu, &settings, volume, rebuild)?;
                    Ok(started.elapsed().as_secs_f64() * 1e3)
                };
                use gpu::raycast::Rebuild;
                transfer_change_ms = Some(json!({
                    "rebuilt": timed(Rebuild::Always)?,
                    "kept": timed(Rebuild::WhereNeeded)?,
                }));
            }
            let mut last = None;
            for _ in 0..frames {
                let frame_started = Instant::now();
                let frame = prepared.frame(&gpu)?;
                frame_ms.push(frame_started.elapsed().as_secs_f64() * 1e3);
                frame_gpu_ms.push(frame.gpu_ms);
                last = Some(frame);
            }
            check_validation(&gpu)?;
            let frame = last.expect("at least one frame");
            let samples = frame.sample_counts.iter().map(|&s| s as u64).sum::<u64>();
            bands = Some(frame.tiles);
            depths = frame.depths;
            (
                frame.image,
                samples,
                Some(frame.device_bytes),
                Some(gpu.info().clone()),
            )
        }
        Backend::Cpu | Backend::CpuF64 => {
            let scene = scene.as_ref().expect("read: --stream is for the GPU");
            let mut last = None;
            for _ in 0..frames {
                let frame_started = Instant::now();
                let frame = match (args.backend, args.probe) {
                    (Backend::Cpu, false) if args.out_depth.is_some() => {
                        let (frame, taken) = cpu::render_with_depths::<f32>(scene)?;
                        depths = Some(taken);
                        frame
                    }
                    (_, false) if args.out_depth.is_some() => {
                        let (frame, taken) = cpu::render_with_depths::<f64>(scene)?;
                        depths = Some(taken);
                        frame
                    }
                    (Backend::Cpu, false) => cpu::render::<f32>(scene)?,
                    (_, false) => cpu::render::<f64>(scene)?,
                    (Backend::Cpu, true) => cpu::probe::<f32>(scene)?,
                    (_, true) => cpu::probe::<f64>(scene)?,
                };
                frame_ms.push(frame_started.elapsed().as_secs_f64() * 1e3);
                frame_gpu_ms.push(None);
                last = Some(frame);
            }
            let frame = last.expect("at least one frame");
            let samples = frame.sample_counts.iter().map(|&s| s as u64).sum::<u64>();
            reads = Some((frame.reads, samples, 1));
            (frame.image, samples, None, None)
        }
    };
    let wall_ms = started.elapsed().as_secs_f64() * 1e3;
    let gpu_ms = frame_gpu_ms[0];
    let frame_gpu_ms: Option<Vec<f64>> = frame_gpu_ms.into_iter().collect();
    // Medians over the frames after the first (the first alone when K = 1).
    let steady = |values: &[f64]| {
        median(if values.len() > 1 {
            &values[1..]
        } else {
            values
        })
    };
    let median_frame_ms = steady(&frame_ms);
    let median_gpu_ms = frame_gpu_ms.as_deref().map(steady);
    save_images(&image, &args)?;
    if let (Some(path), Some(depths)) = (&args.out_depth, &depths) {
        let shape = [image.height as u64, image.width as u64];
        voxcast::image::write_npy(path, &shape, depths)?;
    }
    let timing = match (frames, median_gpu_ms) {
        (1, Some(ms)) => format!(", GPU {ms:.3} ms"),
        (1, None) => String::new(),
        (k, gpu) => format!(
            ", {k} frames, first {:.1} ms, median of the rest {median_frame_ms:.1} ms{}",
            frame_ms[0],
            gpu.map(|ms| format!(" (GPU {ms:.3} ms)"))
                .unwrap_or_default()
        ),
    };
    eprintln!(
        "voxcast: wrote {} ({}x{}, {} samples{timing})",
        args.out.display(),
        image.width,
        image.height,
        samples,
    );
    if args.json {
        // Before the count's own CPU copy of the volume.
        let peak_host_bytes = peak_host_bytes();
        if args.count_reads && reads.is_none() {
            let compact = variant.is_some_and(|v| v.compact_segments);
            let scene = scene
                .as_ref()
                .expect("read: --stream refuses --count-reads");
            let (counted, samples) = cpu::count_reads(scene, COUNT_READS_STRIDE, compact)?;
            reads = Some((counted, samples, COUNT_READS_STRIDE));
        }
        let per_sample = |n: u64, samples: u64| n as f64 / samples.max(1) as f64;
        let reads = reads.map(|(r, samples, stride)| {
            json!({
                "volume_per_sample": per_sample(r.volume, samples),
                "table_per_sample": per_sample(r.table, samples),
                "table_repeat_share": per_sample(r.table_repeats, r.table / 2),
                "samples_counted": samples,
                "pixel_stride": stride,
            })
        });
        let line = json!({
            "command": "render",
            "backend": format!("{:?}", args.backend).to_lowercase(),
            "device": device.as_ref().map(|d| d.name.clone()),
            "device_type": device.as_ref().map(|d| d.device_type.clone()),
            "driver": device.as_ref().map(|d| format!("{} {}", d.driver_name, d.driver_info)),
            "api_version": device.as_ref().map(|d| d.api_version.clone()),
            "settings": report::settings_of(&settings, volume.grid()),
            "streamed": args.stream,
            "gpu_ms": gpu_ms,
            "wall_ms": wall_ms,
            "frames": frames,
            "prepare_ms": prepare_ms,
            // The volume read (and generated) on the host, then `prepare_ms` by part.
            "read_ms": read_ms,
            "prepare": prepare_times,
            // A new transfer function on the prepared scene (set_transfer).
            "transfer_change_ms": transfer_change_ms,
            "frame_ms": frame_ms,
            "frame_gpu_ms": frame_gpu_ms,
            "first_frame_ms": frame_ms[0],
            "median_frame_ms": median_frame_ms,
            "median_gpu_ms": median_gpu_ms,
            "samples": samples,
            "image_digest": image.digest(),
            "rendered_pixels": rendered_pixels,
            "bands": bands,
            "device_bytes": device_bytes,
            "volume_device_bytes": volume_bytes,
            // The frame's image and sample counts as read back (RGBA32F + u32).
            "frame_host_bytes": image.pixels.len() as u64 * 20,
            "peak_host_bytes": peak_host_bytes,
            // Image reads as the shader makes them, counted by the CPU port.
            "reads": reads,
            "shader": shader_json(variant.unwrap_or_else(|| {
                let scene = scene.as_ref().expect("read: a CPU backend");
                match args.probe {
                    true => gpu::raycast::probe_variant(scene),
                    false => gpu::raycast::variant(scene),
                }
            }))?,
            // VK_KHR_pipeline_executable_properties, where the driver has it.
            "driver_statistics": driver_statistics,
            "out": args.out.display().to_string(),
        });
        out!("{line}");
    }
    Ok(ExitCode::SUCCESS)
}

/// Whether an MPI launcher started this process with others (OpenMPI's and
/// PMI's environment): then `render` runs as one rank of them.
fn launched_by_mpi() -> bool {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"]
        .iter()
        .filter_map(|name| std::env::var(name).ok())
        .any(|size| size.parse::<u32>().is_ok_and(|k| k > 1))
}

/// The process's peak resident memory (VmHWM, Linux only): the volume, the
/// frames, the driver's own (lavapipe's device memory is host memory).
fn peak_host_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// The module's variant and what it holds: the GPU's where it rendered
/// (`gpu`), else the one a device would compile for the scene.
fn shader_json(variant: voxcast::shader::RaycastVariant) -> Result<serde_json::Value> {
    let words = voxcast::shader::raycast(variant)?;
    Ok(json!({
        "voxel_format": variant.voxel_type.name(),
        "correction": variant.correction,
        "lighting": variant.lighting,
        "jitter": variant.jitter,
        "probe": variant.probe,
        "interpolation": variant.interpolation.name(),
        "compact_segments": variant.compact_segments,
        "quads": variant.quads,
        "spirv_words": words.len(),
        "inventory": voxcast::shader::inventory(&words),
    }))
}

/// A frame-counting progress bar for the long subcommands (study, scaling).
pub(crate) struct FrameBar(indicatif::ProgressBar);

impl FrameBar {
    /// A bar of `frames` frames with a phase label `label_width` wide.
    pub(crate) fn new(frames: usize, label_width: usize) -> FrameBar {
        let bar = indicatif::ProgressBar::new(frames as u64);
        let template =
            format!("{{msg:{label_width}}} [{{bar:40}}] {{pos}}/{{len}} frames, {{elapsed}}");
        bar.set_style(indicatif::ProgressStyle::with_template(&template).expect("valid template"));
        FrameBar(bar)
    }

    /// Removes the bar from the terminal.
    pub(crate) fn finish(&self) {
        self.0.finish_and_clear();
    }
}

impl voxcast::study::Progress for FrameBar {
    fn tick(&self) {
        self.0.inc(1);
    }
    fn phase(&self, what: &str) {
        self.0.set_message(what.to_string());
    }
}

/// The median of a non-empty list (the mean of the middle two for even lengths).
fn median(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mid = sorted.len() / 2;
    if sorted.len() % 2 == 1 {
        sorted[mid]
    } else {
        0.5 * (sorted[mid - 1] + sorted[mid])
    }
}

fn compare(args: CompareArgs) -> Result<ExitCode> {
    let scene = args.scene.build()?;
    let gpu = args.device.open()?;
    let tolerance = report::Tolerance {
        max_tolerance: args.max_tolerance,
        mean_tolerance: args.mean_tolerance,
    };
    let c = report::compare(&gpu, &scene, tolerance)?;
    check_validation(&gpu)?;
    if args.json {
        out!("{}", serde_json::to_value(&c)?);
    } else {
        for (channel, name) in ["R", "G", "B", "A"].iter().enumerate() {
            out!(
                "{name}: max {:.3e}  mean {:.3e}",
                c.difference.max_abs[channel],
                c.difference.mean_abs[channel]
            );
        }
        out!(
            "worst pixel {:?}; {} of {} pixels differ; {} pixels took a different number of samples",
            c.difference.worst_pixel,
            c.difference.differing_pixels,
            c.pixels,
            c.sample_count_mismatches
        );
        out!(
            "{} (tolerance: max {:.1e}, mean {:.1e})",
            if c.pass { "PASS" } else { "FAIL" },
            args.max_tolerance,
            args.mean_tolerance
        );
    }
    Ok(if c.pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn fit_error(args: FitErrorArgs) -> Result<ExitCode> {
    let scene = args.scene.build()?;
    if args.json {
        out!("{}", report::fit_error(&scene)?);
        return Ok(ExitCode::SUCCESS);
    }
    let report = voxcast::fit_error::fit_error(&scene)?;
    let share = |count: u64| 100.0 * count as f64 / report.segments.max(1) as f64;
    out!(
        "x{} oversampling: {} segments, {} non-empty ({:.1}%); {} non-empty with a transparent unit sample ({:.1}% of non-empty; pow gives them mean opacity {:.4})",
        report.oversample,
        report.segments,
        report.non_empty,
        share(report.non_empty),
        report.unit_transparent,
        100.0 * report.unit_transparent as f64 / report.non_empty.max(1) as f64,
        report.unit_transparent_pow_opacity
    );
    out!("over the non-empty segments:");
    out!(
        "{:<16} {:<8} {:>10} {:>10} {:>10} {:>9} {:>9}",
        "method",
        "error",
        "mean",
        "std",
        "max",
        ">0.1 %",
        ">0.01 %"
    );
    for m in &report.methods {
        for (what, e) in [("|dp|", &m.factor), ("|dA|", &m.opacity)] {
            out!(
                "{:<16} {:<8} {:>10.3e} {:>10.3e} {:>10.3e} {:>9.4} {:>9.4}",
                m.method.name(),
                what,
                e.mean,
                e.std,
                e.max,
                100.0 * e.above_0_1,
                100.0 * e.above_0_01
            );
        }
    }
    out!("histogram of |dp| (bins <1e-8, <1e-7, ..., <1e-1, <=1):");
    for m in &report.methods {
        out!("{:<16} {:?}", m.method.name(), m.factor.histogram);
    }
    Ok(ExitCode::SUCCESS)
}

#[derive(clap::Args)]
struct DevicesArgs {
    /// Vulkan device to mark as chosen: an index, or part of its name.
    #[arg(long, value_name = "NAME|INDEX")]
    device: Option<String>,
    /// Print one line of JSON: every device with its type, driver, API
    /// version and the limits voxcast depends on, and the choice.
    #[arg(long)]
    json: bool,
    /// Fail with exit code 2 where the chosen device is a CPU one (lavapipe).
    #[arg(long)]
    require_gpu: bool,
}

fn devices(args: DevicesArgs) -> Result<ExitCode> {
    let devices = gpu::list_devices().context("listing Vulkan devices")?;
    if devices.is_empty() {
        bail!("the Vulkan loader reports no devices; install a driver (scripts/setup.sh installs lavapipe)");
    }
    let chosen = match selector(args.device.as_deref()) {
        None => gpu::automatic_choice(&devices),
        Some(selector) => Some(gpu::choose_device(&devices, Some(&selector))?),
    };
    if args.require_gpu {
        if let Some(d) = chosen.map(|i| &devices[i]).filter(|d| d.is_cpu()) {
            let why = "no GPU is chosen (voxcast devices lists them all)";
            return Err(CpuDeviceRefused(d.name.clone(), why).into());
        }
    }
    if args.json {
        out!("{}", json!({ "devices": devices, "chosen": chosen }));
        return Ok(ExitCode::SUCCESS);
    }
    for d in &devices {
        let mark = if Some(d.index) == chosen {
            " [chosen]"
        } else {
            ""
        };
        out!(
            "{}: {} ({}; {} {}; Vulkan {}; vendor 0x{:04x} device 0x{:04x}){mark}",
            d.index,
            d.name,
            d.device_type,
            d.driver_name,
            d.driver_info,
            d.api_version,
            d.vendor_id,
            d.device_id
        );
    }
    Ok(ExitCode::SUCCESS)
}
