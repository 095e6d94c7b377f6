//! Rotations: conversions between matrices, axis-angle, unit quaternions and roll-pitch-yaw.
//!
//! Roll-pitch-yaw follows the robotics habit (and nalgebra's): `R = Rz(yaw) · Ry(pitch) · Rx(roll)`,
//! angles in radians.

use crate::{Mat3, Vec3};
use nalgebra::{Rotation3, Unit, UnitQuaternion};

/// A rotation of `angle` radians about the (not necessarily unit) `axis`; the identity for a zero axis.
pub fn from_axis_angle(axis: &Vec3, angle: f64) -> UnitQuaternion<f64> {
    match Unit::try_new(*axis, 1e-15) {
        Some(a) => UnitQuaternion::from_axis_angle(&a, angle),
        None => UnitQuaternion::identity(),
    }
}

/// The rotation vector `θ·a` (axis times angle in radians, `θ ∈ [0, π]`).
pub fn to_rotation_vector(q: &UnitQuaternion<f64>) -> Vec3 {
    q.scaled_axis()
}

/// The rotation of a rotation vector `θ·a` (radians).
pub fn from_rotation_vector(w: &Vec3) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*w)
}

/// A unit quaternion from `(w, x, y, z)`; normalised, `None` when the norm is (near) zero or not finite.
pub fn from_quaternion_wxyz(w: f64, x: f64, y: f64, z: f64) -> Option<UnitQuaternion<f64>> {
    let q = nalgebra::Quaternion::new(w, x, y, z);
    let n = q.norm();
    (n.is_finite() && n > 1e-12).then(|| UnitQuaternion::from_quaternion(q))
}

/// The `(w, x, y, z)` components of a unit quaternion, with `w ≥ 0`.
pub fn to_quaternion_wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let c = q.quaternion().coords; // (x, y, z, w)
    let s = if c.w < 0.0 { -1.0 } else { 1.0 };
    [s * c.w, s * c.x, s * c.y, s * c.z]
}

/// The rotation `Rz(yaw) · Ry(pitch) · Rx(roll)` (radians).
pub fn from_rpy(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(roll, pitch, yaw)
}

/// The `(roll, pitch, yaw)` of a rotation (radians), inverse of [`from_rpy`]; `pitch ∈ [−π/2, π/2]`.
pub fn to_rpy(q: &UnitQuaternion<f64>) -> (f64, f64, f64) {
    q.euler_angles()
}

/// The rotation matrix nearest to `m` in the Frobenius norm (SVD projection with `det = +1`).
pub fn nearest_rotation(m: &Mat3) -> Mat3 {
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u.unwrap(), svd.v_t.unwrap());
    let d = (u * v_t).determinant().signum();
    let fix = Mat3::from_diagonal(&Vec3::new(1.0, 1.0, d));
    u * fix * v_t
}

/// The unit quaternion of a rotation matrix (re-orthonormalised first).
pub fn from_matrix(m: &Mat3) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(nearest_rotation(m)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn rpy_round_trip(r in -3.1..3.1f64, p in -1.5..1.5f64, y in -3.1..3.1f64) {
            let q = from_rpy(r, p, y);
            let (r2, p2, y2) = to_rpy(&q);
            prop_assert!((r - r2).abs() < 1e-9 && (p - p2).abs() < 1e-9 && (y - y2).abs() < 1e-9);
            // And the composition order is Rz · Ry · Rx.
            let expected = Rotation3::from_axis_angle(&Vec3::z_axis(), y)
                * Rotation3::from_axis_angle(&Vec3::y_axis(), p)
                * Rotation3::from_axis_angle(&Vec3::x_axis(), r);
            prop_assert!((q.to_rotation_matrix().into_inner() - expected.into_inner()).norm() < 1e-12);
        }

        #[test]
        fn quaternion_round_trip(w in -1.0..1.0f64, x in -1.0..1.0f64, y in -1.0..1.0f64, z in -1.0..1.0f64) {
            prop_assume!((w * w + x * x + y * y + z * z) > 1e-3);
            let q = from_quaternion_wxyz(w, x, y, z).unwrap();
            let c = to_quaternion_wxyz(&q);
            let q2 = from_quaternion_wxyz(c[0], c[1], c[2], c[3]).unwrap();
            prop_assert!(q.angle_to(&q2) < 1e-12);
            prop_assert!(c[0] >= 0.0);
        }

        #[test]
        fn rotation_vector_round_trip(x in -1.8..1.8f64, y in -1.8..1.8f64, z in -1.8..1.8f64) {
            let w = Vec3::new(x, y, z);
            prop_assume!(w.norm() < 3.1);
            prop_assert!((to_rotation_vector(&from_rotation_vector(&w)) - w).norm() < 1e-12);
            let q = from_axis_angle(&w, w.norm());
            prop_assert!((to_rotation_vector(&q) - w).norm() < 1e-12);
        }
    }

    #[test]
    fn nearest_rotation_fixes_reflections_and_noise() {
        let r = from_rpy(0.3, -0.2, 1.0).to_rotation_matrix().into_inner();
        let noisy = r + Mat3::new(1e-3, 0.0, -2e-3, 0.0, 1e-3, 0.0, 5e-4, 0.0, 0.0);
        let fixed = nearest_rotation(&noisy);
        assert_relative_eq!(fixed.determinant(), 1.0, epsilon = 1e-12);
        assert!((fixed - r).norm() < 5e-3);
        assert!(from_quaternion_wxyz(0.0, 0.0, 0.0, 0.0).is_none());
        assert!(from_quaternion_wxyz(f64::NAN, 0.0, 0.0, 1.0).is_none());
    }
}
