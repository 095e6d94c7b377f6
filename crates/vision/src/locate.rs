//! Object localization from one image, one call: segments, junctions, network, the object's component,
//! matching against the model's predicted wire frame, `M`.

use crate::junctions::{Junction, JunctionError, JunctionParams, find_junctions};
use crate::matching::{ImagePoint, Localization, MatchError, MatchParams, match_model_seeded};
use crate::network::{Network, NodeKind};
use crate::segments::{GrayView, Segment, SegmentDetector, SegmentError, SegmentParams};
use crate::wireframe::project_wireframe;
use geometry::Pose;
use geometry::camera::Intrinsics;
use geometry::polyhedron::Polyhedron;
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
    /// The verified localization.
    pub localization: Localization,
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
    /// No component of the network looks like the object.
    #[error("no network component in the image")]
    NoComponent,
    /// The matching found nothing it could verify.
    #[error("{0}")]
    Matching(#[from] MatchError),
}

/// Localizes `model` in `image` from a rough camera guess (intrinsics and `camera_T_object`).
pub fn locate(
    image: &GrayView<'_>,
    model: &Polyhedron,
    intrinsics_guess: &Intrinsics,
    camera_T_object_guess: &Pose,
    params: &LocateParams,
) -> Result<Located, LocateError> {
    let mut det = SegmentDetector::new(params.segments)?;
    let segments = det.detect(image);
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
    let all: Vec<ImagePoint> =
        junctions.iter().map(|j| ImagePoint { position: j.position, kind: j.kind }).collect();
    let mut first_err = None;
    for &c in order.iter().take(tried) {
        let pts: Vec<ImagePoint> = network.components[c]
            .nodes
            .iter()
            .filter_map(|&n| match network.nodes[n].kind {
                NodeKind::Junction(j) => {
                    Some(ImagePoint { position: junctions[j].position, kind: junctions[j].kind })
                }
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
            size,
            &params.matching,
        ) {
            Ok(localization) => {
                return Ok(Located { segments, junctions, network, component: c, localization });
            }
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    }
    Err(LocateError::Matching(
        first_err.unwrap_or(MatchError::NoHypothesis { need: params.matching.min_seed_matches }),
    ))
}
