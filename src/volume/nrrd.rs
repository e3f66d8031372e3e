//! NRRD volume files (teem's NRRD0001..NRRD0005): a text header of
//! `field: value` lines, a blank line, then the voxels, or a detached header
//! whose `data file` names where the voxels are.

use std::collections::HashMap;
use std::fs::File;
use std::io::{self, BufRead, BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use flate2::bufread::GzDecoder;

use super::{checked_voxel_count, Volume, VoxelType, Voxels, MAX_DIM};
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

/// Reads a NRRD volume: 3D, uint8/uint16/int8/int16/float32, raw or gzip
/// encoded, with an attached or a detached (`data file: NAME`) header. Sizes
/// are checked with [`checked_voxel_count`] and against the data actually
/// present before the voxels are allocated, and gzip data is never
/// decompressed past the size the header claims: the buffer grows with the
/// data the stream yields, never by the header's word. Every error names the
/// file.
pub fn read_nrrd(path: &Path) -> Result<Volume> {
    let shown = path.display().to_string();
    let file = open_regular(path, &shown)?;
    read_from(BufReader::new(file), &shown, Some(path))
}

/// Reads a NRRD volume held in memory (the whole file: header and attached
/// data, raw or gzip), through the same code as [`read_nrrd`]; `label` names
/// the bytes in errors. A detached header is refused, since there is no
/// folder to find its data file in. This is the fuzzing entry point.
pub fn read_nrrd_bytes(bytes: &[u8], label: &str) -> Result<Volume> {
    read_from(io::Cursor::new(bytes), label, None)
}

/// Opens a file that must be a regular file: a directory opens on Linux and
/// would read as an error much later, or not at all.
fn open_regular(path: &Path, label: &str) -> Result<File> {
    let file = File::open(path).map_err(|source| io_error(label, source))?;
    let kind = file
        .metadata()
        .map_err(|source| io_error(label, source))?
        .file_type();
    if !kind.is_file() {
        let what = if kind.is_dir() {
            "a directory"
        } else {
            "not a regular file"
        };
        return Err(Error::input(format!(
            "{label}: is {what}, not a volume file"
        )));
    }
    Ok(file)
}

/// The NRRD reader over any seekable stream; `header_path` is the header's
/// file (a detached data file is looked for next to it), None for bytes in
/// memory.
fn read_from<R: BufRead + Seek>(
    mut reader: R,
    shown: &str,
    header_path: Option<&Path>,
) -> Result<Volume> {
    let bad = |e: String| Error::input(format!("{shown}: {e}"));
    let mut head = Vec::new();
    // One byte past the cap tells "header too long" from "file ends here".
    (&mut reader)
        .take(HEADER_CAP as u64 + 1)
        .read_to_end(&mut head)
        .map_err(|source| io_error(shown, source))?;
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
            let Some(header_path) = header_path else {
                return Err(bad(format!(
                    "the header names a detached data file '{}'; only attached data can be \
                     read from memory",
                    quoted(name)
                )));
            };
            let data_path = header_path.parent().unwrap_or(Path::new(".")).join(name);
            let label = format!("{shown}: data file {}", data_path.display());
            let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
                (Ok(a), Ok(b)) => a == b,
                _ => false,
            };
            if same(&data_path, header_path) {
                return Err(bad(format!(
                    "'data file: {}' names the header file itself; attached data \
                     follows a blank line instead",
                    quoted(name)
                )));
            }
            let file = open_regular(&data_path, &label)?;
            read_data(BufReader::new(file), 0, &header, expected, &label)?
        }
        (None, Some(start)) => read_data(reader, start as u64, &header, expected, shown)?,
        (None, None) => {
            return Err(bad(
                "the header ends at the end of the file without the blank line that starts \
                 attached data, and names no 'data file'"
                    .into(),
            ))
        }
    };
    let voxels = match header.voxel_type {
        VoxelType::U8 => Voxels::U8(bytes.into()), // no copy for the common case
        other => super::raw::decode(&bytes, other, header.big_endian),
    };
    Volume::new(header.dims, header.spacing, voxels).map_err(|e| bad(e.to_string()))
}

