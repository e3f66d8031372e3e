//! NRRD reading: the real volumes in ../shared/data, small files written here
//! (attached and detached, raw and gzip, both byte orders), and bad input,
//! which must give an error naming the file, never a panic.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::common::files::{self, gzip, nrrd};
use voxcast::volume::read_nrrd;
use voxcast::{VoxelType, Voxels};

/// A file of this test's own in the target's scratch folder.
fn scratch(name: &str, bytes: &[u8]) -> PathBuf {
    let path = files::scratch_dir("nrrd").join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

/// This file's noise (its own seed, so its cases stay as they were written).
fn noise(n: usize) -> Vec<u8> {
    files::noise(0x2545_f491_4f6c_dd1d, n)
}

fn shared(name: &str, dims: [u32; 3], voxel_type: VoxelType, max: f64) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data")
        .join(name);
    let started = Instant::now();
    let volume = read_nrrd(&path).unwrap_or_else(|e| panic!("{e}"));
    let ms = started.elapsed().as_secs_f64() * 1e3;
    eprintln!("{name}: read in {ms:.0} ms");
    assert_eq!(volume.dims(), dims, "{name}");
    assert_eq!(volume.voxel_type(), voxel_type, "{name}");
    assert_eq!(volume.spacing(), [1.0; 3], "{name}");
    assert_eq!(volume.voxels().range(), (0.0, max), "{name}");
}

#[test]
fn engine() {
    shared("engine.nrrd", [256; 3], VoxelType::U8, 255.0);
}

#[test]
fn hydrogen() {
    shared("hydrogen.nrrd", [128; 3], VoxelType::U8, 250.0);
}

#[test]
fn nucleon() {
    shared("nucleon.nrrd", [41; 3], VoxelType::U8, 249.0);
}

#[test]
fn walnut() {
    shared("walnut.nrrd", [128, 96, 114], VoxelType::U16, 22526.0);
}

#[test]
fn mri_head() {
    shared("mri_head.nrrd", [256; 3], VoxelType::U8, 242.0);
}

const U16_VALUES: [u16; 8] = [0, 1, 255, 256, 4660, 32768, 65534, 65535];

#[test]
fn raw_uint16_in_both_byte_orders() {
    for (endian, to_bytes) in [
        ("little", u16::to_le_bytes as fn(u16) -> [u8; 2]),
        ("big", u16::to_be_bytes),
    ] {
        let data: Vec<u8> = U16_VALUES.iter().flat_map(|&v| to_bytes(v)).collect();
        let fields =
            format!("type: uint16\ndimension: 3\nsizes: 2 2 2\nendian: {endian}\nencoding: raw");
        let path = scratch(&format!("u16_{endian}.nrrd"), &nrrd(&fields, &data));
        let volume = read_nrrd(&path).unwrap();
        assert_eq!(
            volume.voxels(),
            &Voxels::U16(U16_VALUES.to_vec().into()),
            "{endian}"
        );
    }
}

#[test]
fn raw_float32_big_endian_with_spacings_and_comments() {
    let values = [
        -1.5f32, 0.0, 0.25, 1e-3, 7.0, -0.0, 3.5, 1e6, 2.0, -2.0, 0.5, 9.0,
    ];
    let data: Vec<u8> = values.iter().flat_map(|v| v.to_be_bytes()).collect();
    let fields = "# written by a test\ntype: float\ndimension: 3\nsizes: 3 2 2\n\
                  spacings: 0.5 1.25 2\nendian: big\nunits:=mm\nencoding: raw";
    let path = scratch("f32.nrrd", &nrrd(fields, &data));
    let volume = read_nrrd(&path).unwrap();
    assert_eq!(volume.dims(), [3, 2, 2]);
    assert_eq!(volume.spacing(), [0.5, 1.25, 2.0]);
    assert_eq!(volume.voxels(), &Voxels::F32(values.to_vec().into()));
}

