//! `servograsp calibrate`: noise-free round trips in both setups and every method, and bad inputs.

use estimation::handeye::{Method, Setup, synthetic};
use geometry::se3::{distance, from_rows, to_rows};
use serde_json::{Value, json};
use std::process::{Command, Output};

mod common;

fn run(input: &str, args: &[&str]) -> Output {
    let mut all = vec!["calibrate", "--input", "-"];
    all.extend_from_slice(args);
    common::servograsp_stdin(&all, input)
}

fn input(setup: Option<Setup>, data: &synthetic::Stations) -> Value {
    let mut v = json!({
        "robot_poses": data.robot_poses.iter().map(to_rows).collect::<Vec<_>>(),
        "camera_poses": data.camera_poses.iter().map(to_rows).collect::<Vec<_>>(),
    });
    if let Some(s) = setup {
        v["setup"] = json!(s.name());
    }
    v
}

fn pose(v: &Value) -> geometry::Pose {
    let rows: [[f64; 4]; 4] = serde_json::from_value(v.clone()).unwrap();
    from_rows(&rows).unwrap()
}

fn bad_input(input: &str, args: &[&str], needle: &str) {
    common::assert_bad_input(&run(input, args), needle);
}

#[test]
fn eye_to_hand_round_trip_for_every_method() {
    let data = synthetic::stations(Setup::EyeToHand, 12, &synthetic::NOISE_FREE, 1);
    let text = input(Some(Setup::EyeToHand), &data).to_string();
    for m in Method::ALL {
        let out = run(&text, &["--method", m.name()]);
        assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        let (rx, tx) = distance(&pose(&v["gripper_T_target"]), &data.x);
        let (rz, tz) = distance(&pose(&v["base_T_camera"]), &data.z);
        assert!(rx < 1e-9 && tx < 1e-9 && rz < 1e-9 && tz < 1e-9, "{m}");
        assert_eq!(v["method"], m.name());
        assert!(v["residuals"]["translation_max_m"].as_f64().unwrap() < 1e-9);
        assert_eq!(v["residuals"]["per_station"].as_array().unwrap().len(), 12);
        assert!(v.get("gripper_T_camera").is_none());
    }
}

