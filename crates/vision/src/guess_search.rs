//! Hypotheses that need no junction: the guess itself, searched and refined against the image's edges.
//!
//! 1. **Coarse search** on an image level where the object's predicted image is about [`LEVEL_OBJECT_PX`]
//!    across (the image averaged over `k x k` blocks, so pixels scale with the object): the guess's wire frame
//!    under a set of focal scales (the focal scale search: `focal_scales`, covering a focal length off by up
//!    to 25% either way), small rotations about the object's centre (`rotation_deg` about each camera axis)
//!    and every image shift within the guess's translation uncertainty (`max_shift_m` at the object's depth),
//!    scored by the oriented edge strength under its samples (one of four orientation maps, dilated by one
//!    level pixel, capped at twice the edge threshold). The best `hypotheses` (scale, rotation, shift) go on.
//! 2. **Refinement by moving edges** at full resolution ([`crate::edgefit::edge_points`]): the search along
//!    each predicted edge's normal starts at the coarse level's uncertainty and shrinks to 1.5 px; after each
//!    search the 7-dof camera (pose and focal scale) is refitted to every edge point (Huber).
//!
//! Verification (edge evidence, gates, correspondences) is the matcher's ([`crate::matching`]).

use crate::camfit::{FocalPrior, LineObs, PinholeView, fit_view_prior};
use crate::edgefit::{EdgeSearch, SubPixel, edge_points};
use crate::evidence::Evidence;
use crate::gates::GateError;
use crate::matching::{
    Candidate, GradientCheck, ImagePoint, Localization, MatchParams, candidate_at, finish, polish,
};
use crate::oriented_maps::{LevelSamples, OrientedMaps, Strength, bin};
use crate::segments::{GrayView, Segment};
use crate::wireframe::{WireframeView, project_wireframe};
use geometry::polyhedron::Polyhedron;
use nalgebra::{UnitQuaternion, Vector3};

/// Standard deviation of the focal prior of the refinement, on the log of the focal length: the focal search's
/// step is 9%.
pub const FOCAL_PRIOR_SIGMA: f64 = 0.1;

/// Standard deviation of the focal prior (log of the focal length) in the refinement's wide steps, before the
/// last: the focal length held at the scale searched.
pub const WIDE_FOCAL_SIGMA: f64 = 0.01;

/// Size of the object's predicted image on the coarse search's level, pixels.
pub const LEVEL_OBJECT_PX: f64 = 64.0;

/// Largest projected object the search starts from (and of the variants it scores), in image diagonals: a
/// view that puts the object far beyond the image is not close to any view of it, and its edge samples would
/// grow without bound (the gates' bound, [`crate::gates::MAX_OBJECT_DIAGONALS`]).
pub use crate::gates::MAX_OBJECT_DIAGONALS;

/// Largest half-width of the shift search at a pyramid level, in steps of 2 level pixels (a window of 513
/// level pixels): the search's work stays bounded whatever the guess's depth and focal length.
pub const MAX_SHIFT_STEPS: i32 = 128;

/// Largest pyramid level searched, in pixels: a larger image is searched at a coarser level, so that the
/// level's gradient maps (six `f32` planes) stay within about 100 MB.
pub const MAX_LEVEL_PIXELS: usize = 1 << 22;

/// Tuning of [`search`].
#[derive(Clone, Debug, PartialEq)]
pub struct GuessSearch {
    /// Focal scales tried (true focal over guessed).
    pub focal_scales: Vec<f64>,
    /// Rotation tried about each camera axis (either way, and none), degrees.
    pub rotation_deg: f64,
    /// Largest translation error of the guess, metres.
    pub max_shift_m: f64,
    /// Hypotheses refined.
    pub hypotheses: usize,
    /// Starts of the coarse search taken through the refinement's first (widest) step, of which the
    /// `hypotheses` whose edges then agree best ([`agreement`]) are refined on.
    pub starts: usize,
    /// Collinear tolerance of the projected wire frame, degrees.
    pub collinear_tol_deg: f64,
    /// The coarse search's edge strength ([`crate::oriented_maps::Strength`]).
    pub strength: Strength,
    /// Fewest vertex matches (junctions within `match_tol_px` of a predicted vertex) of an accepted
    /// hypothesis: the edge evidence verifies it, junctions are not needed.
    pub min_vertex_matches: usize,
}

impl Default for GuessSearch {
    fn default() -> Self {
        Self {
            focal_scales: vec![0.8, 0.87, 0.95, 1.03, 1.12, 1.22, 1.33],
            rotation_deg: 7.0,
            max_shift_m: 0.06,
            hypotheses: 6,
            starts: 24,
            collinear_tol_deg: 8.0,
            strength: Strength::default(),
            min_vertex_matches: 0,
        }
    }
}

