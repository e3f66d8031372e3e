//! What each fuzz target does with one input, shared with the stable test
//! that replays the committed corpus (tests/integration/fuzz_corpus.rs includes this file
//! by path), so both run exactly the same code. Only `voxcast` is used here.

use voxcast::scene_file::{Defaults, SceneFile};
use voxcast::TransferFunction;

/// The label `nrrd_file` reads its input under; every error must name it.
pub const NRRD_LABEL: &str = "fuzz-input.nrrd";

/// A whole NRRD file as bytes: the header parser, the size checks and the
/// raw and gzip data readers, through `read_nrrd_bytes` (the code `read_nrrd`
/// runs on a file). It must not panic, abort or allocate by the header's word
/// (libFuzzer's -rss_limit_mb and -malloc_limit_mb catch that); every error
/// must name the input; what it reads must be a consistent volume.
pub fn nrrd_file(data: &[u8]) {
    match voxcast::volume::read_nrrd_bytes(data, NRRD_LABEL) {
        Ok(volume) => {
            let [x, y, z] = volume.dims();
            assert_eq!(volume.voxels().len() as u64, x as u64 * y as u64 * z as u64);
            assert!(volume.spacing().iter().all(|s| s.is_finite() && *s > 0.0));
            let (lo, hi) = volume.voxels().range();
            assert!(lo.is_finite() && hi.is_finite() && lo <= hi);
        }
        Err(e) => {
            let message = e.to_string();
            assert!(
                message.starts_with(NRRD_LABEL),
                "does not name the input: {message}"
            );
        }
    }
}

/// Transfer-function points as `--tf` gives them: parse, check, and on
/// success build the tables. It must not panic, and a function that passes
/// the checks must give tables of values in [0, 1].
pub fn transfer_points(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(points) = TransferFunction::parse_points(text) else {
        return;
    };
    let Ok(tf) = TransferFunction::new(points, [0.0, 1.0]) else {
        return;
    };
    for table in [tf.table(), tf.corrected_table(5)] {
        for entry in table {
            assert!(
                entry.iter().all(|c| (0.0..=1.0).contains(c)),
                "{text:?}: table entry {entry:?}"
            );
        }
    }
}

/// The largest built-in volume a fuzzed scene may ask for (the scene file
/// allows up to 1024^3; making one takes seconds and GiBs, not a parser bug).
const MAX_FUZZ_VOLUME_SIDE: u32 = 16;

/// A scene file's text: the TOML parser, the key checks and the scene
/// builder (transfer function, camera, sampling, lighting). Paths are
/// dropped (a fuzzer must not read arbitrary files) and the built-in volume
/// kept small. It must not panic; a scene it builds must validate and give
/// the renderers' constants.
pub fn scene_file(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(mut file) = SceneFile::parse(text) else {
        return;
    };
    file.volume.path = None;
    file.transfer.paraview = None;
    file.transfer.paraview_name = None;
    if file
        .volume
        .marschner_lobb_size
        .is_some_and(|n| n > MAX_FUZZ_VOLUME_SIDE)
    {
        return;
    }
    file.volume.marschner_lobb_size.get_or_insert(4);
    if let Ok(scene) = file.build(Defaults::RENDER) {
        scene.validate().expect("a built scene validates");
        voxcast::params::RaycastParams::new(&scene).expect("a built scene has constants");
    }
}

/// A ParaView colour-map preset's JSON: the preset parser and its control
/// points. It must not panic; points it gives must make a transfer function.
pub fn paraview_preset(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(preset) = voxcast::paraview::parse_preset(text, None) else {
        return;
    };
    if let Ok(points) = preset.control_points() {
        TransferFunction::new(points, [0.0, 1.0])
            .expect("a preset's points make a transfer function");
    }
}
