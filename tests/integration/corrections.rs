//! What the corrections must do to whole images, on the CPU and the GPU.

use crate::common;
use crate::common::bounds::QUADRATIC_FIT_F32;
use voxcast::metrics::difference;
use voxcast::{cpu, gpu, Correction, Projection, Sampling, VoxelType};

/// The exact root against the unit image's opacity, both rendered in f64 (the
/// pixels are f32): the root stops at |dp| < 1e-12; measured on the 32^3
/// scene: mean 4e-9 and max 4.5e-7 at N = 5 (segments whose root is
/// ill-conditioned), 0 at N = 2 and 16. The bound leaves 2x over the worst.
const EXACT_OPACITY: f64 = 1e-6;

/// N = 1: every correction of samples is the identity, so every image is
/// the `none` image, bit for bit, on the CPU and on the GPU (pre-integration
/// composites intervals, not samples: `preintegrated_differs_from_none_at_n1`).
#[test]
fn at_n1_every_correction_gives_the_none_image() {
    let gpu = common::gpu();
    for projection in [Projection::Orthographic, Projection::Perspective] {
        let none = common::scene(VoxelType::F32, projection, 1, Correction::None);
        let cpu_none = cpu::render::<f32>(&none).unwrap().image;
        let cpu64_none = cpu::render::<f64>(&none).unwrap().image;
        let gpu_none = gpu::raycast::render(&gpu, &none).unwrap().image;
        let identities = Correction::ALL
            .into_iter()
            .filter(|c| c.is_identity_at_unit_sampling());
        for correction in identities {
            let scene = common::scene(VoxelType::F32, projection, 1, correction);
            assert_eq!(
                cpu::render::<f32>(&scene).unwrap().image,
                cpu_none,
                "CPU {correction}"
            );
            assert_eq!(
                cpu::render::<f64>(&scene).unwrap().image,
                cpu64_none,
                "CPU f64 {correction}"
            );
            assert_eq!(
                gpu::raycast::render(&gpu, &scene).unwrap().image,
                gpu_none,
                "GPU {correction}"
            );
        }
    }
    common::assert_no_validation_errors(&gpu);
}

/// N = 2: F is quadratic, so the fit is exact and polyfit equals exact.
#[test]
fn at_n2_polyfit_equals_exact() {
    let gpu = common::gpu();
    for projection in [Projection::Orthographic, Projection::Perspective] {
        let fit = common::scene(VoxelType::F32, projection, 2, Correction::Polyfit);
        let exact = common::scene(VoxelType::F32, projection, 2, Correction::Exact);
        let cpu_diff = difference(
            &cpu::render::<f32>(&fit).unwrap().image,
            &cpu::render::<f32>(&exact).unwrap().image,
        )
        .unwrap();
        let gpu_diff = difference(
            &gpu::raycast::render(&gpu, &fit).unwrap().image,
            &gpu::raycast::render(&gpu, &exact).unwrap().image,
        )
        .unwrap();
        println!(
            "{projection:?}: CPU {:.3e}, GPU {:.3e}",
            cpu_diff.max(),
            gpu_diff.max()
        );
        assert!(cpu_diff.max() <= QUADRATIC_FIT_F32, "CPU {cpu_diff:?}");
        assert!(gpu_diff.max() <= QUADRATIC_FIT_F32, "GPU {gpu_diff:?}");
    }
    common::assert_no_validation_errors(&gpu);
}

/// The segment structure: with early termination off, a ray takes its unit
/// samples at N = 1 and N samples per voxel length, with a partial last
/// segment: (K - 1) N + 1 <= samples(N) <= K N for K unit samples.
#[test]
fn oversampled_rays_take_n_samples_per_unit_sample() {
    let mut unit = common::scene(VoxelType::F32, Projection::Perspective, 1, Correction::None);
    unit.sampling.termination = Sampling::NO_TERMINATION;
    let k = cpu::render::<f32>(&unit).unwrap().sample_counts;
    for n in [2u32, 3, 5, 16] {
        let mut scene = unit.clone();
        scene.sampling.oversample = n;
        let counts = cpu::render::<f32>(&scene).unwrap().sample_counts;
        for (pixel, (&s, &k)) in counts.iter().zip(&k).enumerate() {
            if k == 0 {
                assert_eq!(s, 0, "pixel {pixel} misses at N = 1 but not at N = {n}");
            } else {
                assert!(
                    (k - 1) * n < s && s <= k * n,
                    "pixel {pixel}: {s} samples at N = {n}, {k} at N = 1"
                );
            }
        }
    }
}

