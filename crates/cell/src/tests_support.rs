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

/// A half turn about x: G (or the camera) pointing straight down, its +z along W's −z.
pub(crate) fn down() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vec3::x_axis(), std::f64::consts::PI)
}

/// A corridor straight down W's z axis to a grasp `grasp_z_m` above the table (G's +z down, m), 1 cm in
/// radius and 0.1 rad in angle, beginning `length_m` before the grasp and ending `overshoot_m` past it.
pub(crate) fn corridor_down(grasp_z_m: f64, length_m: f64, overshoot_m: f64) -> servo::Corridor {
    servo::Corridor {
        world_T_grasp: Pose::from_parts(Translation3::new(0.0, 0.0, grasp_z_m), down()),
        radius_m: 0.01,
        max_angle_rad: 0.1,
        length_m,
        overshoot_m,
    }
}
