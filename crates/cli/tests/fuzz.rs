//! Fuzzing on stable Rust: property tests over every JSON and TOML input type read by the command line
//! and over every image decoder entry, asserting "a clean error or a valid answer": never a panic, a
//! refusal that is one non-empty line with exit code 2 or 3 and no Rust type name, an answer whose numbers
//! are finite and within its quality gate, never a decoded image beyond the pixel budget. The inputs are
//! mutations of a seed corpus: the scenarios under `scenarios/`, the JSON examples of `docs/`, the built-in
//! models, `bench/fuzz_seeds/`, and valid documents of each input type made here from one consistent scene.
//!
//! Each property calls the function the command itself calls on the text it read (`servograsp::<command>`).
//! The default run is short (`PROPTEST_CASES` unset: 64 cases a property, fewer for the slow ones);
//! `PROPTEST_CASES=100000` runs 10^5 cases of every property (`bench/fuzz.sh`, `docs/reliability.md`).

use proptest::prelude::*;
use proptest::test_runner::TestCaseError;
use serde_json::{Value, json};

/// Values that break unchecked code: non-finite, huge, tiny, negative, larger than 32 bits.
const NASTY: [&str; 14] = [
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-300",
    "0",
    "-1",
    "4294967296",
    "4e9",
    "-0.0",
    "1e30",
    "18446744073709551615",
    "0.5",
];

/// One mutation of a text: a number replaced by a nasty value, a line deleted or duplicated, a cut, or a
/// byte replaced.
#[derive(Debug, Clone)]
enum Mutation {
    Number { nth: usize, value: usize },
    DeleteLine(usize),
    DuplicateLine(usize),
    Truncate(usize),
    Byte { at: usize, byte: u8 },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), 0..NASTY.len()).prop_map(|(nth, value)| Mutation::Number { nth, value }),
        1 => any::<usize>().prop_map(Mutation::DeleteLine),
        1 => any::<usize>().prop_map(Mutation::DuplicateLine),
        1 => any::<usize>().prop_map(Mutation::Truncate),
        1 => (any::<usize>(), any::<u8>()).prop_map(|(at, byte)| Mutation::Byte { at, byte }),
    ]
}

/// Byte ranges of the numbers in a text.
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts = b[i].is_ascii_digit() || (b[i] == b'-' && i + 1 < b.len() && b[i + 1].is_ascii_digit());
        if starts && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_')) {
            let j =
                i + 1 + b[i + 1..].iter().take_while(|c| c.is_ascii_digit() || b".eE-+".contains(c)).count();
            out.push((i, j));
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

fn apply(text: &str, m: &Mutation) -> Vec<u8> {
    let lines: Vec<&str> = text.lines().collect();
    match *m {
        Mutation::Number { nth, value } => {
            let nums = numbers(text);
            if nums.is_empty() {
                return text.as_bytes().to_vec();
            }
            let (a, b) = nums[nth % nums.len()];
            format!("{}{}{}", &text[..a], NASTY[value], &text[b..]).into_bytes()
        }
        Mutation::DeleteLine(i) if !lines.is_empty() => {
            let k = i % lines.len();
            lines
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != k)
                .map(|(_, l)| *l)
                .collect::<Vec<_>>()
                .join("\n")
                .into_bytes()
        }
        Mutation::DuplicateLine(i) if !lines.is_empty() => {
            let k = i % lines.len();
            let mut v = lines.clone();
            v.insert(k, lines[k]);
            v.join("\n").into_bytes()
        }
        Mutation::Truncate(i) => text.as_bytes()[..i % (text.len() + 1)].to_vec(),
        Mutation::Byte { at, byte } if !text.is_empty() => {
            let mut v = text.as_bytes().to_vec();
            let k = at % v.len();
            v[k] = byte;
            v
        }
        _ => text.as_bytes().to_vec(),
    }
}

fn mutate(seed: &str, ms: &[Mutation]) -> String {
    let mut text = seed.to_string();
    for m in ms {
        text = String::from_utf8_lossy(&apply(&text, m)).into_owned();
    }
    text
}

