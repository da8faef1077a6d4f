//! Upload validation, shared by the submission route, the ground-truth route and the offline
//! `slamboard validate`: every file is parsed with the evaluator's own parser before anything
//! is stored, so format errors come back at once with file and line.
//!
//! Zip uploads: entry count, declared and actual unpacked sizes and the compression ratio
//! are checked before and while unpacking; directories and macOS metadata are skipped,
//! symlinks refused, and entry paths ignored (only the file stem names the sequence).

pub mod multipart;

use std::io::Read;
use std::path::Path;

use slamboard_evaluator::formats::{self, Format, Parsed};
use slamboard_evaluator::input::{Role, compat_read};
use slamboard_evaluator::{ParseError, RobustnessMode, Trajectory};

use crate::error::ApiError;
use crate::store::{Store, TempUpload};

/// Largest number of entries in a zip.
pub const MAX_ZIP_ENTRIES: usize = 500;
/// Largest accepted ratio of unpacked to packed size of one zip entry.
pub const MAX_COMPRESSION_RATIO: u64 = 200;

/// A file as uploaded: the user's file name (for messages and matching only) and its bytes
/// in a temporary file.
#[derive(Debug)]
pub struct IncomingFile {
    pub name: String,
    pub upload: TempUpload,
}

/// What a submission is checked against: a sequence's slug, and what is known of its GT.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpectedSequence {
    pub id: i64,
    pub slug: String,
    /// GT pose count, which a KITTI estimate (no stamps) must equal; `None` offline.
    pub gt_poses: Option<usize>,
}

/// A validated file, ready to store.
#[derive(Debug)]
pub struct AcceptedFile {
    pub sequence_id: i64,
    pub slug: String,
    pub file_name: String,
    pub format: Format,
    pub poses: usize,
    pub upload: TempUpload,
}

/// The sequence slug a file name stands for: the base name up to its first dot.
pub fn stem(name: &str) -> &str {
    let base = name.rsplit(['/', '\\']).next().unwrap_or(name);
    base.split_once('.').map_or(base, |(s, _)| s)
}

fn is_zip(file: &IncomingFile) -> bool {
    if file.name.to_ascii_lowercase().ends_with(".zip") {
        return true;
    }
    let mut magic = [0u8; 4];
    std::fs::File::open(file.upload.path())
        .and_then(|mut f| f.read_exact(&mut magic))
        .is_ok()
        && magic == *b"PK\x03\x04"
}

