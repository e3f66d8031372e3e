//! `mpirun -np K voxcast render` (the `mpi` feature; OpenMPI from
//! scripts/setup.sh): the image of K ranks, every one on lavapipe, is the
//! one-process image bit for bit (the float images' digests) by the chain,
//! and within a quarter of the f32 image's own error by binary swap; a failing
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

/// Three ranks (not a power of two) in 7 uneven bands, from below: the
/// chain gives the one-process image bit for bit.
#[test]
fn three_ranks_in_seven_bands_give_the_one_process_image() {
    let png = scratch("bands.png");
    let single = scratch("bands-one.png");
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
    assert_eq!(three["compositing"], "front-to-back chain", "{three}");
    assert_eq!(three["bands"], 7, "{three}");
    assert_eq!(three["image_digest"], one["image_digest"], "{three}");
    assert_eq!(three["samples"], one["samples"]);
}

/// `args`, then `more`, then `--out-float path`.
fn with_float<'a>(args: &[&'a str], more: &[&'a str], path: &'a std::path::Path) -> Vec<&'a str> {
    [args, more, &["--out-float", path.to_str().unwrap()]].concat()
}

/// Without early termination, on an image too short for the chain's bands,
/// four ranks composite by binary swap. The over operator groups a ray's
/// sums otherwise than the ray, so the image is not one process's bit for
/// bit; the bound is the renderer's own rounding: the f32 image's
/// difference from the f64 CPU reference's, of which binary swap's may be a
/// quarter at most (measured on lavapipe: 31 and 5.6 times smaller in these
/// cases; the factor leaves room for other devices' rounding).
#[test]
fn binary_swap_differs_from_one_process_by_a_quarter_of_its_f32_error() {
    let cases: [&[&str]; 2] = [
        &[],
        &[
            "--projection",
            "orthographic",
            "--lighting",
            "--oversample",
            "16",
        ],
    ];
    for (i, extra) in cases.iter().enumerate() {
        let float = |name: &str| scratch(&format!("swap-{i}-{name}.npy"));
        let png = scratch(&format!("swap-{i}.png"));
        let mut args = vec!["render", "--volume", engine(), "--size", "96x96"];
        args.extend_from_slice(&["--termination", "2", "--json"]);
        args.extend_from_slice(&["--out", png.to_str().unwrap()]);
        args.extend_from_slice(extra);
        let (one, f64_cpu, four) = (float("one"), float("f64"), float("four"));
        json(&voxcast(&with_float(&args, &[], &one)));
        json(&voxcast(&with_float(
            &args,
            &["--backend", "cpu-f64"],
            &f64_cpu,
        )));
        let swap = json(&mpirun(&[(4, &[])], &with_float(&args, &[], &four)));
        assert_eq!(swap["compositing"], "binary swap", "{swap}");
        let load = |path: &std::path::Path| voxcast::image::Image::load_npy(path).unwrap();
        let (one, f64_cpu, four) = (load(&one), load(&f64_cpu), load(&four));
        let swap_error = voxcast::metrics::difference(&four, &one).unwrap().max();
        let f32_error = voxcast::metrics::difference(&one, &f64_cpu).unwrap().max();
        println!("{extra:?}: binary swap {swap_error:.3e} from one process, whose f32 image is {f32_error:.3e} from f64");
        assert!(
            swap_error * 4.0 <= f32_error,
            "{swap_error} against {f32_error}"
        );
    }
}

/// A rank without a driver, more ranks than a small volume has regions,
/// binary swap asked with early termination or for 3 ranks: every rank ends, non-zero, with the failing rank's message; no PNG.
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
    let swap = ["--volume", engine(), "--compositing", "binary-swap"];
    let cases: [(Ranks, Vec<&str>, &str); 4] = [
        (
            vec![(1, &[]), (1, no_driver)],
            vec!["--volume", engine()],
            "found no driver",
        ),
        (vec![(2, &[])], tiny_args.to_vec(), "run fewer"),
        (vec![(2, &[])], swap.to_vec(), "--termination 2"),
        (
            vec![(3, &[])],
            [&swap[..], &["--termination", "2"]].concat(),
            "power of two",
        ),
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
