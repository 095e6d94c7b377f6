//! Verification by edge evidence measured along the projected model (moving edges, as RAPiD and later
//! model-based edge trackers), scored against the local image statistics rather than fixed fractions.
//!
//! Along each visible predicted edge part, one sample every `step_px` (at least one pixel, and at most
//! [`MAX_SAMPLES_PER_EDGE`] per edge so the cost does not grow with the resolution), `end_px` left out at
//! both ends. At each sample the derivative across the edge is read along the edge's normal over
//! `[-search_px, search_px]` (one value per pixel, from bilinear samples averaged over three positions along
//! the edge: [`crate::edgefit`]). The sample's **peaks** are the profile's local maxima that reach
//! `threshold` (the segment detector's noise-adapted gradient threshold) and `peak_fraction` of the profile's
//! strongest value, oriented as the edge (the gradient within 30 degrees of the normal): where this sample's
//! local edges are. (The strongest value alone would let a texture edge beside the object's edge hide it.)
//! A peak nearer to its own edge than to any other predicted edge of its direction is judged against the
//! strongest value of that part of the profile only: the far side of a thin face does not hide this one.
//!
//! - **Support at offset `o`**: the weighted fraction of samples with a peak within `window_px` of `o`.
//!   A correct hypothesis has its support at offset 0. The same wire frame with every edge moved by
//!   `shift_px` along its normal (either way) is a wrong hypothesis whose evidence comes from the same
//!   local image: texture, clutter and parallel edges put peaks there as often as at 0, the object's own
//!   edges do not. The **contrast ratio** is the support at 0 over the larger support at `+-shift_px`.
//! - **Weights**: each edge part weighs its sampled length times its face contrast, the gray difference
//!   `2 * contrast_px` either side of it over four times the threshold, clamped to `[min_weight, 1]`: an edge
//!   between two faces of similar gray counts less, it does not veto.
//!
//! - **Completeness**: image edges the hypothesis does not explain. Each predicted edge part of at least
//!   `contradiction_px` that ends at a visible vertex is extended beyond it by `extension` of its length; the
//!   extension is sampled as the edge itself (the same peaks, `end_px` left out at the vertex), samples
//!   within `explained_px` of another predicted edge part of the same direction (within 20 degrees) left
//!   out. The extension is **continued** when at least two thirds of at least 5 samples have their strongest
//!   peak at 0 and
//!   at least twice as many as at `+-shift_px`: the image's edge goes on where the model's stops (the model
//!   is smaller than the object seen, or another object shares its edges).
//!
//! - **Completeness inside the object**: a detected segment at least `interior_length` of the object's image
//!   size long, lying inside the predicted object image (4 of its 5 sample points inside a front face's
//!   polygon) and not along any predicted edge part (no sample point within `explained_px` of a visible edge
//!   part of its direction) is **unexplained**: the image shows a straight edge across what the hypothesis
//!   says is the inside of one face (a model that shares the object's outline but not its shape); not counted
//!   when the faces are **textured**, at least `textured_segments` shorter unexplained segments lying inside
//!   too (a printed texture draws strokes of every length inside the faces; on textured faces the peaks are
//!   also read with `textured_peak_fraction`, so that a texture stroke beside an edge does not hide it). So is
//!   such a
//!   segment that starts within `vertex_px` of the object's size of a predicted vertex and runs outside the
//!   predicted object image (3 of its 5 sample points outside): an edge leaving the object where the model
//!   has none (the object seen is larger than the model).
//!
//! - **Each edge against its own null** (`null_test`, the default): along an edge part, `hits` of its `n`
//!   samples have an oriented peak (any local maximum above `threshold`) within `llr_window_px` of the edge;
//!   the null, clutter and texture alone, puts one there with the probability `p0` measured around the edge
//!   (the fraction of windows at offsets 3 px and more either side, up to the profile's end and short of the
//!   next predicted edge of the direction, that hold a peak; a Beta(1, 9) prior); a real edge adds one with
//!   the probability `q`, from `detection_floor` for faces of one gray to `detection` at `full_contrast`
//!   thresholds of face contrast. The edge's log-likelihood ratio [`edge_llr`] counts its samples as at most
//!   `effective_samples` independent ones, so the evidence does not grow with the resolution; the same hits
//!   count less in texture than beside calm surfaces, a missing edge between like faces less than a missing
//!   edge the face contrast predicts.
//!
//! - **Missing or weak**: an edge part whose log-likelihood ratio is below `-max_edge_against` shows no peak
//!   where the model puts one. When the gray does not step across it either where the model puts it (the
//!   gray difference `llr_window_px` either side under `veto_contrast` thresholds: a step a pixel or two
//!   beside the edge is a displaced edge, not a weak one) the image shows one surface where the model puts two faces, or a face and
//!   the background: the edge is **missing**, and that contradicts the hypothesis. When the gray does step
//!   across it (over at least [`MIN_WEAK_SAMPLES`] samples) the edge is there but **weak**: a step of a
//!   threshold or two, spread by blur over a few pixels, has no derivative that reaches the threshold. A weak
//!   edge counts against the hypothesis in the sum and does not veto; but a hypothesis that leans on one
//!   must explain everything around it (no continued extension, no leaving segment) and put the rest of its
//!   wire frame on image edges (the incomplete hypotheses' gradient floor, `min_gradient_support`, on the
//!   gradient support of the wire frame without its weak parts, and the whole's at
//!   `min_gradient_support_complete`: [`Evidence::gradient_ok`]).
//!
//! The **support floor** ([`Evidence::support_floor`]) is `min_support`, or, when a correct camera is expected
//! to show less, `support_sd` standard deviations under that expectation, never under `null_support`: a sample
//! of a real edge part shows a peak at it with the chance `h = q + (1 - q) p0` ([`edge_hit_chance`]; `q` from
//! the part's face contrast, `p0` its own null), so a correct camera's support is expected at the weighted mean
//! of `h` over the parts, with the binomial spread of each part's samples ([`ExpectedSupport`]). The face
//! contrast is read `contrast_px` either side of the edge and the peaks within `window_px`: a near pose whose
//! edges lie a pixel or two off still reads its faces' contrast, so a high expectation and the floor
//! `min_support`, while a correct camera on faint edges (faces of like gray, blur) expects, and gets, less.
//!
//! A hypothesis is **accepted** when its support is at least the support floor, its contrast ratio at least
//! `min_ratio`, at most `max_continued` extensions are continued and at most `max_unexplained` segments
//! inside and `max_leaving` segments leaving the object are unexplained (none continued or leaving with a
//! weak edge); and, with the null test, its log-likelihood ratio is at least `min_llr` and no missing edge
//! part's is below `-max_edge_against` (without it: no interior edge is contradicted).
//!
//! - **Under the support floor, each edge part against its own null** ([`Evidence::confirmed_by_the_null`]):
//!   a hypothesis with a support between `null_support` and the support floor is accepted when every edge part
//!   of at least [`MIN_WEAK_SAMPLES`] samples is confirmed against its own null: the chance that the
//!   clutter and texture measured around it (`p0`) put at least its hits there, on at most
//!   `effective_samples` independent samples ([`binomial_tail`]), is at most `e^-edge_significance`
//!   (`ln 40`: at most half an edge part of the 20 of a hypothesis confirmed by the clutter alone, expected);
//!   none is weak; the whole hypothesis is meaningful in the a-contrario sense ([`Evidence::log_nfa`]: the
//!   expected number of hypotheses among `hypotheses_tried` the null confirms as well, at most
//!   `false_alarms`); nothing continues beyond it and nothing leaves it; and its vertex matches fix the
//!   camera on their own (`null_vertex_matches`, not coplanar: the caller's test). Where the null cannot
//!   decide (an edge part unconfirmed or weak) the fixed floor holds. The peaks' positions
//!   ([`offset_llr`]: on the edge's line against scattered over the window) are measured on request
//!   (`measure_offsets`), not used.

use crate::camfit::PinholeView;
use crate::edgefit::{bilinear, derivative, derivative_profile};
use crate::segments::{GrayView, Segment};
use crate::wireframe::WireframeView;
use geometry::Point2;
use geometry::polyhedron::Polyhedron;

/// Most samples read along one edge part.
pub const MAX_SAMPLES_PER_EDGE: usize = 48;

/// Fewest samples of an edge part whose gray step makes it weak rather than missing.
pub const MIN_WEAK_SAMPLES: usize = 5;

