//! Network-to-network matching: image junctions and segments against the model's predicted wire frame,
//! verified through `M`.
//!
//! Seeded hypothesise-and-verify. The wire frame is projected with the rough camera ([`project_wireframe`]).
//! A **seed** pairs one visible predicted edge (two visible vertices `i, j` joined by a fully visible edge)
//! with an ordered pair of image junctions `a, b`; the 2-D similarity taking `(i, j)` to `(a, b)` must have a
//! scale in `[1/max_scale, max_scale]` and a rotation below `max_rotation_deg` (the guess is rough, not wrong).
//! It moves every predicted vertex; each one finds its nearest junction within `seed_tol_px`, one point per
//! vertex found, one more half point when the junction types agree. The best-scoring seeds (at least
//! `min_seed_matches` vertices) are **verified**:
//! 1. a first camera: with 6 or more seed pairs [`estimation::alignment::align`] (robust, focal-only), else
//!    (or when it fails) the focal-only pinhole fitted to the seed pairs from the guess ([`fit_view`]);
//! 2. three rounds, association radius `verify_tol_px`, then 2/3 and 1/2 of it: the whole model re-projected
//!    with the current camera (hidden lines removed), visible vertices associated with mutually nearest
//!    junctions, detected segments with the visible edges they lie on (direction within `line_angle_deg`,
//!    both ends within the radius of the edge's line and inside its extent), and the camera refitted to both
//!    kinds of correspondence (robust, Huber);
//! 3. the same once more with the final radius `match_tol_px`; every returned vertex match and every returned
//!    segment lies within `match_tol_px` of its image through the final `M`.
//!
//! A hypothesis is accepted when at least `min_vertex_matches` vertices match, vertices plus matched edges
//! (edges with at least one segment on them) number at least `min_matches`, the vertex RMS is at most
//! `max_rms_px`, and at least `min_edge_support` of the predicted visible edge length lies on detected
//! segments (within `support_tol_px`, direction within 5 degrees) and, when the image is given, the gradient
//! support at least `min_gradient_support`; or, instead of both supports, when the edge evidence along the
//! projected model accepts it ([`crate::evidence`]). Among accepted hypotheses the one with most
//! correspondences and support wins; ties (symmetric objects) go to the pose closest to the guess. Nothing
//! accepted: [`MatchError::NotVerified`], never a result.

use crate::camfit::{FocalPrior, LineObs, PinholeView, PointObs, fit_view};
use crate::edgefit::{EdgeSearch, FinalFit, SubPixel, refine};
pub use crate::junctions::ImagePoint;
use crate::segments::{GrayView, Segment};
use crate::wireframe::{WireframeError, WireframeView, project_wireframe, project_wireframe_in};
use estimation::alignment::{AlignInput, AlignOptions, Alignment, CameraModel, align};
use geometry::camera::Intrinsics;
use geometry::polyhedron::Polyhedron;
use geometry::{Point2, Point3, Pose, ProjectiveBasis};
use thiserror::Error;

/// Vertex matches that determine the 3x4 camera `M` on their own (11 unknowns, two equations each), when
/// their model points do not lie in one plane ([`vertices_fix_m`]).
pub const VERTICES_FIXING_M: usize = 6;

/// Least spread of the model points out of their best plane, relative to their spread in it (the smallest
/// over the largest singular value of the centred points), for [`vertices_fix_m`].
const NON_COPLANAR: f64 = 1e-3;

/// Whether the model vertices `matched` (indices into `vertices`) fix the 3x4 camera `M` on their own: at
/// least [`VERTICES_FIXING_M`] of them, not all in one plane (points of one plane give the plane's
/// homography, 8 unknowns, not `M`).
pub fn vertices_fix_m(vertices: &[Point3], matched: impl IntoIterator<Item = usize>) -> bool {
    let pts: Vec<nalgebra::Vector3<f64>> =
        matched.into_iter().filter_map(|i| vertices.get(i)).map(|p| p.coords).collect();
    if pts.len() < VERTICES_FIXING_M {
        return false;
    }
    let mean = pts.iter().sum::<nalgebra::Vector3<f64>>() / pts.len() as f64;
    let scatter = pts.iter().fold(nalgebra::Matrix3::zeros(), |a, p| a + (p - mean) * (p - mean).transpose());
    let sv = scatter.symmetric_eigenvalues().map(|x| x.max(0.0).sqrt());
    let (lo, hi) = (sv.min(), sv.max());
    hi > 0.0 && lo >= NON_COPLANAR * hi
}

/// Tuning of [`match_model`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MatchParams {
    /// Seed association radius, pixels (after the seed's similarity).
    pub seed_tol_px: f64,
    /// Largest seed scale change (and its inverse).
    pub max_scale: f64,
    /// Largest seed rotation, degrees.
    pub max_rotation_deg: f64,
    /// Seeds verified (best scores first).
    pub max_hypotheses: usize,
    /// Fewest vertices a seed must put on junctions.
    pub min_seed_matches: usize,
    /// First association radius of the verification, pixels.
    pub verify_tol_px: f64,
    /// Final association radius: largest distance of a returned match to its image through `M`, pixels.
    pub match_tol_px: f64,
    /// Largest angle between a segment and the model edge it is matched with, degrees.
    pub line_angle_deg: f64,
    /// Shortest segment used as a line correspondence, pixels.
    pub min_line_length_px: f64,
    /// Huber threshold of the camera fit, pixels.
    pub huber_px: f64,
    /// Fewest vertex matches of an accepted localization.
    pub min_vertex_matches: usize,
    /// Fewest correspondences (vertex matches plus matched edges) of an accepted localization.
    pub min_matches: usize,
    /// Largest vertex RMS reprojection error, pixels.
    pub max_rms_px: f64,
    /// Distance of a predicted edge point to a supporting segment, pixels.
    pub support_tol_px: f64,
    /// Least fraction of the predicted visible edge length on detected segments.
    pub min_edge_support: f64,
    /// Collinear tolerance of T-type predicted vertices, degrees (as the junction search).
    pub collinear_tol_deg: f64,
    /// Least fraction of the sample points along the whole visible predicted wire frame where the image has an
    /// edge of the predicted direction ([`gradient_support`]; checked when an image is given).
    pub min_gradient_support: f64,
    /// Sanity limits on every accepted camera ([`crate::gates`]).
    pub gates: crate::gates::GateParams,
    /// Refit the accepted camera to every edge pixel ([`crate::edgefit`]), with the focal prior below.
    pub final_edge_fit: bool,
    /// Passes of the final edge fit (at least 1): each after the first searches the edge points again around
    /// the wire frame of the previous pass's camera and refits (the first searches around the hypothesis's
    /// view, up to a pixel off). 2 by default (docs/localization.md, "Bias of the edge points").
    pub final_fit_passes: usize,
    /// The sub-pixel estimator of the final edge fit's edge points ([`crate::edgefit::SubPixel`]): the
    /// parabola by default. [`SubPixel::Recentred`], whose edge point does not depend on where the search
    /// started, keeps the fit from staying where its wire frame put it, but its cameras trip the residual
    /// test on two-line junctions more often (docs/localization.md, "The final fit's end point").
    pub final_fit_subpixel: SubPixel,
    /// Contrast floor of the final edge fit's edge points, in multiples of the detector's noise-adapted
    /// gradient threshold (at least 1): the largest derivative within a point's search must reach it. A face
    /// with nearly the background's gray (a few gray levels of step under the image noise) passes the
    /// threshold at some samples, and the largest derivative there is as often the noise's as the step's: its
    /// points lie 2-3 times as far from the edge as a strong step's (unit test
    /// `weak_steps_give_points_off_their_edge_and_the_contrast_floor_drops_them`), and all on one edge they
    /// move the camera. 2 by default (docs/localization.md, "The contrast floor of the edge points").
    pub final_fit_contrast: f64,
    /// Standard deviation of the prior on the guess's focal length in the final edge fit, on the log of the
    /// focal length, for a pixel residual of 1 px (0: no prior). From one image of a small object the focal
    /// length and the depth are nearly exchangeable (weak perspective); the prior keeps the pair where the
    /// guess puts it unless the edges say otherwise.
    pub focal_prior_sigma: f64,
    /// Standard deviation of the prior on the guess's focal length in the verification's camera fits, on the
    /// log of the focal length, for a pixel residual of 1 px (0: none): it keeps a fit to a few vertices of a
    /// small, nearly orthographic view from sliding along the focal-depth valley to an absurd camera.
    pub verify_focal_prior_sigma: f64,
    /// Verification by edge evidence along the projected model ([`crate::evidence`]; used when an image is
    /// given to the matcher).
    pub evidence: crate::evidence::EvidenceParams,
    /// Where the image's edges end against the visible vertices ([`crate::edge_ends`]): with it, under the
    /// support floor the line matches make up the vertex matches' count when the corners hold (None: the
    /// vertex matches alone).
    pub edge_ends: Option<crate::edge_ends::EndParams>,
    /// When no junction hypothesis is verified, search and refine the guess itself against the image's edges
    /// ([`crate::guess_search`]; needs the image).
    pub guess_search: bool,
    /// Line matches from edge points ([`crate::edge_lines`]; needs the image; None: segments only).
    pub edge_lines: Option<crate::edge_lines::EdgeLineParams>,
    /// The residual gate on every returned camera ([`crate::residual_gate`]).
    pub residual_gate: crate::residual_gate::ResidualGateParams,
}

