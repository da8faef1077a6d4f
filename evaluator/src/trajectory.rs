//! The [`Trajectory`] type: poses with optional stamps, as read from a file.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::column::Column;
use crate::so3;

/// Orientations as they were read: unit quaternions (TUM, EuRoC) or rotation matrices
/// (KITTI; kept as written, slightly non-orthonormal as those files are, because evo uses
/// them so).
#[derive(Debug, Clone, PartialEq)]
pub enum Rotations {
    Quaternions(PackedQuaternions),
    Matrices(Vec<Matrix3<f64>>),
}

/// Unit quaternions stored in 25 bytes instead of 32 ("smallest three"): the largest
/// component by magnitude is made positive and dropped, and rebuilt as
/// `sqrt(1 - a^2 - b^2 - c^2)`, which is well conditioned because it is at least 1/2. This
/// keeps two 1,000,000-pose trajectories within a tenth of evo's memory; the rebuilt
/// quaternion is within a few ulp of the normalised input.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PackedQuaternions {
    rest: Column<[f64; 3]>,
    largest: Column<u8>,
}

impl PackedQuaternions {
    /// Room for `n` quaternions without growing.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            rest: Column::with_capacity(n),
            largest: Column::with_capacity(n),
        }
    }

    /// Says that about `n` quaternions will be pushed ([`Column::expect`]).
    pub(crate) fn expect(&mut self, n: usize) {
        self.rest.expect(n);
        self.largest.expect(n);
    }

    /// Appends `[w, x, y, z]` (any non-zero norm; normalised here).
    pub fn push(&mut self, q: [f64; 4]) {
        let norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        self.push_with_norm(q, norm);
    }

    /// [`push`](Self::push) for a caller that has computed the norm already.
    pub fn push_with_norm(&mut self, q: [f64; 4], norm: f64) {
        let mut m = 0;
        for i in 1..4 {
            if q[i].abs() > q[m].abs() {
                m = i;
            }
        }
        let sign = if q[m] < 0.0 { -1.0 } else { 1.0 };
        let scale = sign / norm;
        let mut rest = [0.0; 3];
        let mut k = 0;
        for (i, v) in q.iter().enumerate() {
            if i != m {
                rest[k] = v * scale;
                k += 1;
            }
        }
        self.rest.push(rest);
        self.largest.push(m as u8);
    }

    /// Appends all of `other`.
    pub fn extend(&mut self, other: &Self) {
        self.rest.extend_from_slice(&other.rest);
        self.largest.extend_from_slice(&other.largest);
    }

    /// Quaternion `i` as `[w, x, y, z]`, unit norm.
    pub fn get(&self, i: usize) -> [f64; 4] {
        self.view().get(i)
    }

    /// The quaternions as slices, for reading many ([`PackedView`]).
    pub fn view(&self) -> PackedView<'_> {
        PackedView {
            rest: &self.rest,
            largest: &self.largest,
        }
    }

    /// Number of quaternions.
    pub fn len(&self) -> usize {
        self.rest.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.rest.is_empty()
    }
}

/// [`PackedQuaternions`] read through slices taken once: a mapped column checks its mapping
/// on each read, which cost the scoring of the `rate` pair about 10 ms when every pose was
/// read through the columns.
#[derive(Debug, Clone, Copy)]
pub struct PackedView<'a> {
    rest: &'a [[f64; 3]],
    largest: &'a [u8],
}

impl PackedView<'_> {
    /// Quaternion `i` as `[w, x, y, z]`, unit norm.
    pub fn get(&self, i: usize) -> [f64; 4] {
        let r = self.rest[i];
        let m = self.largest[i] as usize;
        let big = (1.0 - r[0] * r[0] - r[1] * r[1] - r[2] * r[2])
            .max(0.0)
            .sqrt();
        let mut q = [0.0; 4];
        let mut k = 0;
        for (j, slot) in q.iter_mut().enumerate() {
            if j == m {
                *slot = big;
            } else {
                *slot = r[k];
                k += 1;
            }
        }
        q
    }
}

