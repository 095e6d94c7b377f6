//! `servograsp step --stream`: the loop in one process, driven line by line like a robot's driver: a
//! free-flying gripper integrated here (each twist acts for one period), marks projected here.

use geometry::{Point2, Point3, Pose, Vec3, se3};
use nalgebra::{Translation3, UnitQuaternion};
use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};

const MARKS: [[f64; 3]; 4] = [[0.04, 0.0, 0.0], [0.0, 0.04, 0.0], [-0.04, 0.0, 0.015], [0.0, -0.04, 0.03]];

fn project(camera_T_gripper: &Pose) -> [[f64; 2]; 4] {
    MARKS.map(|b| {
        let p = camera_T_gripper * Point3::from(b);
        let q = Point2::new(800.0 * p.x / p.z + 320.0, 790.0 * p.y / p.z + 240.0);
        [q.x, q.y]
    })
}

fn setup(goal: &Pose) -> String {
    serde_json::json!({
        "intrinsics": {"fx": 800.0, "fy": 790.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480},
        "marks": MARKS,
        "goal_image": project(goal),
        "pre_grasp_image": project(&(goal * Pose::translation(0.0, 0.0, -0.04))),
    })
    .to_string()
}

fn stream() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_servograsp"));
    c.args(["step", "--stream"]).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped());
    c
}

#[test]
fn the_stream_servos_a_free_flying_gripper_to_the_grasp() {
    let goal = Pose::from_parts(
        Translation3::new(0.01, 0.0, 0.5),
        UnitQuaternion::from_scaled_axis(Vec3::new(0.1, 0.2, 0.0)),
    );
    let mut g = Pose::from_parts(
        Translation3::new(0.05, -0.02, 0.56),
        UnitQuaternion::from_scaled_axis(Vec3::new(0.3, -0.1, 0.4)),
    );
    let mut child = stream().spawn().unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    writeln!(stdin, "{}", setup(&goal)).unwrap();
    let dt = 0.04;
    let mut statuses = Vec::new();
    let mut phases = Vec::new();
    for i in 0..3000 {
        let line = serde_json::json!({"stamp_s": i as f64 * dt, "marks": project(&g)});
        writeln!(stdin, "{line}").unwrap();
        stdin.flush().unwrap();
        let mut answer = String::new();
        stdout.read_line(&mut answer).unwrap();
        let v: serde_json::Value = serde_json::from_str(&answer).unwrap();
        assert!((v["stamp_s"].as_f64().unwrap() - i as f64 * dt).abs() < 1e-9, "the stamp comes back");
        let status = v["status"].as_str().unwrap().to_string();
        phases.push(v["phase"].as_str().unwrap().to_string());
        if status == "running" {
            let t: Vec<f64> = ["linear", "angular"]
                .iter()
                .flat_map(|k| v["twist"][k].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
                .collect();
            g *= se3::exp(&(geometry::Vec6::from_column_slice(&t) * dt));
        }
        let done = status == "converged" || status == "stopped";
        statuses.push(status);
        if done {
            break;
        }
    }
    drop(stdin);
    assert!(child.wait().unwrap().success());
    assert_eq!(statuses.last().map(String::as_str), Some("converged"), "{:?}", statuses.last());
    // The pre-grasp is passed through (or reached), then the grasp is servoed to.
    let first_grasp = phases.iter().position(|p| p == "grasp").expect("the grasp phase");
    assert!(phases[..first_grasp].iter().all(|p| p == "pre_grasp"), "{:?}", &phases[..first_grasp]);
    assert!(first_grasp > 0);
    let (rot, trans) = se3::distance(&g, &goal);
    assert!(trans < 1e-4 && rot < 1e-3, "{trans} m, {rot} rad from the goal");
}

#[test]
fn a_bad_line_gets_one_error_line_naming_the_field_and_exit_2() {
    let goal = Pose::translation(0.0, 0.0, 0.5);
    for (bad, field) in [
        (r#"{"stamp_s": 0.04, "marks": [[1, 2], [3, 4], [5, 6]]}"#, "`marks`"),
        (r#"{"stamp_s": "soon", "marks": [[1, 2], [3, 4], [5, 6], [7, 8]]}"#, "`stamp_s`"),
        (r#"{"stamp_s": 0.04, "markz": []}"#, "`markz`"),
        (r#"{"stamp_s": 0.04, "image": "/no/such/frame.png"}"#, "`image`"),
    ] {
        let mut child = stream().spawn().unwrap();
        let mut stdin = child.stdin.take().unwrap();
        let good = serde_json::json!({"stamp_s": 0.0, "marks": project(&Pose::translation(0.01, 0.0, 0.5))});
        writeln!(stdin, "{}\n{good}\n{bad}", setup(&goal)).unwrap();
        drop(stdin);
        let out = child.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{bad}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains("line 3") && err.contains(field), "{err}");
        assert_eq!(String::from_utf8(out.stdout).unwrap().lines().count(), 1, "the good line was answered");
    }
}

#[test]
fn a_closed_stdout_ends_the_stream_quietly() {
    let goal = Pose::translation(0.0, 0.0, 0.5);
    let mut child = stream().spawn().unwrap();
    let mut stdin = child.stdin.take().unwrap();
    drop(child.stdout.take());
    writeln!(stdin, "{}", setup(&goal)).unwrap();
    let line =
        serde_json::json!({"stamp_s": 0.0, "marks": project(&Pose::translation(0.01, 0.0, 0.5))}).to_string();
    // Keep writing until the process has gone (its stdin closes) or enough lines went through.
    for _ in 0..10_000 {
        if writeln!(stdin, "{line}").is_err() {
            break;
        }
    }
    drop(stdin);
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0));
    assert!(out.stderr.is_empty(), "{}", String::from_utf8_lossy(&out.stderr));
}