impl GuessSearch {
    /// The focal ratios (fitted over guessed) a refined hypothesis may have: the scales searched, 10% beyond
    /// either end.
    pub fn focal_range(&self) -> (f64, f64) {
        let lo = self.focal_scales.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = self.focal_scales.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo / 1.1, hi * 1.1)
    }
}

/// Samples of a predicted view on level `k`: one every two level pixels along every visible edge part.
fn level_samples(view: &WireframeView, k: usize) -> LevelSamples {
    let mut out = LevelSamples::default();
    let kf = k as f64;
    for e in &view.edges {
        let d = (e.p1 - e.p0) / kf;
        let len = d.norm();
        if len < 2.0 {
            continue;
        }
        let b = bin(-d.y, d.x);
        let n = (len / 2.0).floor() as usize;
        for i in 0..n {
            let p = e.p0 / kf + d * ((i as f64 + 0.5) / n as f64);
            out.push(p.x - 0.5 + 0.5 / kf, p.y - 0.5 + 0.5 / kf, b);
        }
    }
    out
}

pub use crate::wireframe::object_px;

/// The edge point search of the guess search's fits: one sample every `step_px`, 3 px left out at each end,
/// the peak within `search_px` at least `threshold`, parabola sub-pixel, ambiguous samples kept.
fn edge_search(step_px: f64, search_px: f64, threshold: f64) -> EdgeSearch {
    EdgeSearch {
        step_px,
        search_px,
        end_px: 3.0,
        threshold,
        skip_ambiguous: false,
        estimator: SubPixel::Parabola,
        min_edge_contrast: 0.0,
    }
}

/// The guess turned by `r` about the object's centre (camera frame) with its focal length scaled by `s`.
fn variant(model: &Polyhedron, guess: &PinholeView, r: &UnitQuaternion<f64>, s: f64) -> PinholeView {
    let c = guess.camera_T_object * model.centre_of_mass();
    let mut pose = guess.camera_T_object;
    pose.rotation = r * pose.rotation;
    pose.translation.vector = r * (pose.translation.vector - c.coords) + c.coords;
    let mut k = guess.intrinsics;
    k.fx *= s;
    k.fy *= s;
    PinholeView { intrinsics: k, camera_T_object: pose }
}

/// `cam` with its object's image shifted by `(du, dv)` pixels (the object moved at its depth).
fn shifted(model: &Polyhedron, cam: &PinholeView, du: f64, dv: f64) -> PinholeView {
    let z = (cam.camera_T_object * model.centre_of_mass()).z;
    let mut out = *cam;
    out.camera_T_object.translation.vector +=
        Vector3::new(du * z / cam.intrinsics.fx, dv * z / cam.intrinsics.fy, 0.0);
    out
}

/// The rotations of the coarse search (camera frame, about the object's centre): none, `rotation_deg` either
/// way about each camera axis.
pub fn rotations(p: &GuessSearch) -> Vec<UnitQuaternion<f64>> {
    let a = p.rotation_deg.to_radians();
    let mut rots = vec![UnitQuaternion::identity()];
    for ax in [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()] {
        rots.push(UnitQuaternion::from_axis_angle(&ax, a));
        rots.push(UnitQuaternion::from_axis_angle(&ax, -a));
    }
    rots
}

/// The guess under every focal scale and rotation searched, with its samples on level `k`; a variant whose
/// image spans more than `max_px` is left out (its samples: at most one every two level pixels along edges
/// of at most that length).
fn variants(
    model: &Polyhedron,
    guess: &PinholeView,
    p: &GuessSearch,
    k: usize,
    max_px: f64,
) -> Vec<(PinholeView, LevelSamples)> {
    let rots = rotations(p);
    let mut out = Vec::new();
    for &s in &p.focal_scales {
        for r in &rots {
            let cam = variant(model, guess, r, s);
            if let Ok(view) =
                project_wireframe(model, &cam.intrinsics, &cam.camera_T_object, p.collinear_tol_deg)
                && object_px(&view) <= max_px
            {
                out.push((cam, level_samples(&view, k)));
            }
        }
    }
    out
}

