//! The example scenes (examples/scenes/*.toml), one per volume in
//! ../shared/data: each renders on the GPU like its committed golden image
//! (tests/golden/*.png) and agrees with the CPU reference.
//!
//! On a golden mismatch the test writes `target/golden/NAME-actual.png` and
//! `NAME-difference.png` (|difference| x 10). `VOXCAST_BLESS=1 cargo test
//! --test integration examples::` rewrites the goldens from this machine's
//! renders: look at them before committing.

use std::path::{Path, PathBuf};

use crate::common::{self, bounds};
use voxcast::metrics::{difference, image_error};
use voxcast::scene_file::{Defaults, SceneFile};
use voxcast::study::heat_map;
use voxcast::{cpu, gpu, Image, Sampling, Scene};

/// Golden images are small, to keep the repository and the test light.
const GOLDEN_SIZE: [u32; 2] = [128, 128];

/// The scenes and their perceptual thresholds against the golden image:
/// (file stem, minimum SSIM of the 8-bit images, maximum RMSE in [0, 1]).
/// On the machine that blessed them the renders match exactly (SSIM 1, RMSE
/// 0). Other drivers and devices may fuse multiply-adds and approximate pow
/// and division: the CPU-GPU bound of 1e-3 a channel would give an RMSE of
/// at most 1e-3 and SSIM above 0.999 (an estimate: no real GPU has run these
/// yet). The thresholds sit between that and what a real change costs:
/// `golden_thresholds_catch_small_changes` measured what a two-pixel pan or a
/// 2% window shift costs on lavapipe: RMSE 0.011 (walnut, window) to 0.117
/// (walnut, pan), SSIM 0.61 to 0.997; it fails if any such change would pass.
const SCENES: &[(&str, f64, f64)] = &[
    ("engine", 0.995, 0.004),
    ("hydrogen", 0.995, 0.004),
    ("nucleon", 0.995, 0.004),
    ("walnut", 0.995, 0.004),
    ("mri_head", 0.995, 0.004),
];

