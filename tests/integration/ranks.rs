//! `mpirun -np K voxcast render` (the `mpi` feature; OpenMPI from
//! scripts/setup.sh): the image of K ranks, every one on lavapipe, is the
//! one-process image bit for bit (the float images' digests), and a failing
//! rank or too many ranks end the job with the message, never a hang.

use std::process::{Command, Output};
use std::time::{Duration, Instant};

use crate::common::files;

/// The longest a job may take before the test calls it a hang.
const NO_HANG: Duration = Duration::from_secs(120);

fn scratch(name: &str) -> std::path::PathBuf {
    files::scratch_dir("ranks").join(name)
}

fn engine() -> &'static str {
    concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/engine.nrrd")
}

/// Environment variables of some ranks.
type Env<'a> = &'a [(&'a str, &'a str)];

/// Groups of ranks: how many, and their environment.
type Ranks<'a> = Vec<(u32, Env<'a>)>;

/// Runs `mpirun` with `ranks` processes of the binary (as root in CI, more
/// ranks than cores here), each with `env`, under the NO_HANG limit.
fn mpirun(ranks: &[(u32, Env)], args: &[&str]) -> Output {
    let mut command = Command::new("timeout");
    command.arg(NO_HANG.as_secs().to_string()).args([
        "mpirun",
        "--allow-run-as-root",
        "--oversubscribe",
    ]);
    for (i, (count, env)) in ranks.iter().enumerate() {
        if i > 0 {
            command.arg(":");
        }
        command.args(["-np", &count.to_string()]);
        for (name, value) in env.iter() {
            command.args(["-x", &format!("{name}={value}")]);
        }
        command.arg(env!("CARGO_BIN_EXE_voxcast")).args(args);
    }
    command
        .env("VOXCAST_CACHE_DIR", files::scratch_dir("ranks-cache"))
        .output()
        .expect("mpirun runs (scripts/setup.sh installs OpenMPI)")
}

fn voxcast(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_voxcast"))
        .args(args)
        .env("VOXCAST_CACHE_DIR", files::scratch_dir("ranks-cache"))
        .output()
        .unwrap()
}

fn json(out: &Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {text}"))
}

/// Four ranks give the one-process image bit for bit: the engine in
/// perspective, orthographic and lit (bricks kept on the devices: the state
/// passes in 16 bands), and under a budget of 8 bricks (streamed: 1 band).
#[test]
fn four_ranks_give_the_one_process_image() {
    let cases: [(&[&str], u64); 3] = [
        (&[], 16),
        (
            &[
                "--projection",
                "orthographic",
                "--lighting",
                "--correction",
                "table",
            ],
            16,
        ),
        (&["--memory-budget", "3MiB", "--oversample", "16"], 1),
    ];
    for (i, (extra, bands)) in cases.iter().enumerate() {
        let png = scratch(&format!("ranks-{i}.png"));
        let mut args = vec!["render", "--volume", engine(), "--size", "64x64", "--json"];
        args.extend_from_slice(extra);
        let single = scratch(&format!("one-{i}.png"));
        let one = json(&voxcast(
            &[&args[..], &["--out", single.to_str().unwrap()]].concat(),
        ));
        let started = Instant::now();
        let four = json(&mpirun(
            &[(4, &[])],
            &[&args[..], &["--out", png.to_str().unwrap()]].concat(),
        ));
        assert_eq!(four["ranks"], 4, "{four}");
        assert_eq!(four["bands"], *bands, "{four}");
        assert_eq!(
            four["image_digest"], one["image_digest"],
            "{extra:?}: {four}"
        );
        assert_eq!(four["samples"], one["samples"]);
        let per_rank = four["per_rank"].as_array().unwrap();
        assert_eq!(per_rank.len(), 4);
        assert!(
            per_rank.iter().all(|r| r["bricks"].as_u64().unwrap() >= 1),
            "{four}"
        );
        assert!(png.exists());
        println!(
            "{extra:?}: 4 ranks in {:.1} s",
            started.elapsed().as_secs_f64()
        );
    }
}

/// Three ranks in 7 bands, from a view where ranks own several runs of the
/// visibility order (the state leaves a rank and comes back): the
/// one-process image bit for bit.
#[test]
fn ranks_owning_several_runs_give_the_one_process_image() {
    let png = scratch("runs.png");
    let single = scratch("runs-one.png");
    let args = [
        "render",
        "--volume",
        engine(),
        "--size",
        "64x64",
        "--memory-budget",
        "3MiB",
        "--projection",
        "orthographic",
        "--azimuth",
        "120",
        "--elevation",
        "-45",
        "--json",
    ];
    let one = json(&voxcast(
        &[&args[..], &["--out", single.to_str().unwrap()]].concat(),
    ));
    let three = json(&mpirun(
        &[(3, &[])],
        &[&args[..], &["--bands", "7", "--out", png.to_str().unwrap()]].concat(),
    ));
    assert_eq!(three["bands"], 7, "{three}");
    assert_eq!(three["image_digest"], one["image_digest"], "{three}");
    assert_eq!(three["samples"], one["samples"]);
    let runs: Vec<u64> = three["per_rank"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["runs"].as_u64().unwrap())
        .collect();
    assert!(
        runs.iter().any(|&r| r >= 2),
        "no rank owns two runs: {runs:?}"
    );
}

/// A rank without a driver, and more ranks than a small volume has bricks:
/// every rank ends, non-zero, with the failing rank's message; no PNG.
#[test]
fn a_failing_rank_ends_the_job_with_its_message() {
    let tiny = scratch("tiny.raw");
    std::fs::write(&tiny, vec![9u8; 12 * 12 * 12]).unwrap();
    let no_driver: Env = &[
        ("VK_DRIVER_FILES", "/nonexistent/icd.json"),
        ("VK_ICD_FILENAMES", "/nonexistent/icd.json"),
    ];
    let tiny_args = [
        "--volume",
        tiny.to_str().unwrap(),
        "--dims",
        "12x12x12",
        "--type",
        "uint8",
    ];
    let cases: [(Ranks, Vec<&str>, &str); 2] = [
        (
            vec![(1, &[]), (1, no_driver)],
            vec!["--volume", engine()],
            "found no driver",
        ),
        (vec![(2, &[])], tiny_args.to_vec(), "run fewer"),
    ];
    for (i, (ranks, flags, words)) in cases.iter().enumerate() {
        let png = scratch(&format!("failed-{i}.png"));
        let _ = std::fs::remove_file(&png);
        let mut args = vec!["render", "--size", "32x32", "--out", png.to_str().unwrap()];
        args.extend_from_slice(flags);
        let started = Instant::now();
        let out = mpirun(ranks, &args);
        let message = String::from_utf8_lossy(&out.stderr);
        assert!(started.elapsed() < NO_HANG, "the job hung: {message}");
        assert!(!out.status.success(), "{message}");
        assert_ne!(out.status.code(), Some(124), "the job hung: {message}");
        assert!(
            message.contains(words) && message.contains("(rank "),
            "{message}"
        );
        assert!(!message.contains("panicked"), "{message}");
        assert!(!png.exists());
    }
}