/// The coarse search (module documentation): the best hypotheses, best first, with their level factor.
fn coarse(
    model: &Polyhedron,
    guess: &PinholeView,
    img: &GrayView<'_>,
    threshold: f64,
    p: &GuessSearch,
) -> (Vec<PinholeView>, usize) {
    let Ok(v0) = project_wireframe(model, &guess.intrinsics, &guess.camera_T_object, p.collinear_tol_deg)
    else {
        return (Vec::new(), 1);
    };
    let size = object_px(&v0);
    let diagonal = (img.width() as f64).hypot(img.height() as f64);
    if !(size.is_finite() && size <= MAX_OBJECT_DIAGONALS * diagonal) {
        return (Vec::new(), 1);
    }
    let pixels = img.width() * img.height();
    let k_image = (pixels as f64 / MAX_LEVEL_PIXELS as f64).sqrt().ceil() as usize;
    let k = ((size / LEVEL_OBJECT_PX).round() as usize).clamp(1, 8).max(k_image);
    if img.width() / k < 3 || img.height() / k < 3 {
        return (Vec::new(), k);
    }
    let z = (guess.camera_T_object * model.centre_of_mass()).z.max(1e-3);
    let level_size = ((img.width() / k).max(img.height() / k)) as f64;
    let range = (p.max_shift_m * guess.intrinsics.fx / z / k as f64).min(level_size);
    let steps = ((range / 2.0).ceil() as i32).min(MAX_SHIFT_STEPS);
    let variants = variants(model, guess, p, k, MAX_OBJECT_DIAGONALS * diagonal);
    // The maps cover what the shifted samples can reach (and the dilations' and isolation's margins).
    let Some((lo, hi)) = variants
        .iter()
        .filter_map(|v| v.1.bounds())
        .reduce(|a, b| ((a.0.0.min(b.0.0), a.0.1.min(b.0.1)), (a.1.0.max(b.1.0), a.1.1.max(b.1.1))))
    else {
        return (Vec::new(), k);
    };
    let m = 2 * steps as i64 + 8;
    let maps = OrientedMaps::new(
        img,
        k,
        2.0 * threshold,
        p.strength,
        (lo.0 as i64 - m, lo.1 as i64 - m),
        (hi.0 as i64 + m + 1, hi.1 as i64 + m + 1),
    );
    let mut found: Vec<(f64, PinholeView)> = Vec::new();
    for (cam, samples) in &variants {
        // Only a shift that enters the best `hypotheses` so far matters.
        let floor = if p.hypotheses > 0 && found.len() >= p.hypotheses {
            let mut s: Vec<f64> = found.iter().map(|f| f.0).collect();
            s.sort_by(|x, y| y.total_cmp(x));
            s[p.hypotheses - 1]
        } else {
            f64::NEG_INFINITY
        };
        let (score, dx, dy) = maps.best_shift(samples, steps, floor);
        if score > floor {
            let kf = k as f64;
            found.push((score, shifted(model, cam, dx as f64 * kf, dy as f64 * kf)));
        }
    }
    found.sort_by(|x, y| y.0.total_cmp(&x.0));
    (found.into_iter().take(p.hypotheses).map(|f| f.1).collect(), k)
}

/// Refines `start` by moving edges (module documentation), the search starting at `first_px`.
pub fn refine(
    model: &Polyhedron,
    start: &PinholeView,
    img: &GrayView<'_>,
    threshold: f64,
    first_px: f64,
    collinear_tol_deg: f64,
) -> Option<PinholeView> {
    let prior = FocalPrior { focal: start.intrinsics.fx, sigma_log: FOCAL_PRIOR_SIGMA };
    refine_from(model, start, img, threshold, first_px, collinear_tol_deg, &prior)
}

/// [`refine`] with the focal prior given.
fn refine_from(
    model: &Polyhedron,
    start: &PinholeView,
    img: &GrayView<'_>,
    threshold: f64,
    first_px: f64,
    collinear_tol_deg: f64,
    prior: &FocalPrior,
) -> Option<PinholeView> {
    let mut cam = *start;
    let mut r = first_px.max(1.5);
    loop {
        cam = refine_step(model, &cam, img, threshold, r, collinear_tol_deg, prior)?;
        if r <= 1.5 {
            return Some(cam);
        }
        r = (r * 0.6).max(1.5);
    }
}

/// One step of [`refine`]: the edge points within `r` px of `cam`'s wire frame (their per-edge consensus,
/// [`consensus`]) and the 7-dof camera refitted to them with the focal prior.
fn refine_step(
    model: &Polyhedron,
    cam: &PinholeView,
    img: &GrayView<'_>,
    threshold: f64,
    r: f64,
    collinear_tol_deg: f64,
    prior: &FocalPrior,
) -> Option<PinholeView> {
    let view = project_wireframe(model, &cam.intrinsics, &cam.camera_T_object, collinear_tol_deg).ok()?;
    // Coarser sampling while the search is wide (the fit there only has to bring the next one within
    // range), one sample per 1/120 of the object at the last.
    let per_object = if r > 1.5 { 40.0 } else { 120.0 };
    let step = (object_px(&view) / per_object).max(1.0);
    let search = edge_search(step, r, threshold);
    let lines = consensus(edge_points(model, &view, img, &search), CONSENSUS_PX);
    if lines.len() < 12 {
        return None;
    }
    let iterations = if r > 1.5 { 8 } else { 15 };
    // While the search is wide the focal length stays at the scale searched (the focal search's grid puts it
    // within 5% of the truth); the edge points of those steps are the likeliest to be texture, and along the
    // focal length and the depth together they barely move the image, so they would drag both far off.
    let held = FocalPrior { sigma_log: WIDE_FOCAL_SIGMA, ..*prior };
    let prior = if r > 1.5 { &held } else { prior };
    fit_view_prior(&[], &lines, cam, (r / 2.0).max(1.0), iterations, Some(prior))
}