/// Where a NRRD file's voxels lie, for reading them a brick at a time
/// (`super::stream`) instead of all at once.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Located {
    pub dims: [u32; 3],
    pub voxel_type: VoxelType,
    pub spacing: [f32; 3],
    pub big_endian: bool,
    /// The file that holds the voxels (the header's own, or its data file),
    /// and its name in messages.
    pub data_path: std::path::PathBuf,
    pub label: String,
    /// Raw: the byte where the voxels start. Gzip: where the compressed
    /// stream starts (after any line skip); the byte skip applies to the
    /// decompressed stream.
    pub start: u64,
    pub gzip: Option<u64>,
}

/// Reads a NRRD header and finds its voxels without reading them: the
/// checks of `read_nrrd` on the header and on the data's size (raw data
/// must be exactly as long as the header says; gzip data is checked when it
/// is decompressed).
pub(crate) fn locate(path: &Path) -> Result<Located> {
    let shown = path.display().to_string();
    let bad = |e: String| Error::input(format!("{shown}: {e}"));
    let mut head = Vec::new();
    open_regular(path, &shown)?
        .take(HEADER_CAP as u64 + 1)
        .read_to_end(&mut head)
        .map_err(|source| io_error(&shown, source))?;
    let (text, data_start) = split_header(&head).map_err(bad)?;
    let header = parse_header(&text).map_err(bad)?;
    let count = checked_voxel_count(header.dims).map_err(|e| bad(e.to_string()))?;
    let expected = count * header.voxel_type.size() as u64;
    let (data_path, label, start) = match (&header.data_file, data_start) {
        (Some(name), _) => {
            let data_path = path.parent().unwrap_or(Path::new(".")).join(name);
            let label = format!("{shown}: data file {}", data_path.display());
            (data_path, label, 0)
        }
        (None, Some(start)) => (path.to_path_buf(), shown.clone(), start as u64),
        (None, None) => {
            return Err(bad(
                "the header ends without the blank line that starts attached data, and names no 'data file'".into(),
            ))
        }
    };
    let mut data = BufReader::new(open_regular(&data_path, &label)?);
    let (pos, file_len) = skip_lines(&mut data, start, &header, &label)?;
    let (start, gzip) = match header.encoding {
        Encoding::Gzip => (pos, Some(header.byte_skip as u64)),
        Encoding::Raw => (raw_start(pos, file_len, &header, expected, &label)?, None),
    };
    Ok(Located {
        dims: header.dims,
        voxel_type: header.voxel_type,
        spacing: header.spacing,
        big_endian: header.big_endian,
        data_path,
        label,
        start,
        gzip,
    })
}

/// Skips the header's `line skip` lines of data from `start`: the position
/// after them, and the file's length.
fn skip_lines<R: BufRead + Seek>(
    reader: &mut R,
    start: u64,
    header: &Header,
    label: &str,
) -> Result<(u64, u64)> {
    let io = |source| io_error(label, source);
    let file_len = reader.seek(SeekFrom::End(0)).map_err(io)?;
    reader.seek(SeekFrom::Start(start)).map_err(io)?;
    let mut pos = start;
    for _ in 0..header.line_skip {
        let skipped = reader.skip_until(b'\n').map_err(io)?;
        if skipped == 0 {
            return Err(Error::input(format!(
                "{label}: 'line skip: {}' goes past the end of the file",
                header.line_skip
            )));
        }
        pos += skipped as u64;
    }
    Ok((pos, file_len))
}

