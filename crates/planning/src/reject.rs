//! Why a candidate grasp is dropped: one typed reason per test of the planner, counted in
//! `GraspPlan::rejected` under its [`Reject::name`].

use std::collections::BTreeMap;

/// The test a face pair, a region or a sample failed (in the order the planner applies them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Reject {
    /// A contact region smaller than one pad (per region): no pad fits on it.
    FaceTooSmall,
    /// The outward normals are farther from opposite than the friction cone allows (per face pair).
    FrictionCone,
    /// The faces, projected along the closing axis, overlap by less than one pad (per face pair).
    OverlapTooSmall,
    /// A pad footprint leaves its face (per sample).
    PadOffFace,
    /// A face lies on the wrong side of the other (per sample).
    FacesNotOpposed,
    /// The pads cannot be flush with both faces within their compliance (per sample).
    PadNotFlush,
    /// The separation of the faces is outside the jaw range (per sample; per face pair when the two regions
    /// are farther apart than the jaws open).
    JawRange,
    /// A gripper part comes below the table plus its margin (per sample).
    CollisionTable,
    /// A gripper part touches the object along the approach or the closing (per sample).
    CollisionObject,
    /// The caller's predicate or the arm's inverse kinematics rejects the pose.
    Unreachable,
    /// The arm is near a singularity at the grasp or the pre-grasp.
    NearSingular,
    /// An arm joint is below the table.
    ArmBelowTable,
    /// A mark is hidden, outside the image or too close to another at the grasp or the pre-grasp.
    MarksNotVisible,
    /// The Ferrari–Canny ε is 0.
    NoForceClosure,
}

impl Reject {
    /// The key under which the reason is counted (snake case, as in the JSON report).
    pub fn name(self) -> &'static str {
        match self {
            Reject::FaceTooSmall => "face_too_small",
            Reject::FrictionCone => "friction_cone",
            Reject::OverlapTooSmall => "overlap_too_small",
            Reject::PadOffFace => "pad_off_face",
            Reject::FacesNotOpposed => "faces_not_opposed",
            Reject::PadNotFlush => "pad_not_flush",
            Reject::JawRange => "jaw_range",
            Reject::CollisionTable => "collision_table",
            Reject::CollisionObject => "collision_object",
            Reject::Unreachable => "unreachable",
            Reject::NearSingular => "near_singular",
            Reject::ArmBelowTable => "arm_below_table",
            Reject::MarksNotVisible => "marks_not_visible",
            Reject::NoForceClosure => "no_force_closure",
        }
    }
}

/// Counts of rejections by reason.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Rejections(BTreeMap<&'static str, usize>);

impl Rejections {
    /// Counts one rejection.
    pub(crate) fn add(&mut self, reason: Reject) {
        self.add_many(reason, 1);
    }

    /// Counts `n` rejections (nothing when `n` is 0).
    pub(crate) fn add_many(&mut self, reason: Reject, n: usize) {
        if n > 0 {
            *self.0.entry(reason.name()).or_insert(0) += n;
        }
    }

    /// The counts by name.
    pub(crate) fn into_map(self) -> BTreeMap<&'static str, usize> {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_distinct_snake_case_and_counts_add_up() {
        let all = [
            Reject::FaceTooSmall,
            Reject::FrictionCone,
            Reject::OverlapTooSmall,
            Reject::PadOffFace,
            Reject::FacesNotOpposed,
            Reject::PadNotFlush,
            Reject::JawRange,
            Reject::CollisionTable,
            Reject::CollisionObject,
            Reject::Unreachable,
            Reject::NearSingular,
            Reject::ArmBelowTable,
            Reject::MarksNotVisible,
            Reject::NoForceClosure,
        ];
        let names: std::collections::BTreeSet<_> = all.iter().map(|r| r.name()).collect();
        assert_eq!(names.len(), all.len());
        assert!(names.iter().all(|n| n.chars().all(|c| c.is_ascii_lowercase() || c == '_')));
        let mut r = Rejections::default();
        r.add(Reject::JawRange);
        r.add_many(Reject::JawRange, 3);
        r.add_many(Reject::PadOffFace, 0);
        assert_eq!(r.into_map().into_iter().collect::<Vec<_>>(), vec![("jaw_range", 4)]);
    }
}
