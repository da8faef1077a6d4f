//! The official scripts' readers (COMPAT.md step 1), for the checks at upload and for the
//! `.csv` files that `rm-head` reads with its own heuristics.
//!
//! - **TUM** (every mode): `#` at the start of a line makes it a comment; fields are
//!   separated by single spaces, 8 of them. A file that SPEC 3.1 reads but this reader would
//!   read differently (tabs, runs of spaces, spaces at either end of a line, a UTF-8 byte-order
//!   mark, a comment after blanks) is refused, so both readers always agree on the values and
//!   a compatibility mode scores the trajectory SPEC 3.1 parsed. Empty lines are skipped and a
//!   CRLF line end is a line end, as Python's text mode reads them.
//! - **CSV** (`rm-head` only): the first line is the header, always (a file without one
//!   would lose its first pose, so it is refused); blank lines are skipped; the time column is
//!   the first of `timestamp, time, t, Timestamp, Time` in the header (else column 0), the
//!   position the first of `x/tx/X/pos_x` whose y and z partners exist (else columns 1-3), the
//!   orientation the first of `qx/QX/q_x/ori_x` with its y, z, w partners (else columns 4-7).
//!   Header names are compared as written, as pandas keeps them (`#timestamp` and ` x` match
//!   nothing). The four orientation columns are `x y z w` when `|q[3]| > |q[0]|` on the first
//!   data row, else `w x y z` (EuRoC's w-first ground truth is misread so on some files, and
//!   the official numbers include that). Rows keep file order; stamps must not decrease (as
//!   SPEC 3.1 asks of every file).
//!
//! Stamps are returned as written; [`super::score`] divides them by 1e9 when the first is
//! above 1e10, as the official readers do.

use std::io::Read;

use nalgebra::Vector3;

use super::Mode;
use crate::error::{ParseError, ParseErrorKind};
use crate::formats::{for_each_raw_line, parse_field};
use crate::trajectory::{PackedQuaternions, Rotations, Trajectory};

const TIME: [&str; 5] = ["timestamp", "time", "t", "Timestamp", "Time"];
const POSITION: [[&str; 3]; 4] = [
    ["x", "y", "z"],
    ["tx", "ty", "tz"],
    ["X", "Y", "Z"],
    ["pos_x", "pos_y", "pos_z"],
];
const ORIENTATION: [[&str; 4]; 4] = [
    ["qx", "qy", "qz", "qw"],
    ["QX", "QY", "QZ", "QW"],
    ["q_x", "q_y", "q_z", "q_w"],
    ["ori_x", "ori_y", "ori_z", "ori_w"],
];
const TUM_NAMES: [&str; 8] = ["timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"];

fn misread(mode: Mode, file: &str, line: Option<usize>, reason: impl Into<String>) -> ParseError {
    ParseError {
        file: file.to_owned(),
        line,
        kind: ParseErrorKind::Compat {
            mode: mode.name(),
            reason: reason.into(),
        },
    }
}

/// Checks that the official single-space TUM reader reads `reader` as SPEC 3.1 does (module
/// doc); the file is also parsed by SPEC 3.1, which checks the numbers.
///
/// # Errors
/// A [`ParseErrorKind::Compat`] naming the file and line.
pub fn check_tum<R: Read>(mode: Mode, name: &str, reader: R) -> Result<(), ParseError> {
    for_each_raw_line(name, reader, |line_no, line| {
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        let bad = |reason: &str| Err(misread(mode, name, Some(line_no), reason));
        if line_no == 1 && line.starts_with(&[0xEF, 0xBB, 0xBF]) {
            return bad(
                "the file starts with a UTF-8 byte-order mark, which the official reader takes as part of the first line; save the file without it",
            );
        }
        if line.is_empty() || line[0] == b'#' {
            return Ok(());
        }
        // One pass over the bytes: no tab, no empty field, 8 fields.
        let (mut spaces, mut previous) = (0usize, b' ');
        for &b in line {
            if b == b'\t' {
                return bad(
                    "fields are separated by a tab; the official reader splits on single spaces only",
                );
            }
            if b == b' ' {
                if previous == b' ' {
                    return bad(
                        "the line has a run of spaces or a space at its start or end; the official reader splits on single spaces only",
                    );
                }
                spaces += 1;
            }
            previous = b;
        }
        if previous == b' ' {
            return bad(
                "the line has a run of spaces or a space at its start or end; the official reader splits on single spaces only",
            );
        }
        if spaces != 7 {
            return bad(&format!(
                "expected 8 fields separated by single spaces, found {}",
                spaces + 1
            ));
        }
        Ok(())
    })
}

/// Column indices chosen from a CSV header.
struct Columns {
    time: usize,
    position: [usize; 3],
    orientation: [usize; 4],
}

impl Columns {
    fn from_header(header: &[&str]) -> Self {
        let find = |name: &str| header.iter().position(|h| *h == name);
        let time = TIME.iter().find_map(|n| find(n)).unwrap_or(0);
        let position = POSITION
            .iter()
            .find_map(|names| {
                let [x, y, z] = names.map(find);
                Some([x?, y?, z?])
            })
            .unwrap_or([1, 2, 3]);
        let orientation = ORIENTATION
            .iter()
            .find_map(|names| {
                let [x, y, z, w] = names.map(find);
                Some([x?, y?, z?, w?])
            })
            .unwrap_or([4, 5, 6, 7]);
        Self {
            time,
            position,
            orientation,
        }
    }

    fn needed(&self) -> usize {
        1 + self
            .position
            .iter()
            .chain(&self.orientation)
            .chain([&self.time])
            .max()
            .copied()
            .unwrap_or(0)
    }
}

