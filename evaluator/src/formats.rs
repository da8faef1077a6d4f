//! Trajectory file formats (SPEC 3.1): `tum`, `euroc`, `kitti`, `auto`, and KITTI `times.txt`.
//!
//! The parser streams: it reads the file in 64 KiB chunks, splits lines in place and parses
//! fields without allocating per line, so a 1,000,000-pose file costs only the poses it yields.
//! Files of 8 MB and more are shared out between the cores ([`parse_files`], the `parallel`
//! module), with the same results as one thread.
//!
//! Rules: fields are separated by runs of spaces or tabs (commas for `euroc`, with spaces
//! around them allowed); blank lines and lines whose first non-blank character is `#` are
//! skipped; a UTF-8 BOM and CRLF line ends are accepted. `auto` looks at the first data line:
//! a comma in it (or a `.csv` name) means `euroc`, else 8 fields mean `tum` and 12 `kitti`.

use std::io::Read;
use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::column::Column;
use crate::error::{ParseError, ParseErrorKind};
use crate::trajectory::{PackedQuaternions, Rotations, Trajectory};

#[cfg(unix)]
mod parallel;

/// Longest accepted line, in bytes, without its line end.
pub const MAX_LINE: usize = 4096;
const CHUNK: usize = 1 << 16;
/// Quaternions whose norm differs from 1 by more than this are reported in a warning.
const UNIT_TOLERANCE: f64 = 1e-3;

/// A trajectory file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    #[default]
    Auto,
    Tum,
    Euroc,
    Kitti,
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Self::Auto),
            "tum" => Ok(Self::Tum),
            "euroc" => Ok(Self::Euroc),
            "kitti" => Ok(Self::Kitti),
            other => Err(format!(
                "unknown format '{other}' (expected auto, tum, euroc or kitti)"
            )),
        }
    }
}

/// For rows that store the format as text: an unknown value is an error, never `auto`.
impl TryFrom<String> for Format {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Auto => "auto",
            Self::Tum => "tum",
            Self::Euroc => "euroc",
            Self::Kitti => "kitti",
        })
    }
}

/// A parsed file: the trajectory, the format it was read as, and warnings for the user.
#[derive(Debug, Clone)]
pub struct Parsed {
    pub trajectory: Trajectory,
    pub format: Format,
    pub warnings: Vec<String>,
}

/// Parses a trajectory file from disk; `max_poses` is the track's limit.
///
/// # Errors
/// A [`ParseError`] naming the file (its file name), the line and the problem.
pub fn parse_path(path: &Path, format: Format, max_poses: usize) -> Result<Parsed, ParseError> {
    let name = display_name(path);
    let file = std::fs::File::open(path).map_err(|e| ParseError {
        file: name.clone(),
        line: None,
        kind: ParseErrorKind::Io(e.to_string()),
    })?;
    parse_file(&name, file, format, max_poses)
}

/// Parses an open trajectory file; `name` is the file name used in messages.
///
/// # Errors
/// As [`parse_reader`].
pub fn parse_file(
    name: &str,
    file: std::fs::File,
    format: Format,
    max_poses: usize,
) -> Result<Parsed, ParseError> {
    let mut results = parse_files(&[(name, &file, format)], max_poses);
    results
        .pop()
        .unwrap_or_else(|| unreachable!("one result per file"))
}

/// Parses open files at once, on every core: the files' bytes are shared out between the
/// threads, a large file beside a small one being cut at a line (SPEC 9's speed on a GT
/// with three times the estimate's poses). One result per `(name, file, format)`, in order,
/// each the same as [`parse_reader`] gives.
pub fn parse_files(
    files: &[(&str, &std::fs::File, Format)],
    max_poses: usize,
) -> Vec<Result<Parsed, ParseError>> {
    #[cfg(unix)]
    {
        let threads = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
        let inputs: Vec<parallel::Input<'_>> = files
            .iter()
            .map(|&(name, file, format)| parallel::Input { name, file, format })
            .collect();
        parallel::parse_all(&inputs, max_poses, threads, parallel::MIN_PART)
    }
    #[cfg(not(unix))]
    files
        .iter()
        .map(|&(name, mut file, format)| {
            let len = file.metadata().map_or(0, |m| m.len());
            parse_sequential(name, &mut file, len, format, max_poses)
        })
        .collect()
}

/// [`parse_file`] on one thread, from the reader's current position.
fn parse_sequential<R: Read>(
    name: &str,
    file: R,
    len: u64,
    format: Format,
    max_poses: usize,
) -> Result<Parsed, ParseError> {
    let mut sink = PoseSink::new(name, format, max_poses, len);
    for_each_line(name, file, |line_no, line| sink.line(line_no, line))?;
    sink.finish()
}

/// Room for as many poses as a file of `len` bytes can hold (a pose line has at least 16
/// bytes), so that the columns never grow by copying: a reserved page that is never written
/// takes no memory, while each doubling of a million-pose column briefly held both copies
/// (peak RSS 204 MB against 140 MB on the benchmark's 6dec pair).
fn capacity_for(len: u64, max_poses: usize) -> usize {
    usize::try_from(len / 16)
        .unwrap_or(usize::MAX)
        .min(max_poses.saturating_add(1))
}

