//! Mark detection and tracking on images that none of our code draws: the marker plate of
//! `bench/imagegen/plates.py` (true perspective, photographs, clutter, blur, noise, JPEG), against its ground
//! truth (the centres of the disks' image ellipses). The committed fixtures run in the default tests; the full
//! sets (`plates.py --full`) in `full_sets` (ignored).

use geometry::{Intrinsics, Point2, Point3};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use vision::GrayImage;
use vision::marks::{MarkConfig, MarkFinder, Tracker};

/// One frame of a set: file, set name, sequence, truth marks and their visibility.
struct Frame {
    file: PathBuf,
    set: String,
    sequence: Option<String>,
    marks: Vec<Point2>,
    visible: Vec<bool>,
}

fn load(dir: &Path) -> Vec<Frame> {
    let text = std::fs::read_to_string(dir.join("truth.json")).expect("truth.json");
    let v: Value = serde_json::from_str(&text).expect("truth.json parses");
    let mut out: Vec<Frame> = v["frames"]
        .as_array()
        .expect("frames")
        .iter()
        .map(|f| Frame {
            file: dir.join(f["file"].as_str().expect("file")),
            set: f["set"].as_str().expect("set").to_string(),
            sequence: f["sequence"].as_str().map(str::to_string),
            marks: f["marks"]
                .as_array()
                .expect("marks")
                .iter()
                .map(|p| Point2::new(p[0].as_f64().expect("u"), p[1].as_f64().expect("v")))
                .collect(),
            visible: f["visible"]
                .as_array()
                .expect("visible")
                .iter()
                .map(|b| b.as_bool() == Some(true))
                .collect(),
        })
        .collect();
    out.sort_by(|a, b| a.file.cmp(&b.file));
    out
}

/// The plate's marks (plate frame, metres, z = 0) and the camera of `truth.json`, for `find_model`.
fn plate(dir: &Path) -> (Vec<Point3>, Intrinsics) {
    let text = std::fs::read_to_string(dir.join("truth.json")).expect("truth.json");
    let v: Value = serde_json::from_str(&text).expect("truth.json parses");
    let marks = v["plate"]["marks_m"]
        .as_array()
        .expect("plate marks")
        .iter()
        .map(|p| Point3::new(p[0].as_f64().expect("x"), p[1].as_f64().expect("y"), 0.0))
        .collect();
    let k: Intrinsics = serde_json::from_value(v["intrinsics"].clone()).expect("intrinsics");
    (marks, k)
}

/// Largest RMS reprojection error of the pattern accepted by `find_model` in these tests, pixels.
const MODEL_RMS_PX: f64 = 1.0;

/// Figures of one set.
#[derive(Debug, Default)]
struct Figures {
    singles: usize,
    /// With `--model` (the plate's pattern): each slot `j` within 0.5 px of truth mark `j`.
    model_exact: usize,
    /// Single frames the model-free selection missed and the model found, and the reverse.
    model_rescued: usize,
    model_lost: usize,
    /// `--expect 4` gave exactly the 4 marks (each within 0.5 px of one truth mark, all distinct).
    exactly_four: usize,
    /// Errors of the selected marks, pixels.
    single_errors: Vec<f64>,
    seq_frames: usize,
    /// Frames in which every visible mark is tracked within 0.75 px of its own truth.
    all_within: usize,
    /// Mark-frames: visible marks within 0.75 px, visible marks reported lost, identity swaps.
    mark_frames: usize,
    within: usize,
    lost: usize,
    swaps: usize,
    /// Hidden marks reported more than 0.75 px from their truth (a partly covered mark, or a wrong blob).
    false_reports: usize,
    /// Sequences whose first frame gave all 4 marks.
    first_frame_ok: usize,
    sequences: usize,
    track_errors: Vec<f64>,
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() { f64::NAN } else { s[s.len() / 2] }
}

/// Prints the failures when `MARKS_VERBOSE` is set.
fn verbose(msg: impl FnOnce() -> String) {
    if std::env::var_os("MARKS_VERBOSE").is_some() {
        println!("  {}", msg());
    }
}