/// Where raw voxels start in a file of `file_len` bytes whose data (after
/// any line skip) starts at `pos`; an error unless it holds exactly the
/// `expected` bytes (byte skip -1: at least them, the voxels last).
fn raw_start(pos: u64, file_len: u64, header: &Header, expected: u64, label: &str) -> Result<u64> {
    let (data_start, held) = match header.byte_skip {
        -1 => (
            file_len.saturating_sub(expected),
            file_len.saturating_sub(pos),
        ),
        skip => {
            let s = pos.saturating_add(skip as u64);
            (s, file_len.saturating_sub(s))
        }
    };
    // byte skip -1 allows junk between the header and the voxels; otherwise exact.
    if held < expected || (held > expected && header.byte_skip != -1) {
        return Err(Error::input(format!(
            "{label}: header claims {expected} bytes of voxels, file holds {held}"
        )));
    }
    Ok(data_start)
}

/// Decompresses `located`'s gzip data (at most `expected` bytes after the
/// byte skip) into `out`, checking that the stream holds exactly that many.
pub(crate) fn decompress_into(
    located: &Located,
    expected: u64,
    out: &mut impl io::Write,
) -> Result<()> {
    let label = &located.label;
    let skip = located.gzip.unwrap_or(0);
    let mut file = BufReader::new(open_regular(&located.data_path, label)?);
    file.seek(SeekFrom::Start(located.start))
        .map_err(|source| io_error(label, source))?;
    let mut gz = GzipMembers::new(file);
    let skipped = io::copy(&mut (&mut gz).take(skip), &mut io::sink())
        .map_err(|e| gzip_error(label, e, "while skipping 'byte skip'"))?;
    if skipped < skip {
        return Err(Error::input(format!(
            "{label}: gzip data is truncated: 'byte skip: {skip}' goes past the end of the stream"
        )));
    }
    let copied = io::copy(&mut (&mut gz).take(expected), out)
        .map_err(|e| gzip_error(label, e, "while decompressing"))?;
    if copied < expected {
        return Err(Error::input(format!(
            "{label}: gzip data is truncated: header claims {expected} bytes, the stream holds {copied}"
        )));
    }
    let mut more = [0u8; 1];
    match gz.read(&mut more) {
        Ok(0) => Ok(()),
        Ok(_) => Err(Error::input(format!(
            "{label}: the gzip stream holds more data than the header claims ({expected} bytes)"
        ))),
        Err(e) => Err(gzip_error(label, e, "at the end of the stream")),
    }
}

/// A header value as shown in a message: at most 60 characters, with
/// control characters, non-ASCII ones and the replacement character of an
/// invalid byte escaped, so a binary or endless line stays readable; a value
/// that is mostly not text shows its text start and `[binary data]`.
fn quoted(value: &str) -> String {
    const MOST: usize = 60;
    let plain = |c: char| c.is_ascii_graphic() || c == ' ';
    let odd = value.chars().take(MOST).filter(|&c| !plain(c)).count();
    if odd > 4 {
        let start: String = value.chars().take_while(|&c| plain(c)).take(MOST).collect();
        return format!("{start}[binary data]");
    }
    let mut shown = String::new();
    for (i, c) in value.chars().enumerate() {
        if i == MOST {
            shown.push_str("...");
            break;
        }
        if plain(c) {
            shown.push(c);
        } else {
            shown.extend(c.escape_default());
        }
    }
    shown
}

