//! `servograsp run`: the default scenario converges and writes its report and trace; bad input exits 2.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_servograsp"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("servograsp-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Writes the scenario `text` to `name` in `dir` (created when missing); its path.
fn scenario_file(dir: &Path, name: &str, text: &str) -> String {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn default_run_converges_and_writes_report_and_trace() {
    let out_dir = tmp("default");
    let out = bin().args(["run", "--out"]).arg(&out_dir).output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["converged"], true);
    assert_eq!(report["stop_reason"], "converged");
    assert_eq!(report["collisions"], 0);
    assert!(report["final_image_error_px"].as_f64().unwrap() < 0.3);
    // The goal image comes from the object localized in one image: the grasp error follows its error
    // (mostly along the optical axis), a few millimetres here.
    assert!(report["grasp_error"]["translation_mm"].as_f64().unwrap() < 10.0);
    let loc = &report["localization"];
    assert!(loc["vertex_matches"].as_u64().unwrap() + loc["line_matches"].as_u64().unwrap() >= 6);
    assert!(report["goal_error_px"].as_f64().unwrap() < 1.5);
    assert!(out_dir.join("localization.png").exists());
    for key in [
        "iterations",
        "final_measured_error_px",
        "goal_error_px",
        "largest_depth_change_m",
        "min_margin_to_image_border_px",
        "timings_us",
    ] {
        assert!(report.get(key).is_some(), "missing {key}");
    }
    let trace = std::fs::read_to_string(out_dir.join("trace.csv")).unwrap();
    let mut lines = trace.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("phase,tick,time_s"));
    let n = header.split(',').count();
    assert!(lines.clone().count() > 10);
    assert!(lines.all(|l| l.split(',').count() == n));
    assert!(String::from_utf8_lossy(&out.stdout).contains("converged"));
    // Rendered observations are the default: their timings are reported.
    assert_eq!(report["observations"], "rendered");
    assert_eq!(report["frames_with_lost_mark"], 0);
    assert!(report["max_mark_error_px"].as_f64().unwrap() < 0.5);
    for key in ["render_median", "marks_median", "marks_max", "marks_detection"] {
        assert!(report["timings_us"][key].as_f64().unwrap() > 0.0, "{key}");
    }
}

#[test]
fn ideal_observations_skip_the_rendering() {
    let out_dir = tmp("ideal");
    let out = bin().args(["run", "--observations", "ideal", "--out"]).arg(&out_dir).output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["observations"], "ideal");
    assert!(report["timings_us"]["render_median"].is_null());
}

#[test]
fn a_hidden_mark_is_reported_lost_and_the_run_converges() {
    let dir = tmp("hidden");
    let sc = scenario_file(
        &dir,
        "hide.toml",
        "[camera]\nhide_mark = { mark = 3, first_frame = 40, frames = 10 }\n",
    );
    let out = bin().args(["run", "--scenario", &sc, "--out"]).arg(&dir).output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let lost = report["frames_with_lost_mark"].as_u64().unwrap();
    assert!((10..=12).contains(&lost), "{lost}");
}

#[test]
fn current_at_180_degrees_stops_with_exit_3_and_a_reason() {
    let out_dir = tmp("c180");
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/rotate-180.toml");
    let out = bin()
        .args(["run", "--scenario", scenario, "--jacobian", "current", "--out"])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["converged"], false);
    assert!(report["largest_depth_change_m"].as_f64().unwrap() < 0.5);
    assert!(!report["stop_reason"].as_str().unwrap().is_empty());
}

fn assert_bad_input(args: &[&str], needle: &str) {
    common::assert_bad_input(&common::servograsp(args), needle);
}

