//! Robustness metrics R_p and R_r (SPEC 3.6, velocity-based, after the SubT-MRS paper).
//!
//! Both trajectories are resampled on one grid of step `dt` over the ground truth's span,
//! bridging gaps of at most `gap_max`; velocities are the derivatives of a uniform cubic
//! B-spline at the knots (linear: world frame, m/s; angular: body frame, rad/s). An estimate
//! velocity is an inlier at threshold `T_j` when its error is at most `T_j`; F1 combines
//! precision (over the estimate's samples) and recall (over the ground truth's), and R is the
//! F1 curve integrated against the weights `exp(-10 (T_j - 0.05)) - exp(-10 (T_j + 0.05))`.

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::so3;

/// Number of thresholds.
pub const THRESHOLDS: usize = 10;
/// Most grid points one evaluation visits. A walk skips the grid points inside ground-truth
/// gaps longer than `gap_max` without visiting them and keeps no per-point memory, so this
/// bounds time only (about 5 s); a ground truth that needs more is not scored.
pub const MAX_VISITED: usize = 50_000_000;
/// Largest grid index: beyond 2^53, `k as f64` and so `tau_k` would no longer be exact.
const MAX_K: f64 = 9_007_199_254_740_992.0;

/// Threshold `T_j = 0.05 + 0.1 j` (m/s for linear, rad/s for angular velocity errors).
pub fn threshold(j: usize) -> f64 {
    0.05 + 0.1 * j as f64
}

/// Weight of threshold `j`: the width of its bin on the `exp(-10 T)` axis.
pub fn weight(j: usize) -> f64 {
    let t = threshold(j);
    (-10.0 * (t - 0.05)).exp() - (-10.0 * (t + 0.05)).exp()
}

/// What a perfect estimate scores: the sum of the weights, `1 - e^-10`.
pub fn max_score() -> f64 {
    (0..THRESHOLDS).map(weight).sum()
}

/// R_p, R_r and what they are made of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Robustness {
    pub r_p: f64,
    pub r_r: f64,
    /// `|S_G|`: grid indices with a ground-truth velocity.
    pub gt_samples: usize,
    /// `|S_E|`: those that also have an estimate velocity.
    pub est_samples: usize,
    /// `|S_E| / |S_G|`.
    pub coverage: f64,
    /// F1 of the linear velocity at each threshold.
    pub f1_v: Vec<f64>,
    /// F1 of the angular velocity at each threshold.
    pub f1_w: Vec<f64>,
}

/// Why a ground truth cannot score robustness; its `Display` is the reason, without values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Unscorable {
    /// `|S_G| = 0` (SPEC 3.6 step 7): no grid index has a ground-truth velocity.
    NoVelocity { dt: f64, gap_max: f64 },
    /// The walk would visit more than [`MAX_VISITED`] grid points, or the grid has more
    /// than 2^53 indices (or a span that is not a finite, non-negative number).
    TooLarge { dt: f64 },
}

impl std::fmt::Display for Unscorable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoVelocity { dt, gap_max } => write!(
                f,
                "the ground truth has no velocity sample on a {dt} s grid with gaps up to {gap_max} s"
            ),
            Self::TooLarge { dt } => write!(
                f,
                "the ground truth would need more than {MAX_VISITED} samples on a {dt} s grid"
            ),
        }
    }
}

/// A trajectory as the robustness computation sees it: stamps (seconds, non-decreasing),
/// and a pose accessor giving the position (metres) and orientation of pose `i`.
pub trait PoseSource {
    fn stamps(&self) -> &[f64];
    fn pose(&self, i: usize) -> (Vector3<f64>, UnitQuaternion<f64>);
}

type Sample = Option<(Vector3<f64>, UnitQuaternion<f64>)>;
/// A knot velocity: linear (world frame, m/s) and angular (body frame, rad/s).
type Velocity = (Vector3<f64>, Vector3<f64>);