fn manifest() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// An example scene at the golden size.
fn example(name: &str) -> Scene {
    let path = manifest().join(format!("examples/scenes/{name}.toml"));
    let mut file = SceneFile::read(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
    file.camera.size = Some(GOLDEN_SIZE);
    file.build(Defaults::RENDER)
        .unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn load_png(path: &Path) -> Option<Image> {
    let rgb = image::open(path).ok()?.to_rgb8();
    Some(Image {
        width: rgb.width(),
        height: rgb.height(),
        pixels: rgb
            .pixels()
            .map(|p| [0, 1, 2].map(|c| p[c] as f32 / 255.0))
            .map(|[r, g, b]| [r, g, b, 1.0])
            .collect(),
    })
}

/// The image as its PNG holds it (8 bits a channel).
fn quantised(image: &Image) -> Image {
    let rgb = image.to_rgb8();
    Image {
        width: image.width,
        height: image.height,
        pixels: rgb
            .pixels()
            .map(|p| {
                [
                    p[0] as f32 / 255.0,
                    p[1] as f32 / 255.0,
                    p[2] as f32 / 255.0,
                    1.0,
                ]
            })
            .collect(),
    }
}

#[test]
fn every_volume_has_an_example_scene() {
    let data = manifest().join("../shared/data");
    for entry in std::fs::read_dir(&data).expect("../shared/data") {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "nrrd") {
            let stem = path.file_stem().unwrap().to_str().unwrap().to_string();
            assert!(
                SCENES.iter().any(|(name, ..)| *name == stem),
                "{} has no example scene",
                path.display()
            );
        }
    }
}

#[test]
fn examples_match_their_golden_images() {
    let gpu = common::gpu();
    let bless = std::env::var_os("VOXCAST_BLESS").is_some_and(|v| v == "1");
    let golden_dir = manifest().join("tests/golden");
    let out_dir = manifest().join("target/golden");
    let mut failures = Vec::new();
    for &(name, min_ssim, max_rmse) in SCENES {
        let scene = example(name);
        let frame = gpu::raycast::render(&gpu, &scene).unwrap();
        common::assert_no_validation_errors(&gpu);
        let golden_path = golden_dir.join(format!("{name}.png"));
        if bless {
            std::fs::create_dir_all(&golden_dir).unwrap();
            frame.image.save_png(&golden_path).unwrap();
            println!("blessed {}", golden_path.display());
            continue;
        }
        let Some(golden) = load_png(&golden_path) else {
            failures.push(format!(
                "{name}: no golden image at {} (VOXCAST_BLESS=1 writes it)",
                golden_path.display()
            ));
            continue;
        };
        let actual = quantised(&frame.image);
        let error = image_error(&actual, &golden).unwrap();
        println!(
            "{name}: SSIM {:.5} (min {min_ssim}), RMSE {:.2e} (max {max_rmse})",
            error.ssim, error.rmse
        );
        if error.ssim < min_ssim || error.rmse > max_rmse {
            std::fs::create_dir_all(&out_dir).unwrap();
            let actual_path = out_dir.join(format!("{name}-actual.png"));
            let diff_path = out_dir.join(format!("{name}-difference.png"));
            frame.image.save_png(&actual_path).unwrap();
            heat_map(&actual, &golden, 0.1).save(&diff_path).unwrap();
            failures.push(format!(
                "{name}: SSIM {:.4} (min {min_ssim}), RMSE {:.4} (max {max_rmse}); see {} and {}",
                error.ssim,
                error.rmse,
                actual_path.display(),
                diff_path.display()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The foundation's GPU-CPU bounds hold on the real data too (early
/// termination off, as in the foundation's matrix: a threshold can stop two
/// rays a segment apart on a 1-ulp difference).
#[test]
fn examples_render_alike_on_gpu_and_cpu() {
    let gpu = common::gpu();
    let bound = bounds::gpu_against_cpu(&gpu);
    let mut failures = Vec::new();
    for &(name, ..) in SCENES {
        let mut scene = example(name);
        scene.camera.width = 64;
        scene.camera.height = 64;
        scene.sampling.termination = Sampling::NO_TERMINATION;
        let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
        common::assert_no_validation_errors(&gpu);
        let on_cpu = cpu::render::<f32>(&scene).unwrap();
        let diff = difference(&on_gpu.image, &on_cpu.image).unwrap();
        println!("{name}: max {:.2e}, mean {:.2e}", diff.max(), diff.mean());
        if !bound.admits(&diff) {
            failures.push(format!("{name}: {diff:?}"));
        }
        if on_gpu.sample_counts != on_cpu.sample_counts {
            failures.push(format!("{name}: sample counts differ"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The thresholds are tight enough to catch real changes: the view panned by
/// two pixels, or the window moved by 2% of its width, fails every one of them.
#[test]
fn golden_thresholds_catch_small_changes() {
    let gpu = common::gpu();
    for &(name, min_ssim, max_rmse) in SCENES {
        let scene = example(name);
        let golden = quantised(&gpu::raycast::render(&gpu, &scene).unwrap().image);
        let mut panned = scene.clone();
        let camera = &mut panned.camera;
        let distance = (camera.target - camera.eye).length();
        let pixel =
            2.0 * (0.5 * camera.fov_y_degrees.to_radians()).tan() * distance / camera.height as f32;
        let shift = camera.basis().right.normalize() * (2.0 * pixel);
        camera.eye += shift;
        camera.target += shift;
        let mut windowed = scene.clone();
        let [lo, hi] = windowed.transfer.window;
        windowed.transfer.window = [lo + 0.02 * (hi - lo), hi + 0.02 * (hi - lo)];
        for (change, changed) in [("panned 2 pixels", panned), ("window moved 2%", windowed)] {
            let image = quantised(&gpu::raycast::render(&gpu, &changed).unwrap().image);
            let error = image_error(&image, &golden).unwrap();
            println!(
                "{name} {change}: SSIM {:.4}, RMSE {:.4}",
                error.ssim, error.rmse
            );
            assert!(
                error.ssim < min_ssim || error.rmse > max_rmse,
                "{name} {change} passes the golden thresholds: {error:?}"
            );
        }
    }
    common::assert_no_validation_errors(&gpu);
}