#[test]
fn detached_header_with_line_and_byte_skip() {
    let data: Vec<u8> = U16_VALUES.iter().flat_map(|v| v.to_le_bytes()).collect();
    let raw = [b"a text preamble\nof two lines\nXYZ".as_slice(), &data].concat();
    scratch("detached.raw", &raw);
    // A detached header may end at the end of its file, without a blank line.
    let header = "NRRD0005\ntype: unsigned short int\ndimension: 3\nsizes: 2 2 2\n\
                  endian: little\nencoding: raw\ndata file: detached.raw\nline skip: 2\nbyte skip: 3";
    let path = scratch("detached.nhdr", header.as_bytes());
    let volume = read_nrrd(&path).unwrap();
    assert_eq!(volume.voxels(), &Voxels::U16(U16_VALUES.to_vec().into()));
}

#[test]
fn raw_byte_skip_minus_one_reads_the_end_of_the_file() {
    let data: Vec<u8> = (0..8).collect();
    let fields = "type: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nbyte skip: -1";
    let path = scratch(
        "skip_end.nrrd",
        &nrrd(fields, &[b"junk".as_slice(), &data].concat()),
    );
    assert_eq!(read_nrrd(&path).unwrap().voxels(), &Voxels::U8(data.into()));
}

#[test]
fn gzip_uint8_and_uint16_with_byte_skip() {
    let data = noise(4 * 5 * 6);
    let fields = "type: uint8\ndimension: 3\nsizes: 4 5 6\nencoding: gzip";
    let path = scratch("u8.nrrd", &nrrd(fields, &gzip(&data)));
    assert_eq!(read_nrrd(&path).unwrap().voxels(), &Voxels::U8(data.into()));

    // The byte skip counts decompressed bytes (teem's rule for compressed data).
    let data: Vec<u8> = U16_VALUES.iter().flat_map(|v| v.to_be_bytes()).collect();
    let fields =
        "type: uint16_t\ndimension: 3\nsizes: 2 2 2\nendian: big\nencoding: gz\nbyte skip: 5";
    let path = scratch(
        "u16.nrrd",
        &nrrd(fields, &gzip(&[b"12345".as_slice(), &data].concat())),
    );
    assert_eq!(
        read_nrrd(&path).unwrap().voxels(),
        &Voxels::U16(U16_VALUES.to_vec().into())
    );
}

#[test]
fn space_directions_give_spacings() {
    let fields = "type: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\
                  space: right-anterior-superior\n\
                  space directions: (-0.5,0,0) (0,0.75,0) (0,0,3)\nspace origin: (10,20,30)";
    let path = scratch("directions.nrrd", &nrrd(fields, &[0; 8]));
    assert_eq!(read_nrrd(&path).unwrap().spacing(), [0.5, 0.75, 3.0]);
}

#[test]
fn committed_tiny_files() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/nrrd");
    let u8s = read_nrrd(&dir.join("tiny_u8.nrrd")).unwrap();
    assert_eq!(u8s.voxels(), &Voxels::U8((0..8).map(|i| i * 30).collect()));
    let u16s = read_nrrd(&dir.join("tiny_u16_be.nhdr")).unwrap();
    assert_eq!(
        u16s.voxels(),
        &Voxels::U16((0..8).map(|i| i * 8000 + 1).collect())
    );
    assert_eq!(u16s.spacing(), [1.0, 2.0, 0.5]);
    let f32s = read_nrrd(&dir.join("tiny_f32_gzip.nrrd")).unwrap();
    assert_eq!(
        f32s.voxels(),
        &Voxels::F32((0..8).map(|i| i as f32 * 0.25 - 1.0).collect())
    );
}