/// Tuning of [`measure`] and [`Evidence::accepted`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvidenceParams {
    /// Distance between samples along an edge, pixels (at least; see [`MAX_SAMPLES_PER_EDGE`]).
    pub step_px: f64,
    /// Left out at both ends of every edge part, pixels.
    pub end_px: f64,
    /// Half-width of the profile read along the normal, pixels.
    pub search_px: f64,
    /// Half-width of the window around an offset in which a peak counts, pixels.
    pub window_px: f64,
    /// Least strength of a peak relative to the profile's strongest value (1: the strongest only; below 1 a
    /// texture edge beside the object's edge does not hide it).
    pub peak_fraction: f64,
    /// `peak_fraction` for a hypothesis whose faces are textured ([`textured_faces`]): there the strongest
    /// peak beside an edge is often a texture stroke, which must not hide the object's own edge.
    pub textured_peak_fraction: f64,
    /// Offset of the shifted (wrong) wire frame, pixels.
    pub shift_px: f64,
    /// Distance either side of the edge at which the face grays are read, pixels.
    pub contrast_px: f64,
    /// Smallest weight of an edge part's samples (relative to a high-contrast edge).
    pub min_weight: f64,
    /// Least support at offset 0 of an accepted hypothesis (the support floor; lowered to what a correct camera
    /// is expected to show by `support_sd`, [`Evidence::support_floor`]).
    pub min_support: f64,
    /// Standard deviations under the support a correct camera is expected to show ([`Evidence::expected_support`])
    /// at which the support floor lies when that is under `min_support` (never under `null_support`); 0: the
    /// fixed floor `min_support`. 2 by default: were the support normal about its expectation, a correct
    /// camera would fall under the floor with a chance of about 2.3%, while a near pose whose edges lie a
    /// pixel or two off keeps its faces' contrast, a high expectation and so the floor `min_support`
    /// (docs/localization.md).
    pub support_sd: f64,
    /// Least contrast ratio of an accepted hypothesis.
    pub min_ratio: f64,
    /// Least fraction of the whole visible wire frame on image edges of the predicted direction
    /// ([`crate::matching::gradient_support`], one sample per pixel, unweighted) of an accepted hypothesis
    /// whose completeness is in doubt (a continued extension or a segment leaving the object): a model that
    /// shares most of its edges with another object's (a wedge in an L block) is refused by the edges it does
    /// not share.
    pub min_gradient_support: f64,
    /// The same floor for a hypothesis with no sign of incompleteness (lower: with the null test the edges'
    /// own evidence carries the decision; the floor remains a backstop against a model that shares most of
    /// another object's edges, docs/localization.md).
    pub min_gradient_support_complete: f64,
    /// Shortest interior edge part that can be contradicted, pixels.
    pub contradiction_px: f64,
    /// Least supported fraction of an interior edge part that is not contradicted.
    pub contradiction_support: f64,
    /// Least face contrast (gray difference either side, in units of `threshold`) of an edge part that can be
    /// contradicted: without an edge between two faces of similar gray nothing is contradicted.
    pub contradiction_contrast: f64,
    /// Silhouette edge parts can be contradicted too (the gray differs either side, yet no edge is there).
    pub contradict_silhouettes: bool,
    /// Length of an edge part's extension beyond a vertex, relative to the part's length.
    pub extension: f64,
    /// Distance to another predicted edge part of the same direction within which an extension's sample is
    /// explained by it, pixels.
    pub explained_px: f64,
    /// Most continued extensions of an accepted hypothesis.
    pub max_continued: usize,
    /// Shortest unexplained segment, relative to the object's image size (largest extent of its visible
    /// vertices).
    pub interior_length: f64,
    /// Most unexplained segments inside the object of an accepted hypothesis.
    pub max_unexplained: usize,
    /// Number of shorter unexplained segments (below `interior_length`) inside the object from which its faces
    /// count as textured and the long ones are not counted as unexplained (0: never): a printed texture
    /// draws straight strokes of every length inside the faces, so a long one there is no sign of a wrong
    /// shape.
    pub textured_segments: usize,
    /// Most unexplained segments leaving the object from a vertex of an accepted hypothesis.
    pub max_leaving: usize,
    /// Distance of a segment's end to a predicted vertex at which the segment leaves the object from that
    /// vertex, relative to the object's image size.
    pub vertex_px: f64,
    /// Judge the hypothesis against its own null ([`Evidence::llr`]: each edge's presence against the local
    /// clutter density) instead of the fixed floors `min_support`, `min_gradient_support*` and the
    /// contradicted edges.
    pub null_test: bool,
    /// Chance that a sample of a real edge between faces of full contrast shows a peak at the edge.
    pub detection: f64,
    /// The same chance for an edge between faces of one gray (the model still predicts an edge there: two
    /// faces of different orientation or an object against its background seldom show one gray).
    pub detection_floor: f64,
    /// Face contrast (in units of the edge threshold) from which an edge is detected with `detection`.
    pub full_contrast: f64,
    /// Independent samples an edge part counts for, at most (neighbouring samples of one edge are not
    /// independent: the evidence does not grow with the resolution).
    pub effective_samples: f64,
    /// Least log-likelihood ratio (nats) of the whole hypothesis against the clutter-only null.
    pub min_llr: f64,
    /// Half-width of the window around the edge (and around each offset of the null) in which a peak counts
    /// for the log-likelihood ratio, pixels.
    pub llr_window_px: f64,
    /// An edge part whose log-likelihood ratio is below minus this (nats) contradicts the hypothesis.
    pub max_edge_against: f64,
    /// Least face contrast (in units of the edge threshold) of an interior edge part that can contradict the
    /// hypothesis (silhouettes always can). 0 by default, every interior edge can: at 1, creases between
    /// faces of like gray would not veto, and the independent sets localize a few more scenes, but two more
    /// wrong models are found in them (docs/localization.md).
    pub interior_veto_contrast: f64,
    /// Gray step across the edge (within `llr_window_px` either side, where the model puts it; in units of
    /// the edge threshold) from which an edge part without peaks at the edge is weak, not missing: the gray
    /// steps across it, so an edge is there, too weak or too blurred for its
    /// derivative to reach the threshold; it counts in the sum and does not veto (module documentation).
    /// Below it the image shows one surface where the model puts two: that contradicts the hypothesis.
    pub veto_contrast: f64,
    /// Spread of the peaks of a real edge about its line across the edge, pixels ([`offset_llr`]).
    pub offset_sigma_px: f64,
    /// Measure the peaks' positions ([`Evidence::offset_llr`]; off by default: no test uses them, and they
    /// cost about a tenth of the evidence's time).
    pub measure_offsets: bool,
    /// Least significance (nats) of an edge part the image confirms (`-ln` of the chance that the null puts
    /// as many peaks at it: [`binomial_tail`]): `ln(20 / 0.5)`, at most half an edge part of the at most 20
    /// of a hypothesis confirmed by the clutter alone, expected.
    pub edge_significance: f64,
    /// Least support of a hypothesis under `min_support` that its edges' own nulls can accept
    /// ([`Evidence::confirmed_by_the_null`]; 1 or more: never).
    pub null_support: f64,
    /// Hypotheses tried in one search, at most: the number of tests of the whole hypothesis's a-contrario
    /// bound ([`Evidence::log_nfa`]).
    pub hypotheses_tried: f64,
    /// Expected number of false alarms over the `hypotheses_tried` of a search accepted by
    /// [`Evidence::log_nfa`].
    pub false_alarms: f64,
    /// Fewest vertex matches (image junctions at predicted vertices; the caller also asks them not to be
    /// coplanar, [`crate::matching::vertices_fix_m`]) of a hypothesis accepted under `min_support` by its
    /// edges' nulls: 6 by default, the camera fixed by the vertices alone, so that the edges only have to
    /// confirm it. With 3 or 4 the renderer's wrong-model searches returned a wedge on a U block's arm whose
    /// every edge is confirmed (docs/localization.md).
    pub null_vertex_matches: usize,
}

impl Default for EvidenceParams {
    fn default() -> Self {
        Self {
            step_px: 1.0,
            end_px: 2.5,
            search_px: 7.0,
            window_px: 1.0,
            peak_fraction: 1.0,
            textured_peak_fraction: 0.5,
            shift_px: 4.0,
            contrast_px: 2.5,
            min_weight: 0.25,
            min_support: 0.85,
            support_sd: 2.0,
            min_ratio: 3.0,
            min_gradient_support: 0.85,
            min_gradient_support_complete: 0.7,
            contradiction_px: 10.0,
            contradiction_support: 0.25,
            contradiction_contrast: 0.0,
            contradict_silhouettes: false,
            extension: 0.5,
            explained_px: 2.0,
            max_continued: 1,
            interior_length: 0.2,
            max_unexplained: 0,
            textured_segments: 3,
            max_leaving: 2,
            vertex_px: 0.05,
            null_test: true,
            detection: 0.9,
            detection_floor: 0.3,
            full_contrast: 4.0,
            effective_samples: 12.0,
            min_llr: 20.0,
            llr_window_px: 1.0,
            max_edge_against: 4.0,
            interior_veto_contrast: 0.0,
            veto_contrast: 0.5,
            offset_sigma_px: 0.3,
            measure_offsets: false,
            edge_significance: 40f64.ln(),
            null_support: 0.7,
            hypotheses_tried: 1e6,
            false_alarms: 1.0,
            null_vertex_matches: 6,
        }
    }
}

/// The edge evidence of one hypothesis ([`measure`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Evidence {
    /// Weighted fraction of the samples with their peak at the predicted edge.
    pub support: f64,
    /// The larger weighted fraction with the peak at `+-shift_px` (the shifted wire frame's support).
    pub shifted: f64,
    /// The support a correct camera is expected to show: the weighted mean over the edge parts of the chance
    /// that a sample of a real edge shows a peak at it, `q + (1 - q) p0` ([`edge_llr`]'s, `q` from the part's
    /// face contrast, `p0` its own null).
    pub expected_support: f64,
    /// Standard deviation of the support about `expected_support` (each edge part's samples counted as at most
    /// `effective_samples` independent ones).
    pub support_sd: f64,
    /// Sum of the weights (pixels of contrast-weighted edge length).
    pub weight: f64,
    /// Samples read.
    pub samples: usize,
    /// Interior (not silhouette) edge parts at least `contradiction_px` long, between faces differing by at
    /// least `contradiction_contrast` thresholds, with less than `contradiction_support` of their samples
    /// supported.
    pub contradicted: usize,
    /// Extensions beyond a vertex along which the image's edge continues (completeness; measured by
    /// [`measure`] only when [`Evidence::edges_accepted`], else by [`measure_continued`]).
    pub continued: usize,
    /// Extensions measured.
    pub extensions: usize,
    /// Detected segments inside the predicted object image that no predicted edge explains
    /// ([`unexplained_segments`]; 0 when not measured).
    pub unexplained: usize,
    /// Detected segments leaving the predicted object image from a predicted vertex that no predicted edge
    /// explains ([`unexplained_segments`]; 0 when not measured).
    pub leaving: usize,
    /// Log-likelihood ratio (nats) of the hypothesis's edges against the null of clutter alone: the sum over
    /// the edge parts of [`edge_llr`].
    pub llr: f64,
    /// Log-likelihood ratio (nats) of where the peaks at the edges lie: on each edge part's line against
    /// scattered by the clutter (the sum over the edge parts of [`offset_llr`]).
    pub offset_llr: f64,
    /// The smallest significance of one edge part of at least [`MIN_WEAK_SAMPLES`] samples (nats,
    /// [`binomial_tail`]; infinite without any).
    pub least_significance: f64,
    /// Edge parts of at least [`MIN_WEAK_SAMPLES`] samples whose significance is under `edge_significance`.
    pub unconfirmed: usize,
    /// Sum of the edge parts' significances (nats).
    pub significance: f64,
    /// The smallest log-likelihood ratio of one edge part (nats; 0 without any).
    pub worst_edge_llr: f64,
    /// Missing edge parts: log-likelihood ratio below `-max_edge_against` and no gray step across them.
    pub against: usize,
    /// Weak edge parts: log-likelihood ratio below `-max_edge_against`, a gray step across them.
    pub weak: usize,
    /// The weak edge parts: bit `i` set when part `i` of the measured view (`view.edges[i]`, `i < 64`) is
    /// weak ([`Evidence::without_weak_parts`]).
    pub weak_parts: u64,
    /// The gradient support of the measured view without its weak parts ([`crate::matching::gradient_support`]
    /// of [`Evidence::without_weak_parts`]; set by the caller that measures the gradient support, None when no
    /// part is weak or it was not measured): the rest of the wire frame that a hypothesis leaning on a weak
    /// edge part must put on image edges ([`Evidence::gradient_ok`]).
    pub gradient_without_weak: Option<f64>,
    /// The edge part of [`Evidence::worst_edge_llr`]: its face contrast (thresholds), the fraction of its
    /// samples with a peak at the edge, its null `p0`, whether it is a silhouette, and its length (pixels).
    pub worst_edge: WorstEdge,
}

