//! Standard Denavit–Hartenberg links: `A_i = Rz(θ_i + offset) · Tz(d) · Tx(a) · Rx(α)`.

use geometry::{Pose, Vec3};
use nalgebra::{Translation3, UnitQuaternion};

/// One link in standard (distal) DH convention; lengths in metres, angles in radians.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhLink {
    /// Link length `a` along the new x axis (m).
    pub a: f64,
    /// Link offset `d` along the previous z axis (m).
    pub d: f64,
    /// Link twist `α` about the new x axis (rad).
    pub alpha: f64,
    /// Joint-angle offset added to the joint variable (rad).
    #[serde(default)]
    pub offset: f64,
}

impl DhLink {
    /// The transform `frame_{i-1}_T_frame_i` for joint angle `q` (rad).
    #[inline]
    pub fn transform(&self, q: f64) -> Pose {
        let theta = q + self.offset;
        let rz = UnitQuaternion::from_axis_angle(&Vec3::z_axis(), theta);
        let rx = UnitQuaternion::from_axis_angle(&Vec3::x_axis(), self.alpha);
        let (s, c) = theta.sin_cos();
        let t = Vec3::new(self.a * c, self.a * s, self.d);
        Pose::from_parts(Translation3::from(t), rz * rx)
    }
}

/// The UR5e's published DH parameters (Universal Robots, "DH parameters for calculations of kinematics
/// and dynamics"): `d1 = 0.1625, a2 = −0.425, a3 = −0.3922, d4 = 0.1333, d5 = 0.0997, d6 = 0.0996`,
/// `α = (π/2, 0, 0, π/2, −π/2, 0)`.
pub fn ur5e() -> [DhLink; 6] {
    use std::f64::consts::FRAC_PI_2;
    let l = |a: f64, d: f64, alpha: f64| DhLink { a, d, alpha, offset: 0.0 };
    [
        l(0.0, 0.1625, FRAC_PI_2),
        l(-0.425, 0.0, 0.0),
        l(-0.3922, 0.0, 0.0),
        l(0.0, 0.1333, FRAC_PI_2),
        l(0.0, 0.0997, -FRAC_PI_2),
        l(0.0, 0.0996, 0.0),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn dh_transform_is_the_product_of_elementary_motions() {
        let link = DhLink { a: 0.3, d: 0.1, alpha: 0.7, offset: 0.2 };
        let q = -0.4;
        let rz = Pose::rotation(Vec3::z() * (q + 0.2));
        let tz = Pose::translation(0.0, 0.0, 0.1);
        let tx = Pose::translation(0.3, 0.0, 0.0);
        let rx = Pose::rotation(Vec3::x() * 0.7);
        let expected = rz * tz * tx * rx;
        let got = link.transform(q);
        assert_relative_eq!(got.to_homogeneous(), expected.to_homogeneous(), epsilon = 1e-14);
    }

    #[test]
    fn ur5e_home_pose_matches_the_published_geometry() {
        // At q = 0 the UR5e is stretched out along −x: the flange sits at
        // x = a2 + a3, y = −(d4 + d6), z = d1 − d5 (from the DH table).
        let links = ur5e();
        let mut t = Pose::identity();
        for l in &links {
            t *= l.transform(0.0);
        }
        let p = t.translation.vector;
        assert_relative_eq!(p, Vec3::new(-0.8172, -0.2329, 0.0628), epsilon = 1e-12);
    }
}