#[test]
fn bad_input_is_an_error_naming_the_file() {
    const U8: &str = "type: uchar\ndimension: 3\nsizes: 4 4 4\nencoding";
    let cube = noise(64);
    let half_gzip = {
        let g = gzip(&noise(4096));
        g[..g.len() / 2].to_vec()
    };
    let mut random = noise(1 << 20);
    random
        .iter_mut()
        .filter(|b| **b == b'\n')
        .for_each(|b| *b = b' ');
    let nan: Vec<u8> = [1.0f32, f32::NAN, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("magic.nrrd", b"P5\n4 4\n255\n".to_vec(), "not a NRRD file"),
        (
            "version.nrrd",
            b"NRRD0009\ntype: uchar\n\n".to_vec(),
            "magic 'NRRD0009'",
        ),
        (
            "no_sizes.nrrd",
            nrrd("type: uchar\ndimension: 3\nencoding: raw", &cube),
            "'sizes'",
        ),
        (
            "dim2.nrrd",
            nrrd(
                "type: uchar\ndimension: 2\nsizes: 8 8\nencoding: raw",
                &cube,
            ),
            "dimension 2",
        ),
        (
            "zero.nrrd",
            nrrd(
                "type: uchar\ndimension: 3\nsizes: 0 4 4\nencoding: raw",
                &[],
            ),
            "at least 2 voxels",
        ),
        (
            "int32.nrrd",
            nrrd(
                "type: int\ndimension: 3\nsizes: 4 4 2\nencoding: raw",
                &cube,
            ),
            "NRRD type 'int' is not supported yet",
        ),
        (
            "ascii.nrrd",
            nrrd(&format!("{U8}: ascii"), b"1 2 3"),
            "encoding 'ascii'",
        ),
        (
            "bzip2.nrrd",
            nrrd(&format!("{U8}: bzip2"), &cube),
            "encoding 'bzip2'",
        ),
        (
            "short_raw.nrrd",
            nrrd(&format!("{U8}: raw"), &cube[..50]),
            "header claims 64 bytes",
        ),
        (
            "long_raw.nrrd",
            nrrd(&format!("{U8}: raw"), &noise(65)),
            "file holds 65",
        ),
        (
            "short_gzip.nrrd",
            nrrd(
                "type: uchar\ndimension: 3\nsizes: 16 16 16\nencoding: gzip",
                &half_gzip,
            ),
            "truncated",
        ),
        (
            "long_gzip.nrrd",
            nrrd(&format!("{U8}: gzip"), &gzip(&noise(65))),
            "more data than the header claims",
        ),
        (
            "not_gzip.nrrd",
            nrrd(&format!("{U8}: gzip"), &cube),
            "corrupt gzip",
        ),
        (
            "huge.nrrd",
            nrrd(
                "type: uchar\ndimension: 3\nsizes: 100000 100000 100000\nencoding: gzip",
                &gzip(&cube),
            ),
            "exceeds",
        ),
        (
            // Within the size limits but far more than the stream holds: no huge allocation.
            "huge_gzip.nrrd",
            nrrd(
                "type: float\ndimension: 3\nsizes: 2048 2048 2048\nencoding: gzip",
                &gzip(&cube),
            ),
            "truncated",
        ),
        (
            "nan.nrrd",
            nrrd(
                "type: float\ndimension: 3\nsizes: 2 2 2\nencoding: raw",
                &nan,
            ),
            "non-finite",
        ),
        (
            "missing_data.nhdr",
            nrrd(&format!("{U8}: raw\ndata file: no_such.raw"), &[]),
            "no_such.raw",
        ),
        (
            "no_blank.nrrd",
            b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n".to_vec(),
            "blank line",
        ),
        (
            "cut_header.nrrd",
            b"NRRD0004\ntype: uchar\ndimension: 3".to_vec(),
            "blank line",
        ),
        (
            "tilted.nrrd",
            nrrd(
                &format!("{U8}: raw\nspace directions: (1,1,0) (0,1,0) (0,0,1)"),
                &cube,
            ),
            "axis-aligned",
        ),
        ("random.bin", random.clone(), "not a NRRD file"),
        (
            "endless.nrrd",
            [b"NRRD0004\n".as_slice(), &random].concat(),
            "64 KiB",
        ),
    ];
    for (name, bytes, word) in cases {
        let path = scratch(name, &bytes);
        let message = match read_nrrd(&path) {
            Ok(_) => panic!("{name}: read without an error"),
            Err(e) => e.to_string(),
        };
        eprintln!("{message}");
        assert!(
            message.contains(word),
            "{name}: expected '{word}' in: {message}"
        );
        let shown = path.display().to_string();
        assert!(
            message.contains(&shown),
            "{name}: does not name the file: {message}"
        );
    }
}
