//! Replays every committed fuzz seed and crash repro (fuzz/corpus/<target>/)
//! through the very functions the fuzz targets call (fuzz/src/lib.rs,
//! included here by path), on stable: none may panic. The fuzzing itself
//! needs nightly and cargo-fuzz; see fuzz/Cargo.toml.

use std::path::Path;

#[path = "../../fuzz/src/lib.rs"]
mod targets;

/// Runs `target` on every file of `fuzz/corpus/<name>/`; returns how many.
fn replay(name: &str, target: fn(&[u8])) -> usize {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(name);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    for file in &files {
        let bytes = std::fs::read(file).unwrap();
        eprintln!("{}", file.display());
        target(&bytes);
    }
    files.len()
}

#[test]
fn nrrd_file_corpus() {
    assert!(replay("nrrd_file", targets::nrrd_file) >= 5);
}

#[test]
fn transfer_points_corpus() {
    assert!(replay("transfer_points", targets::transfer_points) >= 5);
}

#[test]
fn scene_file_corpus() {
    assert!(replay("scene_file", targets::scene_file) >= 5);
}

#[test]
fn paraview_preset_corpus() {
    assert!(replay("paraview_preset", targets::paraview_preset) >= 3);
}

/// The seeds reach the readers' success paths, not only their errors.
#[test]
fn nrrd_seeds_include_valid_files() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/nrrd_file");
    for name in [
        "u8_raw.nrrd",
        "u8_gzip.nrrd",
        "f32_gzip_skip.nrrd",
        "u16_be_lineskip.nrrd",
        "i8_directions.nrrd",
        "i16_skip_end.nrrd",
        "two_members.nrrd",
        "crlf.nrrd",
    ] {
        let bytes = std::fs::read(dir.join(name)).unwrap();
        let read = voxcast::volume::read_nrrd_bytes(&bytes, name);
        assert!(read.is_ok(), "{name}: {}", read.unwrap_err());
    }
}
