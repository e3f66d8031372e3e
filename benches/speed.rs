//! The measurements quoted in the README (docs/speed.md), not checks: in release
//! (`cargo bench`'s profile), on an otherwise idle machine if there is one.
//!
//! `cargo bench --bench speed -- measure`: skipping, brick sizes, submissions,
//! workgroup shapes, row order and culling.
//! `cargo bench --bench speed -- polyfit_bar`: the bar for the correction's
//! cost, in more rounds.
//! `cargo bench --bench speed`: both, in that order.
//!
//! The scenes are the speed tests' (tests/integration/speed.rs), so the
//! figures are of the frames those tests check.

use std::time::Instant;

use voxcast::gpu::raycast::{PreparedScene, Submissions, Tuning};
use voxcast::gpu::Gpu;
use voxcast::{Correction, Sampling, Scene};

#[allow(dead_code, unused_imports)] // the tests' other scenes
#[path = "../tests/integration/common/scenes.rs"]
mod scenes;

use scenes::{engine, marschner_lobb_scene, total, without_skipping};

const MEASUREMENTS: [(&str, fn()); 2] = [("measure", measure), ("polyfit_bar", polyfit_bar)];

/// `--allow-cpu`: measure on a CPU device (lavapipe) too.
static ALLOW_CPU: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// The measured device: the automatic choice with validation off (it would
/// be timed too); a CPU device only with `--allow-cpu` (exit code 2 else).
fn bench_gpu() -> voxcast::gpu::Gpu {
    let options = voxcast::gpu::GpuOptions {
        validation: voxcast::gpu::Validation::Off,
        ..voxcast::gpu::GpuOptions::from_env()
    };
    let gpu = voxcast::gpu::Gpu::new(&options).unwrap_or_else(|e| {
        eprintln!("speed: no Vulkan device: {e}");
        std::process::exit(1)
    });
    let info = gpu.info();
    eprintln!(
        "speed: device {} ({} {})",
        info.name, info.driver_name, info.driver_info
    );
    if info.is_cpu() && !ALLOW_CPU.load(std::sync::atomic::Ordering::Relaxed) {
        eprintln!(
            "speed: {} is a CPU device: its timings say nothing about a GPU (add --allow-cpu)",
            info.name
        );
        std::process::exit(2);
    }
    gpu
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    // `cargo bench` passes --bench; `cargo test --benches` does not, and a
    // test run must not spend minutes measuring.
    if !args.iter().any(|a| a == "--bench") {
        eprintln!("speed: measures only under `cargo bench --bench speed`");
        return;
    }
    let allow_cpu = args.iter().any(|a| a == "--allow-cpu");
    ALLOW_CPU.store(allow_cpu, std::sync::atomic::Ordering::Relaxed);
    let names: Vec<&str> = args
        .iter()
        .map(String::as_str)
        .filter(|&a| a != "--bench" && a != "--allow-cpu")
        .collect();
    for name in &names {
        if !MEASUREMENTS.iter().any(|(known, _)| known == name) {
            let known: Vec<&str> = MEASUREMENTS.iter().map(|(n, _)| *n).collect();
            eprintln!(
                "speed: unknown measurement {name:?} (known: {})",
                known.join(", ")
            );
            std::process::exit(2);
        }
    }
    for (name, run) in MEASUREMENTS {
        if names.is_empty() || names.contains(&name) {
            run();
        }
    }
}

/// CPU time of this process (all threads, lavapipe's workers included) in
/// ms: on a shared machine less noisy than wall time for the GPU driver
/// that runs on the CPU.
fn process_cpu_ms() -> f64 {
    let mut ns = 0u64;
    if let Ok(tasks) = std::fs::read_dir("/proc/self/task") {
        for task in tasks.flatten() {
            if let Ok(text) = std::fs::read_to_string(task.path().join("schedstat")) {
                ns += text
                    .split_whitespace()
                    .next()
                    .and_then(|t| t.parse().ok())
                    .unwrap_or(0);
            }
        }
    }
    ns as f64 / 1e6
}

