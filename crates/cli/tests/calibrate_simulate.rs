//! `servograsp calibrate --simulate`: a simulated calibration run on a scenario, and bad options.

mod common;

use serde_json::Value;
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_servograsp")).arg("calibrate").args(args).output().unwrap()
}

#[test]
fn noise_free_simulation_gives_the_true_marks() {
    let out = run(&["--simulate", "--stations", "10", "--seed", "3", "--noise-px", "0"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in ["gripper_T_target", "base_T_camera", "residuals", "marks_in_gripper", "errors", "warnings"] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert_eq!(v["stations"], 10);
    assert!(v["errors"]["marks_rms_m"].as_f64().unwrap() < 1e-6, "{v}");
    // The default scenario's marks (gripper frame).
    let truth = [[0.05, 0.04, -0.07], [-0.05, 0.04, -0.10], [-0.05, -0.04, -0.07], [0.04, -0.05, -0.12]];
    for (j, t) in truth.iter().enumerate() {
        for a in 0..3 {
            let b = v["marks_in_gripper"][j][a].as_f64().unwrap();
            assert!((b - t[a]).abs() < 1e-6, "{j} {a}: {b}");
        }
    }
}

#[test]
fn noisy_simulation_from_a_scenario_file() {
    let path = common::tmp_file("calsim", "s.toml", "[camera]\nnoise_px = 0.5\n");
    let out = run(&["--simulate", "--scenario", &path, "--stations", "12"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let e = v["errors"]["marks_rms_m"].as_f64().unwrap();
    assert!(e > 0.0 && e < 2e-3, "{v}");
    assert!(v["reprojection_rms_px"].as_f64().unwrap() < 1.0, "{v}");
    std::fs::remove_file(&path).unwrap();
}

/// A guess 20 % short in focal length and 10 px off in principal point: the intrinsics from the
/// stations' motion come back within 3 sigma, and the marks within 1 mm; with `--fixed-intrinsics` the guess
/// stays and biases the marks.
#[test]
fn the_intrinsics_come_from_the_motion() {
    let text = "[camera]\nnoise_px = 0.5\nfocal_error = -0.2\nprincipal_point_error_px = [10.0, -10.0]\n";
    let path = common::tmp_file("calsim-k", "s.toml", text);
    let out = run(&["--simulate", "--scenario", &path, "--stations", "20"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    for i in 0..4 {
        let (e, sd) = (
            v["errors"]["intrinsics_px"][i].as_f64().unwrap(),
            v["intrinsics_sigma_px"][i].as_f64().unwrap(),
        );
        assert!(e.abs() < 3.0 * sd, "{i}: {e} px, sigma {sd} px: {v}");
    }
    assert!(v["errors"]["marks_rms_m"].as_f64().unwrap() < 1e-3, "{v}");
    let fixed = run(&["--simulate", "--scenario", &path, "--stations", "20", "--fixed-intrinsics"]);
    assert!(fixed.status.success(), "{}", String::from_utf8_lossy(&fixed.stderr));
    let f: Value = serde_json::from_slice(&fixed.stdout).unwrap();
    assert!(f.get("intrinsics_estimated").is_none(), "{f}");
    assert!((f["errors"]["intrinsics_px"][0].as_f64().unwrap() + 160.0).abs() < 1e-6, "{f}");
    assert!(f["errors"]["marks_rms_m"].as_f64().unwrap() > v["errors"]["marks_rms_m"].as_f64().unwrap());
    std::fs::remove_file(&path).unwrap();
}

fn bad(args: &[&str], needle: &str) {
    common::assert_bad_input(&run(args), needle);
}

#[test]
fn bad_simulation_options_are_exit_code_2_with_one_line() {
    bad(&["--simulate", "--stations", "2"], "stations");
    bad(&["--simulate", "--noise-px=-1"], "pixel_noise_px");
    bad(&["--simulate", "--setup", "eye-in-hand"], "--setup");
    bad(&["--simulate", "--scenario", "/nonexistent/s.toml"], "/nonexistent/s.toml");
    let path = common::tmp_file("calsim-bad", "typo.toml", "[camera]\nnoise_pix = 0.5\n");
    bad(&["--simulate", "--scenario", &path], "noise_pix");
    std::fs::remove_file(&path).unwrap();
}
