//! Scoring one submission: each uploaded file against its sequence's ground truth, with the
//! track's parameters. Runs on a blocking thread; it only reads files. Parsed ground truths
//! come from the process's cache ([`GroundTruths`]).
//!
//! A sequence is scored only when the estimate covers at least the track's `min_coverage`
//! of it: SPEC 3.6's coverage `|S_E| / |S_G|`, or, where robustness is not computed (a
//! ground truth without stamps, whose poses pair one to one), the share of ground-truth
//! poses matched. An estimate with too few matched poses and one below the floor fail with
//! the same message, which holds no number derived from the ground truth, so that failures
//! cannot be used to locate it; the full diagnosis (`error_detail`) is kept for organisers
//! and `full` tracks.

use slamboard_evaluator::compat::CompatError;
use slamboard_evaluator::input::compat_input;
use slamboard_evaluator::{CompatInputs, EvalError, Params, Report, Trajectory, evaluate_with};

use crate::db::results::NewResult;
use crate::db::sequences::SequenceRow;
use crate::db::submissions::FileRow;
use crate::domain::ResultStatus;
use crate::ground_truths::GroundTruths;
use crate::store::{Kind, Store};
use crate::upload::parse_named;

/// The coverage of an evaluated estimate (module doc).
pub fn coverage(report: &Report, gt: &Trajectory) -> f64 {
    match &report.robustness {
        Some(r) => r.coverage(),
        None => report.matched as f64 / gt.len().max(1) as f64,
    }
}

/// The message of an estimate that covers too little of its sequence: the track's floor and
/// the estimate's own span, nothing about the ground truth.
fn too_little(file: &str, est: &Trajectory, params: &Params, min_coverage: f64) -> String {
    let needed = if min_coverage > 0.0 {
        format!("{}% of it", (min_coverage * 1000.0).round() / 10.0)
    } else {
        "3 matched poses".to_owned()
    };
    let span = est.stamps().map_or(String::new(), |s| {
        format!(
            "; the estimate spans {} .. {} s",
            s.first().copied().unwrap_or(0.0),
            s.last().copied().unwrap_or(0.0)
        )
    });
    format!(
        "{file}: the estimate does not cover enough of the sequence to be scored (the track needs {needed}, \
         poses matched within max_diff = {} s, gaps up to gap_max = {} s bridged); check the stamps' unit and clock{span}",
        params.max_diff, params.gap_max
    )
}

/// Scores every file of a submission. A file that cannot be scored gives a `failed` result
/// with a message that holds no ground-truth value (and a fuller one for organisers).
pub fn score(
    store: &Store,
    ground_truths: &GroundTruths,
    sequences: &[SequenceRow],
    files: &[FileRow],
    params: &Params,
    min_coverage: f64,
) -> Vec<NewResult> {
    files
        .iter()
        .map(|f| {
            let failed_as = |error: String, detail: Option<String>| NewResult {
                sequence_id: f.sequence_id,
                status: ResultStatus::Failed,
                error: Some(error),
                error_detail: detail,
                ate: None,
                r_p: None,
                r_r: None,
                report: None,
            };
            let failed = |error: String| failed_as(error, None);
            let Some(seq) = sequences.iter().find(|s| s.id == f.sequence_id) else {
                return failed(format!("{}: the sequence no longer exists", f.file_name));
            };
            let gt = match ground_truths.load(store, seq, params) {
                Ok(gt) => gt,
                Err(e) => {
                    tracing::error!(error = %e, "ground truth unreadable");
                    return failed(format!("{}: the ground truth of '{}' could not be read; the organisers have been told", f.file_name, seq.slug));
                }
            };
            let gt_compat = match ground_truths.load_compat(store, seq, params) {
                Ok(gt) => gt,
                Err(e) => {
                    tracing::error!(error = %e, "ground truth unreadable in the track's robustness mode");
                    return failed(format!("{}: the ground truth of '{}' could not be read; the organisers have been told", f.file_name, seq.slug));
                }
            };
            let path = store.path(Kind::Upload, &f.sha256);
            let mut est = match parse_named(&path, &f.file_name, f.format, params.max_poses) {
                Ok(p) => p,
                Err(e) => return failed(e.to_string()),
            };
            est.trajectory.share_stamps(&gt);
            let est_compat = match compat_input(params.robustness_mode, &path, &f.file_name, est.format, params.max_poses) {
                Ok(t) => t,
                Err(e) => return failed(e.to_string()),
            };
            let inputs = CompatInputs {
                gt: gt_compat.as_deref(),
                est: est_compat.as_ref(),
            };
            match evaluate_with(&gt, &est.trajectory, params, inputs) {
                Err(e @ (EvalError::TooFewPairs { .. } | EvalError::Compat(CompatError::TooFewPairs { .. }))) => failed_as(
                    too_little(&f.file_name, &est.trajectory, params, min_coverage),
                    // The ground truth's span: for organisers and `full` tracks only (SPEC 7).
                    Some(format!(
                        "{}: {e}; the ground truth spans {}",
                        f.file_name,
                        gt.time_span()
                            .map_or_else(|| "no timestamps".to_owned(), |(a, b)| format!("{a} .. {b} s"))
                    )),
                ),
                Ok(mut report) => {
                    let covered = coverage(&report, &gt);
                    if covered < min_coverage {
                        return failed_as(
                            too_little(&f.file_name, &est.trajectory, params, min_coverage),
                            Some(format!(
                                "{}: coverage {covered} is below the track's min_coverage {min_coverage} ({} poses matched)",
                                f.file_name, report.matched
                            )),
                        );
                    }
                    let mut warnings = est.warnings;
                    warnings.append(&mut report.warnings);
                    report.warnings = warnings;
                    let (r_p, r_r) = report.robustness.as_ref().map_or((None, None), |r| (Some(r.r_p()), Some(r.r_r())));
                    NewResult {
                        sequence_id: f.sequence_id,
                        status: ResultStatus::Done,
                        error: None,
                        error_detail: None,
                        ate: Some(report.ate.rmse),
                        r_p,
                        r_r,
                        report: serde_json::to_string(&report).ok(),
                    }
                }
                Err(e) => failed(format!("{}: {e}", f.file_name)),
            }
        })
        .collect()
}