/// The grid `tau_k = t0 + k dt`, `k = 0..=K`, `K = floor((t_last - t0) / dt)`.
#[derive(Debug, Clone, Copy)]
pub struct Grid {
    pub t0: f64,
    pub dt: f64,
    pub k_max: usize,
}

impl Grid {
    /// The grid over a ground truth's span; `None` without stamps, or when `K` is not a
    /// finite number in `0..=2^53`.
    pub fn over(gt_stamps: &[f64], dt: f64) -> Option<Self> {
        let (t0, t1) = (*gt_stamps.first()?, *gt_stamps.last()?);
        let k = ((t1 - t0) / dt).floor();
        if !(0.0..=MAX_K).contains(&k) {
            return None;
        }
        Some(Self {
            t0,
            dt,
            k_max: k as usize,
        })
    }

    fn tau(&self, k: usize) -> f64 {
        self.t0 + k as f64 * self.dt
    }

    /// The first index after `k` whose `tau` is at least `t` (`k_max + 1` when none is).
    fn first_at_or_after(&self, k: usize, t: f64) -> usize {
        let guess = ((t - self.t0) / self.dt).floor();
        let mut n = if guess >= (self.k_max + 1) as f64 {
            self.k_max + 1
        } else {
            (guess.max(0.0) as usize).max(k + 1)
        };
        while n <= self.k_max && self.tau(n) < t {
            n += 1;
        }
        while n > k + 1 && self.tau(n - 1) >= t {
            n -= 1;
        }
        n
    }
}

/// Resamples one trajectory at non-decreasing grid times (steps 1 and 3 of SPEC 3.6):
/// duplicate stamps keep their first pose; a grid point takes the pose at its stamp, or
/// interpolates between the last pose before it and the next when they are at most
/// `gap_max` apart, or is missing. A cursor, so a walk costs O(poses + points visited).
struct Cursor<'a, S> {
    src: &'a S,
    gap_max: f64,
    /// Number of stamps `<= tau` of the last call.
    j: usize,
    /// First index of the run of equal stamps ending at `j - 1`.
    run: usize,
}

impl<'a, S: PoseSource> Cursor<'a, S> {
    /// A cursor for grid times from `tau` on: its state is that of a cursor called at every
    /// earlier time (found by binary search, not by walking the stamps before `tau`).
    fn from(src: &'a S, gap_max: f64, tau: f64) -> Self {
        let s = src.stamps();
        let j = s.partition_point(|&t| t < tau);
        let run = j.checked_sub(1).map_or(0, |last| {
            let stamp = s[last];
            s[..last].partition_point(|&t| t < stamp)
        });
        Self {
            src,
            gap_max,
            j,
            run,
        }
    }

    fn at(&mut self, tau: f64) -> Sample {
        let s = self.src.stamps();
        while self.j < s.len() && s[self.j] <= tau {
            if self.j == 0 || s[self.j] != s[self.j - 1] {
                self.run = self.j;
            }
            self.j += 1;
        }
        if self.j == 0 {
            return None;
        }
        let (i, j) = (self.run, self.j);
        let ti = s[i];
        if ti == tau {
            Some(self.src.pose(i))
        } else if j < s.len() && s[j] - ti <= self.gap_max {
            let a = (tau - ti) / (s[j] - ti);
            let (p0, q0) = self.src.pose(i);
            let (p1, q1) = self.src.pose(j);
            Some((p0 + (p1 - p0) * a, so3::slerp(&q0, &q1, a)))
        } else {
            None
        }
    }

    /// After a missing sample: the stamp before which every later grid point is missing
    /// too (the end of the gap), or `None` when no pose follows.
    fn gap_end(&self) -> Option<f64> {
        self.src.stamps().get(self.j).copied()
    }
}

/// The rotation log between two neighbouring samples, `log(q_a^-1 q_b)`.
fn step_log(
    a: &(Vector3<f64>, UnitQuaternion<f64>),
    b: &(Vector3<f64>, UnitQuaternion<f64>),
) -> Vector3<f64> {
    so3::log(&(a.1.inverse() * b.1))
}

