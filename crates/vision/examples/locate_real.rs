//! Why `locate` fails on real frames: `bench/locate_real.py diag` writes a manifest (the model, and per
//! frame the image, the rough guess, every vertex's reference pixel and visibility); for each frame this runs
//! `locate` and, on a failure, classifies it by the hypotheses: the junction seeds' count, and the guess
//! search's refined hypotheses, the nearest one's error against the reference (within 4 px or not, for the
//! model symmetry that fits best) and the tests that refused it.
//!
//! `cargo run --release -p servograsp-vision --example locate_real -- MANIFEST.json` (`EVIDENCE_MIN_SUPPORT=x`,
//! `EVIDENCE_MAX_UNEXPLAINED=n`, `EVIDENCE_PEAK_FRACTION=x` override acceptance limits, for sensitivity runs;
//! `DIAG_SEARCH_ONLY=1` runs only the guess search, for its recall). Last line: the frames localized, those
//! with a hypothesis within 4 px from any source, and the guess search's recall before verification.

#[path = "support/hypotheses.rs"]
mod hypotheses;

use geometry::camera::Intrinsics;
use geometry::polyhedron::Polyhedron;
use geometry::{Point2, Pose};
use hypotheses::{FrontEnd, verdict};
use vision::camfit::PinholeView;
use vision::locate::{LocateParams, locate};
use vision::segments::GrayView;

#[derive(serde::Deserialize)]
struct K {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
}

#[derive(serde::Deserialize)]
struct Frame {
    frame: usize,
    image: String,
    intrinsics: K,
    camera_T_object: [[f64; 4]; 4],
    reference_px: Vec<[f64; 2]>,
    visible: Vec<bool>,
}

#[derive(serde::Deserialize)]
struct Manifest {
    model: serde_json::Value,
    frames: Vec<Frame>,
}

struct Case {
    image: image::GrayImage,
    k: Intrinsics,
    guess: Pose,
    reference: Vec<Point2>,
    visible: Vec<bool>,
    symmetries: Vec<Vec<usize>>,
}

/// The vertex permutations of the model's rotational symmetries about its vertices' centroid (signed
/// permutation matrices of determinant 1 that map the vertex set onto itself; the 24 of a cube): any of these
/// poses is a correct localization of a model that cannot tell them apart.
fn symmetries(model: &Polyhedron) -> Vec<Vec<usize>> {
    let v = model.vertices();
    let c = v.iter().fold(nalgebra::Vector3::zeros(), |a, p| a + p.coords) / v.len() as f64;
    let mut out = Vec::new();
    for cols in [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]] {
        for s in 0..8 {
            let sign = |i: usize| if s >> i & 1 == 1 { -1.0 } else { 1.0 };
            let m = nalgebra::Matrix3::<f64>::from_fn(|i, j| if j == cols[i] { sign(i) } else { 0.0 });
            if (m.determinant() - 1.0).abs() > 1e-9 {
                continue;
            }
            let perm: Option<Vec<usize>> = v
                .iter()
                .map(|p| {
                    let q = m * (p.coords - c) + c;
                    v.iter().position(|w| (w.coords - q).norm() < 1e-6)
                })
                .collect();
            out.extend(perm);
        }
    }
    out
}

/// Largest distance of a visible vertex's image through `project` to its reference pixel, for the model
/// symmetry that fits best.
fn error_with(c: &Case, model: &Polyhedron, project: impl Fn(&geometry::Point3) -> Option<Point2>) -> f64 {
    let v = model.vertices();
    c.symmetries
        .iter()
        .map(|perm| {
            (0..v.len())
                .filter(|&i| c.visible[perm[i]])
                .map(|i| project(&v[i]).map_or(f64::INFINITY, |p| (p - c.reference[perm[i]]).norm()))
                .fold(0.0, f64::max)
        })
        .fold(f64::INFINITY, f64::min)
}

fn error_px(model: &Polyhedron, c: &Case, cam: &PinholeView) -> f64 {
    error_with(c, model, |p| cam.project(p))
}

/// The failure's line, and whether a refined hypothesis lies within 4 px.
fn diagnose(model: &Polyhedron, c: &Case, view: &GrayView<'_>, params: &LocateParams) -> (String, bool) {
    let front = FrontEnd::detect(view, params);
    let guess = PinholeView { intrinsics: c.k, camera_T_object: c.guess };
    let checked = front.hypotheses(model, &guess, params);
    let start = error_px(model, c, &guess);
    let head = format!(
        "{} segments, {} junctions, guess {start:.0} px off",
        front.segments.len(),
        front.junctions.len()
    );
    let Some(near) =
        checked.iter().min_by(|a, b| error_px(model, c, &a.cam).total_cmp(&error_px(model, c, &b.cam)))
    else {
        return (format!("{head}; NO-HYPOTHESIS from the guess search"), false);
    };
    let err = error_px(model, c, &near.cam);
    let line = format!(
        "{head}; {} hypotheses, nearest {err:.1} px ({}), focal ratio {:.3}; {}",
        checked.len(),
        if err <= 4.0 { "NEAR" } else { "FAR" },
        near.cam.intrinsics.fx / c.k.fx,
        verdict(near, &params.matching.evidence)
    );
    (line, err <= 4.0)
}