impl Default for MatchParams {
    fn default() -> Self {
        Self {
            seed_tol_px: 10.0,
            max_scale: 1.4,
            max_rotation_deg: 30.0,
            max_hypotheses: 12,
            min_seed_matches: 4,
            verify_tol_px: 3.0,
            match_tol_px: 1.0,
            line_angle_deg: 4.0,
            min_line_length_px: 8.0,
            huber_px: 1.0,
            min_vertex_matches: 4,
            min_matches: 6,
            max_rms_px: 1.0,
            support_tol_px: 1.5,
            min_edge_support: 0.85,
            collinear_tol_deg: 8.0,
            min_gradient_support: 0.97,
            gates: crate::gates::GateParams::default(),
            final_edge_fit: true,
            final_fit_passes: 2,
            final_fit_subpixel: SubPixel::Parabola,
            final_fit_contrast: 2.0,
            focal_prior_sigma: 0.1,
            verify_focal_prior_sigma: 0.25,
            evidence: crate::evidence::EvidenceParams::default(),
            edge_ends: Some(crate::edge_ends::EndParams::default()),
            guess_search: true,
            edge_lines: Some(crate::edge_lines::EdgeLineParams::default()),
            residual_gate: crate::residual_gate::ResidualGateParams::default(),
        }
    }
}

/// A detected segment lying on the image of a model edge.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LineMatch {
    /// The model edge's vertices.
    pub edge: [usize; 2],
    /// Index of the segment in the slice given to the matcher.
    pub segment: usize,
}

impl LineMatch {
    /// The line observation of this match: the model edge (object frame) and its segment's ends (pixels).
    pub fn obs(&self, model: &Polyhedron, segments: &[Segment]) -> LineObs {
        let (v, s) = (model.vertices(), &segments[self.segment]);
        LineObs { a: v[self.edge[0]], b: v[self.edge[1]], p0: s.p0, p1: s.p1 }
    }
}

/// A verified localization.
#[derive(Clone, Debug, PartialEq)]
pub struct Localization {
    /// `(model vertex index, image position)`, ascending by vertex index: junctions within
    /// [`MatchParams::match_tol_px`] of the vertex's image through `M`.
    pub matches: Vec<(usize, Point2)>,
    /// Segments on model edges, each within `match_tol_px` of the edge's image through `M`.
    pub line_matches: Vec<LineMatch>,
    /// The camera: `camera_matrix` (acting on object coordinates), its intrinsics and `camera_T_object`,
    /// fitted to the vertex and line matches (focal-only pinhole); `inliers` are the matched vertices. The goal
    /// image fields are empty (no gripper here: see [`Localization::goal_image`]).
    pub alignment: Alignment,
    /// RMS reprojection error over the vertex matches, pixels.
    pub inlier_rms_px: f64,
    /// RMS distance of the matched segments' ends to their edges' images, pixels.
    pub line_rms_px: f64,
    /// Fraction of the predicted visible edge length lying on detected segments.
    pub edge_support: f64,
    /// Fraction of the whole visible wire frame on image edges ([`gradient_support`]); None when no image was
    /// given to the matcher.
    pub gradient_support: Option<f64>,
    /// The model's predicted view through the recovered camera.
    pub view: WireframeView,
    /// The edge evidence of the predicted view ([`crate::evidence`]); None when no image was given.
    pub edge_evidence: Option<crate::evidence::Evidence>,
    /// Model edges matched by the edge points along their image ([`crate::edge_lines`]), each within
    /// `match_tol_px` of the edge's image through `M`; an edge may also have segments in `line_matches`.
    pub edge_lines: Vec<crate::edge_lines::EdgeLine>,
    /// Covariance of the camera's 7 parameters from the final fit to every edge pixel
    /// ([`crate::camfit::covariance`]: rotation vector and translation applied on the left, log focal scale);
    /// None when that fit was not made.
    pub covariance: Option<nalgebra::SMatrix<f64, 7, 7>>,
    /// The residual test of the returned camera ([`crate::residual_gate`]); None when there was nothing to
    /// test (no vertex match or no matched segment).
    pub residual_test: Option<crate::residual_gate::ResidualTest>,
    /// The precision of its least certain visible vertex under [`Localization::covariance`]
    /// ([`crate::residual_gate::vertex_risk`]); None without the covariance.
    pub vertex_risk: Option<crate::residual_gate::VertexRisk>,
}

impl Localization {
    /// Number of correspondences: vertex matches plus model edges with at least one matched segment or
    /// edge-point line ([`Localization::edge_lines`]).
    pub fn correspondences(&self) -> usize {
        self.matches.len() + matched_edges(&self.line_matches, &self.edge_lines)
    }

    /// Image of an object point (metres, object frame) through `M`; None at or behind the camera.
    pub fn project(&self, p: &Point3) -> Option<Point2> {
        geometry::ProjectiveCamera { matrix: self.alignment.camera_matrix }.project_in_front(p).ok()
    }

    /// The predicted error of the goal image (RMS over the marks of the 2-D standard deviation,
    /// `sqrt(mean trace Σ_j)`, pixels) from [`Localization::covariance`]; None without it.
    pub fn goal_image_sigma_px(&self, object_T_gripper: &Pose, gripper_points: &[Point3]) -> Option<f64> {
        let cov = self.covariance.as_ref()?;
        let cam = PinholeView {
            intrinsics: self.alignment.intrinsics?,
            camera_T_object: self.alignment.camera_T_object?,
        };
        let mut s = 0.0;
        for b in gripper_points {
            s += cam.image_covariance(cov, &(object_T_gripper * b))?.trace();
        }
        Some((s / gripper_points.len().max(1) as f64).sqrt())
    }

    /// The goal image `s*_j = M D B_j` of gripper marks `B_j` (gripper frame) at the grasp
    /// `D = object_T_gripper`; None when a mark is at or behind the camera.
    pub fn goal_image(&self, object_T_gripper: &Pose, gripper_points: &[Point3]) -> Option<Vec<Point2>> {
        gripper_points.iter().map(|b| self.project(&(object_T_gripper * b))).collect()
    }
}

/// Why no localization was returned.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MatchError {
    /// The model cannot be projected with the guess.
    #[error("camera guess: {0}")]
    Wireframe(#[from] WireframeError),
    /// Fewer visible model vertices than matches needed.
    #[error("the camera guess shows only {got} model vertices (at least {need} needed)")]
    TooFewPredicted {
        /// Visible vertices.
        got: usize,
        /// Needed.
        need: usize,
    },
    /// Fewer image junctions than matches needed.
    #[error("only {got} junctions found in the image (at least {need} needed)")]
    TooFewJunctions {
        /// Junctions.
        got: usize,
        /// Needed.
        need: usize,
    },
    /// No seed put enough vertices on junctions.
    #[error("no hypothesis puts {need} model vertices on image junctions")]
    NoHypothesis {
        /// Needed.
        need: usize,
    },
    /// Hypotheses were tried and none was verified.
    #[error(
        "no hypothesis verified (best: {best_matches} vertex and {best_lines} edge matches, {best_support:.2} of \
         the edges supported, rms {best_rms:.2} px)"
    )]
    NotVerified {
        /// Vertex matches of the best hypothesis.
        best_matches: usize,
        /// Model edges with a matched segment, of the best hypothesis.
        best_lines: usize,
        /// Its edge support.
        best_support: f64,
        /// Its vertex RMS, pixels.
        best_rms: f64,
    },
    /// A hypothesis passed every other test and failed the residual gate ([`crate::residual_gate`]).
    #[error(
        "no hypothesis verified (one with {vertex_matches} vertex and {edge_matches} edge matches passed every test \
         but {refusal})"
    )]
    Residuals {
        /// The test it failed, with its figures.
        refusal: Box<crate::residual_gate::GateRefusal>,
        /// Its vertex matches.
        vertex_matches: usize,
        /// Its matched edges.
        edge_matches: usize,
    },
}

/// Finds the model in the image (module documentation). `junctions`: the candidate image vertices (usually
/// those of the chosen network component); `segments`: all detected segments (line matches, edge support);
/// `image_size`: width, height.
pub fn match_model(
    model: &Polyhedron,
    intrinsics_guess: &Intrinsics,
    camera_T_object_guess: &Pose,
    junctions: &[ImagePoint],
    segments: &[Segment],
    image_size: (u32, u32),
    params: &MatchParams,
) -> Result<Localization, MatchError> {
    match_model_seeded(
        model,
        intrinsics_guess,
        camera_T_object_guess,
        junctions,
        junctions,
        segments,
        None,
        image_size,
        params,
    )
}

/// A verified hypothesis before it is packaged.
#[derive(Clone)]
pub(crate) struct Candidate {
    pub(crate) cam: PinholeView,
    pub(crate) matches: Vec<(usize, Point2)>,
    pub(crate) lines: Vec<LineMatch>,
    pub(crate) rms: f64,
    pub(crate) line_rms: f64,
    pub(crate) support: f64,
    pub(crate) gradient: Option<f64>,
    pub(crate) evidence: Option<crate::evidence::Evidence>,
    pub(crate) edge_lines: Vec<crate::edge_lines::EdgeLine>,
    pub(crate) view: WireframeView,
    pub(crate) covariance: Option<nalgebra::SMatrix<f64, 7, 7>>,
    /// The vertex matches fix `M` on their own ([`vertices_fix_m`]).
    pub(crate) fixes_m: bool,
    /// The junction of each vertex match (None when no junction is at its position), in the order of
    /// `matches`.
    pub(crate) junctions: Vec<Option<ImagePoint>>,
    /// The residual test of the vertex matches against the segment ends ([`crate::residual_gate::test`]).
    pub(crate) residuals: Option<crate::residual_gate::ResidualTest>,
    /// The least certain visible vertex under `covariance` ([`crate::residual_gate::vertex_risk`]).
    pub(crate) risk: Option<crate::residual_gate::VertexRisk>,
    /// Where the image's edges end against the visible vertices ([`crate::edge_ends::edge_ends`]; None
    /// before [`Candidate::measure`] or with [`MatchParams::edge_ends`] off).
    pub(crate) ends: Option<crate::edge_ends::EndCheck>,
}

