//! `servograsp step`: one servo step JSON in / JSON out, chained through its state.

mod common;

fn step(input: &serde_json::Value) -> (Option<i32>, String, String) {
    let out = common::servograsp_stdin(&["step", "--input", "-"], &input.to_string());
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

const MARKS: [[f64; 3]; 4] =
    [[0.05, 0.04, -0.07], [-0.05, 0.04, -0.10], [-0.05, -0.04, -0.07], [0.04, -0.05, -0.12]];

/// Pixels of the marks for a gripper at `t` (m) turned by `angle` about the optical axis.
fn image(t: [f64; 3], angle: f64) -> Vec<[f64; 2]> {
    let (s, c) = angle.sin_cos();
    MARKS
        .iter()
        .map(|m| {
            let (x, y, z) = (c * m[0] - s * m[1] + t[0], s * m[0] + c * m[1] + t[1], m[2] + t[2]);
            [800.0 * x / z + 319.5, 800.0 * y / z + 239.5]
        })
        .collect()
}

fn input(img: Vec<[f64; 2]>, state: Option<serde_json::Value>) -> serde_json::Value {
    let mut v = serde_json::json!({
        "intrinsics": {"fx": 800.0, "fy": 800.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480},
        "marks": MARKS,
        "image": img,
        "goal_image": image([0.0, 0.0, 0.8], 0.0),
        "config": {"mode": "current"},
    });
    if let Some(s) = state {
        v["state"] = s;
    }
    v
}

#[test]
fn a_step_moves_toward_the_goal_and_chains_through_its_state() {
    // The gripper is 2 cm to the right (+x in C, = +x in G here): the twist must move it back (−x).
    let (code, out, err) = step(&input(image([0.02, 0.0, 0.8], 0.0), None));
    assert_eq!(code, Some(0), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["status"], "running");
    let vx = v["twist"]["linear"][0].as_f64().unwrap();
    assert!(vx < 0.0, "{out}");
    assert!((v["camera_T_gripper"][0][3].as_f64().unwrap() - 0.02).abs() < 1e-6);
    // Chain: the returned state goes into the next call.
    let state = v["state"].clone();
    assert_eq!(state["iteration"], 1);
    let (code, out, _) = step(&input(image([0.019, 0.0, 0.8], 0.0), Some(state)));
    assert_eq!(code, Some(0));
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["state"]["iteration"], 2);
    // At the goal (after the filter has settled) the servo reports convergence.
    let mut state = v["state"].clone();
    state["iteration"] = serde_json::json!(10);
    let (_, out, _) = step(&input(image([0.0, 0.0, 0.8], 0.0), Some(state)));
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["status"], "converged", "{out}");
}

#[test]
fn the_finishing_phase_carries_over_between_calls() {
    // With pixel noise the final law averages before it stops; its step count must survive the JSON round trip,
    // or a robot loop calling `step` would average for ever.
    let mut v = input(image([0.0, 0.0, 0.8], 0.0), None);
    // (`finish_std_m = 0`: the averaging of `finish_px`, not the default filtered stop.)
    v["config"] = serde_json::json!({"mode": "current", "noise_px": 0.5, "finish_std_m": 0.0});
    let (code, out, err) = step(&v);
    assert_eq!(code, Some(0), "{err}");
    let first: serde_json::Value = serde_json::from_str(&out).unwrap();
    let mut state = first["state"].clone();
    state["iteration"] = serde_json::json!(1000);
    state["finish_steps"] = serde_json::json!(7);
    v["state"] = state;
    let (code, out, err) = step(&v);
    assert_eq!(code, Some(0), "{err}");
    let second: serde_json::Value = serde_json::from_str(&out).unwrap();
    let n = second["state"]["finish_steps"].as_u64().unwrap();
    assert!(n == 8 || second["status"] == "converged", "{out}");
}

#[test]
fn bad_step_input_exits_2_with_one_line() {
    for (bad, needle) in [
        (serde_json::json!({"intrinsics": {"fx": 800.0}}), "invalid JSON"),
        (
            {
                let mut v = input(image([0.0, 0.0, 0.8], 0.0), None);
                v["marks"] = serde_json::json!([[0.0, 0.0, 0.0]]);
                v
            },
            "marks",
        ),
        (
            {
                let mut v = input(image([0.0, 0.0, 0.8], 0.0), None);
                v["imgae"] = serde_json::json!([]);
                v
            },
            "imgae",
        ),
        (
            {
                let mut v = input(image([0.0, 0.0, 0.8], 0.0), None);
                v["image"] = serde_json::json!([[1.0, 2.0]]);
                v
            },
            "image",
        ),
    ] {
        let (code, out, err) = step(&bad);
        assert_eq!(code, Some(2), "{bad}: {err}");
        assert!(out.is_empty());
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{needle}: {err}");
    }
}
