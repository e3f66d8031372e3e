//! `mpirun -np K voxcast render ...` (the `mpi` feature): the volume's
//! bricks split among K processes, each reading and rendering only its own
//! on its own device, and the image equal to one process's.
//!
//! Every rank makes the same partition (at least K bricks) and owns a run of
//! K's share of them in the partition's order, which is a k-d tree's leaf
//! order, so a rank's bricks lie together. The frame's state (premultiplied
//! colour, opacity and samples per pixel) passes front to back along the
//! visibility order: the rank owning the next bricks receives it, runs their
//! passes continuing from it, and sends it on; the last sends it to rank 0,
//! which composites the background and writes the outputs.
//!
//! Why a front-to-back chain and not binary swap or radix-k: those blend
//! partial images that each rank rendered from an empty ray, after the fact.
//! A back rank cannot know where the ranks in front reached the
//! early-termination opacity, so it would composite segments that one
//! process stops before (up to 1 - termination in a pixel: 0.01 at the
//! default), and the over operator's order of operations differs from the
//! ray's. The chain gives the one-process image bit for bit, with early
//! termination and empty-space skipping across ranks. Its price is that
//! the ranks' passes run one after another: the ranks hold the volume
//! between them (memory scales with K), not its rendering time, and each
//! pass of the state costs one image of messages.
//!
//! A rank that fails (no device, an unreadable file, a brick too large)
//! prints its error with its rank and aborts the job: every rank ends,
//! non-zero, and none waits for a message that will not come.

use std::io::Write;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use mpi::traits::*;
use serde_json::json;

use super::bricked;
use super::{check_validation, median, peak_host_bytes, settings_json_of, Backend, RenderArgs};
use voxcast::gpu::bricked::{BrickReport, BrickedScene, FrameState};
use voxcast::gpu::Gpu;
use voxcast::volume::VolumeSource;

/// The message tag of the frame state, and of a rank's figures.
const STATE: i32 = 1;
const FIGURES: i32 = 2;

/// Renders as one rank of the MPI job; an error ends the whole job.
pub(super) fn render(
    args: &RenderArgs,
    source: bricked::Source,
    budget: Option<u64>,
) -> Result<ExitCode> {
    let Some(universe) = mpi::initialize() else {
        bail!("MPI was initialised already");
    };
    let world = universe.world();
    let (rank, size) = (world.rank(), world.size());
    match render_rank(args, source, budget, &world) {
        Ok(code) => Ok(code),
        Err(error) => {
            eprintln!("voxcast: error (rank {rank} of {size}): {error:#}");
            world.abort(1)
        }
    }
}

/// Which rank owns brick `index` of `bricks`: K contiguous runs of the
/// partition's order, as equal as they divide.
fn owner(index: usize, bricks: usize, ranks: usize) -> i32 {
    (index * ranks / bricks) as i32
}

fn render_rank(
    args: &RenderArgs,
    source: bricked::Source,
    budget: Option<u64>,
    world: &mpi::topology::SimpleCommunicator,
) -> Result<ExitCode> {
    let (rank, ranks) = (world.rank(), world.size() as usize);
    if args.backend != Backend::Gpu || args.probe {
        bail!("with mpirun, render takes the GPU backend and no --probe");
    }
    // The default window: each rank reads its share of the slices, and the
    // ranks agree on the whole range.
    let (settings, volume) = source.open_with(|file| {
        let nz = file.grid().dims[2] as usize;
        let share = (rank as usize * nz / ranks) as u32..((rank as usize + 1) * nz / ranks) as u32;
        let (lo, hi) = file.range_of(share)?;
        let (mut low, mut high) = (0f64, 0f64);
        use mpi::collective::SystemOperation;
        world.all_reduce_into(&lo, &mut low, SystemOperation::min());
        world.all_reduce_into(&hi, &mut high, SystemOperation::max());
        Ok((low, high))
    })?;
    let volume = volume.as_ref();
    let gpu = args.device.open()?;
    let scene = BrickedScene::with_at_least(&gpu, &settings, volume, budget, ranks)
        .with_context(|| format!("bricks for {}", gpu.info().name))?;
    let bricks = scene.partition().bricks().len();
    // Every rank must have made the same partition (the same device limits).
    let (mut fewest, mut most) = (0u64, 0u64);
    world.all_reduce_into(
        &(bricks as u64),
        &mut fewest,
        mpi::collective::SystemOperation::min(),
    );
    world.all_reduce_into(
        &(bricks as u64),
        &mut most,
        mpi::collective::SystemOperation::max(),
    );
    if fewest != most {
        bail!("the ranks' devices split the volume differently ({fewest} to {most} bricks): give them one --memory-budget that all of them can hold");
    }
    let mut frame_ms = Vec::with_capacity(args.frames as usize);
    let mut last = None;
    for _ in 0..args.frames {
        let started = Instant::now();
        last = Some(chain(world, &scene, &gpu, volume)?);
        frame_ms.push(started.elapsed().as_secs_f64() * 1e3);
    }
    let Chain {
        state,
        reports,
        sent_bytes,
        messages,
        passes_ms,
    } = last.context("at least one frame")?;
    check_validation(&gpu)?;
    let figures = json!({
        "rank": rank,
        "device": gpu.info().name,
        "bricks": reports.len(),
        "passes_ms": passes_ms,
        "read_ms": reports.iter().map(|r| r.read_ms).sum::<f64>(),
        "upload_ms": reports.iter().map(|r| r.upload_ms).sum::<f64>(),
        "gpu_ms": reports.iter().map(|r| r.gpu_ms.unwrap_or(0.0)).sum::<f64>(),
        "sent_bytes": sent_bytes,
        "messages": messages,
        "peak_host_bytes": peak_host_bytes(),
    });
    let Some(state) = state else {
        let text = figures.to_string();
        world
            .process_at_rank(0)
            .send_with_tag(text.as_bytes(), FIGURES);
        return Ok(ExitCode::SUCCESS);
    };
    let mut per_rank = vec![figures];
    for r in 1..ranks as i32 {
        let (text, _) = world.process_at_rank(r).receive_vec_with_tag::<u8>(FIGURES);
        per_rank.push(serde_json::from_slice(&text).context("a rank's figures")?);
    }
    let image = scene.finish(&state);
    let what = format!("{bricks} bricks on {ranks} ranks");
    let samples = bricked::write_png(&image, &state.sample_counts, args, &what)?;
    if args.json {
        let line = json!({
            "command": "render",
            "backend": "gpu",
            "ranks": ranks,
            "compositing": "front-to-back chain",
            "settings": settings_json_of(&settings, volume.grid()),
            "frame_ms": frame_ms,
            "median_frame_ms": median(if frame_ms.len() > 1 { &frame_ms[1..] } else { &frame_ms[..] }),
            "samples": samples,
            "image_digest": image.digest(),
            "bricks": json!({ "count": bricks, "memory_budget": budget }),
            "per_rank": per_rank,
            "out": args.out.display().to_string(),
        });
        out!("{line}");
    }
    Ok(ExitCode::SUCCESS)
}

