//! Robustness compatibility modes: R_p / R_r as the official `Robustness_Metric` scripts print
//! them (the project's `COMPAT.md`), bit for bit, instead of SPEC 3.6's velocity-based values.
//!
//! All three modes are one algorithm (the "RPE-based" generation of the official code) on
//! different grids: the estimate's stamps are shifted so that both first stamps coincide;
//! poses are matched as evo 1.36.5's `associate_trajectories` does (the shorter list drives,
//! the **first** index of the minimum distance, within the mode's `max_diff`); the relative
//! pose error of each consecutive matched pair is computed without alignment or scale; then,
//! in float32, each error is an inlier at grid point `s` when `f32(e) <= f32(exp(-10 s))`, the
//! F1 of precision `k / n` and recall `k / N_gt` is weighted by the point's float32 bin width
//! and summed in float32. The official thresholds and weights are tables ([`tables`]), never
//! recomputed: the `rm-superloc` ones are not all correctly rounded.
//!
//! What differs from SPEC 3.6, and why the numbers are not comparable: errors are per frame
//! pair (RPE) instead of velocities on a time grid; recall counts over every ground-truth row
//! (duplicates included) instead of grid samples; the first-stamp shift replaces the shared
//! clock; no scale alignment; and a perfect estimate scores [`Mode::max_score`], not
//! `1 - e^-10`, because the weights do not sum to 1.
//!
//! Inputs: both trajectories with stamps, as the modes' readers give them ([`reader`]). The
//! matching assumes non-decreasing stamps (the readers check it) and falls back to the
//! official quadratic scan otherwise, so its result never depends on that assumption.

pub mod reader;
mod tables;

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::so3;
use crate::trajectory::{Poses, Trajectory};

/// A track's robustness mode: SPEC 3.6 (`spec`, the default) or one of the official scripts'.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum Mode {
    #[default]
    #[serde(rename = "spec")]
    Spec,
    /// `main` of `Robustness_Metric` at b27c6f4.
    #[serde(rename = "rm-head")]
    RmHead,
    /// f9f914f (December 2024 to August 2025).
    #[serde(rename = "rm-dec2024")]
    RmDec2024,
    /// 457d094 with its `superloc.conf` (SuperLoc, ICRA'25).
    #[serde(rename = "rm-superloc")]
    RmSuperloc,
}

impl Mode {
    /// Every mode, `spec` first.
    pub const ALL: [Self; 4] = [Self::Spec, Self::RmHead, Self::RmDec2024, Self::RmSuperloc];

    /// The mode's name as the API, the CLI and the reports write it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Spec => "spec",
            Self::RmHead => "rm-head",
            Self::RmDec2024 => "rm-dec2024",
            Self::RmSuperloc => "rm-superloc",
        }
    }

    /// True for the official scripts' modes.
    pub fn is_compat(self) -> bool {
        self != Self::Spec
    }

    /// The mode's grid, or `None` for `spec`.
    pub fn grid(self) -> Option<Grid> {
        let (start, step, max_diff, table): (f64, f64, f64, &'static [(u32, u32)]) = match self {
            Self::Spec => return None,
            Self::RmHead => (0.05, 0.05, 0.2, &tables::RM_HEAD),
            Self::RmDec2024 => (0.05, 0.1, 0.2, &tables::RM_DEC2024),
            Self::RmSuperloc => (0.0, 0.01, 0.5, &tables::RM_SUPERLOC),
        };
        Some(Grid {
            start,
            step,
            max_diff,
            table,
        })
    }

    /// What a perfect estimate scores: `1 - e^-10` for `spec`, else the mode's float32 AUC with
    /// F1 = 1 at every grid point (0.7786 in `rm-head`, 0.9998 in `rm-dec2024`, 0.9510 in
    /// `rm-superloc`).
    pub fn max_score(self) -> f64 {
        match self.grid() {
            None => crate::robustness::max_score(),
            Some(g) => g.auc(&vec![1.0; g.len()]),
        }
    }

    /// True when the mode reads `.csv` files itself (with its header heuristics); the other
    /// compatibility modes read TUM only.
    pub fn reads_csv(self) -> bool {
        self == Self::RmHead
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                format!("unknown robustness mode '{s}' (expected spec, rm-head, rm-dec2024 or rm-superloc)")
            })
    }
}

