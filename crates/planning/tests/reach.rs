//! The arm-reachability and camera filters, and the post-servo check of the grasp at the reached pose.

use geometry::polyhedron::{BUILTIN_NAMES, Polyhedron};
use geometry::{Mat3, Pose, Vec3, se3};
use planning::{ArmView, CameraView, Gripper, PlanOptions, Table, check_reached_grasp, plan_grasps};
use robot::Arm;

/// The simulator's default setup: a UR5e with a 15 cm tool, the object on the table 45 cm in front of the base,
/// the IK seeded at (0, −90, 90, −90, −90, 0)°.
fn arm_view(base_T_object: Pose) -> ArmView {
    ArmView {
        arm: Arm::ur5e(0.15),
        base_T_object,
        seed: [0.0, -90.0, 90.0, -90.0, -90.0, 0.0].map(f64::to_radians),
        joint_margin: 5f64.to_radians(),
        min_singular_value: 0.02,
        min_joint_height: 0.05,
    }
}

/// The default scenario's camera (0.45, −0.1, 0.8) looking at (0.45, 0.1, 0.17), x along the base's x.
fn base_T_camera() -> Pose {
    let c = Vec3::new(0.45, -0.1, 0.8);
    let z = (Vec3::new(0.45, 0.1, 0.17) - c).normalize();
    let x = (Vec3::x() - z * z.x).normalize();
    se3::pose_from_parts(&Mat3::from_columns(&[x, z.cross(&x), z]), &c)
}

#[test]
fn reachable_grasps_have_exact_joint_solutions() {
    let gripper = Gripper::default();
    for name in BUILTIN_NAMES {
        let object = Polyhedron::builtin(name).unwrap();
        let base_T_object = Pose::translation(0.45, 0.1, 0.0);
        let view = arm_view(base_T_object);
        let options = PlanOptions {
            arm: Some(view.clone()),
            table: Some(Table::base_plane(&base_T_object)),
            ..PlanOptions::default()
        };
        let plan = plan_grasps(&object, &gripper, &options).unwrap();
        assert!(!plan.grasps.is_empty(), "{name}: {:?}", plan.rejected);
        assert_eq!(plan.skipped_filters.len(), 1, "{:?}", plan.skipped_filters);
        for g in &plan.grasps {
            let j = g.joints.expect("joints when an arm is given");
            // Independent check: forward kinematics of the returned joints gives the grasp and the pre-grasp.
            let base_T_grasp = base_T_object * g.object_T_gripper;
            let base_T_pre = base_T_grasp * Pose::translation(0.0, 0.0, -options.standoff);
            for (q, target) in [(j.grasp, base_T_grasp), (j.pregrasp, base_T_pre)] {
                let (dr, dt) = se3::distance(&view.arm.forward(&q), &target);
                assert!(dr < 1e-9 && dt < 1e-9, "{name}: {dr} {dt}");
                for i in 0..6 {
                    assert!(q[i] > view.arm.lower[i] + view.joint_margin);
                    assert!(q[i] < view.arm.upper[i] - view.joint_margin);
                }
                assert!(view.arm.jacobian_gripper(&q).singular_values().min() >= 0.02);
            }
        }
    }
}

#[test]
fn an_object_out_of_reach_has_no_grasp_and_every_candidate_is_counted() {
    let object = Polyhedron::builtin("box").unwrap();
    let base_T_object = Pose::translation(2.0, 0.0, 0.0);
    let options = PlanOptions {
        arm: Some(arm_view(base_T_object)),
        table: Some(Table::base_plane(&base_T_object)),
        ..PlanOptions::default()
    };
    let plan = plan_grasps(&object, &Gripper::default(), &options).unwrap();
    assert!(plan.grasps.is_empty());
    assert_eq!(plan.unexamined, 0);
    let geometric: usize = plan.rejected.iter().filter(|(k, _)| **k != "unreachable").map(|(_, v)| v).sum();
    let unreachable = plan.rejected["unreachable"];
    // Both finger assignments are sampled when an arm is given; every geometric survivor is unreachable.
    let plain = plan_grasps(&object, &Gripper::default(), &PlanOptions::default()).unwrap();
    assert!(unreachable >= 2 * plain.grasps.len(), "{:?}", plan.rejected);
    assert!(geometric > 0);
}

#[test]
fn the_arm_decides_some_poses_at_the_edge_of_its_workspace() {
    // At 0.9 m from the base some approaches are reachable and others not.
    let object = Polyhedron::builtin("box").unwrap();
    let base_T_object = Pose::translation(0.9, 0.1, 0.0);
    let view = arm_view(base_T_object);
    let options = PlanOptions {
        arm: Some(view.clone()),
        table: Some(Table::base_plane(&base_T_object)),
        max_grasps: 40,
        max_epsilon_evaluations: 40,
        ..PlanOptions::default()
    };
    let plan = plan_grasps(&object, &Gripper::default(), &options).unwrap();
    assert!(!plan.grasps.is_empty(), "{:?}", plan.rejected);
    assert!(plan.rejected.get("unreachable").copied().unwrap_or(0) > 0, "{:?}", plan.rejected);
    for g in &plan.grasps {
        assert!(view.solve(&g.object_T_gripper, options.standoff).is_ok());
    }
}

