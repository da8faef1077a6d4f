//! Relative pose error (SPEC 3.5), as `evo_rpe` with its defaults (delta 1 frame over the
//! associated pairs): `E = (Q_i^-1 Q_{i+1})^-1 (P_i^-1 P_{i+1})`.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::alignment::{AlignMode, Alignment};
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

/// Whether [`rpe`] of `part` reads the alignment of mode `mode`: for quaternion orientations
/// the rigid part of an alignment cancels in `P_i^-1 P_{i+1}`, so the rotation part never
/// reads it and the translation part reads only its scale (1 unless `Sim3`). The scoring
/// starts such a part before the alignment is computed, with [`Alignment::identity`].
pub fn reads_alignment(gt: &Trajectory, est: &Trajectory, part: Part, mode: AlignMode) -> bool {
    let quaternions = gt.poses().has_quaternions() && est.poses().has_quaternions();
    !quaternions || (part == Part::Translation && mode == AlignMode::Sim3)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alignment::align;
    use crate::trajectory::Rotations;

    fn pose_pair() -> (Trajectory, Trajectory) {
        let stamps: Vec<f64> = (0..200).map(|i| f64::from(i) * 0.05).collect();
        let gt_p: Vec<Vector3<f64>> = stamps
            .iter()
            .map(|t| Vector3::new(t.sin() * 2.0, t * 0.4, (t * 0.7).cos()))
            .collect();
        let gt_q: Vec<UnitQuaternion<f64>> = stamps
            .iter()
            .map(|t| UnitQuaternion::from_euler_angles(0.1 * t.sin(), 0.05 * t, 0.3 * t))
            .collect();
        // The estimate: the ground truth moved rigidly, scaled, with a wobble of its own.
        let m = UnitQuaternion::from_euler_angles(0.4, -0.2, 1.1);
        let est_p = gt_p
            .iter()
            .enumerate()
            .map(|(i, p)| m * p * 0.8 + Vector3::new(3.0, -1.0, 0.5 + 0.01 * (i % 5) as f64))
            .collect();
        let est_q = gt_q
            .iter()
            .enumerate()
            .map(|(i, q)| {
                m * q * UnitQuaternion::from_euler_angles(0.002 * (i % 3) as f64, 0.0, 0.0)
            })
            .collect();
        let quats = |q: Vec<UnitQuaternion<f64>>| {
            Rotations::Quaternions(q.iter().map(|q| [q.w, q.i, q.j, q.k]).collect())
        };
        (
            Trajectory::new(Some(stamps.clone()), gt_p, quats(gt_q)),
            Trajectory::new(Some(stamps), est_p, quats(est_q)),
        )
    }

    #[test]
    fn the_parts_said_not_to_read_the_alignment_are_the_same_without_it() {
        let (gt, est) = pose_pair();
        let pairs = Pairs::by_index(gt.len());
        let mut buf = vec![0.0; pairs.len()];
        for mode in [AlignMode::None, AlignMode::Se3, AlignMode::Sim3] {
            let a = align(&gt, &est, &pairs, mode).expect("aligns");
            for part in [Part::Rotation, Part::Translation] {
                let with = rpe(&gt, &est, &pairs, &a, part, &mut buf);
                let without = rpe(&gt, &est, &pairs, &Alignment::identity(), part, &mut buf);
                if reads_alignment(&gt, &est, part, mode) {
                    assert_eq!((part, mode), (Part::Translation, AlignMode::Sim3));
                    assert_ne!(with, without, "Sim3's scale changes the RPE translation");
                } else {
                    assert_eq!(with, without, "{part:?} with {mode:?}");
                }
            }
        }
        // Rotation matrices (KITTI) are read through the whole alignment.
        let kitti = Trajectory::new(
            None,
            gt.positions().to_vec(),
            Rotations::Matrices((0..gt.len()).map(|i| gt.rotation_matrix(i)).collect()),
        );
        assert!(reads_alignment(
            &kitti,
            &est,
            Part::Rotation,
            AlignMode::Se3
        ));
    }
}
