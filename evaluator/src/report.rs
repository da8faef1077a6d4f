//! One evaluation of an estimate against ground truth, and its [`Report`]: the JSON object of
//! `slamboard eval --json` (SPEC 4), stored by the server as each sequence's report.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::alignment::{self, AlignMode, Alignment};
use crate::association::{self, Pairs};
use crate::ate::{ate_rotation, ate_translation};
use crate::column::Column;
use crate::compat::{self, CompatRobustness};
use crate::error::EvalError;
use crate::params::Params;
use crate::robustness::{self, PoseSource, Robustness, Span, Unscorable};
use crate::rpe::{self, Part, rpe};
use crate::stats::Stats;
use crate::trajectory::{Poses, Trajectory};

/// The alignment as reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlignmentReport {
    pub mode: AlignMode,
    pub scale: f64,
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
}

impl AlignmentReport {
    /// Applies the reported alignment to an estimate position: `c R p + t` (metres).
    pub fn position(&self, p: [f64; 3]) -> [f64; 3] {
        let q = p.map(|v| self.scale * v);
        let r = &self.rotation;
        [0, 1, 2].map(|i| r[i][0] * q[0] + r[i][1] * q[1] + r[i][2] * q[2] + self.translation[i])
    }
}

/// Everything one evaluation computes (field names fixed by SPEC 4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Number of associated pose pairs.
    pub matched: usize,
    pub alignment: AlignmentReport,
    /// Translation ATE, metres.
    pub ate: Stats,
    /// Rotation ATE, degrees.
    pub ate_rot_deg: Stats,
    /// RPE translation, metres.
    pub rpe_trans: Stats,
    /// RPE rotation, degrees.
    pub rpe_rot_deg: Stats,
    /// R_p / R_r, or `null` when the ground truth has no stamps or no velocity sample.
    pub robustness: Option<RobustnessReport>,
    pub warnings: Vec<String>,
}

/// The `robustness` object of a report: SPEC 3.6's, or a compatibility mode's (which has a
/// `mode` field).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum RobustnessReport {
    Compat(CompatRobustness),
    Spec(Robustness),
}

impl RobustnessReport {
    pub fn r_p(&self) -> f64 {
        match self {
            Self::Compat(r) => r.r_p,
            Self::Spec(r) => r.r_p,
        }
    }

    pub fn r_r(&self) -> f64 {
        match self {
            Self::Compat(r) => r.r_r,
            Self::Spec(r) => r.r_r,
        }
    }

    /// SPEC 3.6's coverage `|S_E| / |S_G|` (carried by a compatibility report too).
    pub fn coverage(&self) -> f64 {
        match self {
            Self::Compat(r) => r.coverage,
            Self::Spec(r) => r.coverage,
        }
    }

    /// The F1 curves, translational then rotational, one value per threshold of the mode.
    pub fn curves(&self) -> (&[f64], &[f64]) {
        match self {
            Self::Compat(r) => (&r.f1_v, &r.f1_w),
            Self::Spec(r) => (&r.f1_v, &r.f1_w),
        }
    }

    /// SPEC 3.6's robustness, when that is what this is.
    pub fn spec(&self) -> Option<&Robustness> {
        match self {
            Self::Spec(r) => Some(r),
            Self::Compat(_) => None,
        }
    }

    /// The mode that produced the numbers.
    pub fn mode(&self) -> compat::Mode {
        match self {
            Self::Compat(r) => r.mode,
            Self::Spec(_) => compat::Mode::Spec,
        }
    }
}

/// What a compatibility mode reads instead of the SPEC 3.1 trajectories, where its own reader
/// reads a file differently: `rm-head`'s `.csv` files ([`compat::reader::read_csv`]). `None`
/// uses the SPEC 3.1 trajectory (TUM files, which the upload checks read alike, and the EuRoC
/// ground truths that `rm-dec2024` and `rm-superloc` take converted to TUM).
#[derive(Debug, Clone, Copy, Default)]
pub struct CompatInputs<'a> {
    pub gt: Option<&'a Trajectory>,
    pub est: Option<&'a Trajectory>,
}

struct Source<'a> {
    stamps: &'a [f64],
    traj: Poses<'a>,
    align: Option<&'a Alignment>,
}

impl PoseSource for Source<'_> {
    fn stamps(&self) -> &[f64] {
        self.stamps
    }
    fn pose(&self, i: usize) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let (p, q) = (self.traj.position(i), self.traj.unit_quaternion(i));
        match self.align {
            Some(a) => (a.position(&p), a.quaternion(&q)),
            None => (p, q),
        }
    }
}