/// Replaces a single zip upload by its entries; other uploads are returned as they are.
///
/// # Errors
/// 422 for a bad zip (or a zip mixed with other files), a symlink entry, too many entries or
/// a suspicious compression ratio; 413 when the unpacked size exceeds `unzip_limit`.
pub fn expand(
    store: &Store,
    files: Vec<IncomingFile>,
    unzip_limit: u64,
) -> Result<Vec<IncomingFile>, ApiError> {
    let zips = files.iter().filter(|f| is_zip(f)).count();
    if zips == 0 {
        return Ok(files);
    }
    if files.len() > 1 {
        return Err(ApiError::Unprocessable(
            "send one .zip, or one or more trajectory files, not both".into(),
        ));
    }
    let Some(zip_file) = files.into_iter().next() else {
        return Ok(Vec::new());
    };
    let bad = |e: &dyn std::fmt::Display| {
        ApiError::Unprocessable(format!("{}: not a valid zip file ({e})", zip_file.name))
    };
    let reader = std::fs::File::open(zip_file.upload.path()).map_err(ApiError::internal)?;
    let mut archive = zip::ZipArchive::new(reader).map_err(|e| bad(&e))?;
    if archive.len() > MAX_ZIP_ENTRIES {
        return Err(ApiError::Unprocessable(format!(
            "{}: {} entries, at most {MAX_ZIP_ENTRIES} are accepted",
            zip_file.name,
            archive.len()
        )));
    }
    // Declared sizes first, before unpacking anything.
    let mut declared = 0u64;
    for i in 0..archive.len() {
        let entry = archive.by_index_raw(i).map_err(|e| bad(&e))?;
        declared = declared.saturating_add(entry.size());
        if entry.is_file()
            && entry.compressed_size() > 0
            && entry.size() / entry.compressed_size().max(1) > MAX_COMPRESSION_RATIO
        {
            return Err(ApiError::Unprocessable(format!(
                "{}: entry '{}' unpacks to more than {MAX_COMPRESSION_RATIO} times its packed size",
                zip_file.name,
                entry.name()
            )));
        }
    }
    if declared > unzip_limit {
        return Err(ApiError::PayloadTooLarge(format!(
            "{}: unpacks to more than {unzip_limit} bytes",
            zip_file.name
        )));
    }
    let mut out = Vec::new();
    let mut unpacked = 0u64;
    // What the zip held besides trajectory files, for the message when it holds none.
    let mut held: Vec<String> = Vec::new();
    for i in 0..archive.len() {
        let entry = archive.by_index(i).map_err(|e| bad(&e))?;
        let name = entry.name().to_owned();
        if entry.is_dir() || name.starts_with("__MACOSX/") || stem(&name).is_empty() {
            if held.len() < 10 {
                held.push(name);
            }
            continue;
        }
        if entry.is_symlink() {
            return Err(ApiError::Unprocessable(format!(
                "{}: entry '{name}' is a symbolic link; links are not accepted",
                zip_file.name
            )));
        }
        // The bytes actually inflated are counted against what the headers declared (which
        // the checks above trusted): an entry may not write one byte more than it declared,
        // so a lying header costs at most its declared size, not the whole unzip limit.
        let declared_size = entry.size();
        let remaining = unzip_limit - unpacked;
        let limit = remaining.min(declared_size);
        let upload = store.write_temp(entry, limit).map_err(|e| {
            if e.kind() != std::io::ErrorKind::InvalidData {
                bad(&e)
            } else if limit == declared_size {
                ApiError::Unprocessable(format!(
                    "{}: entry '{name}' unpacks to more than the {declared_size} bytes its header declares",
                    zip_file.name
                ))
            } else {
                ApiError::PayloadTooLarge(format!(
                    "{}: unpacks to more than {unzip_limit} bytes",
                    zip_file.name
                ))
            }
        })?;
        unpacked += upload.size;
        let base = name.rsplit('/').next().unwrap_or(&name).to_owned();
        out.push(IncomingFile { name: base, upload });
    }
    if out.is_empty() {
        let what = if held.is_empty() {
            "it is empty".to_owned()
        } else {
            let more = if archive.len() > held.len() {
                ", …"
            } else {
                ""
            };
            format!("it holds only {}{more}", held.join(", "))
        };
        return Err(ApiError::Unprocessable(format!(
            "{}: holds no trajectory file ({what}); put files named <sequence>.txt (or .csv) in the zip",
            zip_file.name
        )));
    }
    Ok(out)
}

/// Parses a file with the evaluator; the message names the user's file name.
///
/// # Errors
/// The parser's error (file, line, problem).
pub fn parse_named(
    path: &Path,
    name: &str,
    format: Format,
    max_poses: usize,
) -> Result<Parsed, ParseError> {
    let file = std::fs::File::open(path).map_err(|e| ParseError {
        file: name.to_owned(),
        line: None,
        kind: slamboard_evaluator::ParseErrorKind::Io(e.to_string()),
    })?;
    formats::parse_file(name, file, format, max_poses)
}

/// Bytes a trajectory file may have per pose it may hold (`max_poses`), comment and blank lines
/// included, plus [`FILE_SLACK`]: a pose line is about 60 to 200 bytes (EuRoC rows carry extra
/// columns), so this bounds how long a file of comments alone keeps the parser busy.
pub const BYTES_PER_POSE: u64 = 512;
/// Bytes a trajectory file may have besides [`BYTES_PER_POSE`] per pose (headers, comments).
pub const FILE_SLACK: u64 = 1 << 20;

/// The most bytes of comment and blank lines (the lines SPEC 3.1 skips) a trajectory file may
/// carry besides its poses: a header of a few lines is a few hundred bytes, while a real
/// trajectory padded with megabytes of comments would be stored and served to workers for
/// nothing.
pub const MAX_SKIPPED_BYTES: u64 = 1 << 20;
/// The shortest a pose line can be (`0 0 0 0 0 0 0 1` and its newline): a file of `n` poses
/// that is at most this times `n` plus [`MAX_SKIPPED_BYTES`] long needs no count.
const MIN_POSE_LINE: u64 = 16;