fn io_error(label: &str, source: io::Error) -> Error {
    Error::Io {
        path: label.to_string(),
        cause: source,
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
                "NRRD magic '{}' is not supported (voxcast reads NRRD0001..NRRD0005)",
                quoted(magic)
            ))
        }
    }
    let fields = parse_fields(lines)?;
    let get = |name: &str| fields.get(name).map(String::as_str);
    let need = |name: &str| get(name).ok_or(format!("the header has no '{name}' field"));

    let dimension = need("dimension")?;
    if dimension.parse::<u32>() != Ok(3) {
        return Err(format!(
            "dimension {} is not supported (voxcast reads 3D volumes only)",
            quoted(dimension)
        ));
    }
    let dims = parse_sizes(need("sizes")?)?;
    let voxel_type = parse_type(need("type")?)?;
    // teem requires 'endian' for multi-byte types; voxcast reads a missing one
    // as little-endian, what every writer on x86 and ARM produces.
    let big_endian = match get("endian") {
        None | Some("little") => false,
        Some("big") => true,
        Some(other) => {
            return Err(format!(
                "endian '{}' is neither 'little' nor 'big'",
                quoted(other)
            ))
        }
    };
    let encoding = match need("encoding")? {
        "raw" => Encoding::Raw,
        "gzip" | "gz" => Encoding::Gzip,
        other => {
            return Err(format!(
                "NRRD encoding '{}' is not supported (voxcast reads raw and gzip)",
                quoted(other)
            ))
        }
    };
    let spacing = match (get("spacings"), get("space directions")) {
        (Some(_), Some(_)) => {
            return Err("the header gives both 'spacings' and 'space directions'".into())
        }
        (Some(s), None) => three(s, |v| v.parse::<f32>().ok())
            .ok_or(format!("'spacings: {}' is not three numbers", quoted(s)))?,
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
                quoted(get("byte skip").unwrap_or_default())
            ))
        }
    };
    let line_skip = match get("line skip") {
        None => 0,
        Some(s) => s
            .parse::<u64>()
            .map_err(|_| format!("'line skip: {}' must be a non-negative count", quoted(s)))?,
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

/// The fields voxcast reads (named as [`parse_fields`] normalises them): in
/// these only text will do.
const USED_FIELDS: [&str; 10] = [
    "dimension",
    "sizes",
    "type",
    "endian",
    "encoding",
    "spacings",
    "space directions",
    "byte skip",
    "line skip",
    "data file",
];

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
            return Err(format!(
                "header line '{}' is not 'field: value'",
                quoted(line)
            ));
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
        // The header was read as UTF-8 with invalid bytes replaced: a line
        // holding one is binary, or text in another encoding; fine in the value
        // of a field voxcast does not read (a Latin-1 'content'), refused in
        // one it reads and in a field's name.
        const INVALID: char = char::REPLACEMENT_CHARACTER;
        if (USED_FIELDS.contains(&name.as_str()) && rest.contains(INVALID))
            || name.contains(INVALID)
        {
            return Err(format!(
                "header line '{}' holds bytes that are not text (invalid UTF-8)",
                quoted(line)
            ));
        }
        if fields
            .insert(name.clone(), rest.trim().to_string())
            .is_some()
        {
            return Err(format!(
                "field '{}' appears twice in the header",
                quoted(&name)
            ));
        }
    }
    Ok(fields)
}

/// The three sizes of `sizes: X Y Z`, with a message that says which one is
/// wrong: a missing or extra size, a negative one, a non-number, one beyond
/// [`MAX_DIM`] (zero and one are refused later, with the volume's size).
fn parse_sizes(value: &str) -> Parsed<[u32; 3]> {
    let wrong = |why: String| {
        format!(
            "'sizes: {}' is not three whole numbers: {why}",
            quoted(value)
        )
    };
    let tokens: Vec<&str> = value.split_whitespace().collect();
    if tokens.len() != 3 {
        return Err(wrong(format!(
            "it gives {} (voxcast reads 3D volumes)",
            tokens.len()
        )));
    }
    let mut dims = [0u32; 3];
    for (axis, token) in tokens.iter().enumerate() {
        let digits = token.strip_prefix(['-', '+']).unwrap_or(token);
        if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return Err(wrong(format!("'{}' is not a number", quoted(token))));
        }
        if token.starts_with('-') && digits.bytes().any(|b| b != b'0') {
            return Err(wrong(format!("{} is negative", quoted(token))));
        }
        dims[axis] = match digits.parse::<u32>() {
            Ok(n) => n,
            Err(_) => {
                return Err(wrong(format!(
                    "{} voxels along axis {axis} exceeds voxcast's limit of {MAX_DIM}",
                    quoted(digits)
                )))
            }
        };
    }
    Ok(dims)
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
            "NRRD type '{}' is not supported yet (voxcast reads uint8, uint16, int8, int16 and float32)",
            quoted(value)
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
                "'space directions: {}' is not three (x,y,z) vectors",
                quoted(value)
            ))?;
        let v: Vec<f64> = inner
            .split(',')
            .map(|c| c.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| format!("'space directions: {}' holds a non-number", quoted(value)))?;
        vectors.push(v);
    }
    if vectors.len() != 3 || vectors.iter().any(|v| v.len() != 3) {
        return Err(format!(
            "'space directions: {}' is not three 3D vectors",
            quoted(value)
        ));
    }
    let mut spacing = [0.0f32; 3];
    for (axis, v) in vectors.iter().enumerate() {
        if v.iter().any(|c| !c.is_finite()) {
            return Err(format!(
                "'space directions: {}' holds a non-finite number (axis {axis})",
                quoted(value)
            ));
        }
        let length = v.iter().map(|c| c * c).sum::<f64>().sqrt();
        if !(length > 0.0 && (length as f32).is_finite() && length as f32 > 0.0) {
            return Err(format!(
                "'space directions: {}': axis {axis} has length {length}; voxel spacing \
                 must be finite and positive",
                quoted(value)
            ));
        }
        // Writers leave rounding noise (1e-17) off the diagonal: allow a tiny relative part.
        let aligned = (0..3).all(|j| j == axis || v[j].abs() <= 1e-6 * length);
        if !aligned {
            return Err(format!(
                "'space directions: {}' is not axis-aligned (axis {axis}); \
                 voxcast reads axis-aligned volumes only",
                quoted(value)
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
            "'data file: {}' (numbered data files) is not supported",
            quoted(value)
        )),
        _ => Ok(value.to_string()),
    }
}