/// The robustness walk of SPEC 3.6 cut into `parts` spans ([`robustness::spans`]), with the
/// ground truth as it reads it, or the warning saying why robustness is not computed.
fn robustness_plan<'a>(
    gt: &'a Trajectory,
    params: &Params,
    parts: usize,
) -> Result<(Source<'a>, Vec<Span>), String> {
    let Some(gs) = gt.stamps() else {
        return Err("the ground truth has no timestamps (KITTI without times.txt): robustness is not computed".to_owned());
    };
    let gt_src = Source {
        stamps: gs,
        traj: gt.poses(),
        align: None,
    };
    let spans = robustness::spans(&gt_src, params.dt, params.gap_max, parts)
        .map_err(|e| format!("{e}: robustness is not computed"))?;
    Ok((gt_src, spans))
}

/// One piece of an evaluation's scoring, run by whichever scoring thread is free: a
/// compatibility mode's score, one of the four error statistics, or a span of the robustness
/// walk.
#[derive(Debug, Clone, Copy)]
enum Task {
    Compat,
    Stats(Metric),
    Robustness(usize),
}

/// The four error statistics, in the order the scoring threads take them (the longest first).
#[derive(Debug, Clone, Copy)]
enum Metric {
    RpeRotation,
    AteRotation,
    RpeTranslation,
    AteTranslation,
}

const STATS: [Metric; 4] = [
    Metric::RpeRotation,
    Metric::AteRotation,
    Metric::RpeTranslation,
    Metric::AteTranslation,
];

impl Metric {
    /// Whether the statistic reads the alignment (the ATEs do; an RPE may not).
    fn reads_alignment(self, gt: &Trajectory, est: &Trajectory, mode: AlignMode) -> bool {
        match self {
            Self::RpeRotation => rpe::reads_alignment(gt, est, Part::Rotation, mode),
            Self::RpeTranslation => rpe::reads_alignment(gt, est, Part::Translation, mode),
            Self::AteRotation | Self::AteTranslation => true,
        }
    }

    /// The statistic over `pairs` with the alignment `a`; `buf` holds one value per pair.
    fn of(
        self,
        gt: &Trajectory,
        est: &Trajectory,
        pairs: &Pairs,
        a: &Alignment,
        buf: &mut [f64],
    ) -> Stats {
        match self {
            Self::RpeRotation => rpe(gt, est, pairs, a, Part::Rotation, buf),
            Self::AteRotation => ate_rotation(gt, est, pairs, a, buf),
            Self::RpeTranslation => rpe(gt, est, pairs, a, Part::Translation, buf),
            Self::AteTranslation => ate_translation(gt, est, pairs, a, buf),
        }
    }
}

/// Spans of the robustness walk: small pieces at the end of the task list, so that the two
/// threads finish within a few milliseconds of each other.
const ROBUSTNESS_SPANS: usize = 4;

/// Number of grid indices with a ground-truth velocity (`|S_G|` of SPEC 3.6): a sequence
/// whose ground truth cannot score robustness is refused at upload.
///
/// # Errors
/// [`Unscorable`] without a velocity sample, or for a grid too large to walk; a ground truth
/// without stamps has no velocity sample.
pub fn ground_truth_velocity_samples(
    gt: &Trajectory,
    params: &Params,
) -> Result<usize, Unscorable> {
    let no_velocity = Unscorable::NoVelocity {
        dt: params.dt,
        gap_max: params.gap_max,
    };
    let stamps = gt.stamps().ok_or(no_velocity)?;
    let src = Source {
        stamps,
        traj: gt.poses(),
        align: None,
    };
    robustness::gt_velocity_samples(&src, params.dt, params.gap_max)
}

/// The pose pairs of an evaluation: association by stamps (SPEC 3.2), or pose `i` with pose
/// `i` for an estimate without stamps (KITTI).
fn pairs_of(gt: &Trajectory, est: &Trajectory, params: &Params) -> Result<Pairs, EvalError> {
    match (gt.stamps(), est.stamps()) {
        (Some(gs), Some(es)) => Ok(association::associate(gs, es, params.max_diff)),
        (_, None) => {
            if est.len() != gt.len() {
                return Err(EvalError::KittiCount {
                    expected: gt.len(),
                    found: est.len(),
                });
            }
            Ok(Pairs::by_index(gt.len()))
        }
        (None, Some(_)) => Err(EvalError::GtWithoutStamps),
    }
}

/// The translation error of each pose pair over time, as `(t, |p'_est - p_gt|)`: `t` in
/// seconds since the ground truth's first stamp (the pose index for files without stamps),
/// with the alignment of `report` (the same pairs and errors as its ATE).
///
/// # Errors
/// As the association of [`evaluate`].
pub fn position_errors(
    gt: &Trajectory,
    est: &Trajectory,
    params: &Params,
    report: &Report,
) -> Result<Vec<(f64, f64)>, EvalError> {
    let pairs = pairs_of(gt, est, params)?;
    let t0 = gt.stamps().and_then(|s| s.first().copied());
    let (gp, ep) = (gt.positions(), est.positions());
    Ok(pairs
        .iter()
        .map(|(e, g)| {
            let t = match (gt.stamps(), t0) {
                (Some(s), Some(t0)) => s[g] - t0,
                _ => g as f64,
            };
            let p = ep[e];
            let q = report.alignment.position([p[0], p[1], p[2]]);
            (t, (Vector3::from(q) - gp[g]).norm())
        })
        .collect())
}

