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
    // Every perturbation key at 1e308 (and at infinity, which JSON spells 1e400) names itself and its range.
    for (key, max) in sim::batch::Perturbation::BOUNDS {
        for value in ["1e308", "1e400", "-1"] {
            let p = tmp(&format!("huge-{key}.json"));
            std::fs::write(&p, format!(r#"{{"{key}": {value}}}"#)).unwrap();
            let o = run(&["batch", "--trials", "2", "--perturbation", &s(&p), "--out", &out]);
            if value == "1e400" {
                // serde_json refuses a number beyond f64 at parse time, with its position.
                refused(&o, 2, &["perturbation", "out of range"]);
            } else {
                refused(&o, 2, &[key, &format!("[0, {max}]")]);
            }
        }
    }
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

/// The unit cube's JSON with `extra` vertices and the faces of `copies` cubes shifted 0.3 m apart.
fn cube_model(copies: usize, extra: &[[f64; 3]]) -> String {
    let corners = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]];
    let quads = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]];
    let mut vertices: Vec<[f64; 3]> = Vec::new();
    let mut faces: Vec<[usize; 4]> = Vec::new();
    for c in 0..copies {
        let shift = 0.3 * c as f64;
        faces.extend(quads.iter().map(|q| q.map(|i| i + vertices.len())));
        vertices.extend(
            corners.iter().map(|p| [0.1 * p[0] as f64 + shift, 0.08 * p[1] as f64, 0.06 * p[2] as f64]),
        );
    }
    vertices.extend_from_slice(extra);
    serde_json::json!({"vertices": vertices, "faces": faces}).to_string()
}

#[test]
fn a_model_the_planner_refuses_is_bad_input_in_plan_and_in_run() {
    let cases = [
        ("stray.json", cube_model(1, &[[8.0, 0.0, 0.0]]), "vertex 8 belongs to no face"),
        ("two.json", cube_model(2, &[]), "2 disjoint solids"),
    ];
    for (name, model, needle) in cases {
        let m = tmp(name);
        std::fs::write(&m, model).unwrap();
        refused(&run(&["plan", "--object", &s(&m)]), 2, &["--object", needle]);
        let sc = scenario(
            &format!("{name}.toml"),
            &format!("[object]\nmodel = \"{}\"\n[camera]\nobservations = \"ideal\"\n", s(&m)),
        );
        refused(&run(&["plan", "--scenario", &sc]), 2, &["object", needle]);
        // The same model in a scenario: bad input (exit 2) in `run` too, not "no feasible grasp" (exit 3).
        refused(&run(&["run", "--scenario", &sc, "--out", &s(&tmp("run-model"))]), 2, &["object", needle]);
    }
}

#[test]
fn scenario_parse_errors_name_the_key_in_plain_words_on_one_line() {
    let cases = [
        ("gain.toml", "[servo]\ngain = 1e308\n", ["servo.gain (line 2", "`1e308`"]),
        ("latency_float.toml", "[arm]\nlatency_periods = 4e9\n", ["arm.latency_periods", "whole number"]),
        ("latency_neg.toml", "[arm]\nlatency_periods = -1\n", ["arm.latency_periods", "from 0 to"]),
        ("width.toml", "[camera.intrinsics]\nwidth = \"x\"\n", ["camera.intrinsics.width", "whole number"]),
    ];
    for (name, text, needles) in cases {
        let p = scenario(name, text);
        for args in
            [vec!["run", "--scenario", &p], vec!["batch", "--trials", "1", "--scenario", &p, "--out", "x"]]
        {
            let o = run(&args);
            refused(&o, 2, &needles);
            let err = String::from_utf8_lossy(&o.stderr);
            for rust in ["u32", "u64", "f64", "struct ", "TOML parse error", "^^^"] {
                assert!(!err.contains(rust), "`{rust}` in {err}");
            }
        }
    }
}

#[test]
fn a_run_leaves_whole_files_and_no_temporary_ones() {
    let out = tmp("run-whole");
    let o = run(&["run", "--observations", "ideal", "--out", &s(&out)]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.starts_with('.')), "temporary files left: {names:?}");
    for n in ["report.json", "trace.csv", "index.html", "error.png", "view_first.png"] {
        assert!(names.iter().any(|x| x == n), "{n} missing from {names:?}");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["converged"], serde_json::json!(true));
}

#[test]
fn an_input_beyond_the_size_bound_is_refused_before_parsing() {
    // 17 MiB of `[0],`: read as a JSON value it would take about 0.8 GB; refused from its size.
    let p = tmp("big.json");
    let mut text = String::from("{\"object_points\": [");
    text.push_str(&"[0],".repeat((17 << 20) / 4));
    text.push_str("[0]]}");
    std::fs::write(&p, text).unwrap();
    refused(&run(&["align", "--input", &s(&p)]), 2, &["larger than 16 MiB"]);
    std::fs::remove_file(&p).ok();
}