fn scenario_seeds() -> Vec<String> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios");
    let mut seeds: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "toml"))
        .map(|e| std::fs::read_to_string(e.path()).unwrap())
        .collect();
    seeds.sort();
    seeds.push(toml::to_string(&sim::scenario::Scenario::default()).unwrap());
    seeds
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(64), ..ProptestConfig::default() })]

    /// A mutated scenario parses and validates, or is refused with a message; a valid one gives a valid
    /// camera placement and object.
    #[test]
    fn scenarios_are_refused_or_valid(pick in any::<usize>(), ms in prop::collection::vec(mutation(), 1..4)) {
        let seeds = scenario_seeds();
        let text = mutate(&seeds[pick % seeds.len()], &ms);
        match servograsp::io::parse_scenario(&text, "fuzz.toml") {
            Ok(s) => {
                prop_assert!(s.camera.base_T_camera().is_ok());
                prop_assert!(s.object.polyhedron().is_ok());
                let k = s.camera.intrinsics;
                prop_assert!(k.width as u64 * k.height as u64 <= sim::scenario::MAX_IMAGE_PIXELS);
            }
            Err(e) => clean(&e, 2)?,
        }
    }

    /// Mutated object models (JSON and OBJ) are refused or are valid closed polyhedra.
    #[test]
    fn models_are_refused_or_valid(name in 0..5usize, obj in any::<bool>(), ms in prop::collection::vec(mutation(), 1..4)) {
        let p = geometry::polyhedron::Polyhedron::builtin(geometry::polyhedron::BUILTIN_NAMES[name]).unwrap();
        let seed = if obj { obj_text(&p) } else { json_text(&p) };
        let text = mutate(&seed, &ms);
        let path = if obj { "model.obj" } else { "model.json" };
        // `locate --model` reads any closed polyhedron; `plan --object` also needs one solid.
        match servograsp::locate::parse_model(&text, path) {
            Ok(q) => {
                prop_assert!(q.vertices().iter().all(|v| v.coords.iter().all(|c| c.is_finite())));
                prop_assert!(q.volume().is_finite());
            }
            Err(e) => clean(&e, 2)?,
        }
        match servograsp::plan::parse_object(&text, path) {
            Ok(q) => prop_assert!(planning::model::check_model(&q).is_ok()),
            Err(e) => clean(&e, 2)?,
        }
    }

    /// Mutated image files decode within the pixel budget or are refused.
    #[test]
    fn images_are_refused_or_within_budget(kind in 0..3usize, edits in prop::collection::vec((any::<usize>(), any::<u8>()), 0..6), cut in any::<usize>()) {
        let bytes = mutated_image(kind, &edits, cut);
        if let Ok(img) = vision::GrayImage::decode(&bytes) {
            prop_assert!(img.width() > 0 && img.height() > 0);
            prop_assert!((img.width() * img.height()) as u64 <= vision::image::MAX_DECODED_PIXELS);
            prop_assert_eq!(img.data().len(), img.width() * img.height());
        }
    }

    /// Headers announcing any size: refused beyond the budget before decoding.
    #[test]
    fn huge_headers_are_refused(w in 1u32..200_000, h in 1u32..200_000) {
        let pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
        let r = vision::GrayImage::decode(&pgm);
        prop_assert!(r.is_err());
        if w as u64 * h as u64 > vision::image::MAX_DECODED_PIXELS {
            let too_large = matches!(r, Err(vision::image::ImageError::TooLarge { .. }));
            prop_assert!(too_large);
        }
    }

    /// The pose estimator on arbitrary (also non-finite or degenerate) points: an error, or a finite pose
    /// whose reported RMS is finite.
    #[test]
    fn pose_is_an_error_or_finite(pts in prop::collection::vec((nasty_f64(), nasty_f64(), nasty_f64(), nasty_f64(), nasty_f64()), 0..9)) {
        let k = geometry::Intrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480);
        let model: Vec<geometry::Point3> = pts.iter().map(|p| geometry::Point3::new(p.0, p.1, p.2)).collect();
        let image: Vec<geometry::Point2> = pts.iter().map(|p| geometry::Point2::new(p.3, p.4)).collect();
        if let Ok(s) = estimation::pose::estimate(&k, &model, &image, &Default::default()) {
            prop_assert!(s.reprojection_rms_px.is_finite());
            prop_assert!(s.camera_T_model.translation.vector.iter().all(|v| v.is_finite()));
        }
    }
}

/// `PROPTEST_CASES` when set, else `default`.
fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(8), ..ProptestConfig::default() })]

    /// Mutated perturbation ranges are refused, or a trial drawn with them is a clean result (a trial or
    /// an infeasible draw), never a panic on a range that cannot be sampled.
    #[test]
    fn perturbations_are_refused_or_drawable(ms in prop::collection::vec(mutation(), 1..4), seed in any::<u64>()) {
        let text = mutate(&serde_json::to_string_pretty(&sim::batch::Perturbation::default()).unwrap(), &ms);
        let parsed = servograsp::batch::parse_perturbation(&text, "perturbation.json", None);
        if let Err(e) = &parsed {
            clean(e, 2)?;
        }
        if let Ok(p) = parsed {
            let mut base = sim::scenario::Scenario::default();
            base.grasp.source = sim::scenario::GraspSource::Fixed;
            base.grasp.position_m = [0.0, 0.0, 0.01];
            base.grasp.goal_source = sim::scenario::GoalSource::Truth;
            base.camera.observations = sim::scenario::Observations::Ideal;
            match sim::batch::draw_trial(&base, &p, seed, 0, 1) {
                Ok(t) => prop_assert!(t.start_rotation_deg.is_finite()),
                Err(e) => prop_assert!(!e.to_string().is_empty()),
            }
        }
    }
}