/// Scores `est` against `gt` with `params`: association (or index pairing for an estimate
/// without stamps), alignment, ATE, RPE and robustness.
///
/// # Errors
/// [`EvalError`] when fewer than 3 poses associate, a KITTI estimate's pose count differs
/// from the ground truth's, or the alignment is degenerate. Messages never hold GT values.
pub fn evaluate(gt: &Trajectory, est: &Trajectory, params: &Params) -> Result<Report, EvalError> {
    evaluate_with(gt, est, params, CompatInputs::default())
}

/// [`evaluate`], with what a compatibility mode reads instead of `gt` and `est`
/// ([`CompatInputs`]). In a compatibility mode the report's robustness is the mode's, with
/// SPEC 3.6's coverage beside it.
///
/// # Errors
/// As [`evaluate`], and [`EvalError::Compat`] when the mode cannot score the pair (fewer than
/// 2 matched pairs, no stamps).
pub fn evaluate_with(
    gt: &Trajectory,
    est: &Trajectory,
    params: &Params,
    inputs: CompatInputs<'_>,
) -> Result<Report, EvalError> {
    let mut warnings = Vec::new();
    let pairs = pairs_of(gt, est, params)?;
    if pairs.len() < 3 {
        let (est_start, est_end) = est.time_span().unwrap_or((f64::NAN, f64::NAN));
        return Err(EvalError::TooFewPairs {
            pairs: pairs.len(),
            max_diff: params.max_diff,
            est_start,
            est_end,
        });
    }
    // Two threads (the two cores a machine has at least) take the tasks in this order, each
    // the next one not yet taken: the longest first and the robustness walk in four spans
    // last. On the benchmark's 6dec pair (1,000,000 pairs) the RPE rotation takes 46 ms, the
    // ATE rotation 43, the RPE translation 28, the ATE translation 15 and each span 9, so
    // that neither thread waits long for the other at the end. The alignment is computed by
    // the first task that reads it, while the other thread starts on one that does not (the
    // RPE of quaternion poses, [`rpe::reads_alignment`]). Each thread has one scratch buffer
    // (one f64 per pair, for the medians), made when it first needs it. A compatibility
    // mode's own score comes first.
    let mode = params.robustness_mode;
    let aligned = OnceLock::new();
    let alignment = || {
        aligned
            .get_or_init(|| alignment::align(gt, est, &pairs, params.align))
            .as_ref()
            .ok()
    };
    // The robustness walk's spans, likewise made by the first span's task.
    let walk = OnceLock::new();
    let plan = || walk.get_or_init(|| robustness_plan(gt, params, ROBUSTNESS_SPANS));
    let mut tasks = Vec::new();
    if mode.is_compat() {
        tasks.push(Task::Compat);
    }
    tasks.extend(STATS.map(Task::Stats));
    tasks.extend((0..ROBUSTNESS_SPANS).map(Task::Robustness));
    let stats: [OnceLock<Stats>; 4] = Default::default();
    let counts: [OnceLock<robustness::Counts>; ROBUSTNESS_SPANS] = Default::default();
    let compat = OnceLock::new();
    let next = AtomicUsize::new(0);
    let score = || {
        let mut scratch: Option<Column<f64>> = None;
        while let Some(&task) = tasks.get(next.fetch_add(1, Ordering::Relaxed)) {
            match task {
                Task::Compat => {
                    let score =
                        compat::score(inputs.gt.unwrap_or(gt), inputs.est.unwrap_or(est), mode);
                    let _ = compat.set(score);
                }
                Task::Stats(metric) => {
                    let identity = Alignment::identity();
                    let a = if metric.reads_alignment(gt, est, params.align) {
                        alignment()
                    } else {
                        Some(&identity)
                    };
                    if let Some(a) = a {
                        let buf = scratch.get_or_insert_with(|| Column::zeroed(pairs.len()));
                        let _ = stats[metric as usize].set(metric.of(gt, est, &pairs, a, buf));
                    }
                }
                Task::Robustness(i) => {
                    if let (Ok((g, spans)), Some(a)) = (plan(), alignment())
                        && let Some(span) = spans.get(i)
                    {
                        let e = Source {
                            stamps: est.stamps().unwrap_or(g.stamps),
                            traj: est.poses(),
                            align: Some(a),
                        };
                        let _ = counts[i].set(robustness::count(g, &e, span));
                    }
                }
            }
        }
    };
    std::thread::scope(|s| {
        let second = s.spawn(score);
        score();
        second
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
    });
    // The alignment's error, when it has one, is the evaluation's (no statistic is then made).
    let a = match aligned.into_inner() {
        Some(a) => a?,
        None => alignment::align(gt, est, &pairs, params.align)?,
    };
    let [rpe_r, ate_r, rpe_t, ate_t] = stats.map(|s| {
        s.into_inner()
            .unwrap_or_else(|| unreachable!("every task is done when the threads are joined"))
    });
    let walk = walk
        .into_inner()
        .unwrap_or_else(|| robustness_plan(gt, params, ROBUSTNESS_SPANS));
    let spec = walk.and_then(|_| {
        let sum = counts
            .into_iter()
            .filter_map(OnceLock::into_inner)
            .fold(robustness::Counts::default(), std::ops::Add::add);
        robustness::finish(&sum, params.dt, params.gap_max)
            .map_err(|e| format!("{e}: robustness is not computed"))
    });
    let spec = spec.map_err(|w| warnings.push(w)).ok();
    let compat = compat.into_inner();
    let robustness = match compat {
        None => spec.map(RobustnessReport::Spec),
        Some(result) => {
            let mut r = result?;
            r.coverage = spec.as_ref().map_or_else(
                || pairs.len() as f64 / gt.len().max(1) as f64,
                |s| s.coverage,
            );
            Some(RobustnessReport::Compat(r))
        }
    };
    Ok(Report {
        matched: pairs.len(),
        alignment: AlignmentReport {
            mode: a.mode,
            scale: a.scale,
            rotation: a.rotation.transpose().into(),
            translation: a.translation.into(),
        },
        ate: ate_t,
        ate_rot_deg: ate_r,
        rpe_trans: rpe_t,
        rpe_rot_deg: rpe_r,
        robustness,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::Rotations;
    use nalgebra::UnitQuaternion;

    #[test]
    fn the_reported_alignment_maps_the_estimate_onto_the_ground_truth() {
        let stamps: Vec<f64> = (0..50).map(|i| f64::from(i) * 0.1).collect();
        let gt: Vec<Vector3<f64>> = stamps
            .iter()
            .map(|t| Vector3::new(t.sin() * 3.0, t * 0.7, (t * 2.0).cos()))
            .collect();
        let rot = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.9);
        let est: Vec<Vector3<f64>> = gt
            .iter()
            .map(|p| rot * p + Vector3::new(4.0, -1.0, 2.0))
            .collect();
        let q = || Rotations::Quaternions(std::iter::repeat_n([1.0, 0.0, 0.0, 0.0], 50).collect());
        let r = evaluate(
            &Trajectory::new(Some(stamps.clone()), gt.clone(), q()),
            &Trajectory::new(Some(stamps), est.clone(), q()),
            &Params::default(),
        )
        .expect("scores");
        for (e, g) in est.iter().zip(&gt) {
            let p = r.alignment.position([e.x, e.y, e.z]);
            assert!((Vector3::from(p) - g).norm() < 1e-9);
        }
    }

    #[test]
    fn the_errors_over_time_are_the_ate_s_errors() {
        let stamps: Vec<f64> = (0..60).map(|i| 100.0 + f64::from(i) * 0.1).collect();
        let gt: Vec<Vector3<f64>> = stamps
            .iter()
            .map(|t| Vector3::new(t.sin() * 3.0, t * 0.7, (t * 2.0).cos()))
            .collect();
        let est: Vec<Vector3<f64>> = gt
            .iter()
            .enumerate()
            .map(|(i, p)| p + Vector3::new(0.01 * (i % 7) as f64, -0.02 * (i % 3) as f64, 0.0))
            .collect();
        let q = || Rotations::Quaternions(std::iter::repeat_n([1.0, 0.0, 0.0, 0.0], 60).collect());
        let (g, e) = (
            Trajectory::new(Some(stamps.clone()), gt, q()),
            Trajectory::new(Some(stamps), est, q()),
        );
        let r = evaluate(&g, &e, &Params::default()).expect("scores");
        let errors = position_errors(&g, &e, &Params::default(), &r).expect("pairs");
        assert_eq!(errors.len(), r.matched);
        assert!(errors[0].0.abs() < 1e-12 && (errors[59].0 - 5.9).abs() < 1e-9);
        let rmse = (errors.iter().map(|(_, v)| v * v).sum::<f64>() / errors.len() as f64).sqrt();
        assert!(
            (rmse - r.ate.rmse).abs() < 1e-12,
            "{rmse} vs {}",
            r.ate.rmse
        );
        let max = errors.iter().map(|(_, v)| *v).fold(0.0, f64::max);
        assert!((max - r.ate.max).abs() < 1e-12);
    }
}
