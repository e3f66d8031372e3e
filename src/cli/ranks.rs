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

/// The message tags: a band's state passed along the chain, a band's
/// finished state for rank 0, a rank's figures.
const STATE: i32 = 1;
const FINAL: i32 = 2;
const FIGURES: i32 = 3;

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
    match render_rank(args, source, budget, &world) {
        Ok(code) => Ok(code),
        Err(error) => fail(&world, &error),
    }
}

/// Prints this rank's error with its rank and ends every rank of the job.
fn fail(world: &mpi::topology::SimpleCommunicator, error: &anyhow::Error) -> ! {
    eprintln!(
        "voxcast: error (rank {} of {}): {error:#}",
        world.rank(),
        world.size()
    );
    world.abort(1)
}

/// Bands of rows a frame's state passes in: `asked`, else 4 a rank (the
/// pipeline's fill and drain then take a quarter of a rank's time) where
/// every rank keeps its bricks on its device, else 1 (a band each would
/// stream every brick once a band). The ranks agree on it.
fn band_count(
    asked: Option<u32>,
    scene: &BrickedScene,
    ranks: usize,
    world: &mpi::topology::SimpleCommunicator,
) -> Result<u32> {
    if let Some(count) = asked {
        return Ok(count);
    }
    let order = scene.order();
    let rank = world.rank();
    let mine = order
        .iter()
        .copied()
        .filter(|&brick| owner(brick, order.len(), ranks) == rank);
    let keeps = u32::from(scene.keeps(mine));
    let mut all_keep = 0u32;
    world.all_reduce_into(
        &keeps,
        &mut all_keep,
        mpi::collective::SystemOperation::min(),
    );
    Ok(match (ranks, all_keep) {
        (1, _) | (_, 0) => 1,
        _ => 4 * ranks as u32,
    })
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
    let height = settings.camera.height;
    let bands = bands(height, band_count(args.bands, &scene, ranks, world)?);
    let mut frame_ms = Vec::with_capacity(args.frames as usize);
    let mut last = None;
    for _ in 0..args.frames {
        // Each frame starts together: its time is one frame's latency.
        world.barrier();
        let started = Instant::now();
        last = Some(chain(world, &scene, &gpu, volume, &bands)?);
        frame_ms.push(started.elapsed().as_secs_f64() * 1e3);
    }
    let Chain {
        state,
        runs,
        reports,
        sent_bytes,
        messages,
        passes_ms,
    } = last.context("at least one frame")?;
    check_validation(&gpu)?;
    let figures = json!({
        "rank": rank,
        "device": gpu.info().name,
        "bricks": reports.iter().map(|r| r.index).collect::<std::collections::BTreeSet<_>>().len(),
        "runs": runs,
        "passes": reports.len(),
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
            "bands": bands.len(),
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
    /// The runs of the visibility order this rank owns.
    runs: usize,
    /// The passes this rank ran (of every band).
    reports: Vec<BrickReport>,
    sent_bytes: u64,
    messages: u64,
    passes_ms: f64,
}

/// A run of the visibility order's steps that one rank owns.
struct Run {
    steps: std::ops::Range<usize>,
    owner: i32,
}

/// The visibility order of `scene` cut into runs of one owner each.
fn runs(scene: &BrickedScene, ranks: usize) -> Vec<Run> {
    let order = scene.order();
    let step_owner = |step: usize| owner(order[step], order.len(), ranks);
    let mut runs: Vec<Run> = Vec::new();
    for step in 0..order.len() {
        match runs.last_mut() {
            Some(run) if run.owner == step_owner(step) => run.steps.end = step + 1,
            _ => runs.push(Run {
                steps: step..step + 1,
                owner: step_owner(step),
            }),
        }
    }
    runs
}

/// The image's rows cut into `count` bands as equal as they divide.
fn bands(height: u32, count: u32) -> Vec<[u32; 2]> {
    let count = count.clamp(1, height.max(1)) as u64;
    let cut = |i: u64| (i * height as u64 / count) as u32;
    (0..count).map(|i| [cut(i), cut(i + 1)]).collect()
}

/// One frame: for each band of rows in turn, this rank's runs of the
/// visibility order, each from the band's state the rank in front left,
/// passed on to the rank behind; each band's last state to rank 0. While a
/// rank renders band b, the rank in front renders band b + 1: the ranks
/// work at once, a pipeline over the bands.
///
/// Every rank takes its (band, run) tasks in the same order, band first, so
/// a task waits only on an earlier one, and sends are immediate (none waits
/// for its receiver): the chain cannot deadlock.
fn chain(
    world: &mpi::topology::SimpleCommunicator,
    scene: &BrickedScene,
    gpu: &Gpu,
    volume: &dyn VolumeSource,
    bands: &[[u32; 2]],
) -> Result<Chain> {
    let rank = world.rank();
    let runs = runs(scene, world.size() as usize);
    let mine: Vec<usize> = (0..runs.len()).filter(|&j| runs[j].owner == rank).collect();
    // What this rank sends, kept until every send has completed.
    let outgoing: Vec<std::cell::OnceCell<Vec<u8>>> = (0..bands.len() * mine.len())
        .map(|_| Default::default())
        .collect();
    let mut done = Chain {
        state: None,
        runs: mine.len(),
        reports: Vec::new(),
        sent_bytes: 0,
        messages: 0,
        passes_ms: 0.0,
    };
    let mut finals = Vec::with_capacity(bands.len());
    mpi::request::scope(|scope| {
        let mut sends = Vec::with_capacity(outgoing.len());
        let mut tasks = || -> Result<()> {
            for (b, &rows) in bands.iter().enumerate() {
                for (k, &j) in mine.iter().enumerate() {
                    let before = match j {
                        0 => None,
                        _ => Some(receive_state(world, runs[j - 1].owner, STATE)?),
                    };
                    let clock = Instant::now();
                    let steps = runs[j].steps.clone();
                    let passes = scene.passes(gpu, volume, steps, rows, before.as_ref())?;
                    done.passes_ms += clock.elapsed().as_secs_f64() * 1e3;
                    done.reports.extend(passes.bricks);
                    let (next, tag) = match runs.get(j + 1) {
                        Some(run) => (run.owner, STATE),
                        None => (0, FINAL), // the band's finished state goes to rank 0
                    };
                    if next == rank {
                        finals.push(passes.state); // rank 0 owns the last run
                        continue;
                    }
                    let bytes =
                        outgoing[b * mine.len() + k].get_or_init(|| state_bytes(&passes.state));
                    let to = world.process_at_rank(next);
                    sends.push(to.immediate_send_with_tag(scope, &bytes[..], tag));
                    done.sent_bytes += bytes.len() as u64;
                    done.messages += 1;
                }
            }
            Ok(())
        };
        if let Err(error) = tasks() {
            fail(world, &error); // the sends in flight end with the job
        }
        for send in sends {
            send.wait_without_status();
        }
    });
    if rank == 0 {
        let last_owner = runs.last().map_or(0, |run| run.owner);
        if last_owner != 0 {
            for _ in bands {
                finals.push(receive_state(world, last_owner, FINAL)?);
            }
        }
        let mut state = FrameState {
            pixels: Vec::new(),
            sample_counts: Vec::new(),
        };
        for band in finals {
            state.pixels.extend(band.pixels);
            state.sample_counts.extend(band.sample_counts);
        }
        done.state = Some(state);
    }
    Ok(done)
}

/// A frame state as the bytes of one message: the pixels, then the counts.
fn state_bytes(state: &FrameState) -> Vec<u8> {
    let mut bytes: Vec<u8> = bytemuck::cast_slice(&state.pixels).to_vec();
    bytes.extend_from_slice(bytemuck::cast_slice(&state.sample_counts));
    bytes
}

/// The frame state (of a band of rows) rank `from` sends with `tag`.
fn receive_state(
    world: &mpi::topology::SimpleCommunicator,
    from: i32,
    tag: i32,
) -> Result<FrameState> {
    let (bytes, _) = world.process_at_rank(from).receive_vec_with_tag::<u8>(tag);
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