/// How well the image's edges agree with `cam`'s wire frame: the edge points within 1.5 px of its visible
/// edges (one per 1/40 of the object) that lie on their edge's consensus line, over the samples searched.
pub fn agreement(
    model: &Polyhedron,
    cam: &PinholeView,
    img: &GrayView<'_>,
    threshold: f64,
    collinear_tol_deg: f64,
) -> f64 {
    let Ok(view) = project_wireframe(model, &cam.intrinsics, &cam.camera_T_object, collinear_tol_deg) else {
        return 0.0;
    };
    let step = (object_px(&view) / 40.0).max(1.0);
    let search = edge_search(step, 1.5, threshold);
    let samples: f64 = view
        .edges
        .iter()
        .map(|e| (e.p1 - e.p0).norm())
        .filter(|&len| len >= 6.0 + step)
        .map(|len| ((len - 6.0) / step).floor() + 1.0)
        .sum();
    let found = consensus(edge_points(model, &view, img, &search), CONSENSUS_PX).len() as f64;
    if samples > 0.0 { found / samples } else { 0.0 }
}

/// Largest distance of an edge point from its edge's consensus line ([`consensus`]), pixels.
pub const CONSENSUS_PX: f64 = 1.0;

/// The edge points of each model edge that lie on one image line: per run of points of one edge (as
/// [`edge_points`] gives them), the line through two of its points that the most points lie within `tol_px`
/// of, and only those points; a run where fewer than a third of the points (and fewer than 3) agree is
/// dropped, a run of fewer than 4 points kept whole. An object's edge is a straight image line; the peaks
/// that texture strokes and clutter put in the search window scatter about it.
pub fn consensus(lines: Vec<LineObs>, tol_px: f64) -> Vec<LineObs> {
    let mut out = Vec::with_capacity(lines.len());
    let mut start = 0;
    while start < lines.len() {
        let same = |l: &LineObs| l.a == lines[start].a && l.b == lines[start].b;
        let end = start + lines[start..].iter().take_while(|l| same(l)).count();
        let run = &lines[start..end];
        if run.len() < 4 {
            out.extend_from_slice(run);
        } else if let Some((a, b)) = consensus_line(run, tol_px) {
            let need = (run.len() / 3).max(3);
            let near: Vec<&LineObs> = run.iter().filter(|l| line_distance(a, b, l.p0) <= tol_px).collect();
            if near.len() >= need {
                out.extend(near.into_iter().copied());
            }
        }
        start = end;
    }
    out
}

/// Distance of `p` from the line through `a` and `b` (pixels; infinite when they coincide).
fn line_distance(a: geometry::Point2, b: geometry::Point2, p: geometry::Point2) -> f64 {
    let d = b - a;
    let len = d.norm();
    if len < 1e-9 { f64::INFINITY } else { (d.x * (p.y - a.y) - d.y * (p.x - a.x)).abs() / len }
}

/// The line through two points of `run` (at least a third of the run apart) with the most points within
/// `tol_px`, ties to the smaller sum of distances; at most 8 x 8 pairs tried.
fn consensus_line(run: &[LineObs], tol_px: f64) -> Option<(geometry::Point2, geometry::Point2)> {
    let n = run.len();
    let picks: Vec<usize> = (0..n.min(8)).map(|i| i * n / n.min(8)).collect();
    let mut best: Option<((usize, f64), (geometry::Point2, geometry::Point2))> = None;
    for &i in &picks {
        for &j in picks.iter().filter(|&&j| 3 * (j.max(i) - j.min(i)) >= n && j > i) {
            let (a, b) = (run[i].p0, run[j].p0);
            let (mut count, mut sum) = (0usize, 0.0);
            for l in run {
                let d = line_distance(a, b, l.p0);
                if d <= tol_px {
                    count += 1;
                    sum += d;
                }
            }
            if best.is_none_or(|(k, _)| count > k.0 || (count == k.0 && sum < k.1)) {
                best = Some(((count, sum), (a, b)));
            }
        }
    }
    best.map(|b| b.1)
}

