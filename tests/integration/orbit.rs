//! `render --orbit K`: a turntable from one prepared scene, as numbered PNGs
//! or one animated GIF, each frame the image a separate render of that
//! camera gives; bad outputs and flags refused before anything is written.

use std::path::PathBuf;
use std::process::{Command, Output};

use image::AnimationDecoder;

use crate::common::files;

fn voxcast(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_voxcast"))
        .args(args)
        .output()
        .expect("the voxcast binary runs")
}

fn scratch(name: &str) -> PathBuf {
    files::scratch_dir("orbit").join(name)
}

fn engine() -> &'static str {
    concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/engine.nrrd")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Four frames into a folder: frame i is the render at the scene's azimuth
/// (30 degrees) plus 90 i, within one 8-bit step in at most 1% of the
/// pixels (the turned eye is a rotation of the first, the orbit's is
/// computed from its angles: they differ in their last bits). The JSON
/// reports the frame rate.
#[test]
fn a_turntable_renders_what_separate_renders_of_its_cameras_do() {
    let dir = scratch("frames");
    let _ = std::fs::remove_dir_all(&dir);
    let out = format!("{}/", dir.display());
    let base = ["render", "--volume", engine(), "--size", "96x96"];
    let run = voxcast(&[&base[..], &["--orbit", "4", "--json", "--out", &out]].concat());
    assert!(run.status.success(), "{}", stderr(&run));
    let json: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(json["orbit"], 4, "{json}");
    assert!(json["frames_per_second"].as_f64().unwrap() > 0.0, "{json}");
    for i in 0..4 {
        let single = scratch(&format!("single-{i}.png"));
        let azimuth = (30 + 90 * i).to_string();
        let alone = voxcast(
            &[
                &base[..],
                &["--azimuth", &azimuth, "--out", single.to_str().unwrap()],
            ]
            .concat(),
        );
        assert!(alone.status.success(), "{}", stderr(&alone));
        let frame = image::open(dir.join(format!("frame-{i:04}.png")))
            .unwrap()
            .to_rgb8();
        let single = image::open(&single).unwrap().to_rgb8();
        let diffs: Vec<u8> = frame
            .as_raw()
            .iter()
            .zip(single.as_raw())
            .map(|(a, b)| a.abs_diff(*b))
            .collect();
        let differing = diffs.iter().filter(|&&d| d > 0).count();
        assert!(diffs.iter().all(|&d| d <= 1), "frame {i}");
        assert!(
            differing * 100 <= diffs.len(),
            "frame {i}: {differing} values differ"
        );
    }
    assert!(!dir.join("frame-0004.png").exists());
}

/// `--out FILE.gif` writes one looping animation of K frames; the CPU
/// backend renders turntables too.
#[test]
fn a_turntable_writes_one_animated_gif() {
    for backend in ["gpu", "cpu"] {
        let gif = scratch(&format!("turntable-{backend}.gif"));
        let run = voxcast(&[
            "render",
            "--size",
            "32x24",
            "--orbit",
            "3",
            "--backend",
            backend,
            "--out",
            gif.to_str().unwrap(),
        ]);
        assert!(run.status.success(), "{}", stderr(&run));
        let file = std::io::BufReader::new(std::fs::File::open(&gif).unwrap());
        let frames = image::codecs::gif::GifDecoder::new(file)
            .unwrap()
            .into_frames();
        let frames = frames.collect_frames().unwrap();
        assert_eq!(frames.len(), 3);
        assert_eq!(frames[0].buffer().dimensions(), (32, 24));
    }
}

/// An animated WebP (which the image crate cannot write), a PNG path, a
/// memory budget, --frames and --out-float: a clear error, exit 1, and
/// nothing written.
#[test]
fn bad_turntable_outputs_and_flags_are_refused() {
    let webp = scratch("t.webp");
    let png = scratch("t.png");
    let dir = format!("{}/", scratch("refused").display());
    let cases: [(&[&str], &str); 5] = [
        (&["--out", webp.to_str().unwrap()], "animated WebP"),
        (&["--out", png.to_str().unwrap()], "into a folder"),
        (
            &["--out", &dir, "--memory-budget", "64MiB"],
            "--memory-budget",
        ),
        (&["--out", &dir, "--frames", "3"], "--frames"),
        (&["--out", &dir, "--out-float", "x.npy"], "--out-float"),
    ];
    for (flags, words) in cases {
        let out = voxcast(&[&["render", "--size", "16x16", "--orbit", "2"], flags].concat());
        assert_eq!(out.status.code(), Some(1), "{flags:?}: {}", stderr(&out));
        assert!(stderr(&out).contains(words), "{flags:?}: {}", stderr(&out));
        assert!(!webp.exists() && !png.exists());
        assert!(!scratch("refused").join("frame-0000.png").exists());
    }
}