/// Reads the `expected` voxel bytes of `reader`, whose data starts at `start`
/// (after an attached header). `label` names the file in errors.
fn read_data<R: BufRead + Seek>(
    mut reader: R,
    start: u64,
    header: &Header,
    expected: u64,
    label: &str,
) -> Result<Vec<u8>> {
    let io = |source| io_error(label, source);
    let bad = |e: String| Error::input(format!("{label}: {e}"));
    let (pos, file_len) = skip_lines(&mut reader, start, header, label)?;
    match header.encoding {
        Encoding::Raw => {
            let data_start = raw_start(pos, file_len, header, expected, label)?;
            reader.seek(SeekFrom::Start(data_start)).map_err(io)?;
            // The file holds them (checked above), so this is no claim alone.
            let (bytes, error) = read_capped(reader.take(expected), expected, expected, label)?;
            if let Some(e) = error {
                return Err(io(e));
            }
            if bytes.len() as u64 != expected {
                return Err(bad("file changed size while being read".into()));
            }
            Ok(bytes)
        }
        Encoding::Gzip => {
            // teem applies the byte skip to the decompressed stream.
            let skip = header.byte_skip as u64;
            let mut gz = GzipMembers::new(reader);
            let skipped = io::copy(&mut (&mut gz).take(skip), &mut io::sink())
                .map_err(|e| gzip_error(label, e, "while skipping 'byte skip'"))?;
            if skipped < skip {
                return Err(bad(format!(
                    "gzip data is truncated: 'byte skip: {skip}' goes past the end of the \
                     stream ({skipped} bytes)"
                )));
            }
            // The first guess at the size is what a typical stream expands to;
            // past that the buffer grows only as the stream yields data. One byte
            // more than claimed tells "too much data" without reading it all.
            let guess = file_len.saturating_sub(pos).saturating_mul(4);
            let (bytes, error) = read_capped(gz, expected + 1, guess, label)?;
            let read = bytes.len() as u64;
            match error {
                Some(e) if read < expected => {
                    let when = format!("after {read} of the {expected} bytes the header claims");
                    Err(gzip_error(label, e, &when))
                }
                Some(e) => Err(gzip_error(label, e, "at the end of the stream")),
                None if read < expected => Err(bad(format!(
                    "gzip data is truncated: header claims {} bytes, the stream holds {}",
                    expected + skip,
                    skip + read
                ))),
                None if read > expected => Err(bad(format!(
                    "the gzip stream holds more data than the header claims ({expected} bytes)"
                ))),
                None => Ok(bytes),
            }
        }
    }
}

