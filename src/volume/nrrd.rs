//! NRRD volume files (teem's NRRD0001..NRRD0005): a text header of
//! `field: value` lines, a blank line, then the voxels, or a detached header
//! whose `data file` names where the voxels are.

use std::collections::HashMap;
use std::fs::File;
use std::io::{self, BufRead, BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use flate2::read::GzDecoder;

use super::{checked_voxel_count, Volume, VoxelType, Voxels};
use crate::{Error, Result};

/// The most header bytes looked at: a binary file without a blank line must
/// not be read to its end.
const HEADER_CAP: usize = 64 * 1024;

/// Header parsing result: the message is prefixed with the file name later.
type Parsed<T> = std::result::Result<T, String>;

/// How the voxel bytes are stored.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Encoding {
    Raw,
    Gzip,
}

/// What voxcast uses of a NRRD header.
#[derive(Debug, Clone, PartialEq)]
struct Header {
    dims: [u32; 3],
    voxel_type: VoxelType,
    big_endian: bool,
    encoding: Encoding,
    spacing: [f32; 3],
    /// Bytes skipped before the voxels (after decompression for gzip); -1 (raw
    /// only): the voxels are the last bytes of the file.
    byte_skip: i64,
    /// Lines skipped at the start of the data, before the byte skip.
    line_skip: u64,
    /// The detached data file, relative to the header's folder.
    data_file: Option<String>,
}

/// Reads a NRRD volume: 3D, uint8/uint16/float32, raw or gzip encoded, with
/// an attached or a detached (`data file: NAME`) header. Sizes are checked
/// with [`checked_voxel_count`] and against the data actually present before
/// the voxels are allocated, and gzip data is never decompressed past the
/// size the header claims. Every error names the file.
pub fn read_nrrd(path: &Path) -> Result<Volume> {
    let shown = path.display().to_string();
    let bad = |e: String| Error::input(format!("{shown}: {e}"));
    let file = File::open(path).map_err(|source| io_error(&shown, source))?;
    let mut reader = BufReader::new(file);
    let mut head = Vec::new();
    // One byte past the cap tells "header too long" from "file ends here".
    (&mut reader)
        .take(HEADER_CAP as u64 + 1)
        .read_to_end(&mut head)
        .map_err(|source| io_error(&shown, source))?;
    let (text, data_start) = split_header(&head).map_err(bad)?;
    let header = parse_header(&text).map_err(|e| match data_start {
        Some(_) => bad(e),
        None => bad(format!(
            "{e} (and no blank line ends the header: is the file cut short?)"
        )),
    })?;
    let count = checked_voxel_count(header.dims).map_err(|e| bad(e.to_string()))?;
    let expected = count * header.voxel_type.size() as u64;
    let bytes = match (&header.data_file, data_start) {
        (Some(name), _) => {
            let data_path = path.parent().unwrap_or(Path::new(".")).join(name);
            let label = format!("{shown}: data file {}", data_path.display());
            let file = File::open(&data_path).map_err(|source| io_error(&label, source))?;
            read_data(BufReader::new(file), 0, &header, expected, &label)?
        }
        (None, Some(start)) => read_data(reader, start as u64, &header, expected, &shown)?,
        (None, None) => {
            return Err(bad(
                "the header ends at the end of the file without the blank line that starts \
                 attached data, and names no 'data file'"
                    .into(),
            ))
        }
    };
    let voxels = match header.voxel_type {
        VoxelType::U8 => Voxels::U8(bytes), // no copy for the common case
        other => super::raw::decode(&bytes, other, header.big_endian),
    };
    Volume::new(header.dims, header.spacing, voxels).map_err(|e| bad(e.to_string()))
}

fn io_error(label: &str, source: io::Error) -> Error {
    Error::Io {
        path: label.to_string(),
        source,
    }
}