impl Candidate {
    pub(crate) fn edges(&self) -> usize {
        matched_edges(&self.lines, &self.edge_lines)
    }

    /// Edge evidence (with the segments inside the object that no edge explains) and gradient support
    /// measured in `g`'s image.
    pub(crate) fn measure(
        &mut self,
        model: &Polyhedron,
        segments: &[Segment],
        g: &GradientCheck<'_>,
        params: &MatchParams,
    ) {
        self.measure_edge_lines(g, params);
        self.measure_evidence(model, segments, g, params);
    }

    /// The edge lines of [`Candidate::measure`] alone (what [`Candidate::edges`] counts), measured in `g`'s
    /// image.
    pub(crate) fn measure_edge_lines(&mut self, g: &GradientCheck<'_>, params: &MatchParams) {
        self.edge_lines = params.edge_lines.map_or_else(Vec::new, |p| {
            crate::edge_lines::edge_lines(&self.view, &g.image, g.threshold, params.match_tol_px, &p)
        });
    }

    /// The rest of [`Candidate::measure`]: the edge evidence, the gradient support and the residual test
    /// (none of them reads the edge lines).
    pub(crate) fn measure_evidence(
        &mut self,
        model: &Polyhedron,
        segments: &[Segment],
        g: &GradientCheck<'_>,
        params: &MatchParams,
    ) {
        // The edges the model predicts to show no contrast are no evidence either way; nor, for a hypothesis
        // that explains every image edge around it, are the creases between two faces of one gray
        // ([`crate::shading`]).
        let faces = crate::wireframe::FaceImages::new(model, &self.cam.intrinsics, &self.cam.camera_T_object);
        let like = crate::wireframe::without_like_faced_silhouettes(&faces, &self.view);
        let unseen = crate::shading::without_unseen_edges(&faces, &like, &g.image, g.threshold);
        let (g0, e0) = self.evidence_of(&unseen, model, segments, g, params);
        let complete = e0.continued + e0.leaving == 0;
        let (gradient, e) = if complete || unseen.edges.len() == like.edges.len() {
            (g0, e0)
        } else {
            self.evidence_of(&like, model, segments, g, params)
        };
        self.gradient = Some(gradient);
        self.evidence = Some(e);
        self.ends = params.edge_ends.map(|p| crate::edge_ends::edge_ends(&unseen, &g.image, g.threshold, &p));
        self.residuals = self.residual_test(model, segments);
    }

    /// The residual test of this candidate's vertex matches against the ends of its matched segments
    /// ([`crate::residual_gate::test`]).
    fn residual_test(
        &self,
        model: &Polyhedron,
        segments: &[Segment],
    ) -> Option<crate::residual_gate::ResidualTest> {
        let lines: Vec<LineObs> = self.lines.iter().map(|l| l.obs(model, segments)).collect();
        crate::residual_gate::test(model, &self.cam, &self.view, (&self.matches, &self.junctions), &lines)
    }

    /// The residual gate's verdict on this candidate ([`MatchParams::residual_gate`]).
    pub(crate) fn gate(&self, params: &MatchParams) -> Result<(), crate::residual_gate::GateRefusal> {
        crate::residual_gate::judge(self.residuals, self.risk, &params.residual_gate)
    }

    /// The gradient support and the edge evidence of the edge parts `shown` (with the segments the whole view
    /// leaves unexplained).
    fn evidence_of(
        &self,
        shown: &WireframeView,
        model: &Polyhedron,
        segments: &[Segment],
        g: &GradientCheck<'_>,
        params: &MatchParams,
    ) -> (f64, crate::evidence::Evidence) {
        let mut p = params.evidence;
        let census = crate::evidence::SegmentCensus::of(model, &self.cam, &self.view, segments, &p);
        if census.textured(&p) {
            p.peak_fraction = p.textured_peak_fraction;
        }
        let mut e = crate::evidence::measure(shown, &g.image, g.threshold, &p);
        let gradient = gradient_support(shown, g);
        if e.weak > 0 {
            e.gradient_without_weak = Some(gradient_support(&e.without_weak_parts(shown), g));
        }
        // The completeness terms, where a test needs them: the edge evidence's when its edges pass, the segment
        // path's ([`Candidate::evidence_ok`]) when its supports pass and the edge evidence does not.
        let edges = e.edges_accepted(&p);
        let segment_path = !self.fixes_m
            && self.support >= params.min_edge_support
            && gradient >= params.min_gradient_support;
        if edges || segment_path {
            (e.unexplained, e.leaving) = census.unexplained(&p);
        }
        if !edges && segment_path {
            crate::evidence::measure_continued(&mut e, shown, &g.image, g.threshold, &p);
        }
        (gradient, e)
    }

    /// The image evidence test: the edge evidence accepts it ([`crate::evidence::Evidence::accepted`]) and the
    /// gradient support reaches [`crate::evidence::EvidenceParams::min_gradient_support`] (or, when the image
    /// shows no edge going on beyond the object, [`crate::evidence::EvidenceParams::min_gradient_support_complete`]);
    /// or
    /// the segment and gradient supports reach [`MatchParams::min_edge_support`] and
    /// [`MatchParams::min_gradient_support`] and the completeness terms hold
    /// ([`crate::evidence::Evidence::explains_the_image`]; without an image: the segment support alone).
    pub(crate) fn evidence_ok(&self, params: &MatchParams) -> bool {
        // The segment and gradient supports, and (when measured, unless the vertex matches alone fix `M`)
        // no image edge the hypothesis leaves unexplained: a model whose every edge lies on the object's,
        // matched at a few junctions, is still refused by the rest.
        let supports = self.support >= params.min_edge_support
            && self.gradient.is_none_or(|g| g >= params.min_gradient_support)
            && (self.fixes_m || self.evidence.is_none_or(|e| e.explains_the_image(&params.evidence)));
        let ev = &params.evidence;
        let evidence = self.evidence.filter(|e| e.accepted(ev) && self.null_vertices_ok(e, ev));
        supports || evidence.is_some_and(|e| self.gradient_floor_ok(&e, ev))
    }

    /// A hypothesis under the support floor, accepted by its edges' own nulls
    /// ([`crate::evidence::Evidence::confirmed_by_the_null`]), has at least
    /// [`crate::evidence::EvidenceParams::null_vertex_matches`] vertex matches, not coplanar (always true at
    /// the floor).
    fn null_vertices_ok(&self, e: &crate::evidence::Evidence, ev: &crate::evidence::EvidenceParams) -> bool {
        let vertices = e.vertices_ok(self.matches.len(), ev) && (e.at_the_floor(ev) || self.fixes_m);
        vertices || self.lines_fix_m(ev)
    }

    /// Under the support floor the line matches make up the count of [`Self::null_vertices_ok`]: the vertex
    /// and line matches number at least [`crate::evidence::EvidenceParams::null_vertex_matches`], and the
    /// image's edges end at every visible vertex ([`crate::edge_ends::EndCheck::corners_hold`]): what pins
    /// the camera along its edges where the vertex matches alone do not.
    fn lines_fix_m(&self, ev: &crate::evidence::EvidenceParams) -> bool {
        self.matches.len() + self.edges() >= ev.null_vertex_matches
            && self.ends.is_some_and(|x| x.corners_hold())
    }

    /// The gradient support reaches the evidence's floor for `e`: [`crate::evidence::EvidenceParams::min_gradient_support`]
    /// when `e` shows an edge going on beyond the object (a continued extension or a leaving segment) or a
    /// weak edge part ([`crate::evidence::Evidence::complete`]; with weak parts alone, the support of the rest
    /// of the wire frame, and the whole's at the complete floor: [`crate::evidence::Evidence::gradient_ok`]),
    /// [`crate::evidence::EvidenceParams::min_gradient_support_complete`] otherwise (always, without an image).
    fn gradient_floor_ok(&self, e: &crate::evidence::Evidence, ev: &crate::evidence::EvidenceParams) -> bool {
        self.gradient.is_none_or(|g| e.gradient_ok(g, ev))
    }

    /// Whether this refit of the verified candidate `before` keeps its verification: the evidence for the
    /// whole wire frame does not fall (total log-likelihood ratio at least `before`'s) and every other test
    /// of [`Candidate::evidence_ok`] holds. An edge part the moved view loses counts against it in the total;
    /// it does not veto a hypothesis the image has already verified.
    fn refit_holds(&self, before: &Candidate, params: &MatchParams) -> bool {
        let (Some(mut e), Some(b)) = (self.evidence, before.evidence) else {
            return false;
        };
        e.against = 0;
        let ev = &params.evidence;
        e.llr >= b.llr && self.gradient_floor_ok(&e, ev) && e.accepted(ev) && self.null_vertices_ok(&e, ev)
    }

    /// Fraction of the predicted edges the image shows: the edge evidence's support when measured, else the
    /// segment support.
    pub(crate) fn shown(&self) -> f64 {
        self.evidence.map_or(self.support, |e| e.support)
    }
}

