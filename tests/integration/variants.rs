//! Each pipeline carries only the code its scene uses: the SPIR-V module built
//! for a scene (exactly the words handed to vkCreateShaderModule) is inspected
//! instruction by instruction. `cargo test --test integration variants:: -- --nocapture`
//! prints the table.

use crate::common;
use voxcast::gpu::raycast::variant;
use voxcast::shader::{inventory, raycast, Inventory};
use voxcast::{Correction, Lighting, Projection, Scene, VoxelType};

fn scene(correction: Correction, lighting: bool, jitter: bool) -> Scene {
    let mut scene = common::scene(VoxelType::U8, Projection::Perspective, 5, correction);
    scene.lighting = lighting.then(Lighting::default);
    scene.sampling.jitter = jitter.then_some(7);
    scene
}

fn inspect(scene: &Scene) -> Inventory {
    inventory(&raycast(variant(scene)).unwrap())
}

fn has(found: &Inventory, function: &str) -> bool {
    found.functions.iter().any(|f| f == function)
}

#[test]
fn pipelines_hold_only_what_their_scene_uses() {
    println!(
        "{:<16} {:<8} {:<6} {:>15} {:>14} {:>12}  functions",
        "correction", "lighting", "jitter", "pow/exp/log", "volume reads", "instructions"
    );
    for correction in Correction::ALL {
        for (lighting, jitter) in [(false, false), (true, false), (false, true)] {
            let found = inspect(&scene(correction, lighting, jitter));
            println!(
                "{:<16} {:<8} {:<6} {:>15} {:>14} {:>12}  {}",
                correction.name(),
                lighting,
                jitter,
                found.transcendentals,
                found.volume_samples,
                found.instructions,
                found.functions.join(" ")
            );
            // Lighting alone brings the gradient's six extra volume reads and
            // the specular pow; jitter alone brings the hash. Every method
            // reads the volume at one call site (the leap reads the
            // clear-cell bits, not the volume), and skips with clear cells;
            // pre-integration at five: the samples, the sample before a
            // pass's or clipped run's first segment and again after a leap,
            // the last sample after a leap over it, and the ray's exit.
            let sites = if correction.is_preintegrated() { 5 } else { 1 };
            let reads = sites + if lighting { 6 } else { 0 };
            assert_eq!(found.volume_samples, reads, "{correction} {found:?}");
            assert!(has(&found, "clear_cell"), "{correction} {found:?}");
            assert_eq!(has(&found, "shade"), lighting);
            assert_eq!(has(&found, "jitter_offset"), jitter);
            // Only pow, pow-target and pre-integration (the pow of the
            // ray's last, shorter interval) need transcendentals.
            let needed = match correction {
                Correction::Pow | Correction::Preintegrated => 1,
                Correction::PowTarget => 2, // pow and exp2
                _ => 0,
            } + lighting as usize;
            assert_eq!(found.transcendentals, needed, "{correction} {found:?}");
            // Each method's code, and no other method's.
            assert_eq!(has(&found, "pow_correct"), correction == Correction::Pow);
            assert_eq!(has(&found, "exact_root"), correction == Correction::Exact);
            // pow-target refines its fitted root as polyfit-refined does.
            let refines = matches!(
                correction,
                Correction::PolyfitRefined | Correction::PowTarget
            );
            assert_eq!(has(&found, "refine_root"), refines);
            assert_eq!(
                has(&found, "pow_target"),
                correction == Correction::PowTarget
            );
            assert!(
                !has(&found, "segment_factor"),
                "the run-time switch is the bench's"
            );
        }
    }
    // `none` has no correction code at all: its module is the table method's
    // (whose correction lives in the transfer-function table) word for word.
    let none = raycast(variant(&scene(Correction::None, false, false))).unwrap();
    let table = raycast(variant(&scene(Correction::Table, false, false))).unwrap();
    assert_eq!(none, table);
    let polyfit = inspect(&scene(Correction::Polyfit, false, false));
    assert!(inventory(&none).instructions < polyfit.instructions);
    assert!(!inventory(&none)
        .functions
        .iter()
        .any(|f| f.contains("root") || f.contains("factor")));
}

/// Volumes keep their native type on the GPU: each voxel type has its own
/// module (its storage-image format), and the device holds the voxels at
/// their native size (four a texel with quad texels, src/gpu/quads.rs).
#[test]
fn volumes_stay_native_on_the_gpu() {
    let gpu = common::gpu();
    let mut modules = Vec::new();
    for voxel_type in VoxelType::ALL {
        let mut scene = scene(Correction::Polyfit, false, false);
        scene.volume = scene.volume.converted(voxel_type);
        let words = raycast(variant(&scene)).unwrap();
        assert!(!modules.contains(&words), "{voxel_type:?} shares a module");
        modules.push(words);
        let prepared = voxcast::gpu::raycast::PreparedScene::new(&gpu, &scene).unwrap();
        let per_texel = match prepared.variant().quads {
            true => voxcast::gpu::quads::VOXELS_PER_QUAD,
            false => 1,
        };
        let voxels = scene.volume.voxels().len() as u64 * per_texel;
        let native = voxels * voxel_type.size() as u64;
        let bytes = prepared.volume_bytes();
        // Allocations round up to the device's alignment (a few KiB at most here).
        assert!(
            bytes >= native && bytes < native + 64 * 1024,
            "{voxel_type:?}: {bytes} bytes on the device for {native} bytes of voxels"
        );
    }
    common::assert_no_validation_errors(&gpu);
}