#[test]
fn arm_and_camera_together_give_visible_reachable_grasps() {
    let gripper = Gripper::default();
    let base_T_object = Pose::translation(0.45, 0.1, 0.0);
    let intr = geometry::Intrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480);
    let cam = CameraView::from_base(intr, &base_T_camera(), &base_T_object, 20.0, 10.0);
    let options = PlanOptions {
        arm: Some(arm_view(base_T_object)),
        camera: Some(cam),
        table: Some(Table::base_plane(&base_T_object)),
        ..PlanOptions::default()
    };
    for name in BUILTIN_NAMES {
        let object = Polyhedron::builtin(name).unwrap();
        let plan = plan_grasps(&object, &gripper, &options).unwrap();
        assert!(!plan.grasps.is_empty(), "{name}: {:?}", plan.rejected);
        assert!(plan.skipped_filters.is_empty());
        let collider = planning::collision::ObjectCollider::new(&object);
        for g in &plan.grasps {
            assert!(g.joints.is_some());
            let pre = g.object_T_gripper * Pose::translation(0.0, 0.0, -options.standoff);
            for pose in [g.object_T_gripper, pre] {
                assert!(planning::marks_visible(&gripper, &pose, &cam, &collider));
                // Independent projection of the marks: inside the image by the margin, 20 px apart.
                let px: Vec<_> = gripper
                    .mark_points()
                    .iter()
                    .map(|b| intr.project(&(cam.camera_T_object * pose * b)).unwrap())
                    .collect();
                for a in 0..4 {
                    assert!(intr.contains(&px[a], 10.0));
                    for b in a + 1..4 {
                        assert!((px[a] - px[b]).norm() >= 20.0);
                    }
                }
            }
        }
    }
}

#[test]
fn the_base_plane_is_the_table_in_the_object_frame() {
    let base_T_object = Pose::from_parts(
        nalgebra::Translation3::new(0.4, 0.1, 0.03),
        nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
    );
    let t = Table::base_plane(&base_T_object);
    for p in [geometry::Point3::new(0.1, 0.2, 0.3), geometry::Point3::new(-0.05, 0.0, 0.01)] {
        let h_base = (base_T_object * p).z;
        assert!((t.height(&p) - h_base).abs() < 1e-15);
    }
}

fn cube(a: f64) -> Polyhedron {
    Polyhedron::prism(&[[-a, -a], [a, -a], [a, a], [-a, a]], 2.0 * a).unwrap()
}

/// The gripper closing along the object's x axis at the cube's face centres, approaching from above.
fn across_x() -> Pose {
    se3::pose_from_parts(&Mat3::from_columns(&[Vec3::y(), Vec3::x(), -Vec3::z()]), &Vec3::zeros())
}

#[test]
fn a_grasp_reached_exactly_holds() {
    let object = Polyhedron::builtin("box").unwrap();
    let gripper = Gripper::default();
    let plan = plan_grasps(&object, &gripper, &PlanOptions::default()).unwrap();
    for g in &plan.grasps {
        let r =
            check_reached_grasp(&object, &g.object_T_gripper, &g.object_T_gripper, &gripper, 0.5).unwrap();
        assert!(r.holds && r.failure.is_none(), "{r:?}");
        assert!((r.epsilon - g.epsilon).abs() < 1e-9 * (1.0 + g.epsilon));
        assert_eq!(r.epsilon, r.planned_epsilon);
        let faces: Vec<usize> = r.contacts.iter().map(|c| c.face).collect();
        assert_eq!(faces, vec![g.contacts[0].face, g.contacts[1].face]);
        // The box's opposite faces are parallel: the normals lie on the closing axis, full margin.
        for c in &r.contacts {
            assert!(c.normal_angle.abs() < 1e-9 && (c.cone_margin - 0.5f64.atan()).abs() < 1e-9);
        }
        assert!(r.contacts.iter().all(|c| (c.pad_coverage - 1.0).abs() < 1e-9), "{:?}", r.contacts);
        assert!(r.translation_error_m == 0.0 && r.rotation_error_rad < 1e-12);
    }
}

#[test]
fn a_reached_pose_turned_within_the_cone_holds_with_the_expected_margins() {
    let object = cube(0.03);
    let gripper = Gripper::default();
    let planned = across_x();
    for deg in [5.0f64, 15.0, 20.0] {
        // Turned about the approach axis (gripper z) and about gripper x: the closing axis tilts by `deg`.
        for axis in [Vec3::z(), Vec3::x()] {
            let reached = planned * Pose::rotation(axis * deg.to_radians());
            let r = check_reached_grasp(&object, &planned, &reached, &gripper, 0.5).unwrap();
            assert!(r.holds, "{deg} {axis:?}: {r:?}");
            assert!(r.epsilon > 0.0);
            for c in &r.contacts {
                assert!((c.normal_angle - deg.to_radians()).abs() < 1e-9, "{}", c.normal_angle);
                assert!((c.cone_margin - (0.5f64.atan() - deg.to_radians())).abs() < 1e-9);
            }
            assert!((r.rotation_error_rad - deg.to_radians()).abs() < 1e-9);
            // The opening across the tilted axis: 6 cm / cos(deg).
            assert!((r.opening - 0.06 / deg.to_radians().cos()).abs() < 1e-12);
        }
    }
}