/// What one frame's chain left on a rank.
struct Chain {
    /// The finished state, on rank 0.
    state: Option<FrameState>,
    /// The passes this rank ran.
    reports: Vec<BrickReport>,
    sent_bytes: u64,
    messages: u64,
    passes_ms: f64,
}

/// One frame: this rank's runs of the visibility order, each from the
/// state the rank in front left, passed on to the rank behind; the last
/// state to rank 0.
fn chain(
    world: &mpi::topology::SimpleCommunicator,
    scene: &BrickedScene,
    gpu: &Gpu,
    volume: &dyn VolumeSource,
) -> Result<Chain> {
    let (rank, ranks) = (world.rank(), world.size() as usize);
    let order = scene.order();
    let bricks = order.len();
    let step_owner = |step: usize| owner(order[step], bricks, ranks);
    let mut done = Chain {
        state: None,
        reports: Vec::new(),
        sent_bytes: 0,
        messages: 0,
        passes_ms: 0.0,
    };
    let mut step = 0;
    while step < bricks {
        if step_owner(step) != rank {
            step += 1;
            continue;
        }
        let run = step..(step..bricks)
            .find(|&s| step_owner(s) != rank)
            .unwrap_or(bricks);
        let before = match run.start {
            0 => None,
            s => Some(receive_state(world, step_owner(s - 1))?),
        };
        let clock = Instant::now();
        let passes = scene.passes(gpu, volume, run.clone(), before.as_ref())?;
        done.passes_ms += clock.elapsed().as_secs_f64() * 1e3;
        done.reports.extend(passes.bricks);
        let next = match run.end {
            end if end == bricks => 0, // the finished state goes to rank 0
            end => step_owner(end),
        };
        if next != rank {
            let bytes = state_bytes(&passes.state);
            world.process_at_rank(next).send_with_tag(&bytes[..], STATE);
            done.sent_bytes += bytes.len() as u64;
            done.messages += 1;
        } else {
            done.state = Some(passes.state);
        }
        step = run.end;
    }
    if rank == 0 && done.state.is_none() {
        done.state = Some(receive_state(world, step_owner(bricks - 1))?);
    }
    Ok(done)
}

/// A frame state as the bytes of one message: the pixels, then the counts.
fn state_bytes(state: &FrameState) -> Vec<u8> {
    let mut bytes: Vec<u8> = bytemuck::cast_slice(&state.pixels).to_vec();
    bytes.extend_from_slice(bytemuck::cast_slice(&state.sample_counts));
    bytes
}

/// The frame state rank `from` sends.
fn receive_state(world: &mpi::topology::SimpleCommunicator, from: i32) -> Result<FrameState> {
    let (bytes, _) = world
        .process_at_rank(from)
        .receive_vec_with_tag::<u8>(STATE);
    if bytes.len() % 20 != 0 {
        bail!("rank {from} sent a frame state of {} bytes", bytes.len());
    }
    let pixels = bytes.len() / 20;
    let (colour, counts) = bytes.split_at(pixels * 16);
    Ok(FrameState {
        pixels: bytemuck::pod_collect_to_vec(colour),
        sample_counts: bytemuck::pod_collect_to_vec(counts),
    })
}
