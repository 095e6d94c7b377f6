//! Fuzzing on stable Rust: property tests over the TOML and JSON input types read by the command line
//! and over the image decoders, asserting "a clean error or a valid answer" (never a panic, never a
//! decoded image beyond the pixel budget). The inputs are mutations of the repository's own examples
//! (the scenarios under `scenarios/`, the built-in models, small encoded images).
//!
//! The default run is short (`PROPTEST_CASES` unset: 64 cases a property); `bench/fuzz.sh` runs the same
//! properties with 10^5 cases and the whole binary on mutated files (`docs/reliability.md`).

use proptest::prelude::*;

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
    /// A mutated scenario parses and validates, or is refused with a message; a valid one gives a valid
    /// camera placement and object.
    #[test]
    fn scenarios_are_refused_or_valid(pick in any::<usize>(), ms in prop::collection::vec(mutation(), 1..4)) {
        let seeds = scenario_seeds();
        let text = mutate(&seeds[pick % seeds.len()], &ms);
        match sim::scenario::Scenario::from_toml(&text) {
            Ok(s) => {
                prop_assert!(s.camera.base_T_camera().is_ok());
                prop_assert!(s.object.polyhedron().is_ok());
                let k = s.camera.intrinsics;
                prop_assert!(k.width as u64 * k.height as u64 <= sim::scenario::MAX_IMAGE_PIXELS);
            }
            Err(e) => prop_assert!(!e.trim().is_empty()),
        }
    }

    /// Mutated object models (JSON and OBJ) are refused or are valid closed polyhedra.
    #[test]
    fn models_are_refused_or_valid(name in 0..5usize, obj in any::<bool>(), ms in prop::collection::vec(mutation(), 1..4)) {
        let p = geometry::polyhedron::Polyhedron::builtin(geometry::polyhedron::BUILTIN_NAMES[name]).unwrap();
        let seed = if obj { obj_text(&p) } else { json_text(&p) };
        let text = mutate(&seed, &ms);
        let parsed = if obj {
            geometry::polyhedron::Polyhedron::from_obj_str(&text)
        } else {
            geometry::polyhedron::Polyhedron::from_json_str(&text)
        };
        if let Ok(q) = parsed {
            prop_assert!(q.vertices().iter().all(|v| v.coords.iter().all(|c| c.is_finite())));
            prop_assert!(q.volume().is_finite());
        }
    }

    /// Mutated image files decode within the pixel budget or are refused.
    #[test]
    fn images_are_refused_or_within_budget(kind in 0..3usize, edits in prop::collection::vec((any::<usize>(), any::<u8>()), 0..6), cut in any::<usize>()) {
        let mut bytes = image_seed(kind);
        for (at, b) in edits {
            let k = at % bytes.len();
            bytes[k] = b;
        }
        if cut % 4 == 0 {
            bytes.truncate(cut % (bytes.len() + 1));
        }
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
        if let Ok(p) = serde_json::from_str::<sim::batch::Perturbation>(&text)
            && p.validate().is_ok()
        {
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

/// A small encoded image: PNG, PGM or JPEG of a 9x7 ramp.
fn image_seed(kind: usize) -> Vec<u8> {
    let mut img = vision::GrayImage::filled(9, 7, 0);
    for v in 0..7 {
        for u in 0..9 {
            img.set(u, v, (u * 25 + v * 9) as u8);
        }
    }
    let ext = ["png", "pgm", "jpg"][kind];
    let path = std::env::temp_dir().join(format!("servograsp-fuzz-{}-seed.{ext}", std::process::id()));
    img.save(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).ok();
    bytes
}
