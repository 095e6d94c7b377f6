//! The eye-to-hand image Jacobian of gripper marks seen by a fixed camera (the paper, section 3).
//!
//! A mark `B_j` (gripper frame G) is at `p_j = R B_j + t` in the camera frame C, with `camera_T_gripper =
//! (R, t)`, and at pixel `u = fx x/z + s y/z + cx`, `v = fy y/z + cy`. For the gripper's body twist
//! `T = (V, Ω)` expressed in G, `ṗ_j = R (V + Ω × B_j)`, so
//! `ṡ_j = J_j T` with `J_j = Π_j R [I | −[B_j]×]` and
//! `Π_j = [[fx/z, s/z, −(fx x + s y)/z²], [0, fy/z, −fy y/z²]]` (the paper's eq. 7; for `s = 0` it equals
//! `−diag(fx, fy) L(x̄, ȳ, z) cVg`, the Chaumette–Hutchinson interaction matrix with the eye-to-hand sign).

use geometry::{Intrinsics, Point2, Point3, Pose};
use nalgebra::{DMatrix, Matrix2x6, Matrix3, Vector3};

/// Reasons a Jacobian or projection cannot be computed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum JacobianError {
    /// A mark is on or behind the camera's focal plane.
    #[error("mark {mark} is not in front of the camera (z = {z:.4} m)")]
    BehindCamera {
        /// Index of the mark.
        mark: usize,
        /// Its depth in the camera frame (m).
        z: f64,
    },
}

/// The 2×6 Jacobian of one mark: pixel velocity `(u̇, v̇)` per unit gripper body twist `(V, Ω)` in G.
#[inline]
pub fn mark_jacobian(
    intrinsics: &Intrinsics,
    camera_T_gripper: &Pose,
    mark: &Point3,
) -> Result<Matrix2x6<f64>, JacobianError> {
    let r = camera_T_gripper.rotation.to_rotation_matrix().into_inner();
    mark_jacobian_with(intrinsics, &r, camera_T_gripper, mark, 0)
}

#[inline(always)]
fn mark_jacobian_with(
    k: &Intrinsics,
    r: &Matrix3<f64>,
    camera_T_gripper: &Pose,
    mark: &Point3,
    index: usize,
) -> Result<Matrix2x6<f64>, JacobianError> {
    let p = r * mark.coords + camera_T_gripper.translation.vector;
    if !geometry::camera::in_front(p.z) {
        return Err(JacobianError::BehindCamera { mark: index, z: p.z });
    }
    let iz = 1.0 / p.z;
    // Rows of Π, then of A = Π R; the rotational block −A [B]× has the rows (B × aᵢ)ᵀ. Written out: the
    // generic nalgebra products (Π · [R | −R[B]×]) were not inlined and took most of the time.
    let pi0 = Vector3::new(k.fx * iz, k.skew * iz, -(k.fx * p.x + k.skew * p.y) * iz * iz);
    let pi1 = Vector3::new(0.0, k.fy * iz, -k.fy * p.y * iz * iz);
    let a0 = r.tr_mul(&pi0);
    // Π's second row has no x term: Rᵀ π₁ from R's last two rows.
    let a1 = Vector3::new(
        r[(1, 0)] * pi1.y + r[(2, 0)] * pi1.z,
        r[(1, 1)] * pi1.y + r[(2, 1)] * pi1.z,
        r[(1, 2)] * pi1.y + r[(2, 2)] * pi1.z,
    );
    let b = &mark.coords;
    let c0 = b.cross(&a0);
    let c1 = b.cross(&a1);
    Ok(Matrix2x6::new(a0.x, a0.y, a0.z, c0.x, c0.y, c0.z, a1.x, a1.y, a1.z, c1.x, c1.y, c1.z))
}

/// The per-mark Jacobians of `N` marks (rows `2j, 2j+1` of the stacked 2N×6 matrix), fixed-size.
#[inline]
pub fn image_jacobian<const N: usize>(
    intrinsics: &Intrinsics,
    camera_T_gripper: &Pose,
    marks: &[Point3; N],
) -> Result<[Matrix2x6<f64>; N], JacobianError> {
    let mut out = [Matrix2x6::zeros(); N];
    image_jacobian_into(intrinsics, camera_T_gripper, marks, &mut out)?;
    Ok(out)
}

/// [`image_jacobian`] written into `out` (no copy of the result; `out` is partly written on an error).
#[inline(always)]
pub fn image_jacobian_into<const N: usize>(
    intrinsics: &Intrinsics,
    camera_T_gripper: &Pose,
    marks: &[Point3; N],
    out: &mut [Matrix2x6<f64>; N],
) -> Result<(), JacobianError> {
    let r = camera_T_gripper.rotation.to_rotation_matrix().into_inner();
    for j in 0..N {
        out[j] = mark_jacobian_with(intrinsics, &r, camera_T_gripper, &marks[j], j)?;
    }
    Ok(())
}

