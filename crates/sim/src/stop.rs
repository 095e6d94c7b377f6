//! Why a simulated run ended without a grasp, typed: the cell's own stop reason, or what the simulated cell
//! saw around it (a mark behind the camera, the arm at a joint limit, the fingers closing on nothing).
//! [`RunStop::name`] is the short name of `report.json`'s `stop_reason`.

/// Why a simulated run stopped without a grasp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RunStop {
    /// The cell's controller stopped.
    Cell(cell::StopReason),
    /// A true mark is behind the camera.
    MarkBehindCamera,
    /// The rendered frame could not be made (no marks to hand the controller).
    MarksNotFound,
    /// The true arm left its joint limits.
    JointLimit,
    /// After convergence the closing fingers found no grasp.
    Fingers(FingerStop),
}

/// Why closing the fingers at the reached pose gave no grasp.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FingerStop {
    /// A finger already touches the object with the jaws fully open.
    ObjectWiderThanOpening,
    /// The jaws closed completely without touching the object.
    NothingBetweenFingers,
}

impl RunStop {
    /// The short name (`joint_limit`, `marks_lost`, …) of the report's `stop_reason`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Cell(r) => r.name(),
            Self::MarkBehindCamera => "mark_behind_camera",
            Self::MarksNotFound => "marks_not_found",
            Self::JointLimit => "joint_limit",
            Self::Fingers(FingerStop::ObjectWiderThanOpening) => "object_wider_than_opening",
            Self::Fingers(FingerStop::NothingBetweenFingers) => "nothing_between_fingers",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_the_reports_and_distinct() {
        let all = [
            RunStop::Cell(cell::StopReason::FrameBudget),
            RunStop::MarkBehindCamera,
            RunStop::MarksNotFound,
            RunStop::JointLimit,
            RunStop::Fingers(FingerStop::ObjectWiderThanOpening),
            RunStop::Fingers(FingerStop::NothingBetweenFingers),
        ];
        let names: std::collections::BTreeSet<&str> = all.iter().map(RunStop::name).collect();
        assert_eq!(names.len(), all.len());
        assert_eq!(all[0].name(), "iteration_budget");
        assert_eq!(all[5].name(), "nothing_between_fingers");
    }
}