/// [`match_model`] with seeds from `seed_junctions` (for example the object's network component), the
/// verification's associations from `junctions` (for example all junctions of the image, so that a vertex
/// cut off the component still counts), and, when `gradient` is given, the check that the whole visible wire
/// frame lies on image edges ([`gradient_support`] at least [`MatchParams::min_gradient_support`]).
#[allow(clippy::too_many_arguments)]
pub fn match_model_seeded(
    model: &Polyhedron,
    intrinsics_guess: &Intrinsics,
    camera_T_object_guess: &Pose,
    seed_junctions: &[ImagePoint],
    junctions: &[ImagePoint],
    segments: &[Segment],
    gradient: Option<&GradientCheck<'_>>,
    image_size: (u32, u32),
    params: &MatchParams,
) -> Result<Localization, MatchError> {
    let need = params.min_vertex_matches.max(3);
    let view = project_wireframe(model, intrinsics_guess, camera_T_object_guess, params.collinear_tol_deg)?;
    if view.vertices.len() < need {
        return Err(MatchError::TooFewPredicted { got: view.vertices.len(), need });
    }
    if seed_junctions.len() < need {
        return Err(MatchError::TooFewJunctions { got: seed_junctions.len(), need });
    }
    let seeds = seeds(&view, seed_junctions, params);
    if seeds.is_empty() {
        return Err(MatchError::NoHypothesis { need: params.min_seed_matches.max(need) });
    }
    let guess = PinholeView { intrinsics: *intrinsics_guess, camera_T_object: *camera_T_object_guess };
    let mut accepted = Vec::new();
    let mut best_fail = (0usize, 0usize, 0.0f64, f64::INFINITY);
    let mut refused = None;
    for (_, pairs) in seeds.iter().take(params.max_hypotheses) {
        let pairs: Vec<(usize, Point2)> =
            pairs.iter().map(|&(i, k)| (i, seed_junctions[k].position)).collect();
        let Some(mut c) = verify(model, &guess, &pairs, junctions, segments, image_size, params) else {
            continue;
        };
        let ctx = (model, &guess, segments, gradient, image_size);
        let Some(score) = judge_seed(&mut c, ctx, params, &mut best_fail, &mut refused) else {
            continue;
        };
        let dist = (c.cam.camera_T_object.rotation.inverse() * camera_T_object_guess.rotation).angle();
        accepted.push((score, dist, c));
    }
    let not_verified = refused.unwrap_or(MatchError::NotVerified {
        best_matches: best_fail.0,
        best_lines: best_fail.1,
        best_support: best_fail.2,
        best_rms: best_fail.3,
    });
    let polish_fit = |c: &mut Candidate| {
        if let Some(g) = gradient.filter(|_| params.final_edge_fit) {
            polish(model, c, &guess, g, segments, image_size, params);
        }
    };
    first_gated(model, accepted, polish_fit, not_verified, params)
}

/// The junction path's tests of one verified candidate `c` (model, guess, segments, gradient and image size
/// in `ctx`): its score when every test passes; else None, with the best refused hypothesis `best_fail`
/// (vertex matches, matched edges, support, RMS) and the first residual-gate refusal `refused` updated. The
/// edge lines are measured only where they count (the correspondence test, the best refused hypothesis) and
/// the edge evidence only where it can decide (the cheaper tests passed) or is reported (the best refused
/// hypothesis's support): the same verdicts and figures as measuring every hypothesis.
fn judge_seed(
    c: &mut Candidate,
    (model, guess, segments, gradient, image_size): (
        &Polyhedron,
        &PinholeView,
        &[Segment],
        Option<&GradientCheck<'_>>,
        (u32, u32),
    ),
    params: &MatchParams,
    best_fail: &mut (usize, usize, f64, f64),
    refused: &mut Option<MatchError>,
) -> Option<f64> {
    let need = params.min_vertex_matches.max(3);
    let sane = crate::gates::check(&c.cam, guess, model, image_size, &params.gates).is_ok();
    let without_edges = sane && c.matches.len() >= need && c.rms <= params.max_rms_px;
    // Fewer vertex matches than the best refused hypothesis's cannot replace it, whatever its edges.
    if let Some(g) = gradient.filter(|_| without_edges || c.matches.len() >= best_fail.0) {
        c.measure_edge_lines(g, params);
    }
    let n_edges = c.edges();
    let cheap = without_edges && c.matches.len() + n_edges >= params.min_matches.max(6);
    let measure = |c: &mut Candidate| {
        if let Some(g) = gradient {
            c.measure_evidence(model, segments, g, params);
        }
    };
    if cheap {
        measure(c);
    }
    let others = cheap && c.evidence_ok(params);
    let gate = c.gate(params);
    if let (true, Err(refusal)) = (others, gate) {
        *refused = refused.take().or(Some(MatchError::Residuals {
            refusal: Box::new(refusal),
            vertex_matches: c.matches.len(),
            edge_matches: n_edges,
        }));
    }
    if !(others && gate.is_ok()) {
        if (c.matches.len(), n_edges) > (best_fail.0, best_fail.1) {
            if !cheap {
                measure(c);
            }
            *best_fail = (c.matches.len(), n_edges, c.shown(), c.rms);
        }
        return None;
    }
    Some((c.matches.len() + n_edges) as f64 + 4.0 * c.shown())
}

/// The best accepted hypothesis refined by `polish_fit` (the final fit) and passed by the residual gate; when
/// the gate refuses the refined camera, the next best. `not_verified` when none passes.
fn first_gated(
    model: &Polyhedron,
    mut accepted: Vec<(f64, f64, Candidate)>,
    polish_fit: impl Fn(&mut Candidate),
    mut not_verified: MatchError,
    params: &MatchParams,
) -> Result<Localization, MatchError> {
    while let Some(mut c) = take_best(&mut accepted) {
        polish_fit(&mut c);
        match c.gate(params) {
            Ok(()) => return finish(model, c).ok_or(not_verified),
            Err(refusal) => {
                let (vertex_matches, edge_matches) = (c.matches.len(), c.edges());
                not_verified =
                    MatchError::Residuals { refusal: Box::new(refusal), vertex_matches, edge_matches };
            }
        }
    }
    Err(not_verified)
}

/// Removes and returns the best of the accepted `(score, rotation from the guess, candidate)`: the highest
/// score, and among scores within 1 of the best so far the one closest to the guess (symmetric objects), in
/// the order they were verified.
fn take_best(accepted: &mut Vec<(f64, f64, Candidate)>) -> Option<Candidate> {
    let mut best: Option<usize> = None;
    for (k, (score, dist, _)) in accepted.iter().enumerate() {
        let better = match best.map(|b| &accepted[b]) {
            None => true,
            Some((s, d, _)) => *score > s + 1.0 || ((score - s).abs() <= 1.0 && dist < d),
        };
        if better {
            best = Some(k);
        }
    }
    best.map(|k| accepted.remove(k).2)
}

/// The accepted candidate as a [`Localization`]; None when no projective basis can be chosen.
pub(crate) fn finish(model: &Polyhedron, c: Candidate) -> Option<Localization> {
    let alignment = package(model, &c)?;
    Some(Localization {
        matches: c.matches,
        line_matches: c.lines,
        alignment,
        inlier_rms_px: c.rms,
        line_rms_px: c.line_rms,
        edge_support: c.support,
        gradient_support: c.gradient,
        edge_evidence: c.evidence,
        edge_lines: c.edge_lines,
        view: c.view,
        covariance: c.covariance,
        residual_test: c.residuals,
        vertex_risk: c.risk,
    })
}

impl Candidate {
    /// A candidate of `cam` with these correspondences: their RMS and the segment support of its `view`;
    /// the gradient, evidence and covariance still unmeasured. Each vertex match's spread is that of the
    /// junction of `junctions` at its position (0 when none is there).
    fn scored(
        model: &Polyhedron,
        cam: PinholeView,
        (segments, junctions): (&[Segment], &[ImagePoint]),
        (matches, lines): (Vec<(usize, Point2)>, Vec<LineMatch>),
        view: WireframeView,
        params: &MatchParams,
    ) -> Candidate {
        let (rms, line_rms) = residual_rms(model, &cam, segments, &matches, &lines);
        let support = edge_support(&view, segments, params.support_tol_px);
        let fixes_m = vertices_fix_m(model.vertices(), matches.iter().map(|m| m.0));
        let at = |p: &Point2| junctions.iter().find(|j| j.position == *p).copied();
        let junctions = matches.iter().map(|(_, p)| at(p)).collect();
        let mut c = Candidate {
            cam,
            matches,
            lines,
            rms,
            line_rms,
            support,
            gradient: None,
            evidence: None,
            edge_lines: Vec::new(),
            view,
            covariance: None,
            fixes_m,
            junctions,
            residuals: None,
            risk: None,
            ends: None,
        };
        c.residuals = c.residual_test(model, segments);
        c
    }
}

/// The candidate of a given camera: its view (clipped to the `image_size` image), the junctions and segments
/// within `match_tol_px` of it, their RMS and the segment support (no refit). None, before any scoring, for a
/// camera outside the gates' range ([`crate::gates::in_range`]).
pub(crate) fn candidate_at(
    model: &Polyhedron,
    cam: PinholeView,
    junctions: &[ImagePoint],
    segments: &[Segment],
    image_size: (u32, u32),
    params: &MatchParams,
) -> Option<Candidate> {
    crate::gates::in_range(&cam, model, image_size, &params.gates).ok()?;
    let tol = params.collinear_tol_deg;
    let view = project_wireframe_in(model, &cam.intrinsics, &cam.camera_T_object, tol, image_size).ok()?;
    let (matches, lines) = correspondences(&view, junctions, segments, params.match_tol_px, params);
    Some(Candidate::scored(model, cam, (segments, junctions), (matches, lines), view, params))
}

/// RMS of the vertex matches (infinite without any) and of the matched segments' ends, pixels.
fn residual_rms(
    model: &Polyhedron,
    cam: &PinholeView,
    segments: &[Segment],
    matches: &[(usize, Point2)],
    lines: &[LineMatch],
) -> (f64, f64) {
    let v = model.vertices();
    let res = |i: usize, p: &Point2| cam.project(&v[i]).map(|q| (q - p).norm()).unwrap_or(f64::INFINITY);
    let line_d = |l: &LineMatch| cam.line_distances(&l.obs(model, segments));
    let rms = if matches.is_empty() {
        f64::INFINITY
    } else {
        (matches.iter().map(|(i, p)| res(*i, p).powi(2)).sum::<f64>() / matches.len() as f64).sqrt()
    };
    let line_rms = if lines.is_empty() {
        0.0
    } else {
        let s: f64 = lines.iter().filter_map(line_d).map(|d| d[0] * d[0] + d[1] * d[1]).sum();
        (s / (2 * lines.len()) as f64).sqrt()
    };
    (rms, line_rms)
}

