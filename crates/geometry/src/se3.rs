//! Rigid transforms (SE(3)): composition, inverse, exponential and logarithm.
//!
//! A [`Pose`] is an [`nalgebra::Isometry3`]: a unit quaternion and a translation. Name variables by the
//! frames they relate: `camera_T_gripper` maps gripper coordinates into the camera frame.

use crate::{Mat3, Mat6, Vec3, Vec6};
use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion};

/// A rigid transform `a_T_b` (rotation + translation, metres) mapping frame-`b` coordinates into frame `a`.
pub type Pose = Isometry3<f64>;

/// The skew-symmetric matrix `[w]×` with `[w]× x = w × x` (the paper's `S(w)`).
#[inline]
pub fn skew(w: &Vec3) -> Mat3 {
    Mat3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// The inverse of [`skew`]: the vector `w` of a skew-symmetric matrix (its antisymmetric part).
#[inline]
pub fn unskew(m: &Mat3) -> Vec3 {
    Vec3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]) * 0.5
}

/// A pose from a rotation matrix and a translation (metres); the rotation is re-orthonormalised.
pub fn pose_from_parts(rotation: &Mat3, translation: &Vec3) -> Pose {
    let r = Rotation3::from_matrix(rotation);
    Isometry3::from_parts(Translation3::from(*translation), UnitQuaternion::from_rotation_matrix(&r))
}

/// The 4×4 homogeneous matrix of a pose, row-major as `[[R t],[0 0 0 1]]`.
pub fn to_rows(pose: &Pose) -> [[f64; 4]; 4] {
    let m = pose.to_homogeneous();
    let mut out = [[0.0; 4]; 4];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m[(i, j)];
        }
    }
    out
}

/// Reasons a 4×4 matrix is not a rigid transform.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// An entry is NaN or infinite.
    #[error("the matrix has a non-finite entry")]
    NotFinite,
    /// The bottom row is not `[0 0 0 1]`.
    #[error("the last row must be [0, 0, 0, 1], got {0:?}")]
    BadLastRow([f64; 4]),
    /// The 3×3 block is not a rotation within the tolerance.
    #[error("the upper-left 3x3 block is not a rotation (|R^T R - I| = {orthogonality:.2e}, det = {det:.6})")]
    NotRotation {
        /// Frobenius norm of `RᵀR − I`.
        orthogonality: f64,
        /// Determinant of the block.
        det: f64,
    },
}

/// A pose from a row-major 4×4 homogeneous matrix; the rotation block must be orthonormal to within `1e-6`
/// (it is then re-orthonormalised).
pub fn from_rows(rows: &[[f64; 4]; 4]) -> Result<Pose, PoseError> {
    if rows.iter().flatten().any(|v| !v.is_finite()) {
        return Err(PoseError::NotFinite);
    }
    let last = rows[3];
    if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-9 {
        return Err(PoseError::BadLastRow(last));
    }
    let r = Mat3::from_fn(|i, j| rows[i][j]);
    let orthogonality = (r.transpose() * r - Mat3::identity()).norm();
    let det = r.determinant();
    if orthogonality > 1e-6 || (det - 1.0).abs() > 1e-6 {
        return Err(PoseError::NotRotation { orthogonality, det });
    }
    Ok(pose_from_parts(&r, &Vec3::new(rows[0][3], rows[1][3], rows[2][3])))
}

/// The left Jacobian `V(ω)` of SO(3), so that `exp([v, ω]) = (exp([ω]×), V(ω) v)`.
fn so3_left_jacobian(w: &Vec3) -> Mat3 {
    let theta2 = w.norm_squared();
    let k = skew(w);
    let (a, b) = if theta2 < 1e-10 {
        (0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0)
    } else {
        let theta = theta2.sqrt();
        ((1.0 - theta.cos()) / theta2, (theta - theta.sin()) / (theta2 * theta))
    };
    Mat3::identity() + k * a + k * k * b
}

/// The exponential of a twist `ξ = (v, ω)` (metres, radians): the rigid motion after moving with
/// constant body velocity `ξ` for unit time, `exp(ξ̂)`.
pub fn exp(xi: &Vec6) -> Pose {
    let v = xi.fixed_rows::<3>(0).into_owned();
    let w = xi.fixed_rows::<3>(3).into_owned();
    let rotation = UnitQuaternion::from_scaled_axis(w);
    let t = so3_left_jacobian(&w) * v;
    Isometry3::from_parts(Translation3::from(t), rotation)
}

/// The logarithm of a rigid transform: the twist `ξ = (v, ω)` with `exp(ξ) = pose`, `|ω| ≤ π`.
pub fn log(pose: &Pose) -> Vec6 {
    let w = pose.rotation.scaled_axis();
    let theta2 = w.norm_squared();
    let k = skew(&w);
    // V(ω)⁻¹ = I − ½[ω]× + c [ω]×², c = (1 − θ sinθ / (2(1 − cosθ))) / θ².
    let c = if theta2 < 1e-10 {
        1.0 / 12.0 + theta2 / 720.0
    } else {
        let theta = theta2.sqrt();
        (1.0 - theta * theta.sin() / (2.0 * (1.0 - theta.cos()))) / theta2
    };
    let v_inv = Mat3::identity() - k * 0.5 + k * k * c;
    let v = v_inv * pose.translation.vector;
    Vec6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

/// The 6×6 twist transform `a_V_b = [[R, [t]×R], [0, R]]` of `a_T_b = (R, t)`: it maps a twist
/// `(v, ω)` expressed in frame `b` into the same motion expressed in frame `a`.
pub fn twist_transform(a_T_b: &Pose) -> Mat6 {
    let r = a_T_b.rotation.to_rotation_matrix().into_inner();
    let tx = skew(&a_T_b.translation.vector) * r;
    let mut m = Mat6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&tx);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    m
}