/// The stacked 2n×6 Jacobian `J = (J_1; …; J_n)` of any number of marks (not for hot paths).
pub fn stacked_jacobian(
    intrinsics: &Intrinsics,
    camera_T_gripper: &Pose,
    marks: &[Point3],
) -> Result<DMatrix<f64>, JacobianError> {
    let r = camera_T_gripper.rotation.to_rotation_matrix().into_inner();
    let mut j = DMatrix::zeros(2 * marks.len(), 6);
    for (i, m) in marks.iter().enumerate() {
        let ji = mark_jacobian_with(intrinsics, &r, camera_T_gripper, m, i)?;
        j.fixed_view_mut::<2, 6>(2 * i, 0).copy_from(&ji);
    }
    Ok(j)
}

/// The pixels of `N` marks at `camera_T_gripper` (the image vector `s`).
#[inline]
pub fn project_marks<const N: usize>(
    intrinsics: &Intrinsics,
    camera_T_gripper: &Pose,
    marks: &[Point3; N],
) -> Result<[Point2; N], JacobianError> {
    let mut out = [Point2::origin(); N];
    for j in 0..N {
        let p = camera_T_gripper * marks[j];
        out[j] =
            intrinsics.project_pinhole(&p).map_err(|_| JacobianError::BehindCamera { mark: j, z: p.z })?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::{Vec6, se3};
    use proptest::prelude::*;

    fn marks() -> [Point3; 4] {
        [
            Point3::new(0.04, 0.03, -0.06),
            Point3::new(-0.04, 0.03, -0.08),
            Point3::new(-0.04, -0.03, -0.06),
            Point3::new(0.03, -0.04, -0.10),
        ]
    }

    proptest! {
        #[test]
        fn jacobian_matches_finite_differences(
            w in prop::array::uniform3(-2.0..2.0f64),
            t in prop::array::uniform3(-0.2..0.2f64),
            k_axis in 0usize..6,
            skew_px in -3.0..3.0f64,
        ) {
            let k = Intrinsics { skew: skew_px, ..Intrinsics::new(800.0, 780.0, 320.0, 240.0, 640, 480) };
            let pose = Pose::from_parts(
                nalgebra::Translation3::new(t[0], t[1], 0.7 + t[2]),
                nalgebra::UnitQuaternion::from_scaled_axis(geometry::Vec3::from(w)),
            );
            let m = marks();
            let j = image_jacobian(&k, &pose, &m).unwrap();
            let stacked = stacked_jacobian(&k, &pose, &m).unwrap();
            let h = 1e-6;
            let mut e = Vec6::zeros();
            e[k_axis] = h;
            // A body twist moves the gripper as camera_T_gripper · exp(T dt).
            let sp = project_marks(&k, &(pose * se3::exp(&e)), &m).unwrap();
            let sm = project_marks(&k, &(pose * se3::exp(&-e)), &m).unwrap();
            for i in 0..4 {
                let fd = (sp[i] - sm[i]) / (2.0 * h);
                let col = j[i].column(k_axis);
                prop_assert!((fd - col).norm() < 1e-4 * (1.0 + col.norm()), "{fd} vs {col}");
                prop_assert_eq!(stacked.fixed_view::<2, 6>(2 * i, 0).into_owned(), j[i]);
            }
        }
    }

    #[test]
    fn equals_the_interaction_matrix_form() {
        // J_j = −diag(fx, fy) L(x̄, ȳ, z) cVg (the paper, section 3), zero skew.
        let k = Intrinsics::new(800.0, 760.0, 320.0, 240.0, 640, 480);
        let pose = se3::exp(&Vec6::new(0.05, -0.02, 0.8, 0.3, -0.2, 0.9));
        let b = Point3::new(0.04, -0.03, -0.07);
        let p = pose * b;
        let (x, y, z) = (p.x / p.z, p.y / p.z, p.z);
        let l = nalgebra::Matrix2x6::new(
            -1.0 / z,
            0.0,
            x / z,
            x * y,
            -(1.0 + x * x),
            y,
            0.0,
            -1.0 / z,
            y / z,
            1.0 + y * y,
            -x * y,
            -x,
        );
        let expected = -nalgebra::Matrix2::new(k.fx, 0.0, 0.0, k.fy) * l * se3::twist_transform(&pose);
        let got = mark_jacobian(&k, &pose, &b).unwrap();
        assert!((got - expected).norm() < 1e-9 * expected.norm(), "{got} vs {expected}");
    }

    #[test]
    fn behind_the_camera_is_an_error() {
        let k = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640, 480);
        let pose = Pose::translation(0.0, 0.0, 0.05);
        let err = image_jacobian(&k, &pose, &marks()).unwrap_err();
        assert!(matches!(err, JacobianError::BehindCamera { mark: 0, .. }));
    }
}