/// Refuses a file (`poses` parsed from it) whose comment and blank lines take more than
/// [`MAX_SKIPPED_BYTES`], naming the line at which they pass it. Files too short to hold that
/// much besides their poses are not read again.
///
/// # Errors
/// `NAME:LINE: ...`, or the read error.
pub fn check_padding(path: &Path, name: &str, poses: usize) -> Result<(), String> {
    use std::io::BufRead;
    let size = std::fs::metadata(path)
        .map_err(|e| format!("{name}: {e}"))?
        .len();
    let least_poses = u64::try_from(poses)
        .unwrap_or(u64::MAX)
        .saturating_mul(MIN_POSE_LINE);
    if size.saturating_sub(least_poses) <= MAX_SKIPPED_BYTES {
        return Ok(());
    }
    let file = std::fs::File::open(path).map_err(|e| format!("{name}: {e}"))?;
    let mut reader = std::io::BufReader::with_capacity(1 << 16, file);
    let (mut line, mut skipped, mut buf) = (0u64, 0u64, Vec::with_capacity(256));
    loop {
        buf.clear();
        let n = reader
            .read_until(b'\n', &mut buf)
            .map_err(|e| format!("{name}: {e}"))?;
        if n == 0 {
            return Ok(());
        }
        line += 1;
        let text = if line == 1 {
            buf.strip_prefix(b"\xef\xbb\xbf").unwrap_or(&buf)
        } else {
            &buf[..]
        };
        let first = text.iter().find(|b| !b.is_ascii_whitespace());
        if first.is_none_or(|&b| b == b'#') {
            skipped += n as u64;
            if skipped > MAX_SKIPPED_BYTES {
                return Err(format!(
                    "{name}:{line}: more than {} KiB of comment and blank lines; a trajectory file may carry at most that besides its poses",
                    MAX_SKIPPED_BYTES / 1024
                ));
            }
        }
    }
}

/// The largest trajectory file for `max_poses`.
pub fn max_file_bytes(max_poses: usize) -> u64 {
    u64::try_from(max_poses)
        .unwrap_or(u64::MAX)
        .saturating_mul(BYTES_PER_POSE)
        .saturating_add(FILE_SLACK)
}

/// What a track asks of each file: its pose limit and, through its robustness mode, which
/// readers must agree on the file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FileRules {
    pub max_poses: usize,
    pub robustness_mode: RobustnessMode,
}

impl From<&slamboard_evaluator::Params> for FileRules {
    fn from(p: &slamboard_evaluator::Params) -> Self {
        Self {
            max_poses: p.max_poses,
            robustness_mode: p.robustness_mode,
        }
    }
}

/// Checks one estimate file against its sequence: it is not larger than
/// [`max_file_bytes`], it parses, a KITTI estimate has exactly the GT's pose count, and the
/// track's robustness mode can read it ([`compat_read`]).
///
/// # Errors
/// A message naming the file and, for format errors, the line.
pub fn check_estimate(
    path: &Path,
    name: &str,
    expected: &ExpectedSequence,
    rules: FileRules,
) -> Result<(Format, Trajectory), String> {
    let max_poses = rules.max_poses;
    let size = std::fs::metadata(path)
        .map_err(|e| format!("{name}: {e}"))?
        .len();
    let limit = max_file_bytes(max_poses);
    if size > limit {
        return Err(format!(
            "{name}: {size} bytes; a file for this track may have at most {limit} bytes ({BYTES_PER_POSE} per pose of its limit of {max_poses}, comments included, and 1 MiB)"
        ));
    }
    let parsed = parse_named(path, name, Format::Auto, max_poses).map_err(|e| e.to_string())?;
    check_padding(path, name, parsed.trajectory.len())?;
    if parsed.trajectory.stamps().is_none()
        && let Some(n) = expected.gt_poses
        && parsed.trajectory.len() != n
    {
        return Err(format!(
            "{name}: a KITTI file has no timestamps, so it must have exactly as many poses as the ground truth of '{}' ({n}); it has {}",
            expected.slug,
            parsed.trajectory.len()
        ));
    }
    compat_read(
        rules.robustness_mode,
        path,
        name,
        parsed.format,
        Role::Estimate,
        max_poses,
    )
    .map_err(|e| e.to_string())?;
    Ok((parsed.format, parsed.trajectory))
}

