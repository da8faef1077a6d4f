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

/// Plot points (horizontal, vertical) in metres.
pub type Points = Vec<(f64, f64)>;

/// A sequence's trajectories for the plot: ground truth and aligned estimate, in the plane
/// `axes` (their names, horizontal then vertical).
#[derive(Debug, Clone)]
pub struct TrajectoryPlot {
    pub slug: String,
    pub gt: Points,
    pub est: Points,
    pub axes: (&'static str, &'static str),
    /// The translation error of each pose pair over time: `(seconds since the GT's first
    /// stamp, or the pose index without stamps; metres)`.
    pub errors: Points,
}

/// What [`trajectory_points`] gives: GT and estimate in the plot plane, the plane's axis
/// names, and the errors over time.
pub type PlotData = (Points, Points, (&'static str, &'static str), Points);

/// The plane to draw a trajectory in: its two axes of largest extent, in axis order. TUM and
/// EuRoC ground truth moves mostly in x-y; KITTI's camera frame has y pointing down, so its
/// ground plane is x-z.
pub fn plot_plane(positions: &[[f64; 3]]) -> (usize, usize) {
    let extent = |axis: usize| {
        let (lo, hi) = positions
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p[axis]), hi.max(p[axis]))
            });
        if hi >= lo { hi - lo } else { 0.0 }
    };
    let e = [extent(0), extent(1), extent(2)];
    // Leave out the axis of least extent (the first of equals, so a flat x-y path stays x-y).
    let smallest = (0..3)
        .rev()
        .min_by(|&a, &b| e[a].total_cmp(&e[b]))
        .unwrap_or(2);
    match smallest {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

const AXIS_NAMES: [&str; 3] = ["x", "y", "z"];

/// Decimals of the F1 curves drawn for readers who may not see full precision (SPEC 7): at
/// finer steps a figure's coordinates would carry more of the hidden ground truth than the
/// rounded headline numbers do.
pub const CURVE_DECIMALS: i32 = 2;

/// A submission's current reports by sequence slug, parsed: the one read that its figures
/// and a comparison share (sequences without a report are left out).
pub type Reports = Vec<(String, slamboard_evaluator::Report)>;

/// Reads and parses a submission's current reports ([`Reports`]).
///
/// # Errors
/// Database errors.
pub async fn reports(state: &AppState, submission_id: &str) -> Result<Reports, ApiError> {
    Ok(results::reports_of(&state.db, submission_id)
        .await?
        .into_iter()
        .filter_map(|(slug, report)| {
            let r = serde_json::from_str::<slamboard_evaluator::Report>(report.as_deref()?).ok()?;
            Some((slug, r))
        })
        .collect())
}

/// The F1 curves (translation, rotation) of a submission's `reports` on each of `seqs`, in
/// their order, at full precision: `None` for a sequence without a scored report in `mode` (a
/// stale scoring's curves are not this mode's).
pub fn sequence_curves(
    reports: &Reports,
    seqs: &[SequenceRow],
    mode: slamboard_evaluator::RobustnessMode,
) -> Vec<Option<(Vec<f64>, Vec<f64>)>> {
    let mut out = vec![None; seqs.len()];
    for (slug, report) in reports {
        // Only the sequences the figure is of (a phase's, or those the reader may see).
        let Some(at) = seqs.iter().position(|q| &q.slug == slug) else {
            continue;
        };
        out[at] = report
            .robustness
            .as_ref()
            .filter(|rb| rb.mode() == mode)
            .map(|rb| {
                let (v, w) = rb.curves();
                (v.to_vec(), w.to_vec())
            });
    }
    out
}

/// A curve as a reader may see it: full precision when `full`, else at [`CURVE_DECIMALS`].
pub fn curve_shown(curve: &[f64], full: bool) -> Vec<f64> {
    let scale = 10f64.powi(CURVE_DECIMALS);
    curve
        .iter()
        .map(|x| {
            if full {
                *x
            } else {
                (x * scale).round() / scale
            }
        })
        .collect()
}

/// The mean F1 curves over `seqs` (missing ones count as 0; other sequences' reports are
/// left out) of a submission's `reports`, at full precision when `full`, else at
/// [`CURVE_DECIMALS`].
pub fn curves(
    reports: &Reports,
    seqs: &[SequenceRow],
    full: bool,
    mode: slamboard_evaluator::RobustnessMode,
) -> (Vec<f64>, Vec<f64>) {
    let points = mode
        .grid()
        .map_or(slamboard_evaluator::robustness::THRESHOLDS, |g| g.len());
    let mut v = vec![0.0; points];
    let mut w = vec![0.0; points];
    for (fv, fw) in sequence_curves(reports, seqs, mode).into_iter().flatten() {
        for j in 0..points {
            v[j] += fv.get(j).copied().unwrap_or(0.0);
            w[j] += fw.get(j).copied().unwrap_or(0.0);
        }
    }
    let n = seqs.len().max(1) as f64;
    let mean = |c: Vec<f64>| curve_shown(&c.iter().map(|x| x / n).collect::<Vec<_>>(), full);
    (mean(v), mean(w))
}

/// [`curves`] of submission `sub` (its `reports`) with its figure label, `method (team)`.
pub fn labelled_curves(
    sub: &SubmissionRow,
    reports: &Reports,
    seqs: &[SequenceRow],
    full: bool,
    mode: slamboard_evaluator::RobustnessMode,
) -> (String, Vec<f64>, Vec<f64>) {
    let (v, w) = curves(reports, seqs, full, mode);
    (format!("{} ({})", sub.metadata.method, sub.team_name), v, w)
}

/// Aligned estimate and GT positions of one sequence in the GT's [`plot_plane`], with the
/// plane's axis names and the errors over time, for the plots on `full` tracks.
pub fn trajectory_points(
    state: &AppState,
    gt_seq: &SequenceRow,
    file: &FileRow,
    report: &slamboard_evaluator::Report,
    params: &slamboard_evaluator::Params,
) -> Option<PlotData> {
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
    let gt_points: Vec<[f64; 3]> = gt.positions().iter().map(|p| [p[0], p[1], p[2]]).collect();
    let (a, b) = plot_plane(&gt_points);
    let gt_2d = gt_points.iter().map(|p| (p[a], p[b])).collect();
    let est_2d = est
        .trajectory
        .positions()
        .iter()
        .map(|p| {
            let q = report.alignment.position([p[0], p[1], p[2]]);
            (q[a], q[b])
        })
        .collect();
    let errors =
        slamboard_evaluator::report::position_errors(&gt, &est.trajectory, params, report).ok()?;
    Some((gt_2d, est_2d, (AXIS_NAMES[a], AXIS_NAMES[b]), errors))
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
    reports: &Reports,
) -> Result<Vec<TrajectoryPlot>, ApiError> {
    let files = submissions::files(&state.db, &sub.id).await?;
    let params = track.params();
    let mut out = Vec::new();
    for (slug, report) in reports {
        let (Some(seq), Some(file)) = (
            seqs.iter().find(|s| &s.slug == slug),
            files.iter().find(|f| &f.slug == slug),
        ) else {
            continue;
        };
        let (slug, report) = (slug.clone(), report.clone());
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
        if let Some((gt, est, axes, errors)) = pts {
            out.push(TrajectoryPlot {
                slug,
                gt,
                est,
                axes,
                errors,
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::plot_plane;

    #[test]
    fn the_plot_plane_is_the_ground_plane_of_each_dataset() {
        // TUM / EuRoC: moves in x-y, little in z.
        let indoor: Vec<[f64; 3]> = (0..100)
            .map(|i| {
                [
                    f64::from(i) * 0.1,
                    (f64::from(i) * 0.1).sin(),
                    0.01 * f64::from(i % 3),
                ]
            })
            .collect();
        assert_eq!(plot_plane(&indoor), (0, 1));
        // KITTI: the camera frame's y points down; the car drives in x-z.
        let kitti: Vec<[f64; 3]> = (0..100)
            .map(|i| {
                [
                    f64::from(i).cos() * 50.0,
                    0.2 * f64::from(i % 2),
                    f64::from(i) * 4.0,
                ]
            })
            .collect();
        assert_eq!(plot_plane(&kitti), (0, 2));
        assert_eq!(plot_plane(&[]), (0, 1));
    }
}
