//! Plates of 4 printed disks: coplanar marks (the plane `z = 0` of the gripper frame G, m). The irregular
//! quadrilaterals have no symmetry that swaps two labels; the square has, for the tests that such a layout
//! is refused.

use geometry::Point3;

/// The plate of the camera-only cell's tests (labelling near the goal pose, servoing from images).
pub fn irregular_plate() -> [Point3; 4] {
    [
        Point3::new(-0.035, -0.03, 0.0),
        Point3::new(0.04, -0.025, 0.0),
        Point3::new(0.025, 0.035, 0.0),
        Point3::new(-0.03, 0.02, 0.0),
    ]
}

/// The layout of `bench/imagegen`'s marker plate, which `bench/ros2/cyclone_peer.py`'s camera renders too.
pub fn imagegen_plate() -> [Point3; 4] {
    [
        Point3::new(-0.038, -0.030, 0.0),
        Point3::new(0.036, -0.038, 0.0),
        Point3::new(0.040, 0.034, 0.0),
        Point3::new(-0.030, 0.040, 0.0),
    ]
}

/// A 6 cm square, symmetric under quarter turns about its normal.
pub fn symmetric_square() -> [Point3; 4] {
    [
        Point3::new(-0.03, -0.03, 0.0),
        Point3::new(0.03, -0.03, 0.0),
        Point3::new(0.03, 0.03, 0.0),
        Point3::new(-0.03, 0.03, 0.0),
    ]
}
