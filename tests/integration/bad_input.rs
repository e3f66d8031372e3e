//! Malformed volume files through the binary, as a user meets them: every case
//! must exit with 1 (or 2 for flags clap rejects), print a message that names
//! the file and says what is wrong, never panic, finish within seconds, and
//! refuse a header's claim before allocating it (the refused cases run with
//! the address space capped at 1 GiB, so a reader that reserved a claimed
//! 8 GiB would fail with "out of memory" instead of the expected message).
//!
//! The files are written here, into the target's scratch folder, except the
//! handful of tiny ones committed in tests/data/bad_input/ (each listed in
//! `committed_files_are_refused`). cli.rs covers bad flags; nrrd.rs the
//! reader's messages through the library.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::files::{self, gzip, nrrd};
use voxcast::volume::read_nrrd;
use voxcast::Voxels;

/// No case may take longer than this (a hang is a failure).
const TIMEOUT: Duration = Duration::from_secs(30);
/// The address space of a refused case, in KiB: far below the claims tested.
const MEMORY_CAP_KIB: u64 = 1 << 20;

fn scratch_dir() -> PathBuf {
    files::scratch_dir("bad_input")
}

/// A file of this test's own in the scratch folder.
fn scratch(name: &str, bytes: &[u8]) -> PathBuf {
    let path = scratch_dir().join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

/// This file's noise (its own seed, so its cases stay as they were written).
fn noise(n: usize) -> Vec<u8> {
    files::noise(0x9e37_79b9_7f4a_7c15, n)
}

fn floats(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// What a run of the binary gave.
struct Run {
    code: Option<i32>,
    stderr: String,
    elapsed: Duration,
}

/// Runs `voxcast args...`, with the address space capped when `capped`;
/// kills it and fails past [`TIMEOUT`].
fn voxcast(args: &[&str], capped: bool) -> Run {
    let binary = env!("CARGO_BIN_EXE_voxcast");
    let mut command = if capped {
        let mut c = Command::new("sh");
        c.arg("-c")
            .arg(format!("ulimit -v {MEMORY_CAP_KIB} && exec \"$0\" \"$@\""))
            .arg(binary);
        c
    } else {
        Command::new(binary)
    };
    let started = Instant::now();
    let mut child = command
        .args(args) // VOXCAST_VALIDATION is inherited (CI requires the layer)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the voxcast binary runs");
    // Read stderr on a thread, so a chatty child cannot block on a full pipe.
    let mut pipe = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        std::io::Read::read_to_string(&mut pipe, &mut text).ok();
        text
    });
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > TIMEOUT {
            child.kill().ok();
            child.wait().ok();
            panic!("voxcast {args:?} ran past {TIMEOUT:?}: a hang");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Run {
        code: status.code(),
        stderr: reader.join().unwrap(),
        elapsed: started.elapsed(),
    }
}

/// One malformed input: the file, extra flags, and what the message must say.
struct Case {
    path: PathBuf,
    flags: Vec<String>,
    words: Vec<&'static str>,
}

fn case(name: &str, bytes: &[u8], words: &[&'static str]) -> Case {
    Case {
        path: scratch(name, bytes),
        flags: Vec::new(),
        words: words.to_vec(),
    }
}

/// A raw file read with `flags` (--dims, --type, ...).
fn raw_case(name: &str, bytes: &[u8], flags: &str, words: &[&'static str]) -> Case {
    Case {
        flags: flags.split_whitespace().map(String::from).collect(),
        ..case(name, bytes, words)
    }
}

/// Renders every case, and checks exit code, message, no panic, time.
fn check(cases: &[Case], capped: bool) {
    let out = scratch_dir().join("never-written.png");
    let mut failures = Vec::new();
    for case in cases {
        let shown = case.path.display().to_string();
        let mut args = vec!["render", "--volume", &shown, "--out", out.to_str().unwrap()];
        args.extend(case.flags.iter().map(String::as_str));
        let run = voxcast(&args, capped);
        let message = run.stderr.trim_end();
        eprintln!("[{:.2} s] {message}", run.elapsed.as_secs_f64());
        let mut wrong = Vec::new();
        if !matches!(run.code, Some(1 | 2)) {
            wrong.push(format!("exit code {:?}, not 1 or 2", run.code));
        }
        if message.contains("panicked") {
            wrong.push("it panicked".into());
        }
        if !message.contains(&shown) {
            wrong.push("the message does not name the file".into());
        }
        if message.lines().count() != 1 || !message.starts_with("voxcast: error: ") {
            wrong.push("not one 'voxcast: error: ' line".into());
        }
        for word in &case.words {
            if !message.contains(word) {
                wrong.push(format!("no '{word}' in the message"));
            }
        }
        if !wrong.is_empty() {
            failures.push(format!(
                "{shown} {:?}: {}\n  {message}",
                case.flags,
                wrong.join("; ")
            ));
        }
    }
    assert!(!out.exists(), "a refused case wrote an image");
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

const U8_4: &str = "type: uchar\ndimension: 3\nsizes: 4 4 4";

#[test]
fn gzip_damage_is_refused() {
    let data = noise(4096);
    let whole = gzip(&data);
    let mut flipped = whole.clone();
    let middle = flipped.len() / 2;
    flipped[middle..middle + 16]
        .iter_mut()
        .for_each(|b| *b ^= 0x5a);
    let mut bad_trailer = whole.clone();
    let n = bad_trailer.len();
    bad_trailer[n - 8] ^= 1; // the CRC32 of the data
    let fields = "type: uchar\ndimension: 3\nsizes: 16 16 16\nencoding: gzip";
    let cases = [
        case(
            "truncated.nrrd",
            &nrrd(fields, &whole[..whole.len() / 2]),
            &["gzip data is truncated"],
        ),
        case(
            "truncated_trailer.nrrd",
            &nrrd(fields, &whole[..whole.len() - 4]),
            &["truncated"],
        ),
        case(
            "header_only.nrrd",
            &nrrd(fields, &whole[..10]),
            &["truncated"],
        ),
        case("no_data.nrrd", &nrrd(fields, &[]), &["truncated"]),
        case(
            "flipped.nrrd",
            &nrrd(fields, &flipped),
            &["corrupt gzip data"],
        ),
        case(
            "bad_crc.nrrd",
            &nrrd(fields, &bad_trailer),
            &["corrupt gzip data"],
        ),
        case(
            "not_gzip.nrrd",
            &nrrd(fields, &data),
            &["corrupt gzip data"],
        ),
        case(
            "trailing_garbage.nrrd",
            &nrrd(fields, &[whole.as_slice(), b"garbage!"].concat()),
            &["followed by bytes that are not gzip data (\"garbage!\"), at the end of the stream"],
        ),
        case(
            "gzip_more.nrrd",
            &nrrd(fields, &gzip(&noise(4097))),
            &["more data than the header claims (4096 bytes)"],
        ),
        case(
            "gzip_less.nrrd",
            &nrrd(fields, &gzip(&noise(4095))),
            &["header claims 4096 bytes, the stream holds 4095"],
        ),
        case(
            "skip_past_end.nrrd",
            &nrrd(&format!("{fields}\nbyte skip: 5000"), &whole),
            &["'byte skip: 5000' goes past the end"],
        ),
    ];
    check(&cases, true);
}

#[test]
fn wrong_magic_and_broken_headers_are_refused() {
    let mut binary_line = b"NRRD0004\n".to_vec();
    binary_line.extend((0..300).map(|i| 0x80 + (i % 0x7f) as u8));
    binary_line.extend(b"\n\n");
    let mut long_line = b"NRRD0004\ntype: uchar\nsizes: ".to_vec();
    long_line.extend(vec![b'7'; 10_000]);
    long_line.extend(b" 4 4");
    long_line.extend(b"\ndimension: 3\nencoding: raw\n\n");
    let cases = [
        case("random.bin", &noise(5000), &["not a NRRD file"]),
        case("empty.nrrd", b"", &["not a NRRD file"]),
        case("png.nrrd", b"\x89PNG\r\n\x1a\n", &["not a NRRD file"]),
        case("nrrd_only.nrrd", b"NRRD", &["magic 'NRRD'", "blank line"]),
        case(
            "nrrd_garbage.nrrd",
            &[b"NRRD".as_slice(), &noise(200), b"\n\n"].concat(),
            &["NRRD magic 'NRRD[binary data]' is not supported"],
        ),
        case(
            "binary_header.nrrd",
            &binary_line,
            &["header line '[binary data]' is not 'field: value'"],
        ),
        case(
            "non_utf8_type.nrrd",
            &[
                b"NRRD0004\ntype: uchar\xe9\ndimension: 3\nsizes: 4 4 4\nencoding: raw\n\n"
                    .as_slice(),
                &noise(64),
            ]
            .concat(),
            &["header line 'type: uchar\\u{fffd}' holds bytes that are not text (invalid UTF-8)"],
        ),
        case(
            "long_line.nrrd",
            &long_line,
            &["exceeds voxcast's limit", "..."],
        ),
        case(
            "no_blank_line.nrrd",
            &[b"NRRD0004\n".as_slice(), &vec![b'x'; 70_000]].concat(),
            &["no blank line", "64 KiB"],
        ),
        case(
            "twice.nrrd",
            &nrrd(&format!("{U8_4}\nencoding: raw\nsizes: 4 4 4"), &noise(64)),
            &["'sizes' appears twice"],
        ),
        case(
            "no_type.nrrd",
            &nrrd("dimension: 3\nsizes: 4 4 4\nencoding: raw", &noise(64)),
            &["no 'type' field"],
        ),
        case(
            "no_encoding.nrrd",
            &nrrd(U8_4, &noise(64)),
            &["no 'encoding' field"],
        ),
    ];
    check(&cases, true);
}

#[test]
fn bad_sizes_types_and_encodings_are_refused() {
    let raw = |fields: &str| nrrd(&format!("{fields}\nencoding: raw"), &noise(64));
    let typed = |t: &str| {
        nrrd(
            &format!("type: {t}\ndimension: 3\nsizes: 4 4 4\nencoding: raw"),
            &noise(64),
        )
    };
    let encoded = |e: &str| nrrd(&format!("{U8_4}\nencoding: {e}"), &noise(64));
    let cases = [
        case(
            "zero.nrrd",
            &raw("type: uchar\ndimension: 3\nsizes: 0 4 4"),
            &["0x4x4", "at least 2 voxels"],
        ),
        case(
            "one.nrrd",
            &raw("type: uchar\ndimension: 3\nsizes: 4 1 4"),
            &["4x1x4", "at least 2 voxels"],
        ),
        case(
            "negative.nrrd",
            &raw("type: uchar\ndimension: 3\nsizes: 4 -4 4"),
            &["-4 is negative"],
        ),
        case(
            "words.nrrd",
            &raw("type: uchar\ndimension: 3\nsizes: 4 four 4"),
            &["'four' is not a number"],
        ),
        case(
            "float_size.nrrd",
            &raw("type: uchar\ndimension: 3\nsizes: 4 4.5 4"),
            &["'4.5' is not a number"],
        ),
        case(
            "two_sizes.nrrd",
            &raw("type: uchar\ndimension: 3\nsizes: 4 4"),
            &["it gives 2"],
        ),
        case(
            "four_sizes.nrrd",
            &raw("type: uchar\ndimension: 3\nsizes: 1 4 4 4"),
            &["it gives 4"],
        ),
        // Each beyond u32, their product beyond u64.
        case(
            "overflow.nrrd",
            &raw("type: uchar\ndimension: 3\nsizes: 18446744073709551617 4294967296 4294967296"),
            &["18446744073709551617 voxels along axis 0 exceeds voxcast's limit of 16384"],
        ),
        // Each within u32, their product beyond u64 when multiplied in u64 naively.
        case(
            "overflow_u32.nrrd",
            &raw("type: float\ndimension: 3\nsizes: 4294967295 4294967295 4294967295"),
            &["exceeds voxcast's limit of 16384"],
        ),
        case(
            "huge_claim.nrrd",
            &raw("type: uchar\ndimension: 3\nsizes: 16384 16384 16384"),
            &["4398046511104 voxels exceeds voxcast's limit"],
        ),
        case(
            "dimension2.nrrd",
            &raw("type: uchar\ndimension: 2\nsizes: 8 8"),
            &["dimension 2 is not supported"],
        ),
        case(
            "dimension4.nrrd",
            &raw("type: uchar\ndimension: 4\nsizes: 1 4 4 4"),
            &["dimension 4 is not supported"],
        ),
        case(
            "dimension_x.nrrd",
            &raw("type: uchar\ndimension: three\nsizes: 4 4 4"),
            &["dimension three"],
        ),
        case(
            "double.nrrd",
            &typed("double"),
            &["NRRD type 'double' is not supported"],
        ),
        case(
            "int32.nrrd",
            &typed("int"),
            &["NRRD type 'int' is not supported"],
        ),
        case("block.nrrd", &typed("block"), &["NRRD type 'block'"]),
        case("banana.nrrd", &typed("banana"), &["NRRD type 'banana'"]),
        case(
            "bzip2.nrrd",
            &encoded("bzip2"),
            &["encoding 'bzip2' is not supported"],
        ),
        case("hex.nrrd", &encoded("hex"), &["encoding 'hex'"]),
        case("ascii.nrrd", &encoded("ascii"), &["encoding 'ascii'"]),
        case(
            "endian.nrrd",
            &raw("type: ushort\ndimension: 3\nsizes: 4 4 2\nendian: middle"),
            &["endian 'middle'"],
        ),
        case(
            "byte_skip.nrrd",
            &raw(&format!("{U8_4}\nbyte skip: -7")),
            &["'byte skip: -7'"],
        ),
        case(
            "line_skip.nrrd",
            &raw(&format!("{U8_4}\nline skip: 1000")),
            &["'line skip: 1000' goes past the end"],
        ),
    ];
    check(&cases, true);
}

#[test]
fn lying_headers_are_refused_before_allocating() {
    let u8s = |sizes: &str, encoding: &str| {
        format!("type: uchar\ndimension: 3\nsizes: {sizes}\nencoding: {encoding}")
    };
    let cases = [
        case(
            "more_raw.nrrd",
            &nrrd(&u8s("4 4 4", "raw"), &noise(32)),
            &["header claims 64 bytes of voxels, file holds 32"],
        ),
        // Extra data is refused too: the header or the file is wrong.
        case(
            "less_raw.nrrd",
            &nrrd(&u8s("4 4 4", "raw"), &noise(65)),
            &["header claims 64 bytes of voxels, file holds 65"],
        ),
        // 8 GiB, the largest volume voxcast accepts, claimed by a few bytes.
        case(
            "8gib_raw.nrrd",
            &nrrd(&u8s("2048 2048 2048", "raw"), &noise(64)),
            &["header claims 8589934592 bytes of voxels, file holds 64"],
        ),
        case(
            "8gib_raw_skip.nrrd",
            &nrrd(
                &format!("{}\nbyte skip: -1", u8s("2048 2048 2048", "raw")),
                &noise(64),
            ),
            &["header claims 8589934592 bytes of voxels"],
        ),
        case(
            "8gib_gzip.nrrd",
            &nrrd(&u8s("2048 2048 2048", "gzip"), &gzip(&noise(64))),
            &["gzip data is truncated: header claims 8589934592 bytes, the stream holds 64"],
        ),
        // 32 GiB of floats from a stream of 1 MiB of zeros (1 KiB compressed).
        case(
            "32gib_gzip.nrrd",
            &nrrd(
                "type: float\nendian: little\ndimension: 3\nsizes: 2048 2048 2048\nencoding: gzip",
                &gzip(&vec![0; 1 << 20]),
            ),
            &["header claims 34359738368 bytes, the stream holds 1048576"],
        ),
    ];
    check(&cases, true);
}

#[test]
fn detached_headers_naming_no_data_are_refused() {
    let dir = scratch_dir();
    let detached = |name: &str| nrrd(&format!("{U8_4}\nencoding: raw\ndata file: {name}"), b"");
    std::fs::create_dir_all(dir.join("a_folder.raw")).unwrap();
    scratch("short.raw", &noise(10));
    let cases = [
        case(
            "missing.nhdr",
            &detached("no_such.raw"),
            &["data file", "no_such.raw", "No such file"],
        ),
        case(
            "folder.nhdr",
            &detached("a_folder.raw"),
            &["a_folder.raw", "is a directory"],
        ),
        case("dot.nhdr", &detached("."), &["is a directory"]),
        case(
            "itself.nhdr",
            &detached("itself.nhdr"),
            &["names the header file itself"],
        ),
        case(
            "short_data.nhdr",
            &detached("short.raw"),
            &[
                "short.raw",
                "header claims 64 bytes of voxels, file holds 10",
            ],
        ),
        case("list.nhdr", &detached("LIST"), &["'data file: LIST'"]),
        case(
            "numbered.nhdr",
            &detached("slice%03d.raw 1 4 1"),
            &["numbered data files"],
        ),
    ];
    check(&cases, true);
}

#[test]
fn non_finite_floats_are_refused_with_their_index() {
    let float_nrrd = |values: &[f32]| {
        nrrd(
            "type: float\nendian: little\ndimension: 3\nsizes: 2 2 2\nencoding: raw",
            &floats(values),
        )
    };
    let values = [0.25f32; 8];
    let with = |i: usize, v: f32| {
        let mut values = values;
        values[i] = v;
        values
    };
    let cases = [
        case(
            "nan.nrrd",
            &float_nrrd(&with(5, f32::NAN)),
            &["non-finite voxel (NaN) at index 5"],
        ),
        case(
            "inf.nrrd",
            &float_nrrd(&with(7, f32::INFINITY)),
            &["non-finite voxel (inf) at index 7"],
        ),
        case(
            "neg_inf.nrrd",
            &float_nrrd(&with(1, f32::NEG_INFINITY)),
            &["(-inf) at index 1"],
        ),
        case(
            "nan_gzip.nrrd",
            &nrrd(
                "type: float\nendian: little\ndimension: 3\nsizes: 2 2 2\nencoding: gzip",
                &gzip(&floats(&with(2, f32::NAN))),
            ),
            &["(NaN) at index 2"],
        ),
        case(
            "nan_big_endian.nrrd",
            &nrrd(
                "type: float\nendian: big\ndimension: 3\nsizes: 2 2 2\nencoding: raw",
                &[0x7fu8, 0xc0, 0, 0].repeat(8),
            ),
            &["(NaN) at index 0"],
        ),
        raw_case(
            "nan.raw",
            &floats(&with(6, f32::NAN)),
            "--dims 2x2x2 --type float32",
            &["(NaN) at index 6"],
        ),
        raw_case(
            "inf.raw",
            &floats(&with(3, f32::INFINITY)),
            "--dims 2x2x2 --type float32",
            &["(inf) at index 3"],
        ),
    ];
    check(&cases, true);
}

#[test]
fn bad_spacings_are_refused() {
    let spaced = |line: &str| nrrd(&format!("{U8_4}\nencoding: raw\n{line}"), &noise(64));
    let cases = [
        case(
            "spacing0.nrrd",
            &spaced("spacings: 0 1 1"),
            &["spacing must be finite and positive"],
        ),
        case(
            "spacing_neg.nrrd",
            &spaced("spacings: 1 -2 1"),
            &["spacing must be finite and positive"],
        ),
        case(
            "spacing_nan.nrrd",
            &spaced("spacings: 1 1 nan"),
            &["spacing must be finite and positive"],
        ),
        case(
            "spacing_inf.nrrd",
            &spaced("spacings: 1 1 1e39"),
            &["spacing must be finite and positive"],
        ),
        case(
            "spacing_two.nrrd",
            &spaced("spacings: 1 1"),
            &["is not three numbers"],
        ),
        case(
            "directions_zero.nrrd",
            &spaced("space directions: (0,0,0) (0,1,0) (0,0,1)"),
            &["axis 0 has length 0"],
        ),
        case(
            "directions_nan.nrrd",
            &spaced("space directions: (1,0,0) (0,nan,0) (0,0,1)"),
            &["non-finite"],
        ),
        case(
            "directions_tilted.nrrd",
            &spaced("space directions: (1,1,0) (0,1,0) (0,0,1)"),
            &["axis-aligned"],
        ),
        case(
            "directions_none.nrrd",
            &spaced("space directions: none (0,1,0) (0,0,1)"),
            &["'none' axis"],
        ),
        raw_case(
            "spacing0.raw",
            &noise(8),
            "--dims 2x2x2 --type uint8 --spacing 0,1,1",
            &["finite and positive"],
        ),
        raw_case(
            "spacing_neg.raw",
            &noise(8),
            "--dims 2x2x2 --type uint8 --spacing 1,-1,1",
            &["finite and positive"],
        ),
        raw_case(
            "spacing_nan.raw",
            &noise(8),
            "--dims 2x2x2 --type uint8 --spacing 1,1,NaN",
            &["finite and positive"],
        ),
    ];
    check(&cases, true);
}

#[test]
fn raw_files_of_the_wrong_size_are_refused() {
    let cases = [
        raw_case(
            "u16.raw",
            &noise(64),
            "--dims 4x4x4 --type uint16",
            &["a 4x4x4 uint16 volume needs 128 bytes, the file has 64"],
        ),
        raw_case(
            "f32.raw",
            &noise(64),
            "--dims 4x4x4 --type float32",
            &["needs 256 bytes, the file has 64"],
        ),
        raw_case(
            "i16.raw",
            &noise(127),
            "--dims 4x4x4 --type int16",
            &["needs 128 bytes, the file has 127"],
        ),
        raw_case(
            "larger.raw",
            &noise(65),
            "--dims 4x4x4 --type uint8",
            &["needs 64 bytes, the file has 65"],
        ),
        raw_case(
            "empty.raw",
            b"",
            "--dims 2x2x2 --type int8",
            &["needs 8 bytes, the file has 0"],
        ),
        raw_case(
            "zero_dims.raw",
            &noise(8),
            "--dims 0x2x2 --type uint8",
            &["at least 2 voxels"],
        ),
        raw_case(
            "flat.raw",
            &noise(8),
            "--dims 8x1x1 --type uint8",
            &["at least 2 voxels"],
        ),
        raw_case(
            "huge_dims.raw",
            &noise(8),
            "--dims 16384x16384x16384 --type uint8",
            &["exceeds voxcast's limit"],
        ),
        raw_case(
            "u32_dims.raw",
            &noise(8),
            "--dims 4294967295x4294967295x4294967295 --type float32",
            &["exceeds voxcast's limit of 16384"],
        ),
        raw_case(
            "8gib.raw",
            &noise(8),
            "--dims 2048x2048x2048 --type uint8",
            &["needs 8589934592 bytes, the file has 8"],
        ),
        raw_case(
            "nrrd_with_dims.nrrd",
            &nrrd(&format!("{U8_4}\nencoding: raw"), &noise(64)),
            "--dims 4x4x4 --type uint8",
            &["is a NRRD file", "drop --dims"],
        ),
    ];
    check(&cases, true);
    // A directory as the volume, with and without a layout.
    let folder = scratch_dir().join("a_volume_folder");
    std::fs::create_dir_all(&folder).unwrap();
    let as_case = |flags: &str, word: &'static str| Case {
        path: folder.clone(),
        flags: flags.split_whitespace().map(String::from).collect(),
        words: vec![word],
    };
    check(
        &[
            as_case("", "directory"),
            as_case("--dims 2x2x2 --type uint8", "directory"),
        ],
        true,
    );
}

/// Flags that clap or the scene parser refuses name the flag, not the file:
/// they are checked for exit code and no panic only.
#[test]
fn bad_layout_flags_with_a_file_fail_cleanly() {
    let path = scratch("flags.raw", &noise(8));
    let shown = path.to_str().unwrap();
    for flags in [
        "--dims -2x2x2 --type uint8",
        "--dims 2x2x2x2 --type uint8",
        "--dims 99999999999x2x2 --type uint8",
        "--dims 2x2x2 --type int32",
        "--dims 2x2x2 --type uint8 --spacing 1,1",
    ] {
        let mut args = vec!["render", "--volume", shown, "--out", "/nonexistent/x.png"];
        args.extend(flags.split_whitespace());
        let run = voxcast(&args, true);
        assert!(
            matches!(run.code, Some(1 | 2)),
            "{flags}: {:?} {}",
            run.code,
            run.stderr
        );
        assert!(!run.stderr.contains("panicked"), "{flags}: {}", run.stderr);
        assert!(run.stderr.contains("error"), "{flags}: {}", run.stderr);
    }
}

/// The committed files, each with what its message must say.
#[test]
fn committed_files_are_refused() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/bad_input");
    let expected: &[(&str, &[&'static str])] = &[
        ("claims_16384_cubed.nrrd", &["exceeds voxcast's limit"]),
        (
            "claims_more.nrrd",
            &["header claims 64 bytes of voxels, file holds 8"],
        ),
        (
            "claims_less.nrrd",
            &["header claims 8 bytes of voxels, file holds 9"],
        ),
        (
            "data_file_is_itself.nhdr",
            &["names the header file itself"],
        ),
        ("dimension4.nrrd", &["dimension 4 is not supported"]),
        ("inf.nrrd", &["(inf) at index 3"]),
        ("negative_size.nrrd", &["-2 is negative"]),
        ("non_utf8.nrrd", &["'type: \\u{fffd}char'", "invalid UTF-8"]),
        ("truncated_gzip.nrrd", &["gzip data is truncated"]),
        ("unknown_type.nrrd", &["NRRD type 'double'"]),
    ];
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let mut listed: Vec<&str> = expected.iter().map(|(name, _)| *name).collect();
    listed.sort();
    assert_eq!(
        names, listed,
        "every committed file needs its expected message here"
    );
    let cases: Vec<Case> = expected
        .iter()
        .map(|(name, words)| Case {
            path: dir.join(name),
            flags: Vec::new(),
            words: words.to_vec(),
        })
        .collect();
    check(&cases, true);
}

/// A volume within voxcast's limits but beyond the device's: the message
/// names the file, the device and the Vulkan limit (lavapipe:
/// maxImageDimension3D 4096). The axis is the device's limit plus one; where
/// that is past voxcast's own 16384 (NVIDIA reports 16384), an axis of 16384
/// must render instead.
#[test]
fn a_volume_beyond_voxcasts_limit_is_refused_and_one_beyond_the_devices_renders_in_bricks() {
    let path = scratch("wide.raw", &noise(16385 * 2 * 2));
    let shown = path.to_str().unwrap();
    let out = scratch_dir().join("wide.png");
    let run = voxcast(
        &[
            "render",
            "--volume",
            shown,
            "--dims",
            "16385x2x2",
            "--type",
            "uint8",
            "--out",
            out.to_str().unwrap(),
        ],
        false,
    );
    // 16385 is beyond voxcast's own limit: refused before the device is asked.
    assert_eq!(run.code, Some(1), "{}", run.stderr);
    assert!(
        run.stderr.contains("16384") && run.stderr.contains(shown),
        "{}",
        run.stderr
    );
    let device_limit = crate::common::gpu().info().limits.max_image_dimension_3d;
    let axis = device_limit.saturating_add(1).min(16384);
    let path = scratch("wide.raw", &noise(axis as usize * 2 * 2));
    let dims = format!("{axis}x2x2");
    let run = voxcast(
        &[
            "render",
            "--volume",
            shown,
            "--dims",
            &dims,
            "--type",
            "uint8",
            "--size",
            "8x8",
            "--out",
            out.to_str().unwrap(),
        ],
        false,
    );
    assert_eq!(path.to_str().unwrap(), shown);
    assert!(!run.stderr.contains("panicked"), "{}", run.stderr);
    if axis <= device_limit {
        assert_eq!(run.code, Some(0), "{}", run.stderr);
        assert!(out.exists());
        return;
    }
    // Past the device's 3D images: the volume renders in bricks.
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    assert!(run.stderr.contains("2 bricks"), "{}", run.stderr);
    assert!(out.exists());
}

/// The contrast cases: tiny valid files of the signed types, a multi-byte
/// file without 'endian' (read as little-endian, where teem would refuse it),
/// and a gzip stream in two members, all render.
#[test]
fn tiny_valid_files_render() {
    let signed8: Vec<u8> = (0..64i32).map(|i| (i * 4 - 128) as i8 as u8).collect();
    let signed16: Vec<u8> = (0..64i32)
        .flat_map(|i| ((i * 1000 - 31000) as i16).to_le_bytes())
        .collect();
    let unsigned16: Vec<u8> = (0..64u16).flat_map(|i| (i * 1000).to_le_bytes()).collect();
    let files = [
        scratch(
            "ok_int8.nrrd",
            &nrrd(
                "type: signed char\ndimension: 3\nsizes: 4 4 4\nencoding: raw",
                &signed8,
            ),
        ),
        scratch(
            "ok_int16.nrrd",
            &nrrd(
                "type: short\nendian: little\ndimension: 3\nsizes: 4 4 4\nencoding: gzip",
                &gzip(&signed16),
            ),
        ),
        scratch(
            "ok_no_endian.nrrd",
            &nrrd(
                "type: ushort\ndimension: 3\nsizes: 4 4 4\nencoding: raw",
                &unsigned16,
            ),
        ),
        scratch(
            "ok_two_members.nrrd",
            &nrrd(
                "type: uchar\ndimension: 3\nsizes: 4 4 4\nencoding: gzip",
                &[gzip(&signed8[..20]), gzip(&signed8[20..])].concat(),
            ),
        ),
    ];
    let no_endian = read_nrrd(&files[2]).unwrap();
    assert_eq!(
        no_endian.voxels(),
        &Voxels::U16((0..64).map(|i| i * 1000).collect())
    );
    let two = read_nrrd(&files[3]).unwrap();
    assert_eq!(two.voxels(), &Voxels::U8(signed8.clone().into()));
    // Text in another encoding is fine where voxcast does not read it.
    let latin1 = [
        b"NRRD0004\ncontent: caf\xe9\n# \xff\xfe\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n".as_slice(),
        &[7; 8],
    ]
    .concat();
    assert_eq!(
        read_nrrd(&scratch("ok_latin1.nrrd", &latin1))
            .unwrap()
            .voxels(),
        &Voxels::U8(vec![7; 8].into())
    );
    let raw8 = scratch("ok_int8.raw", &signed8);
    let raw16 = scratch("ok_int16.raw", &signed16);
    let mut runs: Vec<(PathBuf, Vec<&str>)> = files.iter().map(|f| (f.clone(), vec![])).collect();
    runs.push((raw8, vec!["--dims", "4x4x4", "--type", "int8"]));
    runs.push((raw16, vec!["--dims", "4x4x4", "--type", "int16"]));
    for (i, (path, flags)) in runs.iter().enumerate() {
        let out = scratch_dir().join(format!("ok_{i}.png"));
        std::fs::remove_file(&out).ok();
        let shown = path.to_str().unwrap();
        let mut args = vec![
            "render",
            "--volume",
            shown,
            "--size",
            "16x16",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(flags.iter().copied());
        let run = voxcast(&args, false);
        assert_eq!(run.code, Some(0), "{shown}: {}", run.stderr);
        assert!(out.exists(), "{shown}: no image");
    }
}
