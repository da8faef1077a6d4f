//! Error types of the evaluator: [`ParseError`] for files, [`EvalError`] for a pair that
//! cannot be scored.

use std::fmt;

/// What is wrong with a trajectory file; see [`ParseError`] for the location.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParseErrorKind {
    #[error("cannot read the file: {0}")]
    Io(String),
    #[error("the file is UTF-16 text; save it as UTF-8 (or ASCII)")]
    Utf16,
    #[error("the file is empty or holds only comments and blank lines")]
    Empty,
    #[error("line is longer than {limit} bytes")]
    LineTooLong { limit: usize },
    #[error("expected {expected}, found {found}")]
    FieldCount {
        expected: &'static str,
        found: usize,
    },
    #[error(
        "cannot detect the format: expected 8 fields (tum), 12 (kitti) or 8+ comma-separated (euroc), found {found}"
    )]
    UnknownFormat { found: usize },
    #[error(
        "this line has 8 space-separated fields, as a TUM file has, but the file is named .csv, which is read as EuRoC CSV: rename it to .txt"
    )]
    TumNamedCsv,
    #[error("field {field} ({name}) is not a number: '{text}'")]
    NotANumber {
        field: usize,
        name: &'static str,
        text: String,
    },
    #[error("field {field} ({name}) is not finite: '{text}'")]
    NonFinite {
        field: usize,
        name: &'static str,
        text: String,
    },
    #[error("quaternion has zero norm")]
    ZeroQuaternion,
    #[error("rotation part is not a rotation matrix (det {det:.6}, |R^T R - I| {err:.2e})")]
    NotARotation { det: f64, err: f64 },
    #[error("timestamp {stamp} is smaller than the one before it ({previous})")]
    TimestampDecreasing { stamp: f64, previous: f64 },
    #[error("has {found} timestamps but the trajectory has {expected} poses")]
    TimesCount { expected: usize, found: usize },
    #[error("more than {limit} poses (the limit for this track)")]
    TooManyPoses { limit: usize },
    /// The file as a whole cannot be scored as it is (a robustness mode's refusal of its
    /// format or name); the reason is the message.
    #[error("{0}")]
    Refused(String),
    /// The official reader of a robustness compatibility mode would read the file
    /// differently from SPEC 3.1, or cannot read it.
    #[error("robustness mode {mode}: {reason}")]
    Compat { mode: &'static str, reason: String },
}

/// A file that cannot be read as a trajectory: names the file, the 1-based line where there
/// is one, and the problem, e.g. `h2_est.txt:120: expected 8 fields (...), found 7`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ParseError {
    pub file: String,
    pub line: Option<usize>,
    pub kind: ParseErrorKind,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(line) => write!(f, "{}:{}: {}", self.file, line, self.kind),
            None => write!(f, "{}: {}", self.file, self.kind),
        }
    }
}

/// Why a parsed pair cannot be scored. Messages never contain ground-truth values: they are
/// shown to participants.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    #[error(
        "only {pairs} poses matched the ground truth within max_diff = {max_diff} s (at least 3 are needed); the estimate spans {est_start} .. {est_end} s"
    )]
    TooFewPairs {
        pairs: usize,
        max_diff: f64,
        est_start: f64,
        est_end: f64,
    },
    #[error(
        "a KITTI estimate has no timestamps: it must have exactly as many poses as the ground truth ({expected}), found {found}"
    )]
    KittiCount { expected: usize, found: usize },
    #[error(
        "the ground truth has no timestamps but the estimate does; give the ground truth's times file"
    )]
    GtWithoutStamps,
    #[error("alignment is not possible: {0}")]
    DegenerateAlignment(&'static str),
    /// The track's robustness compatibility mode cannot score the pair.
    #[error(transparent)]
    Compat(#[from] crate::compat::CompatError),
}
