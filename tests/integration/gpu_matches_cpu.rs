//! The GPU ray caster against the f32 CPU reference: every correction, every
//! N in {1, 2, 3, 5, 8, 16, 32}, both projections, every native voxel type
//! (`voxcast::gpu_check::matrix`, which `voxcast check` runs too).
//!
//! Early termination is off in the matrix: it is a threshold, so a 1-ulp
//! difference in opacity can stop one ray a segment before the other (a
//! difference of up to 1 - threshold in that pixel). It has its own test below.

use crate::common::{self, bounds};
use voxcast::compare::FrameComparison;
use voxcast::cpu::Arithmetic;
use voxcast::metrics::difference;
use voxcast::{cpu, gpu, Camera, Correction, Projection, Sampling, VoxelType};

use voxcast::gpu_check::matrix::{self, FACTORS};

/// Every case is held to the device's bound, counting the pixels whose
/// sample counts differ (none may on lavapipe).
#[test]
fn every_correction_factor_projection_and_voxel_type() {
    let gpu = common::gpu();
    let lavapipe = common::is_lavapipe(&gpu);
    let bound = bounds::frame_bound(&gpu);
    let mut failures = Vec::new();
    let mut cases = 0;
    let mut worst = (0.0f64, String::new());
    let mut worst_mean = (0.0f64, String::new());
    // Each method's worst max, in `Correction::ALL`'s order.
    let mut per_method = Correction::ALL.map(|c| (c, 0.0f64, String::new()));
    for (label, scene) in matrix::cases(false) {
        let (voxel_type, n) = (scene.volume.voxel_type(), scene.sampling.oversample);
        let correction = scene.sampling.correction;
        {
            {
                {
                    cases += 1;
                    let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
                    common::assert_no_validation_errors(&gpu);
                    let on_cpu = cpu::render::<f32>(&scene).unwrap();
                    let compared = FrameComparison::of(&on_gpu, &on_cpu).unwrap();
                    let diff = compared.matched;
                    if diff.max() > worst.0 {
                        worst = (diff.max(), label.clone());
                    }
                    if diff.mean() > worst_mean.0 {
                        worst_mean = (diff.mean(), label.clone());
                    }
                    let method = &mut per_method[correction.shader_code() as usize];
                    if diff.max() > method.1 {
                        (method.1, method.2) = (diff.max(), label.clone());
                    }
                    if let Err(e) = bound.check(&compared) {
                        failures.push(format!("{label}: {e}"));
                    }
                    // On lavapipe the ray geometry is bit-identical, so every pixel
                    // takes the same samples (the bound allows no mismatch); on float
                    // volumes, methods without transcendentals or divisions in the
                    // compositing path match bit for bit (UNORM volumes differ in the
                    // last bit of the conversion to float: the CPU divides by 255 or
                    // 65535, lavapipe need not). At N = 1 so does every correction
                    // of samples; pre-integration's last interval takes a pow there.
                    if lavapipe {
                        let unit = n == 1 && correction.is_identity_at_unit_sampling();
                        let exact_path =
                            matches!(correction, Correction::None | Correction::Table) || unit;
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
    for (correction, max, label) in &per_method {
        println!("worst max |GPU - CPU| of {correction}: {max:.3e} ({label})");
    }
    assert!(
        failures.is_empty(),
        "{} of {cases} cases failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// The any-device comparison holds against the CPU in another legal order
/// of operations (`Arithmetic::Reordered`): on lavapipe that proves the
/// accounting a real GPU needs, since the reordering moves some pixels'
/// sample counts. Counts depend on the geometry alone, and move only where a
/// ray's length in samples lies within a few ulps of a whole number: so one
/// correction serves, and frames are larger than the matrix's and seen from
/// three sides (a move is a rare event), and skipping is off (it leaps over the empty segments where most
/// rays end, whose counts then cannot move). Orthographic geometry is exact
/// on every device: no count may move there.
#[test]
fn a_legally_reordered_cpu_passes_the_any_device_comparison() {
    let gpu = common::gpu();
    let (mut mismatches, mut pixels) = (0, 0);
    let mut worst_share = (0.0f64, String::new());
    let mut failures = Vec::new();
    for projection in [Projection::Orthographic, Projection::Perspective] {
        for n in FACTORS {
            for azimuth in [30.0, 110.0, 200.0] {
                let mut scene = common::scene(VoxelType::F32, projection, n, Correction::None);
                let extent = scene.volume.extent();
                scene.camera = Camera {
                    background: scene.camera.background,
                    ..Camera::orbit(extent, azimuth, 40.0, projection, 160, 120)
                };
                scene.sampling.termination = Sampling::NO_TERMINATION;
                scene.sampling.skip_empty = false;
                let label = format!("{projection:?} N={n} azimuth {azimuth}");
                let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
                let reordered = cpu::render_in::<f32>(&scene, Arithmetic::Reordered).unwrap();
                let compared = FrameComparison::of(&on_gpu, &reordered).unwrap();
                if let Err(e) = voxcast::compare::ANY_DEVICE.check(&compared) {
                    failures.push(format!("{label}: {e}"));
                }
                if projection == Projection::Orthographic && compared.count_mismatches > 0 {
                    failures.push(format!("{label}: orthographic counts moved"));
                }
                mismatches += compared.count_mismatches;
                pixels += compared.pixels;
                let share = compared.count_mismatches as f64 / compared.pixels as f64;
                if share > worst_share.0 {
                    worst_share = (share, label);
                }
            }
        }
    }
    common::assert_no_validation_errors(&gpu);
    println!(
        "reordered CPU: {mismatches} of {pixels} pixels ({:.2e}) take another number of \
         samples than the GPU; worst frame {:.2e} ({})",
        mismatches as f64 / pixels as f64,
        worst_share.0,
        worst_share.1
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    if common::is_lavapipe(&gpu) {
        // Else the reordered mode proves nothing about the accounting.
        assert!(
            mismatches > 0,
            "the reordering moved no pixel's sample count"
        );
    }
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

/// The probe (`PreparedScene::probe`) matches its CPU port, and takes every
/// sample the ray caster takes without skipping or early termination: the
/// same rays, cut the same way.
#[test]
fn the_probe_matches_the_cpu_and_takes_every_sample() {
    let gpu = common::gpu();
    let bound = bounds::gpu_against_cpu(&gpu);
    let mut failures = Vec::new();
    for voxel_type in [VoxelType::U8, VoxelType::F32] {
        for projection in [Projection::Orthographic, Projection::Perspective] {
            let mut scene = common::scene(voxel_type, projection, 5, Correction::Polyfit);
            let label = format!("{} {projection:?}", voxel_type.name());
            let prepared = gpu::raycast::PreparedScene::probe(&gpu, &scene).unwrap();
            let on_gpu = prepared.frame(&gpu).unwrap();
            common::assert_no_validation_errors(&gpu);
            let on_cpu = cpu::probe::<f32>(&scene).unwrap();
            let diff = difference(&on_gpu.image, &on_cpu.image).unwrap();
            if !bound.admits(&diff) {
                failures.push(format!("{label}: {diff:?}"));
            }
            if on_gpu.sample_counts != on_cpu.sample_counts {
                failures.push(format!("{label}: sample counts differ"));
            }
            scene.sampling.skip_empty = false;
            scene.sampling.termination = Sampling::NO_TERMINATION;
            let whole = cpu::render::<f32>(&scene).unwrap();
            if whole.sample_counts != on_cpu.sample_counts {
                failures.push(format!("{label}: the probe's rays take other samples"));
            }
            if on_cpu.image.pixels.iter().all(|p| p[0] == 0.0) {
                failures.push(format!("{label}: the probe saw no voxel"));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// `--interpolation hardware` against the exact CPU reference, under its
/// own bound (`compare::HARDWARE_FILTER`, which says why), in the check's
/// cases; the filter takes the same samples as exact interpolation.
#[test]
fn hardware_interpolation_stays_within_its_bound() {
    let gpu = common::gpu();
    let lavapipe = common::is_lavapipe(&gpu);
    let mut failures = Vec::new();
    for (label, scene) in matrix::hardware_cases(false) {
        let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
        common::assert_no_validation_errors(&gpu);
        let on_cpu = cpu::render::<f32>(&scene).unwrap(); // exact, always
        let compared = FrameComparison::of(&on_gpu, &on_cpu).unwrap();
        println!("{label}: against exact: {:?}", compared.matched);
        if let Err(e) = voxcast::compare::HARDWARE_FILTER.check(&compared) {
            failures.push(format!("{label}: {e}"));
        }
        let mut exact_scene = scene.clone();
        exact_scene.sampling.interpolation = voxcast::Interpolation::Exact;
        let exact = gpu::raycast::render(&gpu, &exact_scene).unwrap();
        if on_gpu.sample_counts != exact.sample_counts {
            failures.push(format!("{label}: the filter changed the samples taken"));
        }
        // lavapipe filters 8-bit texels with 8-bit weights: the mode is on.
        let changed = difference(&on_gpu.image, &exact.image).unwrap();
        if lavapipe && scene.volume.voxel_type() == VoxelType::U8 && changed.max() == 0.0 {
            failures.push(format!("{label}: the same image as exact"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Compact segments (`Tuning::compact_segments`: on by default on GPUs, off
/// on CPU devices) composite the same image as full ones: the same
/// coordinate classified twice is the same colour. On the CPU and on
/// lavapipe bit for bit; elsewhere within the device bound of the CPU.
#[test]
fn compact_segments_give_the_same_image() {
    let gpu = common::gpu();
    let lavapipe = common::is_lavapipe(&gpu);
    let bound = bounds::gpu_against_cpu(&gpu);
    let mut failures = Vec::new();
    for correction in Correction::ALL.into_iter().filter(|c| c.is_per_segment()) {
        let cases = [
            (2, false, false),
            (5, true, false),
            (16, false, false),
            (5, false, true),
            (5, true, true),
        ];
        for (n, lighting, gradient) in cases {
            let mut scene = common::scene(VoxelType::U8, Projection::Perspective, n, correction);
            scene.lighting = lighting.then(voxcast::Lighting::default);
            if gradient {
                let ramp = crate::gradient_opacity::ramp(&scene.volume);
                scene.transfer.gradient_opacity = Some(ramp);
            }
            let label = format!("{correction} N={n} lighting={lighting} gradient={gradient}");
            let frame = |compact| {
                let tuning = gpu::raycast::Tuning {
                    compact_segments: Some(compact),
                    ..Default::default()
                };
                let prepared = gpu::raycast::PreparedScene::with_tuning(&gpu, &scene, tuning);
                let prepared = prepared.unwrap();
                assert_eq!(prepared.variant().compact_segments, compact, "{label}");
                prepared.frame(&gpu).unwrap()
            };
            let (full, compact) = (frame(false), frame(true));
            common::assert_no_validation_errors(&gpu);
            let mut cpu_bound = cpu::Bound::<f32>::new(&scene).unwrap();
            let cpu_full = cpu_bound.render();
            cpu_bound.set_compact_segments(true);
            let cpu_compact = cpu_bound.render();
            if cpu_compact.image.pixels != cpu_full.image.pixels {
                failures.push(format!("{label}: the CPU's compact segments differ"));
            }
            if cpu_compact.reads.table <= cpu_full.reads.table {
                failures.push(format!("{label}: compact segments read the table once"));
            }
            let diff = difference(&compact.image, &cpu_full.image).unwrap();
            if !bound.admits(&diff) || compact.sample_counts != cpu_full.sample_counts {
                failures.push(format!("{label}: against the CPU: {diff:?}"));
            }
            if lavapipe && compact.image.pixels != full.image.pixels {
                failures.push(format!("{label}: not bit for bit the full segments' image"));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