/// The final fit to every edge pixel ([`crate::edgefit`]) of the accepted hypothesis, with the guess's focal
/// length as a prior ([`MatchParams::focal_prior_sigma`]), the vertex matches and the matched segments: kept
/// when it passes the gates, moves no visible vertex by more than `verify_tol_px` and keeps every vertex match
/// within `match_tol_px`; the segments still within `match_tol_px` of their edges' images are kept (the rest
/// dropped), and it is kept only when the correspondences still number `min_matches` and the image evidence
/// of the refitted view still accepts it ([`Candidate::evidence_ok`]).
#[allow(clippy::too_many_arguments)]
pub(crate) fn polish(
    model: &Polyhedron,
    c: &mut Candidate,
    guess: &PinholeView,
    g: &GradientCheck<'_>,
    segments: &[Segment],
    image_size: (u32, u32),
    params: &MatchParams,
) {
    let step = (crate::wireframe::object_px(&c.view) / 150.0).max(1.0);
    let search = EdgeSearch {
        step_px: step,
        search_px: 2.0,
        end_px: 3.0,
        threshold: g.threshold,
        skip_ambiguous: true,
        estimator: params.final_fit_subpixel,
        min_edge_contrast: g.threshold * params.final_fit_contrast,
    };
    let prior = FocalPrior { focal: guess.intrinsics.fx, sigma_log: params.focal_prior_sigma };
    let prior = (params.focal_prior_sigma > 0.0).then_some(&prior);
    let v = model.vertices();
    let seg_obs: Vec<LineObs> = c.lines.iter().map(|l| l.obs(model, segments)).collect();
    let fit = FinalFit { search, huber_px: params.huber_px, passes: params.final_fit_passes, prior };
    let Some((cam, line_obs)) =
        refine(model, &c.cam, &c.view, &c.matches, &seg_obs, &g.image, &fit, params.collinear_tol_deg)
    else {
        return;
    };
    let tol = params.match_tol_px;
    let near = |a: Option<Point2>, b: &Point2, tol: f64| a.is_some_and(|q| (q - b).norm() <= tol);
    // The fit may move the view along the focal-depth valley (up to the verification's first radius), as long
    // as every vertex match stays within `match_tol_px` and the image evidence still accepts it (below).
    let moved_ok =
        c.view.vertices.iter().all(|x| near(cam.project(&v[x.index]), &x.position, params.verify_tol_px));
    let matches_ok = c.matches.iter().all(|(i, p)| near(cam.project(&v[*i]), p, tol));
    let sane = crate::gates::check(&cam, guess, model, image_size, &params.gates).is_ok();
    if !(moved_ok && matches_ok && sane) {
        return;
    }
    let tol_deg = params.collinear_tol_deg;
    let Ok(view) = project_wireframe_in(model, &cam.intrinsics, &cam.camera_T_object, tol_deg, image_size)
    else {
        return;
    };
    let lines: Vec<LineMatch> = c
        .lines
        .iter()
        .copied()
        .filter(|l| {
            let d = cam.line_distances(&l.obs(model, segments));
            d.is_some_and(|d| d[0].abs() <= tol && d[1].abs() <= tol)
        })
        .collect();
    let pts: Vec<PointObs> = c.matches.iter().map(|&(i, image)| PointObs { object: v[i], image }).collect();
    let covariance =
        crate::camfit::covariance(&pts, &line_obs, &cam, params.huber_px, prior).map(|(cov, _)| cov);
    let within = params.residual_gate.tolerance_px;
    let risk = covariance.and_then(|cov| crate::residual_gate::vertex_risk(model, &cam, &view, &cov, within));
    let mut polished = Candidate { cam, lines, view, covariance, risk, ..c.clone() };
    // `measure` finds the edge-point lines of the refitted view.
    polished.measure(model, segments, g, params);
    let verified = polished.evidence_ok(params) || polished.refit_holds(c, params);
    let counted = polished.matches.len() + polished.edges() >= params.min_matches.max(6);
    if !(counted && verified) {
        return;
    }
    let (rms, line_rms) = residual_rms(model, &cam, segments, &polished.matches, &polished.lines);
    *c = Candidate { rms: if polished.matches.is_empty() { c.rms } else { rms }, line_rms, ..polished };
}

/// The fitted pinhole as an [`Alignment`] (focal-only model, no gripper points).
fn package(model: &Polyhedron, c: &Candidate) -> Option<Alignment> {
    let camera_matrix = c.cam.camera_matrix();
    // The vertices of some models (a triangular prism) hold no five points without four coplanar: add the face
    // centroids and the centre of mass to choose from.
    let basis = ProjectiveBasis::choose(model.vertices()).ok().or_else(|| {
        let mut pts = model.vertices().to_vec();
        pts.extend((0..model.faces().len()).map(|f| model.face_centroid(f)));
        pts.push(model.centre_of_mass());
        ProjectiveBasis::choose(&pts).ok()
    })?;
    Some(Alignment {
        model: CameraModel::FocalOnly,
        projective_camera: camera_matrix * basis.inverse(),
        basis,
        camera_matrix,
        intrinsics: Some(c.cam.intrinsics),
        camera_T_object: Some(c.cam.camera_T_object),
        inliers: c.matches.iter().map(|m| m.0).collect(),
        reprojection_rms_px: c.rms,
        projective_gripper_points: Vec::new(),
        goal_image_points: Vec::new(),
        goal_covariances: Vec::new(),
        goal_sigma_px: Vec::new(),
        noise_gain: 0.0,
        warnings: Vec::new(),
    })
}

/// Seeds, best first: (score, (model vertex, junction index) pairs).
fn seeds(
    view: &WireframeView,
    junctions: &[ImagePoint],
    params: &MatchParams,
) -> Vec<(f64, Vec<(usize, usize)>)> {
    let pos = |i: usize| view.vertices.iter().find(|v| v.index == i).map(|v| v.position);
    let mut out: Vec<(f64, Vec<(usize, usize)>)> = Vec::new();
    let (smin, smax) = (1.0 / params.max_scale, params.max_scale);
    let max_rot = params.max_rotation_deg.to_radians();
    let tol2 = params.seed_tol_px * params.seed_tol_px;
    let min_pairs = params.min_seed_matches.max(params.min_vertex_matches).max(3);
    // The junctions nearest a moved vertex, found on a grid (the same as a scan of every junction).
    let positions: Vec<Point2> = junctions.iter().map(|j| j.position).collect();
    let grid = crate::junctions::Grid::of_points(&positions, 2.0 * params.seed_tol_px);
    for e in view.edges.iter().filter(|e| e.s0 == 0.0 && e.s1 == 1.0) {
        let (Some(pa), Some(pb)) = (pos(e.a), pos(e.b)) else { continue };
        let d = pb - pa;
        let len = d.norm();
        if len < 5.0 {
            continue;
        }
        for (ja, a) in junctions.iter().enumerate() {
            for (jb, b) in junctions.iter().enumerate() {
                if ja == jb {
                    continue;
                }
                let q = b.position - a.position;
                let s = q.norm() / len;
                if !(smin..=smax).contains(&s) {
                    continue;
                }
                let rot = (d.x * q.y - d.y * q.x).atan2(d.x * q.x + d.y * q.y);
                if rot.abs() > max_rot {
                    continue;
                }
                let (c, sn) = (s * rot.cos(), s * rot.sin());
                let map = |p: Point2| {
                    let r = p - pa;
                    Point2::new(a.position.x + c * r.x - sn * r.y, a.position.y + sn * r.x + c * r.y)
                };
                let mut score = 0.0;
                let mut pairs = Vec::with_capacity(view.vertices.len());
                for v in &view.vertices {
                    if let Some(k) = grid.nearest_within(&positions, map(v.position), tol2) {
                        score += 1.0;
                        if v.kind == Some(junctions[k].kind) {
                            score += 0.5;
                        }
                        pairs.push((v.index, k));
                    }
                }
                if pairs.len() >= min_pairs {
                    out.push((score, pairs));
                }
            }
        }
    }
    out.sort_by(|x, y| y.0.total_cmp(&x.0));
    // Drop seeds with the same association as a better one.
    let mut unique: Vec<(f64, Vec<(usize, usize)>)> = Vec::new();
    for s in out {
        if !unique.iter().any(|u| u.1 == s.1) {
            unique.push(s);
        }
        if unique.len() >= params.max_hypotheses {
            break;
        }
    }
    unique
}

/// A first camera from the seed pairs: `align` (robust, focal-only) with 6 or more, else the pinhole fitted
/// from the guess.
fn first_camera(
    model: &Polyhedron,
    guess: &PinholeView,
    pairs: &[(usize, Point2)],
    image_size: (u32, u32),
) -> Option<PinholeView> {
    if pairs.len() >= 6 {
        let n = model.vertices().len();
        let mut image_points = vec![None; n];
        for &(i, p) in pairs {
            image_points[i] = Some(p);
        }
        let input = AlignInput {
            object_points: model.vertices().to_vec(),
            image_points,
            gripper_points: Vec::new(),
            object_T_gripper: Pose::identity(),
            image_size,
        };
        let options = AlignOptions { model: CameraModel::FocalOnly, robust: true, ..AlignOptions::default() };
        if let Ok(a) = align(&input, &options)
            && let (Some(k), Some(pose)) = (a.intrinsics, a.camera_T_object)
        {
            // Keep the guess's principal point and aspect ratio (the fit below moves the pose to match).
            let g = guess.intrinsics;
            let intrinsics = Intrinsics { fx: k.fx, fy: k.fx * g.fy / g.fx, ..g };
            return Some(PinholeView { intrinsics, camera_T_object: pose });
        }
    }
    let pts: Vec<PointObs> =
        pairs.iter().map(|&(i, p)| PointObs { object: model.vertices()[i], image: p }).collect();
    fit_view(&pts, &[], guess, 3.0, 50)
}

