//! The data behind the figures: the mean F1-against-threshold curves of a submission (the
//! paper's Figure 5) and, where a track's diagnostics allow it, the aligned estimate beside
//! its ground truth. The pages draw them (`pages::plots`); nothing here renders.

use crate::db::results;
use crate::db::sequences::SequenceRow;
use crate::db::submissions::{self, FileRow, SubmissionRow};
use crate::db::tracks::TrackRow;
use crate::error::ApiError;
use crate::state::AppState;
use crate::store::Kind;
use crate::upload::parse_named;

/// Plot points (x, y) in metres.
pub type Points = Vec<(f64, f64)>;

/// A sequence's trajectories for the plot: ground truth and aligned estimate.
#[derive(Debug, Clone)]
pub struct TrajectoryPlot {
    pub slug: String,
    pub gt: Points,
    pub est: Points,
}

/// Decimals of the F1 curves drawn for readers who may not see full precision (SPEC 7): at
/// finer steps a figure's coordinates would carry more of the hidden ground truth than the
/// rounded headline numbers do.
pub const CURVE_DECIMALS: i32 = 2;

/// The mean F1 curves (over all sequences; missing ones count as 0) of a submission, at
/// full precision when `full`, else at [`CURVE_DECIMALS`].
///
/// # Errors
/// Database errors.
pub async fn curves(
    state: &AppState,
    submission_id: &str,
    n_sequences: usize,
    full: bool,
) -> Result<(Vec<f64>, Vec<f64>), ApiError> {
    let mut v = [0.0; 10];
    let mut w = [0.0; 10];
    for (_, report) in results::reports_of(&state.db, submission_id).await? {
        let Some(rb) = report
            .as_deref()
            .and_then(|r| serde_json::from_str::<slamboard_evaluator::Report>(r).ok())
            .and_then(|r| r.robustness)
        else {
            continue;
        };
        for j in 0..10 {
            v[j] += rb.f1_v.get(j).copied().unwrap_or(0.0);
            w[j] += rb.f1_w.get(j).copied().unwrap_or(0.0);
        }
    }
    let n = n_sequences.max(1) as f64;
    let scale = 10f64.powi(CURVE_DECIMALS);
    let shown = |x: &f64| {
        let mean = x / n;
        if full {
            mean
        } else {
            (mean * scale).round() / scale
        }
    };
    Ok((v.iter().map(shown).collect(), w.iter().map(shown).collect()))
}

/// Aligned estimate and GT positions (x, y) of one sequence, for the plot on `full` tracks.
pub fn trajectory_points(
    state: &AppState,
    gt_seq: &SequenceRow,
    file: &FileRow,
    report: &slamboard_evaluator::Report,
    params: &slamboard_evaluator::Params,
) -> Option<(Points, Points)> {
    let gt = state
        .ground_truths
        .load(&state.store, gt_seq, params)
        .ok()?;
    let est = parse_named(
        &state.store.path(Kind::Upload, &file.sha256),
        &file.file_name,
        file.format,
        params.max_poses,
    )
    .ok()?;
    let gt_xy = gt.positions().iter().map(|p| (p[0], p[1])).collect();
    let est_xy = est
        .trajectory
        .positions()
        .iter()
        .map(|p| {
            let [x, y, _] = report.alignment.position([p[0], p[1], p[2]]);
            (x, y)
        })
        .collect();
    Some((gt_xy, est_xy))
}

/// The trajectory plots of a scored submission, one per sequence with a report. Only for
/// callers that may see the ground truth: `full` tracks and organisers (SPEC 7); the caller
/// checks that.
///
/// # Errors
/// Database errors.
pub async fn trajectories(
    state: &AppState,
    track: &TrackRow,
    seqs: &[SequenceRow],
    sub: &SubmissionRow,
) -> Result<Vec<TrajectoryPlot>, ApiError> {
    let files = submissions::files(&state.db, &sub.id).await?;
    let params = track.params();
    let mut out = Vec::new();
    for (slug, report) in results::reports_of(&state.db, &sub.id).await? {
        let (Some(seq), Some(file), Some(report)) = (
            seqs.iter().find(|s| s.slug == slug),
            files.iter().find(|f| f.slug == slug),
            report
                .as_deref()
                .and_then(|r| serde_json::from_str::<slamboard_evaluator::Report>(r).ok()),
        ) else {
            continue;
        };
        let (seq, file): (SequenceRow, FileRow) = (seq.clone(), file.clone());
        let mut needed = crate::ground_truths::files_of(&seq);
        needed.push((Kind::Upload, file.sha256.as_str()));
        if let Err(e) = state.store.ensure(&needed).await {
            tracing::warn!(error = %e, submission.id = %sub.id, "cannot fetch the files of a trajectory plot");
            continue;
        }
        let st = state.clone();
        let pts = tokio::task::spawn_blocking(move || {
            trajectory_points(&st, &seq, &file, &report, &params)
        })
        .await
        .map_err(ApiError::internal)?;
        if let Some((gt, est)) = pts {
            out.push(TrajectoryPlot { slug, gt, est });
        }
    }
    Ok(out)
}