/// Splits the first bytes of a file into the header text and the offset of
/// the attached data (after the blank line), or None when the file ends
/// before a blank line (fine for a detached header only).
fn split_header(head: &[u8]) -> Parsed<(String, Option<usize>)> {
    if !head.starts_with(b"NRRD") {
        let start = head[..head.len().min(8)].escape_ascii();
        return Err(format!(
            "not a NRRD file: it starts with \"{start}\", not the magic NRRD0001..NRRD0005"
        ));
    }
    let window = &head[..head.len().min(HEADER_CAP)];
    let mut pos = 0;
    while let Some(offset) = window[pos..].iter().position(|&b| b == b'\n') {
        let line = &window[pos..pos + offset];
        if line.is_empty() || line == b"\r" {
            return Ok((
                String::from_utf8_lossy(&head[..pos]).into_owned(),
                Some(pos + offset + 1),
            ));
        }
        pos += offset + 1;
    }
    if head.len() > HEADER_CAP {
        return Err(format!(
            "no blank line ends the header in the first {} KiB: not a NRRD header, or a damaged one",
            HEADER_CAP / 1024
        ));
    }
    Ok((String::from_utf8_lossy(head).into_owned(), None))
}

/// Parses the header text (magic line included) into what voxcast uses.
fn parse_header(text: &str) -> Parsed<Header> {
    let mut lines = text.lines();
    let magic = lines.next().unwrap_or("").trim_end();
    match magic.strip_prefix("NRRD000") {
        Some("1" | "2" | "3" | "4" | "5") => {}
        _ => {
            return Err(format!(
                "NRRD magic '{magic}' is not supported (voxcast reads NRRD0001..NRRD0005)"
            ))
        }
    }
    let fields = parse_fields(lines)?;
    let get = |name: &str| fields.get(name).map(String::as_str);
    let need = |name: &str| get(name).ok_or(format!("the header has no '{name}' field"));

    let dimension = need("dimension")?;
    if dimension != "3" {
        return Err(format!(
            "dimension {dimension} is not supported (voxcast reads 3D volumes only)"
        ));
    }
    let sizes = need("sizes")?;
    let dims = three(sizes, |s| s.parse::<u32>().ok())
        .ok_or(format!("'sizes: {sizes}' is not three whole numbers"))?;
    let voxel_type = parse_type(need("type")?)?;
    let big_endian = match get("endian") {
        None | Some("little") => false, // the spec requires it for multi-byte types; be lenient
        Some("big") => true,
        Some(other) => return Err(format!("endian '{other}' is neither 'little' nor 'big'")),
    };
    let encoding = match need("encoding")? {
        "raw" => Encoding::Raw,
        "gzip" | "gz" => Encoding::Gzip,
        other => {
            return Err(format!(
                "NRRD encoding '{other}' is not supported (voxcast reads raw and gzip)"
            ))
        }
    };
    let spacing = match (get("spacings"), get("space directions")) {
        (Some(_), Some(_)) => {
            return Err("the header gives both 'spacings' and 'space directions'".into())
        }
        (Some(s), None) => three(s, |v| v.parse::<f32>().ok())
            .ok_or(format!("'spacings: {s}' is not three numbers"))?,
        (None, Some(d)) => spacings_from_directions(d)?,
        (None, None) => [1.0; 3],
    };
    if spacing.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(format!(
            "voxel spacing must be finite and positive, got {spacing:?}"
        ));
    }
    let byte_skip = match get("byte skip").map(str::parse::<i64>) {
        None => 0,
        Some(Ok(n)) if n >= 0 || (n == -1 && encoding == Encoding::Raw) => n,
        Some(_) => {
            return Err(format!(
                "'byte skip: {}' must be a non-negative count (or -1 with raw encoding)",
                get("byte skip").unwrap_or_default()
            ))
        }
    };
    let line_skip = match get("line skip") {
        None => 0,
        Some(s) => s
            .parse::<u64>()
            .map_err(|_| format!("'line skip: {s}' must be a non-negative count"))?,
    };
    let data_file = get("data file").map(parse_data_file).transpose()?;
    Ok(Header {
        dims,
        voxel_type,
        big_endian,
        encoding,
        spacing,
        byte_skip,
        line_skip,
        data_file,
    })
}