/// The knot velocity at the middle of three consecutive samples (step 4), from the first
/// and last positions and the two step logs.
fn knot_of(
    p_a: &Vector3<f64>,
    p_c: &Vector3<f64>,
    d_minus: &Vector3<f64>,
    d_plus: &Vector3<f64>,
    dt: f64,
) -> Velocity {
    let v = (p_c - p_a) / (2.0 * dt);
    let w = (so3::exp(&(-d_plus / 6.0)) * d_minus + d_plus) / (2.0 * dt);
    (v, w)
}

/// The last three samples of a walk and the step logs between them, each log computed once:
/// a knot's `d_plus` is the next knot's `d_minus`.
#[derive(Clone, Copy, Default)]
struct Window {
    samples: [Sample; 3],
    logs: [Option<Vector3<f64>>; 2],
}

impl Window {
    fn push(&mut self, s: Sample) {
        let log = match (&self.samples[2], &s) {
            (Some(b), Some(c)) => Some(step_log(b, c)),
            _ => None,
        };
        self.samples = [self.samples[1], self.samples[2], s];
        self.logs = [self.logs[1], log];
    }

    /// The velocity at the middle sample, when all three exist.
    fn velocity(&self, dt: f64) -> Option<Velocity> {
        match (&self.samples, &self.logs) {
            ([Some(a), Some(_), Some(c)], [Some(d_minus), Some(d_plus)]) => {
                Some(knot_of(&a.0, &c.0, d_minus, d_plus, dt))
            }
            _ => None,
        }
    }
}

/// The grid of a ground truth, when its walk is small enough ([`MAX_VISITED`]).
fn grid_of(gt: &impl PoseSource, dt: f64, gap_max: f64) -> Result<Grid, Unscorable> {
    let grid = Grid::over(gt.stamps(), dt).ok_or(Unscorable::TooLarge { dt })?;
    if visits_bound(gt.stamps(), dt, gap_max) > MAX_VISITED as f64 {
        return Err(Unscorable::TooLarge { dt });
    }
    Ok(grid)
}

/// Calls `each(gt_velocity, est_velocity)` for every grid index of `S_G` in `ks`, in order
/// (steps 2 to 5). Runs of grid points inside a ground-truth gap are skipped, not visited:
/// they hold no GT sample, so no velocity needs them. Memory is constant. A range that
/// starts after 0 starts its walk two points earlier (the samples of its first window)
/// with cursors found by binary search, so that the grid's indices can be shared out
/// between threads, each range giving the velocities a whole walk gives there.
fn walk<G: PoseSource, E: PoseSource>(
    gt: &G,
    est: Option<&E>,
    grid: &Grid,
    gap_max: f64,
    ks: std::ops::Range<usize>,
    mut each: impl FnMut(&Velocity, Option<Velocity>),
) {
    let mut k = ks.start.saturating_sub(2);
    let from = grid.tau(k);
    let mut g_cursor = Cursor::from(gt, gap_max, from);
    let mut e_cursor = est.map(|e| Cursor::from(e, gap_max, from));
    let (mut g_win, mut e_win) = (Window::default(), Window::default());
    let last = ks.end.min(grid.k_max + 1);
    while k < last {
        let tau = grid.tau(k);
        let Some(g) = g_cursor.at(tau) else {
            let Some(end) = g_cursor.gap_end() else { break };
            (g_win, e_win) = (Window::default(), Window::default());
            k = grid.first_at_or_after(k, end);
            continue;
        };
        g_win.push(Some(g));
        e_win.push(e_cursor.as_mut().and_then(|c| c.at(tau)));
        if k >= ks.start
            && let Some(gv) = g_win.velocity(grid.dt)
        {
            each(&gv, e_win.velocity(grid.dt));
        }
        k += 1;
    }
}

