//! Object localization from one image, one call: segments, junctions, network, the object's component,
//! matching against the model's predicted wire frame, `M`.

use crate::camfit::PinholeView;
use crate::guess_search::{Checked, GuessInput, GuessSearch, match_guess_checked};
use crate::image::{ImageError, RgbImage};
use crate::junctions::{Junction, JunctionError, JunctionParams, find_junctions};
use crate::matching::{GradientCheck, ImagePoint, Localization, MatchError, MatchParams, match_model_seeded};
use crate::network::{Network, NodeKind};
use crate::segments::{GrayView, Segment, SegmentDetector, SegmentError, SegmentParams};
use crate::undistort::undistort_image;
use crate::wireframe::project_wireframe;
use geometry::camera::Intrinsics;
use geometry::polyhedron::Polyhedron;
use geometry::{Point2, Pose};
use thiserror::Error;

/// Tuning of [`locate`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LocateParams {
    /// Segment detector.
    pub segments: SegmentParams,
    /// Junction search.
    pub junctions: JunctionParams,
    /// Matching and verification.
    pub matching: MatchParams,
    /// Network components tried, in order of their score with the model's prior (0 means 3).
    pub components_tried: usize,
    /// The image structure a localization must rest on ([`crate::structure`]).
    pub structure: crate::structure::StructureParams,
}

/// Everything [`locate`] found (for overlays and diagnostics).
#[derive(Clone, Debug)]
pub struct Located {
    /// Detected segments.
    pub segments: Vec<Segment>,
    /// Junctions.
    pub junctions: Vec<Junction>,
    /// The network graph.
    pub network: Network,
    /// Index of the component the object was found in.
    pub component: usize,
    /// The verified localization. With a distorted camera every pixel here (segments, junctions, matches,
    /// `M`) is the pinhole camera's (`intrinsics_guess.pinhole()`): `intrinsics_guess.distort_pixel` maps it
    /// to the image.
    pub localization: Localization,
    /// With a distorted camera, the undistorted image the search ran on (row-major, the input's size).
    pub pinhole_image: Option<Vec<u8>>,
}

/// Why [`locate`] failed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LocateError {
    /// Bad image or segment parameters.
    #[error("segments: {0}")]
    Segments(#[from] SegmentError),
    /// Bad junction parameters.
    #[error("junctions: {0}")]
    Junctions(#[from] JunctionError),
    /// Bad edge-line parameters ([`MatchParams::edge_lines`]).
    #[error("edge lines: {0}")]
    EdgeLines(#[from] crate::edge_lines::EdgeLineError),
    /// No component of the network looks like the object.
    #[error("no network component in the image")]
    NoComponent,
    /// The matching found nothing it could verify.
    #[error("{0}")]
    Matching(#[from] MatchError),
    /// Neither path verified a hypothesis: the junction-free search's nearest refused hypothesis, with the
    /// test that refused it, and the junction path's reason.
    #[error("no hypothesis verified: {refused}; the junction path: {junctions}")]
    Refused {
        /// The junction-free search's nearest refused hypothesis (boxed: the error stays small).
        refused: Box<Refused>,
        /// Why the junction path found nothing.
        junctions: MatchError,
    },
    /// The junction-free search's localization failed the residual gate ([`crate::residual_gate`]): its
    /// vertex matches lie off its matched segments' noise, or its own fit cannot place a visible vertex.
    #[error(
        "no hypothesis verified: the junction-free localization ({vertex_matches} vertex and {edge_matches} \
         edge matches) was refused by {refusal}; the junction path: {junctions}"
    )]
    Residuals {
        /// The test it failed, with its figures.
        refusal: Box<crate::residual_gate::GateRefusal>,
        /// Its vertex matches.
        vertex_matches: usize,
        /// Its matched edges.
        edge_matches: usize,
        /// Why the junction path found nothing.
        junctions: MatchError,
    },
    /// The localization's image evidence is an outline that any model with a four-sided view fits
    /// ([`crate::structure`]).
    #[error(
        "the localization ({vertex_matches} vertex and {edge_matches} edge matches) was refused: {refusal}"
    )]
    OutlineOnly {
        /// The outline's figures.
        refusal: crate::structure::OutlineOnly,
        /// Its vertex matches.
        vertex_matches: usize,
        /// Its matched edges.
        edge_matches: usize,
    },
}

