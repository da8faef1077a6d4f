//! Absolute trajectory error (SPEC 3.4), as `evo_ape` with `-r trans_part` and `-r angle_deg`.

use crate::alignment::Alignment;
use crate::association::Pairs;
use crate::so3;
use crate::stats::Stats;
use crate::trajectory::{Rotations, Trajectory};

/// Translation errors `|p'_est - p_gt|` (metres) over the pairs. `buf` is reused scratch
/// space.
pub fn ate_translation(
    gt: &Trajectory,
    est: &Trajectory,
    pairs: &Pairs,
    a: &Alignment,
    buf: &mut Vec<f64>,
) -> Stats {
    buf.clear();
    let (gp, ep) = (gt.positions(), est.positions());
    buf.extend(
        pairs
            .iter()
            .map(|(e, g)| (a.position(&ep[e]) - gp[g]).norm()),
    );
    Stats::of(buf)
}

/// Rotation errors, the angle of `R'_est^T R_gt` (degrees), over the pairs. `buf` is reused
/// scratch space.
pub fn ate_rotation(
    gt: &Trajectory,
    est: &Trajectory,
    pairs: &Pairs,
    a: &Alignment,
    buf: &mut Vec<f64>,
) -> Stats {
    buf.clear();
    if let (Rotations::Quaternions(_), Rotations::Quaternions(_)) =
        (gt.rotations(), est.rotations())
    {
        buf.extend(pairs.iter().map(|(e, g)| {
            let delta = a.quaternion(&est.unit_quaternion(e)).inverse() * gt.unit_quaternion(g);
            so3::rad2deg(so3::quaternion_angle(&delta))
        }));
    } else {
        buf.extend(pairs.iter().map(|(e, g)| {
            let r_est = a.rotation_matrix(&est.rotation_matrix(e));
            let delta = r_est.transpose() * gt.rotation_matrix(g);
            so3::rad2deg(so3::rotation_angle(&delta))
        }));
    }
    Stats::of(buf)
}