/// A trajectory's poses read through slices taken once ([`Trajectory::poses`]), for loops
/// over many of them.
#[derive(Debug, Clone, Copy)]
pub struct Poses<'a> {
    positions: &'a [Vector3<f64>],
    rotations: RotationsView<'a>,
}

#[derive(Debug, Clone, Copy)]
enum RotationsView<'a> {
    Quaternions(PackedView<'a>),
    Matrices(&'a [Matrix3<f64>]),
}

impl Poses<'_> {
    /// Position `i`, metres.
    pub fn position(&self, i: usize) -> Vector3<f64> {
        self.positions[i]
    }

    /// True when the orientations are quaternions (TUM, EuRoC).
    pub fn has_quaternions(&self) -> bool {
        matches!(self.rotations, RotationsView::Quaternions(_))
    }

    /// Rotation matrix of pose `i` (evo's `quaternion_matrix` for quaternions).
    pub fn rotation_matrix(&self, i: usize) -> Matrix3<f64> {
        match self.rotations {
            RotationsView::Quaternions(q) => so3::quaternion_matrix(q.get(i)),
            RotationsView::Matrices(m) => m[i],
        }
    }

    /// Unit quaternion of pose `i`.
    pub fn unit_quaternion(&self, i: usize) -> UnitQuaternion<f64> {
        match self.rotations {
            RotationsView::Quaternions(q) => {
                let [w, x, y, z] = q.get(i);
                UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(w, x, y, z))
            }
            RotationsView::Matrices(m) => so3::matrix_to_quaternion(&m[i]),
        }
    }
}

impl FromIterator<[f64; 4]> for PackedQuaternions {
    fn from_iter<I: IntoIterator<Item = [f64; 4]>>(iter: I) -> Self {
        let mut p = Self::default();
        for q in iter {
            p.push(q);
        }
        p
    }
}

/// A sequence of poses. Positions in metres in the file's world frame; stamps in seconds,
/// non-decreasing (checked when parsing), or absent for KITTI files without times.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Shared with another trajectory after [`Trajectory::share_stamps`].
    stamps: Option<std::sync::Arc<Column<f64>>>,
    positions: Column<Vector3<f64>>,
    rotations: Rotations,
}

impl Trajectory {
    /// Builds a trajectory from parts of equal length (the parser guarantees order and
    /// finiteness).
    ///
    /// # Panics
    /// When the parts differ in length: a programming error, not an input error.
    pub fn new(
        stamps: Option<Vec<f64>>,
        positions: Vec<Vector3<f64>>,
        rotations: Rotations,
    ) -> Self {
        Self::from_columns(stamps.map(Column::from), positions.into(), rotations)
    }

    /// [`Trajectory::new`] from the parser's columns.
    pub(crate) fn from_columns(
        stamps: Option<Column<f64>>,
        positions: Column<Vector3<f64>>,
        rotations: Rotations,
    ) -> Self {
        let n = positions.len();
        let rn = match &rotations {
            Rotations::Quaternions(q) => q.len(),
            Rotations::Matrices(m) => m.len(),
        };
        assert_eq!(rn, n, "a trajectory has one rotation per position");
        if let Some(s) = &stamps {
            assert_eq!(s.len(), n, "a trajectory has one stamp per position");
        }
        Self {
            stamps: stamps.map(std::sync::Arc::new),
            positions,
            rotations,
        }
    }

    /// Number of poses.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// True when there are no poses.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Stamps in seconds, if the file had them.
    pub fn stamps(&self) -> Option<&[f64]> {
        self.stamps.as_deref().map(|s| &s[..])
    }

    /// Takes `other`'s stamps when they are the same as this trajectory's, so that the two
    /// hold one column: an estimate written at the ground truth's stamps (the benchmark's
    /// 1,000,000-pose pairs, and many real ones) then costs 8 bytes a pose less while it is
    /// scored. Returns whether they were shared.
    pub fn share_stamps(&mut self, other: &Self) -> bool {
        let same = matches!((&self.stamps, &other.stamps), (Some(a), Some(b)) if a == b);
        if same {
            self.stamps.clone_from(&other.stamps);
        }
        same
    }

