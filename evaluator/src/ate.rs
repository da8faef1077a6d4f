//! Absolute trajectory error (SPEC 3.4), as `evo_ape` with `-r trans_part` and `-r angle_deg`.

use crate::alignment::Alignment;
use crate::association::Pairs;
use crate::so3;
use crate::stats::Stats;
use crate::trajectory::Trajectory;

/// Translation errors `|p'_est - p_gt|` (metres) over the pairs. `buf` is scratch space of
/// at least `pairs.len()` values.
///
/// # Panics
/// When `buf` is shorter, or there are no pairs.
pub fn ate_translation(
    gt: &Trajectory,
    est: &Trajectory,
    pairs: &Pairs,
    a: &Alignment,
    buf: &mut [f64],
) -> Stats {
    let (gp, ep) = (gt.positions(), est.positions());
    stats_over(pairs, buf, |e, g| (a.position(&ep[e]) - gp[g]).norm())
}

/// Rotation errors, the angle of `R'_est^T R_gt` (degrees), over the pairs; `buf` as for
/// [`ate_translation`].
///
/// # Panics
/// As [`ate_translation`].
pub fn ate_rotation(
    gt: &Trajectory,
    est: &Trajectory,
    pairs: &Pairs,
    a: &Alignment,
    buf: &mut [f64],
) -> Stats {
    let (gp, ep) = (gt.poses(), est.poses());
    if gp.has_quaternions() && ep.has_quaternions() {
        stats_over(pairs, buf, |e, g| {
            let delta = a.quaternion(&ep.unit_quaternion(e)).inverse() * gp.unit_quaternion(g);
            so3::rad2deg(so3::quaternion_angle(&delta))
        })
    } else {
        stats_over(pairs, buf, |e, g| {
            let r_est = a.rotation_matrix(&ep.rotation_matrix(e));
            let delta = r_est.transpose() * gp.rotation_matrix(g);
            so3::rad2deg(so3::rotation_angle(&delta))
        })
    }
}

/// The statistics of `error(est_index, gt_index)` over the pairs, written into `buf` first.
fn stats_over(pairs: &Pairs, buf: &mut [f64], error: impl Fn(usize, usize) -> f64) -> Stats {
    let buf = &mut buf[..pairs.len()];
    for (slot, (e, g)) in buf.iter_mut().zip(pairs.iter()) {
        *slot = error(e, g);
    }
    Stats::of(buf)
}
