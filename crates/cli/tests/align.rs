//! Integration tests of `servograsp align`: the built binary on files and standard input, good and bad input.

use common::assert_bad_input;
use estimation::alignment::scene::{SceneConfig, scene};
use serde_json::{Value, json};
use std::process::{Command, Output};

mod common;

fn input_json(noise_px: f64, model: Option<&str>) -> (Value, Vec<[f64; 2]>) {
    let s = scene(&SceneConfig { n_points: 12, noise_px, ..SceneConfig::default() }, 3);
    let mut v = json!({
        "object_points": s.input.object_points.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>(),
        "image_points": s.input.image_points.iter().map(|p| p.map(|q| [q.x, q.y])).collect::<Vec<_>>(),
        "gripper_points": s.input.gripper_points.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>(),
        "object_T_gripper": geometry::se3::to_rows(&s.input.object_T_gripper),
        "image_size": [640, 480],
    });
    if let Some(m) = model {
        v["model"] = json!(m);
    }
    (v, s.true_goal.iter().map(|p| [p.x, p.y]).collect())
}

fn run_stdin(text: &str) -> Output {
    common::servograsp_stdin(&["align", "--input", "-"], text)
}

fn run_file(name: &str, text: &str) -> Output {
    let path = std::env::temp_dir().join(format!("servograsp-align-{}-{name}.json", std::process::id()));
    std::fs::write(&path, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_servograsp"))
        .args(["align", "--input", path.to_str().unwrap()])
        .output()
        .unwrap();
    std::fs::remove_file(&path).ok();
    out
}

#[test]
fn noise_free_goal_matches_the_true_projection_for_every_model() {
    for model in [None, Some("projective"), Some("square-pixels"), Some("focal-only")] {
        let (v, truth) = input_json(0.0, model);
        let out = run_file(model.unwrap_or("default"), &v.to_string());
        assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
        let o: Value = serde_json::from_slice(&out.stdout).unwrap();
        let goal = o["goal_image_points"].as_array().unwrap();
        assert_eq!(goal.len(), 4);
        for (g, t) in goal.iter().zip(&truth) {
            let (u, w) = (g[0].as_f64().unwrap(), g[1].as_f64().unwrap());
            assert!((u - t[0]).hypot(w - t[1]) < 1e-6, "{model:?}: {g} vs {t:?}");
        }
        let keys: Vec<&str> = o.as_object().unwrap().keys().map(|k| k.as_str()).collect();
        for k in [
            "goal_image_points",
            "goal_sigma_px",
            "projective_camera",
            "camera_matrix",
            "intrinsics",
            "model",
            "inliers",
            "reprojection_rms_px",
            "warnings",
        ] {
            assert!(keys.contains(&k), "missing output key {k}");
        }
        assert_eq!(keys.len(), 9);
        assert_eq!(o["inliers"].as_array().unwrap().len(), 12);
        assert_eq!(o["projective_camera"].as_array().unwrap().len(), 3);
        let fx = o["intrinsics"]["fx"].as_f64().unwrap();
        assert!((fx - 800.0).abs() < 1e-4, "{fx}");
        // camera_matrix normalisation: last row's first three entries have unit norm.
        let r = &o["camera_matrix"][2];
        let n = (0..3).map(|i| r[i].as_f64().unwrap().powi(2)).sum::<f64>().sqrt();
        assert!((n - 1.0).abs() < 1e-9);
    }
}

#[test]
fn standard_input_and_null_image_points() {
    let (mut v, truth) = input_json(0.0, Some("focal-only"));
    v["image_points"][0] = Value::Null;
    v["image_points"][5] = Value::Null;
    let out = run_stdin(&v.to_string());
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let o: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(o["model"], "focal-only");
    let inl: Vec<u64> = o["inliers"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect();
    assert_eq!(inl, vec![1, 2, 3, 4, 6, 7, 8, 9, 10, 11]);
    let g = &o["goal_image_points"][2];
    assert!((g[0].as_f64().unwrap() - truth[2][0]).abs() < 1e-6);
}

#[test]
fn bad_inputs_name_the_field_and_exit_2() {
    let (v, _) = input_json(0.5, None);
    let mut bad = v.clone();
    bad["object_pionts"] = json!([]);
    assert_bad_input(&run_stdin(&bad.to_string()), "object_pionts");

    let mut bad = v.clone();
    bad["object_points"][2] = json!([0.1, 0.2]);
    assert_bad_input(&run_stdin(&bad.to_string()), "object_points[2]");

    let mut bad = v.clone();
    bad.as_object_mut().unwrap().remove("image_size");
    assert_bad_input(&run_stdin(&bad.to_string()), "image_size");

    let mut bad = v.clone();
    bad["model"] = json!("affine");
    assert_bad_input(&run_stdin(&bad.to_string()), "model");

    let mut bad = v.clone();
    bad["object_T_gripper"][0][0] = json!(2.0);
    assert_bad_input(&run_stdin(&bad.to_string()), "object_T_gripper");

    let mut bad = v.clone();
    bad["image_points"].as_array_mut().unwrap().pop();
    assert_bad_input(&run_stdin(&bad.to_string()), "image_points");

    let mut bad = v.clone();
    for i in 6..12 {
        bad["image_points"][i] = Value::Null;
    }
    bad["image_points"][0] = Value::Null;
    assert_bad_input(&run_stdin(&bad.to_string()), "image_points");

    let mut bad = v.clone();
    for p in bad["object_points"].as_array_mut().unwrap() {
        p[2] = json!(0.0);
    }
    assert_bad_input(&run_stdin(&bad.to_string()), "object_points");

    let mut bad = v.clone();
    bad["image_size"] = json!([640, -1]);
    assert_bad_input(&run_stdin(&bad.to_string()), "image_size");

    let mut bad = v.clone();
    bad["image_size"] = json!([0, 480]);
    assert_bad_input(&run_stdin(&bad.to_string()), "image_size");

    assert_bad_input(&run_stdin("{\"object_points\": [1, 2"), "invalid JSON");
    assert_bad_input(&run_stdin("[1, 2, 3]"), "JSON object");

    let out = Command::new(env!("CARGO_BIN_EXE_servograsp"))
        .args(["align", "--input", "/nonexistent/servograsp-align.json"])
        .output()
        .unwrap();
    assert_bad_input(&out, "/nonexistent/servograsp-align.json");
}

#[test]
fn one_wrong_correspondence_is_dropped_or_refused_and_collinear_points_are_degenerate() {
    // One pixel moved 60 px: a trusted answer leaves it out and fits the rest within the 3 px threshold:
    // its goal image is the fit of the right correspondences alone (the wrong one given as unseen), and
    // the truth lies within 3 of its stated `goal_sigma_px` (the 11-dof model's goal is an extrapolation
    // whose sigma reaches several pixels: a fixed pixel bound would judge the model, not the outlier's
    // handling). Anything else is exit 3 with one line. Never a wrong camera with exit 0.
    for model in [None, Some("projective"), Some("square-pixels")] {
        let (mut v, truth) = input_json(0.3, model);
        let mut right_alone = v.clone();
        right_alone["image_points"][4] = Value::Null;
        v["image_points"][4][0] = json!(v["image_points"][4][0].as_f64().unwrap() + 60.0);
        let out = run_stdin(&v.to_string());
        let err = String::from_utf8_lossy(&out.stderr);
        match out.status.code() {
            Some(0) => {
                let o: Value = serde_json::from_slice(&out.stdout).unwrap();
                assert!(o["reprojection_rms_px"].as_f64().unwrap() <= 3.0, "{model:?}: {o}");
                assert!(!o["inliers"].as_array().unwrap().contains(&json!(4)), "{model:?}: {o}");
                let alone = run_stdin(&right_alone.to_string());
                assert_eq!(alone.status.code(), Some(0), "{}", String::from_utf8_lossy(&alone.stderr));
                let a: Value = serde_json::from_slice(&alone.stdout).unwrap();
                let goal = |o: &Value, j: usize, k: usize| o["goal_image_points"][j][k].as_f64().unwrap();
                for (j, t) in truth.iter().enumerate() {
                    let same = (goal(&o, j, 0) - goal(&a, j, 0)).hypot(goal(&o, j, 1) - goal(&a, j, 1));
                    assert!(same < 1e-4, "{model:?}: mark {j} {same} px from the right ones' fit");
                    let d = (goal(&o, j, 0) - t[0]).hypot(goal(&o, j, 1) - t[1]);
                    let sigma = o["goal_sigma_px"][j].as_f64().unwrap_or(f64::INFINITY);
                    assert!(d < 3.0 * sigma, "{model:?}: mark {j} off by {d} px, sigma {sigma} px");
                }
            }
            Some(3) => assert_eq!(err.trim_end().lines().count(), 1, "{err}"),
            c => panic!("{model:?}: exit {c:?}: {err}"),
        }
    }
    // Every image point on one line (f would collapse): refused as degenerate, named.
    let (mut v, _) = input_json(0.0, None);
    let n = v["image_points"].as_array().unwrap().len();
    v["image_points"] =
        json!((0..n).map(|i| [100.0 + 10.0 * i as f64, 100.0 + 5.0 * i as f64]).collect::<Vec<_>>());
    assert_bad_input(&run_stdin(&v.to_string()), "collinear");
}
