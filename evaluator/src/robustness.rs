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
/// Largest grid accepted (samples); a longer ground truth is refused with a warning.
pub const MAX_GRID: usize = 50_000_000;

/// Threshold `T_j = 0.05 + 0.1 j` (m/s for linear, rad/s for angular velocity errors).
pub fn threshold(j: usize) -> f64 {
    0.05 + 0.1 * j as f64
}

/// Weight of threshold `j`: the width of its bin on the `exp(-10 T)` axis.
pub fn weight(j: usize) -> f64 {
    let t = threshold(j);
    (-10.0 * (t - 0.05)).exp() - (-10.0 * (t + 0.05)).exp()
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

/// A trajectory as the robustness computation sees it: stamps (seconds, non-decreasing),
/// and a pose accessor giving the position (metres) and orientation of pose `i`.
pub trait PoseSource {
    fn stamps(&self) -> &[f64];
    fn pose(&self, i: usize) -> (Vector3<f64>, UnitQuaternion<f64>);
}

type Sample = Option<(Vector3<f64>, UnitQuaternion<f64>)>;

/// The grid `tau_k = t0 + k dt`, `k = 0..=K`, `K = floor((t_last - t0) / dt)`.
#[derive(Debug, Clone, Copy)]
pub struct Grid {
    pub t0: f64,
    pub dt: f64,
    pub k_max: usize,
}

impl Grid {
    /// The grid over a ground truth's span, or `None` when it would exceed [`MAX_GRID`].
    pub fn over(gt_stamps: &[f64], dt: f64) -> Option<Self> {
        let (t0, t1) = (*gt_stamps.first()?, *gt_stamps.last()?);
        let k = ((t1 - t0) / dt).floor();
        if !(k.is_finite() && k >= 0.0 && k < MAX_GRID as f64) {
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
}

/// Resamples `src` on the grid (steps 1 and 3 of SPEC 3.6): duplicate stamps keep their first
/// pose; a grid point takes the pose at its stamp, or interpolates between the last pose
/// before it and the next when they are at most `gap_max` apart, or is missing.
pub fn resample(src: &impl PoseSource, grid: &Grid, gap_max: f64) -> Vec<Sample> {
    let s = src.stamps();
    let mut out = Vec::with_capacity(grid.k_max + 1);
    // `j` = number of stamps <= tau; `run` = first index of the run of equal stamps ending at j-1.
    let (mut j, mut run) = (0usize, 0usize);
    for k in 0..=grid.k_max {
        let tau = grid.tau(k);
        while j < s.len() && s[j] <= tau {
            if j == 0 || s[j] != s[j - 1] {
                run = j;
            }
            j += 1;
        }
        if j == 0 {
            out.push(None);
            continue;
        }
        let i = run;
        let ti = s[i];
        if ti == tau {
            out.push(Some(src.pose(i)));
        } else if j < s.len() && s[j] - ti <= gap_max {
            let a = (tau - ti) / (s[j] - ti);
            let (p0, q0) = src.pose(i);
            let (p1, q1) = src.pose(j);
            out.push(Some((p0 + (p1 - p0) * a, so3::slerp(&q0, &q1, a))));
        } else {
            out.push(None);
        }
    }
    out
}

/// Knot velocities (step 4): linear (world frame) and angular (body frame) at each grid index
/// `1..K-1` whose three neighbouring samples exist.
pub fn velocities(samples: &[Sample], dt: f64) -> Vec<Option<(Vector3<f64>, Vector3<f64>)>> {
    let mut out = vec![None; samples.len()];
    for k in 1..samples.len().saturating_sub(1) {
        if let (Some(a), Some(b), Some(c)) = (samples[k - 1], samples[k], samples[k + 1]) {
            let v = (c.0 - a.0) / (2.0 * dt);
            let d_minus = so3::log(&(a.1.inverse() * b.1));
            let d_plus = so3::log(&(b.1.inverse() * c.1));
            let w = (so3::exp(&(-d_plus / 6.0)) * d_minus + d_plus) / (2.0 * dt);
            out[k] = Some((v, w));
        }
    }
    out
}

/// Computes R_p and R_r of an aligned estimate against the ground truth; `None` when the
/// ground truth has no velocity sample or its grid is too large.
pub fn robustness(
    gt: &impl PoseSource,
    est: &impl PoseSource,
    dt: f64,
    gap_max: f64,
) -> Option<Robustness> {
    let grid = Grid::over(gt.stamps(), dt)?;
    let vg = velocities(&resample(gt, &grid, gap_max), dt);
    let ve = velocities(&resample(est, &grid, gap_max), dt);
    let mut gt_samples = 0usize;
    let (mut ev, mut ew) = (Vec::new(), Vec::new());
    for (g, e) in vg.iter().zip(&ve) {
        if let Some((gv, gw)) = g {
            gt_samples += 1;
            if let Some((evv, eww)) = e {
                ev.push((evv - gv).norm());
                ew.push((eww - gw).norm());
            }
        }
    }
    if gt_samples == 0 {
        return None;
    }
    let est_samples = ev.len();
    let f1 = |errors: &[f64]| -> Vec<f64> {
        (0..THRESHOLDS)
            .map(|j| {
                let t = threshold(j);
                let n = errors.iter().filter(|&&e| e <= t).count();
                if n == 0 {
                    0.0
                } else {
                    2.0 * n as f64 / (est_samples + gt_samples) as f64
                }
            })
            .collect()
    };
    let (f1_v, f1_w) = (f1(&ev), f1(&ew));
    let integrate = |f: &[f64]| {
        f.iter()
            .enumerate()
            .map(|(j, v)| weight(j) * v)
            .sum::<f64>()
    };
    Some(Robustness {
        r_p: integrate(&f1_v),
        r_r: integrate(&f1_w),
        gt_samples,
        est_samples,
        coverage: est_samples as f64 / gt_samples as f64,
        f1_v,
        f1_w,
    })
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

    #[test]
    fn knot_velocity_of_a_constant_rotation_rate_is_that_rate() {
        let samples: Vec<Sample> = (0..3)
            .map(|k| {
                Some((
                    Vector3::new(k as f64, 0.0, 0.0),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.1 * k as f64),
                ))
            })
            .collect();
        let v = velocities(&samples, 0.2);
        let (lin, ang) = v[1].expect("middle knot");
        assert_relative_eq!(lin, Vector3::new(5.0, 0.0, 0.0), epsilon = 1e-12);
        assert_relative_eq!(ang, Vector3::new(0.0, 0.0, 0.5), epsilon = 1e-12);
    }
}