    /// Replaces the stamps (KITTI times, or the GT stamps a KITTI estimate takes).
    ///
    /// # Panics
    /// When the count differs from the number of poses.
    pub fn set_stamps(&mut self, stamps: Vec<f64>) {
        assert_eq!(stamps.len(), self.len(), "one stamp per pose");
        self.stamps = Some(std::sync::Arc::new(stamps.into()));
    }

    /// Drops the stamps: the trajectory is paired by index, as a KITTI file without times.
    pub(crate) fn clear_stamps(&mut self) {
        self.stamps = None;
    }

    /// Positions in metres.
    pub fn positions(&self) -> &[Vector3<f64>] {
        &self.positions
    }

    /// The orientations as read.
    pub fn rotations(&self) -> &Rotations {
        &self.rotations
    }

    /// The poses, for reading many ([`Poses`]).
    pub fn poses(&self) -> Poses<'_> {
        Poses {
            positions: &self.positions,
            rotations: match &self.rotations {
                Rotations::Quaternions(q) => RotationsView::Quaternions(q.view()),
                Rotations::Matrices(m) => RotationsView::Matrices(m),
            },
        }
    }

    /// Rotation matrix of pose `i` (evo's `quaternion_matrix` for quaternions).
    pub fn rotation_matrix(&self, i: usize) -> Matrix3<f64> {
        self.poses().rotation_matrix(i)
    }

    /// Unit quaternion of pose `i`.
    pub fn unit_quaternion(&self, i: usize) -> UnitQuaternion<f64> {
        self.poses().unit_quaternion(i)
    }

    /// Path length in metres: the sum of distances between consecutive positions.
    pub fn path_length(&self) -> f64 {
        self.positions
            .windows(2)
            .map(|w| (w[1] - w[0]).norm())
            .sum()
    }

    /// First and last stamp, if there are stamps and poses.
    pub fn time_span(&self) -> Option<(f64, f64)> {
        let s = self.stamps.as_ref()?;
        Some((*s.first()?, *s.last()?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_estimate_at_the_ground_truth_s_stamps_shares_its_stamp_column() {
        let make = |stamps: Vec<f64>| {
            let n = stamps.len();
            Trajectory::new(
                Some(stamps),
                vec![Vector3::zeros(); n],
                Rotations::Quaternions(std::iter::repeat_n([1.0, 0.0, 0.0, 0.0], n).collect()),
            )
        };
        let gt = make(vec![0.0, 0.1, 0.2]);
        let mut same = make(vec![0.0, 0.1, 0.2]);
        assert!(same.share_stamps(&gt));
        assert!(std::ptr::eq(
            same.stamps().expect("stamps"),
            gt.stamps().expect("stamps")
        ));
        assert_eq!(same, make(vec![0.0, 0.1, 0.2]));
        let mut other = make(vec![0.0, 0.1, 0.25]);
        assert!(!other.share_stamps(&gt));
        assert_eq!(other.stamps(), Some(&[0.0, 0.1, 0.25][..]));
    }

    #[test]
    fn packed_quaternions_come_back_within_a_few_ulp() {
        let inputs = [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, -1.0, 0.0, 0.0],
            [0.5, -0.5, 0.5, -0.5],
            [0.1, 0.2, -0.9, 0.3],
            [2.0, 0.0, 0.0, 2.0],
            [0.1, -0.7, 0.3, -0.9],
            [-0.6, -0.6, 0.5, 0.1],
        ];
        for q in inputs {
            let p: PackedQuaternions = std::iter::once(q).collect();
            let back = p.get(0);
            let n = (q.iter().map(|v| v * v).sum::<f64>()).sqrt();
            let dot: f64 = back.iter().zip(&q).map(|(a, b)| a * b / n).sum();
            assert!((dot.abs() - 1.0).abs() < 1e-15, "{q:?} -> {back:?}");
        }
    }
}