/// Mostly ordinary coordinates, sometimes a nasty value.
fn nasty_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -1.0f64..1.0,
        1 => prop::sample::select(vec![f64::NAN, f64::INFINITY, -1e308, 1e308, 0.0, 1e-300]),
    ]
}

fn json_text(p: &geometry::polyhedron::Polyhedron) -> String {
    let v: Vec<[f64; 3]> = p.vertices().iter().map(|v| [v.x, v.y, v.z]).collect();
    serde_json::json!({"vertices": v, "faces": p.faces()}).to_string()
}

fn obj_text(p: &geometry::polyhedron::Polyhedron) -> String {
    let mut s = String::new();
    for v in p.vertices() {
        s += &format!("v {} {} {}\n", v.x, v.y, v.z);
    }
    for f in p.faces() {
        let idx: Vec<String> = f.iter().map(|i| (i + 1).to_string()).collect();
        s += &format!("f {}\n", idx.join(" "));
    }
    s
}

/// The image seed of `kind` with bytes overwritten (`(offset, byte)`, offsets wrapped) and, one time in four,
/// truncated at `cut` (wrapped).
fn mutated_image(kind: usize, edits: &[(usize, u8)], cut: usize) -> Vec<u8> {
    let mut bytes = image_seed(kind);
    for &(at, b) in edits {
        let k = at % bytes.len();
        bytes[k] = b;
    }
    if cut.is_multiple_of(4) {
        bytes.truncate(cut % (bytes.len() + 1));
    }
    bytes
}

/// A small encoded image: PNG, PGM or JPEG of a 9x7 ramp.
fn image_seed(kind: usize) -> Vec<u8> {
    let mut img = vision::GrayImage::filled(9, 7, 0);
    for v in 0..7 {
        for u in 0..9 {
            img.set(u, v, (u * 25 + v * 9) as u8);
        }
    }
    let ext = ["png", "pgm", "jpg"][kind];
    // One file per call: the properties run on several threads.
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let path = std::env::temp_dir().join(format!("servograsp-fuzz-{}-{n}-seed.{ext}", std::process::id()));
    img.save(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).ok();
    bytes
}

// ---------------------------------------------------------------------------------------------------------
// The command line's JSON inputs, through the functions the commands call on the text they read.

/// Words that only a Rust type name or a parser's internals put in a message (as `bench/fuzz_cli.py`).
const LEAKS: [&str; 16] = [
    "expected struct ",
    "expected enum ",
    "expected u8",
    "expected u16",
    "expected u32",
    "expected u64",
    "expected usize",
    "expected i8",
    "expected i16",
    "expected i32",
    "expected i64",
    "expected f32",
    "expected f64",
    "TOML parse error",
    "^^^",
    "panicked",
];

/// A refusal the command line prints as it should: exit code `code` (2, or 3 when the task failed), one
/// non-empty line, no Rust type name.
fn clean(e: &servograsp::CliError, code: i32) -> Result<(), TestCaseError> {
    let line = e.line().unwrap_or_default();
    prop_assert!(e.exit_code() == code || e.exit_code() == 3, "exit {} for: {line}", e.exit_code());
    prop_assert!(line.len() > "servograsp: ".len() && !line.contains('\n'), "not one line: {line:?}");
    for leak in LEAKS {
        let at = line.find(leak);
        // `expected u8` inside `expected u8x` is no type name.
        let whole = at.is_some_and(|i| {
            !line[i + leak.len()..].starts_with(|c: char| c.is_ascii_alphanumeric() || c == '_')
        });
        prop_assert!(!whole, "`{leak}` in: {line}");
    }
    Ok(())
}

/// A subcommand's answer: a refusal passes [`clean`] (exit code 2 or 3), an answer passes `check` on its JSON.
fn refused_or<T: serde::Serialize>(
    answer: Result<T, servograsp::CliError>,
    check: impl FnOnce(&Value) -> Result<(), TestCaseError>,
) -> Result<(), TestCaseError> {
    match answer {
        Ok(out) => check(&serde_json::to_value(&out).unwrap()),
        Err(e) => clean(&e, 2),
    }
}

