//! The GPU = CPU matrix: every correction at every N in FACTORS, both
//! projections, every native voxel type, on a small Marschner-Lobb scene.

use crate::correction::Correction;
use crate::gradient_opacity::GradientOpacity;
use crate::scene::{Blend, Lighting};
use crate::transfer::TransferFunction;
use crate::volume::marschner_lobb;
use crate::{Camera, Projection, Sampling, Scene, VoxelType};

/// The oversampling factors of the matrix.
pub const FACTORS: [u32; 7] = [1, 2, 3, 5, 8, 16, 32];
/// The factors of `--quick`: unit sampling, the paper's x5, the largest.
pub const QUICK_FACTORS: [u32; 3] = [1, 5, 32];
/// The voxel types of `--quick`: the narrowest and the float.
pub const QUICK_VOXEL_TYPES: [VoxelType; 2] = [VoxelType::U8, VoxelType::F32];

/// A small Marschner-Lobb scene: 32^3 in the given voxel type, 61x47 pixels
/// (not a multiple of the 8x8 workgroup), a background that is not black,
/// early termination at 0.99.
pub fn scene(
    voxel_type: VoxelType,
    projection: Projection,
    oversample: u32,
    correction: Correction,
) -> Scene {
    let volume = marschner_lobb(32)
        .expect("a 32^3 volume is valid")
        .converted(voxel_type);
    let (lo, hi) = volume.voxels().range();
    let mut camera = Camera::orbit(volume.extent(), 30.0, 40.0, projection, 61, 47);
    camera.background = [0.1, 0.2, 0.3];
    Scene {
        transfer: TransferFunction::preset("rings", [lo, hi]).expect("a built-in preset"),
        volume,
        camera,
        sampling: Sampling {
            oversample,
            adaptive: None,
            correction,
            termination: 0.99,
            jitter: None,
            skip_empty: true,
            interpolation: Default::default(),
            blend: Default::default(),
            depth_threshold: Sampling::DEFAULT_DEPTH_THRESHOLD,
            cutaway: Default::default(),
        },
        lighting: None,
    }
}

/// The voxel types of the cases: all, or `--quick`'s two.
fn voxel_types(quick: bool) -> &'static [VoxelType] {
    match quick {
        true => &QUICK_VOXEL_TYPES,
        false => &VoxelType::ALL,
    }
}

/// Hardware interpolation's cases: `polyfit` at x5, both projections, every
/// voxel type (`--quick`: its two), early termination off, under
/// `compare::HARDWARE_FILTER`.
pub fn hardware_cases(quick: bool) -> Vec<(String, Scene)> {
    let types = voxel_types(quick);
    let mut cases = Vec::new();
    for &voxel_type in types {
        for projection in [Projection::Orthographic, Projection::Perspective] {
            let mut scene = scene(voxel_type, projection, 5, Correction::Polyfit);
            scene.sampling.termination = Sampling::NO_TERMINATION;
            scene.sampling.interpolation = crate::Interpolation::Hardware;
            let label = format!("{} {projection:?} hardware", voxel_type.name());
            cases.push((label, scene));
        }
    }
    cases
}

/// The matrix's scenes with labels, early termination off (a threshold: a
/// 1-ulp difference in opacity may stop one ray a segment before the other).
pub fn cases(quick: bool) -> Vec<(String, Scene)> {
    let (types, factors): (&[VoxelType], &[u32]) = match quick {
        true => (&QUICK_VOXEL_TYPES, &QUICK_FACTORS),
        false => (&VoxelType::ALL, &FACTORS),
    };
    let mut cases = Vec::new();
    for &voxel_type in types {
        for projection in [Projection::Orthographic, Projection::Perspective] {
            for &n in factors {
                for correction in Correction::ALL {
                    let mut scene = scene(voxel_type, projection, n, correction);
                    scene.sampling.termination = Sampling::NO_TERMINATION;
                    let label = format!("{} {projection:?} N={n} {correction}", voxel_type.name());
                    cases.push((label, scene));
                }
            }
        }
    }
    cases
}

