//! Adaptive sampling (`--oversample auto:E`, src/adaptive.rs): a grid of one
//! level renders uniform N bit for bit; GPU = CPU across corrections,
//! projections, voxel types and features; no ray at a seam between bricks
//! of different N is brighter or darker than its neighbour by more than the
//! error target; what it refuses.

use voxcast::adaptive::{self, LEVELS};
use voxcast::camera::Camera;
use voxcast::compare::FrameComparison;
use voxcast::cpu;
use voxcast::gpu;
use voxcast::gpu_check::matrix;
use voxcast::gradient_opacity::GradientOpacity;
use voxcast::image::Image;
use voxcast::scene_file::{Defaults, SceneFile};
use voxcast::transfer::{ControlPoint, TransferFunction};
use voxcast::volume::{Volume, Voxels};
use voxcast::{Correction, Projection, Sampling, Scene, VoxelType};

use crate::common::{self, bounds};

/// `scene` with adaptive sampling for the error target `error`.
fn auto(scene: &Scene, error: f32) -> Scene {
    let mut s = scene.clone();
    (s.sampling.oversample, s.sampling.adaptive) = Sampling::auto(error).unwrap();
    s
}

/// How many of `scene`'s occupied bricks take each level.
fn level_counts(scene: &Scene) -> [usize; LEVELS] {
    adaptive::bricks_per_level(scene).unwrap()
}

/// With every occupied brick at one level, adaptive sampling is uniform N =
/// 2^level: the same sample positions (the step d0 / 2^level is exact), the
/// same corrections, the same image and sample counts, on the CPU and the
/// GPU. A tiny target puts every brick at the cap; a large one, under a
/// faint transfer function, at N = 1.
#[test]
fn one_level_renders_uniform_n() {
    let gpu = common::gpu();
    let faint = TransferFunction::new(
        vec![
            ControlPoint {
                x: 0.0,
                rgba: [0.2, 0.4, 0.9, 0.0],
            },
            ControlPoint {
                x: 1.0,
                rgba: [0.9, 0.5, 0.1, 0.05],
            },
        ],
        [0.0, 1.0],
    )
    .unwrap();
    for projection in [Projection::Orthographic, Projection::Perspective] {
        for correction in [Correction::Table, Correction::Pow, Correction::Polyfit] {
            let base = common::scene(VoxelType::F32, projection, 1, correction);
            let mut faint_base = base.clone();
            faint_base.transfer = faint.clone();
            faint_base.transfer.window = base.transfer.window;
            for (scene, error, n) in [(&base, 1e-6, 8u32), (&faint_base, 0.5, 1)] {
                let adaptive = auto(scene, error);
                let level = n.trailing_zeros() as usize;
                let counts = level_counts(&adaptive);
                let occupied: usize = counts.iter().sum();
                assert!(occupied > 0 && counts[level] == occupied, "{counts:?}");
                let mut uniform = scene.clone();
                uniform.sampling.oversample = n;
                let label = format!("{projection:?} {correction} x{n}");
                let (a, u) = (
                    cpu::render::<f32>(&adaptive).unwrap(),
                    cpu::render::<f32>(&uniform).unwrap(),
                );
                assert_eq!(a.image, u.image, "CPU {label}");
                assert_eq!(a.sample_counts, u.sample_counts, "CPU {label}");
                let (a, u) = (
                    gpu::raycast::render(&gpu, &adaptive).unwrap(),
                    gpu::raycast::render(&gpu, &uniform).unwrap(),
                );
                bounds::assert_same_image_across_modules(&gpu, &a.image, &u.image, &label);
            }
        }
    }
    common::assert_no_validation_errors(&gpu);
}

