//! Quad texels (src/gpu/quads.rs, `Tuning::quads`, `render --quads`): the
//! frames of voxel texels, bit for bit, sample for sample.

use std::process::Command;

use crate::common;

/// The check's quad cases (`voxcast check`): every voxel type, both
/// projections, a per-segment method, `table`, pre-integration, adaptive
/// levels, a lit scene with gradient opacity and a crop box, a projection.
#[test]
fn quad_texels_render_the_frames_of_voxel_texels() {
    let gpu = common::gpu();
    let cases = voxcast::gpu_check::matrix::quad_cases(false);
    let count = cases.len();
    let section = voxcast::gpu_check::quad_scenes("quad texels", &gpu, cases);
    common::assert_section_passed(&gpu, &section, count);
}

fn voxcast(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_voxcast"))
        .args(args)
        .output()
        .expect("voxcast runs")
}

fn voxcast_json(args: &[&str]) -> serde_json::Value {
    let out = voxcast(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{args:?}: {stderr}");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{args:?}: {e}"))
}

/// `--quads on` and `off` give the same image and samples; `auto` takes
/// quads on lavapipe for more than one frame, but not for a streamed volume
/// or the probe; what cannot take quads refuses `--quads on` with the reason.
#[test]
fn render_quads_lays_out_the_volume_image_and_refuses_what_cannot_take_it() {
    let gpu = common::gpu();
    let dir = common::files::scratch_dir("quads");
    let out = dir.join("out.png");
    let out = out.to_str().unwrap();
    let scene = [
        "render",
        "--ml-size",
        "24",
        "--ml-type",
        "int16",
        "--size",
        "40x32",
        "--json",
        "--out",
        out,
    ];
    let render = |flags: &[&str]| voxcast_json(&[&scene[..], flags].concat());
    let (on, off) = (render(&["--quads", "on"]), render(&["--quads", "off"]));
    assert_eq!(on["shader"]["quads"], true, "{on}");
    assert_eq!(off["shader"]["quads"], false, "{off}");
    assert_eq!(on["image_digest"], off["image_digest"]);
    assert_eq!(on["samples"], off["samples"]);
    let lavapipe = common::is_lavapipe(&gpu);
    assert_eq!(render(&["--frames", "2"])["shader"]["quads"], lavapipe);
    for one_frame_or_no_quads in [
        &[][..],
        &["--frames", "2", "--stream"],
        &["--frames", "2", "--probe"],
    ] {
        let json = render(one_frame_or_no_quads);
        assert_eq!(json["shader"]["quads"], false, "{one_frame_or_no_quads:?}");
    }
    let probes = [render(&["--probe", "--quads", "on"]), render(&["--probe"])];
    assert_eq!(probes[0]["shader"]["quads"], true);
    assert_eq!(probes[0]["image_digest"], probes[1]["image_digest"]);
    for (flags, says) in [
        (
            &["--interpolation", "hardware"][..],
            "quad texels need exact interpolation",
        ),
        (&["--backend", "cpu"][..], "it takes --backend gpu"),
        (
            &["--memory-budget", "1MiB"][..],
            "bricks take a voxel a texel",
        ),
    ] {
        let refused = voxcast(&[&scene[..], &["--quads", "on"], flags].concat());
        let stderr = String::from_utf8_lossy(&refused.stderr);
        assert!(
            !refused.status.success() && stderr.contains(says),
            "{flags:?}: {stderr}"
        );
    }
}