/// The streamed cases (`gpu_check::streamed_scenes`): per voxel type
/// (`--quick`: its two), a per-segment method in perspective, `table` and
/// pre-integration orthographic, and adaptive levels.
pub fn streamed_cases(quick: bool) -> Vec<(String, Scene)> {
    let mut cases = Vec::new();
    for &voxel_type in voxel_types(quick) {
        for (projection, correction) in [
            (Projection::Perspective, Correction::Polyfit),
            (Projection::Orthographic, Correction::Table),
            (Projection::Orthographic, Correction::Preintegrated),
        ] {
            let label = format!("{} {projection:?} x3 {correction}", voxel_type.name());
            cases.push((label, scene(voxel_type, projection, 3, correction)));
        }
        let mut adaptive = scene(voxel_type, Projection::Perspective, 1, Correction::Pow);
        (adaptive.sampling.oversample, adaptive.sampling.adaptive) =
            Sampling::auto(ADAPTIVE_TARGET).expect("a target in (0, 1)");
        let label = format!(
            "{} Perspective auto:{ADAPTIVE_TARGET} pow",
            voxel_type.name()
        );
        cases.push((label, adaptive));
    }
    cases
}

/// The quad-texel cases (`gpu_check::quad_scenes`): the streamed cases, a
/// scene lit, with gradient opacity and a crop box (whose gradients and
/// dropped samples read the volume too) and a maximum-intensity projection.
pub fn quad_cases(quick: bool) -> Vec<(String, Scene)> {
    let mut cases = streamed_cases(quick);
    let mut lit = scene(
        VoxelType::U16,
        Projection::Perspective,
        3,
        Correction::Polyfit,
    );
    lit.lighting = Some(Lighting::default());
    lit.transfer.gradient_opacity =
        Some(GradientOpacity::new(vec![[0.0, 0.2], [2.0, 1.0]]).expect("valid points"));
    lit.sampling.cutaway.crop = Some([[4.0, 27.0], [0.0, 31.0], [6.5, 31.0]]);
    let mut maximum = scene(
        VoxelType::F32,
        Projection::Orthographic,
        5,
        Correction::None,
    );
    maximum.sampling.blend = Blend::Maximum;
    cases.push((
        "uint16 Perspective x3 polyfit lit, gradient opacity, cropped".into(),
        lit,
    ));
    cases.push(("float32 Orthographic x5 maximum".into(), maximum));
    cases
}

/// The target of the adaptive cases: on the matrix's scene it puts bricks at
/// N = 2 and 4, a quarter at 2 (rings' sharp edges ask for more samples than
/// most), so rays cross seams both ways.
pub const ADAPTIVE_TARGET: f32 = 0.02;

/// Adaptive sampling's cases (`--oversample auto:0.02`): every correction it
/// takes (all but `preintegrated`), both projections, every voxel type
/// (`--quick`: its two), early termination off.
pub fn adaptive_cases(quick: bool) -> Vec<(String, Scene)> {
    let types = voxel_types(quick);
    let mut cases = Vec::new();
    for &voxel_type in types {
        for projection in [Projection::Orthographic, Projection::Perspective] {
            for correction in Correction::ALL
                .into_iter()
                .filter(|c| !c.is_preintegrated())
            {
                let mut scene = scene(voxel_type, projection, 1, correction);
                scene.sampling.termination = Sampling::NO_TERMINATION;
                (scene.sampling.oversample, scene.sampling.adaptive) =
                    Sampling::auto(ADAPTIVE_TARGET).expect("a target in (0, 1)");
                let label = format!(
                    "{} {projection:?} auto:{ADAPTIVE_TARGET} {correction}",
                    voxel_type.name()
                );
                cases.push((label, scene));
            }
        }
    }
    cases
}
