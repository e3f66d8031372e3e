//! The example scenes (examples/scenes/*.toml), one per volume in
//! ../shared/data: each renders on the GPU like its committed golden image
//! (tests/golden/*.png) and agrees with the CPU reference.
//!
//! On a golden mismatch the test writes `target/golden/NAME-actual.png` and
//! `NAME-difference.png` (|difference| x 10). `VOXCAST_BLESS=1 cargo test
//! --test integration examples::` rewrites the goldens from this machine's
//! renders: look at them before committing.

use std::path::Path;

use crate::common::{self, bounds};
use voxcast::compare::FrameComparison;
use voxcast::gpu_check::goldens::{self, quantised, SCENES};
use voxcast::metrics::image_error;
use voxcast::study::heat_map;
use voxcast::{cpu, gpu, Image, Sampling, Scene};

/// An example scene at the golden size.
fn example(name: &str) -> Scene {
    goldens::example(name).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn load_png(path: &Path) -> Option<Image> {
    goldens::load_png(path).ok()
}

#[test]
fn every_volume_has_an_example_scene() {
    let data = goldens::repository("../shared/data");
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
    let golden_dir = goldens::repository("tests/golden");
    let out_dir = goldens::repository("target/golden");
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
    let bound = bounds::frame_bound(&gpu);
    let mut failures = Vec::new();
    for &(name, ..) in SCENES {
        let mut scene = example(name);
        scene.camera.width = 64;
        scene.camera.height = 64;
        scene.sampling.termination = Sampling::NO_TERMINATION;
        let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
        common::assert_no_validation_errors(&gpu);
        let on_cpu = cpu::render::<f32>(&scene).unwrap();
        let compared = FrameComparison::of(&on_gpu, &on_cpu).unwrap();
        let diff = compared.matched;
        println!("{name}: max {:.2e}, mean {:.2e}", diff.max(), diff.mean());
        if let Err(e) = bound.check(&compared) {
            failures.push(format!("{name}: {e}"));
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