/// Junction-free hypotheses from the guess (module documentation), refined, in the coarse search's order.
pub fn search(
    model: &Polyhedron,
    guess: &PinholeView,
    img: &GrayView<'_>,
    threshold: f64,
    p: &GuessSearch,
) -> Vec<PinholeView> {
    let wide = GuessSearch { hypotheses: p.starts.max(p.hypotheses), ..p.clone() };
    let (starts, k) = coarse(model, guess, img, threshold, &wide);
    let first = 2.0 * k as f64 + 4.0;
    // Every start through the widest step, ranked by how well the image's edges then agree with it.
    let mut stepped: Vec<(f64, PinholeView, f64)> = starts
        .iter()
        .filter_map(|s| {
            let prior = FocalPrior { focal: s.intrinsics.fx, sigma_log: FOCAL_PRIOR_SIGMA };
            let c = refine_step(model, s, img, threshold, first, p.collinear_tol_deg, &prior)?;
            Some((agreement(model, &c, img, threshold, p.collinear_tol_deg), c, s.intrinsics.fx))
        })
        .collect();
    stepped.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut out: Vec<PinholeView> = Vec::new();
    for (_, s, focal) in stepped.iter().take(p.hypotheses) {
        let prior = FocalPrior { focal: *focal, sigma_log: FOCAL_PRIOR_SIGMA };
        let Some(c) =
            refine_from(model, s, img, threshold, (first * 0.6).max(1.5), p.collinear_tol_deg, &prior)
        else {
            continue;
        };
        let dup = out.iter().any(|o| {
            model.vertices().iter().all(|v| match (o.project(v), c.project(v)) {
                (Some(a), Some(b)) => (a - b).norm() < 0.5,
                _ => false,
            })
        });
        if !dup {
            out.push(c);
        }
    }
    out
}

/// One hypothesis of [`search`] after the verification of [`match_guess`], with what each test said (for
/// diagnostics: why a hypothesis was refused).
#[derive(Clone, Debug)]
pub struct Checked {
    /// The verified camera (refined, refitted to its matches).
    pub cam: PinholeView,
    /// Its edge evidence (None when not measured: a cheaper test refused it, in the search of [`match_guess`]).
    pub evidence: Option<Evidence>,
    /// Its gradient support ([`crate::matching::gradient_support`]; None when not measured).
    pub gradient_support: Option<f64>,
    /// The sanity gates' verdict.
    pub gate: Result<(), GateError>,
    /// The focal ratio (fitted over guessed) lies within [`GuessSearch::focal_range`].
    pub focal_ok: bool,
    /// The image evidence test ([`MatchParams::evidence`], or the segment and gradient supports).
    pub evidence_ok: bool,
    /// Vertex matches.
    pub vertex_matches: usize,
    /// Correspondences (vertex matches plus matched edges).
    pub correspondences: usize,
    /// The vertex RMS is within [`MatchParams::max_rms_px`] (or there is no vertex match).
    pub rms_ok: bool,
    /// Enough vertex matches and correspondences.
    pub counts_ok: bool,
}

impl Checked {
    /// Every test passed.
    pub fn accepted(&self) -> bool {
        self.gate.is_ok() && self.focal_ok && self.evidence_ok && self.rms_ok && self.counts_ok
    }

    /// The tests that refused it.
    fn failed(&self) -> usize {
        [self.gate.is_ok(), self.focal_ok, self.evidence_ok, self.rms_ok, self.counts_ok]
            .iter()
            .filter(|ok| !**ok)
            .count()
    }
}

/// The index of the nearest of the refused hypotheses `all`: the one that failed the fewest tests, ties to
/// the best supported (None when `all` is empty).
pub fn nearest(all: &[Checked]) -> Option<usize> {
    let shown = |c: &Checked| c.evidence.map_or(0.0, |e| e.support);
    (0..all.len()).min_by(|&a, &b| {
        let (a, b) = (&all[a], &all[b]);
        a.failed().cmp(&b.failed()).then(shown(b).total_cmp(&shown(a)))
    })
}

/// What the junction-free hypotheses are built from and checked against: the model, the guess and what the
/// image shows (the gates' image size is the gradient image's).
#[derive(Clone, Copy)]
pub struct GuessInput<'a> {
    /// The object's model.
    pub model: &'a Polyhedron,
    /// The rough camera guess.
    pub guess: &'a PinholeView,
    /// The image's junctions, pixels.
    pub junctions: &'a [ImagePoint],
    /// The image's segments.
    pub segments: &'a [Segment],
    /// The image and its edge threshold.
    pub gradient: &'a GradientCheck<'a>,
    /// The matcher's tuning (verification, gates, evidence).
    pub params: &'a MatchParams,
    /// The search's tuning.
    pub search: &'a GuessSearch,
}