/// Point and line correspondences of `view` (seen through `cam`) within `tol`.
fn correspondences(
    view: &WireframeView,
    junctions: &[ImagePoint],
    segments: &[Segment],
    tol: f64,
    params: &MatchParams,
) -> (Vec<(usize, Point2)>, Vec<LineMatch>) {
    (associate(view, junctions, tol), associate_lines(view, segments, tol, params))
}

fn observations(
    model: &Polyhedron,
    segments: &[Segment],
    pm: &[(usize, Point2)],
    lm: &[LineMatch],
) -> (Vec<PointObs>, Vec<LineObs>) {
    let v = model.vertices();
    let pts = pm.iter().map(|&(i, p)| PointObs { object: v[i], image: p }).collect();
    let lines = lm.iter().map(|l| l.obs(model, segments)).collect();
    (pts, lines)
}

fn verify(
    model: &Polyhedron,
    guess: &PinholeView,
    pairs: &[(usize, Point2)],
    junctions: &[ImagePoint],
    segments: &[Segment],
    image_size: (u32, u32),
    params: &MatchParams,
) -> Option<Candidate> {
    let mut cam = first_camera(model, guess, pairs, image_size)?;
    let prior = FocalPrior { focal: guess.intrinsics.fx, sigma_log: params.verify_focal_prior_sigma };
    let prior = (params.verify_focal_prior_sigma > 0.0).then_some(&prior);
    let fit_view = |p: &[PointObs], l: &[LineObs], c: &PinholeView, huber: f64, it: usize| {
        crate::camfit::fit_view_prior(p, l, c, huber, it, prior)
    };
    let t = params.verify_tol_px;
    let project = |cam: &PinholeView| {
        let tol = params.collinear_tol_deg;
        project_wireframe_in(model, &cam.intrinsics, &cam.camera_T_object, tol, image_size).ok()
    };
    for tol in [t, t * 2.0 / 3.0, t * 0.5, params.match_tol_px] {
        let view = project(&cam)?;
        let (pm, lm) = correspondences(&view, junctions, segments, tol, params);
        let (pts, lines) = observations(model, segments, &pm, &lm);
        // A round with too few correspondences keeps the camera (the final tests decide).
        if let Some(c) = fit_view(&pts, &lines, &cam, params.huber_px, 30) {
            cam = c;
        }
    }
    let view = project(&cam)?;
    let tol = params.match_tol_px;
    let (mut matches, mut lines) = correspondences(&view, junctions, segments, tol, params);
    let v = model.vertices();
    // Leave-one-out: each vertex match must lie within the final radius of its image through the camera
    // fitted to all the other matches (a junction displaced by clutter or an occlusion pulls the camera
    // towards itself when it is in the fit). A match that cannot be checked so is dropped.
    let (pts, lobs) = observations(model, segments, &matches, &lines);
    let keep: Vec<bool> = (0..pts.len())
        .map(|k| {
            let others: Vec<PointObs> =
                pts.iter().enumerate().filter(|&(j, _)| j != k).map(|(_, p)| *p).collect();
            fit_view(&others, &lobs, &cam, params.huber_px, 30)
                .and_then(|c| c.project(&pts[k].object))
                .is_some_and(|q| (q - pts[k].image).norm() <= tol)
        })
        .collect();
    let mut it = keep.iter();
    matches.retain(|_| *it.next().unwrap_or(&false));
    let (pts, lobs) = observations(model, segments, &matches, &lines);
    let cam = fit_view(&pts, &lobs, &cam, params.huber_px, 30)?;
    // An absurd camera (behind, too near, focal length or depth out of the guess's range, an image far larger
    // than the image) is refused before its view is scored: no sample of it is ever taken.
    if let Err(e) = crate::gates::check(&cam, guess, model, image_size, &params.gates)
        && e.absurd()
    {
        return None;
    }
    let view = project(&cam)?;
    let res = |i: usize, p: &Point2| cam.project(&v[i]).map(|q| (q - p).norm()).unwrap_or(f64::INFINITY);
    matches.retain(|(i, p)| res(*i, p) <= tol);
    let line_d = |l: &LineMatch| cam.line_distances(&l.obs(model, segments));
    lines.retain(|l| line_d(l).is_some_and(|d| d[0].abs() <= tol && d[1].abs() <= tol));
    Some(Candidate::scored(model, cam, (segments, junctions), (matches, lines), view, params))
}

/// Each visible predicted vertex with its nearest junction within `tol` (mutually nearest).
fn associate(view: &WireframeView, junctions: &[ImagePoint], tol: f64) -> Vec<(usize, Point2)> {
    let mut out = Vec::new();
    for v in &view.vertices {
        let near = junctions
            .iter()
            .enumerate()
            .map(|(k, j)| (k, (j.position - v.position).norm()))
            .min_by(|x, y| x.1.total_cmp(&y.1));
        let Some((k, d)) = near else { continue };
        if d > tol {
            continue;
        }
        // Mutual: no other predicted vertex closer to this junction.
        let jp = junctions[k].position;
        let mutual = view.vertices.iter().all(|w| w.index == v.index || (w.position - jp).norm() > d);
        if mutual {
            out.push((v.index, jp));
        }
    }
    out.sort_by_key(|m| m.0);
    out
}

/// Each segment (at least `min_line_length_px` long) with the visible predicted edge part it lies on: direction
/// within `line_angle_deg`, both ends within `tol` of the edge's line and within its extent (`tol` beyond its
/// ends); the closest such edge.
fn associate_lines(
    view: &WireframeView,
    segments: &[Segment],
    tol: f64,
    params: &MatchParams,
) -> Vec<LineMatch> {
    let cos_tol = params.line_angle_deg.to_radians().cos();
    // The edge parts long enough, with their direction, once (not once per segment), and the box a matched
    // segment's ends lie in: within `tol` of an edge's line and extent is within `2 tol + 1` px of its box.
    let edges: Vec<(&crate::wireframe::ProjectedEdge, f64, nalgebra::Vector2<f64>)> = view
        .edges
        .iter()
        .map(|e| (e, (e.p1 - e.p0).norm()))
        .filter(|&(_, len)| len >= params.min_line_length_px)
        .map(|(e, len)| (e, len, (e.p1 - e.p0) / len))
        .collect();
    let margin = 2.0 * tol + 1.0;
    let (lo, hi) = edges.iter().fold(
        (Point2::new(f64::INFINITY, f64::INFINITY), Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY)),
        |(lo, hi), (e, _, _)| (lo.inf(&e.p0).inf(&e.p1), hi.sup(&e.p0).sup(&e.p1)),
    );
    let near = |p: Point2| {
        p.x >= lo.x - margin && p.x <= hi.x + margin && p.y >= lo.y - margin && p.y <= hi.y + margin
    };
    let mut out = Vec::new();
    for (si, s) in segments.iter().enumerate() {
        if s.length() < params.min_line_length_px || !near(s.p0) {
            continue;
        }
        let sd = s.direction();
        let mut best: Option<(f64, [usize; 2])> = None;
        for &(e, len, dir) in &edges {
            if (sd[0] * dir.x + sd[1] * dir.y).abs() < cos_tol {
                continue;
            }
            let n = [-dir.y, dir.x];
            let mut worst = 0.0f64;
            let mut inside = true;
            for p in [s.p0, s.p1] {
                let r = p - e.p0;
                let along = r.x * dir.x + r.y * dir.y;
                worst = worst.max((r.x * n[0] + r.y * n[1]).abs());
                inside &= along >= -tol && along <= len + tol;
            }
            if inside && worst <= tol && best.is_none_or(|b| worst < b.0) {
                best = Some((worst, [e.a, e.b]));
            }
        }
        if let Some((_, edge)) = best {
            out.push(LineMatch { edge, segment: si });
        }
    }
    out
}

/// Fraction of the visible predicted edge length within `tol` of a detected segment of similar direction
/// (within 5 degrees). Only edge parts long enough for the segment detector to find them count (at least
/// [`SUPPORT_MIN_LENGTH_PX`]), each without [`SUPPORT_END_MARGIN_PX`] at both ends (where segments stop short of a
/// corner); 0 when no edge part is that long.
pub fn edge_support(view: &WireframeView, segments: &[Segment], tol: f64) -> f64 {
    let (on, total, _) = edge_samples(view, segments, tol);
    if total > 0.0 { on / total } else { 0.0 }
}

/// [`edge_support`]'s sums: (length on a segment, length of the whole wire frame, samples taken). Only the
/// samples within `tol` of the segments' box are taken (no other can lie on a segment; the rest count as
/// unsupported), so the samples taken number at most one per 2 px along that box's diagonal for each part,
/// whatever the view.
pub(crate) fn edge_samples(view: &WireframeView, segments: &[Segment], tol: f64) -> (f64, f64, usize) {
    let cos_tol = 5f64.to_radians().cos();
    let (lo, hi) = segments.iter().fold(
        (Point2::new(f64::INFINITY, f64::INFINITY), Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY)),
        |(lo, hi), s| (lo.inf(&s.p0).inf(&s.p1), hi.sup(&s.p0).sup(&s.p1)),
    );
    let pad = nalgebra::Vector2::repeat(tol.max(0.0) + 1.0);
    let within = Some((lo - pad, hi + pad));
    let (mut total, mut on, mut taken) = (0.0, 0.0, 0usize);
    for e in view.edges.iter().chain(&view.outside) {
        let l = e.lattice();
        let full = l.length_px;
        if full < SUPPORT_MIN_LENGTH_PX {
            continue;
        }
        let dir = l.dir;
        let p0 = l.at(SUPPORT_END_MARGIN_PX);
        let len = full - 2.0 * SUPPORT_END_MARGIN_PX;
        let cands: Vec<&Segment> = segments
            .iter()
            .filter(|s| {
                let sd = s.direction();
                (sd[0] * dir.x + sd[1] * dir.y).abs() >= cos_tol
            })
            .collect();
        let n = (len / 2.0).ceil() as usize;
        let range = l.indices(n, |i| SUPPORT_END_MARGIN_PX + len * (i as f64 + 0.5) / n as f64, within);
        total += (n - range.len()) as f64 * (len / n as f64);
        for i in range {
            let p = p0 + dir * (len * (i as f64 + 0.5) / n as f64);
            total += len / n as f64;
            taken += 1;
            let hit = cands.iter().any(|s| {
                let sd = s.direction();
                let t = (p.x - s.p0.x) * sd[0] + (p.y - s.p0.y) * sd[1];
                t >= -tol && t <= s.length() + tol && s.signed_distance(&p).abs() <= tol
            });
            if hit {
                on += len / n as f64;
            }
        }
    }
    (on, total, taken)
}