/// The `field: value` lines by field name (lower case, one space between
/// words, so `byteskip` and `Byte Skip` are `byte skip`). Comments and
/// `key:=value` pairs are skipped; a field given twice is an error.
fn parse_fields<'a>(lines: impl Iterator<Item = &'a str>) -> Parsed<HashMap<String, String>> {
    let mut fields = HashMap::new();
    for line in lines {
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let Some((name, rest)) = line.split_once(':') else {
            return Err(format!("header line '{line}' is not 'field: value'"));
        };
        if rest.starts_with('=') {
            continue; // key/value pair: free-form metadata
        }
        let mut name = name.trim().to_ascii_lowercase();
        name = match name.as_str() {
            "byteskip" => "byte skip".into(),
            "lineskip" => "line skip".into(),
            "datafile" => "data file".into(),
            _ => name.split_whitespace().collect::<Vec<_>>().join(" "),
        };
        if fields
            .insert(name.clone(), rest.trim().to_string())
            .is_some()
        {
            return Err(format!("field '{name}' appears twice in the header"));
        }
    }
    Ok(fields)
}

/// Exactly three whitespace-separated values, each parsed by `parse`.
fn three<T>(s: &str, parse: impl Fn(&str) -> Option<T>) -> Option<[T; 3]> {
    let values: Vec<T> = s.split_whitespace().map(parse).collect::<Option<_>>()?;
    values.try_into().ok()
}

/// The voxel type from any of teem's spellings of the five types voxcast reads.
fn parse_type(value: &str) -> Parsed<VoxelType> {
    let spelled = value
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .to_ascii_lowercase();
    match spelled.as_str() {
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => Ok(VoxelType::U8),
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => {
            Ok(VoxelType::U16)
        }
        "signed char" | "int8" | "int8_t" => Ok(VoxelType::I8),
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => {
            Ok(VoxelType::I16)
        }
        "float" => Ok(VoxelType::F32),
        _ => Err(format!(
            "NRRD type '{value}' is not supported yet (voxcast reads uint8, uint16, int8, int16 and float32)"
        )),
    }
}

/// Spacings from `space directions: (a,0,0) (0,b,0) (0,0,c)`: the lengths of
/// the vectors, which must lie along x, y and z in that order (a flip, a
/// negative a, b or c, is allowed: voxcast has no world orientation).
fn spacings_from_directions(value: &str) -> Parsed<[f32; 3]> {
    let mut vectors = Vec::new();
    let mut rest = value.trim();
    while !rest.is_empty() {
        if rest.starts_with("none") {
            return Err(format!(
                "'space directions: {value}' has a 'none' axis; voxcast needs three spatial axes"
            ));
        }
        let inner = rest
            .strip_prefix('(')
            .and_then(|r| r.split_once(')'))
            .map(|(inner, after)| {
                rest = after.trim_start();
                inner
            })
            .ok_or(format!(
                "'space directions: {value}' is not three (x,y,z) vectors"
            ))?;
        let v: Vec<f64> = inner
            .split(',')
            .map(|c| c.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| format!("'space directions: {value}' holds a non-number"))?;
        vectors.push(v);
    }
    if vectors.len() != 3 || vectors.iter().any(|v| v.len() != 3) {
        return Err(format!(
            "'space directions: {value}' is not three 3D vectors"
        ));
    }
    let mut spacing = [0.0f32; 3];
    for (axis, v) in vectors.iter().enumerate() {
        let length = v.iter().map(|c| c * c).sum::<f64>().sqrt();
        // Writers leave rounding noise (1e-17) off the diagonal: allow a tiny relative part.
        let aligned = (0..3).all(|j| j == axis || v[j].abs() <= 1e-6 * length);
        if !(aligned && length.is_finite() && length > 0.0) {
            return Err(format!(
                "'space directions: {value}' is not axis-aligned (axis {axis}); \
                 voxcast reads axis-aligned volumes only"
            ));
        }
        spacing[axis] = length as f32;
    }
    Ok(spacing)
}