/// The nearest hypothesis the junction-free search refused ([`LocateError::Refused`]): the one that failed
/// the fewest tests (ties: the best supported), its figures and the first test it failed.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
#[error(
    "the nearest of {tried} junction-free hypotheses ({vertex_matches} vertex and {edge_matches} edge matches, \
     {support:.2} of the edge samples supported, log-likelihood ratio {llr:.1} nats, gradient support \
     {gradient:.2}, focal ratio {focal_ratio:.3}) was refused by {reason}"
)]
pub struct Refused {
    /// Hypotheses the search refined and checked.
    pub tried: usize,
    /// Its vertex matches.
    pub vertex_matches: usize,
    /// Its matched edges.
    pub edge_matches: usize,
    /// Its edge evidence's support.
    pub support: f64,
    /// Its edge evidence's log-likelihood ratio, nats.
    pub llr: f64,
    /// Its gradient support (NaN when not measured).
    pub gradient: f64,
    /// Its focal length over the guess's.
    pub focal_ratio: f64,
    /// The first test it failed.
    pub reason: RefusedBy,
}

/// The test that refused a junction-free hypothesis ([`Refused`]).
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum RefusedBy {
    /// The sanity gates.
    #[error("the sanity gates: {0}")]
    Gate(crate::gates::GateError),
    /// The focal ratio is outside the searched scales.
    #[error("the focal range ({lo:.2}-{hi:.2} of the guess)")]
    FocalRange {
        /// Least ratio.
        lo: f64,
        /// Largest ratio.
        hi: f64,
    },
    /// The edge evidence ([`crate::evidence::Evidence::refusal`]).
    #[error("the edge evidence: {0}")]
    Evidence(crate::evidence::Refusal),
    /// The image evidence without a measured edge evidence (the segment and gradient supports).
    #[error("the segment and gradient supports")]
    Supports,
    /// The vertex RMS.
    #[error("the vertex rms (over {most:.2} px)")]
    Rms {
        /// [`MatchParams::max_rms_px`].
        most: f64,
    },
    /// Too few vertex matches or correspondences.
    #[error("the correspondence count (at least {need} needed)")]
    Counts {
        /// Correspondences needed.
        need: usize,
    },
}

impl Refused {
    /// The nearest of the refused hypotheses `all` from `guess` (None when there is none).
    pub fn nearest(all: &[Checked], guess: &PinholeView, params: &MatchParams) -> Option<Self> {
        let c = &all[crate::guess_search::nearest(all)?];
        let ev = c.evidence.unwrap_or_default();
        let (lo, hi) = GuessSearch::default().focal_range();
        let reason = if let Err(e) = c.gate {
            RefusedBy::Gate(e)
        } else if !c.focal_ok {
            RefusedBy::FocalRange { lo, hi }
        } else if !c.evidence_ok {
            c.evidence
                .and_then(|e| e.refusal(c.gradient_support, c.vertex_matches, &params.evidence))
                .map_or(RefusedBy::Supports, RefusedBy::Evidence)
        } else if !c.rms_ok {
            RefusedBy::Rms { most: params.max_rms_px }
        } else {
            RefusedBy::Counts { need: params.min_matches.max(6) }
        };
        Some(Self {
            tried: all.len(),
            vertex_matches: c.vertex_matches,
            edge_matches: c.correspondences - c.vertex_matches,
            support: ev.support,
            llr: ev.llr,
            gradient: c.gradient_support.unwrap_or(f64::NAN),
            focal_ratio: c.cam.intrinsics.fx / guess.intrinsics.fx,
            reason,
        })
    }
}