/// Distinct model edges with a matched segment or an edge-point line.
fn matched_edges(lines: &[LineMatch], edge_lines: &[crate::edge_lines::EdgeLine]) -> usize {
    let mut e: Vec<[usize; 2]> =
        lines.iter().map(|l| l.edge).chain(edge_lines.iter().map(|l| l.edge)).collect();
    e.sort_unstable();
    e.dedup();
    e.len()
}

/// Shortest visible edge part counted by [`edge_support`], pixels.
pub const SUPPORT_MIN_LENGTH_PX: f64 = 24.0;
/// Length left out at each end of an edge part by [`edge_support`], pixels.
pub const SUPPORT_END_MARGIN_PX: f64 = 4.0;

/// The image evidence for [`gradient_support`]: the gray image and the gradient magnitude an edge must reach
/// (gray levels per pixel, Sobel / 8; for example [`crate::segments::SegmentDetector::last_threshold`]).
#[derive(Clone, Copy, Debug)]
pub struct GradientCheck<'a> {
    /// The image the segments were detected in.
    pub image: GrayView<'a>,
    /// Smallest gradient component across an edge, gray levels per pixel.
    pub threshold: f64,
}

/// Fraction of the sample points along the whole visible predicted wire frame (one per pixel of every edge
/// part, 1.5 px at each end left out) where the image has an edge of the predicted direction: the 3x3 Sobel
/// gradient (divided by 8) at the nearest pixel, or at the pixel one step either side across the edge, has
/// a component across the edge of at least `threshold` and is within 22.5 degrees of the edge normal. Unlike
/// [`edge_support`] it also checks edges too short to give a segment. 0 when nothing shows.
pub fn gradient_support(view: &WireframeView, check: &GradientCheck<'_>) -> f64 {
    let (on, total, _) = gradient_samples(view, check);
    if total > 0 { on as f64 / total as f64 } else { 0.0 }
}

