//! The planner's settings: friction, sampling, clearances, the table and the caller's filters.

use crate::collision::Table;
use crate::error::PlanError;
use crate::reach::ArmView;
use crate::visibility::CameraView;
use geometry::Pose;

/// Weights of the score `w_ε ε + w_m min(1, margin/half pad) − w_c d(COM, axis)/λ − w_t tilt/π`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    /// Weight of the Ferrari–Canny ε.
    pub epsilon: f64,
    /// Weight of the positioning margin (how far the pads can slide and stay on the faces).
    pub margin: f64,
    /// Weight of the centre of mass's distance to the grasp axis (divided by λ).
    pub com_distance: f64,
    /// Weight of the approach tilt from straight down (radians divided by π).
    pub approach_tilt: f64,
}

impl Default for Weights {
    fn default() -> Self {
        Self { epsilon: 1.0, margin: 0.05, com_distance: 0.2, approach_tilt: 0.05 }
    }
}

/// A reachability test of a grasp pose `object_T_gripper` (e.g. inverse kinematics within joint limits).
pub type Reachability<'a> = &'a dyn Fn(&Pose) -> bool;

/// Planner settings (lengths in metres, angles in radians).
#[derive(Clone)]
pub struct PlanOptions<'a> {
    /// Coulomb friction coefficient μ at the pads.
    pub friction: f64,
    /// Edges of each friction pyramid.
    pub pyramid_edges: usize,
    /// Approach angles ψ sampled about the grasp axis, evenly over a full turn.
    pub approach_angles: usize,
    /// Spacing of the contact-centre grid on the overlap.
    pub centre_spacing: f64,
    /// Largest number of contact centres per face pair (the spacing grows to respect it).
    pub max_centres_per_pair: usize,
    /// How many times a face pair without any candidate is sampled again on a grid twice as fine (with four
    /// times `max_centres_per_pair`).
    pub refinements: usize,
    /// Distance travelled along the approach before the grasp pose (collision-checked).
    pub standoff: f64,
    /// Clearance between each open pad and its face before closing.
    pub approach_clearance: f64,
    /// Smallest height of any gripper part above the table.
    pub table_margin: f64,
    /// Smallest distance between the object and any gripper part other than the pads (collision boxes are grown
    /// by it), so that touching contacts are rejected whatever the rounding.
    pub object_clearance: f64,
    /// The table (object frame); `None`: the object rests on [`geometry::polyhedron::Polyhedron::lowest_face`].
    pub table: Option<Table>,
    /// The fixed camera for the mark-visibility filter; `None` skips the filter.
    pub camera: Option<CameraView>,
    /// A custom reachability predicate on `object_T_gripper`, applied before the other filters; `None`: none.
    pub reachable: Option<Reachability<'a>>,
    /// The arm for the reachability filter (inverse kinematics of the pre-grasp, backed off by `standoff`, and
    /// of the grasp, within joint limits, away from singularities); `None` skips the filter.
    pub arm: Option<ArmView>,
    /// How many feasible candidates (best by the secondary criteria) get an ε evaluation.
    pub max_epsilon_evaluations: usize,
    /// How many grasps to return.
    pub max_grasps: usize,
    /// Score weights.
    pub weights: Weights,
}

impl Default for PlanOptions<'_> {
    fn default() -> Self {
        Self {
            friction: 0.5,
            pyramid_edges: 8,
            approach_angles: 12,
            centre_spacing: 0.005,
            max_centres_per_pair: 16,
            refinements: 2,
            standoff: 0.1,
            approach_clearance: 0.01,
            table_margin: 0.002,
            object_clearance: 0.0005,
            table: None,
            camera: None,
            reachable: None,
            arm: None,
            max_epsilon_evaluations: 10,
            max_grasps: 10,
            weights: Weights::default(),
        }
    }
}

impl PlanOptions<'_> {
    /// Checks every field (finite, in range); the error names the field.
    pub(crate) fn validate(&self) -> Result<(), PlanError> {
        let bad =
            |field: &'static str, what: &str| Err(PlanError::InvalidOptions { field, what: what.into() });
        if !(self.friction.is_finite() && self.friction > 0.0) {
            return bad("friction", "must be a positive finite number");
        }
        if self.pyramid_edges < 3 {
            return bad("pyramid_edges", "must be at least 3");
        }
        if self.refinements > 4 {
            return bad("refinements", "at most 4 (each multiplies the centres by 4)");
        }
        if self.approach_angles == 0 || self.max_centres_per_pair == 0 || self.max_grasps == 0 {
            return bad("approach_angles", "sample counts must be positive");
        }
        for (f, v) in [
            ("centre_spacing", self.centre_spacing),
            ("standoff", self.standoff),
            ("approach_clearance", self.approach_clearance),
            ("table_margin", self.table_margin),
            ("object_clearance", self.object_clearance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, "must be a finite length >= 0");
            }
        }
        if self.centre_spacing <= 0.0 {
            return bad("centre_spacing", "must be positive");
        }
        if let Some(t) = &self.table
            && !((t.normal.norm() - 1.0).abs() < 1e-9 && t.offset.is_finite())
        {
            return bad("table", "the normal must be a unit vector and the offset finite");
        }
        if let Some(a) = &self.arm {
            a.validate().map_err(|what| PlanError::InvalidOptions { field: "arm", what: what.into() })?;
        }
        if let Some(c) = &self.camera {
            c.intrinsics.validate().map_err(|e| PlanError::InvalidOptions {
                field: "camera",
                what: format!("intrinsics: {e}"),
            })?;
            if !(c.min_mark_separation.is_finite() && c.border_margin.is_finite()) {
                return bad("camera", "the mark separation and border margin must be finite");
            }
        }
        Ok(())
    }
}