/// Whether every number under `v` is a finite number (serde_json writes NaN and infinity as `null`).
fn finite(v: &Value) -> bool {
    match v {
        Value::Number(n) => n.as_f64().is_some_and(f64::is_finite),
        Value::Array(a) => a.iter().all(finite),
        Value::Object(o) => o.values().all(finite),
        _ => false,
    }
}

/// The JSON examples of `docs/` (the fenced `json` blocks that parse), every command's seeds too: a document
/// of another command is a good wrong input.
fn doc_examples() -> &'static [String] {
    static EXAMPLES: std::sync::OnceLock<Vec<String>> = std::sync::OnceLock::new();
    EXAMPLES.get_or_init(read_doc_examples)
}

fn read_doc_examples() -> Vec<String> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs");
    let mut out = Vec::new();
    let mut paths: Vec<_> =
        std::fs::read_dir(dir).unwrap().filter_map(|e| e.ok()).map(|e| e.path()).collect();
    paths.sort();
    for path in paths.iter().filter(|p| p.extension().is_some_and(|x| x == "md")) {
        let text = std::fs::read_to_string(path).unwrap();
        for block in text.split("```json\n").skip(1) {
            let body = block.split("```").next().unwrap_or("");
            if serde_json::from_str::<Value>(body).is_ok() {
                out.push(body.to_string());
            }
        }
    }
    out
}

/// `seeds` and the docs' examples.
fn with_docs(mut seeds: Vec<String>) -> Vec<String> {
    seeds.extend_from_slice(doc_examples());
    seeds
}

/// The scene of the generated seeds: the camera of the default scenario's size, the gripper's 4 marks.
const FX: f64 = 800.0;
const CX: f64 = 319.5;
const CY: f64 = 239.5;
const MARKS: [[f64; 3]; 4] =
    [[0.05, 0.04, -0.07], [-0.05, 0.04, -0.10], [-0.05, -0.04, -0.07], [0.04, -0.05, -0.12]];

fn intrinsics_json() -> Value {
    json!({"fx": FX, "fy": FX, "cx": CX, "cy": CY, "width": 640, "height": 480})
}