/// The default parameters, with `EVIDENCE_MIN_SUPPORT=x`, `EVIDENCE_NULL_SUPPORT=x`, `EVIDENCE_MAX_UNEXPLAINED=n` and
/// `EVIDENCE_PEAK_FRACTION=x` (the acceptance tests the failures of the real frames meet) set from the
/// environment, for sensitivity runs.
fn params_from_env() -> LocateParams {
    let mut params = LocateParams::default();
    let ev = &mut params.matching.evidence;
    if let Some(v) = std::env::var("EVIDENCE_MIN_SUPPORT").ok().and_then(|v| v.parse().ok()) {
        ev.min_support = v;
    }
    if let Some(v) = std::env::var("EVIDENCE_NULL_SUPPORT").ok().and_then(|v| v.parse().ok()) {
        ev.null_support = v;
    }
    if let Some(v) = std::env::var("EVIDENCE_TEXTURED_SEGMENTS").ok().and_then(|v| v.parse().ok()) {
        ev.textured_segments = v;
    }
    if let Some(v) = std::env::var("EVIDENCE_PEAK_FRACTION").ok().and_then(|v| v.parse().ok()) {
        ev.peak_fraction = v;
    }
    if let Some(v) = std::env::var("EVIDENCE_MAX_UNEXPLAINED").ok().and_then(|v| v.parse().ok()) {
        ev.max_unexplained = v;
    }
    params
}

fn main() {
    let path = std::env::args().nth(1).expect("usage: locate_real MANIFEST.json");
    let m: Manifest = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let model = Polyhedron::from_json_str(&m.model.to_string()).unwrap();
    let params = params_from_env();
    // The guess search's recall (every frame, before any verification) and the frames with a hypothesis
    // within 4 px from any source (localized, or a refused one within 4 px).
    let (mut localized, mut near_refused, mut recalled) = (0usize, 0usize, 0usize);
    let search_only = std::env::var("DIAG_SEARCH_ONLY").is_ok_and(|v| v == "1");
    for f in &m.frames {
        let image = image::open(&f.image).unwrap().to_luma8();
        let (w, h) = (image.width(), image.height());
        let case = Case {
            k: Intrinsics::new(f.intrinsics.fx, f.intrinsics.fy, f.intrinsics.cx, f.intrinsics.cy, w, h),
            guess: geometry::se3::from_rows(&f.camera_T_object).unwrap(),
            reference: f.reference_px.iter().map(|p| Point2::new(p[0], p[1])).collect(),
            visible: f.visible.clone(),
            symmetries: symmetries(&model),
            image,
        };
        let view = GrayView::new(w as usize, h as usize, case.image.as_raw()).unwrap();
        let guess = PinholeView { intrinsics: case.k, camera_T_object: case.guess };
        let recall = nearest_search_px(&model, &case, &view, &guess, &params);
        recalled += usize::from(recall <= 4.0);
        if search_only {
            println!("frame {}: search nearest {recall:.1} px", f.frame);
            continue;
        }
        match locate(&view, &model, &case.k, &case.guess, &params) {
            Ok(l) => {
                let err = error_with(&case, &model, |p| l.localization.project(p));
                localized += usize::from(err <= 4.0);
                println!("frame {}: OK {err:.2} px; search nearest {recall:.1} px", f.frame);
            }
            Err(e) => {
                let (line, near) = diagnose(&model, &case, &view, &params);
                near_refused += usize::from(near);
                println!("frame {}: FAIL {e}; {line}; search nearest {recall:.1} px", f.frame);
            }
        }
    }
    let n = m.frames.len();
    println!(
        "frames {n}: localized within 4 px {localized}; a hypothesis within 4 px produced {} (refused {near_refused}); \
         guess search recall (a refined hypothesis within 4 px, before verification) {recalled}",
        localized + near_refused
    );
}

/// The nearest of the guess search's refined hypotheses ([`vision::guess_search::search`]), pixels.
fn nearest_search_px(
    model: &Polyhedron,
    c: &Case,
    view: &GrayView<'_>,
    guess: &PinholeView,
    params: &LocateParams,
) -> f64 {
    let front = FrontEnd::detect(view, params);
    let mut p = vision::guess_search::GuessSearch::default();
    if let Some(v) = std::env::var("RECALL_HYPOTHESES").ok().and_then(|v| v.parse().ok()) {
        p.hypotheses = v;
    }
    if let Some(v) = std::env::var("RECALL_ROTATION_DEG").ok().and_then(|v| v.parse().ok()) {
        p.rotation_deg = v;
    }
    if let Some(v) = std::env::var("RECALL_STARTS").ok().and_then(|v| v.parse().ok()) {
        p.starts = v;
    }
    let cams = vision::guess_search::search(model, guess, view, front.gradient.threshold, &p);
    cams.iter().map(|cam| error_px(model, c, cam)).fold(f64::INFINITY, f64::min)
}
