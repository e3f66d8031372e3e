//! `mpirun -np K voxcast render ...` (the `mpi` feature): the volume's
//! bricks split among K processes, each reading and rendering only its own
//! on its own device, and the image equal to one process's.
//!
//! Every rank makes the same partition, its cells first cut into K regions
//! (`Partition::in_regions`), and owns one: its bricks are one run of the
//! visibility order, one layer of the image. The ranks composite the layers
//! in one of two ways (`--compositing`; `auto` picks):
//!
//! - **Binary swap**, where the scene has no early termination, K is a
//!   power of two and the image too short for the chain's bands (below).
//!   Every rank renders its layer from an empty ray, all at
//!   once; log2 K rounds of trading half the rows they share with a partner
//!   composite them (`voxcast::composite`), and rank 0 gathers the rows
//!   each ended with. A rank sends (1 - 1/K) of an image, and 1/K more to
//!   rank 0, in log2 K + 1 messages. The over operator groups a ray's
//!   samples otherwise than the ray does, so the image differs from one
//!   process's by rounding: by a quarter or less of that image's own f32
//!   error against the f64 reference (tests/integration/ranks.rs; figures
//!   in docs/bricks.md).
//! - **A front-to-back chain** otherwise. A back rank's layer rendered from
//!   an empty ray cannot stop where one process stops the ray, at the
//!   early-termination opacity (up to 1 - termination, 0.01 at the
//!   default, in a pixel). So the frame's state (premultiplied colour,
//!   opacity and samples) passes along the region order: a rank continues
//!   the rays from what the rank in front left and passes them on, the last
//!   to rank 0. The image is one process's bit for bit. The state passes in
//!   bands of rows (`--bands`), so that while a rank renders band b the
//!   rank in front renders band b + 1: a pipeline, whose fill and drain
//!   cost (K - 1) bands. A rank sends one image, in a message a band. With
//!   4 bands a rank the pipeline costs a quarter of a rank's time; where
//!   those bands would be thinner than 16 rows (an image under 64 K rows),
//!   `auto` takes binary swap if it can.
//!
//! Why not radix-k: it generalises binary swap to rounds of k partners (any
//! K; fewer rounds of more messages). Binary swap takes 8 rounds at K = 256,
//! and the chain takes every K that is not a power of two.
//!
//! A rank that fails (no device, an unreadable file, a brick too large)
//! prints its error with its rank and aborts the job: every rank ends,
//! non-zero, and none waits for a message that will not come.

use std::cell::OnceCell;
use std::io::Write;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use mpi::collective::SystemOperation;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use serde_json::json;

use super::bricked;
use super::{check_validation, median, peak_host_bytes, Backend, Compositing, RenderArgs};
use voxcast::composite::{binary_swap_rounds, binary_swap_rows, over, rows_of};
use voxcast::gpu::bricked::{BrickReport, BrickedScene, FrameState, Passes};
use voxcast::gpu::Gpu;
use voxcast::volume::VolumeSource;

/// The message tags: a band's state passed along the chain, a finished
/// band or share of rows for rank 0, half the rows of a swap, a rank's
/// figures.
const STATE: i32 = 1;
const FINAL: i32 = 2;
const SWAP: i32 = 3;
const FIGURES: i32 = 4;