/// For rows that store the mode as text.
impl TryFrom<String> for Mode {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

/// A compatibility mode's grid of `s` and its float32 tables.
#[derive(Debug, Clone, Copy)]
pub struct Grid {
    start: f64,
    step: f64,
    /// Largest matching distance, seconds.
    pub max_diff: f64,
    table: &'static [(u32, u32)],
}

impl Grid {
    /// Number of grid points.
    pub fn len(&self) -> usize {
        self.table.len()
    }

    /// True for an empty grid (never).
    pub fn is_empty(&self) -> bool {
        self.table.is_empty()
    }

    /// The grid's `s` values, accumulated in float64 as the official loop does
    /// (`s = start; while s <= end: ...; s += step`), so the last `rm-head` point is
    /// 0.9500000000000003.
    pub fn s_values(&self) -> Vec<f64> {
        let mut s = self.start;
        (0..self.len())
            .map(|_| {
                let v = s;
                s += self.step;
                v
            })
            .collect()
    }

    /// Threshold of each point, float32 (`f32(exp(-10 s))`).
    pub fn thresholds(&self) -> impl Iterator<Item = f32> + '_ {
        self.table.iter().map(|&(t, _)| f32::from_bits(t))
    }

    /// Weight of each point, float32.
    pub fn weights(&self) -> impl Iterator<Item = f32> + '_ {
        self.table.iter().map(|&(_, w)| f32::from_bits(w))
    }

    /// The float32 AUC of an F1 curve (COMPAT.md step 9), widened to f64.
    pub fn auc(&self, f1: &[f64]) -> f64 {
        let mut acc = 0.0f32;
        for (f, w) in f1.iter().zip(self.weights()) {
            acc += (*f as f32) * w;
        }
        f64::from(acc)
    }
}

/// R_p / R_r of a compatibility mode and what they are made of (the `robustness` object of a
/// report on a compatibility track).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompatRobustness {
    pub mode: Mode,
    pub r_p: f64,
    pub r_r: f64,
    /// The mode's score of a perfect estimate.
    pub max_score: f64,
    /// Ground-truth rows as read, duplicates included.
    pub n_gt: usize,
    /// Matched pose pairs.
    pub matched: usize,
    /// Relative pose errors (`matched - 1`).
    pub n: usize,
    /// The threshold of each grid point (float32 widened): metres for `f1_v`, radians for
    /// `f1_w`.
    pub thresholds: Vec<f64>,
    /// Translational F1 at each grid point.
    pub f1_v: Vec<f64>,
    /// Rotational F1 at each grid point.
    pub f1_w: Vec<f64>,
    pub inliers_v: Vec<usize>,
    pub inliers_w: Vec<usize>,
    /// SPEC 3.6's coverage `|S_E| / |S_G|` of the same estimate: not part of the official
    /// output; the server's `min_coverage` floor uses it in every mode.
    pub coverage: f64,
}

/// Why a pair cannot be scored in a compatibility mode; the message holds no GT value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CompatError {
    #[error("spec is not a compatibility mode")]
    NotCompat,
    #[error(
        "{mode} needs timestamps in both files (the official scripts have no reader for KITTI files without them)"
    )]
    NoStamps { mode: Mode },
    #[error(
        "{matched} pose pair(s) matched within {max_diff} s after the first-stamp shift; {mode} needs at least 2"
    )]
    TooFewPairs {
        mode: Mode,
        matched: usize,
        max_diff: f64,
    },
}

/// Stamps as the official readers give them: divided by 1e9 when the first is above 1e10
/// (nanoseconds).
fn seconds(stamps: &[f64]) -> std::borrow::Cow<'_, [f64]> {
    match stamps.first() {
        Some(&t0) if t0 > 1e10 => stamps.iter().map(|t| t / 1e9).collect(),
        _ => stamps.into(),
    }
}