#[test]
fn a_null_coordinate_is_named_in_plain_words() {
    // Found by bench/fuzz_cli.py: `expected f64;` leaked serde's type name.
    let input = serde_json::json!({
        "object_points": [[0.0, 0.0, 0.0], [0.1, null, 0.0], [0.1, 0.1, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1], [0.1, 0.0, 0.1]],
        "image_points": [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0], [9.0, 1.0], [2.0, 3.0]],
        "gripper_points": [[0.0, 0.0, -0.1], [0.02, 0.0, -0.1], [0.0, 0.02, -0.1], [0.0, 0.0, -0.12]],
        "object_T_gripper": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.2], [0, 0, 0, 1]],
        "image_size": [640, 480],
    });
    let o = run_stdin(&["align", "--input", "-"], &input.to_string());
    refused(&o, 2, &["object_points[1]", "expected a number"]);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("f64"));
}

/// The pose example of docs/pose.md, as a file.
fn pose_example() -> String {
    let p = tmp("pose-example.json");
    std::fs::write(
        &p,
        r#"{"intrinsics": {"fx": 800, "fy": 800, "cx": 319.5, "cy": 239.5},
            "model_points": [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]],
            "image_points": [[339.5, 229.5], [436.0, 228.0], [340.1, 326.2], [341.3, 231.0]]}"#,
    )
    .unwrap();
    s(&p)
}

#[test]
fn every_printing_command_ends_quietly_on_a_closed_standard_output() {
    let frames = tmp("closed-frames");
    std::fs::create_dir_all(&frames).unwrap();
    let frame = s(&frames.join("f0.png"));
    assert_eq!(run(&["render", "--out", &frame]).status.code(), Some(0));
    let pattern = format!("{}/f*.png", frames.display());
    let pose = pose_example();
    let rendered = s(&tmp("closed-render.png"));
    let out = s(&tmp("closed-run"));
    let commands: [&[&str]; 7] = [
        &["render", "--out", &rendered],
        &["marks", "--image", &frame],
        &["track", "--images", &pattern],
        &["pose", "--input", &pose],
        &["calibrate", "--simulate", "--stations", "6"],
        &["plan", "--object", "builtin:house"],
        &["run", "--observations", "ideal", "--out", &out],
    ];
    for args in commands {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let o = bin().args(args).stdin(Stdio::null()).stdout(writer).stderr(Stdio::piped()).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {err}");
        // Warnings of a successful command may go to stderr; never a panic or an error.
        assert!(!err.contains("internal error") && !err.contains("cannot write"), "{args:?}: {err}");
    }
}

#[test]
fn servo_keys_are_named_with_their_range_in_every_input() {
    // Scenarios: `[servo]`.
    for (text, needles) in [
        ("[servo]\nborder_margin_px = nan\n", ["servo.border_margin_px", "[0, 10000]"]),
        ("[servo]\npath_lag_px = 0\n", ["servo.path_lag_px", "(0, 10000]"]),
        ("[servo]\ndamping = 0.0\n", ["servo.damping", "(0, 1000]"]),
    ] {
        let p = scenario("servo-range.toml", text);
        refused(&run(&["run", "--scenario", &p, "--out", &s(&tmp("never"))]), 2, &needles);
    }
    // `step`'s, `step --stream`'s and the ROS 2 goal file's `config`.
    let goal = serde_json::json!([[420.0, 310.0], [240.0, 310.0], [240.0, 170.0], [400.0, 160.0]]);
    let mut input: serde_json::Value = serde_json::from_str(&step_input(640, goal.clone())).unwrap();
    input["config"] = serde_json::json!({"path_lag_px": 0.0});
    refused(
        &run_stdin(&["step", "--input", "-"], &input.to_string()),
        2,
        &["config.path_lag_px", "(0, 10000]"],
    );
    let mut setup = input.clone();
    setup.as_object_mut().unwrap().remove("image");
    setup["config"] = serde_json::json!({"border_margin_px": -1.0});
    let o = run_stdin(&["step", "--stream"], &format!("{setup}\n"));
    refused(&o, 2, &["config.border_margin_px", "[0, 10000]"]);
    let g = tmp("goal-range.json");
    setup["config"] = serde_json::json!({"min_depth_m": -1.0});
    std::fs::write(&g, setup.to_string()).unwrap();
    refused(&run(&["ros2", "servo", "--goal", &s(&g)]), 2, &["config.min_depth_m", "[0, 100]"]);
}

#[test]
fn latency_of_fifty_million_periods_is_refused_with_its_bound() {
    // 5e7 periods took 2.3 GB before the bound; as a float it is a parse error naming the key.
    for (name, text) in [
        ("lat-int.toml", "[arm]\nlatency_periods = 50000000\n"),
        ("lat-float.toml", "[arm]\nlatency_periods = 5e7\n"),
    ] {
        let p = scenario(name, text);
        refused(&run(&["run", "--scenario", &p, "--out", &s(&tmp("never"))]), 2, &["arm.latency_periods"]);
    }
}
