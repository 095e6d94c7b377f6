//! Integration tests of `servograsp pose`: the built binary on JSON inputs, good and bad.

use std::process::Command;

mod common;

/// Runs `servograsp pose --input -` on `input`; returns (exit code, stdout, stderr).
fn run(input: &str) -> (i32, String, String) {
    let out = common::servograsp_stdin(&["pose", "--input", "-"], input);
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

/// Model points (metres), their pixels and the true `camera_T_model` rows.
type Problem = (Vec<[f64; 3]>, Vec<[f64; 2]>, [[f64; 4]; 4]);

/// A tetrahedron 0.8 m in front of the camera, rotated.
fn problem() -> Problem {
    let model = vec![[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1], [0.05, 0.05, 0.03]];
    // Rotation of 0.3 rad about z, translation (0.02, -0.01, 0.8).
    let (c, s) = (0.3f64.cos(), 0.3f64.sin());
    let r = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
    let t = [0.02, -0.01, 0.8];
    let image = model
        .iter()
        .map(|p| {
            let x: Vec<f64> =
                (0..3).map(|i| r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2] + t[i]).collect();
            [800.0 * x[0] / x[2] + 319.5, 800.0 * x[1] / x[2] + 239.5]
        })
        .collect();
    let rows = [
        [r[0][0], r[0][1], r[0][2], t[0]],
        [r[1][0], r[1][1], r[1][2], t[1]],
        [r[2][0], r[2][1], r[2][2], t[2]],
        [0.0, 0.0, 0.0, 1.0],
    ];
    (model, image, rows)
}

fn input_json(extra: &str) -> String {
    let (model, image, _) = problem();
    format!(
        r#"{{"intrinsics": {{"fx": 800, "fy": 800, "cx": 319.5, "cy": 239.5}}, "model_points": {}, "image_points": {}{extra}}}"#,
        serde_json::to_string(&model).unwrap(),
        serde_json::to_string(&image).unwrap()
    )
}

fn assert_pose(stdout: &str) -> serde_json::Value {
    let v: serde_json::Value = serde_json::from_str(stdout).expect("JSON output");
    let (_, _, truth) = problem();
    for i in 0..4 {
        for j in 0..4 {
            let got = v["camera_T_model"][i][j].as_f64().unwrap();
            assert!((got - truth[i][j]).abs() < 1e-9, "entry ({i}, {j}): {got} vs {}", truth[i][j]);
        }
    }
    assert!(v["reprojection_rms_px"].as_f64().unwrap() < 1e-6);
    assert!(v["iterations"].as_u64().is_some());
    assert!(v["alternatives"].is_array());
    assert_eq!(v["covariance"].as_array().unwrap().len(), 6);
    v
}