/// [`gradient_support`]'s counts: (samples on an edge, samples of the whole wire frame, samples read). Only
/// the samples whose 3x3 gradients can be read are (those within 2 px of the image; the rest count as off
/// an edge), so the samples read number at most one per pixel along the image's diagonal for each part,
/// whatever the view.
pub(crate) fn gradient_samples(view: &WireframeView, check: &GradientCheck<'_>) -> (usize, usize, usize) {
    let img = &check.image;
    let (w, h) = (img.width() as isize, img.height() as isize);
    let px = |u: isize, v: isize| img.row(v as usize)[u as usize] as f64;
    let sobel = |u: isize, v: isize| -> Option<(f64, f64)> {
        if u < 1 || v < 1 || u >= w - 1 || v >= h - 1 {
            return None;
        }
        let gu = (px(u + 1, v - 1) + 2.0 * px(u + 1, v) + px(u + 1, v + 1))
            - (px(u - 1, v - 1) + 2.0 * px(u - 1, v) + px(u - 1, v + 1));
        let gv = (px(u - 1, v + 1) + 2.0 * px(u, v + 1) + px(u + 1, v + 1))
            - (px(u - 1, v - 1) + 2.0 * px(u, v - 1) + px(u + 1, v - 1));
        Some((gu / 8.0, gv / 8.0))
    };
    let within = Some(crate::wireframe::image_box((w as u32, h as u32), 2.0));
    let cos_tol = 22.5f64.to_radians().cos();
    let margin = 1.5;
    let (mut total, mut on, mut read) = (0usize, 0usize, 0usize);
    for e in view.edges.iter().chain(&view.outside) {
        let l = e.lattice();
        let len = l.length_px;
        if len <= 2.0 * margin + 1.0 {
            continue;
        }
        let dir = l.dir;
        let n = [-dir.y, dir.x];
        let samples = (len - 2.0 * margin).floor() as usize;
        // The pixel step across the edge: along the dominant axis of its normal.
        let step =
            if n[0].abs() >= n[1].abs() { (n[0].signum() as isize, 0) } else { (0, n[1].signum() as isize) };
        total = total.saturating_add(samples);
        for i in l.indices(samples, |i| margin + 0.5 + i as f64, within) {
            let p = l.at(margin + 0.5 + i as f64);
            let (u, v) = (p.x.round() as isize, p.y.round() as isize);
            read += 1;
            let hit = (-1..=1).any(|k| {
                sobel(u + k * step.0, v + k * step.1).is_some_and(|(gu, gv)| {
                    let across = (gu * n[0] + gv * n[1]).abs();
                    across >= check.threshold && across >= cos_tol * gu.hypot(gv)
                })
            });
            if hit {
                on += 1;
            }
        }
    }
    (on, total, read)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn six_vertices_of_one_face_do_not_fix_m() {
        // The L block's profile face has 6 vertices in one plane: a homography, not `M`.
        let model = Polyhedron::builtin("l-block").unwrap();
        let v = model.vertices();
        let face = model.faces().iter().find(|f| f.len() >= 6).unwrap().clone();
        assert!(!vertices_fix_m(v, face.iter().copied()));
        // One more vertex off that plane: `M` is fixed.
        let off = (0..v.len()).find(|i| !face.contains(i)).unwrap();
        assert!(vertices_fix_m(v, face.iter().copied().chain([off])));
        // Fewer than 6, or indices the model does not have, never.
        let all: Vec<usize> = (0..v.len()).collect();
        assert!(vertices_fix_m(v, all.iter().copied()));
        assert!(!vertices_fix_m(v, all[..5].iter().copied()));
        assert!(!vertices_fix_m(v, all[..5].iter().copied().chain([v.len() + 3])));
    }

    proptest! {
        #[test]
        fn points_in_general_position_fix_m_and_a_plane_of_them_does_not(
            pts in proptest::collection::vec(
                (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0), VERTICES_FIXING_M..12),
            normal in (-1.0f64..1.0, -1.0f64..1.0, 0.2f64..1.0),
            offset in -0.5f64..0.5,
        ) {
            let p: Vec<Point3> = pts.iter().map(|&(x, y, z)| Point3::new(x, y, z)).collect();
            // Flattened onto the plane `n . x = offset`: coplanar whatever the points.
            let n = nalgebra::Vector3::new(normal.0, normal.1, normal.2).normalize();
            let flat: Vec<Point3> = p.iter().map(|q| q - n * (n.dot(&q.coords) - offset)).collect();
            prop_assert!(!vertices_fix_m(&flat, 0..flat.len()));
            // The original points, when their spread out of every plane is clear (checked independently
            // through the smallest distance to the least-squares plane).
            let c = p.iter().fold(nalgebra::Vector3::zeros(), |a, q| a + q.coords) / p.len() as f64;
            let m = nalgebra::DMatrix::from_fn(p.len(), 3, |i, j| p[i].coords[j] - c[j]);
            let sv = m.svd(false, false).singular_values;
            prop_assume!(sv[2] > 0.05 * sv[0]);
            prop_assert!(vertices_fix_m(&p, 0..p.len()));
        }
    }

    /// The line associations are those of the former loop (every segment against every edge part, the
    /// direction computed for each pair): segments near the box's edges (moved, turned, shortened) and far
    /// from it, at three tolerances.
    #[test]
    fn line_associations_equal_every_segment_against_every_edge() {
        use rand::{RngExt, SeedableRng};
        let (model, cam, _, _, _) = crate::edgefit::tests::drawn_box();
        let view = project_wireframe(&model, &cam.intrinsics, &cam.camera_T_object, 8.0).unwrap();
        let params = MatchParams::default();
        let former = |segments: &[Segment], tol: f64| {
            let cos_tol = params.line_angle_deg.to_radians().cos();
            let mut out = Vec::new();
            for (si, s) in segments.iter().enumerate() {
                if s.length() < params.min_line_length_px {
                    continue;
                }
                let sd = s.direction();
                let mut best: Option<(f64, [usize; 2])> = None;
                for e in &view.edges {
                    let d = e.p1 - e.p0;
                    let len = d.norm();
                    if len < params.min_line_length_px {
                        continue;
                    }
                    let dir = d / len;
                    if (sd[0] * dir.x + sd[1] * dir.y).abs() < cos_tol {
                        continue;
                    }
                    let n = [-dir.y, dir.x];
                    let (mut worst, mut inside) = (0.0f64, true);
                    for p in [s.p0, s.p1] {
                        let r = p - e.p0;
                        let along = r.x * dir.x + r.y * dir.y;
                        worst = worst.max((r.x * n[0] + r.y * n[1]).abs());
                        inside &= along >= -tol && along <= len + tol;
                    }
                    if inside && worst <= tol && best.is_none_or(|b| worst < b.0) {
                        best = Some((worst, [e.a, e.b]));
                    }
                }
                if let Some((_, edge)) = best {
                    out.push(LineMatch { edge, segment: si });
                }
            }
            out
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut segments = Vec::new();
        for _ in 0..3000 {
            let e = &view.edges[rng.random_range(0..view.edges.len())];
            let (t0, t1) = (rng.random_range(-0.3..0.6), rng.random_range(0.4..1.3));
            let off = nalgebra::Vector2::new(rng.random_range(-6.0..6.0), rng.random_range(-6.0..6.0));
            let (a, b) = (e.p0 + (e.p1 - e.p0) * t0 + off, e.p0 + (e.p1 - e.p0) * t1 + off * 0.7);
            let far = if rng.random_range(0..4) == 0 { rng.random_range(-200.0..200.0) } else { 0.0 };
            segments.push(crate::segments::test_segment([a.x + far, a.y], [b.x + far, b.y - far]));
        }
        for tol in [1.0, 3.0, 8.0] {
            let new = associate_lines(&view, &segments, tol, &params);
            let old = former(&segments, tol);
            assert!(old.len() > 100, "{} associations at {tol} px", old.len());
            assert_eq!(
                new.iter().map(|l| (l.edge, l.segment)).collect::<Vec<_>>(),
                old.iter().map(|l| (l.edge, l.segment)).collect::<Vec<_>>(),
                "tolerance {tol}"
            );
        }
    }

    #[test]
    fn the_segment_path_needs_the_completeness_terms_when_the_edge_evidence_refuses() {
        let (model, cam, img, w, h) = crate::edgefit::tests::drawn_box();
        let g = GradientCheck { image: GrayView::new(w, h, &img).unwrap(), threshold: 10.0 };
        // An edge evidence no wire frame passes (its log-likelihood ratio floor out of reach): only the segment
        // path can accept.
        let mut params = MatchParams::default();
        params.evidence.min_llr = 1e9;
        let view = project_wireframe(&model, &cam.intrinsics, &cam.camera_T_object, 8.0).unwrap();
        let mut segments: Vec<Segment> =
            view.edges.iter().map(|e| crate::evidence::tests::stroke(e.p0, e.p1)).collect();
        let judged = |segments: &[Segment]| {
            let mut c = Candidate::scored(
                &model,
                cam,
                (segments, &[]),
                (Vec::new(), Vec::new()),
                view.clone(),
                &params,
            );
            c.measure(&model, segments, &g, &params);
            assert!(c.support > 0.95 && c.gradient.unwrap() > 0.97, "{:?} {:?}", c.support, c.gradient);
            assert!(!c.evidence.unwrap().edges_accepted(&params.evidence));
            c.evidence_ok(&params)
        };
        assert!(judged(&segments));
        // A long straight edge across the top face that no model edge explains: the image shows more than
        // the hypothesis, the segment path refuses it too.
        let c = view.vertices.iter().fold(Point2::origin(), |a, v| a + v.position.coords / 4.0);
        let size = crate::wireframe::object_px(&view);
        let d = ((view.edges[0].p1 - view.edges[0].p0).normalize()
            + (view.edges[1].p1 - view.edges[1].p0).normalize())
        .normalize();
        segments.push(crate::evidence::tests::stroke(c - d * 0.15 * size, c + d * 0.15 * size));
        assert!(!judged(&segments));
    }

    /// The drawn box's view with `extra` parts added: each one of the box's edge parts (cycled) carried far
    /// along its line, 10^back and 10^on times its length beyond its two ends, and turned about its middle
    /// by `turn` radians, so that parts run through the image, along its edges and wholly outside it.
    fn far_parts(view: &WireframeView, extra: &[(f64, f64, f64)]) -> WireframeView {
        let mut whole = view.clone();
        for (k, &(back, on, turn)) in extra.iter().enumerate() {
            let e = view.edges[k % view.edges.len()];
            let mid = e.p0 + (e.p1 - e.p0) * 0.5;
            let d = nalgebra::Rotation2::new(turn) * (e.p1 - e.p0);
            let (p0, p1) = (mid - d * (0.5 + 10f64.powf(back)), mid + d * (0.5 + 10f64.powf(on)));
            whole.edges.push(crate::wireframe::ProjectedEdge { p0, p1, whole: [p0, p1], ..e });
        }
        whole
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]
        /// Clipping is exact: the samplers over a view clipped to the image (plus its margin) read the same
        /// samples in the image as over the whole view, with the same totals, and every clipped part lies in
        /// the box.
        #[test]
        fn the_samplers_read_the_same_samples_from_a_clipped_view_as_from_the_whole_one(
            extra in proptest::collection::vec((-1.0f64..9.0, -1.0f64..9.0, -0.6f64..0.6), 1..6),
        ) {
            let (model, cam, img, w, h) = crate::edgefit::tests::drawn_box();
            let g = GradientCheck { image: GrayView::new(w, h, &img).unwrap(), threshold: 10.0 };
            let view = project_wireframe(&model, &cam.intrinsics, &cam.camera_T_object, 8.0).unwrap();
            let whole = far_parts(&view, &extra);
            let clipped = whole.clipped((w as u32, h as u32));
            prop_assert_eq!(clipped.edges.len() + clipped.outside.len(), whole.edges.len());
            let margin = crate::wireframe::CLIP_MARGIN_PX;
            let (lo, hi) = crate::wireframe::image_box((w as u32, h as u32), margin);
            // Within 1e-3 px (a clipped end is found from the whole part's start, up to 10^9 lengths away).
            let inside = |p: Point2| {
                p.x >= lo.x - 1e-3 && p.y >= lo.y - 1e-3 && p.x <= hi.x + 1e-3 && p.y <= hi.y + 1e-3
            };
            prop_assert!(clipped.edges.iter().all(|e| inside(e.p0) && inside(e.p1)));
            prop_assert_eq!(gradient_samples(&whole, &g), gradient_samples(&clipped, &g));
            let segments: Vec<Segment> =
                view.edges.iter().map(|e| crate::evidence::tests::stroke(e.p0, e.p1)).collect();
            prop_assert_eq!(edge_samples(&whole, &segments, 2.0), edge_samples(&clipped, &segments, 2.0));
            let search = EdgeSearch {
                step_px: 1.0,
                search_px: 2.0,
                end_px: 3.0,
                threshold: 10.0,
                skip_ambiguous: false,
                estimator: SubPixel::Parabola,
                min_edge_contrast: 0.0,
            };
            let points = |v: &WireframeView| crate::edgefit::edge_points(&model, v, &g.image, &search);
            prop_assert_eq!(points(&whole), points(&clipped));
            // The edge evidence of each part alone (its samples; the parallel parts' ranges aside).
            let p = crate::evidence::EvidenceParams::default();
            for (a, b) in whole.edges.iter().zip(clipped.edges.iter().chain(&clipped.outside)) {
                let one = |e: &crate::wireframe::ProjectedEdge| {
                    let alone = WireframeView { edges: vec![*e], ..WireframeView::default() };
                    crate::evidence::measure(&alone, &g.image, 10.0, &p)
                };
                prop_assert_eq!(one(a), one(b));
            }
        }
    }

    /// The diagnosed runaway, in small: a camera with the house's nearest face 1 nm in front of its centre
    /// projects edge parts about 10^8 px long. It is refused before its view is scored (`candidate_at`, the
    /// gates), and the samplers over its view, clipped or not, read at most one sample per pixel (per 2 px)
    /// along the image's diagonal for each part while their totals still count the whole parts.
    #[test]
    fn an_absurd_camera_is_refused_before_scoring_and_its_samples_are_bounded_by_the_image() {
        let model = Polyhedron::builtin("house").unwrap();
        let (w, h) = (640u32, 480u32);
        let zmin = model.vertices().iter().map(|v| v.z).fold(f64::INFINITY, f64::min);
        let cam = PinholeView {
            intrinsics: Intrinsics::centred(627.6, w, h),
            camera_T_object: Pose::translation(0.01, 0.005, 1e-9 - zmin),
        };
        let view = project_wireframe(&model, &cam.intrinsics, &cam.camera_T_object, 8.0).unwrap();
        let longest = view.edges.iter().map(|e| (e.p1 - e.p0).norm()).fold(0.0, f64::max);
        assert!(longest > 1e8 && longest.is_finite(), "{longest}");
        assert!(matches!(
            crate::gates::in_range(&cam, &model, (w, h), &crate::gates::GateParams::default()),
            Err(crate::gates::GateError::Behind(_))
        ));
        assert!(candidate_at(&model, cam, &[], &[], (w, h), &MatchParams::default()).is_none());
        let img = vec![0u8; (w * h) as usize];
        let g =
            GradientCheck { image: GrayView::new(w as usize, h as usize, &img).unwrap(), threshold: 10.0 };
        let parts = view.edges.len();
        let diagonal = (w as f64 + 4.0).hypot(h as f64 + 4.0);
        let clipped = view.clipped((w, h));
        let (cw, ch) = (
            w as f64 + 2.0 * crate::wireframe::CLIP_MARGIN_PX,
            h as f64 + 2.0 * crate::wireframe::CLIP_MARGIN_PX,
        );
        assert!(clipped.edges.iter().all(|e| (e.p1 - e.p0).norm() <= cw.hypot(ch) + 1e-6));
        for v in [&view, &clipped] {
            let (on, total, read) = gradient_samples(v, &g);
            assert_eq!(on, 0);
            assert!(total as f64 > 1e8, "{total}");
            assert!(read as f64 <= parts as f64 * (diagonal + 1.0), "{read} samples read");
            let strokes =
                [crate::evidence::tests::stroke(Point2::new(10.0, 10.0), Point2::new(600.0, 400.0))];
            let (_, total, taken) = edge_samples(v, &strokes, 2.0);
            assert!(total > 1e8, "{total}");
            assert!(taken as f64 <= parts as f64 * (diagonal / 2.0 + 1.0), "{taken} samples taken");
        }
    }
}
