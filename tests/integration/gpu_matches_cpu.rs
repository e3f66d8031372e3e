//! The GPU ray caster against the f32 CPU reference: every correction, every
//! N in {1, 2, 3, 5, 8, 16}, both projections, every native voxel type.
//!
//! Early termination is off in the matrix: it is a threshold, so a 1-ulp
//! difference in opacity can stop one ray a segment before the other (a
//! difference of up to 1 - threshold in that pixel). It has its own test below.

use crate::common::{self, bounds};
use voxcast::metrics::difference;
use voxcast::{cpu, gpu, Correction, Projection, Sampling, VoxelType};

/// The oversampling factors the foundation's tests cover.
const FACTORS: [u32; 6] = [1, 2, 3, 5, 8, 16];

#[test]
fn every_correction_factor_projection_and_voxel_type() {
    let gpu = common::gpu();
    let lavapipe = common::is_lavapipe(&gpu);
    let bound = bounds::gpu_against_cpu(&gpu);
    let mut failures = Vec::new();
    let mut cases = 0;
    let mut worst = (0.0f64, String::new());
    let mut worst_mean = (0.0f64, String::new());
    for voxel_type in [VoxelType::U8, VoxelType::U16, VoxelType::F32] {
        for projection in [Projection::Orthographic, Projection::Perspective] {
            for n in FACTORS {
                for correction in Correction::ALL {
                    let mut scene = common::scene(voxel_type, projection, n, correction);
                    scene.sampling.termination = Sampling::NO_TERMINATION;
                    cases += 1;
                    let label = format!("{} {projection:?} N={n} {correction}", voxel_type.name());
                    let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
                    common::assert_no_validation_errors(&gpu);
                    let on_cpu = cpu::render::<f32>(&scene).unwrap();
                    let diff = difference(&on_gpu.image, &on_cpu.image).unwrap();
                    if diff.max() > worst.0 {
                        worst = (diff.max(), label.clone());
                    }
                    if diff.mean() > worst_mean.0 {
                        worst_mean = (diff.mean(), label.clone());
                    }
                    if !bound.admits(&diff) {
                        failures.push(format!("{label}: {diff:?}"));
                    }
                    // On lavapipe the ray geometry is bit-identical, so every pixel
                    // takes the same samples; on float volumes, methods without
                    // transcendentals or divisions in the compositing path match bit
                    // for bit (UNORM volumes differ in the last bit of the conversion
                    // to float: the CPU divides by 255 or 65535, lavapipe need not).
                    if lavapipe {
                        if on_gpu.sample_counts != on_cpu.sample_counts {
                            failures.push(format!("{label}: sample counts differ"));
                        }
                        let exact_path =
                            matches!(correction, Correction::None | Correction::Table) || n == 1;
                        let bit_exact = exact_path && voxel_type == VoxelType::F32;
                        if bit_exact && diff.max() != 0.0 {
                            failures.push(format!("{label}: expected bit-exact, got {diff:?}"));
                        }
                    }
                }
            }
        }
    }
    println!("worst max |GPU - CPU|: {:.3e} ({})", worst.0, worst.1);
    println!(
        "worst mean |GPU - CPU|: {:.3e} ({})",
        worst_mean.0, worst_mean.1
    );
    assert!(
        failures.is_empty(),
        "{} of {cases} cases failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// With early termination on, pixels agree within the same bounds except where
/// one ray stops a segment earlier than the other: those must be rare, and
/// differ by no more than the light left after the threshold, 1 - threshold.
#[test]
fn early_termination_differs_only_where_a_ray_straddles_the_threshold() {
    let gpu = common::gpu();
    let max_abs = bounds::ANY_DEVICE.max_abs;
    let mut straddling = 0;
    let mut pixels = 0;
    for correction in Correction::ALL {
        for n in [1, 5, 16] {
            let scene = common::scene(VoxelType::F32, Projection::Perspective, n, correction);
            let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
            let on_cpu = cpu::render::<f32>(&scene).unwrap();
            let leftover = 1.0 - scene.sampling.termination as f64;
            for (i, (g, c)) in on_gpu
                .image
                .pixels
                .iter()
                .zip(&on_cpu.image.pixels)
                .enumerate()
            {
                let d = (0..4)
                    .map(|k| (g[k] as f64 - c[k] as f64).abs())
                    .fold(0.0, f64::max);
                pixels += 1;
                if on_gpu.sample_counts[i] == on_cpu.sample_counts[i] {
                    assert!(d <= max_abs, "{correction} N={n} pixel {i}: {d}");
                } else {
                    straddling += 1;
                    assert!(d <= leftover + max_abs, "{correction} N={n} pixel {i}: {d}");
                }
            }
        }
    }
    common::assert_no_validation_errors(&gpu);
    println!("{straddling} of {pixels} pixels stopped at a different segment");
    assert!(
        straddling * 1000 <= pixels,
        "{straddling} of {pixels} pixels straddle the threshold"
    );
}

/// Signed volumes stay signed on the GPU (R8_SNORM, R16_SNORM): the signal
/// spread over the whole signed range, negative half included, with the window
/// over the raw values, matches the CPU within the same bounds.
#[test]
fn signed_voxel_types_cover_their_negative_half() {
    use voxcast::volume::{Volume, Voxels};
    let gpu = common::gpu();
    let bound = bounds::gpu_against_cpu(&gpu);
    let float = common::scene(VoxelType::F32, Projection::Perspective, 1, Correction::None);
    let signal: Vec<f32> = (0..float.volume.voxels().len())
        .map(|i| 2.0 * float.volume.voxels().normalised(i) - 1.0)
        .collect();
    let volumes = [
        Voxels::I8(signal.iter().map(|v| (v * 127.0).round() as i8).collect()),
        Voxels::I16(
            signal
                .iter()
                .map(|v| (v * 32767.0).round() as i16)
                .collect(),
        ),
    ];
    for voxels in volumes {
        let volume = Volume::new(float.volume.dims(), [1.0; 3], voxels).unwrap();
        let (lo, hi) = volume.voxels().range();
        assert!(lo < -100.0, "the test needs negative voxels, got {lo}");
        for (n, correction) in [
            (1, Correction::None),
            (5, Correction::Polyfit),
            (5, Correction::Pow),
        ] {
            let mut scene = common::scene(VoxelType::F32, Projection::Perspective, n, correction);
            scene.transfer.window = [lo, hi];
            scene.volume = volume.clone();
            scene.sampling.termination = Sampling::NO_TERMINATION;
            let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
            common::assert_no_validation_errors(&gpu);
            let on_cpu = cpu::render::<f32>(&scene).unwrap();
            let diff = difference(&on_gpu.image, &on_cpu.image).unwrap();
            let label = format!("{} N={n} {correction}", volume.voxel_type().name());
            assert!(bound.admits(&diff), "{label}: {diff:?}");
            // The signed window must show the same picture as the float volume.
            let mut reference =
                common::scene(VoxelType::F32, Projection::Perspective, n, correction);
            reference.sampling.termination = Sampling::NO_TERMINATION;
            let expected = cpu::render::<f32>(&reference).unwrap();
            let quantised = difference(&on_cpu.image, &expected.image).unwrap();
            // Quantisation to 8 or 16 bits moves the rings: measured worst
            // channel differences 1.14e-2 (int8) and 4.6e-5 (int16) on lavapipe;
            // the bounds leave 2-3x headroom, and each is far below the other
            // type's error, so a wrong scale or offset fails.
            let quantisation = match volume.voxel_type() {
                VoxelType::I8 => 3e-2,
                _ => 1.5e-4,
            };
            assert!(
                quantised.max() <= quantisation,
                "{label} vs float: {quantised:?}"
            );
        }
    }
}

/// Lighting (gradients, Blinn-Phong) and jitter (the hash, the offset start)
/// match the CPU port within the same bounds, with every correction, and
/// change the image (so the features are really on).
#[test]
fn lighting_and_jitter_match_the_cpu() {
    let gpu = common::gpu();
    let bound = bounds::gpu_against_cpu(&gpu);
    let mut failures = Vec::new();
    for voxel_type in [VoxelType::U8, VoxelType::F32] {
        for correction in Correction::ALL {
            for (lighting, jitter) in [(true, false), (false, true), (true, true)] {
                let mut scene = common::scene(voxel_type, Projection::Perspective, 5, correction);
                scene.sampling.termination = Sampling::NO_TERMINATION;
                let plain = cpu::render::<f32>(&scene).unwrap();
                scene.lighting = lighting.then(voxcast::Lighting::default);
                scene.sampling.jitter = jitter.then_some(12345);
                let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
                common::assert_no_validation_errors(&gpu);
                let on_cpu = cpu::render::<f32>(&scene).unwrap();
                let label = format!(
                    "{} {correction} lighting={lighting} jitter={jitter}",
                    voxel_type.name()
                );
                let diff = difference(&on_gpu.image, &on_cpu.image).unwrap();
                if !bound.admits(&diff) {
                    failures.push(format!("{label}: {diff:?}"));
                }
                if on_gpu.sample_counts != on_cpu.sample_counts {
                    failures.push(format!("{label}: sample counts differ"));
                }
                let change = difference(&on_cpu.image, &plain.image).unwrap();
                if change.mean() < 1e-4 {
                    failures.push(format!("{label}: the feature changes nothing: {change:?}"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Jitter is seeded: the same seed gives the same image, another seed another
/// image, and both keep the expected sample count (every ray starts within one
/// unit step of its entry).
#[test]
fn jitter_is_reproducible_per_seed() {
    let gpu = common::gpu();
    let mut scene = common::scene(
        VoxelType::F32,
        Projection::Perspective,
        5,
        Correction::Polyfit,
    );
    scene.sampling.termination = Sampling::NO_TERMINATION; // compare whole rays
    scene.sampling.skip_empty = false; // every segment sampled, wherever the bricks lie
    let plain = gpu::raycast::render(&gpu, &scene).unwrap();
    scene.sampling.jitter = Some(1);
    let a = gpu::raycast::render(&gpu, &scene).unwrap();
    let again = gpu::raycast::render(&gpu, &scene).unwrap();
    scene.sampling.jitter = Some(2);
    let b = gpu::raycast::render(&gpu, &scene).unwrap();
    assert_eq!(a.image.pixels, again.image.pixels);
    assert_ne!(a.image.pixels, b.image.pixels);
    for (frame, seed) in [(&a, 1), (&b, 2)] {
        for (i, (&jittered, &unjittered)) in frame
            .sample_counts
            .iter()
            .zip(&plain.sample_counts)
            .enumerate()
        {
            // An offset of u < 1 unit steps removes at most N = 5 samples.
            assert!(
                jittered <= unjittered && jittered + 5 >= unjittered,
                "seed {seed} pixel {i}: {jittered} samples jittered, {unjittered} not"
            );
        }
    }
    common::assert_no_validation_errors(&gpu);
}
