//! Integration tests of `servograsp plan --scenario`: the object placed as the scenario says, the arm and
//! camera filters applied.

use std::process::Output;

mod common;

use common::assert_bad_input;

fn run(args: &[&str]) -> Output {
    common::servograsp_sub("plan", args)
}

fn tmp(name: &str, text: &str) -> String {
    common::tmp_file("plan-scenario", name, text)
}

fn rows(v: &serde_json::Value) -> [[f64; 4]; 4] {
    serde_json::from_value(v.clone()).unwrap()
}

fn joints(v: &serde_json::Value) -> [f64; 6] {
    serde_json::from_value(v.clone()).unwrap()
}

#[test]
fn a_scenario_applies_the_arm_and_camera_filters() {
    let text = "[object]\nposition_m = [0.5, 0.05]\nyaw_deg = 30.0\n";
    let out = run(&["--scenario", &tmp("s.toml", text)]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["skipped_filters"].as_array().unwrap().is_empty(), "{}", v["skipped_filters"]);
    let scenario = sim::scenario::Scenario::from_toml(text).unwrap();
    let base_T_object = geometry::se3::from_rows(&rows(&v["scenario"]["base_T_object"])).unwrap();
    let (dr, dt) = geometry::se3::distance(
        &base_T_object,
        &scenario.object.base_T_object(&scenario.object.polyhedron().unwrap()),
    );
    assert!(dr < 1e-12 && dt < 1e-12);
    let arm = robot::Arm::ur5e(scenario.arm.tool_length_m);
    let base_T_camera = scenario.camera.base_T_camera().unwrap();
    let k = scenario.camera.intrinsics.intrinsics();
    let marks = scenario.gripper.marks().unwrap();
    let grasps = v["grasps"].as_array().unwrap();
    assert!(!grasps.is_empty());
    for g in grasps {
        let d = geometry::se3::from_rows(&rows(&g["object_T_gripper"])).unwrap();
        let base_T_grasp = base_T_object * d;
        let base_T_pre = base_T_grasp * geometry::Pose::translation(0.0, 0.0, -0.1);
        // Independent checks: the joints reproduce the grasp and the pre-grasp; the marks are in the image.
        for (q, target) in [
            (joints(&g["joints"]["grasp_rad"]), base_T_grasp),
            (joints(&g["joints"]["pregrasp_rad"]), base_T_pre),
        ] {
            let (dr, dt) = geometry::se3::distance(&arm.forward(&q), &target);
            assert!(dr < 1e-8 && dt < 1e-8, "{dr} {dt}");
            for b in &marks {
                let px = k.project(&(base_T_camera.inverse() * target * b)).unwrap();
                assert!(k.contains(&px, 10.0), "{px:?}");
            }
        }
        // Nothing below the table top: the gripper origin is above it.
        assert!(base_T_grasp.translation.vector.z > 0.0);
    }
}

#[test]
fn every_builtin_shape_gets_a_grasp_the_simulator_finds_collision_free() {
    for shape in ["cuboid", "box", "l-block", "house", "wedge", "u-block"] {
        let text = format!("[object]\nshape = \"{shape}\"\n[grasp]\nobject_points = 6\n");
        let out = run(&["--scenario", &tmp(&format!("{shape}.toml"), &text)]);
        assert_eq!(out.status.code(), Some(0), "{shape}: {}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let grasps = v["grasps"].as_array().unwrap();
        assert!(!grasps.is_empty());
        // Independent check with the simulator's own collision model (its finger and palm boxes against the
        // object's mesh and the table): no penetration along the approach with the jaws fully open.
        let scenario = sim::scenario::Scenario::from_toml(&text).unwrap();
        let world = sim::world::World::new(&scenario).unwrap();
        for g in grasps {
            let d = geometry::se3::from_rows(&rows(&g["object_T_gripper"])).unwrap();
            for k in 0..=20 {
                let back = scenario.grasp.pre_grasp_distance_m * k as f64 / 20.0;
                let pose = world.base_T_object * d * geometry::Pose::translation(0.0, 0.0, -back);
                let p = world.penetration(&pose, scenario.gripper.opening_m);
                assert!(p <= 0.0, "{shape}: penetration {p} at {back} m before the grasp");
            }
        }
    }
}

#[test]
fn an_object_out_of_reach_exits_3_with_the_counts() {
    // The object 2 m from the base, the camera above it: the marks are seen, the arm cannot reach.
    let text = "[object]\nposition_m = [2.0, 0.0]\n[camera]\nposition_m = [2.0, -0.2, 0.8]\nlook_at_m = [2.0, 0.0, 0.03]\n";
    let out = run(&["--scenario", &tmp("far.toml", text)]);
    assert_eq!(out.status.code(), Some(3), "{}", String::from_utf8_lossy(&out.stderr));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no feasible grasp") && err.contains("unreachable"), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["grasps"].as_array().unwrap().is_empty());
    assert!(v["rejected"]["unreachable"].as_u64().unwrap() > 0);
    assert_eq!(v["unexamined"], 0);
}

#[test]
fn bad_scenario_inputs_exit_2_with_one_line() {
    let ok = tmp("ok.toml", "");
    assert_bad_input(&run(&["--scenario", &ok, "--object", "builtin:box"]), "--object");
    assert_bad_input(&run(&[]), "--object");
    assert_bad_input(&run(&["--scenario", &tmp("typo.toml", "[object]\nsize = [0.1, 0.1, 0.1]\n")]), "size");
    assert_bad_input(&run(&["--scenario", "/nonexistent/s.toml"]), "cannot read");
    assert_bad_input(&run(&["--scenario", &ok, "--border-margin=-3"]), "--border-margin");
}