/// A trajectory from rows of `t tx ty tz qx qy qz qw` already in memory (the Python
/// package's arrays), with the checks a TUM file's lines get: finite values, non-decreasing
/// stamps, a non-zero quaternion (normalised, with the same warning), the pose limit. Errors
/// give the 1-based row as their line. A `t` column that is NaN in every row means no stamps:
/// a KITTI trajectory without its times, paired by index.
///
/// # Errors
/// A [`ParseError`] naming `name` and the row.
pub fn parse_rows(name: &str, rows: &[[f64; 8]], max_poses: usize) -> Result<Parsed, ParseError> {
    let unstamped = !rows.is_empty() && rows.iter().all(|r| r[0].is_nan());
    let room = u64::try_from(rows.len())
        .unwrap_or(u64::MAX)
        .saturating_mul(16);
    let mut sink = PoseSink::new(name, Format::Tum, max_poses, room);
    sink.expect_exactly(rows.len().min(max_poses));
    for (i, row) in rows.iter().enumerate() {
        let line = i + 1;
        if sink.count >= max_poses {
            return Err(ParseError {
                file: name.to_owned(),
                line: Some(line),
                kind: ParseErrorKind::TooManyPoses { limit: max_poses },
            });
        }
        let checked = usize::from(unstamped);
        if let Some(field) = (checked..8).find(|&f| !row[f].is_finite()) {
            return Err(ParseError {
                file: name.to_owned(),
                line: Some(line),
                kind: ParseErrorKind::NonFinite {
                    field: field + 1,
                    name: TUM_NAMES[field],
                    text: row[field].to_string(),
                },
            });
        }
        // Unstamped rows are numbered, so that no stamp check or warning applies to them.
        let stamp = if unstamped { i as f64 } else { row[0] };
        sink.push_quaternion_pose(
            line,
            stamp,
            [row[1], row[2], row[3]],
            [row[7], row[4], row[5], row[6]],
        )?;
    }
    let mut parsed = sink.finish()?;
    if unstamped {
        parsed.trajectory.clear_stamps();
    }
    Ok(parsed)
}

/// Parses a KITTI `times.txt` from disk.
///
/// # Errors
/// As [`parse_times_reader`].
pub fn parse_times_path(path: &Path, max_poses: usize) -> Result<Vec<f64>, ParseError> {
    let name = display_name(path);
    let file = std::fs::File::open(path).map_err(|e| ParseError {
        file: name.clone(),
        line: None,
        kind: ParseErrorKind::Io(e.to_string()),
    })?;
    parse_times_reader(&name, file, max_poses)
}

/// The name messages give a file: its file name, or the whole path when it has none.
pub fn display_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// Parses a trajectory from any reader; `name` is the file name used in messages (and by
/// `auto` for the `.csv` rule).
///
/// # Errors
/// A [`ParseError`] naming `name`, the 1-based line and the problem.
pub fn parse_reader<R: Read>(
    name: &str,
    reader: R,
    format: Format,
    max_poses: usize,
) -> Result<Parsed, ParseError> {
    parse_sequential(name, reader, 0, format, max_poses)
}

/// Parses a KITTI `times.txt`: one stamp (seconds) a line, non-decreasing.
///
/// # Errors
/// A [`ParseError`] naming `name`, the line and the problem.
pub fn parse_times_reader<R: Read>(
    name: &str,
    reader: R,
    max_poses: usize,
) -> Result<Vec<f64>, ParseError> {
    let mut stamps: Vec<f64> = Vec::new();
    for_each_line(name, reader, |line_no, line| {
        let err = |kind| ParseError {
            file: name.to_owned(),
            line: Some(line_no),
            kind,
        };
        let mut fields = [0.0; 1];
        let n = split_into(line, Fields::Blanks, &mut fields, &["timestamp"]).map_err(err)?;
        if n != 1 {
            return Err(err(ParseErrorKind::FieldCount {
                expected: "1 field (timestamp)",
                found: n,
            }));
        }
        if stamps.len() >= max_poses {
            return Err(err(ParseErrorKind::TooManyPoses { limit: max_poses }));
        }
        if let Some(&prev) = stamps.last()
            && fields[0] < prev
        {
            return Err(err(ParseErrorKind::TimestampDecreasing {
                stamp: fields[0],
                previous: prev,
            }));
        }
        stamps.push(fields[0]);
        Ok(())
    })?;
    if stamps.is_empty() {
        return Err(ParseError {
            file: name.to_owned(),
            line: None,
            kind: ParseErrorKind::Empty,
        });
    }
    Ok(stamps)
}

/// Gives a KITTI trajectory the stamps of its `times.txt` (`times_name` for messages).
///
/// # Errors
/// [`ParseErrorKind::TimesCount`] when the counts differ.
pub fn attach_times(
    parsed: &mut Parsed,
    stamps: Vec<f64>,
    times_name: &str,
) -> Result<(), ParseError> {
    if stamps.len() != parsed.trajectory.len() {
        return Err(ParseError {
            file: times_name.to_owned(),
            line: None,
            kind: ParseErrorKind::TimesCount {
                expected: parsed.trajectory.len(),
                found: stamps.len(),
            },
        });
    }
    parsed.trajectory.set_stamps(stamps);
    Ok(())
}

