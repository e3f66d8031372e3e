//! Depth images (`--out-depth`, DEPTH): GPU = CPU, the invariants that
//! tie a depth to its pixel's opacity, thresholds from small to 1, and the
//! flags that cannot take one.

use std::process::Command;

use crate::common;
use voxcast::gpu::raycast::{PreparedScene, Tuning};
use voxcast::{cpu, Correction, Projection, Scene, VoxelType};

fn gpu_depths(gpu: &voxcast::gpu::Gpu, scene: &Scene) -> (Vec<[f32; 4]>, Vec<f32>) {
    let tuning = Tuning {
        depth: true,
        ..Default::default()
    };
    let frame = PreparedScene::with_tuning(gpu, scene, tuning)
        .unwrap()
        .frame(gpu)
        .unwrap();
    (
        frame.image.pixels,
        frame.depths.expect("depths were asked for"),
    )
}

/// Every correction's depth on the GPU is the CPU's: the same pixels reach
/// the threshold, at the same sample but where the two opacities straddle
/// it (at most 0.5% of a frame's pixels, a sample step apart); and a depth
/// is finite exactly where the pixel's final opacity reaches the threshold.
#[test]
fn depths_match_the_cpu_and_the_opacity() {
    let gpu = common::gpu();
    let mut failures = Vec::new();
    for correction in [Correction::None, Correction::Pow, Correction::Polyfit] {
        for projection in [Projection::Orthographic, Projection::Perspective] {
            for (n, threshold) in [(1, 0.5), (5, 0.5), (16, 0.5), (5, 0.05), (5, 0.9)] {
                let mut scene = common::scene(VoxelType::U8, projection, n, correction);
                scene.sampling.depth_threshold = threshold;
                let label = format!("{} {projection:?} x{n} at {threshold}", correction.name());
                let (pixels, on_gpu) = gpu_depths(&gpu, &scene);
                common::assert_no_validation_errors(&gpu);
                let (frame, on_cpu) = cpu::render_with_depths::<f32>(&scene).unwrap();
                let step = scene.volume.grid().unit_step() / n as f32;
                let mut straddling = 0;
                for (i, (g, c)) in on_gpu.iter().zip(&on_cpu).enumerate() {
                    if g != c {
                        let one_step =
                            g.is_finite() && c.is_finite() && (g - c).abs() <= step * 1.001;
                        let at_threshold = (pixels[i][3] - threshold).abs() < 1e-5
                            || (frame.image.pixels[i][3] - threshold).abs() < 1e-5;
                        if one_step || at_threshold {
                            straddling += 1;
                        } else {
                            failures.push(format!(
                                "{label}: pixel {i}: {g} on the GPU, {c} on the CPU"
                            ));
                        }
                    }
                }
                if straddling * 200 > on_gpu.len() {
                    failures.push(format!(
                        "{label}: {straddling} pixels straddle the threshold"
                    ));
                }
                for (p, d) in frame.image.pixels.iter().zip(&on_cpu) {
                    if d.is_finite() != (p[3] >= threshold) {
                        failures.push(format!("{label}: opacity {} with depth {d}", p[3]));
                        break;
                    }
                }
                assert!(
                    on_cpu.iter().any(|d| d.is_finite()),
                    "{label}: no depth at all"
                );
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A lower threshold is reached first: depths grow with it, pixel by pixel
/// (+inf the largest); at 1 no ray of the test scene reaches it.
#[test]
fn depths_grow_with_the_threshold() {
    let mut previous: Option<Vec<f32>> = None;
    for threshold in [1e-6, 0.2, 0.5, 0.8, 1.0] {
        let mut scene = common::scene(
            VoxelType::F32,
            Projection::Perspective,
            5,
            Correction::Polyfit,
        );
        scene.sampling.depth_threshold = threshold;
        let (_, depths) = cpu::render_with_depths::<f32>(&scene).unwrap();
        if let Some(before) = &previous {
            assert!(
                before.iter().zip(&depths).all(|(a, b)| a <= b),
                "not monotone at {threshold}"
            );
        }
        if threshold == 1.0 {
            assert!(depths.iter().all(|d| d.is_infinite()), "opacity 1 reached");
        }
        previous = Some(depths);
    }
}

/// Through the binary: the .npy holds height x width float32 depths, the
/// ones the library gives; bad thresholds and flags that cannot take a
/// depth end with a message and exit 1.
#[test]
fn out_depth_writes_the_depths_and_refuses_what_cannot_take_one() {
    let dir = common::files::scratch_dir("depth");
    let npy = dir.join("depth.npy");
    let run = |flags: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_voxcast"))
            .args(["render", "--size", "24x16", "--out"])
            .arg(dir.join("depth.png"))
            .args(flags)
            .output()
            .unwrap()
    };
    let out = run(&["--out-depth", npy.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&npy).unwrap();
    let file = npyz::NpyFile::new(&bytes[..]).unwrap();
    assert_eq!(file.shape(), &[16, 24]);
    let depths: Vec<f32> = file.into_vec().unwrap();
    assert!(depths.iter().any(|d| d.is_finite()) && depths.iter().any(|d| d.is_infinite()));
    let cases: [(&[&str], &str); 6] = [
        (&["--depth-threshold", "0"], "outside (0, 1]"),
        (&["--depth-threshold", "1.5"], "outside (0, 1]"),
        (&["--blend", "maximum"], "composites nothing"),
        (&["--probe"], "--out-depth"),
        (&["--memory-budget", "64MiB"], "--out-depth"),
        (&["--orbit", "2"], "--out-depth"),
    ];
    for (flags, words) in cases {
        let _ = std::fs::remove_file(&npy);
        let out = run(&[flags, &["--out-depth", npy.to_str().unwrap()]].concat());
        let message = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{flags:?}: {message}");
        assert!(message.contains(words), "{flags:?}: {message}");
        assert!(!npy.exists(), "{flags:?} wrote a depth image");
    }
}

/// Only a frame that asks for depths compiles the depth code (`take_depth`
/// and binding 9's stores); the image's module is otherwise the same.
#[test]
fn only_depth_frames_compile_the_depth_code() {
    use voxcast::shader::{inventory, raycast};
    let scene = common::scene(
        VoxelType::U8,
        Projection::Perspective,
        5,
        Correction::Polyfit,
    );
    let plain = voxcast::gpu::raycast::variant(&scene);
    let with_depth = voxcast::shader::RaycastVariant {
        depth: true,
        ..plain
    };
    let has = |variant, f: &str| {
        let found = inventory(&raycast(variant).unwrap());
        found.functions.iter().any(|g| g == f)
    };
    assert!(has(with_depth, "take_depth"));
    assert!(!has(plain, "take_depth"));
}
