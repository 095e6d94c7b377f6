//! The guess search's hypotheses for one image, each with what its verification said: the diagnostics shared
//! by the `locate_independent` and `locate_real` examples.

use geometry::polyhedron::Polyhedron;
use vision::camfit::PinholeView;
use vision::guess_search::{Checked, GuessInput, GuessSearch, check_hypotheses};
use vision::locate::LocateParams;
use vision::matching::{GradientCheck, ImagePoint};
use vision::segments::{GrayView, Segment, SegmentDetector};

/// What the localization's front end found in one image.
pub struct FrontEnd<'a> {
    /// The detected segments.
    pub segments: Vec<Segment>,
    /// The junctions, as the matching takes them.
    pub junctions: Vec<ImagePoint>,
    /// The image with the segment detector's gradient threshold.
    pub gradient: GradientCheck<'a>,
}

impl<'a> FrontEnd<'a> {
    /// Segments and junctions of `view` with `params`.
    pub fn detect(view: &GrayView<'a>, params: &LocateParams) -> Self {
        let mut det = SegmentDetector::new(params.segments).unwrap();
        let segments = det.detect(view);
        let gradient = GradientCheck { image: *view, threshold: det.last_threshold() };
        let junctions = vision::junctions::find_junctions(&segments, &params.junctions).unwrap_or_default();
        let junctions = junctions.iter().map(ImagePoint::from).collect();
        Self { segments, junctions, gradient }
    }

    /// Every refined hypothesis of the guess search for `model` from `guess`, verified.
    pub fn hypotheses(&self, model: &Polyhedron, guess: &PinholeView, params: &LocateParams) -> Vec<Checked> {
        check_hypotheses(&GuessInput {
            model,
            guess,
            junctions: &self.junctions,
            segments: &self.segments,
            gradient: &self.gradient,
            params: &params.matching,
            search: &GuessSearch::default(),
        })
    }
}

/// What the verification said of `c`: the tests that refused it and its evidence's figures under `p` (the
/// evidence's tuning in force: its support floor is `p`'s), on one line.
pub fn verdict(c: &Checked, p: &vision::evidence::EvidenceParams) -> String {
    let ev = c.evidence.unwrap_or_default();
    format!(
        "refused by [{}]; support {:.2} (floor {:.2}) ratio {:.1} contradicted {} continued {}/{} unexplained {} leaving {} \
         gradient {:.2} matches {} + {} llr {:.1} worst {:.1} against {} offsets {:.1} unconfirmed {} least {:.1}",
        refused_by(c).join(", "),
        ev.support,
        ev.support_floor(p),
        ev.ratio(),
        ev.contradicted,
        ev.continued,
        ev.extensions,
        ev.unexplained,
        ev.leaving,
        c.gradient_support.unwrap_or(0.0),
        c.vertex_matches,
        c.correspondences - c.vertex_matches,
        ev.llr,
        ev.worst_edge_llr,
        ev.against,
        ev.offset_llr,
        ev.unconfirmed,
        ev.least_significance,
    )
}

/// The tests that refused `c`, by name (empty: accepted).
fn refused_by(c: &Checked) -> Vec<String> {
    let mut why = Vec::new();
    if let Err(e) = &c.gate {
        why.push(format!("gate: {e}"));
    }
    for (ok, name) in
        [(c.focal_ok, "focal range"), (c.evidence_ok, "evidence"), (c.rms_ok, "rms"), (c.counts_ok, "counts")]
    {
        if !ok {
            why.push(name.to_string());
        }
    }
    why
}