/// A pose from roll, pitch, yaw (rad) and a translation (m).
fn iso(rpy: [f64; 3], t: [f64; 3]) -> nalgebra::Isometry3<f64> {
    nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(t[0], t[1], t[2]),
        nalgebra::UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// Row-major 4x4.
fn rows(p: &nalgebra::Isometry3<f64>) -> Value {
    let m = p.to_homogeneous();
    json!((0..4).map(|r| (0..4).map(|c| m[(r, c)]).collect::<Vec<_>>()).collect::<Vec<_>>())
}

/// The pixel of `p` (frame `b`) seen through `camera_T_b`.
fn pixel(camera_T_b: &nalgebra::Isometry3<f64>, p: &[f64; 3]) -> [f64; 2] {
    let q = camera_T_b * nalgebra::Point3::new(p[0], p[1], p[2]);
    [FX * q.x / q.z + CX, FX * q.y / q.z + CY]
}

fn pixels(camera_T_b: &nalgebra::Isometry3<f64>, pts: &[[f64; 3]]) -> Vec<[f64; 2]> {
    pts.iter().map(|p| pixel(camera_T_b, p)).collect()
}

/// The gripper now and at the goal, seen by the camera.
fn gripper_now() -> nalgebra::Isometry3<f64> {
    iso([0.3, -0.2, 0.4], [0.05, -0.03, 0.75])
}

fn gripper_goal() -> nalgebra::Isometry3<f64> {
    iso([0.1, 0.05, 0.2], [0.0, 0.02, 0.6])
}

/// A box's corners (m): 8 points in general position for the alignment.
fn box_corners() -> Vec<[f64; 3]> {
    let mut v = Vec::new();
    for i in 0..8 {
        v.push([0.1 * (i & 1) as f64, 0.08 * ((i >> 1) & 1) as f64, 0.06 * ((i >> 2) & 1) as f64]);
    }
    v
}

fn pose_seeds() -> Vec<String> {
    let camera_T_model = iso([0.4, -0.3, 0.2], [-0.05, 0.02, 0.7]);
    let model = box_corners();
    let image = pixels(&camera_T_model, &model);
    let seeds = [
        json!({"intrinsics": {"fx": FX, "fy": FX, "cx": CX, "cy": CY}, "model_points": model, "image_points": image}),
        json!({"intrinsics": {"fx": FX, "fy": FX, "cx": CX, "cy": CY, "skew": 0.0}, "model_points": model,
               "image_points": image, "method": "posit"}),
        json!({"intrinsics": {"fx": FX, "fy": FX, "cx": CX, "cy": CY}, "model_points": model, "image_points": image,
               "method": "robust", "threshold_px": 2.0, "seed": 3}),
    ];
    with_docs(seeds.iter().map(Value::to_string).collect())
}

fn align_seeds() -> Vec<String> {
    let camera_T_object = iso([0.5, -0.4, 0.3], [-0.04, 0.03, 0.8]);
    let object = box_corners();
    let image = pixels(&camera_T_object, &object);
    let mut partial: Vec<Value> = image.iter().map(|p| json!(p)).collect();
    partial[7] = Value::Null;
    let object_T_gripper = iso([std::f64::consts::PI, 0.0, 0.0], [0.05, 0.04, 0.2]);
    let base = json!({"object_points": object, "image_points": image, "gripper_points": MARKS,
                      "object_T_gripper": rows(&object_T_gripper), "image_size": [640, 480]});
    let mut seeds = vec![base.clone()];
    for (key, value) in
        [("model", json!("square-pixels")), ("model", json!("focal-only")), ("image_points", json!(partial))]
    {
        let mut v = base.clone();
        v[key] = value;
        seeds.push(v);
    }
    with_docs(seeds.iter().map(Value::to_string).collect())
}

/// Noise-free stations of both setups, with and without the target's pixels.
fn calibrate_seeds() -> Vec<String> {
    let base_T_camera = iso([-2.0, 0.1, 0.3], [0.6, -0.4, 0.9]);
    let gripper_T_target = iso([0.1, -0.2, 0.3], [0.01, 0.02, 0.08]);
    let stations: Vec<_> = (0..8)
        .map(|i| {
            let a = i as f64;
            iso(
                [0.3 * (a * 0.7).sin(), 0.4 * (a * 1.3).cos(), 0.5 * a - 1.0],
                [0.4 + 0.05 * a, 0.1 * (a * 0.9).sin(), 0.3],
            )
        })
        .collect();
    let target = [[0.0, 0.0, 0.0], [0.03, 0.0, 0.0], [0.0, 0.03, 0.0], [0.03, 0.03, 0.01]];
    let camera_T_target: Vec<_> =
        stations.iter().map(|g| base_T_camera.inverse() * g * gripper_T_target).collect();
    let eye_to_hand = json!({"setup": "eye-to-hand", "robot_poses": stations.iter().map(rows).collect::<Vec<_>>(),
                             "camera_poses": camera_T_target.iter().map(rows).collect::<Vec<_>>()});
    let mut with_pixels = eye_to_hand.clone();
    with_pixels["image_points"] = json!({
        "intrinsics": {"fx": FX, "fy": FX, "cx": CX, "cy": CY},
        "target_points": target,
        "pixels": camera_T_target.iter().map(|c| pixels(c, &target)).collect::<Vec<_>>(),
        "pixel_sigma": 0.5,
    });
    let mut with_noise = eye_to_hand.clone();
    with_noise["noise"] = json!({"robot_rotation_rad": 0.001, "robot_translation_m": 0.0005,
                                 "camera_rotation_rad": 0.002, "camera_translation_m": 0.001});
    // Camera on the gripper: camera_T_target = (base_T_gripper gripper_T_camera)^-1 base_T_target.
    let gripper_T_camera = iso([0.0, 0.1, -0.1], [0.0, 0.05, 0.04]);
    let base_T_target = iso([0.0, 0.0, 0.2], [0.7, 0.0, 0.0]);
    let in_hand: Vec<_> = stations.iter().map(|g| (g * gripper_T_camera).inverse() * base_T_target).collect();
    let eye_in_hand = json!({"setup": "eye-in-hand", "robot_poses": stations.iter().map(rows).collect::<Vec<_>>(),
                             "camera_poses": in_hand.iter().map(rows).collect::<Vec<_>>()});
    with_docs([eye_to_hand, with_pixels, with_noise, eye_in_hand].iter().map(Value::to_string).collect())
}

fn step_seeds() -> Vec<String> {
    let base = json!({"intrinsics": intrinsics_json(), "marks": MARKS, "image": pixels(&gripper_now(), &MARKS),
                      "goal_image": pixels(&gripper_goal(), &MARKS)});
    let mut given = base.clone();
    given["camera_T_gripper"] = rows(&gripper_now());
    given["goal_camera_T_gripper"] = rows(&gripper_goal());
    given["config"] = json!({"gain": {"far": 0.5, "near": 0.5, "scale_px": 50.0}});
    // The second step of a loop: the first step's state passed back.
    let first = servograsp::step::answer(&base.to_string(), "seed").unwrap();
    let mut second = base.clone();
    second["state"] = first.state().clone();
    with_docs([base, given, second].iter().map(Value::to_string).collect())
}

/// `step --stream`: a setup line and frame lines.
fn stream_seeds() -> (Vec<String>, Vec<String>) {
    let setup = json!({"intrinsics": intrinsics_json(), "marks": MARKS, "goal_image": pixels(&gripper_goal(), &MARKS)});
    let mut pre = setup.clone();
    pre["pre_grasp_image"] = json!(pixels(&iso([0.1, 0.05, 0.2], [0.0, 0.02, 0.7]), &MARKS));
    pre["loop"] = json!({"max_lost_frames": 3, "max_frames": 100});
    let frames: Vec<String> = (0..4)
        .map(|i| {
            let mut m: Vec<Value> = pixels(&gripper_now(), &MARKS).iter().map(|p| json!(p)).collect();
            if i == 3 {
                m[2] = Value::Null;
            }
            json!({"stamp_s": 0.04 * i as f64, "marks": m}).to_string()
        })
        .collect();
    (with_docs(vec![setup.to_string(), pre.to_string()]), frames)
}

fn goal_seeds() -> Vec<String> {
    let base = json!({"intrinsics": intrinsics_json(), "marks": MARKS, "goal_image": pixels(&gripper_goal(), &MARKS)});
    let mut given = base.clone();
    given["goal_camera_T_gripper"] = rows(&gripper_goal());
    given["config"] = json!({"max_iterations": 500});
    with_docs([base, given].iter().map(Value::to_string).collect())
}

fn locate_seeds() -> (Vec<String>, Vec<String>) {
    let house = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../bench/fuzz_seeds/house.guess.json"
    ))
    .unwrap();
    let guess = json!({"intrinsics": {"fx": FX, "fy": FX, "cx": CX, "cy": CY}, "camera_T_object": rows(&gripper_now())});
    let grasp = json!({"object_T_gripper": rows(&gripper_goal()), "gripper_points": MARKS});
    (with_docs(vec![house, guess.to_string()]), with_docs(vec![grasp.to_string()]))
}