impl Compositing {
    fn name(self) -> &'static str {
        match self {
            Compositing::Auto => "auto",
            Compositing::Chain => "front-to-back chain",
            Compositing::BinarySwap => "binary swap",
        }
    }

    /// What `self` is for a frame of `height` rows whose rays stop at
    /// opacity `termination`, on `ranks` ranks: `auto` keeps the chain (one
    /// process's image bit for bit) unless its 4 bands a rank would be
    /// thinner than MIN_BAND_ROWS and binary swap can give the image (no
    /// early termination, a power of two ranks). An error where binary swap
    /// was asked and cannot.
    fn resolve(self, height: u32, termination: f32, ranks: usize) -> Result<Compositing> {
        let terminates = termination <= 1.0;
        let swappable = !terminates && ranks.is_power_of_two() && ranks > 1;
        let thin_bands = height / (4 * ranks as u32) < MIN_BAND_ROWS;
        match self {
            Compositing::Auto if swappable && thin_bands => Ok(Compositing::BinarySwap),
            Compositing::Auto => Ok(Compositing::Chain),
            Compositing::BinarySwap if terminates => bail!(
                "binary swap composites layers rendered from empty rays, which cannot stop where one process stops them at the early-termination opacity {termination}: give --termination 2 (none), or --compositing chain"
            ),
            Compositing::BinarySwap if !ranks.is_power_of_two() => {
                bail!("binary swap takes a power of two ranks, not {ranks}: --compositing chain takes any")
            }
            chosen => Ok(chosen),
        }
    }
}

/// The thinnest band `auto` lets the chain pass: thinner passes leave a
/// GPU's workgroups idle, and each band costs a message a rank.
const MIN_BAND_ROWS: u32 = 16;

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
fn fail(world: &SimpleCommunicator, error: &anyhow::Error) -> ! {
    eprintln!(
        "voxcast: error (rank {} of {}): {error:#}",
        world.rank(),
        world.size()
    );
    world.abort(1)
}

/// This rank's place in a frame: the regions (ranks) front to back, and
/// the steps of the visibility order its own region's bricks take.
struct Layers {
    order: Vec<usize>,
    steps: std::ops::Range<usize>,
}

impl Layers {
    fn of(scene: &BrickedScene, rank: usize) -> Result<Layers> {
        let partition = scene.partition();
        let bricks = scene.order();
        let mine = |step: &usize| partition.region_of(bricks[*step]) == rank;
        let first = (0..bricks.len())
            .find(mine)
            .context("a region without bricks")?;
        let count = (0..bricks.len()).filter(mine).count();
        Ok(Layers {
            order: partition.region_order(bricks),
            steps: first..first + count,
        })
    }

    /// Where `rank`'s layer lies in the order, from the front.
    fn place(&self, rank: usize) -> usize {
        self.order
            .iter()
            .position(|&r| r == rank)
            .expect("every rank has a region")
    }
}

/// Bands of rows the chain passes the state in: `asked`, else 4 a rank (the
/// pipeline's fill and drain then take a quarter of a rank's time) where
/// every rank keeps its bricks on its device, else 1 (a band each would
/// stream every brick once a band). The ranks agree on it.
fn band_count(
    asked: Option<u32>,
    scene: &BrickedScene,
    layers: &Layers,
    world: &SimpleCommunicator,
) -> Result<u32> {
    if let Some(count) = asked {
        return Ok(count);
    }
    let bricks = scene.order()[layers.steps.clone()].iter().copied();
    let keeps = u32::from(scene.keeps(bricks));
    let mut all_keep = 0u32;
    world.all_reduce_into(&keeps, &mut all_keep, SystemOperation::min());
    let ranks = world.size() as u32;
    Ok(match (ranks, all_keep) {
        (1, _) | (_, 0) => 1,
        _ => 4 * ranks,
    })
}

/// The image's rows cut into `count` bands as equal as they divide.
fn bands(height: u32, count: u32) -> Vec<[u32; 2]> {
    let count = count.clamp(1, height.max(1)) as u64;
    let cut = |i: u64| (i * height as u64 / count) as u32;
    (0..count).map(|i| [cut(i), cut(i + 1)]).collect()
}