/// The first test of the edge evidence's acceptance ([`Evidence::refusal`]) a hypothesis fails, with its
/// figures.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// No sample could be read (the wire frame is outside the image).
    #[error("no edge sample inside the image")]
    NoSamples,
    /// Support under `min_support`, and the edges' own nulls do not confirm it either.
    #[error(
        "{support:.2} of the edge samples supported (at least {least:.2}, or every edge part confirmed \
         against its own null: {unconfirmed} unconfirmed, {weak} weak)"
    )]
    Support {
        /// The support.
        support: f64,
        /// `min_support`.
        least: f64,
        /// Edge parts not confirmed against their null.
        unconfirmed: usize,
        /// Weak edge parts.
        weak: usize,
    },
    /// Log-likelihood ratio under `min_llr`.
    #[error("log-likelihood ratio {llr:.1} nats (at least {least:.1})")]
    Llr {
        /// The ratio, nats.
        llr: f64,
        /// `min_llr`.
        least: f64,
    },
    /// A missing edge part (no peak, no gray step).
    #[error("a missing edge part ({llr:.1} nats, {length_px:.0} px, face contrast {contrast:.2} thresholds)")]
    Missing {
        /// Its log-likelihood ratio, nats.
        llr: f64,
        /// Its length, pixels.
        length_px: f64,
        /// Its face contrast, thresholds.
        contrast: f64,
    },
    /// Contrast ratio under `min_ratio`.
    #[error("contrast ratio {ratio:.1} against the shifted wire frame (at least {least:.1})")]
    Ratio {
        /// The ratio.
        ratio: f64,
        /// `min_ratio`.
        least: f64,
    },
    /// The image shows more than the hypothesis.
    #[error(
        "incomplete: {continued} continued extensions, {unexplained} unexplained segments inside, {leaving} \
         leaving (with {weak} weak edge parts, support {support:.2})"
    )]
    Incomplete {
        /// Continued extensions.
        continued: usize,
        /// Unexplained segments inside.
        unexplained: usize,
        /// Unexplained segments leaving.
        leaving: usize,
        /// Weak edge parts.
        weak: usize,
        /// The support.
        support: f64,
    },
    /// Gradient support under its floor.
    #[error("gradient support {got:.2} (at least {least:.2})")]
    Gradient {
        /// The gradient support under its floor: the whole wire frame's, or the rest's without its weak parts
        /// ([`Evidence::gradient_ok`]).
        got: f64,
        /// The floor (`min_gradient_support_complete` for the whole, [`Evidence::gradient_floor`] for the rest).
        least: f64,
    },
    /// Accepted by the edges' nulls under `min_support` with too few vertex matches.
    #[error("{got} vertex matches under the support floor (at least {least}, not coplanar)")]
    Vertices {
        /// Vertex matches.
        got: usize,
        /// `null_vertex_matches`.
        least: usize,
    },
}

/// What the evidence saw along one edge part (diagnostics of [`Evidence::worst_edge_llr`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WorstEdge {
    /// Gray difference either side (`contrast_px`), in edge thresholds: the faces' contrast.
    pub contrast: f64,
    /// Gray difference within `llr_window_px` either side, in edge thresholds: the step where the model puts
    /// the edge (a step 1-2.5 px beside it shows in `contrast`, not here).
    pub step: f64,
    /// Fraction of the samples with an oriented peak at the edge.
    pub hits: f64,
    /// Chance of such a peak under the null (clutter alone), measured around the edge.
    pub p0: f64,
    /// A silhouette edge part (not a crease).
    pub silhouette: bool,
    /// Length of the part, pixels.
    pub length_px: f64,
}

impl Evidence {
    /// Support over the shifted wire frame's support (infinite when the latter is 0 and the former is not).
    pub fn ratio(&self) -> f64 {
        if self.shifted > 0.0 {
            self.support / self.shifted
        } else if self.support > 0.0 {
            f64::INFINITY
        } else {
            0.0
        }
    }

    /// The support floor of this hypothesis: `min_support`, or, when a correct camera is expected to show less
    /// (its edges' contrasts and nulls: [`Evidence::expected_support`]), `support_sd` standard deviations under
    /// that expectation, never under `null_support`.
    pub fn support_floor(&self, p: &EvidenceParams) -> f64 {
        if p.support_sd <= 0.0 || self.weight <= 0.0 {
            return p.min_support;
        }
        let expected = self.expected_support - p.support_sd * self.support_sd;
        expected.clamp(p.null_support.min(p.min_support), p.min_support)
    }

    /// Whether the support reaches [`Evidence::support_floor`].
    pub fn at_the_floor(&self, p: &EvidenceParams) -> bool {
        self.support >= self.support_floor(p)
    }

    /// The acceptance test of the module documentation.
    pub fn accepted(&self, p: &EvidenceParams) -> bool {
        self.edges_accepted(p) && self.explains_the_image(p)
    }

    /// The completeness terms alone: at most `max_continued` continued extensions, `max_unexplained`
    /// unexplained segments inside and `max_leaving` leaving the object (those measured: see
    /// [`Evidence::continued`]), and none continued or leaving when an edge part is weak.
    pub fn explains_the_image(&self, p: &EvidenceParams) -> bool {
        self.continued <= p.max_continued
            && self.unexplained <= p.max_unexplained
            && self.leaving <= p.max_leaving
            && (self.weak == 0 || self.continued + self.leaving == 0)
            && (self.at_the_floor(p) || self.continued + self.leaving == 0)
    }

    /// Adds one edge part's log-likelihood ratio `llr` (nats; `seen`: what its `read` samples showed): to the
    /// sum, to the worst, and to the missing or weak edge parts (module documentation).
    fn add_edge(&mut self, (ei, llr): (usize, f64), seen: &WorstEdge, read: usize, p: &EvidenceParams) {
        self.llr += llr;
        if llr < self.worst_edge_llr {
            self.worst_edge_llr = llr;
            self.worst_edge = *seen;
        }
        // An interior edge under `interior_veto_contrast` counts in the sum, it does not veto; nor does a
        // weak one (the gray steps across it).
        let may_veto = seen.silhouette || seen.contrast >= p.interior_veto_contrast;
        // The gray must step where the model puts the edge, not a pixel or two beside it.
        let weak = seen.step >= p.veto_contrast && read >= MIN_WEAK_SAMPLES;
        let below = may_veto && llr < -p.max_edge_against;
        self.against += usize::from(below && !weak);
        self.weak += usize::from(below && weak);
        if below && weak && ei < 64 {
            self.weak_parts |= 1 << ei;
        }
    }

    /// `view` (the view this evidence was measured on) without the edge parts it found weak: the rest of the
    /// wire frame ([`Evidence::gradient_without_weak`]).
    pub fn without_weak_parts(&self, view: &WireframeView) -> WireframeView {
        let weak = |i: usize| i < 64 && self.weak_parts & (1 << i) != 0;
        let edges = view.edges.iter().enumerate().filter(|(i, _)| !weak(*i)).map(|(_, e)| *e).collect();
        WireframeView { edges, vertices: view.vertices.clone(), outside: view.outside.clone() }
    }

    /// The gradient support floor of a hypothesis with this evidence: `min_gradient_support` when it shows an
    /// edge going on beyond the object or a weak edge part ([`Evidence::complete`]),
    /// `min_gradient_support_complete` otherwise.
    pub fn gradient_floor(&self, p: &EvidenceParams) -> f64 {
        if self.complete() { p.min_gradient_support_complete } else { p.min_gradient_support }
    }

    /// The gradient figure [`Evidence::gradient_ok`] holds against [`Evidence::gradient_floor`] for the whole
    /// wire frame's gradient support `whole`: `whole` itself, or, for a hypothesis whose only sign of
    /// incompleteness is its weak edge parts, the support of the rest of its wire frame
    /// ([`Evidence::gradient_without_weak`]; a weak part shows no image edge by definition, so counting it
    /// there again would refuse every hypothesis that leans on one, however well the rest lies on image edges).
    pub fn gradient_of_the_rest(&self, whole: f64) -> f64 {
        self.gradient_without_weak.filter(|_| self.weak > 0).unwrap_or(whole)
    }

    /// The gradient supports reach their floors: the whole wire frame's `whole` at least
    /// `min_gradient_support_complete`, and [`Evidence::gradient_of_the_rest`] at least
    /// [`Evidence::gradient_floor`] (the same test as `whole >= gradient_floor` when no part is weak).
    pub fn gradient_ok(&self, whole: f64, p: &EvidenceParams) -> bool {
        whole >= p.min_gradient_support_complete && self.gradient_of_the_rest(whole) >= self.gradient_floor(p)
    }

    /// Whether a hypothesis with `vertex_matches` vertex matches may rest on this evidence: at the support
    /// floor always, under it (accepted by the edges' nulls) with at least `null_vertex_matches`.
    pub fn vertices_ok(&self, vertex_matches: usize, p: &EvidenceParams) -> bool {
        self.at_the_floor(p) || vertex_matches >= p.null_vertex_matches
    }