/// Interleaved timing of prepared variants of one scene: a warm-up frame
/// each, then `rounds` rounds of one frame each. Returns per variant the
/// median GPU ms, the median CPU ms and the medians of the per-round ratios
/// of GPU ms and of CPU ms to the first variant's. CPU time measures the
/// work; GPU (wall) time also counts lavapipe's threads waiting for each other.
fn interleaved(gpu: &Gpu, variants: &[PreparedScene], rounds: usize) -> Vec<[f64; 4]> {
    let mut gpu_ms = vec![Vec::new(); variants.len()];
    let mut cpu_ms = vec![Vec::new(); variants.len()];
    for round in 0..=rounds {
        for (i, prepared) in variants.iter().enumerate() {
            let start = process_cpu_ms();
            let frame = prepared.frame(gpu).unwrap();
            let cpu = process_cpu_ms() - start;
            if round > 0 {
                gpu_ms[i].push(frame.gpu_ms.unwrap_or(f64::NAN));
                cpu_ms[i].push(cpu);
            }
        }
    }
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let ratio = |times: &[Vec<f64>], i: usize| {
        let ratios: Vec<f64> = times[i].iter().zip(&times[0]).map(|(a, b)| a / b).collect();
        median(&ratios)
    };
    (0..variants.len())
        .map(|i| {
            [
                median(&gpu_ms[i]),
                median(&cpu_ms[i]),
                ratio(&gpu_ms, i),
                ratio(&cpu_ms, i),
            ]
        })
        .collect()
}

