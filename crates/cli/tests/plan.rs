//! Integration tests of `servograsp plan`.

use std::process::Output;

mod common;

use common::assert_bad_input;

fn run(args: &[&str]) -> Output {
    common::servograsp_sub("plan", args)
}

fn tmp(name: &str, text: &str) -> String {
    common::tmp_file("plan", name, text)
}

const CUBE: &str = r#"{"vertices": [[-0.02,-0.02,0],[0.02,-0.02,0],[0.02,0.02,0],[-0.02,0.02,0],
    [-0.02,-0.02,0.04],[0.02,-0.02,0.04],[0.02,0.02,0.04],[-0.02,0.02,0.04]],
    "faces": [[0,3,2,1],[4,5,6,7],[0,1,5,4],[1,2,6,5],[2,3,7,6],[3,0,4,7]]}"#;

#[test]
fn plans_a_json_cube_best_first() {
    let path = tmp("cube.json", CUBE);
    let out = run(&["--object", &path, "--friction", "0.4"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let grasps = v["grasps"].as_array().unwrap();
    assert!(!grasps.is_empty());
    let scores: Vec<f64> = grasps.iter().map(|g| g["score"].as_f64().unwrap()).collect();
    assert!(scores.windows(2).all(|w| w[0] >= w[1]));
    for g in grasps {
        let m = g["object_T_gripper"].as_array().unwrap();
        assert_eq!(m.len(), 4);
        assert_eq!(m[3], serde_json::json!([0.0, 0.0, 0.0, 1.0]));
        assert!(g["epsilon"].as_f64().unwrap() > 0.0);
        assert_eq!(g["contacts"].as_array().unwrap().len(), 2);
        // A 4 cm cube squeezed between opposite faces: opening 4 cm.
        assert!((g["opening"].as_f64().unwrap() - 0.04).abs() < 1e-9);
    }
    assert!(v["rejected"].is_object());
    let skipped = v["skipped_filters"].as_array().unwrap();
    assert_eq!(skipped.len(), 2, "without a scenario the arm and camera filters are skipped and said so");
}

#[test]
fn plans_builtins_and_obj_files() {
    let out = run(&["--object", "builtin:l-block"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let obj = "v -0.02 -0.02 0\nv 0.02 -0.02 0\nv 0.02 0.02 0\nv -0.02 0.02 0\nv -0.02 -0.02 0.04\nv 0.02 -0.02 0.04\n\
               v 0.02 0.02 0.04\nv -0.02 0.02 0.04\nf 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";
    let out = run(&["--object", &tmp("cube.obj", obj)]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn no_feasible_grasp_exits_3_with_the_counts() {
    // A 20 cm cube: wider than the jaws.
    let big = CUBE.replace("0.02", "0.1").replace("0.04", "0.2");
    let out = run(&["--object", &tmp("big.json", &big)]);
    assert_eq!(out.status.code(), Some(3));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no feasible grasp") && err.contains("jaw_range"), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["grasps"].as_array().unwrap().is_empty());
    assert!(v["rejected"]["jaw_range"].as_u64().unwrap() > 0);
}

#[test]
fn bad_inputs_exit_2_with_one_line() {
    assert_bad_input(&run(&["--object", "/nonexistent/cube.json"]), "cannot read");
    assert_bad_input(&run(&["--object", &tmp("typo.json", &CUBE.replace("faces", "facez"))]), "facez");
    let open = CUBE.replace(",[3,0,4,7]]", "]");
    assert_bad_input(&run(&["--object", &tmp("open.json", &open)]), "open");
    assert_bad_input(&run(&["--object", "builtin:sphere"]), "sphere");
    assert_bad_input(&run(&["--object", &tmp("c.json", CUBE), "--friction=-1"]), "--friction");
    let gripper = r#"{"opening_min": 0.0}"#;
    assert_bad_input(
        &run(&["--object", &tmp("c2.json", CUBE), "--gripper", &tmp("g.json", gripper)]),
        "missing field",
    );
    let g = serde_json::json!({"opening_min": 0.1, "opening_max": 0.05, "pad_width": 0.02, "pad_height": 0.02,
        "pad_thickness": 0.003, "pad_compliance": 0.001, "finger_width": 0.022, "finger_thickness": 0.008,
        "finger_length": 0.05, "palm_size": [0.06, 0.13, 0.04],
        "marks": [[0.0, 0.0, -0.1], [0.01, 0.0, -0.1], [0.0, 0.01, -0.1], [0.0, 0.0, -0.12]]});
    assert_bad_input(
        &run(&["--object", &tmp("c3.json", CUBE), "--gripper", &tmp("g2.json", &g.to_string())]),
        "opening_min",
    );
}
