//! Why the grasp loop stopped without converging.

use servo::{Intrusion, StepError, TrackError};

/// Why the controller stopped (typed; [`StopReason::name`] gives the short name reports use).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopReason {
    /// The servo step stopped (error growing, a measured mark at the border, depth, retreat, its budget,
    /// pose lost, a non-finite measurement).
    Servo(servo::StopReason),
    /// The first image does not show 4 alike marks.
    MarksNotFound,
    /// The 4 marks found cannot be labelled (no plausible pose for any assignment).
    MarksNotLabelled,
    /// A mark stayed missing for more frames in a row than the loss policy allows.
    MarksLost {
        /// Frames in a row with a mark missing.
        frames: u32,
    },
    /// A missing mark's predicted position is outside the image: it has left the view.
    MarkPredictedOutside {
        /// Index of the mark (0-based).
        mark: usize,
    },
    /// The frame budget is spent (frames commanded, across phases).
    FrameBudget,
    /// No pose could be estimated from the first measured marks.
    NoInitialPose(TrackError),
    /// The twist's motion, then the stop, would enter the keep-out (below the table, or into the object
    /// outside the approach corridor, or past the grasp along it).
    KeepOut(Intrusion),
    /// The supervised step refused its input (a time stamp, the state or a parameter).
    Refused(StepError),
}

impl StopReason {
    /// A short name (`marks_lost`, `error_growing`, …) for reports.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Servo(r) => r.name(),
            Self::MarksNotFound => "marks_not_found",
            Self::MarksNotLabelled => "marks_not_labelled",
            Self::MarksLost { .. } => "marks_lost",
            Self::MarkPredictedOutside { .. } => "mark_left_image",
            Self::FrameBudget => "iteration_budget",
            Self::NoInitialPose(_) => "no_initial_pose",
            Self::KeepOut(_) => "keep_out",
            Self::Refused(_) => "refused",
        }
    }
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoInitialPose(e) => write!(f, "no pose at the start: {e}"),
            Self::KeepOut(i) => write!(f, "keep-out: {i:?}"),
            Self::Refused(e) => write!(f, "refused: {e}"),
            other => f.write_str(other.name()),
        }
    }
}

/// As JSON: an object with `reason` (the short name) and the reason's fields (the servo's reasons as
/// `servo::StopReason` writes them).
impl serde::Serialize for StopReason {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        if let Self::Servo(r) = self {
            return r.serialize(s);
        }
        let mut m = s.serialize_map(None)?;
        m.serialize_entry("reason", self.name())?;
        match self {
            Self::MarksLost { frames } => m.serialize_entry("frames", frames)?,
            Self::MarkPredictedOutside { mark } => m.serialize_entry("mark", mark)?,
            Self::NoInitialPose(e) => m.serialize_entry("detail", &e.to_string())?,
            Self::KeepOut(i) => m.serialize_entry("intrusion", i)?,
            Self::Refused(e) => m.serialize_entry("detail", &e.to_string())?,
            _ => {}
        }
        m.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_json_agree() {
        let r = StopReason::MarksLost { frames: 26 };
        let v = serde_json::to_value(r).unwrap();
        assert_eq!(v["reason"], "marks_lost");
        assert_eq!(v["frames"], 26);
        let s = StopReason::Servo(servo::StopReason::MarkLeftImage { mark: 2 });
        let v = serde_json::to_value(s).unwrap();
        assert_eq!(v["reason"], s.name());
        assert_eq!(v["mark"], 2);
        assert_eq!(StopReason::FrameBudget.name(), "iteration_budget");
    }
}