    /// The first test of the edge evidence's path of the verification that a hypothesis with this evidence,
    /// `gradient` support and `vertex_matches` fails (None: accepted; the null test's order: samples,
    /// support, log-likelihood ratio, missing edges, contrast ratio, completeness, gradient, vertices).
    pub fn refusal(
        &self,
        gradient: Option<f64>,
        vertex_matches: usize,
        p: &EvidenceParams,
    ) -> Option<Refusal> {
        if self.samples == 0 {
            return Some(Refusal::NoSamples);
        }
        if !self.at_the_floor(p) && !self.confirmed_by_the_null(p) {
            let (unconfirmed, weak) = (self.unconfirmed, self.weak);
            let least = self.support_floor(p);
            return Some(Refusal::Support { support: self.support, least, unconfirmed, weak });
        }
        if p.null_test && self.llr < p.min_llr {
            return Some(Refusal::Llr { llr: self.llr, least: p.min_llr });
        }
        if (p.null_test && self.against > 0) || (!p.null_test && self.contradicted > 0) {
            let w = self.worst_edge;
            return Some(Refusal::Missing {
                llr: self.worst_edge_llr,
                length_px: w.length_px,
                contrast: w.contrast,
            });
        }
        if self.ratio() < p.min_ratio {
            return Some(Refusal::Ratio { ratio: self.ratio(), least: p.min_ratio });
        }
        if !self.explains_the_image(p) {
            return Some(Refusal::Incomplete {
                continued: self.continued,
                unexplained: self.unexplained,
                leaving: self.leaving,
                weak: self.weak,
                support: self.support,
            });
        }
        if let Some(g) = gradient.filter(|&g| !self.gradient_ok(g, p)) {
            let (got, least) = if g < p.min_gradient_support_complete {
                (g, p.min_gradient_support_complete)
            } else {
                (self.gradient_of_the_rest(g), self.gradient_floor(p))
            };
            return Some(Refusal::Gradient { got, least });
        }
        if !self.vertices_ok(vertex_matches, p) {
            return Some(Refusal::Vertices { got: vertex_matches, least: p.null_vertex_matches });
        }
        None
    }

    /// The a-contrario figure of the whole hypothesis: `ln` of the expected number of hypotheses among
    /// `hypotheses_tried` whose edge parts the null (clutter and texture alone, measured around each edge)
    /// confirms as well, `ln(hypotheses_tried) - significance` (the edge parts taken as independent).
    pub fn log_nfa(&self, p: &EvidenceParams) -> f64 {
        p.hypotheses_tried.max(1.0).ln() - self.significance
    }

    /// The decision of the edges' own nulls for a hypothesis under `min_support` (down to `null_support`):
    /// every edge part of at least [`MIN_WEAK_SAMPLES`] samples is confirmed against its own null (its
    /// significance at least `edge_significance`; none weak), and the whole hypothesis is meaningful, its
    /// [`Evidence::log_nfa`] at most `ln(false_alarms)`. Where it cannot decide (an unconfirmed or weak
    /// edge part) the fixed `min_support` holds. The vertex condition (`null_vertex_matches`) and the
    /// completeness terms are the caller's ([`Evidence::explains_the_image`]).
    pub fn confirmed_by_the_null(&self, p: &EvidenceParams) -> bool {
        self.support >= p.null_support
            && self.unconfirmed == 0
            && self.weak == 0
            && self.least_significance >= p.edge_significance
            && self.log_nfa(p) <= p.false_alarms.max(1e-300).ln()
    }

    /// Adds one edge part's peaks against its null (`read` samples): the peaks' positions, and its
    /// significance when it has at least [`MIN_WEAK_SAMPLES`] samples.
    fn add_null(&mut self, null: &NullCount, read: usize, p: &EvidenceParams) {
        self.offset_llr += null.offsets_llr(read, p);
        if read >= MIN_WEAK_SAMPLES {
            let sig = null.significance(read, p.effective_samples);
            self.least_significance = self.least_significance.min(sig);
            self.significance += sig;
            self.unconfirmed += usize::from(sig < p.edge_significance);
        }
    }

    /// No sign that the image shows more than the hypothesis, nor an edge part it leans on that the image
    /// barely shows: no continued extension, no leaving segment, no weak edge part.
    pub fn complete(&self) -> bool {
        self.continued + self.leaving + self.weak == 0
    }

    /// The acceptance test without the completeness terms (which are measured only when it passes: they
    /// cannot save a hypothesis that fails it).
    pub fn edges_accepted(&self, p: &EvidenceParams) -> bool {
        if p.null_test {
            return self.samples > 0
                && (self.at_the_floor(p) || self.confirmed_by_the_null(p))
                && self.llr >= p.min_llr
                && self.against == 0
                && self.ratio() >= p.min_ratio;
        }
        self.samples > 0 && self.contradicted == 0 && self.at_the_floor(p) && self.ratio() >= p.min_ratio
    }
}

/// Largest half-width of a profile, pixels (the peaks of a profile are the bits of a `u32`).
const MAX_PROFILE_PX: i32 = 15;

/// One sample's profile across a predicted edge: the points `q + s n` for the offsets `s` in `-k..=k`
/// (pixels), `n` the edge's unit normal and `d` its unit direction; the offsets within `own` (pixels) are
/// nearer to this edge than to any other predicted edge of its direction.
#[derive(Clone, Copy)]
struct Profile {
    q: Point2,
    n: nalgebra::Vector2<f64>,
    d: nalgebra::Vector2<f64>,
    k: i32,
    own: f64,
}

impl Profile {
    /// The peaks of the profile as a mask (bit `s + k` for offset `s`): the local maxima of the derivative
    /// across the edge that reach `threshold` and `peak_fraction` of the strongest value (of the offsets
    /// within `own` for a peak there, of the whole profile elsewhere: another predicted edge a few pixels away,
    /// the far side of a thin face, does not hide this one) and are oriented as the edge. None when the
    /// profile leaves the image.
    fn peaks(&self, img: &GrayView<'_>, threshold: f64, peak_fraction: f64) -> Option<u32> {
        self.all_peaks(img, threshold, peak_fraction).map(|m| m.mask)
    }

    /// [`Self::peaks`], and every oriented local maximum that reaches `threshold` whatever the strongest value
    /// (the edges of the sample's neighbourhood, for the clutter density), with the sub-pixel offset of the
    /// one nearest to the edge.
    fn all_peaks(&self, img: &GrayView<'_>, threshold: f64, peak_fraction: f64) -> Option<Peaks> {
        let Self { q, n, d, k, own } = *self;
        let mut g = [0.0f64; (2 * MAX_PROFILE_PX + 1) as usize];
        let len = (2 * k + 1) as usize;
        derivative_profile(img, q, (n, d), k, &mut g)?;
        g[..len].iter_mut().for_each(|x| *x = x.abs());
        let is_own = |i: usize| ((i as i32 - k) as f64).abs() <= own;
        let strongest = g[..len].iter().copied().fold(0.0, f64::max);
        let strongest_own = (0..len).filter(|&i| is_own(i)).map(|i| g[i]).fold(0.0, f64::max);
        let (mut mask, mut all) = (0u32, 0u32);
        for i in 0..len {
            let least = threshold.max(peak_fraction * if is_own(i) { strongest_own } else { strongest });
            let left = if i > 0 { g[i - 1] } else { 0.0 };
            let right = if i + 1 < len { g[i + 1] } else { 0.0 };
            if g[i] < threshold || g[i] < left || g[i] < right {
                continue;
            }
            // Orientation: the derivative along the edge at the peak is small against the one across it.
            let at = q + n * (i as i32 - k) as f64;
            let along = derivative(img, at, d, n)?.abs();
            if along <= g[i] * 30f64.to_radians().tan() + 0.5 * threshold {
                all |= 1 << i;
                if g[i] >= least {
                    mask |= 1 << i;
                }
            }
        }
        // The peak of `all` nearest to the edge, refined by the parabola through its three values.
        let nearest = (0..len).filter(|&i| all & (1 << i) != 0).min_by_key(|&i| (i as i32 - k).abs());
        let offset = nearest.map(|i| {
            let (l, c, r) = (g[i.saturating_sub(1)], g[i], if i + 1 < len { g[i + 1] } else { g[i] });
            let curv = l - 2.0 * c + r;
            let d = if curv < 0.0 { (0.5 * (l - r) / curv).clamp(-0.5, 0.5) } else { 0.0 };
            (i as i32 - k) as f64 + d
        });
        Some(Peaks { mask, all, offset })
    }

    /// [`Self::peaks`] where the whole profile lies in the image, None elsewhere.
    fn peaks_inside(&self, img: &GrayView<'_>, threshold: f64, peak_fraction: f64) -> Option<u32> {
        let (w, h) = (img.width() as f64, img.height() as f64);
        let r = self.k as f64 + 2.0;
        let q = self.q;
        let inside = q.x >= r && q.y >= r && q.x < w - 1.0 - r && q.y < h - 1.0 - r;
        if inside { self.peaks(img, threshold, peak_fraction) } else { None }
    }
}

/// One profile's peaks ([`Profile::all_peaks`]).
#[derive(Clone, Copy, Default)]
struct Peaks {
    /// The peaks of [`Profile::peaks`].
    mask: u32,
    /// Every oriented local maximum above the threshold.
    all: u32,
    /// Sub-pixel offset (pixels) of the one of `all` nearest to the edge.
    offset: Option<f64>,
}

/// Log-likelihood ratio (nats) of the positions of an edge part's peaks at the edge: `hits` (position along
/// the edge `t`, offset across it `o`, pixels) on a straight line (the image's edge, fitted: Gaussian
/// residuals of `sigma` px) against scattered uniformly over the window of half-width `half` (clutter, the
/// null). A fraction `edge` of the hits comes from the edge, the rest from the clutter (the null's share);
/// the hits count as at most `n_eff` independent ones, less the line's two parameters.
pub fn offset_llr(hits: &[(f64, f64)], half: f64, sigma: f64, edge: f64, n_eff: f64) -> f64 {
    if hits.len() < 3 || edge <= 0.0 || sigma <= 0.0 {
        return 0.0;
    }
    let width = 2.0 * half + 1.0;
    let gauss = |r: f64| (-0.5 * (r / sigma).powi(2)).exp() / (sigma * (2.0 * std::f64::consts::PI).sqrt());
    // The line by least squares reweighted by each hit's chance of being the edge's (three rounds).
    let mut w = vec![1.0; hits.len()];
    let mut line = (0.0, 0.0);
    for _ in 0..3 {
        let Some(l) = weighted_line(hits, &w) else { return 0.0 };
        line = l;
        for (wi, &(t, o)) in w.iter_mut().zip(hits) {
            let f = edge * gauss(o - line.0 - line.1 * t);
            *wi = f / (f + (1.0 - edge) / width);
        }
    }
    let per_hit = hits
        .iter()
        .map(|&(t, o)| (width * edge * gauss(o - line.0 - line.1 * t) + (1.0 - edge)).ln())
        .sum::<f64>()
        / hits.len() as f64;
    per_hit * ((hits.len() as f64).min(n_eff) - 2.0).max(0.0)
}