/// Localizes `model` in `image` from a rough camera guess (intrinsics and `camera_T_object`). A guess with
/// lens distortion takes it as known: the image is undistorted first ([`undistort_image`]) and the search runs
/// on the pinhole image (see [`Located::localization`]).
///
/// The built-in box in a rendered 640×480 image (the simulator's default cell, the gripper out of view), from
/// a guess 10° and 5 cm off the true pose:
///
/// ```
/// use geometry::polyhedron::Polyhedron;
/// use geometry::{Intrinsics, se3};
/// use vision::GrayImage;
/// use vision::locate::{LocateParams, locate};
/// use vision::segments::GrayView;
///
/// let model = Polyhedron::builtin("box").unwrap();
/// let image = GrayImage::open("tests/data/locate/doctest/box-640x480.png").unwrap();
/// let k = Intrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480);
/// let guess = se3::from_rows(&[
///     [0.9848093764663606, 0.16402165855241108, -0.056985853943369594, -0.019200558896072844],
///     [0.1392780794154626, -0.9421602821471264, -0.3048534391126132, 0.04903303991828957],
///     [-0.10369237492833729, 0.2922856449950355, -0.9506929015784003, 0.7769115252928761],
///     [0.0, 0.0, 0.0, 1.0],
/// ])
/// .unwrap();
/// let view = GrayView::new(image.width(), image.height(), image.data()).unwrap();
/// let located = locate(&view, &model, &k, &guess, &LocateParams::default()).unwrap();
/// // At least 6 model vertices matched, and the fitted 3×4 camera M puts them within a pixel of their images.
/// let loc = &located.localization;
/// assert!(loc.matches.len() >= 6, "{} matches", loc.matches.len());
/// assert!(loc.inlier_rms_px < 1.0, "{} px", loc.inlier_rms_px);
/// ```
pub fn locate(
    image: &GrayView<'_>,
    model: &Polyhedron,
    intrinsics_guess: &Intrinsics,
    camera_T_object_guess: &Pose,
    params: &LocateParams,
) -> Result<Located, LocateError> {
    if let Some(p) = &params.matching.edge_lines {
        p.validate()?;
    }
    if !intrinsics_guess.is_distorted() {
        return locate_pinhole(image, model, (intrinsics_guess, camera_T_object_guess), params);
    }
    let pixels = undistort_image(image, intrinsics_guess);
    let view = GrayView::new(image.width(), image.height(), &pixels)?;
    let k = intrinsics_guess.pinhole();
    let mut located = locate_pinhole(&view, model, (&k, camera_T_object_guess), params)?;
    located.pinhole_image = Some(pixels);
    Ok(located)
}

thread_local! {
    /// This thread's segment detector, kept between [`locate`] calls: its image-sized buffers (about 20 bytes
    /// a pixel) are reused when the next image has the same size; a kept detector finds the same segments as
    /// a new one.
    static DETECTOR: std::cell::RefCell<Option<SegmentDetector>> = const { std::cell::RefCell::new(None) };
}

/// The segments of `image` and the detector's edge threshold (this thread's kept detector when its parameters
/// are `params`).
fn detect_segments(
    image: &GrayView<'_>,
    params: &SegmentParams,
) -> Result<(Vec<Segment>, f64), SegmentError> {
    DETECTOR.with(|cell| {
        let mut fresh = None;
        let mut kept = cell.try_borrow_mut().ok();
        let slot = kept.as_deref_mut().unwrap_or(&mut fresh);
        let mut det = match slot.take() {
            Some(d) if d.params() == params => d,
            _ => SegmentDetector::new(*params)?,
        };
        let segments = det.detect(image);
        let threshold = det.last_threshold();
        *slot = Some(det);
        Ok((segments, threshold))
    })
}

