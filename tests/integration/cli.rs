//! The command line as a user runs it: the default render, --json, compare,
//! devices, and bad input (a clear message and a non-zero exit, never a panic).

use std::path::PathBuf;
use std::process::{Command, Output};
use std::time::Instant;

use crate::common::files;

/// Runs the binary; it inherits VOXCAST_VALIDATION (CI requires the layer).
fn voxcast(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_voxcast"))
        .args(args)
        .output()
        .expect("the voxcast binary runs")
}

fn scratch(name: &str) -> PathBuf {
    files::scratch_dir("cli").join(name)
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn default_render_writes_the_rings_in_under_ten_seconds() {
    let png = scratch("default.png");
    let started = Instant::now();
    let out = voxcast(&["render", "--out", png.to_str().unwrap()]);
    let seconds = started.elapsed().as_secs_f64();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(seconds < 10.0, "default render took {seconds:.1} s");
    assert!(
        stderr(&out).contains("device"),
        "names the device: {}",
        stderr(&out)
    );
    let image = image::open(&png).unwrap().to_rgb8();
    assert_eq!(image.dimensions(), (512, 512));
    // Not blank: a good part of the frame shows the volume over the black background.
    let lit = image
        .pixels()
        .filter(|p| p.0.iter().any(|&c| c > 40))
        .count();
    assert!(lit > 512 * 512 / 10, "only {lit} lit pixels");
}

/// `--out-float` writes the float image as .npy: it reads back with the
/// digest `--json` reports (the same bits), in the PNG's shape, and the PNG
/// is it rounded to 8 bits (within half of 1/255, and 1/255 at most).
#[test]
fn out_float_writes_the_image_the_png_rounds() {
    let (png, npy) = (scratch("float.png"), scratch("float.npy"));
    let out = voxcast(&[
        "render",
        "--size",
        "40x24",
        "--json",
        "--out",
        png.to_str().unwrap(),
        "--out-float",
        npy.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let float = voxcast::image::Image::load_npy(&npy).unwrap();
    assert_eq!((float.width, float.height), (40, 24));
    assert_eq!(json["image_digest"], float.digest().as_str());
    let rgb = image::open(&png).unwrap().to_rgb8();
    let worst = float
        .pixels
        .iter()
        .zip(rgb.pixels())
        .flat_map(|(f, p)| {
            (0..3).map(move |c| (f[c].clamp(0.0, 1.0) - p.0[c] as f32 / 255.0).abs())
        })
        .fold(0f32, f32::max);
    assert!(worst <= 0.5 / 255.0 + 1e-6, "{worst}");
    let bad = voxcast(&[
        "render",
        "--size",
        "8x8",
        "--out",
        scratch("float-bad.png").to_str().unwrap(),
        "--out-float",
        "/nonexistent/dir/x.npy",
    ]);
    assert_eq!(bad.status.code(), Some(1), "{}", stderr(&bad));
    assert!(
        stderr(&bad).contains("/nonexistent/dir/x.npy"),
        "{}",
        stderr(&bad)
    );
}

#[test]
fn json_reports_device_timing_samples_and_bytes() {
    let png = scratch("json.png");
    let out = voxcast(&[
        "render",
        "--size",
        "64x48",
        "--json",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(stdout.lines().count(), 1, "one line of JSON: {stdout}");
    let json: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert!(json["gpu_ms"].as_f64().unwrap() > 0.0, "{json}");
    assert!(json["samples"].as_u64().unwrap() > 0, "{json}");
    assert!(
        json["device_bytes"].as_u64().unwrap() > 64 * 64 * 64 * 4,
        "{json}"
    );
    assert_eq!(json["frame_host_bytes"], 64 * 48 * 20, "{json}");
    // prepare_ms by part: each measured; on each of the three threads the
    // parts in sequence no more than the whole.
    let part = |p: &str| json["prepare"][p].as_f64().unwrap_or(-1.0);
    let whole = json["prepare_ms"].as_f64().unwrap();
    let threads = [
        &["convert_ms", "upload_ms"][..],
        &["skipping_ms"],
        &["shader_ms", "pipeline_ms"],
    ];
    for parts in threads {
        let sum: f64 = parts
            .iter()
            .map(|p| part(p))
            .inspect(|&ms| assert!(ms >= 0.0, "{json}"))
            .sum();
        assert!(sum <= whole, "{parts:?}: {json}");
    }
    let source = json["prepare"]["shader_source"].as_str().unwrap_or("?");
    assert!(["compiled", "disk", "memory"].contains(&source), "{json}");
    assert!(json["read_ms"].as_f64().unwrap() >= 0.0, "{json}");
    // A new transfer function's cost, measured on the prepared scene: with
    // the skipping structures rebuilt, and kept.
    let change = &json["transfer_change_ms"];
    assert!(change["rebuilt"].as_f64().unwrap() > 0.0, "{json}");
    assert!(change["kept"].as_f64().unwrap() > 0.0, "{json}");
    // The driver's statistics where it has VK_KHR_pipeline_executable_properties
    // (lavapipe 22.3 does not), else null.
    let statistics = &json["driver_statistics"];
    assert!(
        statistics.is_null() || statistics.as_array().is_some_and(|a| !a.is_empty()),
        "{json}"
    );
    assert!(
        json["peak_host_bytes"].as_u64().unwrap() > 64 * 48 * 20,
        "{json}"
    );
    assert!(
        json["device"].as_str().is_some() && json["driver"].as_str().is_some(),
        "{json}"
    );
    assert_eq!(json["settings"]["oversample"], 5);
    assert_eq!(json["settings"]["correction"], "polyfit");
    // The 64^3 float volume in its native type: 1 MiB on the device.
    let volume = json["volume_device_bytes"].as_u64().unwrap();
    assert!((1 << 20..(1 << 20) + 65536).contains(&volume), "{json}");
    // The module's variant and what it holds (no lighting: no gradient; one
    // volume read site, the samples'; the leap reads the clear-cell bits).
    assert_eq!(json["shader"]["voxel_format"], "float32", "{json}");
    assert_eq!(json["shader"]["inventory"]["volume_samples"], 1, "{json}");
    assert_eq!(json["shader"]["inventory"]["transcendentals"], 0, "{json}");
    // Culled: the pixels whose rays can reach the rings, fewer than all.
    let rendered = json["rendered_pixels"].as_u64().unwrap();
    assert!((1..64 * 48).contains(&rendered), "{json}");
    assert_eq!(json["bands"], 1, "{json}");

    // --no-cull: every pixel, the same PNG.
    let all = scratch("json-no-cull.png");
    let out = voxcast(&[
        "render",
        "--size",
        "64x48",
        "--json",
        "--no-cull",
        "--out",
        all.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["rendered_pixels"], 64 * 48, "{json}");
    assert_eq!(std::fs::read(&png).unwrap(), std::fs::read(&all).unwrap());
}

/// `--count-reads` reports the shader's reads per sample as the CPU port
/// counts them (the CPU backend counts its own frame); `--probe` renders the
/// probe, which takes more samples than the skipping ray caster.
#[test]
fn json_reports_reads_per_sample_and_the_probe_renders() {
    let png = scratch("reads.png");
    let run = |extra: &[&str]| {
        let mut args = vec!["render", "--size", "64x48", "--json", "--out"];
        args.push(png.to_str().unwrap());
        args.extend_from_slice(extra);
        let out = voxcast(&args);
        assert!(out.status.success(), "{extra:?}: {}", stderr(&out));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let gpu = run(&["--count-reads"]);
    let cpu = run(&["--backend", "cpu"]);
    for (json, stride) in [(&gpu, 4), (&cpu, 1)] {
        let reads = &json["reads"];
        assert_eq!(reads["pixel_stride"], stride, "{json}");
        let volume = reads["volume_per_sample"].as_f64().unwrap();
        assert!(volume > 0.0 && volume < 8.0, "{json}");
        assert_eq!(reads["table_per_sample"], 2.0, "{json}");
    }
    assert!(run(&[])["reads"].is_null(), "counted only when asked");
    let probe = run(&["--probe"]);
    assert_eq!(probe["shader"]["probe"], true, "{probe}");
    assert!(
        probe["samples"].as_u64().unwrap() > gpu["samples"].as_u64().unwrap(),
        "{probe}"
    );
}

#[test]
fn compare_passes_on_the_default_scene_and_cpu_backend_renders() {
    let out = voxcast(&["compare", "--size", "64x48", "--correction", "pow"]);
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        stderr(&out)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("PASS"));
    let png = scratch("cpu.png");
    let out = voxcast(&[
        "render",
        "--backend",
        "cpu",
        "--size",
        "32x32",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(png.exists());
}

#[test]
fn devices_lists_at_least_one_device() {
    let out = voxcast(&["devices"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(String::from_utf8_lossy(&out.stdout)
        .lines()
        .next()
        .unwrap()
        .starts_with("0: "));
}

/// `devices --json` gives every device with its type, driver, API version
/// and limits, and the automatic choice.
#[test]
fn devices_json_lists_types_drivers_and_limits() {
    let out = voxcast(&["devices", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let devices = report["devices"].as_array().unwrap();
    assert!(!devices.is_empty());
    let chosen = report["chosen"].as_u64().unwrap() as usize;
    assert!(chosen < devices.len());
    for d in devices {
        for key in ["name", "device_type", "driver_name", "api_version"] {
            assert!(d[key].is_string(), "{key} in {d}");
        }
        let limits = &d["limits"];
        for key in [
            "max_image_dimension_3d",
            "max_storage_buffer_range",
            "max_uniform_buffer_range",
            "max_memory_allocation_size",
        ] {
            assert!(limits[key].as_u64().unwrap() > 0, "{key} in {limits}");
        }
    }
}

/// A fence timeout far below a frame's time ends the run with an error that
/// names the device and the limit, writes no image, and does not hang.
#[test]
fn a_submission_past_the_fence_timeout_is_a_clear_error() {
    let png = scratch("timeout.png");
    let _ = std::fs::remove_file(&png);
    let started = Instant::now();
    let out = voxcast(&[
        "render",
        "--fence-timeout",
        "0.000001",
        "--out",
        png.to_str().unwrap(),
    ]);
    let message = stderr(&out);
    assert!(!out.status.success(), "{message}");
    assert!(!message.contains("panicked"), "{message}");
    assert!(
        message.contains("did not finish a submission within 1µs")
            && message.contains("--fence-timeout"),
        "{message}"
    );
    assert!(!png.exists(), "an image was written");
    assert!(
        started.elapsed().as_secs() < 30,
        "took {:?}",
        started.elapsed()
    );
    for bad in ["0", "-1", "nan", "soon"] {
        let out = voxcast(&["render", "--fence-timeout", bad, "--size", "8x8"]);
        assert!(
            !out.status.success() && !stderr(&out).contains("panicked"),
            "{bad}"
        );
    }
}

/// Every case must fail with a message that says what is wrong, and not panic.
#[test]
fn bad_input_fails_with_a_message() {
    let wrong_size = scratch("wrong-size.raw");
    std::fs::write(&wrong_size, [0u8; 7]).unwrap();
    let with_nan = scratch("nan.raw");
    let mut floats = [0.5f32; 8];
    floats[3] = f32::NAN;
    std::fs::write(
        &with_nan,
        floats
            .iter()
            .flat_map(|f| f.to_le_bytes())
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let (wrong_size, with_nan) = (wrong_size.to_str().unwrap(), with_nan.to_str().unwrap());
    let cases: &[(&[&str], &str)] = &[
        (&["render", "--oversample", "0"], "oversampl"),
        (&["render", "--oversample", "65"], "oversampl"),
        (&["render", "--size", "0x5"], "width"),
        (&["render", "--size", "abc"], "--size"),
        (&["render", "--correction", "bogus"], "bogus"),
        (&["render", "--termination", "0"], "termination"),
        (&["render", "--window", "1,1"], "window"),
        (&["render", "--tf", "0.5:1,1"], "transfer-function point"),
        (&["render", "--tf", "nosuchpreset"], "preset"),
        (&["render", "--ml-size", "1"], "at least 2"),
        (&["render", "--ml-size", "2048"], "GiB"),
        (&["render", "--size", "16384x16384"], "pixels"),
        (
            &[
                "render",
                "--volume",
                "/nonexistent.raw",
                "--dims",
                "2x2x2",
                "--type",
                "uint8",
            ],
            "/nonexistent.raw",
        ),
        (
            &[
                "render", "--volume", wrong_size, "--dims", "2x2x2", "--type", "uint8",
            ],
            "needs 8 bytes",
        ),
        (
            &[
                "render",
                "--volume",
                wrong_size,
                "--dims",
                "100000x100000x100000",
                "--type",
                "uint8",
            ],
            "limit",
        ),
        (
            &[
                "render", "--volume", wrong_size, "--dims", "2x2", "--type", "uint8",
            ],
            "--dims",
        ),
        (
            &[
                "render", "--volume", wrong_size, "--dims", "2x2x2", "--type", "int4",
            ],
            "unknown voxel type",
        ),
        (&["render", "--volume", wrong_size], "not a NRRD file"),
        (
            &["render", "--volume", wrong_size, "--type", "uint8"],
            "both its dims (--dims",
        ),
        (
            &[
                "render", "--volume", with_nan, "--dims", "2x2x2", "--type", "float32",
            ],
            "NaN",
        ),
        (&["render", "--device", "no-such-device"], "no-such-device"),
        (&["render", "--device", "99"], "99"),
        (&["nosuchcommand"], "nosuchcommand"),
    ];
    for (args, expected) in cases {
        let out = voxcast(args);
        let message = stderr(&out);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(
            !message.contains("panicked"),
            "{args:?} panicked: {message}"
        );
        assert!(
            message.contains(expected),
            "{args:?}: expected '{expected}' in: {message}"
        );
    }
}

#[test]
fn a_missing_driver_is_a_clear_error() {
    let out = Command::new(env!("CARGO_BIN_EXE_voxcast"))
        .args(["render", "--size", "8x8"])
        .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
        .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
        .output()
        .unwrap();
    let message = stderr(&out);
    assert!(!out.status.success());
    assert!(!message.contains("panicked"), "{message}");
    assert!(message.contains("found no driver"), "{message}");
}

/// Measurements refuse a CPU device unless asked: exit code 2, naming it.
#[test]
fn measurements_refuse_a_cpu_device_without_allow_cpu() {
    let gpu = crate::common::gpu();
    if !gpu.info().is_cpu() {
        return; // a GPU is measured without asking
    }
    let out = scratch("refused");
    for args in [
        &["study", "--ml-size", "8", "--size", "8x8", "--out"][..],
        &["scaling", "--quick", "--out"],
    ] {
        let mut args = args.to_vec();
        args.push(out.to_str().unwrap());
        let run = voxcast(&args);
        let message = stderr(&run);
        assert_eq!(run.status.code(), Some(2), "{args:?}: {message}");
        assert!(
            message.contains(&gpu.info().name) && message.contains("--allow-cpu"),
            "{message}"
        );
    }
}

#[test]
fn study_writes_every_output() {
    let out = scratch("study");
    let _ = std::fs::remove_dir_all(&out);
    let run = voxcast(&[
        "study",
        "--allow-cpu",
        "--ml-size",
        "16",
        "--size",
        "24x16",
        "--factors",
        "1,2,4",
        "--frames",
        "2",
        "--warmup",
        "1",
        "--reference-n",
        "32",
        "--image-n",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}{}",
        String::from_utf8_lossy(&run.stdout),
        stderr(&run)
    );
    for file in [
        "study.json",
        "study.md",
        "trade.png",
        "images/converged-reference.png",
        "images/analytic-reference.png",
    ] {
        assert!(out.join(file).exists(), "{file} missing");
    }
    // The float images beside the PNGs, the same image.
    let png = image::open(out.join("images/converged-reference.png"))
        .unwrap()
        .to_rgb8();
    let float =
        voxcast::image::Image::load_npy(&out.join("images/converged-reference.npy")).unwrap();
    assert_eq!(float.to_rgb8(), png);
    for method in voxcast::Correction::ALL {
        assert!(out.join(format!("images/{method}-x2.png")).exists());
        assert!(out.join(format!("images/{method}-x2.npy")).exists());
        assert!(out.join(format!("images/{method}-x2-depth.npy")).exists());
        assert!(out
            .join(format!("images/{method}-x2-difference.png"))
            .exists());
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("study.json")).unwrap()).unwrap();
    let methods = voxcast::Correction::ALL.len();
    assert_eq!(json["timings"].as_array().unwrap().len(), methods * 3);
    assert_eq!(json["errors"].as_array().unwrap().len(), methods * 3);
    assert_eq!(json["reference_converged"], true);
    assert!(json["timings"][0]["median_ms"].as_f64().unwrap() > 0.0);
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(md.contains("RMSE against the converged reference") && md.contains("pow / polyfit"));
    // The report opens with its Pareto front: measured points, fastest first,
    // each more accurate than the one before, none beaten by another point.
    let front_at = md.find("## The frontier").expect("study.md has its front");
    assert!(front_at < md.find("## GPU time per frame").unwrap());
    let front = json["front"].as_array().unwrap();
    assert!(!front.is_empty());
    let point = |p: &serde_json::Value| {
        (
            p["median_ms"].as_f64().unwrap(),
            p["rmse"].as_f64().unwrap(),
        )
    };
    for pair in front.windows(2) {
        let ((t0, e0), (t1, e1)) = (point(&pair[0]), point(&pair[1]));
        let resolution = voxcast::study::ERROR_RESOLUTION;
        assert!(t0 <= t1 && e1 < e0 * (1.0 - resolution), "{pair:?}");
    }
    // Every method at every N, and the hardware filter's series.
    let hardware = json["interpolation"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["interpolation"] == "hardware")
        .map(|r| {
            (
                r["median_ms"].as_f64().unwrap(),
                r["vs_converged"]["rmse"].as_f64().unwrap(),
            )
        });
    // Adaptive sampling's series: uniform x8, then each default target.
    let series = json["adaptive"].as_array().unwrap();
    assert_eq!(series.len(), 5, "{series:?}");
    assert!(series[0]["target"].is_null() && series[1]["target"].as_f64().is_some());
    assert!(md.contains("## Adaptive sampling") && md.contains("| RMSE / E |"));
    let adaptive = series[1..].iter().map(|r| {
        (
            r["median_ms"].as_f64().unwrap(),
            r["vs_converged"]["rmse"].as_f64().unwrap(),
        )
    });
    let measured: Vec<(f64, f64)> = json["timings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            let e = json["errors"]
                .as_array()
                .unwrap()
                .iter()
                .find(|e| e["method"] == t["method"] && e["oversample"] == t["oversample"]);
            (
                t["median_ms"].as_f64().unwrap(),
                e.unwrap()["vs_converged"]["rmse"].as_f64().unwrap(),
            )
        })
        .chain(hardware)
        .chain(adaptive)
        .collect();
    for p in front {
        let (t, e) = point(p);
        assert!(measured.contains(&(t, e)), "{p} is a measured point");
        // Beaten: as fast and clearly more accurate, or faster and as accurate.
        let resolution = voxcast::study::ERROR_RESOLUTION;
        let beaten = measured
            .iter()
            .any(|&(mt, me)| (mt <= t && me < e * (1.0 - resolution)) || (mt < t && me <= e));
        assert!(!beaten, "{p} is beaten by another point");
    }
}

/// Output piped into a reader that has gone (e.g. `| head -0`): an error
/// message and a non-zero exit, not a panic.
#[test]
fn a_closed_stdout_is_an_error_not_a_panic() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_voxcast"))
        .args(["fit-error", "--size", "16x16", "--ml-size", "16"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end before the command has computed anything to print.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let message = stderr(&out);
    assert!(!out.status.success(), "{message}");
    assert!(!message.contains("panicked"), "{message}");
    assert!(message.contains("writing to stdout"), "{message}");
}

#[test]
fn scaling_writes_its_report() {
    let out = scratch("scaling");
    let _ = std::fs::remove_dir_all(&out);
    let run = voxcast(&[
        "scaling",
        "--quick",
        "--allow-cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    for file in ["scaling.json", "scaling.md", "scaling.png"] {
        assert!(out.join(file).exists(), "{file} missing");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("scaling.json")).unwrap()).unwrap();
    let points = json["points"].as_array().unwrap();
    assert_eq!(points.len(), 9); // three sweeps of three points
    for p in points {
        assert!(p["median_ms"].as_f64().unwrap() > 0.0 && p["samples"].as_u64().unwrap() > 0);
    }
    // Samples grow with pixels: the sweep's points are ordered by image side.
    let samples: Vec<u64> = points[..3]
        .iter()
        .map(|p| p["samples"].as_u64().unwrap())
        .collect();
    assert!(
        samples[0] < samples[1] && samples[1] < samples[2],
        "{samples:?}"
    );
    // Volume memory is the voxels' native size (uint8) at least.
    let last = &points[8];
    let side = last["volume_side"].as_u64().unwrap();
    assert!(last["volume_bytes"].as_u64().unwrap() >= side.pow(3));
}

/// scripts/ab-commits.sh interleaves two builds and reports their ratio
/// (here the test's binary twice, under two labels, which skips the builds);
/// bad arguments are refused before anything is built.
#[test]
fn ab_commits_script_compares_two_builds() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/ab-commits.sh");
    let bin = env!("CARGO_BIN_EXE_voxcast");
    // The table the script prints for `args`, the test's binary on both sides.
    let ab_table = |args: &[&str]| {
        let run = Command::new("bash")
            .arg(script)
            .args(args)
            .args(["--", "--ml-size", "16", "--size", "24x16"])
            .env("VOXCAST_BIN_A", bin)
            .env("VOXCAST_BIN_B", bin)
            .output()
            .unwrap();
        assert!(run.status.success(), "{args:?}: {}", stderr(&run));
        String::from_utf8_lossy(&run.stdout).into_owned()
    };
    let table = ab_table(&["--rounds", "2", "--methods", "polyfit,none", "old", "new"]);
    assert!(
        table.contains("| method | old ms | old samples | new ms |"),
        "{table}"
    );
    for method in ["polyfit", "none"] {
        let row = table
            .lines()
            .find(|l| l.starts_with(&format!("| {method} |")))
            .unwrap_or_else(|| panic!("no {method} row in:\n{table}"));
        // The same binary on both sides: the same samples.
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        assert_eq!(cells[3], cells[5], "{row}");
    }
    // One side's own flags (one build, two settings): B without skipping
    // takes more samples, and its label names the flags.
    let flags = ["--flags-b", "--no-skip-empty --no-cull"];
    let table = ab_table(
        &[
            &["--rounds", "1", "--methods", "none"],
            &flags[..],
            &["this", "this"],
        ]
        .concat(),
    );
    let row = table.lines().find(|l| l.starts_with("| none |")).unwrap();
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    let samples = |i: usize| cells[i].parse::<u64>().unwrap();
    assert!(samples(5) > samples(3), "{table}");
    assert!(
        table.contains("this --no-skip-empty --no-cull ms"),
        "{table}"
    );
    for args in [
        &["only-one"][..],
        &["--rounds", "0", "a", "b"],
        &["a", "b", "c"],
    ] {
        let refused = Command::new("bash")
            .arg(script)
            .args(args)
            .output()
            .unwrap();
        assert_eq!(
            refused.status.code(),
            Some(2),
            "{args:?}: {}",
            stderr(&refused)
        );
    }
}

/// scripts/gpu-bench.sh is ready for a real GPU: here it runs on lavapipe,
/// quick, with the test's binary.
#[test]
fn gpu_bench_script_writes_a_report() {
    let out = scratch("gpu-bench");
    let _ = std::fs::remove_dir_all(&out);
    let run = Command::new("bash")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/gpu-bench.sh"))
        .args(["--quick", "--allow-cpu"])
        .env("VOXCAST_BIN", env!("CARGO_BIN_EXE_voxcast"))
        .env("OUT", &out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", stderr(&run));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for expected in [
        "# voxcast on ",
        "samples/s",
        "| polyfit |",
        "| polyfit+quads |",
        "## Time against N",
        "Devices:",
    ] {
        assert!(
            report.contains(expected),
            "{expected} missing from:\n{report}"
        );
    }
    assert!(out.join("study/trade.png").exists() && out.join("scaling/scaling.png").exists());
}

/// scripts/gpu-check.sh, the first run on a new machine: here `--quick
/// --allow-cpu` on lavapipe with the test's binary writes report.md and
/// results.json with every part passed; without `--allow-cpu` it stops with
/// exit code 2, naming the CPU device.
#[test]
fn gpu_check_script_proves_the_device_or_refuses_a_cpu_one() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/gpu-check.sh");
    let out = scratch("gpu-check");
    let _ = std::fs::remove_dir_all(&out);
    let run = |flags: &[&str]| {
        Command::new("bash")
            .arg(script)
            .args(flags)
            .args(["--out", out.to_str().unwrap()])
            .env("VOXCAST_BIN", env!("CARGO_BIN_EXE_voxcast"))
            .output()
            .unwrap()
    };
    let started = Instant::now();
    let checked = run(&["--quick", "--allow-cpu"]);
    let seconds = started.elapsed().as_secs_f64();
    assert!(checked.status.success(), "{}", stderr(&checked));
    println!("gpu-check --quick --allow-cpu: {seconds:.0} s");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    let results: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).unwrap()).unwrap();
    let device = crate::common::gpu().info().name.clone();
    assert!(report.contains("# voxcast check: passed"), "{report}");
    assert!(report.contains(&device), "{report}");
    assert_eq!(results["passed"], true, "{results}");
    assert_eq!(results["device"]["name"], device.as_str());
    assert!(results["commit"].as_str().is_some_and(|c| !c.is_empty()));
    let sections = results["sections"].as_array().unwrap();
    let names: Vec<&str> = sections
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "matrix",
            "adaptive sampling",
            "extremes",
            "hardware interpolation",
            "streamed volumes",
            "quad texels",
            "goldens"
        ]
    );
    for s in sections {
        assert!(s["cases"].as_u64().unwrap() > 0, "{s}");
        assert_eq!(s["failures"].as_array().unwrap().len(), 0, "{s}");
    }
    for measurement in ["study-builtin", "scaling"] {
        assert!(
            results["measurements"][measurement].is_object(),
            "{measurement}"
        );
    }
    if crate::common::gpu().info().is_cpu() {
        let refused = run(&["--quick"]);
        assert_eq!(refused.status.code(), Some(2), "{}", stderr(&refused));
        assert!(stderr(&refused).contains(&device), "{}", stderr(&refused));
    }
    let bad = run(&["--no-such-flag"]);
    assert_eq!(bad.status.code(), Some(2), "{}", stderr(&bad));
}
