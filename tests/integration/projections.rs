//! The intensity projections (`--blend maximum|minimum|average`): GPU = CPU
//! for each at N in {1, 5, 16}, both projections, two voxel types and with
//! jitter; an average takes every sample of the ray, a maximum and a
//! minimum stop only where the table saturates; each module holds its own
//! projection's code and none of compositing's or the others'.

use crate::common::{self, bounds};
use voxcast::gpu::raycast::variant;
use voxcast::metrics::difference;
use voxcast::shader::{inventory, raycast};
use voxcast::{cpu, gpu, Blend, Correction, Projection, Sampling, VoxelType};

fn projected(
    blend: Blend,
    voxel_type: VoxelType,
    projection: Projection,
    n: u32,
) -> voxcast::Scene {
    let mut scene = common::scene(voxel_type, projection, n, Correction::None);
    scene.sampling.blend = blend;
    scene
}

const PROJECTIONS: [Blend; 3] = [Blend::Maximum, Blend::Minimum, Blend::Average];

#[test]
fn projections_match_the_cpu() {
    let gpu = common::gpu();
    let bound = bounds::gpu_against_cpu(&gpu);
    let mut failures = Vec::new();
    let mut worst = 0f64;
    for blend in PROJECTIONS {
        for voxel_type in [VoxelType::U8, VoxelType::F32] {
            for projection in [Projection::Orthographic, Projection::Perspective] {
                for (n, jitter) in [(1, None), (5, None), (16, None), (5, Some(3))] {
                    let mut scene = projected(blend, voxel_type, projection, n);
                    scene.sampling.jitter = jitter;
                    let label = format!(
                        "{} {} {projection:?} x{n} jitter {jitter:?}",
                        blend.name(),
                        voxel_type.name()
                    );
                    let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
                    common::assert_no_validation_errors(&gpu);
                    let on_cpu = cpu::render::<f32>(&scene).unwrap();
                    let diff = difference(&on_gpu.image, &on_cpu.image).unwrap();
                    worst = worst.max(diff.max());
                    if !bound.admits(&diff) {
                        failures.push(format!("{label}: {diff:?}"));
                    }
                    if on_gpu.sample_counts != on_cpu.sample_counts {
                        failures.push(format!("{label}: sample counts differ"));
                    }
                    // The average takes every sample compositing takes
                    // without skipping or termination; the others no more.
                    scene.sampling.blend = Blend::Composite;
                    scene.sampling.skip_empty = false;
                    scene.sampling.termination = Sampling::NO_TERMINATION;
                    let every = cpu::render::<f32>(&scene).unwrap().sample_counts;
                    let taken = &on_cpu.sample_counts;
                    let fits = match blend {
                        Blend::Average => taken == &every,
                        _ => taken.iter().zip(&every).all(|(t, e)| t <= e),
                    };
                    if !fits {
                        failures.push(format!("{label}: samples other than the ray's"));
                    }
                }
            }
        }
    }
    println!("worst max |GPU - CPU| of the projections: {worst:.3e}");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The extremes: a maximum whose table saturates (a window below the data)
/// stops at its first sample past the top; a minimum whose window lies
/// above the data stops at once; both give the table's end colour; a ray
/// that misses the volume leaves the background with opacity 0.
#[test]
fn saturated_projections_stop_early_and_misses_keep_the_background() {
    for (blend, window) in [(Blend::Maximum, [-1.0, -0.5]), (Blend::Minimum, [2.0, 3.0])] {
        let mut scene = projected(blend, VoxelType::F32, Projection::Orthographic, 5);
        scene.transfer.window = window;
        let frame = cpu::render::<f32>(&scene).unwrap();
        let hit: Vec<usize> = (0..frame.sample_counts.len())
            .filter(|&i| frame.sample_counts[i] > 0)
            .collect();
        assert!(!hit.is_empty());
        assert!(
            hit.iter().all(|&i| frame.sample_counts[i] == 1),
            "{} took more than one sample",
            blend.name()
        );
        let table = scene.table();
        let end = match blend {
            Blend::Maximum => table[table.len() - 1],
            _ => table[0],
        };
        for &i in &hit {
            let p = frame.image.pixels[i];
            assert!((p[3] - end[3]).abs() < 1e-6, "{p:?} against {end:?}");
        }
        let missed = (0..frame.sample_counts.len())
            .find(|&i| frame.sample_counts[i] == 0)
            .expect("a ray misses");
        let bg = scene.camera.background;
        assert_eq!(frame.image.pixels[missed], [bg[0], bg[1], bg[2], 0.0]);
    }
}

/// Each projection's module calls its own function and none of
/// compositing's (march, the corrections, shading, skipping) or the other
/// projections'.
#[test]
fn each_projection_compiles_only_its_own_code() {
    let names = [
        "maximum_intensity",
        "minimum_intensity",
        "average_intensity",
    ];
    for (blend, own) in PROJECTIONS.into_iter().zip(names) {
        let scene = projected(blend, VoxelType::U8, Projection::Perspective, 5);
        let found = inventory(&raycast(variant(&scene)).unwrap());
        let has = |f: &str| found.functions.iter().any(|g| g == f);
        assert!(has(own), "{own}: {found:?}");
        for other in names.iter().filter(|&&n| n != own) {
            assert!(!has(other), "{own} holds {other}");
        }
        for composite in [
            "march",
            "composite",
            "shade",
            "clear_cell",
            "empty_segments",
        ] {
            assert!(!has(composite), "{own} holds {composite}: {found:?}");
        }
        assert_eq!(found.volume_samples, 1, "{own}");
        assert_eq!(found.transcendentals, 0, "{own}");
    }
    let composite = inventory(
        &raycast(variant(&projected(
            Blend::Composite,
            VoxelType::U8,
            Projection::Perspective,
            5,
        )))
        .unwrap(),
    );
    assert!(!names
        .iter()
        .any(|n| composite.functions.iter().any(|f| f == n)));
}

/// A projection refuses lighting, a correction and bricks, with a message.
#[test]
fn projections_refuse_what_they_cannot_do() {
    let mut lit = projected(Blend::Maximum, VoxelType::U8, Projection::Perspective, 5);
    lit.lighting = Some(Default::default());
    assert!(lit.validate().unwrap_err().to_string().contains("lighting"));
    let mut corrected = projected(Blend::Average, VoxelType::U8, Projection::Perspective, 5);
    corrected.sampling.correction = Correction::Polyfit;
    assert!(corrected
        .validate()
        .unwrap_err()
        .to_string()
        .contains("no opacity correction"));
    let settings = projected(Blend::Minimum, VoxelType::U8, Projection::Perspective, 5).settings();
    assert!(settings
        .check_bricks()
        .unwrap_err()
        .to_string()
        .contains("bricks"));
}