#[test]
fn every_method_recovers_the_pose() {
    for extra in ["", r#", "method": "paraperspective""#, r#", "method": "posit""#] {
        let (code, out, err) = run(&input_json(extra));
        assert_eq!(code, 0, "{err}");
        let v = assert_pose(&out);
        assert!(v.get("inliers").is_none());
    }
    let (code, out, err) = run(&input_json(r#", "method": "robust", "threshold_px": 1.5, "seed": 7"#));
    assert_eq!(code, 0, "{err}");
    let v = assert_pose(&out);
    assert_eq!(v["inliers"].as_array().unwrap().len(), 5);
}

#[test]
fn reads_a_file() {
    let path = std::env::temp_dir().join(format!("servograsp-pose-test-{}.json", std::process::id()));
    std::fs::write(&path, input_json("")).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_servograsp"))
        .args(["pose", "--input", path.to_str().unwrap()])
        .output()
        .unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(out.status.code(), Some(0));
    assert_pose(&String::from_utf8(out.stdout).unwrap());
}

/// Bad input: exit code 2, one line on stderr containing `needle`, nothing on stdout.
fn assert_bad_input(input: &str, needle: &str) {
    let (code, out, err) = run(input);
    assert_eq!(code, 2, "stderr: {err}");
    assert!(out.is_empty(), "stdout: {out}");
    assert_eq!(err.trim_end().lines().count(), 1, "stderr: {err}");
    assert!(err.contains(needle), "stderr `{err}` lacks `{needle}`");
}

#[test]
fn bad_input_is_named() {
    assert_bad_input("{", "invalid JSON");
    assert_bad_input(&input_json(r#", "metod": "posit""#), "metod");
    assert_bad_input(&input_json(r#", "method": "dlt""#), "dlt");
    assert_bad_input(&input_json(r#", "seed": 3"#), "seed");
    assert_bad_input(&input_json(r#", "method": "robust", "threshold_px": -1"#), "threshold_px");
    assert_bad_input(
        r#"{"intrinsics": {"fx": 800, "fy": 800, "cx": 0, "cy": 0}, "model_points": [[0,0,0],[1,0,0],[0,1,0]],
            "image_points": [[0,0],[1,0],[0,1]]}"#,
        "model_points",
    );
    assert_bad_input(
        r#"{"intrinsics": {"fx": 800, "fy": 800, "cx": 0, "cy": 0}, "model_points": [[0,0,0],[1,0,0],[0,1,0],[0,0,1]],
            "image_points": [[0,0],[1,0],[0,1]]}"#,
        "image_points",
    );
    assert_bad_input(
        r#"{"intrinsics": {"fx": 800, "fy": 800, "cx": 0, "cy": 0}, "model_points": [[0,0,0],[1,1,1],[2,2,2],[3,3,3]],
            "image_points": [[0,0],[1,0],[0,1],[5,5]]}"#,
        "collinear",
    );
    assert_bad_input(
        r#"{"intrinsics": {"fx": -800, "fy": 800, "cx": 0, "cy": 0}, "model_points": [[0,0,0],[1,0,0],[0,1,0],[0,0,1]],
            "image_points": [[0,0],[1,0],[0,1],[5,5]]}"#,
        "intrinsics",
    );
    assert_bad_input(
        r#"{"intrinsics": {"fx": 800, "fy": 800, "cx": 0}, "model_points": [], "image_points": []}"#,
        "cy",
    );
}

#[test]
fn an_impossible_task_exits_3() {
    // Every correspondence disagrees at a 1e-6 px threshold once the pixels are perturbed.
    let (model, image, _) = problem();
    let image: Vec<[f64; 2]> =
        image.iter().enumerate().map(|(i, p)| [p[0] + 3.0 * i as f64, p[1] - 2.0]).collect();
    let input = format!(
        r#"{{"intrinsics": {{"fx": 800, "fy": 800, "cx": 319.5, "cy": 239.5}}, "model_points": {}, "image_points": {},
            "method": "robust", "threshold_px": 1e-6}}"#,
        serde_json::to_string(&model).unwrap(),
        serde_json::to_string(&image).unwrap()
    );
    let (code, out, err) = run(&input);
    assert_eq!(code, 3, "stderr: {err}");
    assert!(out.is_empty());
    assert_eq!(err.trim_end().lines().count(), 1);
    assert!(err.contains("no pose"), "{err}");
}

#[test]
fn random_pixels_are_not_trusted_by_any_method() {
    // Pixels unrelated to the model: every method either finds no pose or one whose RMS fails the gate.
    let (model, _, _) = problem();
    let image: Vec<[f64; 2]> =
        [[12.0, 400.0], [600.0, 30.0], [320.0, 470.0], [90.0, 95.0], [500.0, 300.0]].to_vec();
    for method in ["paraperspective", "posit", "robust"] {
        let input = format!(
            r#"{{"intrinsics": {{"fx": 800, "fy": 800, "cx": 319.5, "cy": 239.5}}, "model_points": {},
                "image_points": {}, "method": "{method}"}}"#,
            serde_json::to_string(&model).unwrap(),
            serde_json::to_string(&image).unwrap()
        );
        let (code, out, err) = run(&input);
        assert_eq!(code, 3, "{method}: stderr {err}, stdout {out}");
        assert!(out.is_empty(), "{method}: {out}");
        assert_eq!(err.trim_end().lines().count(), 1, "{method}: {err}");
        assert!(err.contains("no pose") || err.contains("not trusted"), "{method}: {err}");
    }
}
