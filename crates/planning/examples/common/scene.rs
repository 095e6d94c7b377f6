//! The simulator's default scene for the planner's timing runs (shared by the `plan_profile` example and the
//! `plan` bench).

use geometry::polyhedron::Polyhedron;
use geometry::{Mat3, Pose, Vec3, se3};
use planning::{ArmView, CameraView, Gripper, PlanOptions, Table};

/// The simulator's default scene: a UR5e (15 cm tool) seeded at (0, −90, 90, −90, −90, 0)°, the object on the
/// table at (0.45, 0.1) m, the camera at (0.45, −0.1, 0.8) m looking at (0.45, 0.1, 0.17) m, its gripper
/// (`GripperSpec::planning_gripper` of the default scenario: 2 × 2 cm pads, 9 cm stroke) approaching fully open
/// with 3 mm clearance, marks 20 px apart and 30 px inside the image: what `plan --scenario` sets up.
pub fn scene_options(object: &Polyhedron) -> (Gripper, PlanOptions<'static>) {
    let z_min = object.vertices().iter().map(|v| v.z).fold(f64::INFINITY, f64::min);
    let base_T_object = Pose::translation(0.45, 0.1, -z_min);
    let c = Vec3::new(0.45, -0.1, 0.8);
    let z = (Vec3::new(0.45, 0.1, 0.17) - c).normalize();
    let x = (Vec3::x() - z * z.x).normalize();
    let base_T_camera = se3::pose_from_parts(&Mat3::from_columns(&[x, z.cross(&x), z]), &c);
    let intr = geometry::Intrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480);
    let gripper = Gripper {
        opening_min: 0.0,
        opening_max: 0.09,
        pad_width: 0.02,
        pad_height: 0.02,
        pad_thickness: 0.002,
        pad_compliance: 0.001,
        finger_width: 0.02,
        finger_thickness: 0.008,
        finger_length: 0.06,
        palm_size: [0.06, 0.11, 0.02],
        marks: [[0.05, 0.04, -0.07], [-0.05, 0.04, -0.10], [-0.05, -0.04, -0.07], [0.04, -0.05, -0.12]],
    };
    let options = PlanOptions {
        arm: Some(ArmView {
            arm: robot::Arm::ur5e(0.15),
            base_T_object,
            seed: [0.0, -90.0, 90.0, -90.0, -90.0, 0.0].map(f64::to_radians),
            joint_margin: 5f64.to_radians(),
            min_singular_value: 0.02,
            min_joint_height: 0.05,
        }),
        camera: Some(CameraView::from_base(intr, &base_T_camera, &base_T_object, 20.0, 30.0)),
        table: Some(Table::base_plane(&base_T_object)),
        approach_clearance: 0.09,
        object_clearance: 0.003,
        ..PlanOptions::default()
    };
    (gripper, options)
}
