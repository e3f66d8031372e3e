//! Bricked renders (src/partition.rs, src/gpu/bricked.rs) against the
//! unbricked image: the CPU port bit for bit, the GPU within 1e-6 (on
//! lavapipe bit for bit too), a volume longer than the device's 3D images
//! against the CPU reference.

use crate::common::{self, files, scenes};
use voxcast::gpu::bricked::BrickedScene;
use voxcast::metrics::difference;
use voxcast::partition::{BrickLimits, Partition};
use voxcast::volume::{RawLayout, Volume, VolumeFile, VolumeSource, VoxelType, Voxels};
use voxcast::{cpu, gpu, Camera, Correction, Lighting, Projection, Scene, TransferFunction};

/// The bound of a bricked render against the unbricked one: composition
/// order is the only change, and on devices with the CPU's arithmetic
/// (lavapipe) not even that moves a bit. 1e-6 leaves room for a device that
/// fuses the host's background step differently (a few ulp of 1).
const BRICKED_BOUND: f64 = 1e-6;

/// A partition of `scene`'s volume into at least `bricks` bricks.
fn partition(scene: &Scene, bricks: usize) -> Partition {
    let v = &scene.volume;
    let ghost = Partition::ghost(
        scene.settings().needs_gradient(),
        voxcast::skip::Reach::of(&scene.sampling),
    );
    let total: u64 = v.dims().iter().map(|&d| d as u64).product();
    // The budget halves until the bricks (with their ghosts) are enough.
    let mut max_bytes = 2 * total;
    loop {
        let limits = BrickLimits {
            max_side: 4096,
            max_bytes,
        };
        let bytes = |size: [u32; 3]| Ok(size.iter().map(|&s| s as u64).product::<u64>());
        let p = Partition::new(v.dims(), ghost, limits, &bytes).unwrap();
        if p.bricks().len() >= bricks {
            return p;
        }
        max_bytes /= 2;
    }
}

/// Every method, N in {1, 5, 16}, both projections, lighting on and off;
/// and gradient opacity (its gradient needs the second ghost voxel too).
fn cases(base: &Scene) -> Vec<(String, Scene)> {
    let mut cases = Vec::new();
    for correction in Correction::ALL {
        for n in [1, 5, 16] {
            for projection in [Projection::Perspective, Projection::Orthographic] {
                for lighting in [None, Some(Lighting::default())] {
                    let mut scene = base.clone();
                    scene.sampling.correction = correction;
                    scene.sampling.oversample = n;
                    scene.camera.projection = projection;
                    scene.lighting = lighting;
                    let label = format!(
                        "{correction} x{n} {projection:?} {}",
                        if lighting.is_some() { "lit" } else { "unlit" }
                    );
                    cases.push((label, scene));
                }
            }
        }
    }
    for correction in [Correction::Pow, Correction::Table, Correction::Polyfit] {
        let mut scene = base.clone();
        scene.sampling.correction = correction;
        scene.sampling.oversample = 5;
        scene.transfer.gradient_opacity = Some(crate::gradient_opacity::ramp(&scene.volume));
        cases.push((format!("{correction} x5 gradient opacity"), scene));
    }
    cases
}

/// Marschner-Lobb on 33x29x24 voxels (anisotropic), 40x36 pixels.
fn small_scene() -> Scene {
    let mut scene = scenes::marschner_lobb_scene(24, 40);
    let v = voxcast::volume::marschner_lobb(33).unwrap();
    let cropped = voxcast::volume::VolumeSource::read_box(&v, [0, 2, 5], [33, 29, 24]).unwrap();
    let spacing = [1.0, 1.25, 1.5];
    let voxels = cropped.voxels().clone();
    scene.volume = Volume::new([33, 29, 24], spacing, voxels).unwrap();
    scene.camera = Camera::orbit(
        scene.volume.extent(),
        30.0,
        45.0,
        Projection::Perspective,
        40,
        36,
    );
    scene
}

