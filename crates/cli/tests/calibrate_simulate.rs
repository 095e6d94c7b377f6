//! `servograsp calibrate --simulate`: a simulated calibration run on a scenario, and bad options.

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
    let dir = std::env::temp_dir().join(format!("servograsp-calsim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("s.toml");
    std::fs::write(&path, "[camera]\nnoise_px = 0.5\n").unwrap();
    let out = run(&["--simulate", "--scenario", path.to_str().unwrap(), "--stations", "12"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let e = v["errors"]["marks_rms_m"].as_f64().unwrap();
    assert!(e > 0.0 && e < 2e-3, "{v}");
    assert!(v["reprojection_rms_px"].as_f64().unwrap() < 1.0, "{v}");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn bad(args: &[&str], needle: &str) {
    let out = run(args);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains(needle), "{err}");
}

#[test]
fn bad_simulation_options_are_exit_code_2_with_one_line() {
    bad(&["--simulate", "--stations", "2"], "stations");
    bad(&["--simulate", "--noise-px=-1"], "pixel_noise_px");
    bad(&["--simulate", "--setup", "eye-in-hand"], "--setup");
    bad(&["--simulate", "--scenario", "/nonexistent/s.toml"], "/nonexistent/s.toml");
    let dir = std::env::temp_dir().join(format!("servograsp-calsim-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("typo.toml");
    std::fs::write(&path, "[camera]\nnoise_pix = 0.5\n").unwrap();
    bad(&["--simulate", "--scenario", path.to_str().unwrap()], "noise_pix");
    std::fs::remove_dir_all(&dir).unwrap();
}