/// The decompressed data of every gzip member in a stream, one after another,
/// as gunzip reads concatenated members; each member's checksum and length
/// are checked at its end. Bytes after a member that do not start another
/// are an error ([`TrailingBytes`]), not silently ignored.
struct GzipMembers<R: BufRead> {
    decoder: Option<GzDecoder<R>>,
}

/// What follows the last gzip member when it is not another member: the first
/// few bytes, for the message.
#[derive(Debug)]
struct TrailingBytes(Vec<u8>);

impl std::fmt::Display for TrailingBytes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the gzip data is followed by bytes that are not gzip data (\"{}\")",
            self.0.escape_ascii()
        )
    }
}

impl std::error::Error for TrailingBytes {}

impl<R: BufRead> GzipMembers<R> {
    fn new(reader: R) -> Self {
        GzipMembers {
            decoder: Some(GzDecoder::new(reader)),
        }
    }
}

impl<R: BufRead> Read for GzipMembers<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        loop {
            let Some(decoder) = self.decoder.as_mut() else {
                return Ok(0);
            };
            let n = decoder.read(buf)?;
            if n > 0 || buf.is_empty() {
                return Ok(n);
            }
            // This member has ended, its checksum checked: another one, or the end?
            let rest = decoder.get_mut().fill_buf()?;
            if rest.is_empty() {
                self.decoder = None;
                return Ok(0);
            }
            if !rest.starts_with(&[0x1f, 0x8b]) {
                let start = rest[..rest.len().min(8)].to_vec();
                return Err(io::Error::other(TrailingBytes(start)));
            }
            let reader = self.decoder.take().expect("a decoder").into_inner();
            self.decoder = Some(GzDecoder::new(reader));
        }
    }
}

/// Reads `reader` to its end or to `limit` bytes, whichever comes first,
/// growing the buffer as data arrives: at first to `guess` (at least 64 KiB),
/// then at most doubling, never past `limit`. So a header's claim alone
/// allocates nothing, and memory running out is an error, not an abort. The
/// read error that stopped it, if any, comes back with the bytes read so far.
fn read_capped(
    mut reader: impl Read,
    limit: u64,
    guess: u64,
    label: &str,
) -> Result<(Vec<u8>, Option<io::Error>)> {
    let limit = usize::try_from(limit)
        .map_err(|_| Error::OutOfMemory(format!("{label}: {limit} bytes of voxels")))?;
    let mut buf: Vec<u8> = Vec::new();
    let mut filled = 0;
    while filled < limit {
        if filled == buf.len() {
            let first = usize::try_from(guess).unwrap_or(usize::MAX).max(1 << 16);
            let grow = if buf.is_empty() { first } else { buf.len() }.min(limit - filled);
            buf.try_reserve_exact(grow).map_err(|_| {
                Error::OutOfMemory(format!("{label}: {} bytes of voxels", buf.len() + grow))
            })?;
            buf.resize(buf.len() + grow, 0);
        }
        match reader.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => {
                buf.truncate(filled);
                return Ok((buf, Some(e)));
            }
        }
    }
    buf.truncate(filled);
    Ok((buf, None))
}

