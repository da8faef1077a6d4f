//! Scoring one submission: each uploaded file against its sequence's ground truth, with the
//! track's parameters. Runs on a blocking thread; it only reads files. Parsed ground truths
//! come from the process's cache ([`GroundTruths`]).

use slamboard_evaluator::{Params, evaluate};

use crate::db::results::NewResult;
use crate::db::sequences::SequenceRow;
use crate::db::submissions::FileRow;
use crate::domain::ResultStatus;
use crate::ground_truths::GroundTruths;
use crate::store::{Kind, Store};
use crate::upload::parse_named;

/// Scores every file of a submission. A file that cannot be scored gives a `failed` result
/// with a message that holds no ground-truth value.
pub fn score(
    store: &Store,
    ground_truths: &GroundTruths,
    sequences: &[SequenceRow],
    files: &[FileRow],
    params: &Params,
) -> Vec<NewResult> {
    files
        .iter()
        .map(|f| {
            let failed = |error: String| NewResult {
                sequence_id: f.sequence_id,
                status: ResultStatus::Failed,
                error: Some(error),
                ate: None,
                r_p: None,
                r_r: None,
                report: None,
            };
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
            let est = match parse_named(&store.path(Kind::Upload, &f.sha256), &f.file_name, f.format, params.max_poses) {
                Ok(p) => p,
                Err(e) => return failed(e.to_string()),
            };
            match evaluate(&gt, &est.trajectory, params) {
                Ok(mut report) => {
                    let mut warnings = est.warnings;
                    warnings.append(&mut report.warnings);
                    report.warnings = warnings;
                    let (r_p, r_r) = report.robustness.as_ref().map_or((None, None), |r| (Some(r.r_p), Some(r.r_r)));
                    NewResult {
                        sequence_id: f.sequence_id,
                        status: ResultStatus::Done,
                        error: None,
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