/// At least the number of grid points [`walk`] visits: those within bridged spans
/// (`len / dt + 1` for each interval of at most `gap_max`), plus one per pose for exact hits
/// and gap ends. O(poses), so an oversized grid is refused before any work.
fn visits_bound(stamps: &[f64], dt: f64, gap_max: f64) -> f64 {
    // The bridged length divided once (not each interval: a million divisions were 1.5 ms).
    let (mut length, mut bridged) = (0.0, 0usize);
    for w in stamps.windows(2) {
        let len = w[1] - w[0];
        if len <= gap_max {
            length += len;
            bridged += 1;
        }
    }
    length / dt + bridged as f64 + 2.0 * stamps.len() as f64
}

/// `|S_G|`: the grid indices with a ground-truth velocity.
///
/// # Errors
/// [`Unscorable`] when there is none or the grid is too large.
pub fn gt_velocity_samples<G: PoseSource>(
    gt: &G,
    dt: f64,
    gap_max: f64,
) -> Result<usize, Unscorable> {
    let grid = grid_of(gt, dt, gap_max)?;
    let mut n = 0usize;
    walk(gt, None::<&G>, &grid, gap_max, 0..grid.k_max + 1, |_, _| {
        n += 1;
    });
    if n == 0 {
        return Err(Unscorable::NoVelocity { dt, gap_max });
    }
    Ok(n)
}

/// Computes R_p and R_r of an aligned estimate against the ground truth.
///
/// # Errors
/// [`Unscorable`] when the ground truth has no velocity sample or its grid is too large.
pub fn robustness(
    gt: &impl PoseSource,
    est: &impl PoseSource,
    dt: f64,
    gap_max: f64,
) -> Result<Robustness, Unscorable> {
    let counts = spans(gt, dt, gap_max, 1)?
        .iter()
        .map(|span| count(gt, est, span))
        .fold(Counts::default(), std::ops::Add::add);
    finish(&counts, dt, gap_max)
}

/// A share of one robustness walk: the indices `ks` of a ground truth's grid.
#[derive(Debug, Clone)]
pub struct Span {
    grid: Grid,
    gap_max: f64,
    ks: std::ops::Range<usize>,
}

/// The grid of `gt` cut into `parts` spans of about as many indices ([`count`] each, in
/// any order or on any thread, and [`finish`] their sum: the same numbers as
/// [`robustness`], which is integer counts added up).
///
/// # Errors
/// [`Unscorable::TooLarge`] as [`robustness`].
pub fn spans(
    gt: &impl PoseSource,
    dt: f64,
    gap_max: f64,
    parts: usize,
) -> Result<Vec<Span>, Unscorable> {
    let grid = grid_of(gt, dt, gap_max)?;
    let n = grid.k_max + 1;
    let parts = parts.clamp(1, n);
    Ok((0..parts)
        .map(|i| Span {
            grid,
            gap_max,
            ks: n / parts * i + (n % parts).min(i)..n / parts * (i + 1) + (n % parts).min(i + 1),
        })
        .collect())
}

/// What R_p and R_r are computed from: `|S_G|`, `|S_E|` and the inliers `n_j` of the linear
/// and angular velocity errors at each threshold, over a [`Span`] or a sum of them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    gt_samples: usize,
    est_samples: usize,
    n_v: [usize; THRESHOLDS],
    n_w: [usize; THRESHOLDS],
}

/// The counts of two spans together.
impl std::ops::Add for Counts {
    type Output = Self;

    fn add(mut self, other: Self) -> Self {
        self.gt_samples += other.gt_samples;
        self.est_samples += other.est_samples;
        for j in 0..THRESHOLDS {
            self.n_v[j] += other.n_v[j];
            self.n_w[j] += other.n_w[j];
        }
        self
    }
}

