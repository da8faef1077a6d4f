//! Umeyama alignment of the estimate to the ground truth (SPEC 3.3), as evo's
//! `geometry.umeyama_alignment` and `PoseTrajectory3D.align`.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::association::Pairs;
use crate::error::EvalError;
use crate::so3;
use crate::trajectory::Trajectory;

/// How the estimate is aligned before it is scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum AlignMode {
    /// Rotation and translation (evo `-a`). The default.
    #[default]
    Se3,
    /// Rotation, translation and scale (evo `-as`), for monocular tracks.
    Sim3,
    /// No alignment.
    None,
}

impl std::str::FromStr for AlignMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "se3" => Ok(Self::Se3),
            "sim3" => Ok(Self::Sim3),
            "none" => Ok(Self::None),
            other => Err(format!(
                "unknown alignment '{other}' (expected se3, sim3 or none)"
            )),
        }
    }
}

/// For rows that store the mode as text: an unknown value is an error, never a default.
impl TryFrom<String> for AlignMode {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl std::fmt::Display for AlignMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Se3 => "se3",
            Self::Sim3 => "sim3",
            Self::None => "none",
        })
    }
}

/// The similarity `p' = c R p + t`, `R' = R R_est` applied to every estimate pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Alignment {
    pub mode: AlignMode,
    pub scale: f64,
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
    rotation_quaternion: UnitQuaternion<f64>,
}

impl Alignment {
    /// The identity (mode `none`).
    pub fn identity() -> Self {
        Self::new(AlignMode::None, 1.0, Matrix3::identity(), Vector3::zeros())
    }

    fn new(mode: AlignMode, scale: f64, rotation: Matrix3<f64>, translation: Vector3<f64>) -> Self {
        let rotation_quaternion = so3::matrix_to_quaternion(&rotation);
        Self {
            mode,
            scale,
            rotation,
            translation,
            rotation_quaternion,
        }
    }

    /// Aligned position, in evo's order of operations: scale first, then the rigid transform.
    pub fn position(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * (self.scale * p) + self.translation
    }

    /// Aligned rotation matrix `R R_est`.
    pub fn rotation_matrix(&self, r: &Matrix3<f64>) -> Matrix3<f64> {
        self.rotation * r
    }

    /// Aligned orientation as a unit quaternion.
    pub fn quaternion(&self, q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
        self.rotation_quaternion * q
    }
}

/// Computes the alignment of `est` onto `gt` over the associated pairs.
///
/// # Errors
/// [`EvalError::DegenerateAlignment`] when the covariance has rank below 2 (all estimate
/// positions on a line or a point), as evo refuses it.
pub fn align(
    gt: &Trajectory,
    est: &Trajectory,
    pairs: &Pairs,
    mode: AlignMode,
) -> Result<Alignment, EvalError> {
    if mode == AlignMode::None {
        return Ok(Alignment::identity());
    }
    let (xs, ys) = (est.positions(), gt.positions());
    let n = pairs.len() as f64;
    let (mut sum_x, mut sum_y) = (Vector3::zeros(), Vector3::zeros());
    for (e, g) in pairs.iter() {
        sum_x += xs[e];
        sum_y += ys[g];
    }
    let (mx, my) = (sum_x / n, sum_y / n);
    let mut sq = 0.0;
    let mut outer = Matrix3::zeros();
    for (e, g) in pairs.iter() {
        let dx = xs[e] - mx;
        let dy = ys[g] - my;
        sq += dx.norm_squared();
        outer += dy * dx.transpose();
    }
    let sigma_x = 1.0 / n * sq;
    let cov = outer * (1.0 / n);
    let svd = cov.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(EvalError::DegenerateAlignment(
            "the SVD of the covariance did not converge",
        ));
    };
    let d = svd.singular_values;
    if !d.iter().all(|x| x.is_finite()) || d.iter().filter(|&&x| x > f64::EPSILON).count() < 2 {
        return Err(EvalError::DegenerateAlignment(
            "the matched estimate positions lie on a line or a point (covariance rank below 2)",
        ));
    }
    // S = diag(1, 1, -1) on the smallest singular value when det(U) det(V) < 0.
    let mut signs = [1.0; 3];
    if u.determinant() * v_t.determinant() < 0.0 {
        let smallest = (0..3).min_by(|&a, &b| d[a].total_cmp(&d[b])).unwrap_or(2);
        signs[smallest] = -1.0;
    }
    let mut r = Matrix3::zeros();
    let mut trace_ds = 0.0;
    for i in 0..3 {
        r += signs[i] * u.column(i) * v_t.row(i);
        trace_ds += d[i] * signs[i];
    }
    let c = if mode == AlignMode::Sim3 {
        1.0 / sigma_x * trace_ds
    } else {
        1.0
    };
    let t = my - c * (r * mx);
    Ok(Alignment::new(mode, c, r, t))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::Rotations;
    use approx::assert_relative_eq;

    fn traj(points: &[Vector3<f64>]) -> Trajectory {
        Trajectory::new(
            None,
            points.to_vec(),
            Rotations::Quaternions(
                std::iter::repeat_n([1.0, 0.0, 0.0, 0.0], points.len()).collect(),
            ),
        )
    }

    #[test]
    fn a_similarity_of_the_ground_truth_is_recovered() {
        let gt: Vec<_> = (0..20)
            .map(|i| {
                Vector3::new(
                    (i as f64).sin() * 3.0,
                    i as f64 * 0.5,
                    (i as f64 * 0.3).cos(),
                )
            })
            .collect();
        let rot = UnitQuaternion::from_euler_angles(0.2, -0.4, 1.3);
        let est: Vec<_> = gt
            .iter()
            .map(|p| rot * p * 0.5 + Vector3::new(1.0, 2.0, -3.0))
            .collect();
        let pairs = Pairs::by_index(gt.len());
        let a = align(&traj(&gt), &traj(&est), &pairs, AlignMode::Sim3).expect("aligns");
        assert_relative_eq!(a.scale, 2.0, max_relative = 1e-12);
        for (p, q) in est.iter().zip(&gt) {
            assert_relative_eq!(a.position(p), *q, epsilon = 1e-10);
        }
    }

    #[test]
    fn a_mirror_image_is_not_aligned_away() {
        let gt: Vec<_> = (0..20)
            .map(|i| Vector3::new((i as f64).sin(), (i as f64 * 0.7).cos(), i as f64 * 0.1))
            .collect();
        let est: Vec<_> = gt.iter().map(|p| Vector3::new(p.x, p.y, -p.z)).collect();
        let a = align(
            &traj(&gt),
            &traj(&est),
            &Pairs::by_index(20),
            AlignMode::Se3,
        )
        .expect("aligns");
        assert_relative_eq!(a.rotation.determinant(), 1.0, epsilon = 1e-12);
        let worst = est
            .iter()
            .zip(&gt)
            .map(|(p, q)| (a.position(p) - q).norm())
            .fold(0.0, f64::max);
        assert!(worst > 0.1, "a reflection must leave an error, got {worst}");
    }

    #[test]
    fn collinear_positions_are_refused() {
        let gt: Vec<_> = (0..10).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect();
        let err = align(&traj(&gt), &traj(&gt), &Pairs::by_index(10), AlignMode::Se3)
            .expect_err("degenerate");
        assert!(matches!(err, EvalError::DegenerateAlignment(_)));
    }
}
