//! Gradient-magnitude opacity (src/gradient_opacity.rs): the GPU against the
//! CPU reference across methods, N, projections and voxel types; what each
//! method does with the factor; the cases it refuses.

use crate::common::{self, bounds};
use voxcast::gpu_check::matrix;
use voxcast::gradient_opacity::GradientOpacity;
use voxcast::metrics::difference;
use voxcast::{cpu, gpu, Blend, Correction, Lighting, Projection, Sampling, VoxelType};

/// A factor rising from 0.1 at a flat signal to 1 at the test signal's
/// steepest gradients, in `volume`'s raw units: its magnitudes are where
/// the factor varies over the matrix scenes (a 32^3 Marschner-Lobb).
pub fn ramp(volume: &voxcast::Volume) -> GradientOpacity {
    let full = volume.voxel_type().normalisation();
    GradientOpacity::new(vec![[0.0, 0.1], [0.08 * full, 1.0]]).unwrap()
}

/// Every method, N in {1, 3, 8}, both projections and every voxel type,
/// lit and unlit by turns: within the lighting test's bound, with the same
/// sample counts, and the factor changes every image.
#[test]
fn gradient_opacity_matches_the_cpu() {
    let gpu = common::gpu();
    let bound = bounds::gpu_against_cpu(&gpu);
    let mut failures = Vec::new();
    let mut worst = (0.0f64, String::new());
    for voxel_type in VoxelType::ALL {
        for projection in [Projection::Orthographic, Projection::Perspective] {
            for (i, n) in [1, 3, 8].into_iter().enumerate() {
                for correction in Correction::ALL {
                    let mut scene = matrix::scene(voxel_type, projection, n, correction);
                    scene.sampling.termination = Sampling::NO_TERMINATION;
                    scene.lighting = (i % 2 == 1).then(Lighting::default);
                    let plain = cpu::render::<f32>(&scene).unwrap();
                    scene.transfer.gradient_opacity = Some(ramp(&scene.volume));
                    let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
                    common::assert_no_validation_errors(&gpu);
                    let on_cpu = cpu::render::<f32>(&scene).unwrap();
                    let label = format!("{} {projection:?} x{n} {correction}", voxel_type.name());
                    let diff = difference(&on_gpu.image, &on_cpu.image).unwrap();
                    if diff.max() > worst.0 {
                        worst = (diff.max(), label.clone());
                    }
                    if !bound.admits(&diff) {
                        failures.push(format!("{label}: {diff:?}"));
                    }
                    if on_gpu.sample_counts != on_cpu.sample_counts {
                        failures.push(format!("{label}: sample counts differ"));
                    }
                    let change = difference(&on_cpu.image, &plain.image).unwrap();
                    if change.mean() < 1e-3 {
                        failures.push(format!("{label}: the factor changes nothing: {change:?}"));
                    }
                }
            }
        }
    }
    println!(
        "gradient opacity, GPU against CPU: worst max {:.2e} ({})",
        worst.0, worst.1
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// With a constant factor g, `pow` corrects the modulated opacity: its image
/// is that of the transfer function with every opacity times g. `table`
/// corrects first and multiplies after (VTK's choice), which is not the
/// same: at x5 the two differ where `pow` and `table` agree without it.
#[test]
fn pow_corrects_the_modulated_opacity_and_table_multiplies_its_corrected_one() {
    let g = 0.4f32;
    let constant = GradientOpacity::new(vec![[0.0, g]]).unwrap();
    let scene_of = |correction| {
        let mut scene = matrix::scene(VoxelType::F32, Projection::Perspective, 5, correction);
        scene.sampling.termination = Sampling::NO_TERMINATION;
        scene
    };
    let render = |scene: &voxcast::Scene| cpu::render::<f64>(scene).unwrap().image;
    let mut pow = scene_of(Correction::Pow);
    let mut scaled = pow.clone();
    let points: Vec<_> = (pow.transfer.points().iter())
        .map(|p| voxcast::transfer::ControlPoint {
            x: p.x,
            rgba: [p.rgba[0], p.rgba[1], p.rgba[2], p.rgba[3] * g],
        })
        .collect();
    scaled.transfer = voxcast::TransferFunction::new(points, pow.transfer.window).unwrap();
    pow.transfer.gradient_opacity = Some(constant.clone());
    let same = difference(&render(&pow), &render(&scaled)).unwrap();
    assert!(same.max() < 1e-6, "pow with a constant factor: {same:?}");

    let plain = |c| render(&scene_of(c));
    let without = difference(&plain(Correction::Pow), &plain(Correction::Table)).unwrap();
    let mut table = scene_of(Correction::Table);
    table.transfer.gradient_opacity = Some(constant);
    let with = difference(&render(&pow), &render(&table)).unwrap();
    println!(
        "pow against table: {:.2e} without the factor, {:.2e} with it",
        without.max(),
        with.max()
    );
    assert!(
        with.max() > 10.0 * without.max(),
        "{with:?} against {without:?}"
    );
}

/// A projection composites nothing, so it takes no gradient opacity.
#[test]
fn a_projection_refuses_gradient_opacity() {
    let mut scene = matrix::scene(VoxelType::F32, Projection::Perspective, 1, Correction::None);
    scene.sampling.blend = Blend::Maximum;
    scene.transfer.gradient_opacity = Some(ramp(&scene.volume));
    let e = scene.validate().unwrap_err().to_string();
    assert!(
        e.contains("gradient opacity") && e.contains("maximum"),
        "{e}"
    );
}

/// `[transfer] gradient_opacity` in a scene file; over a file, a flag's
/// gradient opacity keeps the file's transfer function, and a flag's
/// transfer function keeps the file's gradient opacity.
#[test]
fn scene_files_and_flags_give_gradient_opacity() {
    use voxcast::scene_file::{Defaults, SceneFile, TransferSection};
    let file = SceneFile::parse(
        "[transfer]\npreset = \"ramp\"\ngradient_opacity = [[0, 0.2], [0.5, 1]]\n",
    )
    .unwrap();
    let scene = file.build(Defaults::RENDER).unwrap();
    let points = scene
        .transfer
        .gradient_opacity
        .as_ref()
        .unwrap()
        .points()
        .to_vec();
    assert_eq!(points, [[0.0, 0.2], [0.5, 1.0]]);
    let ramp = scene.transfer.points().to_vec();

    let mut flags = SceneFile::default();
    flags.transfer.gradient_opacity = Some(vec![[1.0, 0.5]]);
    let over = file.clone().overlay(flags).build(Defaults::RENDER).unwrap();
    assert_eq!(
        over.transfer.points(),
        &ramp[..],
        "the file's transfer function stays"
    );
    assert_eq!(
        over.transfer.gradient_opacity.unwrap().points(),
        [[1.0, 0.5]]
    );

    let flags = SceneFile {
        transfer: TransferSection {
            preset: Some("rings".into()),
            ..Default::default()
        },
        ..Default::default()
    };
    let over = file.overlay(flags).build(Defaults::RENDER).unwrap();
    assert_eq!(
        over.transfer.gradient_opacity.unwrap().points(),
        &points[..]
    );

    let bad = SceneFile::parse("[transfer]\ngradient_opacity = [[0, 2]]\n").unwrap();
    let e = bad.build(Defaults::RENDER).unwrap_err().to_string();
    assert!(e.contains("factor in [0, 1]"), "{e}");
}

/// A bad `--gradient-opacity` ends the command with its reason, exit 1.
#[test]
fn a_bad_gradient_opacity_flag_is_an_error() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_voxcast"))
        .args([
            "render",
            "--gradient-opacity",
            "5:2",
            "--out",
            "/nonexistent/x.png",
        ])
        .output()
        .unwrap();
    let message = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{message}");
    assert!(
        message.contains("voxcast: error:") && message.contains("factor in [0, 1]"),
        "{message}"
    );
}