/// GPU = CPU for adaptive sampling under a target that mixes levels:
/// every correction it takes, both projections, every voxel type; lit, with
/// jitter, a cut, gradient opacity and compact segments.
#[test]
fn gpu_matches_cpu() {
    let gpu = common::gpu();
    let bound = bounds::frame_bound(&gpu);
    let error = matrix::ADAPTIVE_TARGET;
    let mixed = auto(
        &common::scene(
            VoxelType::F32,
            Projection::Perspective,
            1,
            Correction::Table,
        ),
        error,
    );
    let counts = level_counts(&mixed);
    assert!(counts.iter().filter(|&&c| c > 0).count() >= 2, "{counts:?}");
    // The check's cases (every voxel type, projection and correction it
    // takes), with early termination.
    let mut cases = matrix::adaptive_cases(false);
    for (_, scene) in &mut cases {
        scene.sampling.termination = 0.99;
    }
    let base = common::scene(VoxelType::U16, Projection::Perspective, 1, Correction::Pow);
    let mut lit = auto(&base, error);
    lit.lighting = Some(Default::default());
    cases.push(("lit".into(), lit.clone()));
    let mut featured = lit;
    featured.sampling.jitter = Some(7);
    featured.sampling.cutaway.crop = Some([[2.0, 29.0], [0.0, 31.0], [5.0, 31.0]]);
    let full = featured.volume.voxel_type().normalisation();
    let ramp = vec![[0.0, 0.2], [0.1 * full, 1.0]];
    featured.transfer.gradient_opacity = Some(GradientOpacity::new(ramp).unwrap());
    cases.push(("jitter, crop, gradient opacity".into(), featured));
    let mut worst = (0.0f64, String::new());
    for (label, scene) in &cases {
        let on_gpu = gpu::raycast::render(&gpu, scene).unwrap();
        let on_cpu = cpu::render::<f32>(scene).unwrap();
        let c = FrameComparison::of(&on_gpu, &on_cpu).unwrap();
        bound.check(&c).unwrap_or_else(|e| panic!("{label}: {e}"));
        let largest = c.matched.max_abs.into_iter().fold(0.0, f64::max);
        if largest >= worst.0 {
            worst = (largest, label.clone());
        }
    }
    eprintln!(
        "adaptive, {} cases: worst max |difference| {:.2e} ({})",
        cases.len(),
        worst.0,
        worst.1
    );
    // Compact segments composite the same image (a per-segment method).
    let scene = &cases
        .iter()
        .find(|(l, _)| l.ends_with("polyfit"))
        .unwrap()
        .1;
    let tuning = gpu::raycast::Tuning {
        compact_segments: Some(true),
        ..Default::default()
    };
    let compact = gpu::raycast::PreparedScene::with_tuning(&gpu, scene, tuning)
        .unwrap()
        .frame(&gpu)
        .unwrap();
    let on_cpu = cpu::render::<f32>(scene).unwrap();
    let c = FrameComparison::of(&compact, &on_cpu).unwrap();
    bound.check(&c).unwrap_or_else(|e| panic!("compact: {e}"));
    common::assert_no_validation_errors(&gpu);
}

/// A slab whose value oscillates along z more and more steeply with x, so
/// that bricks further along x take more samples; seen along z (all but:
/// the orbit's up is z), each ray keeps one column of bricks, and
/// neighbouring columns of different N meet at seams (planes x = const).
fn graded_slab() -> Scene {
    let dims = [48u32, 12, 48];
    let mut voxels = Vec::with_capacity((dims[0] * dims[1] * dims[2]) as usize);
    for z in 0..dims[2] {
        for _y in 0..dims[1] {
            for x in 0..dims[0] {
                let steepness = x as f32 / dims[0] as f32;
                let phase = z as f32 * (0.15 + 0.6 * steepness);
                voxels.push(0.5 + 0.45 * phase.sin() * steepness);
            }
        }
    }
    let volume = Volume::new(dims, [1.0; 3], Voxels::F32(voxels.into())).unwrap();
    let transfer = TransferFunction::preset("ramp", [0.0, 1.0]).unwrap();
    seen_along_z(volume, transfer, 96)
}

/// `volume` under `transfer`, seen along z (all but: the orbit's up is z)
/// at `size` x `size` orthographic rays, `table` without early termination.
fn seen_along_z(volume: Volume, transfer: TransferFunction, size: u32) -> Scene {
    let camera = Camera::orbit(
        volume.extent(),
        0.0,
        89.9,
        Projection::Orthographic,
        size,
        size,
    );
    Scene {
        transfer,
        camera,
        volume,
        sampling: Sampling {
            correction: Correction::Table,
            termination: Sampling::NO_TERMINATION,
            ..Sampling::default()
        },
        lighting: None,
    }
}

/// The converged reference of `scene`: the CPU in f64, `pow` at N = 64.
fn converged(scene: &Scene) -> Image {
    let mut s = scene.clone();
    s.sampling.oversample = 64;
    s.sampling.correction = Correction::Pow;
    cpu::render::<f64>(&s).unwrap().image
}

