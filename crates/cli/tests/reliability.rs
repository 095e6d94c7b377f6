//! Reliability regressions: no panic reachable from the command line (closed standard output, unbounded
//! ranges and sizes), one stderr line on exit 2 or 3 that names the field and its accepted range, output
//! files written whole or not at all.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_servograsp"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("servograsp-reliability-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn run(args: &[&str]) -> Output {
    bin().args(args).stdin(Stdio::null()).output().unwrap()
}

fn run_stdin(args: &[&str], input: &str) -> Output {
    let mut child =
        bin().args(args).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let _ = child.stdin.take().unwrap().write_all(input.as_bytes());
    child.wait_with_output().unwrap()
}

/// Asserts exit `code`, exactly one non-empty stderr line containing every `needle`, and (exit 2) nothing
/// on stdout.
fn refused(out: &Output, code: i32, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "stderr: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "one stderr line expected: {err:?}");
    assert!(!lines[0].trim().is_empty());
    for n in needles {
        assert!(lines[0].contains(n), "`{n}` missing from: {}", lines[0]);
    }
    if code == 2 {
        assert!(out.stdout.is_empty(), "nothing on stdout for bad input");
    }
}

fn scenario(name: &str, toml: &str) -> String {
    let p = tmp(name);
    std::fs::write(&p, toml).unwrap();
    s(&p)
}