#[test]
fn eye_in_hand_with_the_setup_flag() {
    let data = synthetic::stations(Setup::EyeInHand, 15, &synthetic::ISSUE_NOISE, 2);
    let out = run(&input(None, &data).to_string(), &["--setup", "eye-in-hand"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let (rx, tx) = distance(&pose(&v["gripper_T_camera"]), &data.x);
    let (rz, tz) = distance(&pose(&v["base_T_target"]), &data.z);
    assert!(rx < 0.5f64.to_radians() && tx < 5e-3 && rz < 0.5f64.to_radians() && tz < 5e-3);
    assert_eq!(v["setup"], "eye-in-hand");
    assert!(v["noise"]["camera_translation_m"].is_number());
}

#[test]
fn warnings_go_to_the_output_and_stderr() {
    let data = synthetic::stations(Setup::EyeToHand, 4, &synthetic::NOISE_FREE, 3);
    let out = run(&input(Some(Setup::EyeToHand), &data).to_string(), &["--method", "shah"]);
    assert_eq!(out.status.code(), Some(0));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["warnings"][0].as_str().unwrap().contains("only 4 stations"));
    assert!(String::from_utf8_lossy(&out.stderr).contains("warning: only 4 stations"));
}

#[test]
fn bad_inputs_are_exit_code_2_with_one_line() {
    let data = synthetic::stations(Setup::EyeToHand, 8, &synthetic::NOISE_FREE, 4);
    let good = input(Some(Setup::EyeToHand), &data);
    // A typo in a key.
    let mut v = good.clone();
    v["robot_pose"] = v["robot_poses"].clone();
    bad_input(&v.to_string(), &[], "robot_pose");
    // Not JSON.
    bad_input("{", &[], "invalid JSON");
    // No setup anywhere.
    bad_input(&input(None, &data).to_string(), &[], "setup");
    // A setup that disagrees with the flag.
    bad_input(&good.to_string(), &["--setup", "eye-in-hand"], "make them agree");
    bad_input(&good.to_string(), &["--setup", "eye-on-hand"], "not a setup");
    // An unknown method.
    bad_input(&good.to_string(), &["--method", "opencv"], "not a method");
    // A matrix that is not a rigid transform names its index.
    let mut v = good.clone();
    v["camera_poses"][3][0][0] = json!(2.0);
    bad_input(&v.to_string(), &[], "camera_poses[3]");
    // Too few stations, mismatched lengths.
    let mut v = good.clone();
    v["robot_poses"] = json!(v["robot_poses"].as_array().unwrap()[..2]);
    v["camera_poses"] = json!(v["camera_poses"].as_array().unwrap()[..2]);
    bad_input(&v.to_string(), &[], "at least 3");
    let mut v = good.clone();
    v["camera_poses"] = json!(v["camera_poses"].as_array().unwrap()[..7]);
    bad_input(&v.to_string(), &[], "8 robot poses but 7 camera poses");
    // Eye-in-hand data declared eye-to-hand.
    let eih = synthetic::stations(Setup::EyeInHand, 10, &synthetic::ISSUE_NOISE, 5);
    bad_input(&input(Some(Setup::EyeToHand), &eih).to_string(), &[], "look inverted");
    // Bad noise levels.
    let mut v = good.clone();
    v["noise"] = json!({"robot_rotation_rad": -1.0, "robot_translation_m": 0.0,
                        "camera_rotation_rad": 0.0, "camera_translation_m": 0.0});
    bad_input(&v.to_string(), &[], "noise");
    // A missing file.
    let out = Command::new(env!("CARGO_BIN_EXE_servograsp"))
        .args(["calibrate", "--input", "/nonexistent/stations.json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
}

/// Eye-to-hand stations whose fixed camera (at (1.2, 0.05, 0.6) m) looks at the workspace, with a 10-point
/// target, its pixels (f = 800 px) and camera poses perturbed by 0.2° and 2 mm.
fn pixel_scene() -> (Value, synthetic::Stations) {
    use nalgebra::{Rotation3, UnitQuaternion};
    let mut d = synthetic::stations(Setup::EyeToHand, 15, &synthetic::NOISE_FREE, 9);
    let eye = geometry::Vec3::new(1.2, 0.05, 0.6);
    let z = (geometry::Vec3::new(0.5, 0.0, 0.4) - eye).normalize();
    let x = z.cross(&geometry::Vec3::z()).normalize();
    let r = Rotation3::from_basis_unchecked(&[x, z.cross(&x), z]);
    d.z = geometry::Pose::from_parts(eye.into(), UnitQuaternion::from_rotation_matrix(&r));
    let truth: Vec<geometry::Pose> = d.robot_poses.iter().map(|g| d.z.inverse() * g * d.x).collect();
    let pts: Vec<[f64; 3]> = (0..9)
        .map(|k| [0.1 * ((k % 3) as f64 - 1.0), 0.1 * ((k / 3) as f64 - 1.0), 0.02 * (k % 2) as f64])
        .chain([[0.0, 0.0, 0.06]])
        .collect();
    let pixels: Vec<Vec<[f64; 2]>> = truth
        .iter()
        .map(|c| {
            pts.iter()
                .map(|p| {
                    let q = c * geometry::Point3::new(p[0], p[1], p[2]);
                    [800.0 * q.x / q.z + 320.0, 800.0 * q.y / q.z + 240.0]
                })
                .collect()
        })
        .collect();
    let bump = geometry::se3::exp(&geometry::Vec6::new(0.002, -0.001, 0.001, 0.003, -0.002, 0.001));
    d.camera_poses = truth.iter().map(|c| c * bump).collect();
    let mut v = input(Some(Setup::EyeToHand), &d);
    v["image_points"] = json!({"intrinsics": {"fx": 800.0, "fy": 800.0, "cx": 320.0, "cy": 240.0},
                               "target_points": pts, "pixels": pixels, "pixel_sigma": 0.5});
    (v, d)
}

#[test]
fn image_points_refine_to_the_exact_unknowns() {
    let (v, d) = pixel_scene();
    let out = run(&v.to_string(), &["--method", "dornaika-horaud"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let o: Value = serde_json::from_slice(&out.stdout).unwrap();
    let (rx, tx) = distance(&pose(&o["gripper_T_target"]), &d.x);
    let (rz, tz) = distance(&pose(&o["base_T_camera"]), &d.z);
    assert!(rx < 1e-9 && tx < 1e-9 && rz < 1e-9 && tz < 1e-9, "{rx} {tx} {rz} {tz}");
    assert!(o["reprojection_rms_px"].as_f64().unwrap() < 1e-6);
    // Without the image points the biased camera poses give a biased answer.
    let mut v2 = v.clone();
    v2.as_object_mut().unwrap().remove("image_points");
    let o: Value =
        serde_json::from_slice(&run(&v2.to_string(), &["--method", "dornaika-horaud"]).stdout).unwrap();
    assert!(distance(&pose(&o["gripper_T_target"]), &d.x).1 > 1e-4);
    assert!(o.get("reprojection_rms_px").is_none());
}

#[test]
fn bad_image_points_are_exit_code_2() {
    let (v, _) = pixel_scene();
    let mut b = v.clone();
    b["image_points"]["pixels"][2] = json!([[1.0, 2.0]]);
    bad_input(&b.to_string(), &[], "image_points.pixels[2]");
    let mut b = v.clone();
    b["image_points"]["pixel_sigma"] = json!(0.0);
    bad_input(&b.to_string(), &[], "pixel_sigma");
    let mut b = v.clone();
    b["image_points"]["intrinsics"]["f"] = json!(800.0);
    bad_input(&b.to_string(), &[], "unknown field `f`");
}

#[test]
fn no_pixel_at_all_is_bad_input_and_wrong_pixels_are_not_trusted() {
    let (v, _) = pixel_scene();
    // Every pixel null: nothing to refine on, refused rather than "0.0 px".
    let mut b = v.clone();
    let stations = b["image_points"]["pixels"].as_array().unwrap().len();
    b["image_points"]["pixels"] = json!(vec![vec![Value::Null; 10]; stations]);
    bad_input(&b.to_string(), &[], "no pixel");
    // Pixels of another camera (focal length halved): the refined residuals are far above 3 x pixel_sigma,
    // so the result is not trusted (exit 3, one line with the figure), never exit 0.
    let mut b = v.clone();
    b["image_points"]["intrinsics"]["fx"] = json!(400.0);
    b["image_points"]["intrinsics"]["fy"] = json!(400.0);
    let out = run(&b.to_string(), &["--method", "dornaika-horaud"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("not trusted") && err.contains("above the gate"), "{err}");
}

/// `image_points.estimate_intrinsics`: from a start 12 % short in focal length and 10 px off, the intrinsics
/// and both unknowns come back exact; stations that cannot fix them are bad input naming the key.
#[test]
fn image_points_can_estimate_the_intrinsics() {
    let (v, d) = pixel_scene();
    let mut b = v.clone();
    b["image_points"]["estimate_intrinsics"] = json!(true);
    b["image_points"]["intrinsics"] = json!({"fx": 700.0, "fy": 700.0, "cx": 330.0, "cy": 230.0});
    let out = run(&b.to_string(), &[]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let o: Value = serde_json::from_slice(&out.stdout).unwrap();
    let k = &o["intrinsics_estimated"];
    for (i, t) in [800.0, 800.0, 320.0, 240.0].iter().enumerate() {
        assert!((k[i].as_f64().unwrap() - t).abs() < 1e-6, "{k}");
        assert!(o["intrinsics_sigma_px"][i].as_f64().unwrap() > 0.0, "{o}");
    }
    let (rz, tz) = distance(&pose(&o["base_T_camera"]), &d.z);
    assert!(rz < 1e-9 && tz < 1e-9, "{rz} {tz}");
    // Without the key the output has no intrinsics.
    let o: Value = serde_json::from_slice(&run(&v.to_string(), &[]).stdout).unwrap();
    assert!(o.get("intrinsics_estimated").is_none());
    // One target point only: its rotation is free.
    let mut one = b.clone();
    one["image_points"]["target_points"] = json!([[0.0, 0.0, 0.06]]);
    let stations = one["image_points"]["pixels"].as_array().unwrap().len();
    let px: Vec<Value> = (0..stations).map(|i| json!([b["image_points"]["pixels"][i][9]])).collect();
    one["image_points"]["pixels"] = json!(px);
    bad_input(&one.to_string(), &[], "image_points.estimate_intrinsics");
}
