//! `servograsp render`, `marks` and `track` end to end on rendered frames, and their bad-input cases.

mod common;

use common::assert_one_line_error;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_servograsp"))
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("servograsp-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

fn json(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn points(v: &serde_json::Value) -> Vec<[f64; 2]> {
    v.as_array().unwrap().iter().map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()]).collect()
}

fn render(dir: &Path, name: &str, seed: u64) -> Vec<[f64; 2]> {
    let p = dir.join(name);
    let out = run(&["render", "--out", p.to_str().unwrap(), "--seed", &seed.to_string(), "--noise", "3"]);
    points(&json(&out)["marks"])
}

#[test]
fn marks_finds_the_rendered_marks_at_their_analytic_centres() {
    let dir = tmpdir("marks");
    let truth = render(&dir, "f.png", 1);
    let img = dir.join("f.png");
    let out = json(&run(&["marks", "--image", img.to_str().unwrap(), "--expect", "4"]));
    let found = points(&out["marks"]);
    assert_eq!(found.len(), 4);
    assert_eq!(out["areas"].as_array().unwrap().len(), 4);
    for t in &truth {
        let d = found.iter().map(|f| (f[0] - t[0]).hypot(f[1] - t[1])).fold(f64::INFINITY, f64::min);
        // The default scenario's first frame: marks next to posts and plate edges, one near the border.
        assert!(d < 0.25, "mark {t:?} found {d} px off");
    }
    // Too many expected: exit 3 with the reason.
    let out = run(&["marks", "--image", img.to_str().unwrap(), "--expect", "7"]);
    assert_one_line_error(&out, 3, "expected 7");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn track_keeps_each_mark_in_its_place_and_labels_with_a_model() {
    let dir = tmpdir("track");
    let mut truths = Vec::new();
    for i in 0..3 {
        truths.push(render(&dir, &format!("frame{i}.png"), 10 + i));
    }
    let pattern = format!("{}/frame*.png", dir.display());
    let model = dir.join("model.json");
    let marks: Vec<String> =
        // The default scenario's marks (`render` draws its first frame).
        [[0.05, 0.04, -0.07], [-0.05, 0.04, -0.10], [-0.05, -0.04, -0.07], [0.04, -0.05, -0.12]]
            .iter()
            .map(|m| format!("[{}, {}, {}]", m[0], m[1], m[2]))
            .collect();
    std::fs::write(
        &model,
        format!(
            r#"{{"intrinsics": {{"fx": 800, "fy": 800, "cx": 319.5, "cy": 239.5}}, "marks": [{}]}}"#,
            marks.join(",")
        ),
    )
    .unwrap();
    let out = run(&["track", "--images", &pattern, "--model", model.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 3);
    for (i, l) in lines.iter().enumerate() {
        assert_eq!(l["frame"], format!("frame{i}.png"));
        let got = points(&l["marks"]);
        // With the model, mark j of the output is B_j, which the renderer lists in the same order.
        for (g, t) in got.iter().zip(&truths[i]) {
            assert!((g[0] - t[0]).hypot(g[1] - t[1]) < 0.25, "frame {i}: {g:?} vs {t:?}");
        }
    }
    // Bad inputs: no file matches; a typo in the model.
    assert_one_line_error(&run(&["track", "--images", &format!("{}/none*.png", dir.display())]), 2, "");
    std::fs::write(&model, r#"{"intrinsics": {"fx": 800, "fy": 800, "cx": 319.5, "cy": 239.5}, "mark": []}"#)
        .unwrap();
    let out = run(&["track", "--images", &pattern, "--model", model.to_str().unwrap()]);
    assert_one_line_error(&out, 2, "mark");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn with_distorted_intrinsics_marks_and_track_print_pinhole_pixels() {
    let dir = tmpdir("distortion");
    render(&dir, "frame0.png", 5);
    render(&dir, "frame1.png", 6);
    let img = dir.join("frame0.png");
    let k = dir.join("k.json");
    std::fs::write(
        &k,
        r#"{"fx": 800, "fy": 800, "cx": 319.5, "cy": 239.5, "distortion": {"k1": -0.3, "k2": 0.1, "p1": 0.002}}"#,
    )
    .unwrap();
    let cam = geometry::Intrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480)
        .with_distortion(geometry::Distortion::from_opencv([-0.3, 0.1, 0.002, 0.0, 0.0]));
    let seen = points(&json(&run(&["marks", "--image", img.to_str().unwrap(), "--expect", "4"]))["marks"]);
    let args =
        ["marks", "--image", img.to_str().unwrap(), "--expect", "4", "--intrinsics", k.to_str().unwrap()];
    let pinhole = points(&json(&run(&args))["marks"]);
    // Round trip: distorting the printed pinhole pixels gives the measured ones back.
    let mut moved = 0.0f64;
    for (p, s) in pinhole.iter().zip(&seen) {
        let back = cam.distort_pixel(&geometry::Point2::new(p[0], p[1]));
        assert!((back.x - s[0]).hypot(back.y - s[1]) < 1e-6, "{p:?} -> {back} vs {s:?}");
        moved = moved.max((p[0] - s[0]).hypot(p[1] - s[1]));
    }
    assert!(moved > 0.5, "the distortion moved the marks by {moved} px only");
    let pattern = format!("{}/frame*.png", dir.display());
    let lines = |extra: &[&str]| -> Vec<Vec<[f64; 2]>> {
        let mut a = vec!["track", "--images", &pattern];
        a.extend_from_slice(extra);
        let out = run(&a);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8(out.stdout).unwrap();
        text.lines()
            .map(|l| points(&serde_json::from_str::<serde_json::Value>(l).unwrap()["marks"]))
            .collect()
    };
    let (plain, undist) = (lines(&[]), lines(&["--intrinsics", k.to_str().unwrap()]));
    for (fp, fu) in plain.iter().zip(&undist) {
        for (s, p) in fp.iter().zip(fu) {
            let back = cam.distort_pixel(&geometry::Point2::new(p[0], p[1]));
            assert!((back.x - s[0]).hypot(back.y - s[1]) < 1e-6);
        }
    }
    // A typo in the intrinsics is bad input.
    std::fs::write(&k, r#"{"fx": 800, "fy": 800, "cx": 319.5, "cy": 239.5, "distorsion": {}}"#).unwrap();
    assert_one_line_error(&run(&args), 2, "distorsion");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn unreadable_empty_and_invalid_inputs_are_clear_errors() {
    let dir = tmpdir("bad");
    let missing = dir.join("missing.png");
    assert_one_line_error(&run(&["marks", "--image", missing.to_str().unwrap()]), 2, "");
    let garbage = dir.join("garbage.png");
    std::fs::write(&garbage, b"not an image").unwrap();
    let out = run(&["marks", "--image", garbage.to_str().unwrap()]);
    assert_one_line_error(&out, 2, "garbage.png");
    let empty = dir.join("empty.pgm");
    std::fs::write(&empty, b"").unwrap();
    assert_one_line_error(&run(&["marks", "--image", empty.to_str().unwrap()]), 2, "");
    // A blank image: no marks, and with --expect a task failure (exit 3).
    let blank = dir.join("blank.pgm");
    let mut pgm = b"P5\n64 48\n255\n".to_vec();
    pgm.extend(std::iter::repeat_n(40u8, 64 * 48));
    std::fs::write(&blank, &pgm).unwrap();
    let out = json(&run(&["marks", "--image", blank.to_str().unwrap()]));
    assert!(out["marks"].as_array().unwrap().is_empty());
    assert_one_line_error(&run(&["marks", "--image", blank.to_str().unwrap(), "--expect", "4"]), 3, "");
    assert_one_line_error(&run(&["marks", "--image", blank.to_str().unwrap(), "--min-radius=-1"]), 2, "");
    assert_one_line_error(
        &run(&["render", "--out", dir.join("x.png").to_str().unwrap(), "--noise=-2"]),
        2,
        "",
    );
    assert_one_line_error(&run(&["render", "--out", "/nonexistent-dir/x.png"]), 2, "");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn marks_with_a_coplanar_model_lists_the_plates_marks_in_the_models_order() {
    // A frame of the independent plate generator (crates/vision/tests/data/marks) and its plate's pattern.
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../vision/tests/data/marks");
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("truth.json")).unwrap()).unwrap();
    let marks: Vec<String> = truth["plate"]["marks_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| format!("[{}, {}, 0.0]", m[0], m[1]))
        .collect();
    let dir = tmpdir("marks-model");
    let model = dir.join("plate.json");
    std::fs::write(
        &model,
        format!(r#"{{"intrinsics": {}, "marks": [{}]}}"#, truth["intrinsics"], marks.join(",")),
    )
    .unwrap();
    let frame = truth["frames"].as_array().unwrap().iter().find(|f| f["sequence"].is_null()).unwrap();
    let image = data.join(frame["file"].as_str().unwrap());
    let marks_with_model = || {
        run(&[
            "marks",
            "--image",
            image.to_str().unwrap(),
            "--expect",
            "4",
            "--model",
            model.to_str().unwrap(),
        ])
    };
    let out = marks_with_model();
    let got = points(&json(&out)["marks"]);
    let want = points(&frame["marks"]);
    assert_eq!(got.len(), 4);
    for (g, t) in got.iter().zip(&want) {
        assert!((g[0] - t[0]).hypot(g[1] - t[1]) < 0.5, "{g:?} vs {t:?}");
    }
    // A pattern the plate does not carry (4 marks nearly in a row) fits no set: exit 3.
    std::fs::write(
        &model,
        format!(
            r#"{{"intrinsics": {}, "marks": [[0, 0, 0], [0.1, 0.005, 0], [0.2, 0, 0], [0.3, 0.01, 0]]}}"#,
            truth["intrinsics"]
        ),
    )
    .unwrap();
    let out = marks_with_model();
    assert_one_line_error(&out, 3, "projected marks");
    std::fs::remove_dir_all(&dir).ok();
}