#[test]
fn a_closed_standard_output_ends_quietly() {
    // The pipe's reading end is closed before the command writes: every write fails with EPIPE.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = bin()
        .args(["plan", "--object", "builtin:box"])
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.stderr.is_empty(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn parser_errors_are_one_line() {
    refused(&run(&["plan", "--objectx", "builtin:box"]), 2, &["--objectx"]);
    refused(&run(&[]), 2, &["subcommand"]);
    refused(&run(&["batch", "--trials", "x", "--out", "o"]), 2, &["--trials"]);
}

#[test]
fn unbounded_scenario_values_are_refused_with_their_range() {
    let cases = [
        (
            "random_translation.toml",
            "[start]\nrandom_max_translation_m = inf\n",
            "start.random_max_translation_m",
        ),
        ("random_translation_nan.toml", "[start]\nrandom_max_translation_m = nan\n", "[0, 1]"),
        ("random_rotation.toml", "[start]\nrandom_max_rotation_deg = inf\n", "start.random_max_rotation_deg"),
        ("latency.toml", "[arm]\nlatency_periods = 4000000000\n", "arm.latency_periods: must be 0 to 1000"),
        ("path_lag.toml", "[servo]\npath_lag_px = 0\n", "servo.path_lag_px: must be a finite number in (0"),
        ("margin.toml", "[servo]\nborder_margin_px = nan\n", "servo.border_margin_px"),
        ("camera_nan.toml", "[camera]\nposition_m = [nan, 0.0, 1.0]\n", "camera.position_m[0]"),
        ("iterations.toml", "[servo]\nmax_iterations = 4000000000\n", "servo.max_iterations: must be 0 to"),
    ];
    for (name, text, needle) in cases {
        let p = scenario(name, text);
        refused(&run(&["run", "--scenario", &p, "--out", &s(&tmp("never"))]), 2, &[needle]);
    }
    let big = "[camera.intrinsics]\nfx = 800.0\nfy = 800.0\ncx = 8191.5\ncy = 8191.5\nwidth = 16384\nheight = 16384\n";
    let p = scenario("big_camera.toml", big);
    refused(&run(&["render", "--scenario", &p, "--out", &s(&tmp("big.png"))]), 2, &["8192"]);
    assert!(!tmp("big.png").exists());
}

#[test]
fn batch_sizes_and_ranges_are_bounded() {
    let out = s(&tmp("batch-never"));
    refused(&run(&["batch", "--trials", "4294967296", "--out", &out]), 2, &["--trials", "1000000"]);
    refused(
        &run(&["batch", "--trials", "2", "--threads", "100000", "--out", &out]),
        2,
        &["--threads", "256"],
    );
    let p = tmp("huge.json");
    std::fs::write(&p, r#"{"max_translation_m": 1e308}"#).unwrap();
    refused(
        &run(&["batch", "--trials", "2", "--perturbation", &s(&p), "--out", &out]),
        2,
        &["max_translation_m", "[0, 1]", "1e308"],
    );
}

#[test]
fn a_batch_with_no_feasible_trial_fails() {
    // The object stands 5 m from the arm: no draw reaches its pre-grasp.
    let p = scenario(
        "far.toml",
        "[object]\nposition_m = [5.0, 5.0]\n[grasp]\nsource = \"fixed\"\ngoal_source = \"truth\"\n",
    );
    let out = tmp("batch-far");
    let o = run(&["batch", "--trials", "1", "--observations", "ideal", "--scenario", &p, "--out", &s(&out)]);
    refused(&o, 3, &["no feasible trial"]);
}

#[test]
fn a_valid_run_that_cannot_be_done_exits_3() {
    let p = scenario(
        "far_run.toml",
        "[object]\nposition_m = [5.0, 5.0]\n[grasp]\nsource = \"fixed\"\ngoal_source = \"truth\"\n[camera]\nobservations = \"ideal\"\n",
    );
    refused(&run(&["run", "--scenario", &p, "--out", &s(&tmp("run-far"))]), 3, &["not reachable"]);
}

/// A PNG made of its signature and an IHDR chunk only: a header announcing `w x h` pixels.
fn png_header(w: u32, h: u32) -> Vec<u8> {
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = 0xFFFF_FFFFu32;
        for &b in bytes {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            }
        }
        !c
    }
    let mut chunk = b"IHDR".to_vec();
    chunk.extend_from_slice(&w.to_be_bytes());
    chunk.extend_from_slice(&h.to_be_bytes());
    chunk.extend_from_slice(&[8, 0, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend_from_slice(&13u32.to_be_bytes());
    png.extend_from_slice(&chunk);
    png.extend_from_slice(&crc32(&chunk).to_be_bytes());
    // An empty IDAT and the IEND chunk: the decoder reads the header up to the first IDAT.
    for name in [b"IDAT", b"IEND"] {
        png.extend_from_slice(&0u32.to_be_bytes());
        png.extend_from_slice(name);
        png.extend_from_slice(&crc32(name).to_be_bytes());
    }
    png
}

#[test]
fn images_beyond_the_pixel_budget_are_refused_from_their_header() {
    let p = tmp("huge.png");
    std::fs::write(&p, png_header(20000, 20000)).unwrap();
    refused(&run(&["marks", "--image", &s(&p)]), 2, &["20000x20000", "40000000"]);
    let o = run(&["locate", "--image", &s(&p), "--model", "none.json", "--camera-guess", "none.json"]);
    refused(&o, 2, &["20000x20000"]);
}

#[test]
fn an_unwritable_overlay_leaves_no_file() {
    let ov = tmp("overlay.bmp");
    let o = run(&[
        "locate",
        "--image",
        "x.png",
        "--model",
        "m.json",
        "--camera-guess",
        "g.json",
        "--overlay",
        &s(&ov),
    ]);
    refused(&o, 2, &["--overlay", ".png"]);
    assert!(!ov.exists());
    refused(&run(&["render", "--out", &s(&tmp("frame.bmp"))]), 2, &["--out"]);
    assert!(!tmp("frame.bmp").exists());
}

/// A PGM of `w x h` pixels, all black.
fn black_pgm(path: &Path, w: usize, h: usize) {
    let mut bytes = format!("P5\n{w} {h}\n255\n").into_bytes();
    bytes.resize(bytes.len() + w * h, 0);
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn track_refuses_a_frame_of_another_size_and_a_typo_in_intrinsics() {
    let dir = tmp("frames");
    std::fs::create_dir_all(&dir).unwrap();
    let first = dir.join("f0.png");
    let o = run(&["render", "--out", &s(&first)]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    black_pgm(&dir.join("f1.pgm"), 1, 1);
    let pattern = format!("{}/f*", dir.display());
    refused(&run(&["track", "--images", &pattern]), 2, &["f1.pgm", "1x1", "640x480"]);
    let model = tmp("track-model.json");
    std::fs::write(
        &model,
        r#"{"intrinsics": {"fx": 800, "fy": 800, "cx": 319.5, "cy": 239.5, "fxx": 1},
            "marks": [[0.05, 0.04, -0.07], [-0.05, 0.04, -0.1], [-0.05, -0.04, -0.07], [0.04, -0.05, -0.12]]}"#,
    )
    .unwrap();
    refused(&run(&["track", "--images", &pattern, "--model", &s(&model)]), 2, &["fxx"]);
}

fn step_input(width: u32, goal: serde_json::Value) -> String {
    serde_json::json!({
        "intrinsics": {"fx": 800.0, "fy": 800.0, "cx": 319.5, "cy": 239.5, "width": width, "height": 480},
        "marks": [[0.05, 0.04, -0.07], [-0.05, 0.04, -0.10], [-0.05, -0.04, -0.07], [0.04, -0.05, -0.12]],
        "image": [[400.0, 300.0], [250.0, 300.0], [250.0, 180.0], [380.0, 170.0]],
        "goal_image": goal,
    })
    .to_string()
}

#[test]
fn step_refuses_degenerate_goals_and_sizes() {
    let good = serde_json::json!([[420.0, 310.0], [240.0, 310.0], [240.0, 170.0], [400.0, 160.0]]);
    let o = run_stdin(&["step", "--input", "-"], &step_input(0, good));
    refused(&o, 2, &["intrinsics.width", "1 to"]);
    let one_pixel = serde_json::json!([[320.0, 240.0], [320.0, 240.0], [320.0, 240.0], [320.0, 240.0]]);
    refused(&run_stdin(&["step", "--input", "-"], &step_input(640, one_pixel)), 2, &["goal_image", "apart"]);
    let mut behind: serde_json::Value = serde_json::from_str(&step_input(
        640,
        serde_json::json!([[420.0, 310.0], [240.0, 310.0], [240.0, 170.0], [400.0, 160.0]]),
    ))
    .unwrap();
    behind["goal_camera_T_gripper"] = serde_json::json!([
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, -0.5],
        [0.0, 0.0, 0.0, 1.0]
    ]);
    refused(&run_stdin(&["step", "--input", "-"], &behind.to_string()), 2, &["behind the camera"]);
    // Serde's errors carry no Rust type names.
    let o = run_stdin(&["step", "--input", "-"], "[1, 2]");
    refused(&o, 2, &["invalid JSON"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("StepInput") && !err.contains("struct"), "{err}");
}