#[test]
fn an_unverifiable_localization_exits_3_with_one_line() {
    // A localization that cannot be verified is valid input and a task not done, never a goal image.
    // The controller's focal length is 2.5 times the true one: beyond the localization's focal scale search
    // (0.8-1.33) and the plausible range of a returned camera (0.5-2 times the guess).
    let text = "[object]\nshape = \"house\"\n[camera]\nfocal_error = 1.5\n";
    let dir = tmp("unverified");
    let unverified = scenario_file(&dir, "unverified.toml", text);
    let out_dir = dir.join("out");
    let out = common::servograsp(&["run", "--scenario", &unverified, "--out", out_dir.to_str().unwrap()]);
    common::assert_one_line_error(&out, 3, "localization failed");
}

#[test]
fn bad_input_exits_2_with_one_line() {
    let dir = tmp("bad");
    let typo = scenario_file(&dir, "typo.toml", "[camera]\nnoise_pix = 0.5\n");
    assert_bad_input(&["run", "--scenario", &typo], "noise_pix");
    assert_bad_input(&["run", "--scenario", "/nonexistent/scenario.toml"], "cannot read");
    assert_bad_input(&["run", "--jacobian", "exact"], "--jacobian");
    let bad = scenario_file(&dir, "bad.toml", "[gripper]\nmarks_m = [[0.0, 0.0, 0.0]]\n");
    assert_bad_input(&["run", "--scenario", &bad], "marks_m");
    let shape = scenario_file(&dir, "shape.toml", "[object]\nshape = \"hose\"\n");
    assert_bad_input(&["run", "--scenario", &shape], "object.shape");
    assert_bad_input(&["run", "--observations", "camera"], "--observations");
    let hide =
        scenario_file(&dir, "hide.toml", "[camera]\nhide_mark = { mark = 5, first_frame = 0, frames = 1 }\n");
    assert_bad_input(&["run", "--scenario", &hide], "camera.hide_mark.mark");
    let hide =
        scenario_file(&dir, "hide.toml", "[camera]\nhide_mark = { mark = 2, first = 0, frames = 1 }\n");
    assert_bad_input(&["run", "--scenario", &hide], "first");
}

#[test]
fn a_planned_grasp_of_a_polyhedron_with_calibrated_marks_converges() {
    let dir = tmp("lblock");
    let scenario = scenario_file(&dir, "l-block.toml", "[object]\nshape = \"l-block\"\n");
    let out_dir = dir.join("out");
    let out =
        bin().args(["run", "--calibrate", "--scenario", &scenario, "--out"]).arg(&out_dir).output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["converged"], true);
    assert_eq!(report["collisions"], 0);
    let grasp = &report["grasp"];
    assert_eq!(grasp["source"], "planned");
    assert!(grasp["epsilon"].as_f64().unwrap() > 0.0);
    // The fingers closed on the object near the planned opening.
    let (planned, closed) =
        (grasp["planned_opening_mm"].as_f64().unwrap(), grasp["closed_opening_mm"].as_f64().unwrap());
    assert!((planned - closed).abs() < 2.0, "planned {planned} mm, closed {closed} mm");
    // The grasp holds at the pose reached: contact normals inside the friction cones.
    assert_eq!(grasp["reached"]["holds"], true);
    for m in grasp["reached"]["cone_margins_deg"].as_array().unwrap() {
        assert!(m.as_f64().unwrap() > 0.0);
    }
    let cal = &report["calibration"];
    assert_eq!(cal["stations"], 20);
    let e = cal["marks_rms_error_mm"].as_f64().unwrap();
    assert!(e > 0.0 && e < 1.0, "{e}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("hand-eye calibration"));
    // The intrinsics from the stations' motion are the controller's, within 3 sigma of the truth.
    for i in 0..4 {
        let (err, sd) = (
            cal["intrinsics_error_px"][i].as_f64().unwrap(),
            cal["intrinsics_sigma_px"][i].as_f64().unwrap(),
        );
        assert!(sd > 0.0 && err.abs() < 3.0 * sd, "{i}: {err} px, sigma {sd} px");
        assert!(cal["intrinsics"][i].as_f64().unwrap() > 0.0);
    }
}
