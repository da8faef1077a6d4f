//! A pair of trajectory files read for scoring as the server reads them: SPEC 3.1's parser, a
//! KITTI times file, and the robustness mode's own reading of each file (COMPAT.md). One
//! reading serves `slamboard eval`, the server's upload checks and scoring, and the Python
//! package, so that all of them give a file the same numbers and the same errors.

use std::path::Path;

use crate::compat::{Mode, reader};
use crate::error::{EvalError, ParseError, ParseErrorKind};
use crate::formats::{self, Format, Parsed};
use crate::params::Params;
use crate::report::{CompatInputs, Report, evaluate_with};
use crate::trajectory::Trajectory;

/// Whose file a robustness mode checks: an estimate, or a ground truth (which `rm-dec2024`
/// and `rm-superloc` take in EuRoC form, converted to TUM as COMPAT.md says).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Estimate,
    GroundTruth,
}

fn is_csv_name(name: &str) -> bool {
    name.to_ascii_lowercase().ends_with(".csv")
}

/// A refusal of the file as a whole (no line), with `reason` as its message.
fn refused(name: &str, reason: String) -> ParseError {
    ParseError {
        file: name.to_owned(),
        line: None,
        kind: ParseErrorKind::Refused(reason),
    }
}

fn open(path: &Path, name: &str) -> Result<std::fs::File, ParseError> {
    std::fs::File::open(path).map_err(|e| ParseError {
        file: name.to_owned(),
        line: None,
        kind: ParseErrorKind::Io(e.to_string()),
    })
}

/// What a compatibility mode (COMPAT.md) asks of a file that SPEC 3.1 read as `format`: the
/// official reader of the mode must read it, and read the same values, or the file is
/// refused here, at upload, rather than scored differently later. Returns the trajectory the
/// mode reads instead of SPEC 3.1's where it has a reader of its own (`rm-head`'s `.csv`).
///
/// # Errors
/// A [`ParseError`] naming the file (and the line where there is one).
pub fn compat_read(
    mode: Mode,
    path: &Path,
    name: &str,
    format: Format,
    role: Role,
    max_poses: usize,
) -> Result<Option<Trajectory>, ParseError> {
    match format {
        _ if !mode.is_compat() => Ok(None),
        Format::Kitti | Format::Auto => Err(refused(
            name,
            format!(
                "robustness mode {mode} cannot score KITTI files (the official scripts read only TUM files{}); send a TUM file with timestamps",
                if mode.reads_csv() { " and .csv" } else { "" }
            ),
        )),
        Format::Euroc if mode.reads_csv() => {
            if role == Role::Estimate && !is_csv_name(name) {
                return Err(refused(
                    name,
                    format!(
                        "comma-separated, but robustness mode {mode}'s official reader reads a file not named .csv as TUM; name it .csv or send TUM"
                    ),
                ));
            }
            reader::read_csv(mode, name, open(path, name)?, max_poses).map(Some)
        }
        Format::Euroc if role == Role::GroundTruth => Ok(None),
        Format::Euroc => Err(refused(
            name,
            format!(
                "robustness mode {mode} reads TUM files only (its official script has no CSV reader); send the estimate as TUM (timestamp tx ty tz qx qy qz qw)"
            ),
        )),
        Format::Tum => {
            if mode.reads_csv() && is_csv_name(name) {
                return Err(refused(
                    name,
                    format!(
                        "TUM text named .csv, which robustness mode {mode}'s official reader reads as CSV; name it .txt"
                    ),
                ));
            }
            reader::check_tum(mode, name, open(path, name)?).map(|()| None)
        }
    }
}

/// What a compatibility mode reads of an already validated file at scoring time: `rm-head`'s
/// own reading of a `.csv` ([`compat_read`] without repeating the upload checks), else `None`.
///
/// # Errors
/// A [`ParseError`] naming the file.
pub fn compat_input(
    mode: Mode,
    path: &Path,
    name: &str,
    format: Format,
    max_poses: usize,
) -> Result<Option<Trajectory>, ParseError> {
    if mode.reads_csv() && format == Format::Euroc {
        compat_read(mode, path, name, format, Role::GroundTruth, max_poses)
    } else {
        Ok(None)
    }
}