fn track_seeds() -> Vec<String> {
    with_docs(vec![json!({"intrinsics": intrinsics_json(), "marks": MARKS}).to_string()])
}

fn gripper_seeds() -> Vec<String> {
    with_docs(vec![serde_json::to_string_pretty(&planning::Gripper::default()).unwrap()])
}

/// One seed of `seeds`, mutated.
fn pick_mutated(seeds: &[String], pick: usize, ms: &[Mutation]) -> String {
    mutate(&seeds[pick % seeds.len()], ms)
}

fn mutations() -> impl Strategy<Value = Vec<Mutation>> {
    prop::collection::vec(mutation(), 1..4)
}

/// The field of a mutated document, when it is still JSON.
fn field_of(text: &str, key: &str) -> Option<f64> {
    serde_json::from_str::<Value>(text).ok()?.get(key)?.as_f64()
}

/// One proptest per JSON-in, JSON-out subcommand: a mutated seed is refused cleanly (exit 2 or 3), or the answer
/// passes the command's check (given the mutated text and the answer as JSON).
macro_rules! refused_or_sound {
    ($($(#[$doc:meta])* $name:ident: $seeds:ident => $answer:path, $check:ident;)*) => {
        proptest! {
            #![proptest_config(ProptestConfig { cases: cases(64), ..ProptestConfig::default() })]
            $($(#[$doc])* #[test] fn $name(pick in any::<usize>(), ms in mutations()) {
                let text = pick_mutated(&$seeds(), pick, &ms);
                refused_or($answer(&text, "fuzz"), |v| $check(&text, v))?;
            })*
        }
    };
}

refused_or_sound! {
    /// `pose`: a refusal, or a finite pose within its quality gate.
    pose_inputs_are_refused_or_answered: pose_seeds => servograsp::pose::answer, pose_is_sound;
    /// `align`: a refusal, or a finite camera whose inliers reproject within its threshold.
    align_inputs_are_refused_or_answered: align_seeds => servograsp::align::answer, align_is_sound;
    /// `step`: a refusal, or a finite twist and poses.
    step_inputs_are_refused_or_answered: step_seeds => servograsp::step::answer, step_is_sound;
}

/// A pose answer: finite, its covariance null where it is undefined (a singular normal matrix) else finite, its
/// RMS within the gate.
fn pose_is_sound(text: &str, v: &Value) -> Result<(), TestCaseError> {
    prop_assert!(finite(&v["camera_T_model"]), "{v}");
    prop_assert!(v["covariance"].is_null() || finite(&v["covariance"]), "{v}");
    let gate = field_of(text, "threshold_px").unwrap_or(0.0).max(estimation::quality::POSE_MAX_RMS_PX);
    prop_assert!(v["reprojection_rms_px"].as_f64().is_some_and(|r| r <= gate), "{v}");
    Ok(())
}

/// An alignment answer: a finite camera and goal, the inliers within the threshold.
fn align_is_sound(_text: &str, v: &Value) -> Result<(), TestCaseError> {
    let gate = estimation::alignment::AlignOptions::default().inlier_threshold_px;
    prop_assert!(finite(&v["camera_matrix"]) && finite(&v["goal_image_points"]), "{v}");
    prop_assert!(v["reprojection_rms_px"].as_f64().is_some_and(|r| r <= gate + 1e-9), "{v}");
    Ok(())
}

/// A step answer: a finite twist and poses.
fn step_is_sound(_text: &str, v: &Value) -> Result<(), TestCaseError> {
    let poses = finite(&v["camera_T_gripper"]) && finite(&v["goal_camera_T_gripper"]);
    prop_assert!(finite(&v["twist"]) && poses, "{v}");
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(64), ..ProptestConfig::default() })]

    /// `step --stream`: a mutated setup is refused or gives a controller, whose mutated frame lines are
    /// refused or answered with a finite twist.
    #[test]
    fn stream_lines_are_refused_or_answered(pick in any::<usize>(), ms in mutations(), frame_ms in prop::collection::vec(mutations(), 4)) {
        let (setups, frames) = stream_seeds();
        let setup = pick_mutated(&setups, pick, &ms);
        match servograsp::step::stream::controller(&setup, "line 1") {
            Ok(mut c) => {
                for (n, (line, fm)) in frames.iter().zip(&frame_ms).enumerate() {
                    match servograsp::step::stream::step_line(&mut c, &mutate(line, fm), n + 2) {
                        Ok(out) => {
                            let v = serde_json::to_value(&out).unwrap();
                            prop_assert!(finite(&v["twist"]) && finite(&v["stamp_s"]), "{v}");
                        }
                        Err(e) => clean(&e, 2)?,
                    }
                }
            }
            Err(e) => clean(&e, 2)?,
        }
    }

    /// `ros2 servo --goal`: a refusal or a controller.
    #[test]
    fn goal_files_are_refused_or_accepted(pick in any::<usize>(), ms in mutations()) {
        let text = pick_mutated(&goal_seeds(), pick, &ms);
        if let Err(e) = servograsp::ros2::parse_goal(&text, "goal.json") {
            clean(&e, 2)?;
        }
    }

    /// `locate --camera-guess` and `--grasp`: refused, or valid intrinsics and finite poses.
    #[test]
    fn locate_inputs_are_refused_or_valid(pick in any::<usize>(), ms in mutations(), w in 1u32..5000, h in 1u32..5000) {
        let (guesses, grasps) = locate_seeds();
        match servograsp::locate::parse_guess(&pick_mutated(&guesses, pick, &ms), "guess.json", (w, h)) {
            Ok((k, pose)) => {
                prop_assert!(k.validate().is_ok() && (k.width, k.height) == (w, h));
                prop_assert!(pose.to_homogeneous().iter().all(|x| x.is_finite()));
            }
            Err(e) => clean(&e, 2)?,
        }
        match servograsp::locate::parse_grasp(&pick_mutated(&grasps, pick, &ms), "grasp.json") {
            Ok((pose, points)) => {
                prop_assert!(pose.to_homogeneous().iter().all(|x| x.is_finite()));
                prop_assert!(points.iter().all(|p| p.coords.iter().all(|x| x.is_finite())));
            }
            Err(e) => clean(&e, 2)?,
        }
    }

    /// `track --model` and `plan --gripper`: refused, or valid.
    #[test]
    fn track_models_and_grippers_are_refused_or_valid(pick in any::<usize>(), ms in mutations()) {
        match servograsp::marks::parse_model(&pick_mutated(&track_seeds(), pick, &ms), "model.json", 4) {
            // Checked inside: valid intrinsics, 4 finite marks.
            Ok(_) => {}
            Err(e) => clean(&e, 2)?,
        }
        match servograsp::plan::parse_gripper(&pick_mutated(&gripper_seeds(), pick, &ms), "gripper.json") {
            Ok(g) => prop_assert!(g.validate().is_ok()),
            Err(e) => clean(&e, 2)?,
        }
    }

    /// `sensor_msgs/Image` (the ROS 2 node's image entry): refused, or a gray image of the message's size;
    /// a header of any size with a short buffer never allocates its announced size.
    #[test]
    fn ros2_images_are_refused_or_decoded(
        encoding in prop::sample::select(vec!["mono8", "8UC1", "rgb8", "bgr8", "mono16", "rgba8", ""]),
        w in prop_oneof![0u32..40, Just(u32::MAX), 1u32 << 16..1 << 31],
        h in prop_oneof![0u32..40, Just(u32::MAX), 1u32 << 16..1 << 31],
        step_extra in 0u32..8,
        step_any in any::<u32>(),
        exact in any::<bool>(),
        len in 0usize..6000,
    ) {
        let channels = if encoding.contains("rgb") || encoding.contains("bgr") { 3 } else { 1 };
        let step = if exact { w.saturating_mul(channels).saturating_add(step_extra) } else { step_any };
        let msg = ros2::msg::Image { width: w, height: h, step, encoding: encoding.into(), data: vec![7; len], ..Default::default() };
        let mut out = vision::GrayImage::filled(1, 1, 0);
        if ros2::decode::decode_into(&msg, &mut out).is_ok() {
            prop_assert_eq!((out.width(), out.height()), (w as usize, h as usize));
            prop_assert_eq!(out.data().len(), w as usize * h as usize);
        }
    }

    /// `sensor_msgs/CameraInfo` (the node's intrinsics): refused, or valid intrinsics.
    #[test]
    fn camera_infos_are_refused_or_valid(
        k in prop::array::uniform9(nasty_f64()),
        pinhole in any::<bool>(),
        d in prop::collection::vec(nasty_f64(), 0..7),
        model in prop::sample::select(vec!["plumb_bob", "rational_polynomial", ""]),
        w in 0u32..5000,
        h in 0u32..5000,
    ) {
        let mut k = k;
        if pinhole {
            (k[0], k[4], k[3], k[6], k[7], k[8]) = (800.0 + k[0], 800.0 + k[4], 0.0, 0.0, 0.0, 1.0);
        }
        let info = ros2::msg::CameraInfo { k, d, distortion_model: model.into(), width: w, height: h, ..Default::default() };
        if let Ok(c) = ros2::camera::Camera::from_info(&info, (640, 480)) {
            prop_assert!(c.intrinsics.validate().is_ok());
            prop_assert!(c.d.iter().all(|x| x.is_finite()));
        }
    }

    /// Image files, as every command opens them: the header's size (`track`'s check) agrees with the decoded
    /// image, which stays within the pixel budget; or a refusal.
    #[test]
    fn image_files_are_refused_or_within_budget(kind in 0..3usize, edits in prop::collection::vec((any::<usize>(), any::<u8>()), 0..6), cut in any::<usize>()) {
        let bytes = mutated_image(kind, &edits, cut);
        let path = std::env::temp_dir().join(format!("servograsp-fuzz-file-{}.{}", std::process::id(), ["png", "pgm", "jpg"][kind]));
        std::fs::write(&path, &bytes).unwrap();
        let size = vision::image::dimensions(&path);
        let opened = servograsp::marks::open_image(&path.display().to_string());
        std::fs::remove_file(&path).ok();
        match opened {
            Ok(img) => {
                prop_assert_eq!(size.ok(), Some((img.width() as u32, img.height() as u32)));
                prop_assert!((img.width() * img.height()) as u64 <= vision::image::MAX_DECODED_PIXELS);
            }
            Err(e) => clean(&e, 2)?,
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(16), ..ProptestConfig::default() })]

    /// `calibrate` with every method: a refusal, or finite poses whose residuals passed the quality gates.
    #[test]
    fn calibrate_inputs_are_refused_or_answered(pick in any::<usize>(), ms in mutations(), method in 0..estimation::handeye::Method::ALL.len(), flag in prop::option::of(prop::sample::select(vec!["eye-to-hand", "eye-in-hand", "eye"]))) {
        let text = pick_mutated(&calibrate_seeds(), pick, &ms);
        let method = estimation::handeye::Method::ALL[method];
        refused_or(servograsp::calibrate::answer(&text, "fuzz", flag, method), |v| {
            prop_assert!(finite(&v["residuals"]), "{v}");
            for key in ["gripper_T_target", "base_T_camera", "gripper_T_camera", "base_T_target"] {
                prop_assert!(v.get(key).is_none_or(finite), "{key}: {v}");
            }
            Ok(())
        })?;
    }
}