/// The CPU port's bricked render equals its unbricked one bit for bit, in
/// every case, from outside and from inside the volume, with jitter.
#[test]
fn cpu_bricks_give_the_unbricked_image_bit_for_bit() {
    let base = small_scene();
    let mut all = cases(&base);
    let mut inside = base.clone();
    inside.camera.eye = glam::Vec3::new(3.0, -2.0, 1.0); // within the box
    inside.sampling.jitter = Some(7);
    all.push(("eye inside, jitter".into(), inside));
    let mut failures = Vec::new();
    for (label, scene) in &all {
        let bricks = partition(scene, 8);
        let whole = cpu::render::<f32>(scene).unwrap();
        let bricked =
            cpu::render_bricked::<f32>(&scene.settings(), &scene.volume, &bricks).unwrap();
        if whole.image.pixels != bricked.image.pixels
            || whole.sample_counts != bricked.sample_counts
        {
            let d = difference(&whole.image, &bricked.image).unwrap();
            failures.push(format!("{label}: {d:?}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The engine in 8 or more bricks on the GPU equals its unbricked render on
/// the GPU: every method, N in {1, 5, 16}, both projections, lighting on
/// and off, within BRICKED_BOUND (and on lavapipe with the same samples).
#[test]
fn gpu_bricks_give_the_unbricked_image() {
    let gpu = common::gpu();
    let lavapipe = common::is_lavapipe(&gpu);
    let base = scenes::engine(48);
    let mut failures = Vec::new();
    let mut worst = (0.0f64, String::new());
    for (label, scene) in cases(&base) {
        let bricks = partition(&scene, 8);
        let whole = gpu::raycast::render(&gpu, &scene).unwrap();
        let prepared =
            BrickedScene::with_partition(&gpu, &scene.settings(), &scene.volume, bricks).unwrap();
        let bricked = prepared.frame(&gpu, &scene.volume).unwrap();
        common::assert_no_validation_errors(&gpu);
        let d = difference(&whole.image, &bricked.image).unwrap();
        if d.max() > worst.0 {
            worst = (d.max(), label.clone());
        }
        if d.max() > BRICKED_BOUND {
            failures.push(format!("{label}: {d:?}"));
        }
        if lavapipe && whole.sample_counts != bricked.sample_counts {
            failures.push(format!("{label}: the sample counts differ"));
        }
    }
    println!("worst bricked difference: {:e} ({})", worst.0, worst.1);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A volume longer than the device's 3D images (4200 voxels on lavapipe's
/// 4096) renders in bricks and equals the CPU reference.
#[test]
fn a_volume_longer_than_the_device_renders_in_bricks() {
    let gpu = common::gpu();
    let max = gpu.info().limits.max_image_dimension_3d;
    let dims = [max + 104, 16, 16];
    let count = (dims[0] * dims[1] * dims[2]) as usize;
    let voxels: Vec<u8> = (0..count)
        .map(|i| {
            let (x, y, z) = (
                i % dims[0] as usize,
                i / dims[0] as usize % 16,
                i / (dims[0] as usize * 16),
            );
            ((x / 7 + y * 3 + z * 5) % 256) as u8
        })
        .collect();
    let volume = Volume::new(dims, [1.0; 3], Voxels::U8(voxels.into())).unwrap();
    let camera = Camera::orbit(
        volume.extent(),
        20.0,
        30.0,
        Projection::Orthographic,
        96,
        32,
    );
    let scene = Scene {
        transfer: TransferFunction::preset("ramp", [0.0, 255.0]).unwrap(),
        volume,
        camera,
        sampling: Default::default(),
        lighting: None,
    };
    assert!(
        gpu::raycast::render(&gpu, &scene).is_err(),
        "one image cannot hold it"
    );
    let prepared = BrickedScene::new(&gpu, &scene.settings(), &scene.volume, None).unwrap();
    assert!(prepared.partition().bricks().len() >= 2);
    let bricked = prepared.frame(&gpu, &scene.volume).unwrap();
    // Both bricks fit the device: the second frame renders them as kept.
    let again = prepared.frame(&gpu, &scene.volume).unwrap();
    assert!(
        again.bricks.iter().all(|b| b.resident),
        "{:?}",
        again.bricks
    );
    assert_eq!(again.image, bricked.image);
    assert_eq!(again.sample_counts, bricked.sample_counts);
    common::assert_no_validation_errors(&gpu);
    let reference = cpu::render::<f32>(&scene).unwrap();
    let d = difference(&bricked.image, &reference.image).unwrap();
    let bound = common::bounds::gpu_against_cpu(&gpu);
    assert!(
        d.max() <= bound.max_abs && d.mean() <= bound.mean_abs,
        "{d:?} against {bound:?}"
    );
}

/// Runs the binary with a scratch cache for decompressed volumes.
fn voxcast(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_voxcast"))
        .args(args)
        .env("VOXCAST_CACHE_DIR", files::scratch_dir("bricks-cache"))
        .output()
        .expect("the voxcast binary runs")
}

fn scratch(name: &str) -> std::path::PathBuf {
    files::scratch_dir("bricks").join(name)
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The largest difference between two PNGs' channels, in 8-bit steps.
fn png_difference(a: &std::path::Path, b: &std::path::Path) -> u8 {
    let (a, b) = (
        image::open(a).unwrap().to_rgb8(),
        image::open(b).unwrap().to_rgb8(),
    );
    assert_eq!(a.dimensions(), b.dimensions());
    a.as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap_or(0)
}

/// `render --memory-budget` streams the engine (gzip NRRD: through the
/// cache) in 8 or more bricks within the budget, and writes the unbricked
/// image with the same samples; the CPU backend too.
#[test]
fn render_with_a_memory_budget_writes_the_unbricked_image() {
    let engine = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/engine.nrrd");
    let common = ["render", "--volume", engine, "--size", "64x64", "--json"];
    let run = |extra: &[&str], png: &str| {
        let out_path = scratch(png);
        let mut args = common.to_vec();
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", out_path.to_str().unwrap()]);
        let out = voxcast(&args);
        assert!(out.status.success(), "{extra:?}: {}", stderr(&out));
        let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        (out_path, json)
    };
    let (whole, whole_json) = run(&[], "whole.png");
    let budget = 3u64 << 20;
    let (bricked, json) = run(&["--memory-budget", "3MiB"], "bricked.png");
    let bricks = &json["bricks"];
    assert!(bricks["count"].as_u64().unwrap() >= 8, "{bricks}");
    assert!(
        bricks["peak_device_bytes"].as_u64().unwrap() <= budget,
        "{bricks}"
    );
    assert_eq!(json["samples"], whole_json["samples"]);
    assert!(json["peak_host_bytes"].as_u64().is_some());
    assert_eq!(png_difference(&whole, &bricked), 0);
    let (on_cpu, _) = run(&["--memory-budget", "3MiB", "--backend", "cpu"], "cpu.png");
    assert!(png_difference(&whole, &on_cpu) <= 1);
}

/// Budgets that no brick fits, or no size at all, a raw file shorter than
/// its --dims, a NaN voxel streamed, and bands without ranks: a clear
/// message, a non-zero exit, and no PNG.
#[test]
fn bad_budgets_and_short_files_are_refused_before_any_output() {
    let short = scratch("short.raw");
    std::fs::write(&short, vec![7u8; 32 * 32 * 31]).unwrap();
    // A float volume with a NaN at voxel (5, 6, 7), past the first slab.
    let nan = scratch("nan.raw");
    let mut floats = vec![0.5f32; 16 * 16 * 16];
    floats[(7 * 16 + 6) * 16 + 5] = f32::NAN;
    let bytes: Vec<u8> = floats.iter().flat_map(|f| f.to_le_bytes()).collect();
    std::fs::write(&nan, bytes).unwrap();
    let engine = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/engine.nrrd");
    // At 64x64 pixels the frame itself takes 180496 bytes (target_bytes and
    // the table): 177 KiB leaves less than the smallest brick.
    let nan_flags = [
        "--volume",
        nan.to_str().unwrap(),
        "--dims",
        "16x16x16",
        "--type",
        "float32",
        "--window",
        "0,1",
        "--memory-budget",
        "64MiB",
    ];
    let cases: [(&[&str], &str); 6] = [
        (&nan_flags, "voxel [5, 6, 7] is NaN"),
        (
            &["--volume", engine, "--bands", "4"],
            "are for ranks started by mpirun",
        ),
        (
            &["--volume", engine, "--memory-budget", "1KiB"],
            "before any brick",
        ),
        (
            &["--volume", engine, "--memory-budget", "177KiB"],
            "raise --memory-budget",
        ),
        (
            &["--volume", engine, "--memory-budget", "lots"],
            "is not a size",
        ),
        (
            &[
                "--volume",
                short.to_str().unwrap(),
                "--dims",
                "32x32x32",
                "--type",
                "uint8",
                "--memory-budget",
                "1GiB",
            ],
            "shorter than its header or --dims",
        ),
    ];
    for (i, (flags, words)) in cases.iter().enumerate() {
        let png = scratch(&format!("refused-{i}.png"));
        let _ = std::fs::remove_file(&png);
        let mut args = vec!["render", "--size", "64x64", "--out", png.to_str().unwrap()];
        args.extend_from_slice(flags);
        let out = voxcast(&args);
        let message = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{flags:?}: {message}");
        assert!(message.contains(words), "{flags:?}: {message}");
        assert!(!message.contains("panicked"), "{message}");
        assert!(!png.exists(), "{flags:?} wrote {}", png.display());
    }
}

/// A file cut short after it was opened: the brick that reads past its end
/// is an error that names the file and the byte, not a crash.
#[test]
fn a_file_cut_short_while_streaming_is_an_error() {
    let path = scratch("cut.raw");
    std::fs::write(&path, vec![3u8; 16 * 16 * 16]).unwrap();
    let layout = RawLayout {
        dims: [16; 3],
        voxel_type: VoxelType::U8,
        spacing: [1.0; 3],
        big_endian: false,
    };
    let file = VolumeFile::open(&path, Some(&layout)).unwrap();
    assert!(file.read_box([0; 3], [16, 16, 8]).is_ok());
    std::fs::OpenOptions::new()
        .write(true)
        .open(&path)
        .unwrap()
        .set_len(16 * 16 * 12)
        .unwrap();
    let e = file
        .read_box([0, 0, 8], [16, 16, 8])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("cut.raw") && e.contains("ended before byte"),
        "{e}"
    );
}