/// A trajectory file to read: its path, its format (`auto` detects), a KITTI times file.
#[derive(Debug, Clone, Copy)]
pub struct Source<'a> {
    pub path: &'a Path,
    pub format: Format,
    pub times: Option<&'a Path>,
    pub role: Role,
}

/// A trajectory ready to be scored: as SPEC 3.1 read it, and as the robustness mode reads it
/// where that differs ([`compat_read`]).
#[derive(Debug, Clone)]
pub struct Input {
    pub parsed: Parsed,
    pub compat: Option<Trajectory>,
}

impl From<Parsed> for Input {
    fn from(parsed: Parsed) -> Self {
        Self {
            parsed,
            compat: None,
        }
    }
}

/// Reads files at once ([`formats::parse_files`], on every core), each then with its times
/// file and the checks of the robustness mode of `params` ([`compat_read`], two at a time).
/// One result per source, in order; messages name the file and the line.
pub fn read(sources: &[Source<'_>], params: &Params) -> Vec<Result<Input, ParseError>> {
    let max_poses = params.max_poses;
    let names: Vec<String> = sources
        .iter()
        .map(|s| formats::display_name(s.path))
        .collect();
    let files: Vec<Result<std::fs::File, ParseError>> = sources
        .iter()
        .zip(&names)
        .map(|(s, name)| open(s.path, name))
        .collect();
    let opened: Vec<(&str, &std::fs::File, Format)> = sources
        .iter()
        .zip(&names)
        .zip(&files)
        .filter_map(|((s, name), f)| f.as_ref().ok().map(|f| (name.as_str(), f, s.format)))
        .collect();
    let mut parsed = formats::parse_files(&opened, max_poses).into_iter();
    let parsed: Vec<Result<Parsed, ParseError>> = files
        .into_iter()
        .map(|f| match f {
            Ok(_) => parsed
                .next()
                .unwrap_or_else(|| unreachable!("one result per file")),
            Err(e) => Err(e),
        })
        .collect();
    let finish = |source: &Source<'_>, name: &str, parsed: Result<Parsed, ParseError>| {
        let mut parsed = parsed?;
        if let Some(times) = source.times {
            let stamps = formats::parse_times_path(times, max_poses)?;
            formats::attach_times(&mut parsed, stamps, &formats::display_name(times))?;
        }
        let compat = compat_read(
            params.robustness_mode,
            source.path,
            name,
            parsed.format,
            source.role,
            max_poses,
        )?;
        Ok(Input { parsed, compat })
    };
    std::thread::scope(|s| {
        let work: Vec<_> = sources.iter().zip(&names).zip(parsed).collect();
        let handles: Vec<_> = work
            .into_iter()
            .map(|((source, name), parsed)| s.spawn(move || finish(source, name, parsed)))
            .collect();
        handles
            .into_iter()
            .zip(&names)
            .map(|(h, name)| {
                h.join()
                    .unwrap_or_else(|_| Err(refused(name, "the reader thread failed".to_owned())))
            })
            .collect()
    })
}

/// Scores a read pair: the estimate shares the ground truth's stamp column where they are the
/// same ([`Trajectory::share_stamps`]), and the report's warnings start with the files' own
/// (ground truth first), as `slamboard eval` prints them.
///
/// # Errors
/// As [`evaluate_with`].
pub fn score(gt: Input, mut est: Input, params: &Params) -> Result<Report, EvalError> {
    est.parsed.trajectory.share_stamps(&gt.parsed.trajectory);
    let inputs = CompatInputs {
        gt: gt.compat.as_ref(),
        est: est.compat.as_ref(),
    };
    let mut report = evaluate_with(
        &gt.parsed.trajectory,
        &est.parsed.trajectory,
        params,
        inputs,
    )?;
    let mut warnings = gt.parsed.warnings;
    warnings.extend(est.parsed.warnings);
    warnings.append(&mut report.warnings);
    report.warnings = warnings;
    Ok(report)
}