/// Calls `f` with each data line (1-based number, bytes without line end, not blank, not a
/// comment). Enforces [`MAX_LINE`], strips a BOM, refuses UTF-16.
fn for_each_line<R: Read>(
    name: &str,
    reader: R,
    f: impl FnMut(usize, &[u8]) -> Result<(), ParseError>,
) -> Result<(), ParseError> {
    for_each_line_until(name, reader, true, |_| u64::MAX, f).map(|_| ())
}

/// [`for_each_line`] over the lines that start before a limit of `reader` ([`Limit`]);
/// `first` says whether the reader starts at the file's start (where a BOM may be). Returns
/// the number of lines read.
fn for_each_line_until<R: Read>(
    name: &str,
    reader: R,
    mut first: bool,
    limit: impl Limit,
    mut f: impl FnMut(usize, &[u8]) -> Result<(), ParseError>,
) -> Result<usize, ParseError> {
    for_each_raw_line_until(name, reader, limit, |line_no, line| {
        handle_line(name, line_no, line, &mut first, &mut f)
    })
}

/// Calls `f` with each line of `reader` (1-based number, bytes without the `\n`), in 64 KiB
/// chunks, refusing lines longer than [`MAX_LINE`]. The compatibility readers apply their own
/// rules to these raw lines.
pub(crate) fn for_each_raw_line<R: Read>(
    name: &str,
    reader: R,
    f: impl FnMut(usize, &[u8]) -> Result<(), ParseError>,
) -> Result<(), ParseError> {
    for_each_raw_line_until(name, reader, |_| u64::MAX, f).map(|_| ())
}

/// Where a reading stops: called with `0` before the first line and then with the offset
/// (bytes into the reader) of each line that starts at or after the offset it last returned,
/// it returns the offset before which lines are read; the reading stops at the first line
/// that starts at or after the offset returned for it. A fixed limit is `|_| limit`; a part
/// of a file read on several threads claims its bytes as it goes
/// ([`parallel`]'s claims, which another thread may shorten).
trait Limit: FnMut(u64) -> u64 {}

impl<F: FnMut(u64) -> u64> Limit for F {}