/// Oversampling with a correction stays close to the unit-sampling image it
/// corrects towards; without one it over-composites (the image gets more opaque).
#[test]
fn corrections_stay_near_the_unit_image_and_none_does_not() {
    let unit = cpu::render::<f64>(&common::scene(
        VoxelType::F32,
        Projection::Perspective,
        1,
        Correction::None,
    ))
    .unwrap()
    .image;
    let error = |correction| {
        let scene = common::scene(VoxelType::F32, Projection::Perspective, 5, correction);
        difference(&cpu::render::<f64>(&scene).unwrap().image, &unit)
            .unwrap()
            .mean_abs[3]
    };
    let none = error(Correction::None);
    for correction in [
        Correction::Pow,
        Correction::Table,
        Correction::Polyfit,
        Correction::Exact,
    ] {
        let e = error(correction);
        println!("{correction}: mean |alpha - alpha_unit| = {e:.4}; none: {none:.4}");
        assert!(e < none / 3.0, "{correction}: {e} vs none {none}");
    }
}

/// The paper's target: with the exact root, every segment composites to the
/// unit sample's opacity, so the image's accumulated opacity is the
/// unit-sampling image's (f64, early termination off).
#[test]
fn exact_reproduces_the_unit_images_opacity() {
    let mut unit = common::scene(VoxelType::F32, Projection::Perspective, 1, Correction::None);
    unit.sampling.termination = Sampling::NO_TERMINATION;
    let unit_image = cpu::render::<f64>(&unit).unwrap().image;
    for n in [2, 5, 16] {
        let mut scene = unit.clone();
        scene.sampling.oversample = n;
        scene.sampling.correction = Correction::Exact;
        let image = cpu::render::<f64>(&scene).unwrap().image;
        let d = difference(&image, &unit_image).unwrap();
        println!(
            "N = {n}: mean |alpha - alpha_unit| = {:.1e}, max {:.1e}",
            d.mean_abs[3], d.max_abs[3]
        );
        assert!(d.max_abs[3] < EXACT_OPACITY, "N = {n}: {d:?}");
    }
}

/// The paper's target on a front surface, along one ray: a volume whose
/// value rises linearly along the ray, opacity rising with it and colour
/// going from red (low values) to blue (high). Each segment's unit sample is
/// its least opaque, so `exact` composites the unit image's opacity exactly,
/// but hands it to the segment's later, bluer samples: its colour is biased
/// towards blue against both the unit image and the converged one, where pow
/// stays close to the converged image.
#[test]
fn on_a_rising_edge_exact_keeps_the_unit_opacity_but_shifts_the_colour() {
    use voxcast::transfer::{ControlPoint, TransferFunction};
    use voxcast::{Camera, Scene, Volume, Voxels};
    let n = 16u32;
    let values = (0..n * 4 * 4)
        .map(|i| (i % n) as f32 / (n - 1) as f32)
        .collect();
    let volume = Volume::new([n, 4, 4], [1.0; 3], Voxels::F32(values)).unwrap();
    let transfer = TransferFunction::new(
        vec![
            ControlPoint {
                x: 0.0,
                rgba: [1.0, 0.0, 0.0, 0.0],
            },
            ControlPoint {
                x: 1.0,
                rgba: [0.0, 0.0, 1.0, 0.6],
            },
        ],
        [0.0, 1.0],
    )
    .unwrap();
    // Looking along +x through the middle of the box: the ray enters at value 0.
    let camera = Camera::orbit(volume.extent(), 180.0, 0.0, Projection::Orthographic, 1, 1);
    let render = |oversample, correction| {
        let scene = Scene {
            volume: volume.clone(),
            transfer: transfer.clone(),
            camera: camera.clone(),
            sampling: Sampling {
                oversample,
                adaptive: None,
                correction,
                termination: Sampling::NO_TERMINATION,
                jitter: None,
                skip_empty: true,
                interpolation: Default::default(),
                blend: Default::default(),
                depth_threshold: Sampling::DEFAULT_DEPTH_THRESHOLD,
                cutaway: Default::default(),
            },
            lighting: None,
        };
        cpu::render::<f64>(&scene).unwrap().image.pixels[0]
    };
    let unit = render(1, Correction::None);
    let exact = render(5, Correction::Exact);
    let pow = render(5, Correction::Pow);
    let converged = render(512, Correction::Pow);
    let blue_share = |p: [f32; 4]| p[2] / (p[0] + p[2]);
    println!("unit {unit:?}\nexact {exact:?}\npow {pow:?}\nconverged {converged:?}");
    println!(
        "blue share: unit {:.4}, exact {:.4}, pow {:.4}, converged {:.4}",
        blue_share(unit),
        blue_share(exact),
        blue_share(pow),
        blue_share(converged)
    );
    assert!(
        (exact[3] - unit[3]).abs() < EXACT_OPACITY as f32,
        "exact keeps the unit opacity"
    );
    assert!(blue_share(exact) > blue_share(unit) && blue_share(exact) > blue_share(converged));
    // Measured: exact is 0.028 off the converged colour, pow 0.0004 (70x);
    // the bound asks for a clear 4x so that the test tracks the bias, not noise.
    let off = |p: [f32; 4]| {
        (0..3)
            .map(|c| (p[c] - converged[c]).abs())
            .fold(0.0, f32::max)
    };
    assert!(
        off(exact) > 4.0 * off(pow),
        "exact {} vs pow {}",
        off(exact),
        off(pow)
    );
}