/// A single detached data file name; the LIST and `%d` forms are refused.
fn parse_data_file(value: &str) -> Parsed<String> {
    let tokens: Vec<&str> = value.split_whitespace().collect();
    match tokens.as_slice() {
        [] => Err("'data file' names no file".into()),
        ["LIST", ..] => Err("'data file: LIST' (several data files) is not supported".into()),
        [format, _, _, _, ..] if format.contains('%') => Err(format!(
            "'data file: {value}' (numbered data files) is not supported"
        )),
        _ => Ok(value.to_string()),
    }
}

/// Reads the `expected` voxel bytes of `reader`, whose data starts at `start`
/// (after an attached header). `label` names the file in errors.
fn read_data(
    mut reader: BufReader<File>,
    start: u64,
    header: &Header,
    expected: u64,
    label: &str,
) -> Result<Vec<u8>> {
    let io = |source| io_error(label, source);
    let bad = |e: String| Error::input(format!("{label}: {e}"));
    let file_len = reader.get_ref().metadata().map_err(io)?.len();
    reader.seek(SeekFrom::Start(start)).map_err(io)?;
    let mut pos = start;
    for _ in 0..header.line_skip {
        let skipped = reader.skip_until(b'\n').map_err(io)?;
        if skipped == 0 {
            return Err(bad(format!(
                "'line skip: {}' goes past the end of the file",
                header.line_skip
            )));
        }
        pos += skipped as u64;
    }
    let mut bytes = Vec::new();
    // An error rather than an abort when the memory is not there.
    let mut reserve = |n: u64| {
        bytes
            .try_reserve_exact(n as usize)
            .map_err(|_| Error::OutOfMemory(format!("{label}: {n} bytes of voxels")))
    };
    match header.encoding {
        Encoding::Raw => {
            let (data_start, held) = if header.byte_skip == -1 {
                (
                    file_len.saturating_sub(expected),
                    file_len.saturating_sub(pos),
                )
            } else {
                let s = pos.saturating_add(header.byte_skip as u64);
                (s, file_len.saturating_sub(s))
            };
            // byte skip -1 allows junk between the header and the voxels; otherwise exact.
            if held < expected || (held > expected && header.byte_skip != -1) {
                return Err(bad(format!(
                    "header claims {expected} bytes of voxels, file holds {held}"
                )));
            }
            reserve(expected)?;
            reader.seek(SeekFrom::Start(data_start)).map_err(io)?;
            reader.take(expected).read_to_end(&mut bytes).map_err(io)?;
            if bytes.len() as u64 != expected {
                return Err(bad("file changed size while being read".into()));
            }
        }
        Encoding::Gzip => {
            // teem applies the byte skip to the decompressed stream.
            let skip = header.byte_skip as u64;
            // Deflate expands at most 1032:1, so a tiny file that claims a huge
            // volume reserves only what its stream could hold.
            let most = file_len.saturating_sub(pos).saturating_mul(1032);
            reserve((expected + 1).min(most.saturating_add(4096)))?;
            let mut gz = GzDecoder::new(reader);
            let skipped = io::copy(&mut (&mut gz).take(skip), &mut io::sink())
                .map_err(|e| gzip_error(label, e))?;
            // One byte more than claimed tells "too much data" without reading it all.
            let read = gz
                .take(expected + 1)
                .read_to_end(&mut bytes)
                .map_err(|e| gzip_error(label, e))?;
            if skipped < skip || (read as u64) < expected {
                return Err(bad(format!(
                    "gzip data is truncated: header claims {} bytes, the stream holds {}",
                    expected + skip,
                    skipped + read as u64
                )));
            }
            if read as u64 > expected {
                return Err(bad(format!(
                    "the gzip stream holds more data than the header claims ({expected} bytes)"
                )));
            }
        }
    }
    Ok(bytes)
}