/// The chance that `n` independent trials of probability `p` give at least `k` successes.
pub fn binomial_tail(n: usize, k: usize, p: f64) -> f64 {
    if k == 0 {
        return 1.0;
    }
    if k > n {
        return 0.0;
    }
    let p = p.clamp(1e-12, 1.0 - 1e-12);
    // The terms j = k..=n of the binomial distribution, the first from its logarithm.
    let ln_choose = |n: usize, j: usize| (1..=j).map(|i| ((n + 1 - i) as f64 / i as f64).ln()).sum::<f64>();
    let mut term = (ln_choose(n, k) + k as f64 * p.ln() + (n - k) as f64 * (1.0 - p).ln()).exp();
    let mut sum = 0.0;
    for j in k..=n {
        sum += term;
        term *= (n - j) as f64 / (j + 1) as f64 * p / (1.0 - p);
    }
    sum.min(1.0)
}

/// The line `o = a + b t` through `pts` by weighted least squares (None when degenerate).
fn weighted_line(pts: &[(f64, f64)], w: &[f64]) -> Option<(f64, f64)> {
    let (mut s, mut st, mut so, mut stt, mut sto) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (&(t, o), &wi) in pts.iter().zip(w) {
        (s, st, so, stt, sto) = (s + wi, st + wi * t, so + wi * o, stt + wi * t * t, sto + wi * t * o);
    }
    let det = s * stt - st * st;
    if s <= 1e-9 || det.abs() <= 1e-12 * s * stt.max(1e-12) {
        return None;
    }
    Some(((so * stt - st * sto) / det, (s * sto - st * so) / det))
}

/// Log-likelihood ratio (nats) of an edge part whose samples show a peak at the edge in `hits` of `n`, when a
/// peak falls there by chance (clutter, texture: the null) with probability `p0` and a real edge adds one with
/// probability `q`; the `n` samples count as at most `n_eff` independent ones.
pub fn edge_llr(hits: usize, n: usize, p0: f64, q: f64, n_eff: f64) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let p0 = p0.clamp(1e-3, 0.95);
    let p1 = edge_hit_chance(p0, q);
    let h = hits as f64 / n as f64;
    let per_sample = h * (p1 / p0).ln() + (1.0 - h) * ((1.0 - p1) / (1.0 - p0)).ln();
    per_sample * (n as f64).min(n_eff)
}

/// The chance that a sample of a real edge shows a peak at it: the edge's own (`q`) or, failing that, the
/// null's (`p0`, clamped as [`edge_llr`] clamps it).
pub fn edge_hit_chance(p0: f64, q: f64) -> f64 {
    let p0 = p0.clamp(1e-3, 0.95);
    (q + (1.0 - q) * p0).clamp(p0, 0.999)
}

/// The chance that a sample of a real edge between faces `contrast` thresholds apart shows a peak at it
/// (`detection_floor` for faces of one gray up to `detection` at `full_contrast`).
fn detection_chance(contrast: f64, p: &EvidenceParams) -> f64 {
    p.detection_floor + (p.detection - p.detection_floor) * (contrast / p.full_contrast).min(1.0)
}

/// The gray difference across the edge at `q` (unit normal `n`) between the offsets `+-half` (pixels); None
/// outside the image.
fn step_at(img: &GrayView<'_>, q: Point2, n: nalgebra::Vector2<f64>, half: f64) -> Option<f64> {
    Some(bilinear(img, q + n * half)? - bilinear(img, q - n * half)?)
}

/// Whether `mask` ([`Profile::peaks`], half-width `k`) has a peak within `window` of offset `c`.
fn near(mask: u32, c: f64, window: f64, k: i32) -> bool {
    let lo = ((c - window).ceil() as i32).max(-k);
    let hi = ((c + window).floor() as i32).min(k);
    (lo..=hi).any(|s| mask & (1 << (s + k)) != 0)
}

/// One edge part's peaks at the edge and its own null: how often a window away from the edge holds an
/// oriented peak (with a Beta(1, 9) prior, mean 0.1, for an edge with few such windows).
struct NullCount {
    hits: usize,
    bg: f64,
    bg_n: f64,
    /// The hits' positions (along the edge, sub-pixel offset across it), pixels.
    at: Vec<(f64, f64)>,
}

impl Default for NullCount {
    fn default() -> Self {
        Self { hits: 0, bg: 1.0, bg_n: 10.0, at: Vec::new() }
    }
}

impl NullCount {
    /// Counts one sample's peaks `all` (half-width `k`, offsets within `own` its edge's): a peak within
    /// `lw` of the edge (with its position `t` along the edge and its offset when `offsets`), and the windows
    /// of half-width `lw` from `2 lw + 1` px out that hold one.
    fn add(&mut self, peaks: &Peaks, (t, offsets): (f64, bool), own: f64, k: i32, lw: f64) {
        let all = peaks.all;
        let hit = near(all, 0.0, lw, k);
        self.hits += usize::from(hit);
        if let (true, true, Some(o)) = (offsets, hit, peaks.offset) {
            self.at.push((t, o));
        }
        let far = (2.0 * lw + 1.0).ceil() as i32;
        for s in (far..=k - lw.ceil() as i32).filter(|&s| s as f64 + lw + 0.5 <= 2.0 * own) {
            for c in [s as f64, -s as f64] {
                self.bg += f64::from(u8::from(near(all, c, lw, k)));
                self.bg_n += 1.0;
            }
        }
    }

    /// The edge's log-likelihood ratio ([`edge_llr`]) over `read` samples, at a face contrast of `contrast`
    /// thresholds.
    fn llr(&self, read: usize, contrast: f64, p: &EvidenceParams) -> f64 {
        edge_llr(self.hits, read, self.bg / self.bg_n, detection_chance(contrast, p), p.effective_samples)
    }

    /// `-ln` of the chance that the null puts at least this edge's share of hits on `read` samples counted as
    /// at most `n_eff` independent ones ([`binomial_tail`]).
    fn significance(&self, read: usize, n_eff: f64) -> f64 {
        let n = (read as f64).min(n_eff).round().max(1.0) as usize;
        let k = (self.hits as f64 / read as f64 * n as f64).round() as usize;
        -binomial_tail(n, k, self.bg / self.bg_n).ln()
    }

    /// The log-likelihood ratio of the hits' positions ([`offset_llr`]) over `read` samples: the edge's share
    /// of the hits is what the null does not explain.
    fn offsets_llr(&self, read: usize, p: &EvidenceParams) -> f64 {
        if self.hits == 0 || read == 0 {
            return 0.0;
        }
        let (h, p0) = (self.hits as f64 / read as f64, self.bg / self.bg_n);
        let edge = ((h - p0) / h).clamp(0.0, 0.95);
        offset_llr(&self.at, p.llr_window_px + 0.5, p.offset_sigma_px, edge, p.effective_samples)
    }
}

/// The support a correct camera is expected to show ([`Evidence::expected_support`]), summed edge part by edge
/// part. Part `i`, of weight `W_i` (its samples' weights summed), `n_i` samples read and chance `h_i` that a
/// sample shows a peak at the edge ([`edge_hit_chance`]), adds `W_i h_i` to the expected weighted hits and
/// `W_i^2 h_i (1 - h_i) / min(n_i, n_eff)` to their variance: its hit fraction is binomial over `n_i` samples
/// counted as at most `n_eff` independent ones, as [`edge_llr`] counts them, and the parts are independent.
/// Over the total weight `W = sum W_i` the support is expected at `sum W_i h_i / W`, with the standard
/// deviation `sqrt(sum W_i^2 h_i (1 - h_i) / min(n_i, n_eff)) / W`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ExpectedSupport {
    /// `sum W_i h_i`, the expected weighted hits.
    pub hits: f64,
    /// `sum W_i^2 h_i (1 - h_i) / min(n_i, n_eff)`, their variance.
    pub variance: f64,
}

impl ExpectedSupport {
    /// Adds an edge part of weight `weight` (summed over its samples), `read` samples and hit chance `hit`, its
    /// samples counted as at most `n_eff` independent ones (at least one).
    pub fn add(&mut self, weight: f64, read: usize, hit: f64, n_eff: f64) {
        self.hits += weight * hit;
        self.variance += weight * weight * hit * (1.0 - hit) / (read as f64).min(n_eff).max(1.0);
    }

    /// The expected support and its standard deviation over the total weight `total` (both 0 when it is not
    /// positive).
    pub fn mean_sd(&self, total: f64) -> (f64, f64) {
        if total <= 0.0 {
            return (0.0, 0.0);
        }
        (self.hits / total, self.variance.sqrt() / total)
    }
}

impl EvidenceParams {
    /// Whether an edge part contradicts the hypothesis: long (`usable` pixels at least `contradiction_px`),
    /// between faces of contrast (`contrast`, gray levels) at least `contradiction_contrast` edge thresholds
    /// (`threshold`) apart, and with `on` of its `read` samples at the edge, under `contradiction_support`
    /// of them; a silhouette part only with `contradict_silhouettes`.
    fn contradicts(
        &self,
        silhouette: bool,
        usable: f64,
        contrast: f64,
        threshold: f64,
        on_read: (usize, usize),
    ) -> bool {
        let (on, read) = on_read;
        (!silhouette || self.contradict_silhouettes)
            && usable >= self.contradiction_px
            && contrast >= self.contradiction_contrast * threshold
            && (on as f64) < self.contradiction_support * read as f64
    }
}

/// The reads of one edge part's samples: the side difference across the edge and the step at it, summed;
/// the samples read; each sample's peak mask; the part's own null.
struct EdgeReads {
    diff: f64,
    at_edge: f64,
    read: usize,
    offsets: Vec<u32>,
    null: NullCount,
}

/// [`EdgeReads`] of part `ei` of `view`: `count` samples over its `usable` length (its ends' `end_px` left
/// out), those whose side reads can lie in `within` visited; `k` the profile's half length.
fn read_edge(
    view: &WireframeView,
    ei: usize,
    img: &GrayView<'_>,
    (threshold, k): (f64, i32),
    (usable, count): (f64, usize),
    within: Option<(Point2, Point2)>,
    p: &EvidenceParams,
) -> EdgeReads {
    let l = view.edges[ei].lattice();
    let dir = l.dir;
    let n = nalgebra::Vector2::new(-dir.y, dir.x);
    let x = |i: usize| p.end_px + usable * (i as f64 + 0.5) / count as f64;
    let mut r = EdgeReads {
        diff: 0.0,
        at_edge: 0.0,
        read: 0,
        offsets: Vec::with_capacity(count),
        null: NullCount::default(),
    };
    for i in l.indices(count, x, within) {
        let q = l.at(x(i));
        let (Some(a), Some(b)) = (bilinear(img, q + n * p.contrast_px), bilinear(img, q - n * p.contrast_px))
        else {
            continue;
        };
        r.diff += a - b;
        r.at_edge += step_at(img, q, n, p.llr_window_px).unwrap_or(0.0);
        r.read += 1;
        // Offsets nearer to this edge than to another of its direction (at least the peak window).
        let own = (crate::wireframe::parallel_edge_distance(view, ei, q, dir) / 2.0).max(p.window_px + 0.5);
        let profile = Profile { q, n, d: dir, k, own };
        let peaks = profile.all_peaks(img, threshold, p.peak_fraction).unwrap_or_default();
        r.offsets.push(peaks.mask);
        let t = (i as f64 * usable / count as f64, p.measure_offsets);
        r.null.add(&peaks, t, own, k, p.llr_window_px);
    }
    r
}