/// The scenes the README's measurements time, 512x512 (the device printed).
fn measured_scenes(gpu: &Gpu) -> [(&'static str, Scene); 2] {
    println!("device: {}", gpu.info().name);
    [
        ("engine", engine(512)),
        ("Marschner-Lobb 128^3", marschner_lobb_scene(128, 512)),
    ]
}

/// The README's measurements: skipping, brick sizes, submissions, workgroup
/// shapes, row order, culling.
fn measure() {
    let gpu = bench_gpu();
    let rounds = 5;
    let scenes = measured_scenes(&gpu);
    for (name, scene) in &scenes {
        println!("\n{name}, 512x512, x5 polyfit (GPU ms: timestamps, wall; CPU ms: process CPU time per frame; ratios: medians of per-round ratios to the first row)");
        let start = Instant::now();
        drop(PreparedScene::new(&gpu, scene).unwrap());
        println!(
            "prepare (upload, bricks, pipeline): {:.0} ms",
            start.elapsed().as_secs_f64() * 1e3
        );

        let mut table = scene.clone();
        table.sampling.correction = Correction::Table;
        let one_submission = Tuning {
            submissions: Submissions::Budget(u64::MAX),
            ..Tuning::default()
        };
        let configs: Vec<(String, Scene, Tuning)> = vec![
            (
                "polyfit, skipping (default)".into(),
                scene.clone(),
                Tuning::default(),
            ),
            (
                "polyfit, no skipping".into(),
                without_skipping(scene),
                Tuning::default(),
            ),
            (
                "polyfit, skipping, one submission".into(),
                scene.clone(),
                one_submission,
            ),
            ("table, skipping".into(), table.clone(), Tuning::default()),
            (
                "table, no skipping".into(),
                without_skipping(&table),
                Tuning::default(),
            ),
        ];
        report(&gpu, configs, rounds);

        let bricks = [4, 2, 8, 16].map(|b| {
            (
                format!("bricks of {b}"),
                scene.clone(),
                Tuning {
                    brick_size: b,
                    ..Tuning::default()
                },
            )
        });
        report(&gpu, bricks.to_vec(), rounds);

        let shapes = [
            [8, 8],
            [16, 16],
            [8, 4],
            [4, 8],
            [16, 4],
            [32, 1],
            [8, 16],
            [16, 8],
            [32, 4],
            [8, 32],
        ];
        let configs = shapes
            .map(|w| {
                (
                    format!("workgroup {}x{}", w[0], w[1]),
                    scene.clone(),
                    Tuning {
                        workgroup: w,
                        ..Tuning::default()
                    },
                )
            })
            .to_vec();
        report(&gpu, configs, rounds);

        let unpermuted = Tuning {
            permute_rows: Some(false),
            ..Tuning::default()
        };
        let configs = vec![
            (
                "rows permuted (default)".into(),
                scene.clone(),
                Tuning::default(),
            ),
            ("rows in order".into(), scene.clone(), unpermuted),
        ];
        report(&gpu, configs, rounds);

        let unculled = Tuning {
            cull: false,
            ..Tuning::default()
        };
        let culled = PreparedScene::new(&gpu, scene).unwrap().rect();
        println!(
            "rendered pixels: {:?}, {} of {}",
            culled,
            culled.pixels(),
            512 * 512
        );
        let configs = vec![
            ("culled (default)".into(), scene.clone(), Tuning::default()),
            ("every pixel".into(), scene.clone(), unculled),
        ];
        report(&gpu, configs, rounds);
    }
}

/// The bar for the correction's cost at x5 on both scenes, in more rounds
/// than `measure` (the machine is shared and the ratio is close to the bar):
/// polyfit at most 1.15x `table` with early termination, and at most 1.15x
/// `none` without it. Against `none` with termination the ratio would
/// measure how much sooner `none`'s uncorrected, too opaque image saturates,
/// not polyfit's cost; `table` corrects as accurately (docs/study.md), so its
/// rays stop where polyfit's do.
fn polyfit_bar() {
    let gpu = bench_gpu();
    let rounds = 11;
    let scenes = measured_scenes(&gpu);
    for (name, scene) in &scenes {
        println!("\n{name}, 512x512, x5 ({rounds} interleaved rounds; ratios: medians of per-round ratios to the first row)");
        let mut none = scene.clone();
        none.sampling.correction = Correction::None;
        let mut table = scene.clone();
        table.sampling.correction = Correction::Table;
        let endless = |s: &Scene| {
            let mut s = s.clone();
            s.sampling.termination = Sampling::NO_TERMINATION;
            s
        };
        let configs = vec![
            ("table".into(), table, Tuning::default()),
            ("polyfit".into(), scene.clone(), Tuning::default()),
        ];
        report(&gpu, configs, rounds);
        let configs = vec![
            (
                "none, no termination".into(),
                endless(&none),
                Tuning::default(),
            ),
            (
                "polyfit, no termination".into(),
                endless(scene),
                Tuning::default(),
            ),
        ];
        report(&gpu, configs, rounds);
    }
}

fn report(gpu: &Gpu, configs: Vec<(String, Scene, Tuning)>, rounds: usize) {
    let prepared: Vec<PreparedScene> = configs
        .iter()
        .map(|(_, scene, tuning)| PreparedScene::with_tuning(gpu, scene, *tuning).unwrap())
        .collect();
    let samples: Vec<u64> = prepared
        .iter()
        .map(|p| total(&p.frame(gpu).unwrap().sample_counts))
        .collect();
    let timings = interleaved(gpu, &prepared, rounds);
    println!("| variant | samples | GPU ms | CPU ms | GPU ratio | CPU ratio |\n|---|---|---|---|---|---|");
    for (((label, _, _), samples), [gpu_ms, cpu_ms, gpu_ratio, cpu_ratio]) in
        configs.iter().zip(samples).zip(timings)
    {
        println!(
            "| {label} | {samples} | {gpu_ms:.1} | {cpu_ms:.1} | {gpu_ratio:.2} | {cpu_ratio:.2} |"
        );
    }
}
