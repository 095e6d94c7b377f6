//! Small inputs for the unit tests: a camera, a marks model, poses.

use geometry::{Intrinsics, Point3, Pose, Vec3};
use nalgebra::{Translation3, UnitQuaternion};

pub(crate) fn k() -> Intrinsics {
    Intrinsics::new(800.0, 780.0, 322.0, 238.0, 640, 480)
}

/// Four marks on a gripper (G, m), not coplanar.
pub(crate) fn marks() -> [Point3; 4] {
    [
        Point3::new(0.03, 0.0, 0.0),
        Point3::new(0.0, 0.03, 0.0),
        Point3::new(-0.03, 0.0, 0.01),
        Point3::new(0.0, -0.03, 0.02),
    ]
}

/// `camera_T_gripper` at (x, y, z) m, turned by the rotation vector `r` (rad).
pub(crate) fn pose_at(x: f64, y: f64, z: f64, r: [f64; 3]) -> Pose {
    Pose::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_scaled_axis(Vec3::from(r)))
}