/// [`for_each_raw_line`], stopping before the first line that starts at or after the
/// [`Limit`]; returns the number of lines read.
fn for_each_raw_line_until<R: Read>(
    name: &str,
    mut reader: R,
    mut limit: impl Limit,
    mut f: impl FnMut(usize, &[u8]) -> Result<(), ParseError>,
) -> Result<usize, ParseError> {
    let io_err = |e: std::io::Error| ParseError {
        file: name.to_owned(),
        line: None,
        kind: ParseErrorKind::Io(e.to_string()),
    };
    let mut buf = vec![0u8; CHUNK];
    let (mut start, mut end) = (0usize, 0usize);
    // Offset of `buf[0]` from the reader's start.
    let mut base = 0u64;
    let mut line_no = 0usize;
    let mut eof = false;
    let mut until = limit(0);
    loop {
        let at = base + start as u64;
        if at >= until {
            until = limit(at);
            if at >= until {
                return Ok(line_no);
            }
        }
        if let Some(pos) = find_newline(&buf[start..end]) {
            line_no += 1;
            f(line_no, &buf[start..start + pos])?;
            start += pos + 1;
            continue;
        }
        if end - start > MAX_LINE + 1 {
            return Err(ParseError {
                file: name.to_owned(),
                line: Some(line_no + 1),
                kind: ParseErrorKind::LineTooLong { limit: MAX_LINE },
            });
        }
        if eof {
            if start < end {
                line_no += 1;
                f(line_no, &buf[start..end])?;
            }
            return Ok(line_no);
        }
        buf.copy_within(start..end, 0);
        base += start as u64;
        end -= start;
        start = 0;
        loop {
            match reader.read(&mut buf[end..]) {
                Ok(0) => {
                    eof = true;
                    break;
                }
                Ok(n) => {
                    end += n;
                    break;
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(io_err(e)),
            }
        }
    }
}

/// Position of the first `\n`, eight bytes at a time (the classic "has zero byte" test).
/// Kept instead of the memchr crate: on trajectory lines (about 100 bytes) `memchr::memchr`
/// made the whole parse of a 1,000,000-line TUM file 2 to 6 % slower here (best of 10 runs,
/// interleaved), its setup costing more than it saves on so short a search.
fn find_newline(s: &[u8]) -> Option<usize> {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    const NL: u64 = 0x0a0a_0a0a_0a0a_0a0a;
    let mut chunks = s.chunks_exact(8);
    let mut offset = 0;
    for chunk in &mut chunks {
        let mut word = [0u8; 8];
        word.copy_from_slice(chunk);
        let x = u64::from_le_bytes(word) ^ NL;
        if (x.wrapping_sub(LO) & !x & HI) != 0 {
            return chunk.iter().position(|&b| b == b'\n').map(|p| offset + p);
        }
        offset += 8;
    }
    chunks
        .remainder()
        .iter()
        .position(|&b| b == b'\n')
        .map(|p| offset + p)
}

fn handle_line(
    name: &str,
    line_no: usize,
    mut line: &[u8],
    first: &mut bool,
    f: &mut impl FnMut(usize, &[u8]) -> Result<(), ParseError>,
) -> Result<(), ParseError> {
    if *first {
        *first = false;
        if line.starts_with(&[0xFF, 0xFE]) || line.starts_with(&[0xFE, 0xFF]) {
            return Err(ParseError {
                file: name.to_owned(),
                line: Some(1),
                kind: ParseErrorKind::Utf16,
            });
        }
        if let Some(rest) = line.strip_prefix(&[0xEF, 0xBB, 0xBF]) {
            line = rest;
        }
    }
    if let Some(rest) = line.strip_suffix(b"\r") {
        line = rest;
    }
    if line.len() > MAX_LINE {
        return Err(ParseError {
            file: name.to_owned(),
            line: Some(line_no),
            kind: ParseErrorKind::LineTooLong { limit: MAX_LINE },
        });
    }
    let trimmed = trim(line);
    if trimmed.is_empty() || trimmed[0] == b'#' {
        return Ok(());
    }
    f(line_no, trimmed)
}

fn is_blank(b: u8) -> bool {
    b == b' ' || b == b'\t'
}

fn trim(mut s: &[u8]) -> &[u8] {
    while let [first, rest @ ..] = s {
        if is_blank(*first) {
            s = rest;
        } else {
            break;
        }
    }
    while let [rest @ .., last] = s {
        if is_blank(*last) {
            s = rest;
        } else {
            break;
        }
    }
    s
}

/// Parses one field as a decimal number, correctly rounded (the value `str::parse` gives):
/// the whole of `text` must be the number (`field` and `names` name it in errors).
pub(crate) fn parse_field(
    text: &[u8],
    field: usize,
    names: &[&'static str],
) -> Result<f64, ParseErrorKind> {
    let bare = text.first().is_some_and(|&b| !is_blank(b))
        && text.last().is_some_and(|&b| !is_blank(b))
        && !text.contains(&b',');
    let mut one = [0.0];
    if bare && split_into(text, Fields::Commas, &mut one, names) == Ok(1) {
        return Ok(one[0]);
    }
    field_value(text, field, names)
}

/// A field that [`split_into`] did not take as a number: its value, or why it is not one.
/// It reads Rust's float grammar with `str::parse` (signs, "5.", ".5", exponents, "inf",
/// "nan"), which fast-float2 reads alike (`the_number_parser_agrees_with_str_parse`), and
/// refuses non-finite values.
#[cold]
#[inline(never)]
fn field_value(text: &[u8], field: usize, names: &[&'static str]) -> Result<f64, ParseErrorKind> {
    let name = names.get(field - 1).copied().unwrap_or("value");
    let shown = || String::from_utf8_lossy(&text[..text.len().min(40)]).into_owned();
    let value: f64 = std::str::from_utf8(text)
        .ok()
        .and_then(|t| t.parse().ok())
        .ok_or_else(|| ParseErrorKind::NotANumber {
            field,
            name,
            text: shown(),
        })?;
    if !value.is_finite() {
        return Err(ParseErrorKind::NonFinite {
            field,
            name,
            text: shown(),
        });
    }
    Ok(value)
}

/// How the fields of a line are separated: runs of blanks (TUM, KITTI), or commas with
/// blanks around them (EuRoC).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fields {
    Blanks,
    Commas,
}

/// Splits `line` into fields, parsing up to `out.len()`; returns the field count (a comma
/// line has one field more than it has commas, empty ones included).
///
/// Each field is parsed where it starts (`fast_float2::parse_partial`, correctly rounded),
/// which finds its end while reading it, instead of first cutting the line into fields and
/// then parsing each: a field is taken when the number is finite and ends at its separator
/// or the end of the line, and anything else goes through [`field_value`] for its value or
/// its message. This is the evaluator's only call of fast-float2, so that the compiler
/// inlines it here: with a second caller it did not, and the parse of the benchmark's `rate`
/// pair took 158 ms instead of 138 (tenth percentiles of 24 interleaved runs).
#[inline(never)]
fn split_into(
    line: &[u8],
    sep: Fields,
    out: &mut [f64],
    names: &[&'static str],
) -> Result<usize, ParseErrorKind> {
    let n = line.len();
    let ends_field = |b: u8| match sep {
        Fields::Blanks => is_blank(b),
        Fields::Commas => b == b',',
    };
    let field_end = |mut i: usize| {
        while i < n && !ends_field(line[i]) {
            i += 1;
        }
        i
    };
    let (mut count, mut i) = (0, 0);
    loop {
        while i < n && is_blank(line[i]) {
            i += 1;
        }
        if i == n && sep == Fields::Blanks {
            return Ok(count);
        }
        if count < out.len() {
            let taken = fast_float2::parse_partial::<f64, _>(&line[i..])
                .ok()
                .and_then(|(value, used)| {
                    let mut end = i + used;
                    if sep == Fields::Commas {
                        while end < n && is_blank(line[end]) {
                            end += 1;
                        }
                    }
                    (value.is_finite() && (end == n || ends_field(line[end])))
                        .then_some((value, end))
                });
            match taken {
                Some((value, end)) => {
                    out[count] = value;
                    i = end;
                }
                None => {
                    let end = field_end(i);
                    out[count] = field_value(trim(&line[i..end]), count + 1, names)?;
                    i = end;
                }
            }
        } else {
            i = field_end(i);
        }
        count += 1;
        if sep == Fields::Commas {
            if i == n {
                return Ok(count);
            }
            i += 1; // the comma
        }
    }
}

const TUM_NAMES: [&str; 8] = ["timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"];
const EUROC_NAMES: [&str; 8] = ["timestamp_ns", "px", "py", "pz", "qw", "qx", "qy", "qz"];
const KITTI_NAMES: [&str; 12] = [
    "r11", "r12", "r13", "tx", "r21", "r22", "r23", "ty", "r31", "r32", "r33", "tz",
];

/// Accumulates poses line by line.
struct PoseSink<'a> {
    name: &'a str,
    format: Format,
    max_poses: usize,
    /// The bytes the sink's lines come from (with those of the parts appended to it).
    room: u64,
    stamps: Column<f64>,
    positions: Column<Vector3<f64>>,
    quats: PackedQuaternions,
    mats: Vec<Matrix3<f64>>,
    /// Poses pushed, and the stamp of the last (kept here so that each line's checks read no
    /// column).
    count: usize,
    last_stamp: f64,
    /// Line of the first pose (0 before it).
    first_line: usize,
    duplicates: usize,
    first_duplicate: usize,
    non_unit: usize,
    first_non_unit: (usize, f64),
}

impl<'a> PoseSink<'a> {
    /// A sink for the poses of `room` bytes of lines (with room for as many as those can
    /// hold: [`capacity_for`]).
    fn new(name: &'a str, format: Format, max_poses: usize, room: u64) -> Self {
        let cap = capacity_for(room, max_poses);
        Self {
            name,
            format,
            max_poses,
            room,
            stamps: Column::with_capacity(cap),
            positions: Column::with_capacity(cap),
            quats: PackedQuaternions::with_capacity(cap),
            mats: Vec::new(),
            count: 0,
            last_stamp: 0.0,
            first_line: 0,
            duplicates: 0,
            first_duplicate: 0,
            non_unit: 0,
            first_non_unit: (0, 0.0),
        }
    }

    fn line(&mut self, line_no: usize, line: &[u8]) -> Result<(), ParseError> {
        let err = |kind| ParseError {
            file: self.name.to_owned(),
            line: Some(line_no),
            kind,
        };
        if self.format == Format::Auto {
            self.format = detect(self.name, line).map_err(err)?;
        }
        if self.count >= self.max_poses {
            return Err(err(ParseErrorKind::TooManyPoses {
                limit: self.max_poses,
            }));
        }
        if self.count == 0 {
            self.expect(line.len());
        }
        let mut f = [0.0f64; 12];
        match self.format {
            Format::Tum => {
                let n = split_into(line, Fields::Blanks, &mut f[..8], &TUM_NAMES).map_err(err)?;
                if n != 8 {
                    return Err(err(ParseErrorKind::FieldCount {
                        expected: "8 fields (timestamp tx ty tz qx qy qz qw)",
                        found: n,
                    }));
                }
                self.push_quaternion_pose(
                    line_no,
                    f[0],
                    [f[1], f[2], f[3]],
                    [f[7], f[4], f[5], f[6]],
                )
            }
            Format::Euroc => {
                let n = split_into(line, Fields::Commas, &mut f[..8], &EUROC_NAMES).map_err(err)?;
                if n < 8 {
                    return Err(err(ParseErrorKind::FieldCount {
                        expected: "at least 8 comma-separated fields (timestamp_ns, px, py, pz, qw, qx, qy, qz)",
                        found: n,
                    }));
                }
                self.push_quaternion_pose(
                    line_no,
                    f[0] / 1e9,
                    [f[1], f[2], f[3]],
                    [f[4], f[5], f[6], f[7]],
                )
            }
            Format::Kitti | Format::Auto => {
                let n = split_into(line, Fields::Blanks, &mut f, &KITTI_NAMES).map_err(err)?;
                if n != 12 {
                    return Err(err(ParseErrorKind::FieldCount {
                        expected: "12 fields (a row-major 3x4 matrix [R|t])",
                        found: n,
                    }));
                }
                let r = Matrix3::new(f[0], f[1], f[2], f[4], f[5], f[6], f[8], f[9], f[10]);
                let det = r.determinant();
                let ortho_err = (r.transpose() * r - Matrix3::identity()).amax();
                if !(det > 0.0 && ortho_err <= 1e-3) {
                    return Err(err(ParseErrorKind::NotARotation {
                        det,
                        err: ortho_err,
                    }));
                }
                self.mats.push(r);
                self.positions.push(Vector3::new(f[3], f[7], f[11]));
                self.count += 1;
                Ok(())
            }
        }
    }

    /// Tells the columns how many poses to expect ([`Column::expect`]): 97 % of the lines of
    /// the first data line's length that the sink's bytes hold (a file's lines are mostly
    /// alike), so that a column's last, partly filled 2 MiB is rarely a huge page; at worst, a
    /// file whose later lines are much longer than its first, each column holds one mostly
    /// empty 2 MiB page.
    fn expect(&mut self, first_line: usize) {
        let per_line = u64::try_from(first_line)
            .unwrap_or(u64::MAX)
            .saturating_add(1);
        let n = usize::try_from(self.room / per_line / 100 * 97)
            .unwrap_or(usize::MAX)
            .min(self.max_poses);
        self.stamps.expect(n);
        self.positions.expect(n);
        self.quats.expect(n);
    }

    /// Tells the columns that exactly `n` poses come ([`Column::expect`]).
    fn expect_exactly(&mut self, n: usize) {
        self.stamps.expect(n);
        self.positions.expect(n);
        self.quats.expect(n);
    }

    fn push_quaternion_pose(
        &mut self,
        line_no: usize,
        stamp: f64,
        p: [f64; 3],
        q: [f64; 4],
    ) -> Result<(), ParseError> {
        let err = |kind| ParseError {
            file: self.name.to_owned(),
            line: Some(line_no),
            kind,
        };
        if self.count == 0 {
            self.first_line = line_no;
        } else {
            let prev = self.last_stamp;
            if stamp < prev {
                return Err(err(ParseErrorKind::TimestampDecreasing {
                    stamp,
                    previous: prev,
                }));
            }
            if stamp == prev {
                if self.duplicates == 0 {
                    self.first_duplicate = line_no;
                }
                self.duplicates += 1;
            }
        }
        let n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
        if n2 < f64::EPSILON * 4.0 {
            return Err(err(ParseErrorKind::ZeroQuaternion));
        }
        let norm = n2.sqrt();
        if (norm - 1.0).abs() > UNIT_TOLERANCE {
            if self.non_unit == 0 {
                self.first_non_unit = (line_no, norm);
            }
            self.non_unit += 1;
        }
        self.stamps.push(stamp);
        self.positions.push(Vector3::from(p));
        self.quats.push_with_norm(q, norm);
        self.count += 1;
        self.last_stamp = stamp;
        Ok(())
    }

    /// Appends the poses of `next`, a sink that read the lines after this one's (numbered
    /// from 1 after `lines_before` lines), with the checks that span the two: the order and
    /// repetition of the stamps where they meet, and the pose limit.
    fn append(&mut self, next: Self, lines_before: usize) -> Result<(), ParseError> {
        if let (Some(&previous), Some(&stamp)) = (self.stamps.last(), next.stamps.first()) {
            let line = lines_before + next.first_line;
            if stamp < previous {
                return Err(ParseError {
                    file: self.name.to_owned(),
                    line: Some(line),
                    kind: ParseErrorKind::TimestampDecreasing { stamp, previous },
                });
            }
            if stamp == previous {
                if self.duplicates == 0 {
                    self.first_duplicate = line;
                }
                self.duplicates += 1;
            }
        }
        if next.duplicates > 0 {
            if self.duplicates == 0 {
                self.first_duplicate = lines_before + next.first_duplicate;
            }
            self.duplicates += next.duplicates;
        }
        if next.non_unit > 0 {
            if self.non_unit == 0 {
                self.first_non_unit = (lines_before + next.first_non_unit.0, next.first_non_unit.1);
            }
            self.non_unit += next.non_unit;
        }
        if self.positions.len() + next.positions.len() > self.max_poses {
            return Err(ParseError {
                file: self.name.to_owned(),
                line: None,
                kind: ParseErrorKind::TooManyPoses {
                    limit: self.max_poses,
                },
            });
        }
        if self.positions.is_empty() {
            self.first_line = lines_before + next.first_line;
        }
        self.stamps.extend_from_slice(&next.stamps);
        self.positions.extend_from_slice(&next.positions);
        self.quats.extend(&next.quats);
        self.mats.extend_from_slice(&next.mats);
        if next.count > 0 {
            self.count += next.count;
            self.last_stamp = next.last_stamp;
        }
        Ok(())
    }

    fn finish(self) -> Result<Parsed, ParseError> {
        if self.positions.is_empty() {
            return Err(ParseError {
                file: self.name.to_owned(),
                line: None,
                kind: ParseErrorKind::Empty,
            });
        }
        let mut warnings = Vec::new();
        if self.duplicates > 0 {
            warnings.push(format!(
                "{}: {} pose(s) repeat the timestamp of the pose before them (first at line {}); kept for association as evo does, dropped for robustness",
                self.name, self.duplicates, self.first_duplicate
            ));
        }
        if self.non_unit > 0 {
            warnings.push(format!(
                "{}: {} quaternion(s) are not of unit length (first at line {}, norm {:.6}); they were normalised",
                self.name, self.non_unit, self.first_non_unit.0, self.first_non_unit.1
            ));
        }
        let trajectory = match self.format {
            Format::Kitti => {
                Trajectory::from_columns(None, self.positions, Rotations::Matrices(self.mats))
            }
            _ => Trajectory::from_columns(
                Some(self.stamps),
                self.positions,
                Rotations::Quaternions(self.quats),
            ),
        };
        Ok(Parsed {
            trajectory,
            format: self.format,
            warnings,
        })
    }
}

fn detect(name: &str, line: &[u8]) -> Result<Format, ParseErrorKind> {
    let is_csv = name.to_ascii_lowercase().ends_with(".csv");
    let has_comma = line.contains(&b',');
    let found = line
        .split(|&b| is_blank(b))
        .filter(|t| !t.is_empty())
        .count();
    if is_csv && !has_comma && found == 8 {
        return Err(ParseErrorKind::TumNamedCsv);
    }
    if is_csv || has_comma {
        return Ok(Format::Euroc);
    }
    match found {
        8 => Ok(Format::Tum),
        12 => Ok(Format::Kitti),
        found => Err(ParseErrorKind::UnknownFormat { found }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str, format: Format) -> Result<Parsed, ParseError> {
        parse_reader("est.txt", text.as_bytes(), format, 100)
    }

    #[test]
    fn a_tum_file_named_csv_is_told_to_be_renamed() {
        let text = "# comment\n1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 0 1\n";
        let e = parse_reader("h1.csv", text.as_bytes(), Format::Auto, 10).expect_err("tum as csv");
        assert_eq!(e.line, Some(2));
        assert!(e.to_string().contains("rename it to .txt"), "{e}");
        parse_reader("h1.txt", text.as_bytes(), Format::Auto, 10).expect("the same file as .txt");
    }

    #[test]
    fn tum_lines_with_comments_bom_crlf_and_tabs_are_read() {
        let text = "\u{feff}# header\r\n\r\n1.0 0 0 0 0 0 0 1\r\n  2.0\t1 2 3  0 0 0 2\r\n";
        let p = parse(text, Format::Auto).expect("valid file");
        assert_eq!(p.format, Format::Tum);
        assert_eq!(p.trajectory.len(), 2);
        assert_eq!(p.trajectory.stamps(), Some(&[1.0, 2.0][..]));
        assert_eq!(p.trajectory.positions()[1], Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(p.warnings.len(), 1, "the quaternion of norm 2 is reported");
    }

    #[test]
    fn wrong_field_count_names_file_line_and_counts() {
        let e = parse("1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n", Format::Tum).expect_err("7 fields");
        assert_eq!(
            e.to_string(),
            "est.txt:2: expected 8 fields (timestamp tx ty tz qx qy qz qw), found 7"
        );
    }

    #[test]
    fn each_bad_value_is_reported_on_its_line() {
        let cases = [
            (
                "1 0 0 x 0 0 0 1\n",
                "est.txt:1: field 4 (tz) is not a number: 'x'",
            ),
            (
                "1 0 0 nan 0 0 0 1\n",
                "est.txt:1: field 4 (tz) is not finite: 'nan'",
            ),
            (
                "1 0 0 1e400 0 0 0 1\n",
                "est.txt:1: field 4 (tz) is not finite: '1e400'",
            ),
            (
                "1 0 0 0x10 0 0 0 1\n",
                "est.txt:1: field 4 (tz) is not a number: '0x10'",
            ),
            ("1 0 0 0 0 0 0 0\n", "est.txt:1: quaternion has zero norm"),
            (
                "2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n",
                "est.txt:2: timestamp 1 is smaller than the one before it (2)",
            ),
            (
                "",
                "est.txt: the file is empty or holds only comments and blank lines",
            ),
            (
                "# only\n\n",
                "est.txt: the file is empty or holds only comments and blank lines",
            ),
        ];
        for (text, expected) in cases {
            assert_eq!(
                parse(text, Format::Auto).expect_err(text).to_string(),
                expected
            );
        }
    }

    #[test]
    fn too_many_poses_and_long_lines_are_refused() {
        let many = "1 0 0 0 0 0 0 1\n".repeat(101);
        assert_eq!(
            parse(&many, Format::Tum)
                .expect_err("101 poses")
                .to_string(),
            "est.txt:101: more than 100 poses (the limit for this track)"
        );
        let long = format!("1 0 0 0 0 0 0 1\n# {}\n", "x".repeat(5000));
        assert_eq!(
            parse(&long, Format::Tum).expect_err("long").to_string(),
            "est.txt:2: line is longer than 4096 bytes"
        );
        let endless = "1".repeat(200_000);
        assert_eq!(
            parse(&endless, Format::Tum)
                .expect_err("no newline")
                .to_string(),
            "est.txt:1: line is longer than 4096 bytes"
        );
    }

    #[test]
    fn utf16_is_named() {
        let e = parse_reader("gt.txt", &b"\xff\xfe1\x00"[..], Format::Auto, 10).expect_err("utf16");
        assert_eq!(e.kind, ParseErrorKind::Utf16);
    }

    #[test]
    fn euroc_reads_nanoseconds_w_first_and_ignores_extra_columns() {
        let text = "#timestamp [ns],p_x,p_y,p_z,q_w,q_x,q_y,q_z,v_x\n1403715523912143104, 1.5,2,3, 1,0,0,0, 9\n";
        let p = parse_reader("data.csv", text.as_bytes(), Format::Auto, 10).expect("euroc");
        assert_eq!(p.format, Format::Euroc);
        assert_eq!(
            p.trajectory.stamps(),
            Some(&[1403715523912143104.0 / 1e9][..])
        );
        assert_eq!(p.trajectory.unit_quaternion(0).angle(), 0.0);
    }

    #[test]
    fn kitti_rows_are_matrices_without_stamps() {
        let text = "1 0 0 1 0 1 0 2 0 0 1 3\n";
        let p = parse(text, Format::Auto).expect("kitti");
        assert_eq!(p.format, Format::Kitti);
        assert!(p.trajectory.stamps().is_none());
        assert_eq!(p.trajectory.positions()[0], Vector3::new(1.0, 2.0, 3.0));
        let bad = parse("1 0 0 1 0 1 0 2 0 0 -1 3\n", Format::Kitti).expect_err("reflection");
        assert!(matches!(bad.kind, ParseErrorKind::NotARotation { .. }));
    }

    #[test]
    fn unknown_shape_is_refused_in_auto() {
        let e = parse("1 2 3\n", Format::Auto).expect_err("3 fields");
        assert_eq!(e.kind, ParseErrorKind::UnknownFormat { found: 3 });
    }

    #[test]
    fn the_number_parser_agrees_with_str_parse() {
        let cases = [
            "0",
            "-0",
            "1",
            "-1.5",
            "+2.25",
            "1600000000.000000",
            "0.000720",
            ".5",
            "5.",
            "1e5",
            "1E-5",
            "-3.14159e+2",
            "123456789012345678",
            "9007199254740993",
            "1234567890123456789012",
            "1e22",
            "1e23",
            "1e-22",
            "1e-23",
            "0.1",
            "2.2250738585072014e-308",
            "4.9e-324",
            "000123.4500",
            "0.000000000000000000000000001234",
            "12345678901234567890",
            "1.2345678901234567890",
            "-0.0",
            "00",
            "0e0",
            "18446744073709551616",
            "1600000000.123456789",
            "1.e5",
            "+.5",
            "1e05",
        ];
        for c in cases {
            let expected: f64 = c.parse().expect("valid");
            let got = parse_field(c.as_bytes(), 1, &[]).expect("valid");
            assert_eq!(got.to_bits(), expected.to_bits(), "{c}");
            // The same values inside lines, between blanks and between commas.
            for (line, sep) in [
                (format!("{c} \t{c}"), Fields::Blanks),
                (format!(" {c}\t"), Fields::Blanks),
                (format!("{c}, {c}\t,{c}"), Fields::Commas),
            ] {
                let mut out = [0.0; 3];
                let n = split_into(line.as_bytes(), sep, &mut out, &[]).expect("valid");
                for v in &out[..n] {
                    assert_eq!(v.to_bits(), expected.to_bits(), "{line:?}");
                }
            }
        }
        // Field counts: runs of blanks separate, and a comma line has one field more than
        // commas (the ones not parsed are counted as they are).
        let count = |line: &str, sep, parsed: usize| {
            let mut out = vec![0.0; parsed];
            split_into(line.as_bytes(), sep, &mut out, &[])
        };
        assert_eq!(count("1  2\t 3 ", Fields::Blanks, 8), Ok(3));
        assert_eq!(count("1 2 3 x y", Fields::Blanks, 3), Ok(5));
        assert_eq!(count("1,2, 3 ,x,", Fields::Commas, 3), Ok(5));
        assert!(count("1,,3", Fields::Commas, 3).is_err());
        assert!(count("1,2,", Fields::Commas, 3).is_err());
        assert!(count("1, 2 3", Fields::Commas, 3).is_err());
        assert!(count("1 2x", Fields::Blanks, 3).is_err());
        assert!(count("1 inf", Fields::Blanks, 3).is_err());
        // A refused field is named whole, up to its separator.
        let refused = |line: &str, sep| {
            let mut out = [0.0; 3];
            split_into(line.as_bytes(), sep, &mut out, &["a", "b", "c"]).err()
        };
        let not_a_number = |field, name, text: &str| {
            Some(ParseErrorKind::NotANumber {
                field,
                name,
                text: text.to_owned(),
            })
        };
        assert_eq!(
            refused("1,5 2", Fields::Blanks),
            not_a_number(1, "a", "1,5")
        );
        assert_eq!(
            refused("1 2 3;4", Fields::Blanks),
            not_a_number(3, "c", "3;4")
        );
        assert_eq!(
            refused("1, 2 x ,3", Fields::Commas),
            not_a_number(2, "b", "2 x")
        );
        assert_eq!(refused("1,,3", Fields::Commas), not_a_number(2, "b", ""));
        for bad in [
            "", "-", ".", "e5", "1e", "1.2.3", "1e+", "--1", "0x10", "1,5", "1 2", "1_0",
        ] {
            assert!(parse_field(bad.as_bytes(), 1, &[]).is_err(), "{bad}");
        }
    }

    #[test]
    fn times_file_is_one_stamp_a_line() {
        let t = parse_times_reader("times.txt", "0.0\n1.036e-01\n\n0.2\n".as_bytes(), 10)
            .expect("times");
        assert_eq!(t, vec![0.0, 0.1036, 0.2]);
        let e = parse_times_reader("times.txt", "0.0 1\n".as_bytes(), 10).expect_err("2 fields");
        assert_eq!(
            e.to_string(),
            "times.txt:1: expected 1 field (timestamp), found 2"
        );
    }
}