/// Reads a `.csv` trajectory as `rm-head`'s official reader does (module doc).
///
/// # Errors
/// A [`ParseError`] naming the file and line: no header, a missing column, a field that is
/// not a finite number, a zero quaternion, a decreasing stamp, more than `max_poses` rows.
pub fn read_csv<R: Read>(
    mode: Mode,
    name: &str,
    reader: R,
    max_poses: usize,
) -> Result<Trajectory, ParseError> {
    let mut columns: Option<Columns> = None;
    // The quaternion order, fixed by the first data row: true for `x y z w`.
    let mut xyzw: Option<bool> = None;
    let (mut stamps, mut positions) = (Vec::new(), Vec::new());
    let mut quats = PackedQuaternions::default();
    let names: Vec<&'static str> = Vec::new();
    for_each_raw_line(name, reader, |line_no, raw| {
        let line = raw.strip_suffix(b"\r").unwrap_or(raw);
        let err = |kind| ParseError {
            file: name.to_owned(),
            line: Some(line_no),
            kind,
        };
        let Some(cols) = &columns else {
            let line = line.strip_prefix(&[0xEF, 0xBB, 0xBF]).unwrap_or(line);
            let text = std::str::from_utf8(line).map_err(|_| {
                misread(
                    mode,
                    name,
                    Some(line_no),
                    "the header row is not UTF-8 text",
                )
            })?;
            let header: Vec<&str> = text.split(',').collect();
            let numeric = header
                .iter()
                // Any number, "inf" and "nan" included (Rust's float grammar, which
                // fast-float2 reads alike), as the header check always read them.
                .all(|h| h.trim().parse::<f64>().is_ok());
            if numeric {
                return Err(misread(
                    mode,
                    name,
                    Some(line_no),
                    "the first row is data, but the official reader takes the first row of a .csv as its header (and would lose this pose); add a header row",
                ));
            }
            columns = Some(Columns::from_header(&header));
            return Ok(());
        };
        if line.iter().all(|b| b.is_ascii_whitespace()) {
            return Ok(());
        }
        if stamps.len() >= max_poses {
            return Err(err(ParseErrorKind::TooManyPoses { limit: max_poses }));
        }
        let fields: Vec<&[u8]> = line.split(|&b| b == b',').collect();
        if fields.len() < cols.needed() {
            return Err(misread(
                mode,
                name,
                Some(line_no),
                format!(
                    "the row has {} comma-separated fields; the columns chosen from the header need {}",
                    fields.len(),
                    cols.needed()
                ),
            ));
        }
        let value = |i: usize| {
            let text = fields[i].trim_ascii();
            parse_field(text, i + 1, &names).map_err(err)
        };
        let t = value(cols.time)?;
        let p = cols.position.map(value);
        let q = cols.orientation.map(value);
        let [px, py, pz] = p;
        let p = [px?, py?, pz?];
        let [a, b, c, d] = q;
        let q = [a?, b?, c?, d?];
        let order = *xyzw.get_or_insert(q[3].abs() > q[0].abs());
        // As [w, x, y, z].
        let wxyz = if order { [q[3], q[0], q[1], q[2]] } else { q };
        if wxyz.iter().map(|v| v * v).sum::<f64>() < f64::EPSILON * 4.0 {
            return Err(err(ParseErrorKind::ZeroQuaternion));
        }
        if let Some(&prev) = stamps.last()
            && t < prev
        {
            return Err(err(ParseErrorKind::TimestampDecreasing {
                stamp: t,
                previous: prev,
            }));
        }
        stamps.push(t);
        positions.push(Vector3::from(p));
        quats.push(wxyz);
        Ok(())
    })?;
    if stamps.is_empty() {
        return Err(ParseError {
            file: name.to_owned(),
            line: None,
            kind: ParseErrorKind::Empty,
        });
    }
    Ok(Trajectory::new(
        Some(stamps),
        positions,
        Rotations::Quaternions(quats),
    ))
}

/// Reads a TUM file with the official single-space reader: [`check_tum`], then the values
/// (the same as SPEC 3.1's for a file that passes the check, kept in file order).
///
/// # Errors
/// As [`check_tum`], and a field that is not a finite number or a zero quaternion.
pub fn read_tum(mode: Mode, name: &str, bytes: &[u8]) -> Result<Trajectory, ParseError> {
    check_tum(mode, name, bytes)?;
    let (mut stamps, mut positions) = (Vec::new(), Vec::new());
    let mut quats = PackedQuaternions::default();
    for_each_raw_line(name, bytes, |line_no, raw| {
        let line = raw.strip_suffix(b"\r").unwrap_or(raw);
        if line.is_empty() || line[0] == b'#' {
            return Ok(());
        }
        let mut f = [0.0; 8];
        for (k, text) in line.split(|&b| b == b' ').enumerate() {
            f[k] = parse_field(text, k + 1, &TUM_NAMES).map_err(|kind| ParseError {
                file: name.to_owned(),
                line: Some(line_no),
                kind,
            })?;
        }
        let q = [f[7], f[4], f[5], f[6]];
        if q.iter().map(|v| v * v).sum::<f64>() < f64::EPSILON * 4.0 {
            return Err(ParseError {
                file: name.to_owned(),
                line: Some(line_no),
                kind: ParseErrorKind::ZeroQuaternion,
            });
        }
        stamps.push(f[0]);
        positions.push(Vector3::new(f[1], f[2], f[3]));
        quats.push(q);
        Ok(())
    })?;
    Ok(Trajectory::new(
        Some(stamps),
        positions,
        Rotations::Quaternions(quats),
    ))
}
