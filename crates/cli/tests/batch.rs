//! Integration tests of `servograsp batch`: a small batch, the same summary on 1 and 2 threads, bad input.

mod common;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("servograsp-batch-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn batch(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_servograsp")).arg("batch").args(args).output().unwrap()
}

/// Runs a batch of `trials` trials from `seed` with the Jacobian modes `jacobian` and `observations` on
/// `threads` threads into `dir`; the text of its summary.json.
fn summary_text(
    trials: &str,
    seed: &str,
    jacobian: &str,
    observations: &str,
    threads: &str,
    dir: &Path,
) -> String {
    let out = batch(&[
        "--trials",
        trials,
        "--seed",
        seed,
        "--jacobian",
        jacobian,
        "--observations",
        observations,
        "--threads",
        threads,
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    std::fs::read_to_string(dir.join("summary.json")).unwrap()
}

fn run_small(threads: &str, dir: &Path) -> Value {
    serde_json::from_str(&summary_text("6", "5", "current,desired", "ideal", threads, dir)).unwrap()
}

#[test]
fn the_summary_is_the_same_on_one_and_two_threads() {
    let (d1, d2) = (out_dir("t1"), out_dir("t2"));
    let s1 = run_small("1", &d1);
    let s2 = run_small("2", &d2);
    assert_eq!(
        std::fs::read_to_string(d1.join("summary.json")).unwrap(),
        std::fs::read_to_string(d2.join("summary.json")).unwrap()
    );
    assert_eq!(
        std::fs::read_to_string(d1.join("runs.csv")).unwrap(),
        std::fs::read_to_string(d2.join("runs.csv")).unwrap()
    );
    assert_eq!(s1, s2);
    // The summary describes what was asked and counts every feasible trial once per mode.
    assert_eq!(s1["trials"], 6);
    assert_eq!(s1["seed"], 5);
    let modes = s1["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 2);
    assert_eq!(modes[0]["mode"], "current");
    assert_eq!(modes[1]["mode"], "desired");
    let feasible = 6 - s1["infeasible_trials"].as_u64().unwrap();
    for m in modes {
        assert_eq!(m["runs"].as_u64().unwrap(), feasible);
        let reasons: u64 = m["stop_reasons"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
        assert_eq!(reasons, feasible);
        let binned: u64 =
            m["by_rotation"].as_array().unwrap().iter().map(|b| b["runs"].as_u64().unwrap()).sum();
        assert_eq!(binned, feasible);
        let rate = m["success_rate"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&rate));
    }
    // The table, the per-run CSV (one line per run plus the header) and the histograms are there.
    let md = std::fs::read_to_string(d1.join("summary.md")).unwrap();
    assert!(md.contains("| current |") && md.contains("| desired |"), "{md}");
    let csv = std::fs::read_to_string(d1.join("runs.csv")).unwrap();
    assert_eq!(csv.lines().count() as u64, 1 + 2 * feasible);
    for f in ["hist_iterations.png", "hist_final_image_error.png", "hist_grasp_error.png"] {
        let bytes = std::fs::read(d1.join(f)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{f}");
    }
    // Another seed gives other trials.
    let d3 = out_dir("seed6");
    let out = batch(&[
        "--trials",
        "6",
        "--seed",
        "6",
        "--jacobian",
        "current,desired",
        "--observations",
        "ideal",
        "--out",
        d3.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    assert_ne!(
        std::fs::read_to_string(d1.join("runs.csv")).unwrap(),
        std::fs::read_to_string(d3.join("runs.csv")).unwrap()
    );
    for d in [d1, d2, d3] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn a_rendered_batch_gives_the_same_summary_on_one_and_two_threads() {
    let (d1, d2) = (out_dir("r1"), out_dir("r2"));
    let go = |threads: &str, d: &Path| summary_text("2", "3", "planned", "rendered", threads, d);
    let (s1, s2) = (go("1", &d1), go("2", &d2));
    assert_eq!(s1, s2);
    let v: Value = serde_json::from_str(&s1).unwrap();
    assert_eq!(v["observations"], "rendered");
    let m = &v["modes"][0];
    assert_eq!(m["mode"], "planned");
    assert!(m["mark_lost_share"].as_f64().is_some());
    let csv = std::fs::read_to_string(d1.join("runs.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.contains(",frames_with_lost_mark,robot_time_s") && header.ends_with(",collisions"),
        "{header}"
    );
    assert!(m["runs_with_collision"].as_u64().is_some());
    for d in [d1, d2] {
        let _ = std::fs::remove_dir_all(d);
    }
}

fn assert_bad_input(args: &[&str], needle: &str) {
    common::assert_bad_input(&batch(args), needle);
}

#[test]
fn bad_input_exits_2_with_one_line() {
    let d = out_dir("bad");
    let o = d.to_str().unwrap();
    assert_bad_input(&["--trials", "0", "--out", o], "--trials");
    assert_bad_input(&["--trials", "2", "--jacobian", "current,exact", "--out", o], "exact");
    assert_bad_input(&["--trials", "2", "--jacobian", "current,current", "--out", o], "twice");
    assert_bad_input(&["--trials", "2", "--observations", "camera", "--out", o], "--observations");
    assert_bad_input(&["--trials", "2", "--threads", "0", "--out", o], "--threads");
    assert_bad_input(&["--trials", "2", "--max-rotation-deg", "200", "--out", o], "max_rotation_deg");
    assert_bad_input(
        &["--trials", "2", "--scenario", "/nonexistent/s.toml", "--out", o],
        "/nonexistent/s.toml",
    );
    let typo = std::env::temp_dir().join(format!("servograsp-batch-{}-typo.toml", std::process::id()));
    std::fs::write(&typo, "[camera]\nnoise_pix = 0.5\n").unwrap();
    assert_bad_input(&["--trials", "2", "--scenario", typo.to_str().unwrap(), "--out", o], "noise_pix");
    let _ = std::fs::remove_file(typo);
    let _ = std::fs::remove_dir_all(d);
}
