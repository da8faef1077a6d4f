//! Rotation helpers that follow evo (and the scipy it calls) operation by operation, so that
//! angles agree with evo to the last digits even for the slightly non-orthonormal rotation
//! matrices of KITTI files.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

/// `4 * f64::EPSILON`, the threshold of evo's `transformations.quaternion_matrix`.
const QUAT_EPS: f64 = f64::EPSILON * 4.0;

/// Rotation matrix of a quaternion given as `[w, x, y, z]`, not necessarily of unit norm,
/// computed as evo's `transformations.quaternion_matrix` does (it scales by `sqrt(2 / |q|^2)`).
pub fn quaternion_matrix(q: [f64; 4]) -> Matrix3<f64> {
    let n = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    if n < QUAT_EPS {
        return Matrix3::identity();
    }
    let s = (2.0 / n).sqrt();
    let [w, x, y, z] = q.map(|v| v * s);
    Matrix3::new(
        1.0 - y * y - z * z,
        x * y - z * w,
        x * z + y * w,
        x * y + z * w,
        1.0 - x * x - z * z,
        y * z - x * w,
        x * z - y * w,
        y * z + x * w,
        1.0 - x * x - y * y,
    )
}

/// Unit quaternion of a rotation matrix as scipy's `Rotation.from_matrix` computes it: a
/// matrix that is not orthogonal (Gram matrix off the identity by more than `1e-12` absolute
/// plus `1e-5` relative) is first replaced by its orthogonal polar factor `U V^T`, then
/// Markley's method picks the best-conditioned of four formulas.
pub fn matrix_to_quaternion(m: &Matrix3<f64>) -> UnitQuaternion<f64> {
    let gram = m * m.transpose();
    let eye = Matrix3::<f64>::identity();
    let orthogonal = gram
        .iter()
        .zip(eye.iter())
        .all(|(a, b)| (a - b).abs() <= 1e-12 + 1e-5 * b.abs());
    let m = if orthogonal {
        *m
    } else {
        let svd = m.svd(true, true);
        match (svd.u, svd.v_t) {
            (Some(u), Some(v_t)) => u * v_t,
            _ => *m,
        }
    };
    let trace = m[(0, 0)] + m[(1, 1)] + m[(2, 2)];
    let decision = [m[(0, 0)], m[(1, 1)], m[(2, 2)], trace];
    let mut choice = 0;
    for (i, d) in decision.iter().enumerate() {
        if *d > decision[choice] {
            choice = i;
        }
    }
    // [x, y, z, w]
    let q = match choice {
        0 => [
            1.0 - trace + 2.0 * m[(0, 0)],
            m[(1, 0)] + m[(0, 1)],
            m[(2, 0)] + m[(0, 2)],
            m[(2, 1)] - m[(1, 2)],
        ],
        1 => [
            m[(1, 0)] + m[(0, 1)],
            1.0 - trace + 2.0 * m[(1, 1)],
            m[(2, 1)] + m[(1, 2)],
            m[(0, 2)] - m[(2, 0)],
        ],
        2 => [
            m[(2, 0)] + m[(0, 2)],
            m[(2, 1)] + m[(1, 2)],
            1.0 - trace + 2.0 * m[(2, 2)],
            m[(1, 0)] - m[(0, 1)],
        ],
        _ => [
            m[(2, 1)] - m[(1, 2)],
            m[(0, 2)] - m[(2, 0)],
            m[(1, 0)] - m[(0, 1)],
            1.0 + trace,
        ],
    };
    let norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    UnitQuaternion::new_unchecked(Quaternion::new(
        q[3] / norm,
        q[0] / norm,
        q[1] / norm,
        q[2] / norm,
    ))
}

/// Rotation angle in radians of a rotation matrix, as `norm(Rotation.from_matrix(m).as_rotvec())`.
pub fn rotation_angle(m: &Matrix3<f64>) -> f64 {
    let q = matrix_to_quaternion(m);
    let (mut w, mut v) = (q.w, q.imag());
    if w < 0.0 {
        w = -w;
        v = -v;
    }
    let vnorm = v.norm();
    let angle = 2.0 * vnorm.atan2(w);
    let scale = if angle <= 1e-3 {
        let a2 = angle * angle;
        2.0 + a2 / 12.0 + 7.0 * a2 * a2 / 2880.0
    } else {
        angle / (angle / 2.0).sin()
    };
    (v * scale).norm()
}

/// Rotation angle in radians of a unit quaternion, `2 atan2(|v|, |w|)`: the same angle as
/// [`rotation_angle`] of its matrix, without the round trip (used when both trajectories have
/// quaternion orientations, which are orthonormal to the last bit).
pub fn quaternion_angle(q: &UnitQuaternion<f64>) -> f64 {
    2.0 * q.imag().norm().atan2(q.w.abs())
}

/// Radians to degrees as numpy's `rad2deg`.
pub fn rad2deg(angle: f64) -> f64 {
    angle * (180.0 / std::f64::consts::PI)
}

/// Logarithm of a unit quaternion: the rotation vector (axis times angle, radians).
pub fn log(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    q.scaled_axis()
}

/// Exponential: the unit quaternion of a rotation vector.
pub fn exp(v: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*v)
}

/// Spherical linear interpolation from `q0` (a = 0) to `q1` (a = 1) along the shorter arc.
pub fn slerp(q0: &UnitQuaternion<f64>, q1: &UnitQuaternion<f64>, a: f64) -> UnitQuaternion<f64> {
    let q1 = if q0.coords.dot(&q1.coords) < 0.0 {
        UnitQuaternion::new_unchecked(-q1.into_inner())
    } else {
        *q1
    };
    let delta = q0.inverse() * q1;
    q0 * exp(&(log(&delta) * a))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn quaternion_matrix_and_back_agree() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let m = quaternion_matrix([q.w, q.i, q.j, q.k]);
        assert_relative_eq!(m, *q.to_rotation_matrix().matrix(), epsilon = 1e-14);
        let back = matrix_to_quaternion(&m);
        assert_relative_eq!(back.angle_to(&q), 0.0, epsilon = 1e-12);
    }

    #[test]
    fn rotation_angle_matches_the_axis_angle() {
        for angle in [0.0, 1e-8, 1e-4, 0.5, 3.0] {
            let q = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), angle);
            let m = *q.to_rotation_matrix().matrix();
            assert_relative_eq!(
                rotation_angle(&m),
                angle,
                max_relative = 1e-9,
                epsilon = 1e-15
            );
        }
    }

    #[test]
    fn quaternion_angle_equals_the_matrix_angle() {
        for angle in [1e-6, 0.01, 1.0, 3.1] {
            let q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), angle)
                * UnitQuaternion::from_euler_angles(0.0, 0.0, 0.0);
            let m = quaternion_matrix([q.w, q.i, q.j, q.k]);
            assert_relative_eq!(
                quaternion_angle(&q),
                rotation_angle(&m),
                max_relative = 1e-9
            );
        }
    }

    #[test]
    fn slerp_takes_the_shorter_arc() {
        let q0 = UnitQuaternion::identity();
        let q1 = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4);
        let flipped = UnitQuaternion::new_unchecked(-q1.into_inner());
        let mid = slerp(&q0, &flipped, 0.5);
        assert_relative_eq!(mid.angle(), 0.2, max_relative = 1e-12);
    }
}