/// The counts of an aligned estimate against the ground truth over `span`.
pub fn count(gt: &impl PoseSource, est: &impl PoseSource, span: &Span) -> Counts {
    let mut c = Counts::default();
    walk(
        gt,
        Some(est),
        &span.grid,
        span.gap_max,
        span.ks.clone(),
        |(gv, gw), e| {
            c.gt_samples += 1;
            if let Some((ev, ew)) = e {
                c.est_samples += 1;
                let (e_v, e_w) = ((ev - gv).norm(), (ew - gw).norm());
                for j in 0..THRESHOLDS {
                    c.n_v[j] += usize::from(e_v <= threshold(j));
                    c.n_w[j] += usize::from(e_w <= threshold(j));
                }
            }
        },
    );
    c
}

/// R_p and R_r from the counts of a whole grid.
///
/// # Errors
/// [`Unscorable::NoVelocity`] when no grid index has a ground-truth velocity.
pub fn finish(counts: &Counts, dt: f64, gap_max: f64) -> Result<Robustness, Unscorable> {
    if counts.gt_samples == 0 {
        return Err(Unscorable::NoVelocity { dt, gap_max });
    }
    Ok(scores(
        counts.gt_samples,
        counts.est_samples,
        &counts.n_v,
        &counts.n_w,
    ))
}