/// Whether `find_model` with the plate's pattern gives the 4 marks in the pattern's order, each within
/// 0.5 px of its truth.
fn single_model(
    finder: &mut MarkFinder,
    img: &GrayImage,
    f: &Frame,
    model: &(Vec<Point3>, Intrinsics),
) -> bool {
    match finder.find_model(img, &model.0, &model.1, MODEL_RMS_PX) {
        Ok((sel, _)) => {
            let ok = sel.iter().zip(&f.marks).all(|(b, t)| (b.centre - t).norm() < 0.5);
            if !ok {
                verbose(|| {
                    format!(
                        "{} (model): {:?}",
                        f.file.display(),
                        sel.iter().map(|b| b.centre).collect::<Vec<_>>()
                    )
                });
            }
            ok
        }
        Err(e) => {
            verbose(|| format!("{} (model): {e}", f.file.display()));
            false
        }
    }
}

fn single(cfg: &MarkConfig, f: &Frame, model: &(Vec<Point3>, Intrinsics), fig: &mut Figures) {
    let img = GrayImage::open(&f.file).expect("image");
    let mut finder = MarkFinder::new(cfg).expect("config");
    fig.singles += 1;
    let with_model = single_model(&mut finder, &img, f, model);
    fig.model_exact += with_model as usize;
    let found = single_free(&mut finder, &img, f, fig);
    fig.model_rescued += (with_model && !found) as usize;
    fig.model_lost += (!with_model && found) as usize;
}

