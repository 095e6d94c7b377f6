//! A planned grasp `D = object_T_gripper`, its pre-grasp, and the planner's result.

use crate::collision::Table;
use crate::quality::Contact;
use geometry::Pose;
use std::collections::BTreeMap;

/// One planned grasp.
#[derive(Debug, Clone, PartialEq)]
pub struct Grasp {
    /// The gripper frame at the grasp, in the object frame (`D` of the paper).
    pub object_T_gripper: Pose,
    /// Ferrari–Canny ε (dimensionless: unit total normal force, torques divided by λ).
    pub epsilon: f64,
    /// The score (weights in `PlanOptions::weights`); 0 when the contacts leave the friction cones.
    pub score: f64,
    /// Distance between the pad surfaces at the grasp, metres.
    pub opening: f64,
    /// The two contacts (patches on the +y and −y faces).
    pub contacts: [Contact; 2],
    /// How far the pads can slide in the grasp plane and stay on their faces, metres.
    pub margin: f64,
    /// Distance from the centre of mass to the grasp axis, metres.
    pub com_distance: f64,
    /// Angle between the approach (gripper +z) and straight down onto the table, radians.
    pub approach_tilt: f64,
    /// The arm's joint solutions at the pre-grasp and the grasp, when an arm was given.
    pub joints: Option<ArmJoints>,
}

impl Grasp {
    /// The pre-grasp of this grasp: the gripper backed off by `standoff` (metres) along its approach
    /// (−z of the gripper), object frame. See [`Grasp::pre_grasp_of`].
    pub fn pre_grasp(&self, standoff: f64) -> Pose {
        Self::pre_grasp_of(&self.object_T_gripper, standoff)
    }

    /// The pre-grasp of any gripper pose `a_T_gripper` (in any frame `a`): `a_T_gripper · Tz(−standoff)`, the
    /// pose the servoing reaches first, from which the gripper moves straight along its +z onto the grasp.
    pub fn pre_grasp_of(a_T_gripper: &Pose, standoff: f64) -> Pose {
        a_T_gripper * Pose::translation(0.0, 0.0, -standoff)
    }
}

/// Joint solutions of a reachable grasp (rad, each in (−π, π]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ArmJoints {
    /// At the pre-grasp (backed off along the approach by the standoff).
    pub pregrasp: [f64; 6],
    /// At the grasp.
    pub grasp: [f64; 6],
}

/// The planner's result.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspPlan {
    /// Feasible grasps, best score first (empty when none is feasible).
    pub grasps: Vec<Grasp>,
    /// Why candidates were dropped: reason ([`crate::reject::Reject::name`]) → count (regions or face pairs for
    /// region- and pair-level reasons, samples otherwise).
    pub rejected: BTreeMap<&'static str, usize>,
    /// Filters that were not applied and why.
    pub skipped_filters: Vec<String>,
    /// Number of (centre, angle) samples examined.
    pub samples: usize,
    /// Number of ε evaluations made (hull computations; samples with identical patches share one).
    pub epsilon_evaluations: usize,
    /// Candidates that passed the geometric tests but were not put through the caller's filters and ε because
    /// enough better ones had been found (0 when no grasp is returned: then every candidate was examined).
    pub unexamined: usize,
    /// The table used (object frame).
    pub table: Table,
}

/// A grasp that passed the geometric tests, before ε: its score without the ε term.
#[derive(Debug, Clone)]
pub(crate) struct Candidate {
    /// The grasp (ε and score still 0).
    pub grasp: Grasp,
    /// The secondary criteria's part of the score.
    pub pre_score: f64,
    /// The contact regions of the +y and −y pads.
    pub regions: [usize; 2],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pre_grasp_backs_off_along_the_approach() {
        let r = nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.5, 1.1);
        let d = Pose::from_parts(nalgebra::Translation3::new(0.1, -0.2, 0.3), r);
        let pre = Grasp::pre_grasp_of(&d, 0.1);
        let approach = d.rotation * geometry::Vec3::z();
        assert!((pre.translation.vector - (d.translation.vector - approach * 0.1)).norm() < 1e-15);
        assert!(pre.rotation.angle_to(&d.rotation) < 1e-15);
    }
}