/// [`locate`] in a pinhole image, from the pinhole camera's guess (intrinsics and `camera_T_object`).
fn locate_pinhole(
    image: &GrayView<'_>,
    model: &Polyhedron,
    (intrinsics_guess, camera_T_object_guess): (&Intrinsics, &Pose),
    params: &LocateParams,
) -> Result<Located, LocateError> {
    let (segments, threshold) = detect_segments(image, &params.segments)?;
    let gradient = GradientCheck { image: *image, threshold };
    let junctions = find_junctions(&segments, &params.junctions)?;
    let network = Network::build(&segments, &junctions);
    let view =
        project_wireframe(model, intrinsics_guess, camera_T_object_guess, params.matching.collinear_tol_deg)
            .map_err(MatchError::from)?;
    let prior = view.component_prior();
    let mut order: Vec<usize> = (0..network.components.len()).collect();
    if let Some(p) = &prior {
        let s: Vec<f64> = order.iter().map(|&c| network.score_with_prior(c, p)).collect();
        order.sort_by(|&a, &b| s[b].total_cmp(&s[a]));
    }
    if order.is_empty() {
        return Err(LocateError::NoComponent);
    }
    let tried = if params.components_tried == 0 { 3 } else { params.components_tried };
    let size = (image.width() as u32, image.height() as u32);
    let all: Vec<ImagePoint> = junctions.iter().map(ImagePoint::from).collect();
    let mut first_err = None;
    for &c in order.iter().take(tried) {
        let pts: Vec<ImagePoint> = network.components[c]
            .nodes
            .iter()
            .filter_map(|&n| match network.nodes[n].kind {
                NodeKind::Junction(j) => Some(ImagePoint::from(&junctions[j])),
                NodeKind::Free(_) => None,
            })
            .collect();
        match match_model_seeded(
            model,
            intrinsics_guess,
            camera_T_object_guess,
            &pts,
            &all,
            &segments,
            Some(&gradient),
            size,
            &params.matching,
        ) {
            Ok(localization) => {
                let localization = structured(localization, model, image, threshold, params)?;
                return Ok(Located {
                    segments,
                    junctions,
                    network,
                    component: c,
                    localization,
                    pinhole_image: None,
                });
            }
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    }
    let junction_err =
        first_err.unwrap_or(MatchError::NoHypothesis { need: params.matching.min_seed_matches });
    match from_guess(model, intrinsics_guess, camera_T_object_guess, &all, &segments, &gradient, params) {
        Some(Ok(localization)) => {
            let localization = gated(localization, junction_err, params)?;
            let localization = structured(localization, model, image, threshold, params)?;
            let component = order[0];
            Ok(Located { segments, junctions, network, component, localization, pinhole_image: None })
        }
        Some(Err(refused)) => {
            Err(LocateError::Refused { refused: Box::new(refused), junctions: junction_err })
        }
        None => Err(LocateError::Matching(junction_err)),
    }
}

/// `localization` when the residual gate passes it ([`crate::residual_gate::judge`]), else the refusal with
/// the junction path's reason.
fn gated(
    localization: Localization,
    junctions: MatchError,
    params: &LocateParams,
) -> Result<Localization, LocateError> {
    let (residuals, risk) = (localization.residual_test, localization.vertex_risk);
    match crate::residual_gate::judge(residuals, risk, &params.matching.residual_gate) {
        Ok(()) => Ok(localization),
        Err(refusal) => {
            let vertex_matches = localization.matches.len();
            let edge_matches = localization.correspondences() - vertex_matches;
            Err(LocateError::Residuals {
                refusal: Box::new(refusal),
                vertex_matches,
                edge_matches,
                junctions,
            })
        }
    }
}

/// `localization` of `model` in `image` (edge threshold `threshold`) when its image evidence is more than an
/// outline of four lines ([`crate::structure::Structure::check`]), else the refusal.
fn structured(
    localization: Localization,
    model: &Polyhedron,
    image: &GrayView<'_>,
    threshold: f64,
    params: &LocateParams,
) -> Result<Localization, LocateError> {
    let (a, p) = (&localization.alignment, &params.structure);
    let (Some(intrinsics), Some(camera_T_object), true) =
        (a.intrinsics, a.camera_T_object, p.min_outline_lines > 0)
    else {
        return Ok(localization);
    };
    let cam = PinholeView { intrinsics, camera_T_object };
    match crate::structure::structure_of(model, &cam, &localization.view, image, threshold, p).check(p) {
        Ok(()) => Ok(localization),
        Err(refusal) => {
            let vertex_matches = localization.matches.len();
            let edge_matches = localization.correspondences() - vertex_matches;
            Err(LocateError::OutlineOnly { refusal, vertex_matches, edge_matches })
        }
    }
}

/// The junction-free localization from the guess ([`match_guess_checked`]), or its nearest refused hypothesis,
/// when [`MatchParams::guess_search`] is on (None: off, or no hypothesis to refuse).
fn from_guess(
    model: &Polyhedron,
    intrinsics_guess: &Intrinsics,
    camera_T_object_guess: &Pose,
    junctions: &[ImagePoint],
    segments: &[Segment],
    gradient: &GradientCheck<'_>,
    params: &LocateParams,
) -> Option<Result<Localization, Refused>> {
    if !params.matching.guess_search {
        return None;
    }
    let guess = PinholeView { intrinsics: *intrinsics_guess, camera_T_object: *camera_T_object_guess };
    let search =
        GuessSearch { collinear_tol_deg: params.matching.collinear_tol_deg, ..GuessSearch::default() };
    let found = match_guess_checked(&GuessInput {
        model,
        guess: &guess,
        junctions,
        segments,
        gradient,
        params: &params.matching,
        search: &search,
    });
    match found {
        Ok(localization) => Some(Ok(localization)),
        Err(all) => Refused::nearest(&all, &guess, &params.matching).map(Err),
    }
}

fn draw_line(buf: &mut [u8], w: usize, h: usize, a: Point2, b: Point2, c: [u8; 3]) {
    if !(a.x.is_finite() && a.y.is_finite() && b.x.is_finite() && b.y.is_finite()) {
        return;
    }
    // At most two samples per pixel of length, clipped to a bound far outside any image.
    let n = ((b - a).norm().ceil().min(1e5) as usize).max(1) * 2;
    for i in 0..=n {
        let p = a + (b - a) * (i as f64 / n as f64);
        let (u, v) = (p.x.round(), p.y.round());
        if u >= 0.0 && v >= 0.0 && (u as usize) < w && (v as usize) < h {
            let o = 3 * (v as usize * w + u as usize);
            buf[o..o + 3].copy_from_slice(&c);
        }
    }
}

fn draw_cross(buf: &mut [u8], w: usize, h: usize, p: Point2, r: f64, c: [u8; 3]) {
    draw_line(buf, w, h, Point2::new(p.x - r, p.y), Point2::new(p.x + r, p.y), c);
    draw_line(buf, w, h, Point2::new(p.x, p.y - r), Point2::new(p.x, p.y + r), c);
}

/// The localization overlay (the paper's Figure 3): the image darkened to half its gray, every detected
/// segment green, junctions as red crosses, the model's visible wire frame through the recovered `M` blue,
/// segments matched to model edges cyan, vertex matches as yellow crosses. Same size as `image`.
pub fn overlay(image: &GrayView<'_>, located: &Located) -> Result<RgbImage, ImageError> {
    let (w, h) = (image.width(), image.height());
    let mut buf = Vec::with_capacity(3 * w * h);
    for v in 0..h {
        buf.extend(image.row(v)[..w].iter().flat_map(|&g| [g / 2, g / 2, g / 2]));
    }
    for s in &located.segments {
        draw_line(&mut buf, w, h, s.p0, s.p1, [0, 200, 0]);
    }
    for j in &located.junctions {
        draw_cross(&mut buf, w, h, j.position, 3.0, [230, 0, 0]);
    }
    let loc = &located.localization;
    for e in &loc.view.edges {
        draw_line(&mut buf, w, h, e.p0, e.p1, [60, 120, 255]);
    }
    for l in &loc.line_matches {
        if let Some(s) = located.segments.get(l.segment) {
            draw_line(&mut buf, w, h, s.p0, s.p1, [0, 230, 230]);
        }
    }
    for (_, p) in &loc.matches {
        draw_cross(&mut buf, w, h, *p, 5.0, [255, 230, 0]);
    }
    RgbImage::from_vec(w, h, buf)
}
