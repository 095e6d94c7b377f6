//! End-to-end tests of the grasp planner on the built-in polyhedra.

use geometry::polyhedron::{BUILTIN_NAMES, Polyhedron};
use geometry::{Point3, Pose, Vec3};
use planning::{Gripper, PlanOptions, Table, evaluate_grasp, plan_grasps};

/// Independent collision check by sampling: points on a grid in every gripper part (pads recessed by the
/// compliance, fingers, palm) at the grasp, at the pre-grasp opening along the whole approach, and at openings
/// in between during the closing, must be outside the object (winding number) and above the table.
fn sampled_collision_free(
    object: &Polyhedron,
    gripper: &Gripper,
    table: &Table,
    pose: &Pose,
    opening: f64,
) -> bool {
    let pregrasp = (opening + 2.0 * 0.01).min(gripper.opening_max);
    let mut configs = Vec::new(); // (opening, recess, offset along −z)
    for k in 0..=10 {
        configs.push((pregrasp, 0.0, 0.1 * k as f64 / 10.0));
    }
    for k in 0..=4 {
        let o = opening + (pregrasp - opening) * k as f64 / 4.0;
        configs.push((o, gripper.pad_compliance + 1e-4, 0.0));
    }
    for (o, recess, back) in configs {
        let shift = Pose::translation(0.0, 0.0, -back);
        for part in gripper.parts(o, recess) {
            let n = 5;
            for i in 0..=n {
                for j in 0..=n {
                    for k in 0..=n {
                        let f = |a: usize| a as f64 / n as f64;
                        let p = Vec3::new(
                            part.min.x + f(i) * (part.max.x - part.min.x),
                            part.min.y + f(j) * (part.max.y - part.min.y),
                            part.min.z + f(k) * (part.max.z - part.min.z),
                        );
                        let q = pose * shift * Point3::from(p);
                        if object.winding_number(&q) > 0.5 || table.height(&q) < 0.0 {
                            return false;
                        }
                    }
                }
            }
        }
    }
    true
}

#[test]
fn every_builtin_gets_a_feasible_collision_free_grasp() {
    let gripper = Gripper::default();
    let options = PlanOptions::default();
    for name in BUILTIN_NAMES {
        let object = Polyhedron::builtin(name).unwrap();
        let plan = plan_grasps(&object, &gripper, &options).unwrap();
        assert!(!plan.grasps.is_empty(), "{name}: no grasp; rejected {:?}", plan.rejected);
        assert_eq!(plan.skipped_filters.len(), 2);
        for w in plan.grasps.windows(2) {
            assert!(w[0].score >= w[1].score, "{name}: not sorted by score");
        }
        for g in &plan.grasps {
            assert!(g.epsilon > 0.0 && g.score.is_finite());
            assert!(
                sampled_collision_free(&object, &gripper, &plan.table, &g.object_T_gripper, g.opening),
                "{name}: grasp collides under the sampling check: {:?}",
                g.object_T_gripper
            );
            // The pose is re-evaluated independently (pads closed by ray casting onto the faces).
            let e = evaluate_grasp(&object, &gripper, &g.object_T_gripper, &options).unwrap();
            assert!(e.in_friction_cones, "{name}");
            assert!(
                (e.epsilon - g.epsilon).abs() < 1e-9 * (1.0 + g.epsilon),
                "{name}: {} vs {}",
                e.epsilon,
                g.epsilon
            );
            assert!((e.opening - g.opening).abs() < 1e-9);
            // Frame conventions: y is the closing axis, the pads' contacts at ±opening/2 along y.
            let inv = g.object_T_gripper.inverse();
            for (c, sign) in g.contacts.iter().zip([1.0, -1.0]) {
                for p in &c.patch {
                    let q = inv * p;
                    assert!((q.y.abs() - 0.5 * g.opening).abs() <= gripper.pad_compliance + 1e-9);
                    assert!(q.y * sign > 0.0);
                    assert!(q.x.abs() <= 0.5 * gripper.pad_width + 1e-12);
                    assert!(q.z.abs() <= 0.5 * gripper.pad_height + 1e-12);
                }
            }
        }
    }
}

fn cube(a: f64) -> Polyhedron {
    Polyhedron::prism(&[[-a, -a], [a, -a], [a, a], [-a, a]], 2.0 * a).unwrap()
}

#[test]
fn cube_squeezed_at_face_centres_has_the_hand_derived_epsilon() {
    // A cube of half side a = 3 cm centred on the origin, the gripper closing along the object's x axis at the
    // face centres (y_gripper = x_object), approaching along −z_object. Pads 2 × 2 cm (half size p = 1 cm).
    // ε = √2 p μ / λ with λ = a√3 (derivation in quality.rs's unit test: torsion about the grasp axis is the
    // weakest direction).
    let a = 0.03;
    let object = cube(a);
    let gripper = Gripper::default();
    let options = PlanOptions { friction: 0.4, ..PlanOptions::default() };
    let r = geometry::Mat3::from_columns(&[Vec3::y(), Vec3::x(), -Vec3::z()]);
    let pose = geometry::se3::pose_from_parts(&r, &Vec3::zeros());
    let e = evaluate_grasp(&object, &gripper, &pose, &options).unwrap();
    assert!(e.in_friction_cones);
    assert!((e.opening - 2.0 * a).abs() < 1e-12);
    let hand = 2f64.sqrt() * 0.01 * 0.4 / (a * 3f64.sqrt());
    assert!((e.epsilon - hand).abs() < 1e-12, "{} vs {hand}", e.epsilon);
}