/// The hypotheses of [`search`], each taken with the junctions and segments within `match_tol_px` of its
/// wire frame ([`crate::matching`]), refitted to them and to every edge point within 1.5 px, and checked
/// ([`Checked`]); in the coarse search's order.
pub fn check_hypotheses(input: &GuessInput<'_>) -> Vec<Checked> {
    checked(input, false).into_iter().map(|c| c.0).collect()
}

/// [`check_hypotheses`] with the candidates; when `lazy`, a hypothesis the gates, the focal range, the vertex
/// RMS or the counts refuse is not measured further (its `evidence` and `gradient_support` None, its
/// `evidence_ok` true: the evidence did not refuse it), which leaves every verdict of [`Checked::accepted`]
/// as it is. An absurd camera ([`GateError::absurd`]) is never measured (its `evidence_ok` false).
fn checked(input: &GuessInput<'_>, lazy: bool) -> Vec<(Checked, Candidate)> {
    let GuessInput { model, guess, junctions, segments, gradient, params, search: search_params } = *input;
    let image_size = (gradient.image.width() as u32, gradient.image.height() as u32);
    let cams = search(model, guess, &gradient.image, gradient.threshold, search_params);
    let mut out = Vec::new();
    for cam in cams {
        let prior = FocalPrior { focal: cam.intrinsics.fx, sigma_log: FOCAL_PRIOR_SIGMA };
        let Some(mut c) = candidate_at(model, cam, junctions, segments, image_size, params) else { continue };
        for _ in 0..2 {
            let Some(cam) = final_fit(model, &c, segments, gradient, &prior) else { break };
            let Some(next) = candidate_at(model, cam, junctions, segments, image_size, params) else { break };
            c = next;
        }
        // The image evidence is not measured for an absurd camera (refused anyway, [`GateError::absurd`]).
        let gate = crate::gates::check(&c.cam, guess, model, image_size, &params.gates);
        let measured = gate.as_ref().err().is_none_or(|e| !e.absurd());
        if measured {
            c.measure_edge_lines(gradient, params);
        }
        let ratio = c.cam.intrinsics.fx / guess.intrinsics.fx;
        let (lo, hi) = search_params.focal_range();
        let mut report = Checked {
            cam: c.cam,
            evidence: None,
            gradient_support: None,
            gate,
            focal_ok: (lo..=hi).contains(&ratio),
            evidence_ok: measured,
            vertex_matches: c.matches.len(),
            correspondences: c.matches.len() + c.edges(),
            rms_ok: c.matches.is_empty() || c.rms <= params.max_rms_px,
            counts_ok: c.matches.len() + c.edges() >= params.min_matches.max(6)
                && c.matches.len() >= search_params.min_vertex_matches,
        };
        if measured && (!lazy || report.accepted()) {
            c.measure_evidence(model, segments, gradient, params);
            report.evidence = c.evidence;
            report.gradient_support = c.gradient;
            report.evidence_ok = c.evidence_ok(params);
        }
        out.push((report, c));
    }
    out
}

/// A localization from the guess alone: among [`check_hypotheses`]'s accepted hypotheses, the one whose edges
/// the image shows best. None when no hypothesis is accepted.
pub fn match_guess(input: &GuessInput<'_>) -> Option<Localization> {
    match_guess_checked(input).ok()
}

/// [`match_guess`], or, when no hypothesis is accepted, every hypothesis with what each test said (the
/// reason of the failure).
pub fn match_guess_checked(input: &GuessInput<'_>) -> Result<Localization, Vec<Checked>> {
    let mut all = checked(input, true);
    if !all.iter().any(|c| c.0.accepted()) {
        let mut reports: Vec<Checked> = all.iter().map(|c| c.0.clone()).collect();
        // The nearest is named with its evidence measured: an unmeasured one counts its evidence as passed,
        // so measuring it can only make it farther.
        let unmeasured =
            |r: &Checked| r.evidence.is_none() && r.gate.as_ref().err().is_none_or(|e| !e.absurd());
        while let Some(i) = nearest(&reports).filter(|&i| unmeasured(&reports[i])) {
            let GuessInput { model, segments, gradient, params, .. } = *input;
            let c = &mut all[i].1;
            c.measure_evidence(model, segments, gradient, params);
            let r = &mut reports[i];
            (r.evidence, r.gradient_support, r.evidence_ok) = (c.evidence, c.gradient, c.evidence_ok(params));
            if r.evidence.is_none() {
                break;
            }
        }
        return Err(reports);
    }
    let Some(mut best) =
        all.into_iter().filter(|c| c.0.accepted()).max_by(|a, b| a.1.shown().total_cmp(&b.1.shown()))
    else {
        return Err(Vec::new());
    };
    if input.params.final_edge_fit {
        let image_size = (input.gradient.image.width() as u32, input.gradient.image.height() as u32);
        polish(
            input.model,
            &mut best.1,
            input.guess,
            input.gradient,
            input.segments,
            image_size,
            input.params,
        );
    }
    finish(input.model, best.1).ok_or_else(Vec::new)
}