/// Validates a submission's files (after [`expand`]): each names a sequence, no sequence
/// twice, each parses. All problems are reported together, one a line.
///
/// # Errors
/// 422 with every problem found.
pub fn validate_submission(
    sequences: &[ExpectedSequence],
    files: Vec<IncomingFile>,
    rules: FileRules,
) -> Result<Vec<AcceptedFile>, ApiError> {
    if files.is_empty() {
        return Err(ApiError::Unprocessable(
            "no trajectory files: send one .zip or files named <sequence>.<ext>".into(),
        ));
    }
    let mut problems = Vec::new();
    let mut accepted: Vec<AcceptedFile> = Vec::new();
    let expected_list = sequences
        .iter()
        .map(|s| s.slug.as_str())
        .collect::<Vec<_>>()
        .join(", ");
    for file in files {
        let slug = stem(&file.name).to_owned();
        let Some(seq) = sequences.iter().find(|s| s.slug == slug) else {
            problems.push(format!(
                "{}: '{slug}' is not a sequence of this track (expected one of: {expected_list})",
                file.name
            ));
            continue;
        };
        if let Some(first) = accepted.iter().find(|a| a.slug == slug) {
            problems.push(format!(
                "{}: sequence '{slug}' was already given by {}",
                file.name, first.file_name
            ));
            continue;
        }
        match check_estimate(file.upload.path(), &file.name, seq, rules) {
            Ok((format, traj)) => accepted.push(AcceptedFile {
                sequence_id: seq.id,
                slug,
                file_name: file.name,
                format,
                poses: traj.len(),
                upload: file.upload,
            }),
            Err(message) => problems.push(message),
        }
    }
    if problems.is_empty() {
        Ok(accepted)
    } else {
        Err(ApiError::Unprocessable(problems.join("\n")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stem_ignores_folders_and_extensions() {
        assert_eq!(stem("seq01.txt"), "seq01");
        assert_eq!(stem("run/results/seq01.tum.txt"), "seq01");
        assert_eq!(stem("..\\..\\evil\\seq02.csv"), "seq02");
        assert_eq!(stem("noext"), "noext");
    }

    #[test]
    fn comment_lines_are_bounded_besides_the_poses_and_a_header_is_not_padding() {
        let dir = tempfile::tempdir().expect("dir");
        let pose = b"1.0 0 0 0 0 0 0 1\n";
        let write = |name: &str, header: &[u8], poses: usize, trailer: &[u8]| {
            let mut bytes = header.to_vec();
            for _ in 0..poses {
                bytes.extend_from_slice(pose);
            }
            bytes.extend_from_slice(trailer);
            let path = dir.path().join(name);
            std::fs::write(&path, bytes).expect("write");
            path
        };
        let headed = write(
            "h.txt",
            b"\xef\xbb\xbf# t x y z qx qy qz qw\n\n",
            200_000,
            b"",
        );
        assert_eq!(check_padding(&headed, "h.txt", 200_000), Ok(()));
        // Exactly the bound is allowed, one byte past it is not, at the line that passes it.
        let blank_lines = usize::try_from(MAX_SKIPPED_BYTES).expect("fits");
        let at_bound = write("b.txt", &b"\n".repeat(blank_lines), 10, b"");
        assert_eq!(check_padding(&at_bound, "b.txt", 10), Ok(()));
        let past = write("p.txt", &b"\n".repeat(blank_lines), 10, b"  # one more\n");
        assert_eq!(
            check_padding(&past, "p.txt", 10),
            Err(format!(
                "p.txt:{}: more than 1024 KiB of comment and blank lines; a trajectory file may carry at most that besides its poses",
                blank_lines + 11
            ))
        );
    }
}
