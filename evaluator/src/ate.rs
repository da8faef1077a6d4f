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
    let buf = &mut buf[..pairs.len()];
    let (gp, ep) = (gt.positions(), est.positions());
    for (slot, (e, g)) in buf.iter_mut().zip(pairs.iter()) {
        *slot = (a.position(&ep[e]) - gp[g]).norm();
    }
    Stats::of(buf)
}

/// Rotation errors, the angle of `R'_est^T R_gt` (degrees), over the pairs. `buf` is scratch
/// space of at least `pairs.len()` values.
///
/// # Panics
/// When `buf` is shorter, or there are no pairs.
pub fn ate_rotation(
    gt: &Trajectory,
    est: &Trajectory,
    pairs: &Pairs,
    a: &Alignment,
    buf: &mut [f64],
) -> Stats {
    let buf = &mut buf[..pairs.len()];
    let (gp, ep) = (gt.poses(), est.poses());
    let slots = buf.iter_mut().zip(pairs.iter());
    if gp.has_quaternions() && ep.has_quaternions() {
        for (slot, (e, g)) in slots {
            let delta = a.quaternion(&ep.unit_quaternion(e)).inverse() * gp.unit_quaternion(g);
            *slot = so3::rad2deg(so3::quaternion_angle(&delta));
        }
    } else {
        for (slot, (e, g)) in slots {
            let r_est = a.rotation_matrix(&ep.rotation_matrix(e));
            let delta = r_est.transpose() * gp.rotation_matrix(g);
            *slot = so3::rad2deg(so3::rotation_angle(&delta));
        }
    }
    Stats::of(buf)
}