/// Steps 6 to 8 from the counts: `|S_G|`, `|S_E|` and the inliers `n_j` of the linear and
/// angular velocity errors at each threshold (`gt_samples > 0`).
fn scores(
    gt_samples: usize,
    est_samples: usize,
    n_v: &[usize; THRESHOLDS],
    n_w: &[usize; THRESHOLDS],
) -> Robustness {
    let f1 = |n: &[usize; THRESHOLDS]| -> Vec<f64> {
        n.iter()
            .map(|&n| {
                if n == 0 {
                    0.0
                } else {
                    2.0 * n as f64 / (est_samples + gt_samples) as f64
                }
            })
            .collect()
    };
    let (f1_v, f1_w) = (f1(n_v), f1(n_w));
    let integrate = |f: &[f64]| {
        f.iter()
            .enumerate()
            .map(|(j, v)| weight(j) * v)
            .sum::<f64>()
    };
    Robustness {
        r_p: integrate(&f1_v),
        r_r: integrate(&f1_w),
        gt_samples,
        est_samples,
        coverage: est_samples as f64 / gt_samples as f64,
        f1_v,
        f1_w,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// A synthetic trajectory given by functions of time.
    struct Synthetic {
        stamps: Vec<f64>,
        pos: fn(f64) -> Vector3<f64>,
        rot: fn(f64) -> UnitQuaternion<f64>,
        offset: Vector3<f64>,
    }

    impl PoseSource for Synthetic {
        fn stamps(&self) -> &[f64] {
            &self.stamps
        }
        fn pose(&self, i: usize) -> (Vector3<f64>, UnitQuaternion<f64>) {
            let t = self.stamps[i];
            ((self.pos)(t) + self.offset * t, (self.rot)(t))
        }
    }

    fn pos(t: f64) -> Vector3<f64> {
        Vector3::new(t.sin() * 2.0, t * 0.5, (t * 0.3).cos())
    }
    fn rot(t: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_euler_angles(0.1 * t.sin(), 0.05 * t, 0.3 * t)
    }
    fn traj(stamps: Vec<f64>, offset: Vector3<f64>) -> Synthetic {
        Synthetic {
            stamps,
            pos,
            rot,
            offset,
        }
    }
    fn stamps(n: usize, step: f64) -> Vec<f64> {
        (0..n).map(|i| i as f64 * step).collect()
    }

    #[test]
    fn an_estimate_equal_to_the_ground_truth_scores_one_minus_e_to_the_minus_ten() {
        let gt = traj(stamps(1001, 0.01), Vector3::zeros());
        let r = robustness(&gt, &gt, 0.2, 1.0).expect("gt has velocities");
        let best = 1.0 - (-10.0f64).exp();
        assert_relative_eq!(r.r_p, best, max_relative = 1e-12);
        assert_relative_eq!(r.r_r, best, max_relative = 1e-12);
        // 10 s at 0.2 s: K = 50, velocities at k = 1..49.
        assert_eq!((r.gt_samples, r.est_samples, r.coverage), (49, 49, 1.0));
    }

    #[test]
    fn an_estimate_covering_the_first_half_scores_at_most_two_thirds() {
        let gt = traj(stamps(1001, 0.01), Vector3::zeros());
        let est = traj(stamps(501, 0.01), Vector3::zeros());
        let r = robustness(&gt, &est, 0.2, 1.0).expect("gt has velocities");
        assert!(r.r_p <= 2.0 / 3.0 && r.r_r <= 2.0 / 3.0, "{r:?}");
        assert_eq!(
            (r.gt_samples, r.est_samples),
            (49, 24),
            "velocities at k = 1..=24 of 1..=49"
        );
        // Orientation is still exact where present: F1 = 2 n / (|S_E| + |S_G|) at every threshold.
        let f1 = 2.0 * r.est_samples as f64 / (r.est_samples + r.gt_samples) as f64;
        assert_relative_eq!(r.r_r, f1 * (1.0 - (-10.0f64).exp()), max_relative = 1e-12);
    }

    #[test]
    fn a_constant_velocity_offset_of_0_12_fails_only_the_first_threshold() {
        let gt = traj(stamps(1001, 0.01), Vector3::zeros());
        let est = traj(stamps(1001, 0.01), Vector3::new(0.12, 0.0, 0.0));
        let r = robustness(&gt, &est, 0.2, 1.0).expect("gt has velocities");
        // e_v = 0.12 for every sample: F1_0 = 0 (T_0 = 0.05), F1_j = 1 for j >= 1 (T_1 = 0.15).
        let expected: f64 = (1..10).map(weight).sum();
        assert_relative_eq!(
            expected,
            (-1.0f64).exp() - (-10.0f64).exp(),
            max_relative = 1e-12
        );
        assert_relative_eq!(r.r_p, expected, max_relative = 1e-12);
        assert_eq!(r.f1_v[0], 0.0);
        assert_relative_eq!(r.r_r, 1.0 - (-10.0f64).exp(), max_relative = 1e-12);
    }

    #[test]
    fn gaps_longer_than_gap_max_remove_the_grid_samples_inside_them() {
        let gt = traj(stamps(1001, 0.01), Vector3::zeros());
        // Estimate missing (3.055, 4.555): a 1.5 s gap. Grid points 3.2 .. 4.4 (k = 16..=22)
        // are missing, and the velocities at k = 15 and k = 23 lack a neighbour: 9 fewer.
        let est_stamps: Vec<f64> = stamps(1001, 0.01)
            .into_iter()
            .filter(|t| !(*t > 3.055 && *t < 4.555))
            .collect();
        let est = traj(est_stamps, Vector3::zeros());
        let r = robustness(&gt, &est, 0.2, 1.0).expect("gt has velocities");
        assert_eq!(r.gt_samples, 49);
        assert_eq!(r.est_samples, 49 - 9);
        // Bridged when gap_max allows it.
        let r2 = robustness(&gt, &est, 0.2, 2.0).expect("gt has velocities");
        assert_eq!(r2.est_samples, 49);
    }

    #[test]
    fn angular_velocity_is_in_the_body_frame_so_a_rotated_world_changes_nothing() {
        struct Rotated(Synthetic, UnitQuaternion<f64>);
        impl PoseSource for Rotated {
            fn stamps(&self) -> &[f64] {
                self.0.stamps()
            }
            fn pose(&self, i: usize) -> (Vector3<f64>, UnitQuaternion<f64>) {
                let (p, q) = self.0.pose(i);
                (self.1 * p + Vector3::new(5.0, -1.0, 2.0), self.1 * q)
            }
        }
        let gt = traj(stamps(1001, 0.01), Vector3::zeros());
        let moved = Rotated(
            traj(stamps(1001, 0.01), Vector3::zeros()),
            UnitQuaternion::from_euler_angles(0.5, 1.0, -2.0),
        );
        let r = robustness(&gt, &moved, 0.2, 1.0).expect("gt has velocities");
        assert_relative_eq!(r.r_r, 1.0 - (-10.0f64).exp(), max_relative = 1e-12);
        assert!(
            r.r_p < 0.5,
            "linear velocity is in the world frame: {}",
            r.r_p
        );
    }

    /// The knot velocity of three samples, computing both logs.
    fn knot(
        a: &(Vector3<f64>, UnitQuaternion<f64>),
        b: &(Vector3<f64>, UnitQuaternion<f64>),
        c: &(Vector3<f64>, UnitQuaternion<f64>),
        dt: f64,
    ) -> Velocity {
        knot_of(&a.0, &c.0, &step_log(a, b), &step_log(b, c), dt)
    }

    /// The velocity of a window of three samples, when all three exist.
    fn window_velocity(w: &[Sample; 3], dt: f64) -> Option<Velocity> {
        match w {
            [Some(a), Some(b), Some(c)] => Some(knot(a, b, c, dt)),
            _ => None,
        }
    }

    #[test]
    fn knot_velocity_of_a_constant_rotation_rate_is_that_rate() {
        let s = |k: usize| {
            (
                Vector3::new(k as f64, 0.0, 0.0),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.1 * k as f64),
            )
        };
        let (lin, ang) = knot(&s(0), &s(1), &s(2), 0.2);
        assert_relative_eq!(lin, Vector3::new(5.0, 0.0, 0.0), epsilon = 1e-12);
        assert_relative_eq!(ang, Vector3::new(0.0, 0.0, 0.5), epsilon = 1e-12);
    }

    /// SPEC 3.6 written out the plain way: every grid point resampled into a vector, then
    /// every velocity, then the errors. The streaming walk must give the same bits.
    fn reference(
        gt: &impl PoseSource,
        est: &impl PoseSource,
        dt: f64,
        gap_max: f64,
    ) -> Option<Robustness> {
        fn resample(src: &impl PoseSource, grid: &Grid, gap_max: f64) -> Vec<Sample> {
            let s = src.stamps();
            (0..=grid.k_max)
                .map(|k| {
                    let tau = grid.tau(k);
                    let j = s.partition_point(|&t| t <= tau);
                    if j == 0 {
                        return None;
                    }
                    let i = s.partition_point(|&t| t < s[j - 1]);
                    if s[i] == tau {
                        Some(src.pose(i))
                    } else if j < s.len() && s[j] - s[i] <= gap_max {
                        let a = (tau - s[i]) / (s[j] - s[i]);
                        let ((p0, q0), (p1, q1)) = (src.pose(i), src.pose(j));
                        Some((p0 + (p1 - p0) * a, so3::slerp(&q0, &q1, a)))
                    } else {
                        None
                    }
                })
                .collect()
        }
        fn velocities(x: &[Sample], dt: f64) -> Vec<Option<Velocity>> {
            (0..x.len())
                .map(|k| {
                    if k == 0 || k + 1 >= x.len() {
                        return None;
                    }
                    window_velocity(&[x[k - 1], x[k], x[k + 1]], dt)
                })
                .collect()
        }
        let grid = Grid::over(gt.stamps(), dt)?;
        let vg = velocities(&resample(gt, &grid, gap_max), dt);
        let ve = velocities(&resample(est, &grid, gap_max), dt);
        let (mut ev, mut ew, mut gt_samples) = (Vec::new(), Vec::new(), 0);
        for (g, e) in vg.iter().zip(&ve) {
            if let Some((gv, gw)) = g {
                gt_samples += 1;
                if let Some((v, w)) = e {
                    ev.push((v - gv).norm());
                    ew.push((w - gw).norm());
                }
            }
        }
        if gt_samples == 0 {
            return None;
        }
        // Steps 6 to 8 are shared ([`scores`]; the known answers above check them): only
        // the walk is what this reference re-derives.
        let inliers = |errors: &[f64]| -> [usize; THRESHOLDS] {
            std::array::from_fn(|j| errors.iter().filter(|&&e| e <= threshold(j)).count())
        };
        Some(scores(gt_samples, ev.len(), &inliers(&ev), &inliers(&ew)))
    }

    /// Stamps with gaps of every kind: short steps, exact grid hits, duplicates, gaps just
    /// below and above `gap_max`, and long holes.
    fn ragged(seed: u64, n: usize, start: f64) -> Vec<f64> {
        let mut x = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let mut t = start;
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            out.push(t);
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            t += match (x >> 33) % 10 {
                0 => 0.0,
                1 => 0.2,
                2 => 0.999,
                3 => 1.001,
                4 => 7.3,
                5 => 1.0,
                _ => 0.01 + ((x >> 40) % 100) as f64 * 0.003,
            };
        }
        out
    }

    #[test]
    fn the_streaming_walk_matches_the_plain_resampling_bit_for_bit_whole_or_in_spans() {
        for seed in 0..40u64 {
            let gt = traj(ragged(seed, 400, 0.0), Vector3::zeros());
            let est = traj(
                ragged(seed + 1000, 300, 0.37 * seed as f64),
                Vector3::new(0.02, 0.0, -0.01),
            );
            for (dt, gap_max) in [(0.2, 1.0), (0.05, 0.5), (0.3, 2.0)] {
                let expected = reference(&gt, &est, dt, gap_max);
                let got = robustness(&gt, &est, dt, gap_max).ok();
                assert_eq!(got, expected, "seed {seed}, dt {dt}, gap_max {gap_max}");
                assert_eq!(
                    gt_velocity_samples(&gt, dt, gap_max).ok(),
                    expected.as_ref().map(|r| r.gt_samples)
                );
                // The grid cut into spans (starting anywhere: in holes, on duplicates, on
                // exact hits) counts what one walk counts.
                let whole = spans(&gt, dt, gap_max, 1).expect("a grid");
                assert_eq!(whole.len(), 1);
                let one = count(&gt, &est, &whole[0]);
                assert_eq!(finish(&one, dt, gap_max).ok(), expected, "seed {seed}");
                for parts in [2, 3, 7, 50, 100_000] {
                    let cut = spans(&gt, dt, gap_max, parts).expect("a grid");
                    assert!(cut.windows(2).all(|w| w[0].ks.end == w[1].ks.start));
                    assert_eq!(cut.last().map(|s| s.ks.end), Some(whole[0].ks.end));
                    let sum = cut
                        .iter()
                        .map(|span| count(&gt, &est, span))
                        .fold(Counts::default(), std::ops::Add::add);
                    assert_eq!(sum, one, "seed {seed}, dt {dt}, {parts} spans");
                }
            }
        }
    }

    #[test]
    fn a_ground_truth_spanning_months_is_scored_without_visiting_its_holes() {
        // Three bursts of 2 s, 2^22 s (48 days) apart, all binary-exact: 33.5 million grid
        // points, of which 3 x 9 hold samples and 3 x 7 a velocity.
        let mut st = Vec::new();
        for burst in 0..3 {
            st.extend((0..=16).map(|i| f64::from(burst) * 4_194_304.0 + f64::from(i) * 0.125));
        }
        let gt = traj(st, Vector3::zeros());
        let r = robustness(&gt, &gt, 0.25, 1.0).expect("scored");
        assert_eq!((r.gt_samples, r.est_samples), (21, 21));
        assert_eq!(gt_velocity_samples(&gt, 0.25, 1.0), Ok(21));
        // A grid whose bridged spans hold more than MAX_VISITED points is refused up front.
        let dense = traj(stamps(3, 0.9), Vector3::zeros());
        assert_eq!(
            robustness(&dense, &dense, 1e-8, 1.0),
            Err(Unscorable::TooLarge { dt: 1e-8 })
        );
    }
}