/// A decompression error with the file name: truncated or corrupt gzip, or
/// bytes after it that are not gzip data; `when` says where in the stream.
fn gzip_error(label: &str, e: io::Error, when: &str) -> Error {
    if let Some(trailing) = e.get_ref().and_then(|i| i.downcast_ref::<TrailingBytes>()) {
        return Error::input(format!("{label}: {trailing}, {when}"));
    }
    match e.kind() {
        io::ErrorKind::UnexpectedEof => {
            Error::input(format!("{label}: gzip data is truncated {when} ({e})"))
        }
        io::ErrorKind::InvalidInput | io::ErrorKind::InvalidData => {
            Error::input(format!("{label}: corrupt gzip data {when} ({e})"))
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
            ("(0,0,0) (0,1,0) (0,0,1)", "axis 0 has length 0"),
            ("(1,0,0) (0,nan,0) (0,0,1)", "non-finite"),
            ("(1,0,0) (0,1,0) (0,0,1e39)", "finite and positive"),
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
    fn sizes_say_which_one_is_wrong() {
        assert_eq!(parse_sizes(" 4  5 +6 "), Ok([4, 5, 6]));
        assert_eq!(parse_sizes("-0 2 2"), Ok([0, 2, 2])); // refused later: zero
        for (bad, word) in [
            ("4 5", "it gives 2"),
            ("", "it gives 0"),
            ("4 -5 6", "-5 is negative"),
            ("4 5 x", "'x' is not a number"),
            ("4 5 -", "'-' is not a number"),
            ("4 5 6.0", "'6.0' is not a number"),
            ("4 5 4294967296", "4294967296 voxels along axis 2 exceeds"),
        ] {
            let e = parse_sizes(bad).unwrap_err();
            assert!(e.contains(word) && e.contains("three whole"), "{bad}: {e}");
        }
    }

    #[test]
    fn quoted_values_stay_short_and_readable() {
        assert_eq!(quoted("uchar"), "uchar");
        assert_eq!(quoted("a\tb\u{fffd}"), "a\\tb\\u{fffd}");
        assert_eq!(quoted(&"7".repeat(100)), format!("{}...", "7".repeat(60)));
        assert_eq!(quoted("NRRD\0\u{1}\u{2}\u{3}\u{4}xyz"), "NRRD[binary data]");
    }

    #[test]
    fn invalid_utf8_matters_only_where_voxcast_reads() {
        let ok = header(&format!("{BASE}type: uchar\ncontent: caf\u{fffd}\n"));
        assert!(ok.is_ok(), "{ok:?}");
        for bad in [
            "type: uchar\u{fffd}",
            "sizes\u{fffd}: 1",
            "data file: caf\u{fffd}.raw",
        ] {
            let e = header(&format!("{BASE}type: uchar\n{bad}\n")).unwrap_err();
            assert!(e.contains("invalid UTF-8"), "{bad}: {e}");
        }
    }

    #[test]
    fn capped_reads_grow_with_the_data_not_the_claim() {
        let data = vec![7u8; 100_000];
        let (bytes, error) = read_capped(&data[..], 1 << 40, 0, "x").unwrap();
        assert!(error.is_none());
        assert_eq!(bytes, data);
        assert!(bytes.capacity() <= 2 * data.len(), "{}", bytes.capacity());
        let (bytes, _) = read_capped(&data[..], 10, 1 << 40, "x").unwrap();
        assert_eq!((bytes.len(), bytes.capacity()), (10, 10));
    }

    #[test]
    fn in_memory_reading_refuses_a_detached_header() {
        let bytes = format!("NRRD0004\n{BASE}type: uchar\ndata file: v.raw\n\n");
        let e = read_nrrd_bytes(bytes.as_bytes(), "mem")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("mem: ") && e.contains("'v.raw'"), "{e}");
    }

    #[test]
    fn gzip_members_are_one_stream_and_trailing_bytes_an_error() {
        use flate2::{write::GzEncoder, Compression};
        use std::io::Write;
        let gz = |data: &[u8]| {
            let mut e = GzEncoder::new(Vec::new(), Compression::fast());
            e.write_all(data).unwrap();
            e.finish().unwrap()
        };
        let two = [gz(b"abc"), gz(b""), gz(b"def")].concat();
        let mut out = Vec::new();
        GzipMembers::new(&two[..]).read_to_end(&mut out).unwrap();
        assert_eq!(out, b"abcdef");
        let trailing = [gz(b"abc"), b"\0\0".to_vec()].concat();
        let e = GzipMembers::new(&trailing[..])
            .read_to_end(&mut Vec::new())
            .unwrap_err();
        assert!(e.get_ref().unwrap().is::<TrailingBytes>(), "{e}");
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