/// A decompression error with the file name: truncated or corrupt gzip.
fn gzip_error(label: &str, e: io::Error) -> Error {
    match e.kind() {
        io::ErrorKind::UnexpectedEof => {
            Error::input(format!("{label}: gzip data is truncated ({e})"))
        }
        io::ErrorKind::InvalidInput | io::ErrorKind::InvalidData => {
            Error::input(format!("{label}: corrupt gzip data ({e})"))
        }
        _ => io_error(label, e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(fields: &str) -> Parsed<Header> {
        parse_header(&format!("NRRD0004\n{fields}"))
    }

    const BASE: &str = "dimension: 3\nsizes: 4 5 6\nencoding: raw\n";

    #[test]
    fn parses_fields_comments_and_key_values() {
        let h = header(&format!(
            "# a comment\n{BASE}type: unsigned short\nendian: big\nspacings: 0.5 1 2\n\
             Byte Skip: 7\nlineskip: 2\nunits:=mm\ncontent: x: y\nkinds: domain domain domain\n"
        ))
        .unwrap();
        assert_eq!(h.dims, [4, 5, 6]);
        assert_eq!(h.voxel_type, VoxelType::U16);
        assert!(h.big_endian);
        assert_eq!(h.encoding, Encoding::Raw);
        assert_eq!(h.spacing, [0.5, 1.0, 2.0]);
        assert_eq!((h.byte_skip, h.line_skip), (7, 2));
        assert_eq!(h.data_file, None);
        let h = header("dimension: 3\nsizes: 2 2 2\ntype: float\nencoding: gz\r\n").unwrap();
        assert_eq!(
            (h.encoding, h.big_endian, h.spacing),
            (Encoding::Gzip, false, [1.0; 3])
        );
    }

    #[test]
    fn type_spellings() {
        for (spelled, t) in [
            ("uchar", VoxelType::U8),
            ("unsigned  char", VoxelType::U8),
            ("uint8", VoxelType::U8),
            ("uint8_t", VoxelType::U8),
            ("ushort", VoxelType::U16),
            ("unsigned short", VoxelType::U16),
            ("Unsigned Short Int", VoxelType::U16),
            ("uint16", VoxelType::U16),
            ("uint16_t", VoxelType::U16),
            ("float", VoxelType::F32),
            ("signed char", VoxelType::I8),
            ("int8", VoxelType::I8),
            ("short", VoxelType::I16),
            ("Signed Short Int", VoxelType::I16),
            ("int16_t", VoxelType::I16),
        ] {
            assert_eq!(parse_type(spelled), Ok(t), "{spelled}");
        }
        for other in [
            "char", // not one of teem's spellings: plain char has the platform's signedness
            "int", "uint32", "double", "block",
        ] {
            let e = parse_type(other).unwrap_err();
            assert!(
                e.contains("is not supported yet") && e.contains(other),
                "{e}"
            );
        }
    }

    #[test]
    fn space_directions_give_spacings() {
        let d = spacings_from_directions("(0.5,0,0) (0, -0.75, 0) (1e-17,0,2)");
        assert_eq!(d, Ok([0.5, 0.75, 2.0]));
        for (bad, word) in [
            ("(1,0,0) (0,1,0) none", "none"),
            ("(1,1,0) (0,1,0) (0,0,1)", "axis-aligned"),
            ("(0,1,0) (1,0,0) (0,0,1)", "axis-aligned"),
            ("(0,0,0) (0,1,0) (0,0,1)", "axis-aligned"),
            ("(1,0) (0,1) (0,0)", "3D vectors"),
            ("(1,0,0) (0,1,0)", "3D vectors"),
            ("(1,0,0) (0,x,0) (0,0,1)", "non-number"),
            ("1 1 1", "vectors"),
        ] {
            let e = spacings_from_directions(bad).unwrap_err();
            assert!(e.contains(word), "{bad}: {e}");
        }
        let h = header(&format!(
            "{BASE}type: uchar\nspace: left-posterior-superior\n\
             space directions: (2,0,0) (0,3,0) (0,0,4)\nspace origin: (1,2,3)\n"
        ));
        assert_eq!(h.unwrap().spacing, [2.0, 3.0, 4.0]);
    }

    #[test]
    fn header_errors() {
        for (fields, word) in [
            ("sizes: 4 5 6\ntype: uchar\nencoding: raw\n", "'dimension'"),
            ("dimension: 2\nsizes: 4 5\ntype: uchar\nencoding: raw\n", "dimension 2"),
            ("dimension: 3\ntype: uchar\nencoding: raw\n", "'sizes'"),
            ("dimension: 3\nsizes: 4 5\ntype: uchar\nencoding: raw\n", "three whole"),
            ("dimension: 3\nsizes: 4 -5 6\ntype: uchar\nencoding: raw\n", "three whole"),
            (&format!("{BASE}type: uchar\ntype: uchar\n"), "twice"),
            (&format!("{BASE}type: uchar\nendian: middle\n"), "endian"),
            ("dimension: 3\nsizes: 4 5 6\ntype: uchar\nencoding: bzip2\n", "encoding"),
            ("dimension: 3\nsizes: 4 5 6\ntype: uchar\nencoding: ascii\n", "encoding"),
            (&format!("{BASE}type: uchar\nspacings: 1 nan 1\n"), "finite"),
            (&format!("{BASE}type: uchar\nspacings: 1 1\n"), "three numbers"),
            (
                &format!("{BASE}type: uchar\nspacings: 1 1 1\nspace directions: (1,0,0) (0,1,0) (0,0,1)\n"),
                "both",
            ),
            (&format!("{BASE}type: uchar\nbyte skip: -2\n"), "byte skip"),
            ("dimension: 3\nsizes: 4 5 6\ntype: uchar\nencoding: gzip\nbyte skip: -1\n", "byte skip"),
            (&format!("{BASE}type: uchar\nline skip: -1\n"), "line skip"),
            (&format!("{BASE}type: uchar\ndata file: LIST\n"), "LIST"),
            (&format!("{BASE}type: uchar\ndata file: s%03d.raw 1 6 1\n"), "numbered"),
            (&format!("{BASE}type: uchar\nnonsense\n"), "field: value"),
        ] {
            let e = header(fields).unwrap_err();
            assert!(e.contains(word), "{fields:?}: {e}");
        }
        assert!(parse_header("NRRD0009\n").unwrap_err().contains("NRRD0009"));
        let h = header(&format!("{BASE}type: uchar\ndata file: my data.raw\n")).unwrap();
        assert_eq!(h.data_file.as_deref(), Some("my data.raw"));
    }

    #[test]
    fn splits_the_header_at_the_blank_line() {
        let (text, start) = split_header(b"NRRD0004\ntype: uchar\n\n\x00\n\n").unwrap();
        assert_eq!(
            (text.as_str(), start),
            ("NRRD0004\ntype: uchar\n", Some(22))
        );
        let (_, start) = split_header(b"NRRD0004\r\na: b\r\n\r\nxy").unwrap();
        assert_eq!(start, Some(18));
        assert_eq!(split_header(b"NRRD0004\na: b").unwrap().1, None);
        assert!(split_header(b"\x89PNG\r\n")
            .unwrap_err()
            .contains("not a NRRD file"));
        let long = [b"NRRD0004\n".as_slice(), &[b'x'; HEADER_CAP]].concat();
        assert!(split_header(&long).unwrap_err().contains("64 KiB"));
    }
}