/// The edge evidence of the predicted wire frame `view` in `img` (module documentation); `threshold`: the
/// least derivative across an edge, gray levels per pixel.
pub fn measure(view: &WireframeView, img: &GrayView<'_>, threshold: f64, p: &EvidenceParams) -> Evidence {
    let k = p.search_px.round().clamp(1.0, MAX_PROFILE_PX as f64) as i32;
    let mut ev = Evidence { least_significance: f64::INFINITY, ..Evidence::default() };
    let (mut at0, mut plus, mut minus) = (0.0, 0.0, 0.0);
    let mut expected = ExpectedSupport::default();
    // Only the samples whose two side reads can lie in the image are visited (the rest are unread anyway).
    let within =
        Some(crate::wireframe::image_box((img.width() as u32, img.height() as u32), p.contrast_px + 2.0));
    for (ei, e) in view.edges.iter().enumerate() {
        // Sampled along the whole part this one was clipped from (the same samples in the image).
        let l = e.lattice();
        let len = l.length_px;
        let usable = len - 2.0 * p.end_px;
        if usable < p.step_px {
            continue;
        }
        let count = ((usable / p.step_px).floor() as usize + 1).min(MAX_SAMPLES_PER_EDGE);
        let EdgeReads { diff, at_edge, read, offsets, null } =
            read_edge(view, ei, img, (threshold, k), (usable, count), within, p);
        if read == 0 {
            continue;
        }
        let contrast = (diff / read as f64).abs();
        let w = (contrast / (4.0 * threshold.max(1e-6))).clamp(p.min_weight, 1.0) * usable / read as f64;
        let seen = WorstEdge {
            contrast: contrast / threshold.max(1e-6),
            step: (at_edge / read as f64).abs() / threshold.max(1e-6),
            hits: null.hits as f64 / read as f64,
            p0: null.bg / null.bg_n,
            silhouette: e.silhouette,
            length_px: len,
        };
        ev.add_edge((ei, null.llr(read, seen.contrast, p)), &seen, read, p);
        ev.add_null(&null, read, p);
        let hit = edge_hit_chance(seen.p0, detection_chance(seen.contrast, p));
        expected.add(w * read as f64, read, hit, p.effective_samples);
        let at = |m: u32, c: f64| near(m, c, p.window_px, k);
        let on = offsets.iter().filter(|&&m| at(m, 0.0)).count();
        if p.contradicts(e.silhouette, usable, contrast, threshold, (on, read)) {
            ev.contradicted += 1;
        }
        for m in offsets {
            ev.samples += 1;
            ev.weight += w;
            at0 += if at(m, 0.0) { w } else { 0.0 };
            plus += if at(m, p.shift_px) { w } else { 0.0 };
            minus += if at(m, -p.shift_px) { w } else { 0.0 };
        }
    }
    if ev.weight > 0.0 {
        ev.support = at0 / ev.weight;
        ev.shifted = plus.max(minus) / ev.weight;
        (ev.expected_support, ev.support_sd) = expected.mean_sd(ev.weight);
    }
    if ev.edges_accepted(p) {
        measure_continued(&mut ev, view, img, threshold, p);
    }
    ev
}

/// Measures the continued extensions of `view` into `ev` ([`Evidence::continued`], [`Evidence::extensions`];
/// [`measure`] does it when the edges pass, a caller whose own test needs the completeness terms otherwise).
pub fn measure_continued(
    ev: &mut Evidence,
    view: &WireframeView,
    img: &GrayView<'_>,
    threshold: f64,
    p: &EvidenceParams,
) {
    (ev.continued, ev.extensions) = continued(view, img, threshold, p);
}

/// The completeness term (module documentation): (continued extensions, extensions measured).
fn continued(view: &WireframeView, img: &GrayView<'_>, threshold: f64, p: &EvidenceParams) -> (usize, usize) {
    let k = p.search_px.round().clamp(1.0, MAX_PROFILE_PX as f64) as i32;
    let (mut cont, mut measured) = (0, 0);
    for (i, e) in view.edges.iter().enumerate() {
        // The whole part's length and direction (a clipped part's ends at a vertex are its own).
        let l = e.lattice();
        let len = l.length_px;
        if len < p.contradiction_px {
            continue;
        }
        let dir = l.dir;
        let n = nalgebra::Vector2::new(-dir.y, dir.x);
        let ext = p.extension * len;
        let count = ((ext / p.step_px).floor() as usize).clamp(1, MAX_SAMPLES_PER_EDGE);
        // The ends at a vertex (not at an occlusion), each with its outward direction.
        let ends = [(e.s0 == 0.0, e.p0, -dir), (e.s1 == 1.0, e.p1, dir)];
        for (_, at, out) in ends.into_iter().filter(|x| x.0) {
            let (mut read, mut on, mut plus, mut minus) = (0usize, 0usize, 0usize, 0usize);
            for j in 0..count {
                let q = at + out * (p.end_px + ext * (j as f64 + 0.5) / count as f64);
                if crate::wireframe::parallel_edge_near(view, i, q, dir, p.explained_px) {
                    continue;
                }
                // The strongest peak only: texture beside the extension must not make it look continued.
                let Some(m) =
                    Profile { q, n, d: dir, k, own: f64::INFINITY }.peaks_inside(img, threshold, 1.0)
                else {
                    continue;
                };
                read += 1;
                on += near(m, 0.0, p.window_px, k) as usize;
                plus += near(m, p.shift_px, p.window_px, k) as usize;
                minus += near(m, -p.shift_px, p.window_px, k) as usize;
            }
            if read < 5 {
                continue;
            }
            measured += 1;
            if 3 * on >= 2 * read && on >= 2 * plus.max(minus) {
                cont += 1;
            }
        }
    }
    (cont, measured)
}

/// Whether `q` lies inside the polygon `poly` (crossing number).
fn inside_polygon(poly: &[Point2], q: Point2) -> bool {
    let mut inside = false;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        if (a.y > q.y) != (b.y > q.y) && q.x < a.x + (q.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
    }
    inside
}

/// The completeness term of the segments (module documentation): the numbers of `segments` inside the image of
/// `model` through `cam` (its front faces), and leaving it from a predicted vertex, that no visible edge part
/// of `view` explains. On textured faces ([`textured_faces`]) the count inside is 0: a printed texture draws
/// straight strokes of every length there.
pub fn unexplained_segments(
    model: &Polyhedron,
    cam: &PinholeView,
    view: &WireframeView,
    segments: &[Segment],
    p: &EvidenceParams,
) -> (usize, usize) {
    SegmentCensus::of(model, cam, view, segments, p).unexplained(p)
}

/// Whether the predicted front faces of `model` through `cam` are textured: at least
/// [`EvidenceParams::textured_segments`] detected segments shorter than `interior_length` lie inside them,
/// along no visible edge part of `view`.
pub fn textured_faces(
    model: &Polyhedron,
    cam: &PinholeView,
    view: &WireframeView,
    segments: &[Segment],
    p: &EvidenceParams,
) -> bool {
    SegmentCensus::of(model, cam, view, segments, p).textured(p)
}

/// The unexplained segments of a hypothesis, counted once for both [`textured_faces`] and
/// [`unexplained_segments`]: long ones inside, short ones inside, long ones leaving.
#[derive(Clone, Copy, Debug)]
pub struct SegmentCensus {
    inner: usize,
    short_inner: usize,
    leaving: usize,
}

impl SegmentCensus {
    /// The census of `segments` against the image of `model` through `cam` and the visible edge parts of
    /// `view`.
    pub fn of(
        model: &Polyhedron,
        cam: &PinholeView,
        view: &WireframeView,
        segments: &[Segment],
        p: &EvidenceParams,
    ) -> Self {
        census(model, cam, view, segments, p)
    }

    /// Whether the faces are textured ([`textured_faces`]).
    pub fn textured(&self, p: &EvidenceParams) -> bool {
        p.textured_segments > 0 && self.short_inner >= p.textured_segments
    }

    /// The unexplained segments inside and leaving ([`unexplained_segments`]).
    pub fn unexplained(&self, p: &EvidenceParams) -> (usize, usize) {
        (if self.textured(p) { 0 } else { self.inner }, self.leaving)
    }
}

