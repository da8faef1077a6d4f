//! Scoring one submission: each uploaded file against its sequence's ground truth, with the
//! track's parameters. Runs on a blocking thread; it only reads files.

use slamboard_evaluator::formats::{self, Format};
use slamboard_evaluator::{Params, evaluate};

use crate::db::results::NewResult;
use crate::db::sequences::SequenceRow;
use crate::db::submissions::FileRow;
use crate::store::{Kind, Store};
use crate::upload::parse_named;

/// Loads a sequence's ground truth (with its KITTI times, if any).
///
/// # Errors
/// A message for the organisers' log; GT files were validated at upload, so this means the
/// store was damaged.
pub fn load_ground_truth(
    store: &Store,
    seq: &SequenceRow,
    params: &Params,
) -> Result<slamboard_evaluator::Trajectory, String> {
    let format: Format = seq.gt_format.parse().unwrap_or(Format::Auto);
    let path = store.path(Kind::GroundTruth, &seq.gt_sha256);
    let mut gt = parse_named(&path, &seq.slug, format, params.max_poses)
        .map_err(|e| format!("ground truth of '{}': {e}", seq.slug))?;
    if let Some(times) = &seq.times_sha256 {
        let stamps =
            formats::parse_times_path(&store.path(Kind::GroundTruth, times), params.max_poses)
                .map_err(|e| format!("times of '{}': {e}", seq.slug))?;
        formats::attach_times(&mut gt, stamps, "times")
            .map_err(|e| format!("times of '{}': {e}", seq.slug))?;
    }
    Ok(gt.trajectory)
}

/// Scores every file of a submission. A file that cannot be scored gives a `failed` result
/// with a message that holds no ground-truth value.
pub fn score(
    store: &Store,
    sequences: &[SequenceRow],
    files: &[FileRow],
    params: &Params,
) -> Vec<NewResult> {
    files
        .iter()
        .map(|f| {
            let failed = |error: String| NewResult {
                sequence_id: f.sequence_id,
                status: "failed",
                error: Some(error),
                ate: None,
                r_p: None,
                r_r: None,
                report: None,
            };
            let Some(seq) = sequences.iter().find(|s| s.id == f.sequence_id) else {
                return failed(format!("{}: the sequence no longer exists", f.file_name));
            };
            let gt = match load_ground_truth(store, seq, params) {
                Ok(gt) => gt,
                Err(e) => {
                    tracing::error!(error = %e, "ground truth unreadable");
                    return failed(format!("{}: the ground truth of '{}' could not be read; the organisers have been told", f.file_name, seq.slug));
                }
            };
            let est_format: Format = f.format.parse().unwrap_or(Format::Auto);
            let est = match parse_named(&store.path(Kind::Upload, &f.sha256), &f.file_name, est_format, params.max_poses) {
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
                        status: "done",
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
