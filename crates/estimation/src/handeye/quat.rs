//! Quaternion helpers of the hand-eye solvers: `(w, x, y, z)` 4-vectors and the matrices of left and right
//! quaternion multiplication (the `Q(r)` and `W(r)` of Horaud–Dornaika).

use geometry::Vec3;
use nalgebra::{Matrix4, Quaternion, UnitQuaternion, Vector4};

/// The `(w, x, y, z)` 4-vector of a unit quaternion, sign chosen so that `w ≥ 0`.
#[inline]
pub fn wxyz(q: &UnitQuaternion<f64>) -> Vector4<f64> {
    let c = q.quaternion().coords; // (x, y, z, w)
    let v = Vector4::new(c.w, c.x, c.y, c.z);
    if c.w < 0.0 { -v } else { v }
}

/// The unit quaternion of a `(w, x, y, z)` 4-vector (normalised).
#[inline]
pub fn from_wxyz(v: &Vector4<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(v[0], v[1], v[2], v[3]))
}

/// The unit quaternion of a matrix that is already a rotation (to round-off): Shepperd's formulas, then
/// normalised. (nalgebra's `UnitQuaternion::from_matrix` iterates and is several times slower.)
#[inline]
pub fn of_rotation(m: &geometry::Mat3) -> UnitQuaternion<f64> {
    let q = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(*m));
    UnitQuaternion::new_normalize(*q.quaternion())
}

/// `Q(r)`: the matrix of left multiplication, `r ⊗ p = Q(r) p`.
#[inline]
pub fn left(r: &Vector4<f64>) -> Matrix4<f64> {
    let (w, x, y, z) = (r[0], r[1], r[2], r[3]);
    Matrix4::new(w, -x, -y, -z, x, w, -z, y, y, z, w, -x, z, -y, x, w)
}

/// `W(r)`: the matrix of right multiplication, `p ⊗ r = W(r) p`.
#[inline]
pub fn right(r: &Vector4<f64>) -> Matrix4<f64> {
    let (w, x, y, z) = (r[0], r[1], r[2], r[3]);
    Matrix4::new(w, -x, -y, -z, x, w, z, -y, y, -z, w, x, z, y, -x, w)
}

/// The Hamilton product `a ⊗ b` of `(w, x, y, z)` 4-vectors.
#[inline]
pub fn mul(a: &Vector4<f64>, b: &Vector4<f64>) -> Vector4<f64> {
    left(a) * b
}

/// The vector part `(x, y, z)` of a `(w, x, y, z)` 4-vector.
#[inline]
pub fn vector(q: &Vector4<f64>) -> Vec3 {
    Vec3::new(q[1], q[2], q[3])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn left_and_right_multiplication_match_nalgebra() {
        let a = UnitQuaternion::from_scaled_axis(Vec3::new(0.3, -1.0, 0.4));
        let b = UnitQuaternion::from_scaled_axis(Vec3::new(-0.7, 0.2, 1.3));
        let (va, vb) = (wxyz(&a), wxyz(&b));
        let ab = wxyz(&(a * b));
        let l = left(&va) * vb;
        let r = right(&vb) * va;
        let l = if l[0] < 0.0 { -l } else { l };
        let r = if r[0] < 0.0 { -r } else { r };
        assert!((l - ab).norm() < 1e-14 && (r - ab).norm() < 1e-14);
        assert!(from_wxyz(&ab).angle_to(&(a * b)) < 1e-14);
        assert!((mul(&va, &vb) - l).norm() < 1e-14 || (mul(&va, &vb) + l).norm() < 1e-14);
        assert_eq!(vector(&va), Vec3::new(va[1], va[2], va[3]));
    }
}