fn census(
    model: &Polyhedron,
    cam: &PinholeView,
    view: &WireframeView,
    segments: &[Segment],
    p: &EvidenceParams,
) -> SegmentCensus {
    let v = model.vertices();
    let mut faces: Vec<Vec<Point2>> = Vec::new();
    for (f, face) in model.faces().iter().enumerate() {
        let n = cam.camera_T_object.rotation * model.face_normal(f);
        let c = cam.camera_T_object * v[face[0]];
        if n.dot(&c.coords) >= 0.0 {
            continue;
        }
        let poly: Option<Vec<Point2>> = face.iter().map(|&i| cam.project(&v[i])).collect();
        faces.extend(poly);
    }
    let size = crate::wireframe::object_px(view);
    let least = p.interior_length * size;
    let at_vertex = (p.vertex_px * size).max(2.0);
    let mut out = SegmentCensus { inner: 0, short_inner: 0, leaving: 0 };
    for s in segments.iter().filter(|s| s.length() > 0.0) {
        let dir = (s.p1 - s.p0) / s.length();
        let pts: Vec<Point2> = (0..5).map(|i| s.p0 + (s.p1 - s.p0) * ((i as f64 + 0.5) / 5.0)).collect();
        if pts.iter().any(|&q| crate::wireframe::parallel_edge_near(view, usize::MAX, q, dir, p.explained_px))
        {
            continue;
        }
        let inside = pts.iter().filter(|&&q| faces.iter().any(|f| inside_polygon(f, q))).count();
        if s.length() < least.max(1.0) {
            out.short_inner += usize::from(inside >= 4);
            continue;
        }
        let leaves = view
            .vertices
            .iter()
            .any(|v| (v.position - s.p0).norm() <= at_vertex || (v.position - s.p1).norm() <= at_vertex);
        if inside >= 4 {
            out.inner += 1;
        } else if leaves && inside <= 2 {
            out.leaving += 1;
        }
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::camfit::PinholeView;
    use crate::edgefit::tests::draw;
    use crate::wireframe::project_wireframe;
    use geometry::Pose;
    use geometry::camera::Intrinsics;
    use geometry::polyhedron::Polyhedron;

    const W: usize = 200;
    const H: usize = 160;

    fn truth() -> PinholeView {
        let r = nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.2);
        PinholeView {
            intrinsics: Intrinsics::centred(300.0, W as u32, H as u32),
            camera_T_object: Pose::from_parts(nalgebra::Translation3::new(0.003, -0.002, 0.35), r),
        }
    }

    fn view_of(cam: &PinholeView, model: &Polyhedron) -> WireframeView {
        project_wireframe(model, &cam.intrinsics, &cam.camera_T_object, 8.0).unwrap()
    }

    #[test]
    fn the_true_wire_frame_is_accepted_and_a_shifted_one_is_not() {
        let model = Polyhedron::builtin("box").unwrap();
        let img = draw(&truth(), &model, W, H);
        let g = GrayView::new(W, H, &img).unwrap();
        let p = EvidenceParams::default();
        let at = measure(&view_of(&truth(), &model), &g, 10.0, &p);
        assert!(at.support > 0.95 && at.shifted < 0.05 && at.accepted(&p), "{at:?}");
        // 3 px to the side (1 cm at 0.35 m and 300 px... 0.0035 m): the vertical edges leave their peaks.
        let off = PinholeView {
            camera_T_object: Pose::translation(0.0035, 0.0035, 0.0) * truth().camera_T_object,
            ..truth()
        };
        let e = measure(&view_of(&off, &model), &g, 10.0, &p);
        assert!(e.support < 0.2 && !e.accepted(&p), "{e:?}");
    }

    /// A detected segment from `a` to `b` (its line through both, a clear edge).
    pub(crate) fn stroke(a: Point2, b: Point2) -> Segment {
        let d = (b - a).normalize();
        let n = [-d.y, d.x];
        Segment {
            p0: a,
            p1: b,
            normal: n,
            offset: n[0] * a.x + n[1] * a.y,
            rms: 0.1,
            contrast: 20.0,
            log_nfa: -5.0,
        }
    }

    #[test]
    fn strokes_inside_textured_faces_are_not_read_as_a_wrong_shape() {
        let (model, cam) = (Polyhedron::builtin("box").unwrap(), truth());
        let view = view_of(&cam, &model);
        let p = EvidenceParams::default();
        // The largest front face's image and its centroid.
        let v = model.vertices();
        let area = |q: &[Point2]| {
            (0..q.len()).map(|i| q[i].coords.perp(&q[(i + 1) % q.len()].coords)).sum::<f64>().abs() / 2.0
        };
        let face: Vec<Point2> = model
            .faces()
            .iter()
            .enumerate()
            .filter(|(f, face)| {
                (cam.camera_T_object.rotation * model.face_normal(*f))
                    .dot(&(cam.camera_T_object * v[face[0]]).coords)
                    < 0.0
            })
            .map(|(_, face)| face.iter().map(|&i| cam.project(&v[i]).unwrap()).collect::<Vec<_>>())
            .max_by(|a, b| area(a).total_cmp(&area(b)))
            .unwrap();
        let c = Point2::from(
            face.iter().fold(nalgebra::Vector2::zeros(), |a, q| a + q.coords) / face.len() as f64,
        );
        let size = crate::wireframe::object_px(&view);
        // A direction along no edge of the face.
        let e = (face[1] - face[0]).normalize() + (face[2] - face[1]).normalize();
        let (d, n) = (e.normalize(), nalgebra::Vector2::new(-e.y, e.x).normalize());
        let long = stroke(c - d * 0.11 * size, c + d * 0.11 * size);
        let short = |k: f64| stroke(c + n * k * size - d * 0.04 * size, c + n * k * size + d * 0.04 * size);
        // Alone, or with two short strokes, the long one is a straight edge across the face: unexplained.
        for segs in [vec![long], vec![long, short(0.06), short(-0.06)]] {
            assert!(!textured_faces(&model, &cam, &view, &segs, &p));
            assert_eq!(unexplained_segments(&model, &cam, &view, &segs, &p), (1, 0));
        }
        // With a third short stroke the face is textured: strokes of every length, no sign of a wrong shape.
        let segs = vec![long, short(0.06), short(-0.06), short(0.12)];
        assert!(textured_faces(&model, &cam, &view, &segs, &p));
        assert_eq!(unexplained_segments(&model, &cam, &view, &segs, &p), (0, 0));
        // Off (`textured_segments = 0`), the texture does not matter.
        let off = EvidenceParams { textured_segments: 0, ..p };
        assert_eq!(unexplained_segments(&model, &cam, &view, &segs, &off), (1, 0));
    }

    /// The log-likelihood ratio of two binomials, summed sample by sample (the independent check of
    /// [`edge_llr`]'s closed form).
    fn llr_by_samples(hits: usize, n: usize, p0: f64, q: f64) -> f64 {
        let p1 = q + (1.0 - q) * p0;
        (0..n).map(|i| if i < hits { (p1 / p0).ln() } else { ((1.0 - p1) / (1.0 - p0)).ln() }).sum()
    }

    #[test]
    fn an_edge_is_judged_against_its_own_clutter() {
        // Below the effective sample count the closed form is the binomial log-likelihood ratio.
        for (hits, n, p0, q) in [(9, 10, 0.05, 0.9), (2, 10, 0.3, 0.5), (0, 8, 0.1, 0.3), (5, 5, 0.6, 0.9)] {
            let want = llr_by_samples(hits, n, p0, q);
            assert!((edge_llr(hits, n, p0, q, 12.0) - want).abs() < 1e-9, "{hits}/{n} at {p0}");
        }
        // Beyond it the evidence is that of `n_eff` samples with the same hit rate: it does not grow with the
        // resolution.
        let (a, b) = (edge_llr(45, 50, 0.05, 0.9, 12.0), edge_llr(90, 100, 0.05, 0.9, 12.0));
        assert!((a - b).abs() < 1e-9 && (a - llr_by_samples(9, 10, 0.05, 0.9) * 1.2).abs() < 1e-9);
        // The same hits count less in texture (peaks everywhere) than beside calm surfaces.
        assert!(edge_llr(8, 10, 0.5, 0.9, 12.0) < 0.5 * edge_llr(8, 10, 0.05, 0.9, 12.0));
        // A missing edge between faces of one gray (the detection floor) weighs less than a missing edge the
        // face contrast predicts, and a long missing edge of either kind contradicts the hypothesis.
        let p = EvidenceParams::default();
        let (weak, strong) =
            (edge_llr(0, 40, 0.05, p.detection_floor, 12.0), edge_llr(0, 40, 0.05, 0.9, 12.0));
        assert!(strong < 4.0 * weak && weak < -p.max_edge_against, "{weak} {strong}");
        // A short one between like faces does not.
        assert!(edge_llr(0, 8, 0.05, p.detection_floor, 12.0) > -p.max_edge_against);
    }

    /// The binomial distribution's upper tail from Pascal's triangle (the independent check of
    /// [`binomial_tail`]).
    fn tail_by_pascal(n: usize, k: usize, p: f64) -> f64 {
        let mut row = vec![1.0f64];
        for _ in 0..n {
            let mut next = vec![1.0; row.len() + 1];
            for j in 1..row.len() {
                next[j] = row[j - 1] + row[j];
            }
            row = next;
        }
        (k..=n).map(|j| row[j] * p.powi(j as i32) * (1.0 - p).powi((n - j) as i32)).sum()
    }

    proptest::proptest! {
        #[test]
        fn the_binomial_tail_is_the_sum_of_the_binomial_probabilities(
            n in 1usize..30, k in 0usize..32, p in 0.001f64..0.999,
        ) {
            let (got, want) = (binomial_tail(n, k, p), if k > n { 0.0 } else { tail_by_pascal(n, k, p) });
            proptest::prop_assert!((got - want).abs() <= 1e-9 * want.max(1e-300) + 1e-14, "{got} {want}");
        }
    }

    #[test]
    fn peaks_on_a_line_are_evidence_and_scattered_ones_are_not() {
        // 12 hits on a line across the window (offset 0.3 px, tilted 0.01 px a pixel) against 12 spread
        // evenly over it: the first favour the edge, the second the clutter.
        let line: Vec<(f64, f64)> = (0..12).map(|i| (i as f64 * 3.0, 0.3 + 0.01 * i as f64 * 3.0)).collect();
        let scattered: Vec<(f64, f64)> =
            (0..12).map(|i| (i as f64 * 3.0, [-1.4, 1.3, -0.2, 0.9, -1.0, 0.5][i % 6])).collect();
        let (on, off) = (offset_llr(&line, 1.5, 0.3, 0.8, 12.0), offset_llr(&scattered, 1.5, 0.3, 0.8, 12.0));
        assert!(on > 10.0 && off < on / 4.0, "{on} {off}");
        // Without an edge share (the hits are what the null gives) there is no evidence either way.
        assert_eq!(offset_llr(&line, 1.5, 0.3, 0.0, 12.0), 0.0);
    }

    #[test]
    fn under_the_support_floor_only_edges_confirmed_against_their_own_nulls_pass() {
        let p = EvidenceParams::default();
        // Every edge part confirmed (each at least ln 40 nats against its null), 78% of the samples supported
        // where a correct camera is expected to show 95% (2 sd under it is over the fixed floor: that floor).
        let base = Evidence {
            support: 0.78,
            expected_support: 0.95,
            support_sd: 0.02,
            shifted: 0.05,
            weight: 100.0,
            samples: 100,
            llr: 150.0,
            significance: 60.0,
            least_significance: 5.0,
            ..Evidence::default()
        };
        assert_eq!(base.support_floor(&p), p.min_support);
        assert!(base.support < p.min_support && base.confirmed_by_the_null(&p) && base.accepted(&p));
        assert!(base.log_nfa(&p) < 0.0 && base.refusal(Some(0.9), 6, &p).is_none());
        // With 5 vertex matches the vertices do not fix the camera: refused, by that test.
        assert_eq!(base.refusal(Some(0.9), 5, &p), Some(Refusal::Vertices { got: 5, least: 6 }));
        // An unconfirmed edge part, a weak one, too little support or too little significance in all: the
        // null cannot decide, the fixed floor does (and refuses).
        for e in [
            Evidence { unconfirmed: 1, ..base },
            Evidence { weak: 1, ..base },
            Evidence { support: 0.65, ..base },
            Evidence { least_significance: 3.0, ..base },
            Evidence { significance: 10.0, ..base },
        ] {
            assert!(!e.edges_accepted(&p), "{e:?}");
            assert!(matches!(e.refusal(Some(0.9), 6, &p), Some(Refusal::Support { .. })), "{e:?}");
        }
        // Under the floor, an edge going on beyond the object is not allowed (at the floor one is).
        assert!(!Evidence { continued: 1, ..base }.accepted(&p));
        assert!(Evidence { continued: 1, support: 0.9, ..base }.accepted(&p));
    }

    /// A predicted silhouette edge along the column `u`, rows 20 to 140.
    fn vertical_edge(u: f64) -> crate::wireframe::ProjectedEdge {
        crate::wireframe::ProjectedEdge {
            a: 0,
            b: 1,
            s0: 0.0,
            s1: 1.0,
            p0: Point2::new(u, 20.0),
            p1: Point2::new(u, 140.0),
            silhouette: true,
            whole: [Point2::new(u, 20.0), Point2::new(u, 140.0)],
        }
    }

    #[test]
    fn a_weak_edge_beside_a_strong_one_is_found_on_a_thin_face() {
        // Table 60 | a face seen nearly edge-on, 4 px wide, 75 | a face 175: a 15-level edge 4 px from a 100-level
        // one, both predicted (vertical, at u = 49.5 and 53.5).
        let img: Vec<u8> = (0..W * H)
            .map(|i| match i % W {
                u if u < 50 => 60,
                u if u < 54 => 75,
                _ => 175,
            })
            .collect();
        let g = GrayView::new(W, H, &img).unwrap();
        let edge = vertical_edge;
        let p = EvidenceParams::default();
        let both = WireframeView { edges: vec![edge(49.5), edge(53.5)], vertices: vec![], outside: vec![] };
        let weak = WireframeView { edges: vec![edge(49.5)], vertices: vec![], outside: vec![] };
        // Alone, the weak edge's peaks are hidden by the strong one 4 px away; with the strong edge predicted
        // too, each is judged against its own half of the profile.
        let (eb, ew) = (measure(&both, &g, 2.0, &p), measure(&weak, &g, 2.0, &p));
        assert!(eb.support > 0.95, "{eb:?}");
        assert!(ew.support < 0.05, "{ew:?}");
    }

    /// Gray 100 up to u = 117, then a ramp of 18 levels over 6 px (the derivative stays at 3 levels per pixel,
    /// under a threshold of 10), 118 beyond; from each column `steps[i].0` on, the gray `steps[i].1` (sharp
    /// steps, in increasing columns past the ramp).
    fn blurred_ramp_then(steps: &[(usize, u8)]) -> Vec<u8> {
        (0..W * H)
            .map(|i| match i % W {
                u if u < 117 => 100,
                u if u < 123 => 100 + ((u - 117) * 18 / 6) as u8,
                u => steps.iter().rev().find(|s| u >= s.0).map_or(118, |s| s.1),
            })
            .collect()
    }

    #[test]
    fn an_edge_without_a_gray_step_is_missing_and_one_with_a_blurred_step_is_weak() {
        let img = blurred_ramp_then(&[]);
        let g = GrayView::new(W, H, &img).unwrap();
        let edge = vertical_edge;
        let p = EvidenceParams::default();
        let one = |u: f64| {
            measure(&WireframeView { edges: vec![edge(u)], vertices: vec![], outside: vec![] }, &g, 10.0, &p)
        };
        // Over the uniform gray: no peak and no step, the edge is missing.
        let flat = one(60.0);
        assert!(flat.worst_edge_llr < -p.max_edge_against && flat.against == 1 && flat.weak == 0, "{flat:?}");
        assert!(!flat.edges_accepted(&p));
        // On the ramp: no peak either, but the gray steps across it (1.8 thresholds): weak, no veto, and it
        // makes the hypothesis incomplete (the higher gradient floor, no continued or leaving edge allowed).
        let ramp = one(120.0);
        assert!(ramp.worst_edge.step > p.veto_contrast && ramp.worst_edge.hits == 0.0, "{ramp:?}");
        assert!(ramp.worst_edge_llr < -p.max_edge_against && ramp.against == 0 && ramp.weak == 1, "{ramp:?}");
        assert!(!ramp.complete());
        let leaning = Evidence { continued: 1, support: 0.9, ..ramp };
        assert!(!leaning.explains_the_image(&p) && Evidence { weak: 0, ..leaning }.explains_the_image(&p));
    }

    #[test]
    fn a_hypothesis_leaning_on_a_weak_edge_puts_the_rest_of_its_wire_frame_on_image_edges() {
        // The blurred ramp of the test above (a weak edge at u = 120), then three sharp steps of 40 levels at
        // u = 140.5, 160.5 and 180.5; the weak edge predicted second of the four.
        let img = blurred_ramp_then(&[(141, 160), (161, 200), (181, 240)]);
        let g = GrayView::new(W, H, &img).unwrap();
        let check = crate::matching::GradientCheck { image: g, threshold: 10.0 };
        let p = EvidenceParams::default();
        let edges =
            vec![vertical_edge(140.5), vertical_edge(120.0), vertical_edge(160.5), vertical_edge(180.5)];
        let view = WireframeView { edges, vertices: vec![], outside: vec![] };
        let mut e = measure(&view, &g, check.threshold, &p);
        assert!(e.weak == 1 && e.against == 0 && e.weak_parts == 0b10, "{e:?}");
        // The steps run the image's whole height, so each edge continues past its predicted ends; the test here
        // is the gradient test's alone.
        e.continued = 0;
        let rest = e.without_weak_parts(&view);
        let us: Vec<f64> = rest.edges.iter().map(|x| x.p0.x).collect();
        assert_eq!(us, [140.5, 160.5, 180.5]);
        // The whole wire frame: three of its four edges on image edges; the rest: all of them.
        let whole = crate::matching::gradient_support(&view, &check);
        let of_rest = crate::matching::gradient_support(&rest, &check);
        assert!((whole - 0.75).abs() < 0.02 && of_rest > 0.99, "{whole} {of_rest}");
        // Without the rest's figure the weak part is counted against the incomplete floor twice: refused.
        assert!(!e.gradient_ok(whole, &p));
        assert_eq!(e.refusal(Some(whole), 6, &p), Some(Refusal::Gradient { got: whole, least: 0.85 }));
        e.gradient_without_weak = Some(of_rest);
        assert!(e.gradient_ok(whole, &p) && e.refusal(Some(whole), 6, &p).is_none(), "{e:?}");
        // The rest under the incomplete floor, or the whole under the complete one: refused.
        assert!(!Evidence { gradient_without_weak: Some(0.84), ..e }.gradient_ok(whole, &p));
        assert_eq!(
            Evidence { gradient_without_weak: Some(0.84), ..e }.refusal(Some(whole), 6, &p),
            Some(Refusal::Gradient { got: 0.84, least: 0.85 })
        );
        assert!(!e.gradient_ok(0.69, &p));
        assert_eq!(e.refusal(Some(0.69), 6, &p), Some(Refusal::Gradient { got: 0.69, least: 0.7 }));
        // No weak part: the rest's figure is not the evidence's; a continued extension keeps the whole's floor.
        let strong = Evidence { weak: 0, weak_parts: 0, ..e };
        assert!(strong.gradient_ok(0.71, &p));
        assert!(!Evidence { continued: 1, ..strong }.gradient_ok(0.84, &p));
    }

    #[test]
    fn an_edge_predicted_beside_a_gray_step_is_missing_not_weak() {
        // A sharp step of 15 levels (1.5 thresholds) between the columns 121 and 122; the predicted edge at
        // 1.5 and 2.5 px beside it, where the image shows one gray: the readings 2.5 px either side reach the
        // step (the faces' contrast), the step is not where the model puts the edge.
        let img: Vec<u8> = (0..W * H).map(|i| if i % W < 122 { 100 } else { 115 }).collect();
        let g = GrayView::new(W, H, &img).unwrap();
        let p = EvidenceParams::default();
        for u in [120.0, 119.0] {
            let e = measure(
                &WireframeView { edges: vec![vertical_edge(u)], vertices: vec![], outside: vec![] },
                &g,
                10.0,
                &p,
            );
            assert!(e.worst_edge.contrast >= p.veto_contrast && e.worst_edge.step < p.veto_contrast, "{e:?}");
            assert!(e.worst_edge_llr < -p.max_edge_against && e.against == 1 && e.weak == 0, "{u}: {e:?}");
            assert!(!e.edges_accepted(&p));
        }
    }

    #[test]
    fn clutter_is_refused_and_a_low_contrast_edge_weighs_less_without_vetoing() {
        let model = Polyhedron::builtin("box").unwrap();
        let view = view_of(&truth(), &model);
        let p = EvidenceParams::default();
        // Clutter: 3 x 3 px blocks of pseudo-random gray.
        let mut img = vec![0u8; W * H];
        for (i, px) in img.iter_mut().enumerate() {
            let (u, v) = ((i % W) / 3, (i / W) / 3);
            let x = ((u as u32 * 7919 + v as u32 * 104729) ^ 0x9e37).wrapping_mul(2654435761);
            *px = (x >> 24) as u8;
        }
        let g = GrayView::new(W, H, &img).unwrap();
        let e = measure(&view, &g, 10.0, &p);
        assert!(!e.accepted(&p) && e.ratio() < 2.0, "{e:?}");
        // The object 200 on 60 against 66 on 60 (threshold 2: face contrast 6 over 4 x 2): the same support,
        // three quarters of the weight.
        let hi = draw(&truth(), &model, W, H);
        let lo: Vec<u8> = hi.iter().map(|&v| 60 + ((v as u32 - 60) * 6 / 140) as u8).collect();
        let (gh, gl) = (GrayView::new(W, H, &hi).unwrap(), GrayView::new(W, H, &lo).unwrap());
        let (eh, el) = (measure(&view, &gh, 2.0, &p), measure(&view, &gl, 2.0, &p));
        assert!(el.accepted(&p) && el.support > 0.95, "{el:?}");
        assert!(el.weight < 0.8 * eh.weight, "{} vs {}", el.weight, eh.weight);
    }
}