/// At a seam between bricks of different N no ray is brighter or darker
/// than its neighbour across it by more than the error target, beyond what
/// the image itself changes there: the error against the converged
/// reference (f64, N = 64) of two neighbouring rays differs by at most E.
/// The seams are found where neighbouring rays (to the right and below:
/// the slab's x runs down the image) both took samples, different numbers
/// of them; the test needs some.
#[test]
fn seams_stay_within_the_target() {
    let base = graded_slab();
    let reference = converged(&base);
    for error in [0.002f32, 0.01, 0.05] {
        let scene = auto(&base, error);
        let counts = level_counts(&scene);
        assert!(counts.iter().filter(|&&c| c > 0).count() >= 2, "{counts:?}");
        let frame = cpu::render::<f32>(&scene).unwrap();
        let [w, h] = [scene.camera.width as usize, scene.camera.height as usize];
        let err =
            |i: usize, c: usize| frame.image.pixels[i][c] as f64 - reference.pixels[i][c] as f64;
        let (mut seams, mut worst) = (0, 0.0f64);
        // Each pixel and its neighbours to the right and below.
        let pairs = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .flat_map(|(x, y)| {
                let i = y * w + x;
                let right = (x + 1 < w).then_some((i, i + 1));
                let below = (y + 1 < h).then_some((i, i + w));
                right.into_iter().chain(below)
            });
        for (i, j) in pairs {
            let (a, b) = (frame.sample_counts[i], frame.sample_counts[j]);
            if a == 0 || b == 0 || a.abs_diff(b) <= 2 {
                continue; // not a seam: the silhouette, or the same N (counts within rounding)
            }
            seams += 1;
            for c in 0..4 {
                worst = worst.max((err(i, c) - err(j, c)).abs());
            }
        }
        eprintln!("auto:{error}: {seams} seams, largest step {worst:.2e}, bricks {counts:?}");
        assert!(seams >= 16, "auto:{error}: {seams} seams"); // a seam crosses the slab's footprint, 16 pixels wide
        assert!(
            worst <= error as f64,
            "auto:{error}: a seam's step {worst:e}"
        );
    }
}

/// A column whose value rises linearly along z, seen along z, under a
/// transfer function whose opacity rises steeply, falls slowly over most of
/// the column, then steeply to 0: the steep parts' bricks take N = 8 (and
/// 4), the slow part's N = 1, so every ray crosses seams inside matter where
/// the extinction differs at the two ends of a level's run, and enters and
/// leaves in empty space.
fn rising_column() -> Scene {
    let dims = [8u32, 8, 64];
    let mut voxels = Vec::with_capacity((dims[0] * dims[1] * dims[2]) as usize);
    for z in 0..dims[2] {
        voxels.extend(std::iter::repeat_n(z as f32 / (dims[2] - 1) as f32, 64));
    }
    let volume = Volume::new(dims, [1.0; 3], Voxels::F32(voxels.into())).unwrap();
    let point = |x: f32, a: f32| ControlPoint {
        x,
        rgba: [x, 0.5, 1.0 - x, a],
    };
    let points = vec![
        point(0.0, 0.0),
        point(0.1, 0.0),
        point(0.2, 0.05),
        point(0.8, 0.02),
        point(0.85, 0.0),
        point(1.0, 0.0),
    ];
    let transfer = TransferFunction::new(points, [0.0, 1.0]).unwrap();
    seen_along_z(volume, transfer, 64)
}

/// Along a ray that crosses seams inside matter, adaptive sampling stays a
/// second-order sum: a seam's first sample takes the trapezoid rule's
/// weight, so the first-order terms still cancel between the ray's empty
/// ends. Its error against the converged reference is then of uniform x1's
/// order: at most 4x it, since what is left are second-order terms at a
/// handful of seams and of the transfer function's knots, each of at most
/// the coarser step's (x1's) size; measured, 1.7x. A left Riemann sum across
/// the seams (each first sample weighted 1 / N) leaves (h_a - h_b) / 2 sigma
/// per seam, a first-order error: 67x x1's here. For `table` and `pow`, on
/// the CPU and the GPU.
#[test]
fn seams_along_a_ray_stay_second_order() {
    let gpu = common::gpu();
    let bound = bounds::frame_bound(&gpu);
    let base = rising_column();
    let reference = converged(&base);
    let rmse = |image: &Image| {
        let pairs = image.pixels.iter().zip(&reference.pixels);
        let squares: f64 = pairs
            .flat_map(|(a, b)| (0..4).map(move |c| (a[c] as f64 - b[c] as f64).powi(2)))
            .sum();
        (squares / (4 * image.pixels.len()) as f64).sqrt()
    };
    for correction in [Correction::Table, Correction::Pow] {
        let mut scene = auto(&base, 0.0005);
        scene.sampling.correction = correction;
        let counts = level_counts(&scene);
        assert!(counts.iter().filter(|&&c| c > 0).count() >= 3, "{counts:?}");
        let mut x1 = base.clone();
        (x1.sampling.oversample, x1.sampling.correction) = (1, correction);
        let on_cpu = cpu::render::<f32>(&scene).unwrap();
        let (adaptive, uniform) = (
            rmse(&on_cpu.image),
            rmse(&cpu::render::<f32>(&x1).unwrap().image),
        );
        eprintln!(
            "{correction}: auto:0.0005 RMSE {adaptive:.3e}, x1 {uniform:.3e}, bricks {counts:?}"
        );
        assert!(
            adaptive <= 4.0 * uniform,
            "{correction}: auto {adaptive:e} against x1 {uniform:e}"
        );
        let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
        let c = FrameComparison::of(&on_gpu, &on_cpu).unwrap();
        bound
            .check(&c)
            .unwrap_or_else(|e| panic!("{correction}: {e}"));
    }
    common::assert_no_validation_errors(&gpu);
}