/// For each stamp of `short`, the first index of the minimum of `|(long[j] + shift) - stamp|`,
/// kept when that distance is at most `max_diff` (evo 1.36.5's `matching_time_indices`).
/// Returns `(short index, long index)` pairs in `short`'s order.
fn first_minimum_matches(
    short: &[f64],
    long: &[f64],
    shift: f64,
    max_diff: f64,
) -> Vec<(usize, usize)> {
    let d = |j: usize, s: f64| (long[j] + shift) - s;
    let sorted = |v: &[f64]| v.windows(2).all(|w| w[0] <= w[1]);
    let mut out = Vec::with_capacity(short.len());
    if long.is_empty() {
        return out;
    }
    if !(sorted(long) && sorted(short)) {
        // The official scan, for inputs out of order (never from the readers, which refuse them).
        for (i, &s) in short.iter().enumerate() {
            let mut best = (0, d(0, s).abs());
            for j in 1..long.len() {
                let v = d(j, s).abs();
                if v < best.1 {
                    best = (j, v);
                }
            }
            if best.1 <= max_diff {
                out.push((i, best.0));
            }
        }
        return out;
    }
    // `d(j, s)` is non-decreasing in `j` and non-increasing in `s` (rounding is monotonic), so
    // `|d|` falls then rises along `long`: its minimum is at the last negative value or at the
    // first non-negative one `p`, which only moves forward as `s` grows. Of a run of equal
    // values the first index wins, and so does the left one on a tie.
    let mut p = 0;
    for (i, &s) in short.iter().enumerate() {
        while p < long.len() && d(p, s) < 0.0 {
            p += 1;
        }
        let right = (p < long.len()).then(|| (p, d(p, s)));
        let left = (p > 0).then(|| {
            let v = d(p - 1, s);
            (first_equal(p - 1, |j| d(j, s) < v), -v)
        });
        let best = match (left, right) {
            (Some(l), Some(r)) => {
                if l.1 <= r.1 {
                    l
                } else {
                    r
                }
            }
            (l, r) => l.or(r).unwrap_or((0, f64::INFINITY)),
        };
        if best.1 <= max_diff {
            out.push((i, best.0));
        }
    }
    out
}