#[test]
fn contacts_outside_the_friction_cone_score_zero() {
    let object = cube(0.03);
    let gripper = Gripper::default();
    let options = PlanOptions { friction: 0.5, ..PlanOptions::default() };
    // Closing axis turned 30° about z from the face normal: beyond atan 0.5 = 26.6°, ε = 0.
    for (deg, inside) in [(20.0f64, true), (30.0, false)] {
        let t = deg.to_radians();
        let y = Vec3::new(t.cos(), t.sin(), 0.0);
        let z = -Vec3::z();
        let r = geometry::Mat3::from_columns(&[y.cross(&z), y, z]);
        let pose = geometry::se3::pose_from_parts(&r, &Vec3::zeros());
        let e = evaluate_grasp(&object, &gripper, &pose, &options).unwrap();
        assert_eq!(e.in_friction_cones, inside, "{deg}");
        assert_eq!(e.epsilon > 0.0, inside, "{deg}: {}", e.epsilon);
    }
    // The wedge squeezed between its slope (58° from the closing axis) and its back face.
    let wedge = Polyhedron::builtin("wedge").unwrap();
    let r = geometry::Mat3::from_columns(&[Vec3::y(), Vec3::x(), -Vec3::z()]);
    let pose = geometry::se3::pose_from_parts(&r, &Vec3::new(-0.02, 0.0, 0.02));
    let e = evaluate_grasp(&wedge, &gripper, &pose, &options).unwrap();
    assert!(!e.in_friction_cones && e.epsilon == 0.0);
    // No planned grasp of the wedge uses the slope.
    let plan = plan_grasps(&wedge, &gripper, &options).unwrap();
    let slope = (0..wedge.faces().len())
        .find(|&f| wedge.face_normal(f).x > 0.1 && wedge.face_normal(f).z > 0.1)
        .unwrap();
    assert!(plan.grasps.iter().all(|g| g.contacts.iter().all(|c| c.face != slope)));
}

#[test]
fn a_too_wide_object_has_no_grasp_and_says_why() {
    let object = cube(0.1); // 20 cm: wider than the 8.5 cm stroke in every direction
    let plan = plan_grasps(&object, &Gripper::default(), &PlanOptions::default()).unwrap();
    assert!(plan.grasps.is_empty());
    assert!(plan.rejected.get("jaw_range").copied().unwrap_or(0) > 0, "{:?}", plan.rejected);
}

#[test]
fn reachability_and_camera_filters_apply_when_given() {
    let object = Polyhedron::builtin("box").unwrap();
    let gripper = Gripper::default();
    // Only top-down approaches (gripper z within 30° of straight down) are "reachable".
    let reach = |p: &Pose| (p.rotation * Vec3::z()).dot(&-Vec3::z()) > 30f64.to_radians().cos();
    let options = PlanOptions { reachable: Some(&reach), ..PlanOptions::default() };
    let plan = plan_grasps(&object, &gripper, &options).unwrap();
    assert!(!plan.grasps.is_empty());
    assert!(plan.grasps.iter().all(|g| reach(&g.object_T_gripper)));
    assert!(plan.rejected["unreachable"] > 0);
    assert_eq!(plan.skipped_filters.len(), 1);
    // A camera 0.7 m above the object looking down: every returned grasp shows its 4 marks in the image.
    let intr = geometry::Intrinsics::centred(800.0, 640, 480);
    let r = geometry::Mat3::from_columns(&[Vec3::x(), -Vec3::y(), -Vec3::z()]);
    let camera_T_object =
        geometry::se3::pose_from_parts(&r.transpose(), &Vec3::zeros()) * Pose::translation(0.0, 0.0, -0.7);
    let cam = planning::CameraView {
        intrinsics: intr,
        camera_T_object,
        min_mark_separation: 20.0,
        border_margin: 10.0,
    };
    let options = PlanOptions { camera: Some(cam), ..PlanOptions::default() };
    let plan = plan_grasps(&object, &gripper, &options).unwrap();
    assert!(!plan.grasps.is_empty(), "{:?}", plan.rejected);
    let collider = planning::collision::ObjectCollider::new(&object);
    for g in &plan.grasps {
        assert!(planning::marks_visible(&gripper, &g.object_T_gripper, &cam, &collider));
        for b in gripper.mark_points() {
            let px = intr.project(&(camera_T_object * g.object_T_gripper * b)).unwrap();
            assert!(intr.contains(&px, 10.0));
        }
    }
}
