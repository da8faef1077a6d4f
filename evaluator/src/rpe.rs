//! Relative pose error (SPEC 3.5), as `evo_rpe` with its defaults (delta 1 frame over the
//! associated pairs): `E = (Q_i^-1 Q_{i+1})^-1 (P_i^-1 P_{i+1})`.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::alignment::Alignment;
use crate::association::Pairs;
use crate::so3;
use crate::stats::Stats;
use crate::trajectory::Trajectory;

/// `p1^-1 p2` for poses given as (rotation, translation), with evo's `se3_inverse` (`R^T`,
/// which KITTI's slightly non-orthonormal matrices make differ from the true inverse).
fn relative(
    r1: &Matrix3<f64>,
    t1: &Vector3<f64>,
    r2: &Matrix3<f64>,
    t2: &Vector3<f64>,
) -> (Matrix3<f64>, Vector3<f64>) {
    let r1t = r1.transpose();
    (r1t * r2, r1t * t2 - r1t * t1)
}

type QuatPose = (UnitQuaternion<f64>, Vector3<f64>);
type MatPose = (Matrix3<f64>, Vector3<f64>);

/// Which part of the RPE to compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// `|trans(E)|`, metres.
    Translation,
    /// The rotation angle of `E`, degrees.
    Rotation,
}

/// Statistics of one part of the RPE over consecutive pairs. `buf` is scratch space of at
/// least `pairs.len() - 1` values.
///
/// # Panics
/// When `buf` is shorter, or there are fewer than 2 pairs.
pub fn rpe(
    gt: &Trajectory,
    est: &Trajectory,
    pairs: &Pairs,
    a: &Alignment,
    part: Part,
    buf: &mut [f64],
) -> Stats {
    let mut n = 0;
    let mut put = |x: f64| {
        buf[n] = x;
        n += 1;
    };
    let (gp, ep) = (gt.poses(), est.poses());
    if gp.has_quaternions() && ep.has_quaternions() {
        // Orientations are orthonormal to the last bit here, so quaternions give evo's numbers:
        // E's translation is R_Qrel^T (t_Prel - t_Qrel), of norm |t_Prel - t_Qrel|, and the
        // rigid part of the alignment cancels in P_i^-1 P_{i+1}; only its scale remains.
        let mut prev: Option<(QuatPose, QuatPose)> = None;
        for (e, g) in pairs.iter() {
            let (qg, tg) = (gp.unit_quaternion(g), gp.position(g));
            let (qe, te) = (ep.unit_quaternion(e), ep.position(e));
            if let Some(((qg0, tg0), (qe0, te0))) = prev {
                put(match part {
                    Part::Translation => {
                        let qt = qg0.inverse_transform_vector(&(tg - tg0));
                        let pt = qe0.inverse_transform_vector(&(te - te0)) * a.scale;
                        (pt - qt).norm()
                    }
                    Part::Rotation => {
                        let qr = qg0.inverse() * qg;
                        let pr = qe0.inverse() * qe;
                        so3::rad2deg(so3::quaternion_angle(&(qr.inverse() * pr)))
                    }
                });
            }
            prev = Some(((qg, tg), (qe, te)));
        }
        return Stats::of(&mut buf[..n]);
    }
    let pose_gt = |g: usize| (gp.rotation_matrix(g), gp.position(g));
    let pose_est = |e: usize| {
        (
            a.rotation_matrix(&ep.rotation_matrix(e)),
            a.position(&ep.position(e)),
        )
    };
    let mut prev: Option<(MatPose, MatPose)> = None;
    for (e, g) in pairs.iter() {
        let (q1, p1) = (pose_gt(g), pose_est(e));
        if let Some((q0, p0)) = prev {
            let (qr, qt) = relative(&q0.0, &q0.1, &q1.0, &q1.1);
            let (pr, pt) = relative(&p0.0, &p0.1, &p1.0, &p1.1);
            let (er, et) = relative(&qr, &qt, &pr, &pt);
            put(match part {
                Part::Translation => et.norm(),
                Part::Rotation => so3::rad2deg(so3::rotation_angle(&er)),
            });
        }
        prev = Some((q1, p1));
    }
    Stats::of(&mut buf[..n])
}
