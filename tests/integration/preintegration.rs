//! Pre-integration (`preintegrated`, src/preintegration.rs) on whole rays:
//! exact where the transfer function is constant, ray ends included; not
//! the `none` image at N = 1; GPU = CPU; skipping exact at N = 1, where the
//! interval before a segment reaches furthest back.

use voxcast::camera::Camera;
use voxcast::cpu;
use voxcast::gpu;
use voxcast::metrics::difference;
use voxcast::transfer::{ControlPoint, TransferFunction};
use voxcast::volume::{Volume, Voxels};
use voxcast::{Correction, Projection, Sampling, Scene, VoxelType};

use crate::common::{self, bounds};

/// A volume of one value under a transfer function of one colour and
/// opacity `a` per voxel length, anisotropic (spacing 1, 1, 1.3) so that rays
/// are no whole number of sample steps long.
fn homogeneous(a: f32, n: u32, camera: impl Fn(&Volume) -> Camera) -> Scene {
    let dims = [9u32, 8, 7];
    let voxels = vec![0.5f32; (dims[0] * dims[1] * dims[2]) as usize];
    let volume = Volume::new(dims, [1.0, 1.0, 1.3], Voxels::F32(voxels.into())).unwrap();
    let colour = [0.9, 0.6, 0.3, a];
    let points = vec![
        ControlPoint {
            x: 0.0,
            rgba: colour,
        },
        ControlPoint {
            x: 1.0,
            rgba: colour,
        },
    ];
    Scene {
        transfer: TransferFunction::new(points, [0.0, 1.0]).unwrap(),
        camera: camera(&volume),
        volume,
        sampling: Sampling {
            oversample: n,
            correction: Correction::Preintegrated,
            termination: Sampling::NO_TERMINATION,
            ..Sampling::default()
        },
        lighting: None,
    }
}

/// Where the transfer function is constant every interval is exact, so a
/// ray's opacity is `1 - (1 - a)^(L / d0)` for its length L in the box: at
/// every N, orthographic and perspective, and only if the last interval,
/// from the last sample to the exit, counts over its true length (as a
/// full step or dropped it would be off by up to a/N, 0.05 here).
#[test]
fn a_homogeneous_volume_is_exact_to_its_ray_ends() {
    let gpu = common::gpu();
    let a = 0.4f64;
    for projection in [Projection::Orthographic, Projection::Perspective] {
        for n in [1, 2, 3, 5, 8] {
            let scene = homogeneous(a as f32, n, |v| {
                Camera::orbit(v.extent(), 30.0, 20.0, projection, 24, 20)
            });
            let bound = cpu::Bound::<f64>::new(&scene).unwrap();
            let caster = bound.raycaster();
            let exact = cpu::render::<f64>(&scene).unwrap();
            let (mut worst, mut rays) = (0.0f64, 0);
            for y in 0..20 {
                for x in 0..24 {
                    let ray = caster.camera_ray([x, y]);
                    let (t_enter, t_exit) = caster.intersect_box(&ray);
                    if t_enter > t_exit {
                        continue;
                    }
                    let length = (t_exit - t_enter) * caster.params.inv_unit_step;
                    let expected = 1.0 - (1.0 - a).powf(length);
                    let got = exact.image.pixels[(y * 24 + x) as usize][3] as f64;
                    worst = worst.max((got - expected).abs());
                    rays += 1;
                }
            }
            assert!(rays > 100, "{rays} rays hit the box");
            // The table's f32 entries, composited along a ray of ~10 voxels.
            assert!(worst < 1e-6, "{projection:?} x{n}: {worst:e}");
            let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
            let on_cpu = cpu::render::<f32>(&scene).unwrap();
            let d = difference(&on_gpu.image, &on_cpu.image).unwrap();
            assert!(
                bounds::gpu_against_cpu(&gpu).admits(&d),
                "{projection:?} x{n}: {d:?}"
            );
        }
    }
    common::assert_no_validation_errors(&gpu);
}

/// Pre-integration composites the intervals between samples at every N:
/// at N = 1 it is not the `none` image (which every correction of samples
/// gives), and its GPU image is the CPU's.
#[test]
fn preintegrated_differs_from_none_at_n1() {
    let gpu = common::gpu();
    for projection in [Projection::Orthographic, Projection::Perspective] {
        let none = common::scene(VoxelType::F32, projection, 1, Correction::None);
        let scene = common::scene(VoxelType::F32, projection, 1, Correction::Preintegrated);
        let cpu_none = cpu::render::<f32>(&none).unwrap().image;
        let cpu_intervals = cpu::render::<f32>(&scene).unwrap();
        let d = difference(&cpu_intervals.image, &cpu_none).unwrap();
        let largest = d.max_abs.into_iter().fold(0.0, f64::max);
        assert!(largest > 1e-3, "{projection:?}: {d:?}");
        let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
        let d = difference(&on_gpu.image, &cpu_intervals.image).unwrap();
        assert!(
            bounds::gpu_against_cpu(&gpu).admits(&d),
            "{projection:?}: {d:?}"
        );
    }
    common::assert_no_validation_errors(&gpu);
}

/// Skipping leaves the image bit for bit, at N = 1 too, where the interval
/// before a segment starts a whole voxel back (two cells back where an
/// axis-aligned ray's positions round across a voxel face): axis-aligned
/// and oblique views, orthographic and perspective, CPU and GPU.
#[test]
fn skipping_is_exact_for_intervals() {
    let gpu = common::gpu();
    for projection in [Projection::Orthographic, Projection::Perspective] {
        for (azimuth, elevation) in [(0.0, 0.0), (90.0, 0.0), (270.0, 0.0), (33.0, 21.0)] {
            for n in [1, 2, 5] {
                let mut scene =
                    common::scene(VoxelType::F32, projection, n, Correction::Preintegrated);
                let extent = scene.volume.extent();
                scene.camera = Camera {
                    background: scene.camera.background,
                    ..Camera::orbit(extent, azimuth, elevation, projection, 40, 32)
                };
                let mut unskipped = scene.clone();
                unskipped.sampling.skip_empty = false;
                let label = format!("{projection:?} {azimuth}/{elevation} x{n}");
                let (skipped_cpu, full_cpu) = (
                    cpu::render::<f32>(&scene).unwrap(),
                    cpu::render::<f32>(&unskipped).unwrap(),
                );
                assert_eq!(skipped_cpu.image, full_cpu.image, "CPU {label}");
                let skipped: u64 = skipped_cpu.sample_counts.iter().map(|&c| c as u64).sum();
                let full: u64 = full_cpu.sample_counts.iter().map(|&c| c as u64).sum();
                assert!(
                    skipped < full,
                    "{label}: skipping took {skipped} of {full} samples"
                );
                let (skipped_gpu, full_gpu) = (
                    gpu::raycast::render(&gpu, &scene).unwrap(),
                    gpu::raycast::render(&gpu, &unskipped).unwrap(),
                );
                let (a, b) = (&skipped_gpu.image, &full_gpu.image);
                bounds::assert_same_image_across_modules(&gpu, a, b, &label);
                if common::is_lavapipe(&gpu) {
                    // Lavapipe computes the CPU's geometry bit for bit.
                    assert_eq!(
                        skipped_gpu.sample_counts, skipped_cpu.sample_counts,
                        "{label}"
                    );
                }
            }
        }
    }
    common::assert_no_validation_errors(&gpu);
}