/// The camera refitted to everything the candidate's wire frame finds: its vertex matches, its matched
/// segments and the edge points within 1.5 px of its edges (Huber 1 px, with the focal prior;
/// [`crate::edgefit::refine`]).
fn final_fit(
    model: &Polyhedron,
    c: &Candidate,
    segments: &[Segment],
    gradient: &GradientCheck<'_>,
    prior: &FocalPrior,
) -> Option<PinholeView> {
    let step = (object_px(&c.view) / 120.0).max(1.0);
    let search = edge_search(step, 1.5, gradient.threshold);
    let seg_obs: Vec<LineObs> = c.lines.iter().map(|l| l.obs(model, segments)).collect();
    let img = &gradient.image;
    let fit = crate::edgefit::FinalFit { search, huber_px: 1.0, passes: 1, prior: Some(prior) };
    crate::edgefit::refine(model, &c.cam, &c.view, &c.matches, &seg_obs, img, &fit, 8.0).map(|(cam, _)| cam)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edgefit::tests::draw;
    use geometry::Pose;
    use geometry::camera::Intrinsics;

    #[test]
    fn a_guess_shifted_turned_and_with_the_focal_length_off_is_found_without_junctions() {
        let (model, truth, img, w, h) = crate::edgefit::tests::drawn_box();
        let g = GrayView::new(w, h, &img).unwrap();
        // 2 cm to the side, turned 6 degrees about the optical axis, focal length 20% long.
        let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 6f64.to_radians());
        let mut guess = variant(&model, &truth, &turn, 1.2);
        guess.camera_T_object.translation.vector += Vector3::new(0.02, 0.0, 0.0);
        let found = search(&model, &guess, &g, 10.0, &GuessSearch::default());
        let view = project_wireframe(&model, &truth.intrinsics, &truth.camera_T_object, 8.0).unwrap();
        let err = |c: &PinholeView| {
            view.vertices
                .iter()
                .map(|v| (c.project(&model.vertices()[v.index]).unwrap() - v.position).norm())
                .fold(0.0, f64::max)
        };
        let best = found.iter().map(err).fold(f64::INFINITY, f64::min);
        assert!(best < 0.3, "best hypothesis {best:.2} px off ({} found)", found.len());
        assert!(err(&guess) > 15.0, "the guess is {:.1} px off", err(&guess));
    }

    /// Edge points of one model edge: on the line `y = 0.1 x + 5` at `x = 0, 4, ...`, with the listed
    /// indices moved off it by the listed offsets (texture peaks).
    fn run(n: usize, off: &[(usize, f64)], edge: f64) -> Vec<LineObs> {
        let a = geometry::Point3::new(edge, 0.0, 0.0);
        let b = geometry::Point3::new(edge, 1.0, 0.0);
        (0..n)
            .map(|i| {
                let x = 4.0 * i as f64;
                let dy = off.iter().find(|o| o.0 == i).map_or(0.0, |o| o.1);
                let p = geometry::Point2::new(x, 0.1 * x + 5.0 + dy);
                LineObs { a, b, p0: p, p1: p }
            })
            .collect()
    }

    #[test]
    fn consensus_keeps_the_points_of_each_edge_that_lie_on_one_line() {
        // Edge 0: 12 points, 4 of them texture peaks 2-6 px off; edge 1: 3 points, kept whole; edge 2: 12
        // points scattered (no 4 on one line within 1 px): dropped.
        let mut lines = run(12, &[(1, 3.0), (4, -2.5), (7, 6.0), (10, 2.0)], 0.0);
        lines.extend(run(3, &[(1, 9.0)], 1.0));
        let offsets = [-13.0, -9.0, 14.0, -13.0, 7.0, -6.0, 12.0, 10.0, -7.0, -18.0, 16.0, -6.0];
        let scattered: Vec<(usize, f64)> = offsets.iter().copied().enumerate().collect();
        lines.extend(run(12, &scattered, 2.0));
        let kept = consensus(lines.clone(), 1.0);
        let on_line = |l: &LineObs| (l.p0.y - (0.1 * l.p0.x + 5.0)).abs() < 1e-9;
        let edge0: Vec<&LineObs> = kept.iter().filter(|l| l.a.x == 0.0).collect();
        assert_eq!(edge0.len(), 8);
        assert!(edge0.iter().all(|l| on_line(l)));
        assert_eq!(kept.iter().filter(|l| l.a.x == 1.0).count(), 3);
        assert_eq!(kept.iter().filter(|l| l.a.x == 2.0).count(), 0);
        // Points all on their line are all kept.
        assert_eq!(consensus(run(20, &[], 0.0), 1.0).len(), 20);
    }

    #[test]
    fn the_edges_agree_with_the_true_view_and_not_with_one_moved_off_it() {
        let (model, truth, img, w, h) = crate::edgefit::tests::drawn_box();
        let g = GrayView::new(w, h, &img).unwrap();
        let at_truth = agreement(&model, &truth, &g, 10.0, 8.0);
        let moved = shifted(&model, &truth, 4.0, 3.0);
        let off = agreement(&model, &moved, &g, 10.0, 8.0);
        assert!(at_truth > 0.9, "agreement at the truth {at_truth:.2}");
        assert!(off < 0.5, "agreement 5 px off {off:.2}");
    }

    #[test]
    fn the_lazy_checks_give_the_verdicts_of_measuring_every_hypothesis() {
        let (model, truth, img, w, h) = crate::edgefit::tests::drawn_box();
        let g = GrayView::new(w, h, &img).unwrap();
        let mut det = crate::segments::SegmentDetector::new(Default::default()).unwrap();
        let segments = det.detect(&g);
        let gradient = GradientCheck { image: g, threshold: det.last_threshold() };
        let found = crate::junctions::find_junctions(&segments, &Default::default()).unwrap();
        let junctions: Vec<ImagePoint> = found.iter().map(ImagePoint::from).collect();
        let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 4f64.to_radians());
        let guess = variant(&model, &shifted(&model, &truth, 9.0, -6.0), &turn, 1.1);
        let params = MatchParams::default();
        // By default, and with more vertex matches needed than the box has, so that the counts refuse all.
        for need in [0, 9] {
            let search = GuessSearch { min_vertex_matches: need, ..GuessSearch::default() };
            let input = GuessInput {
                model: &model,
                guess: &guess,
                junctions: &junctions,
                segments: &segments,
                gradient: &gradient,
                params: &params,
                search: &search,
            };
            let (all, lazy) = (checked(&input, false), checked(&input, true));
            assert_eq!(all.len(), lazy.len());
            assert!(!all.is_empty());
            let mut skipped = 0;
            for ((a, ca), (l, cl)) in all.iter().zip(&lazy) {
                assert_eq!(a.accepted(), l.accepted());
                assert_eq!(
                    (a.gate, a.focal_ok, a.rms_ok, a.counts_ok),
                    (l.gate, l.focal_ok, l.rms_ok, l.counts_ok)
                );
                assert_eq!(ca.edges(), cl.edges());
                if l.evidence.is_some() {
                    assert_eq!(
                        (a.evidence, a.gradient_support, a.evidence_ok),
                        (l.evidence, l.gradient_support, l.evidence_ok)
                    );
                } else {
                    assert!(!a.accepted());
                    skipped += 1;
                }
            }
            if need > 0 {
                assert_eq!(skipped, lazy.len(), "a hypothesis the counts refuse was measured");
            } else {
                assert!(all.iter().any(|a| a.0.accepted()), "no hypothesis accepted");
            }
        }
    }

    #[test]
    fn a_guess_that_puts_the_object_far_beyond_the_image_starts_no_search() {
        let model = Polyhedron::builtin("box").unwrap();
        let (w, h) = (320usize, 240usize);
        let truth = PinholeView {
            intrinsics: Intrinsics::centred(400.0, w as u32, h as u32),
            camera_T_object: Pose::from_parts(
                nalgebra::Translation3::new(0.0, 0.0, 0.35),
                UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.2),
            ),
        };
        let img = draw(&truth, &model, w, h);
        let g = GrayView::new(w, h, &img).unwrap();
        // A focal length a million times too long puts the object millions of pixels across: its edge
        // samples alone would take gigabytes.
        let mut absurd = truth;
        absurd.intrinsics.fx *= 1e6;
        absurd.intrinsics.fy *= 1e6;
        assert!(search(&model, &absurd, &g, 10.0, &GuessSearch::default()).is_empty());
        // The same guess at the image's scale is searched.
        assert!(!search(&model, &truth, &g, 10.0, &GuessSearch::default()).is_empty());
    }
}