#[test]
fn a_reached_pose_turned_beyond_the_cone_does_not_hold_and_scores_zero() {
    let object = cube(0.03);
    let gripper = Gripper::default();
    let planned = across_x();
    // atan 0.5 = 26.57°: 28° and 35° leave the cone.
    for deg in [28.0f64, 35.0] {
        let reached = planned * Pose::rotation(Vec3::z() * deg.to_radians());
        let r = check_reached_grasp(&object, &planned, &reached, &gripper, 0.5).unwrap();
        assert!(!r.holds && !r.in_friction_cones, "{r:?}");
        assert_eq!(r.failure, Some("friction_cone"));
        assert_eq!(r.epsilon, 0.0);
        assert!(r.planned_epsilon > 0.0);
        assert!(r.contacts.iter().all(|c| c.cone_margin < 0.0));
    }
    // A larger friction coefficient widens the cone: the same 28° pose holds with μ = 0.6 (atan = 30.96°).
    let reached = planned * Pose::rotation(Vec3::z() * 28f64.to_radians());
    let r = check_reached_grasp(&object, &planned, &reached, &gripper, 0.6).unwrap();
    assert!(r.holds && r.epsilon > 0.0);
}

#[test]
fn a_reached_pose_shifted_off_the_object_does_not_hold() {
    let object = cube(0.03);
    let gripper = Gripper::default();
    let planned = across_x();
    // Gripper z is object −z. Backed off 8 mm along the approach: the pads' centres 8 mm above the cube's
    // centre, the pads (20 mm high) span z ∈ [−2, 18] mm, all on the faces (half side 30 mm).
    let reached = planned * Pose::translation(0.0, 0.0, -0.008);
    let r = check_reached_grasp(&object, &planned, &reached, &gripper, 0.5).unwrap();
    assert!(r.holds, "{r:?}");
    assert!((r.translation_error_m - 0.008).abs() < 1e-15);
    assert!(r.contacts.iter().all(|c| (c.pad_coverage - 1.0).abs() < 1e-9), "{:?}", r.contacts);
    // Backed off 25 mm: the pads span z ∈ [15, 35] mm, 15 mm of their 20 mm height on the faces.
    let reached = planned * Pose::translation(0.0, 0.0, -0.025);
    let r = check_reached_grasp(&object, &planned, &reached, &gripper, 0.5).unwrap();
    assert!(r.contacts.iter().all(|c| (c.pad_coverage - 0.75).abs() < 1e-9), "{:?}", r.contacts);
    // Backed off 5 cm: the closing axis passes above the cube.
    let reached = planned * Pose::translation(0.0, 0.0, -0.05);
    let r = check_reached_grasp(&object, &planned, &reached, &gripper, 0.5).unwrap();
    assert!(!r.holds && r.epsilon == 0.0);
    assert_eq!(r.failure, Some("pad_misses_object"));
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
    /// For any small rotation of the reached pose about the cube grasp's origin, each contact normal's angle is
    /// the tilt of the closing axis, `acos(R y · y)` (computed independently), the cone verdict is `tilt ≤ atan μ`,
    /// and a pose outside the cones scores ε = 0.
    #[test]
    fn the_cone_verdict_follows_the_tilt_of_the_closing_axis(
        w in proptest::array::uniform3(-0.7..0.7f64), mu in 0.2..0.9f64
    ) {
        let object = cube(0.03);
        let gripper = Gripper::default();
        let planned = across_x();
        let turn = Pose::rotation(Vec3::from(w));
        let tilt = (turn.rotation * Vec3::y()).dot(&Vec3::y()).clamp(-1.0, 1.0).acos();
        proptest::prop_assume!(tilt < 35f64.to_radians() && (tilt - mu.atan()).abs() > 1e-6);
        let reached = planned * turn;
        let r = check_reached_grasp(&object, &planned, &reached, &gripper, mu).unwrap();
        proptest::prop_assert_eq!(r.contacts.len(), 2);
        for c in &r.contacts {
            proptest::prop_assert!((c.normal_angle - tilt).abs() < 1e-9, "{} vs {}", c.normal_angle, tilt);
            proptest::prop_assert!((c.cone_margin - (mu.atan() - tilt)).abs() < 1e-9);
        }
        proptest::prop_assert_eq!(r.in_friction_cones, tilt <= mu.atan());
        if !r.in_friction_cones {
            proptest::prop_assert!(!r.holds && r.epsilon == 0.0);
            proptest::prop_assert_eq!(r.failure, Some("friction_cone"));
        }
        proptest::prop_assert!((r.rotation_error_rad - Vec3::from(w).norm()).abs() < 1e-9);
    }
}
