//! Property tests: parser round trip, no NaN or panic on finite input, alignment recovery.

use nalgebra::{UnitQuaternion, Vector3};
use proptest::prelude::*;

use crate::alignment::{AlignMode, align};
use crate::association::Pairs;
use crate::formats::{Format, parse_reader};
use crate::params::Params;
use crate::report::evaluate;
use crate::trajectory::{Rotations, Trajectory};

fn pose() -> impl Strategy<Value = (f64, [f64; 3], [f64; 4])> {
    (
        0.0..1e4f64,
        prop::array::uniform3(-1e3..1e3f64),
        prop::array::uniform4(-1.0..1.0f64).prop_filter("non-zero quaternion", |q| {
            q.iter().map(|v| v * v).sum::<f64>() > 1e-3
        }),
    )
}

fn sorted(mut poses: Vec<(f64, [f64; 3], [f64; 4])>) -> Vec<(f64, [f64; 3], [f64; 4])> {
    poses.sort_by(|a, b| a.0.total_cmp(&b.0));
    poses
}

proptest! {
    #[test]
    fn tum_text_round_trips_bit_for_bit(poses in prop::collection::vec(pose(), 1..40).prop_map(sorted)) {
        let text: String = poses.iter().map(|(t, p, q)| format!("{t:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?}\n", p[0], p[1], p[2], q[1], q[2], q[3], q[0])).collect();
        let parsed = parse_reader("est.txt", text.as_bytes(), Format::Auto, 1000).expect("valid text");
        prop_assert_eq!(parsed.format, Format::Tum);
        let traj = parsed.trajectory;
        prop_assert_eq!(traj.len(), poses.len());
        for (i, (t, p, q)) in poses.iter().enumerate() {
            prop_assert_eq!(traj.stamps().expect("stamps")[i].to_bits(), t.to_bits());
            prop_assert_eq!(traj.positions()[i], Vector3::from(*p));
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            let back = traj.unit_quaternion(i);
            let dot = (back.w * q[0] + back.i * q[1] + back.j * q[2] + back.k * q[3]) / n;
            prop_assert!((dot.abs() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn any_line_of_bytes_gives_a_result_or_an_error_never_a_panic(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let _ = parse_reader("x.txt", &bytes[..], Format::Auto, 100);
        let _ = parse_reader("x.csv", &bytes[..], Format::Euroc, 100);
        let _ = parse_reader("x.txt", &bytes[..], Format::Kitti, 100);
    }

    #[test]
    fn finite_input_never_yields_nan(gt in prop::collection::vec(pose(), 3..60).prop_map(sorted), est in prop::collection::vec(pose(), 3..60).prop_map(sorted), align_mode in prop_oneof![Just(AlignMode::Se3), Just(AlignMode::Sim3), Just(AlignMode::None)]) {
        let build = |poses: &[(f64, [f64; 3], [f64; 4])]| Trajectory::new(
            Some(poses.iter().map(|p| p.0).collect()),
            poses.iter().map(|p| Vector3::from(p.1)).collect(),
            Rotations::Quaternions(poses.iter().map(|p| p.2).collect()),
        );
        let params = Params { align: align_mode, max_diff: 1e4, ..Params::default() };
        if let Ok(r) = evaluate(&build(&gt), &build(&est), &params) {
            for s in [r.ate, r.ate_rot_deg, r.rpe_trans, r.rpe_rot_deg] {
                for v in [s.rmse, s.mean, s.median, s.std, s.min, s.max, s.sse] {
                    prop_assert!(v.is_finite(), "{:?}", s);
                }
            }
            if let Some(rb) = r.robustness {
                prop_assert!(rb.r_p().is_finite() && rb.r_r().is_finite());
                prop_assert!((0.0..=1.0).contains(&rb.r_p()) && (0.0..=1.0).contains(&rb.r_r()));
            }
        }
    }

    #[test]
    fn alignment_of_a_transformed_copy_recovers_the_transform(
        points in prop::collection::vec(prop::array::uniform3(-50.0..50.0f64), 6..50),
        angles in prop::array::uniform3(-3.0..3.0f64),
        shift in prop::array::uniform3(-100.0..100.0f64),
        scale in 0.1..10.0f64,
    ) {
        let gt: Vec<Vector3<f64>> = points.iter().map(|p| Vector3::from(*p)).collect();
        let rot = UnitQuaternion::from_euler_angles(angles[0], angles[1], angles[2]);
        let est: Vec<Vector3<f64>> = gt.iter().map(|p| rot.inverse() * (p - Vector3::from(shift)) / scale).collect();
        let traj = |ps: &[Vector3<f64>]| Trajectory::new(None, ps.to_vec(), Rotations::Quaternions(std::iter::repeat_n([1.0, 0.0, 0.0, 0.0], ps.len()).collect()));
        let Ok(a) = align(&traj(&gt), &traj(&est), &Pairs::by_index(gt.len()), AlignMode::Sim3) else {
            // Nearly collinear random points may be refused; that is an answer, not a failure.
            return Ok(());
        };
        prop_assert!((a.scale - scale).abs() <= 1e-6 * scale);
        for (e, g) in est.iter().zip(&gt) {
            prop_assert!((a.position(e) - g).norm() <= 1e-6 * (1.0 + g.norm()));
        }
    }
}
