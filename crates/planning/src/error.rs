//! Why planning cannot start: bad options, a bad gripper, or an object model the planner refuses.

use crate::gripper::GripperError;

/// Why planning cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// An option has an impossible value.
    #[error("plan option `{field}`: {what}")]
    InvalidOptions {
        /// The option's name.
        field: &'static str,
        /// What is wrong.
        what: String,
    },
    /// The gripper description is inconsistent.
    #[error(transparent)]
    Gripper(#[from] GripperError),
    /// No table was given and no face of the object can rest on one (no face plane supports the solid).
    #[error("no face of the object can rest on a table; give the table plane explicitly")]
    NoRestingFace,
    /// The model has more faces than the planner accepts.
    #[error(
        "the model has {faces} faces; the planner accepts at most {max} (merge coplanar faces or simplify)"
    )]
    TooManyFaces {
        /// Number of faces of the model.
        faces: usize,
        /// The largest number accepted (`MAX_FACES` of the model module).
        max: usize,
    },
    /// A vertex belongs to no face: it would change the centre of mass's torque scale λ (and hence ε).
    #[error("vertex {vertex} belongs to no face; remove it from the model")]
    UnreferencedVertex {
        /// The first such vertex.
        vertex: usize,
    },
    /// The faces form more than one closed solid (not connected by edges): one object per model.
    #[error(
        "the model is {solids} disjoint solids (face {first_face} starts the second); give one object per model"
    )]
    DisjointSolids {
        /// Number of solids (edge-connected closed surfaces enclosing a positive volume).
        solids: usize,
        /// The smallest face index of the second solid.
        first_face: usize,
    },
}

impl PlanError {
    /// Whether the error is about the object model (rather than the options or the gripper).
    pub fn is_model_error(&self) -> bool {
        matches!(
            self,
            PlanError::NoRestingFace
                | PlanError::TooManyFaces { .. }
                | PlanError::UnreferencedVertex { .. }
                | PlanError::DisjointSolids { .. }
        )
    }
}