fn render_rank(
    args: &RenderArgs,
    source: bricked::Source,
    budget: Option<u64>,
    world: &SimpleCommunicator,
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
    let compositing =
        args.compositing
            .resolve(settings.camera.height, settings.sampling.termination, ranks)?;
    let scene = BrickedScene::in_regions(&gpu, &settings, volume, budget, ranks)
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
    let layers = Layers::of(&scene, rank as usize)?;
    let size = [settings.camera.width, settings.camera.height];
    let bands = match compositing {
        Compositing::BinarySwap => {
            if args.bands.is_some() {
                bail!("--bands is for --compositing chain");
            }
            Vec::new()
        }
        _ => bands(size[1], band_count(args.bands, &scene, &layers, world)?),
    };
    let mut frame_ms = Vec::with_capacity(args.frames as usize);
    let mut last = None;
    for _ in 0..args.frames {
        // Each frame starts together: its time is one frame's latency.
        world.barrier();
        let started = Instant::now();
        let inputs = (&scene, &gpu, volume, &layers);
        last = Some(match compositing {
            Compositing::BinarySwap => binary_swap(world, inputs, size)?,
            _ => chain(world, inputs, &bands)?,
        });
        frame_ms.push(started.elapsed().as_secs_f64() * 1e3);
    }
    let RankFrame {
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
        "bricks": reports.iter().map(|r| r.index).collect::<std::collections::BTreeSet<_>>().len(),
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
            "compositing": compositing.name(),
            "bands": bands.len(),
            "settings": voxcast::report::settings_of(&settings, volume.grid()),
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

/// What one frame left on a rank.
struct RankFrame {
    /// The finished state, on rank 0.
    state: Option<FrameState>,
    /// The passes this rank ran (of every band).
    reports: Vec<BrickReport>,
    sent_bytes: u64,
    messages: u64,
    passes_ms: f64,
}

impl RankFrame {
    fn new() -> Self {
        RankFrame {
            state: None,
            reports: Vec::new(),
            sent_bytes: 0,
            messages: 0,
            passes_ms: 0.0,
        }
    }

    /// Runs `passes`, timed and reported.
    fn run(&mut self, passes: impl FnOnce() -> voxcast::Result<Passes>) -> Result<FrameState> {
        let clock = Instant::now();
        let passes = passes()?;
        self.passes_ms += clock.elapsed().as_secs_f64() * 1e3;
        self.reports.extend(passes.bricks);
        Ok(passes.state)
    }

    /// Counts a message of `bytes` sent.
    fn sent(&mut self, bytes: &[u8]) {
        self.sent_bytes += bytes.len() as u64;
        self.messages += 1;
    }
}

/// What a rank renders a frame from: the scene, its device, the volume and
/// its layer.
type Inputs<'a> = (&'a BrickedScene, &'a Gpu, &'a dyn VolumeSource, &'a Layers);

/// One frame by the chain: for each band of rows in turn, this rank's run
/// of the visibility order, from the band's state the rank in front left,
/// passed on to the rank behind; each band's last state to rank 0.
///
/// Sends are immediate (none waits for its receiver) and every rank takes
/// the bands in the same order, so a band waits only on an earlier task:
/// the chain cannot deadlock.
fn chain(
    world: &SimpleCommunicator,
    (scene, gpu, volume, layers): Inputs,
    bands: &[[u32; 2]],
) -> Result<RankFrame> {
    let rank = world.rank() as usize;
    let place = layers.place(rank);
    let from = place.checked_sub(1).map(|p| layers.order[p] as i32);
    let (to, tag) = match layers.order.get(place + 1) {
        Some(&next) => (next as i32, STATE),
        None => (0, FINAL), // the band's finished state goes to rank 0
    };
    // What this rank sends, kept until every send has completed.
    let outgoing: Vec<OnceCell<Vec<u8>>> = bands.iter().map(|_| OnceCell::new()).collect();
    let mut done = RankFrame::new();
    let mut finals = Vec::with_capacity(bands.len());
    mpi::request::scope(|scope| {
        let mut sends = Vec::with_capacity(bands.len());
        let mut tasks = || -> Result<()> {
            for (b, &rows) in bands.iter().enumerate() {
                let before = match from {
                    Some(from) => Some(receive_state(world, from, STATE)?),
                    None => None,
                };
                let steps = layers.steps.clone();
                let state = done.run(|| scene.passes(gpu, volume, steps, rows, before.as_ref()))?;
                if to == world.rank() {
                    finals.push(state); // rank 0 holds the last layer
                    continue;
                }
                let bytes = outgoing[b].get_or_init(|| state_bytes(&state));
                let process = world.process_at_rank(to);
                sends.push(process.immediate_send_with_tag(scope, &bytes[..], tag));
                done.sent(bytes);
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
        let last = *layers.order.last().context("no layers")? as i32;
        if last != 0 {
            for _ in bands {
                finals.push(receive_state(world, last, FINAL)?);
            }
        }
        done.state = Some(concatenate(finals));
    }
    Ok(done)
}

/// One frame by binary swap: this rank's layer of every row from an empty
/// ray, the rounds of `binary_swap_rounds` (each trades half the rows held
/// with the partner and composites the half kept, the layer in front over
/// the one behind), and the rows each rank ended with gathered on rank 0.
fn binary_swap(
    world: &SimpleCommunicator,
    (scene, gpu, volume, layers): Inputs,
    [width, height]: [u32; 2],
) -> Result<RankFrame> {
    let (rank, ranks) = (world.rank() as usize, world.size() as usize);
    let mut done = RankFrame::new();
    let steps = layers.steps.clone();
    let all = [0, height];
    let mut state = done.run(|| scene.passes(gpu, volume, steps, all, None))?;
    let mut held = all;
    for round in binary_swap_rounds(rank, ranks, height)? {
        let partner = world.process_at_rank(round.partner as i32);
        let given = state_bytes(&rows_of(&state, width, held, round.give));
        let theirs = mpi::request::scope(|scope| {
            let send = partner.immediate_send_with_tag(scope, &given[..], SWAP);
            let theirs = receive_state(world, round.partner as i32, SWAP);
            send.wait_without_status();
            theirs
        })?;
        done.sent(&given);
        let mine = rows_of(&state, width, held, round.keep);
        state = match layers.place(rank) < layers.place(round.partner) {
            true => over(&mine, &theirs)?,
            false => over(&theirs, &mine)?,
        };
        held = round.keep;
    }
    if rank != 0 {
        let bytes = state_bytes(&state);
        world.process_at_rank(0).send_with_tag(&bytes[..], FINAL);
        done.sent(&bytes);
        return Ok(done);
    }
    // Rank 0 ends with the first rows; the others' follow in rank order of
    // their rows.
    let mut shares = vec![(held, state)];
    for r in 1..ranks {
        let rows = binary_swap_rows(r, ranks, height)?;
        shares.push((rows, receive_state(world, r as i32, FINAL)?));
    }
    shares.sort_by_key(|(rows, _)| rows[0]);
    done.state = Some(concatenate(shares.into_iter().map(|(_, s)| s).collect()));
    Ok(done)
}

/// Bands of rows, top to bottom, as one state.
fn concatenate(bands: Vec<FrameState>) -> FrameState {
    let mut state = FrameState {
        pixels: Vec::new(),
        sample_counts: Vec::new(),
    };
    for band in bands {
        state.pixels.extend(band.pixels);
        state.sample_counts.extend(band.sample_counts);
    }
    state
}

/// A frame state as the bytes of one message: the pixels, then the counts.
fn state_bytes(state: &FrameState) -> Vec<u8> {
    let mut bytes: Vec<u8> = bytemuck::cast_slice(&state.pixels).to_vec();
    bytes.extend_from_slice(bytemuck::cast_slice(&state.sample_counts));
    bytes
}

/// The frame state (of a band of rows) rank `from` sends with `tag`.
fn receive_state(world: &SimpleCommunicator, from: i32, tag: i32) -> Result<FrameState> {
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