/// Whether `find` (no model) gives exactly the 4 marks, each within 0.5 px of one truth mark.
fn single_free(finder: &mut MarkFinder, img: &GrayImage, f: &Frame, fig: &mut Figures) -> bool {
    let sel = match finder.find(img, 4) {
        Ok(s) => s,
        Err(e) => {
            verbose(|| format!("{}: {e}", f.file.display()));
            return false;
        }
    };
    let mut taken = [false; 4];
    let mut errs = Vec::new();
    for b in &sel {
        let (k, d) = f
            .marks
            .iter()
            .enumerate()
            .map(|(k, t)| (k, (b.centre - t).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("4 marks");
        if d < 0.5 && !taken[k] {
            taken[k] = true;
            errs.push(d);
        }
    }
    if errs.len() != 4 {
        verbose(|| {
            format!("{}: selected {:?}", f.file.display(), sel.iter().map(|b| b.centre).collect::<Vec<_>>())
        });
    }
    if errs.len() == 4 {
        fig.exactly_four += 1;
        fig.single_errors.extend(errs);
        return true;
    }
    false
}

fn sequence(cfg: &MarkConfig, frames: &[&Frame], fig: &mut Figures) {
    fig.sequences += 1;
    let mut tracker: Option<(Tracker, Vec<usize>)> = None;
    for f in frames {
        let img = GrayImage::open(&f.file).expect("image");
        fig.seq_frames += 1;
        if tracker.is_none() {
            let mut finder = MarkFinder::new(cfg).expect("config");
            let Ok(sel) = finder.find(&img, 4) else {
                fig.mark_frames += 4;
                fig.lost += 4;
                continue;
            };
            // Slot i is the truth mark nearest to the first frame's blob i.
            let ids: Vec<usize> = sel
                .iter()
                .map(|b| {
                    (0..4).min_by(|&a, &c| {
                        (b.centre - f.marks[a]).norm().total_cmp(&(b.centre - f.marks[c]).norm())
                    })
                })
                .map(|k| k.expect("4 marks"))
                .collect();
            if tracker.is_none() && fig.seq_frames > 0 {
                let ok = sel.iter().zip(&ids).all(|(b, &k)| (b.centre - f.marks[k]).norm() < 0.75);
                fig.first_frame_ok += ok as usize;
            }
            tracker = Some((Tracker::new(&sel, cfg).expect("tracker"), ids));
        }
        let (tr, ids) = tracker.as_mut().expect("started");
        let out = tr.update(&img, None);
        let mut all = true;
        for (slot, p) in out.iter().enumerate() {
            let k = ids[slot];
            if let Some(p) = p {
                let own = (p - f.marks[k]).norm();
                let other = (0..4).filter(|&j| j != k).any(|j| (p - f.marks[j]).norm() < own.min(3.0));
                fig.swaps += other as usize;
            }
            if !f.visible[k] {
                if p.is_some_and(|p| (p - f.marks[k]).norm() > 0.75) {
                    fig.false_reports += 1;
                }
                continue;
            }
            fig.mark_frames += 1;
            match p {
                Some(p) if (p - f.marks[k]).norm() < 0.75 => {
                    fig.within += 1;
                    fig.track_errors.push((p - f.marks[k]).norm());
                }
                Some(p) => {
                    verbose(|| {
                        format!("{}: mark {k} at {p} off by {}", f.file.display(), (p - f.marks[k]).norm())
                    });
                    all = false;
                }
                None => {
                    verbose(|| format!("{}: mark {k} lost", f.file.display()));
                    fig.lost += 1;
                    all = false;
                }
            }
        }
        fig.all_within += all as usize;
    }
}

/// Figures per set (`tune`, `held`) of the frames in `dir`.
fn evaluate(dir: &Path, cfg: &MarkConfig) -> BTreeMap<String, Figures> {
    let frames = load(dir);
    let model = plate(dir);
    let mut figs: BTreeMap<String, Figures> = BTreeMap::new();
    let mut seqs: BTreeMap<String, Vec<&Frame>> = BTreeMap::new();
    for f in &frames {
        match &f.sequence {
            None => single(cfg, f, &model, figs.entry(f.set.clone()).or_default()),
            Some(s) => seqs.entry(s.clone()).or_default().push(f),
        }
    }
    for fs in seqs.values() {
        sequence(cfg, fs, figs.entry(fs[0].set.clone()).or_default());
    }
    for (set, f) in &figs {
        println!(
            "{set}: singles {} exactly-4 {} ({:.1} %), median error {:.4} px; sequences {} (first frame ok {}), frames {} all-within-0.75 {} ({:.1} %), mark-frames {} within {} ({:.1} %) lost {} swaps {} hidden-but-reported-off {}, median {:.4} px",
            f.singles,
            f.exactly_four,
            100.0 * f.exactly_four as f64 / f.singles.max(1) as f64,
            median(&f.single_errors),
            f.sequences,
            f.first_frame_ok,
            f.seq_frames,
            f.all_within,
            100.0 * f.all_within as f64 / f.seq_frames.max(1) as f64,
            f.mark_frames,
            f.within,
            100.0 * f.within as f64 / f.mark_frames.max(1) as f64,
            f.lost,
            f.swaps,
            f.false_reports,
            median(&f.track_errors),
        );
        println!(
            "{set}: with the plate's pattern (find_model, {MODEL_RMS_PX} px): singles {} of {} in order within 0.5 px ({:.1} %), {} the model-free selection missed, {} it found but the model did not",
            f.model_exact,
            f.singles,
            100.0 * f.model_exact as f64 / f.singles.max(1) as f64,
            f.model_rescued,
            f.model_lost,
        );
    }
    figs
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/marks")
}

#[test]
fn fixtures_marks_found_and_tracked_with_identity() {
    let figs = evaluate(&fixtures(), &MarkConfig::default());
    for (set, f) in &figs {
        assert_eq!(f.swaps, 0, "{set}: identity swaps");
        // Targets: exactly the 4 in >= 95 % of frames, tracked within 0.75 px in >= 98 %, no swap. On 6
        // single frames a set may miss one (the full sets give the rates, see docs/marks.md).
        assert!(f.exactly_four + 1 >= f.singles, "{set}: exactly 4 in {} of {}", f.exactly_four, f.singles);
        assert!(f.first_frame_ok == f.sequences, "{set}: first frames");
        // With the plate's pattern every single frame gives the 4 marks in the pattern's order.
        assert_eq!(f.model_exact, f.singles, "{set}: with the model");
        assert_eq!(f.false_reports, 0, "{set}: hidden marks reported elsewhere");
        assert!(
            f.within * 100 >= 98 * f.mark_frames,
            "{set}: {} of {} mark-frames within 0.75 px",
            f.within,
            f.mark_frames
        );
    }
}

#[test]
#[ignore = "needs `python3 bench/imagegen/plates.py --out /tmp/plates --full` (or PLATES_DIR)"]
fn full_sets() {
    let dir = std::env::var("PLATES_DIR").unwrap_or_else(|_| "/tmp/plates".into());
    evaluate(Path::new(&dir), &MarkConfig::default());
}