/// The first index `<= last` of the run that ends at `last`, where `before(j)` is true for
/// the indices before the run (a prefix): exponential search back, then bisection, so a long
/// run of duplicate stamps costs its logarithm.
fn first_equal(last: usize, before: impl Fn(usize) -> bool) -> usize {
    let (mut hi, mut step) = (last, 1);
    let lo = loop {
        if hi == 0 {
            return 0;
        }
        let probe = hi.saturating_sub(step);
        if before(probe) {
            break probe;
        }
        hi = probe;
        step *= 2;
    };
    // before(lo) is true, before(hi) is false.
    let (mut lo, mut hi) = (lo, hi);
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if before(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

/// Scores `est` against `gt` in a compatibility mode. The result's `coverage` is 0 here;
/// [`crate::evaluate_with`] sets it to SPEC 3.6's coverage of the same pair.
///
/// # Errors
/// [`CompatError`] without stamps, with fewer than 2 matched pairs, or for `spec`.
pub fn score(
    gt: &Trajectory,
    est: &Trajectory,
    mode: Mode,
) -> Result<CompatRobustness, CompatError> {
    let grid = mode.grid().ok_or(CompatError::NotCompat)?;
    let (Some(gs), Some(es)) = (gt.stamps(), est.stamps()) else {
        return Err(CompatError::NoStamps { mode });
    };
    let (gs, es) = (seconds(gs), seconds(es));
    let offset = gs[0] - es[0];
    // (gt index, est index), in the driving list's order.
    let pairs: Vec<(usize, usize)> = if gs.len() > es.len() {
        first_minimum_matches(&es, &gs, -offset, grid.max_diff)
            .into_iter()
            .map(|(e, g)| (g, e))
            .collect()
    } else {
        first_minimum_matches(&gs, &es, offset, grid.max_diff)
    };
    if pairs.len() < 2 {
        return Err(CompatError::TooFewPairs {
            mode,
            matched: pairs.len(),
            max_diff: grid.max_diff,
        });
    }
    let n_gt = gt.len();
    let (mut e_t, mut e_r) = relative_errors(gt, est, &pairs);
    let n = e_t.len();
    let m = n.min(n_gt);
    let thresholds: Vec<f32> = grid.thresholds().collect();
    // Inliers at each point, by a histogram: each error counts at every threshold it does
    // not exceed, i.e. at the points up to the last whose threshold is `>= e` (the
    // thresholds fall along the grid).
    let f1 = |errors: &mut Vec<f32>| -> (Vec<usize>, Vec<f64>) {
        errors.truncate(m);
        let mut bins = vec![0usize; thresholds.len() + 1];
        for &e in errors.iter() {
            bins[thresholds.partition_point(|&t| e <= t)] += 1;
        }
        let mut inliers = vec![0usize; thresholds.len()];
        let mut above = 0;
        for k in (0..thresholds.len()).rev() {
            above += bins[k + 1];
            inliers[k] = above;
        }
        let curve = inliers
            .iter()
            .map(|&k| {
                let p = k as f64 / n as f64;
                let r = k as f64 / n_gt as f64;
                if p + r == 0.0 {
                    0.0
                } else {
                    2.0 * p * r / (p + r)
                }
            })
            .collect();
        (inliers, curve)
    };
    let (inliers_v, f1_v) = f1(&mut e_t);
    let (inliers_w, f1_w) = f1(&mut e_r);
    Ok(CompatRobustness {
        mode,
        r_p: grid.auc(&f1_v),
        r_r: grid.auc(&f1_w),
        max_score: mode.max_score(),
        n_gt,
        matched: pairs.len(),
        n,
        thresholds: thresholds.into_iter().map(f64::from).collect(),
        f1_v,
        f1_w,
        inliers_v,
        inliers_w,
        coverage: 0.0,
    })
}

/// The relative pose error of each consecutive matched pair, rounded to float32:
/// `|trans(E)|` (metres) and `angle(E)` (radians) of
/// `E = (Q_i^-1 Q_{i+1})^-1 (P_i^-1 P_{i+1})`, Q the ground truth and P the estimate, both
/// unaligned. `|trans(E)| = |t_P - t_Q|` with `t_X` the relative translation in the frame of
/// pose `i` (E's rotation part only turns it).
fn relative_errors(
    gt: &Trajectory,
    est: &Trajectory,
    pairs: &[(usize, usize)],
) -> (Vec<f32>, Vec<f32>) {
    let (gp, ep) = (gt.poses(), est.poses());
    let pose = |t: &Poses<'_>, i: usize| -> (UnitQuaternion<f64>, Vector3<f64>) {
        (t.unit_quaternion(i), t.position(i))
    };
    let (mut e_t, mut e_r) = (
        Vec::with_capacity(pairs.len()),
        Vec::with_capacity(pairs.len()),
    );
    for w in pairs.windows(2) {
        let ((g0, e0), (g1, e1)) = (w[0], w[1]);
        let ((qg0, tg0), (qg1, tg1)) = (pose(&gp, g0), pose(&gp, g1));
        let ((qe0, te0), (qe1, te1)) = (pose(&ep, e0), pose(&ep, e1));
        let qt = qg0.inverse_transform_vector(&(tg1 - tg0));
        let pt = qe0.inverse_transform_vector(&(te1 - te0));
        e_t.push((pt - qt).norm() as f32);
        let rel = (qg0.inverse() * qg1).inverse() * (qe0.inverse() * qe1);
        e_r.push(so3::quaternion_angle(&rel) as f32);
    }
    (e_t, e_r)
}

#[cfg(test)]
mod tests;