/// What adaptive sampling refuses, with messages that say why: a bad
/// target, pre-integration, the projections, a fixed N beside it, bricks,
/// fit-error.
#[test]
fn refusals_say_why() {
    let parse = |text: &str| SceneFile::parse(text).and_then(|f| f.build(Defaults::RENDER));
    for (text, message) in [
        ("[sampling]\noversample = \"auto:0\"\n", "outside (0, 1)"),
        ("[sampling]\noversample = \"auto:1.5\"\n", "outside (0, 1)"),
        ("[sampling]\noversample = \"auto:nan\"\n", "outside (0, 1)"),
        (
            "[sampling]\noversample = \"auto:x\"\n",
            "auto:E takes an error target",
        ),
        ("[sampling]\noversample = \"five\"\n", "neither N"),
        (
            "[sampling]\noversample = \"auto:0.01\"\ncorrection = \"preintegrated\"\n",
            "preintegrated",
        ),
        (
            "[sampling]\noversample = \"auto:0.01\"\nblend = \"maximum\"\ncorrection = \"none\"\n",
            "projection takes a fixed N",
        ),
    ] {
        let error = parse(text)
            .err()
            .unwrap_or_else(|| panic!("{text} was accepted"));
        assert!(error.to_string().contains(message), "{text}: {error}");
    }
    let mut scene = auto(
        &common::scene(VoxelType::U8, Projection::Perspective, 1, Correction::Table),
        0.01,
    );
    scene.sampling.oversample = 5;
    let error = scene.validate().unwrap_err().to_string();
    assert!(error.contains("N up to 8"), "{error}");
    let scene = auto(&scene, 0.01);
    let error = scene.settings().check_bricks().unwrap_err().to_string();
    assert!(error.contains("fits one device"), "{error}");
    let error = voxcast::fit_error::fit_error(&scene)
        .unwrap_err()
        .to_string();
    assert!(error.contains("one N"), "{error}");
}

/// The command line takes `--oversample auto:E` and reports it: the
/// settings' `oversample` is the largest N and `auto_error` the target; a
/// malformed target or one outside (0, 1) is an error message and a
/// non-zero exit (2 where the flag's parser refuses it, 1 where the scene does).
#[test]
fn the_command_line_takes_and_reports_a_target() {
    let out = common::files::scratch_dir("adaptive-cli").join("auto.png");
    let run = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_voxcast"))
            .args(args)
            .output()
            .unwrap()
    };
    let path = out.to_str().unwrap();
    let rendered = run(&[
        "render",
        "--size",
        "32x24",
        "--oversample",
        "auto:0.05",
        "--json",
        "--out",
        path,
    ]);
    let stderr = String::from_utf8_lossy(&rendered.stderr);
    assert!(rendered.status.success(), "{stderr}");
    let json: serde_json::Value = serde_json::from_slice(&rendered.stdout).unwrap();
    assert_eq!(json["settings"]["oversample"], 8, "{json}");
    assert!(
        (json["settings"]["auto_error"].as_f64().unwrap() - 0.05).abs() < 1e-6,
        "{json}"
    );
    for bad in ["auto:", "auto:-1", "eight"] {
        let refused = run(&["render", "--oversample", bad, "--out", path]);
        let stderr = String::from_utf8_lossy(&refused.stderr);
        assert!(
            matches!(refused.status.code(), Some(1 | 2)),
            "{bad}: {stderr}"
        );
        assert!(
            stderr.contains("auto:E") || stderr.contains("outside (0, 1)"),
            "{bad}: {stderr}"
        );
    }
}
