//! A volume streamed into the device a slab at a time
//! (`PreparedScene::streamed`, `render --stream`) renders the frames of the
//! same volume in memory, bit for bit, sample for sample.

use std::process::Command;

use voxcast::camera::Projection;
use voxcast::correction::Correction;
use voxcast::gpu::raycast::{PreparedScene, Rebuild, Tuning};
use voxcast::scene::Blend;
use voxcast::transfer::TransferFunction;
use voxcast::volume::{ReadByBox, VoxelType};

use crate::common;

/// The fewest slices a slab may hold: every slab of the 32^3 test volume
/// is one of the alignment's least (16 cell slices with skipping, 2 voxel
/// slices without).
fn thin_slabs() -> Tuning {
    Tuning {
        slab_bytes: 1,
        ..Tuning::default()
    }
}

/// The check's streamed cases (`voxcast check`), and scenes without
/// skipping (the upload alone streams) and a projection (no skipping
/// either): the same frames as the volume read whole.
#[test]
fn a_streamed_volume_renders_the_volume_in_memory() {
    let gpu = common::gpu();
    let mut cases = voxcast::gpu_check::matrix::streamed_cases(false);
    let base = common::scene(VoxelType::U16, Projection::Perspective, 2, Correction::Pow);
    let mut unskipped = base.clone();
    unskipped.sampling.skip_empty = false;
    let mut projection = base.clone();
    projection.sampling.blend = Blend::Maximum;
    projection.sampling.correction = Correction::None;
    cases.extend([
        ("unskipped".into(), unskipped),
        ("maximum".into(), projection),
    ]);
    let count = cases.len();
    let section = voxcast::gpu_check::streamed_scenes("streamed", &gpu, cases);
    common::assert_section_passed(&gpu, &section, count);
}

#[test]
fn a_streamed_scene_takes_a_new_transfer_function() {
    let gpu = common::gpu();
    let scene = common::scene(
        VoxelType::U8,
        Projection::Perspective,
        4,
        Correction::Polyfit,
    );
    let source = ReadByBox(&scene.volume);
    let mut other = scene.clone();
    other.transfer = TransferFunction::preset("ramp", scene.transfer.window).unwrap();
    let mut prepared =
        PreparedScene::streamed(&gpu, &scene.settings(), &source, thin_slabs()).unwrap();
    let before = prepared.frame(&gpu).unwrap();
    for rebuild in [Rebuild::Always, Rebuild::WhereNeeded] {
        prepared
            .set_transfer_from(&gpu, &other.settings(), &source, rebuild)
            .unwrap();
        let after = prepared.frame(&gpu).unwrap();
        let fresh = PreparedScene::new(&gpu, &other)
            .unwrap()
            .frame(&gpu)
            .unwrap();
        common::assert_same_frame(&after, &fresh, &format!("{rebuild:?}"));
        assert_eq!(
            after.rect, fresh.rect,
            "the culled rectangle follows the grid"
        );
        assert_ne!(after.sample_counts, before.sample_counts);
    }
    // Not a volume of another shape.
    let smaller = voxcast::volume::marschner_lobb(16).unwrap();
    let wrong = prepared.set_transfer_from(&gpu, &other.settings(), &smaller, Rebuild::Always);
    assert!(wrong.is_err());
    common::assert_no_validation_errors(&gpu);
}

fn voxcast_json(args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_voxcast"))
        .args(args)
        .output()
        .expect("voxcast runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{args:?}: {stderr}");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{args:?}: {e}"))
}

#[test]
fn render_stream_renders_the_same_image_from_a_file_and_the_built_in_volume() {
    let dir = common::files::scratch_dir("streaming");
    let file = dir.join("volume.nrrd");
    let volume = voxcast::volume::marschner_lobb_as(24, VoxelType::U16).unwrap();
    let fields = "type: uint16\ndimension: 3\nsizes: 24 24 24\nencoding: gzip\nendian: little";
    let data = common::files::gzip(&volume.voxels().as_le_bytes());
    std::fs::write(&file, common::files::nrrd(fields, &data)).unwrap();
    let out = dir.join("out.png");
    let out = out.to_str().unwrap();
    let file = file.to_str().unwrap();
    for volume in [
        &["--volume", file][..],
        &["--ml-size", "40", "--ml-type", "uint8"][..],
    ] {
        let common = [
            &["render"],
            volume,
            &["--size", "48x40", "--json", "--out", out],
        ]
        .concat();
        let whole = voxcast_json(&common);
        let streamed = voxcast_json(&[&common[..], &["--stream"]].concat());
        assert_eq!(streamed["streamed"], true, "{volume:?}");
        assert_eq!(whole["streamed"], false, "{volume:?}");
        assert_eq!(
            streamed["image_digest"], whole["image_digest"],
            "{volume:?}"
        );
        assert_eq!(streamed["samples"], whole["samples"], "{volume:?}");
        assert!(streamed["transfer_change_ms"]["rebuilt"].is_number());
    }
    // What needs the volume in memory, or streams already, refuses it.
    for (flags, says) in [
        (&["--backend", "cpu"][..], "--stream renders on the GPU"),
        (&["--probe"][..], "--stream renders on the GPU"),
        (&["--orbit", "4"][..], "without --orbit"),
        (
            &["--memory-budget", "64MiB"][..],
            "without mpirun and --memory-budget",
        ),
    ] {
        let refused = Command::new(env!("CARGO_BIN_EXE_voxcast"))
            .args([&["render", "--stream", "--out", out][..], flags].concat())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&refused.stderr);
        assert!(
            !refused.status.success() && stderr.contains(says),
            "{flags:?}: {stderr}"
        );
    }
}