/// The geodesic distance between two rotations of two poses (radians) and the distance of their
/// translations (metres).
pub fn distance(a: &Pose, b: &Pose) -> (f64, f64) {
    (a.rotation.angle_to(&b.rotation), (a.translation.vector - b.translation.vector).norm())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn twist() -> impl Strategy<Value = Vec6> {
        (prop::array::uniform3(-2.0..2.0f64), prop::array::uniform3(-3.0..3.0f64)).prop_filter_map(
            "rotation below pi",
            |(v, w)| {
                let w = Vec3::from(w);
                (w.norm() < 3.1).then(|| Vec6::new(v[0], v[1], v[2], w.x, w.y, w.z))
            },
        )
    }

    proptest! {
        #[test]
        fn log_inverts_exp(xi in twist()) {
            let back = log(&exp(&xi));
            prop_assert!((back - xi).norm() < 1e-9, "{back} vs {xi}");
        }

        #[test]
        fn exp_matches_the_ode(xi in twist()) {
            // Integrate ṫ = R v, Ṙ = R[ω]× with many small steps and compare with exp.
            let n = 4000;
            let dt = 1.0 / n as f64;
            let mut g = Pose::identity();
            let v = xi.fixed_rows::<3>(0).into_owned();
            let w = xi.fixed_rows::<3>(3).into_owned();
            for _ in 0..n {
                let step = Isometry3::from_parts(
                    Translation3::from(v * dt),
                    UnitQuaternion::from_scaled_axis(w * dt),
                );
                // Midpoint-accurate step: translation in the rotated-by-half frame.
                let half = UnitQuaternion::from_scaled_axis(w * dt * 0.5);
                let step = Isometry3::from_parts(Translation3::from(half * (v * dt)), step.rotation);
                g *= step;
            }
            let e = exp(&xi);
            let (dr, dt_) = distance(&g, &e);
            prop_assert!(dr < 1e-6 && dt_ < 1e-6, "rotation {dr}, translation {dt_}");
        }

        #[test]
        fn twist_transform_moves_twists_between_frames(xi in twist(), eta in twist()) {
            // exp(a_V_b ξ) = a_T_b exp(ξ) b_T_a for any a_T_b.
            let a_T_b = exp(&eta);
            let lhs = exp(&(twist_transform(&a_T_b) * xi * 1e-3));
            let rhs = a_T_b * exp(&(xi * 1e-3)) * a_T_b.inverse();
            let (dr, dt) = distance(&lhs, &rhs);
            prop_assert!(dr < 1e-9 && dt < 1e-9);
        }

        #[test]
        fn rows_round_trip(xi in twist()) {
            let p = exp(&xi);
            let q = from_rows(&to_rows(&p)).unwrap();
            let (dr, dt) = distance(&p, &q);
            prop_assert!(dr < 1e-12 && dt < 1e-12);
        }
    }

    #[test]
    fn skew_is_the_cross_product() {
        let a = Vec3::new(0.3, -1.2, 2.0);
        let b = Vec3::new(-0.7, 0.4, 0.1);
        assert_relative_eq!(skew(&a) * b, a.cross(&b), epsilon = 1e-15);
        assert_relative_eq!(unskew(&skew(&a)), a, epsilon = 1e-15);
    }

    #[test]
    fn paper_screw_transform_equals_twist_transform() {
        // The paper writes [[R, −R S(−Rᵀt)], [0, R]]; R[a]×Rᵀ = [Ra]× makes it [[R, [t]×R], [0, R]].
        let p = exp(&Vec6::new(0.1, -0.2, 0.7, 0.4, -0.3, 1.1));
        let r = p.rotation.to_rotation_matrix().into_inner();
        let t = p.translation.vector;
        let paper = -r * skew(&(-(r.transpose() * t)));
        let m = twist_transform(&p);
        assert_relative_eq!(m.fixed_view::<3, 3>(0, 3).into_owned(), paper, epsilon = 1e-14);
    }

    #[test]
    fn bad_matrices_are_rejected() {
        let mut rows = to_rows(&Pose::identity());
        rows[0][0] = 2.0;
        assert!(matches!(from_rows(&rows), Err(PoseError::NotRotation { .. })));
        let mut rows = to_rows(&Pose::identity());
        rows[3][2] = 1.0;
        assert!(matches!(from_rows(&rows), Err(PoseError::BadLastRow(_))));
        let mut rows = to_rows(&Pose::identity());
        rows[1][3] = f64::NAN;
        assert_eq!(from_rows(&rows), Err(PoseError::NotFinite));
        // A reflection is not a rotation.
        let mut rows = to_rows(&Pose::identity());
        rows[2][2] = -1.0;
        assert!(matches!(from_rows(&rows), Err(PoseError::NotRotation { .. })));
    }
}
