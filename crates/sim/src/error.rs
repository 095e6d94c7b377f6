//! Why a scenario cannot be simulated: a bad scenario (exit 2 in the CLI) or geometry that cannot be
//! realised (exit 3), each with a typed reason that keeps its cause as the error's source.

use crate::render::RenderError;
use cell::{AcquireError, CellError, GoalError};
use estimation::alignment::AlignError;
use estimation::handeye::HandEyeError;
use estimation::pose::PoseError;
use planning::PlanError;
use robot::ArmError;
use servo::TrackError;
use vision::locate::LocateError;
use vision::marks::MarkError;
use vision::segments::SegmentError;

/// Reasons a scenario cannot be simulated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A value of the scenario is invalid.
    #[error(transparent)]
    BadScenario(#[from] BadScenario),
    /// The scenario's geometry cannot be realised (unreachable pose, marks out of view at the start).
    #[error(transparent)]
    Infeasible(#[from] Infeasible),
}

/// A scenario the simulator refuses: the message names the key when it is one value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BadScenario {
    /// A value fails the scenario's checks (the message names the key and the accepted range).
    #[error("{0}")]
    Invalid(String),
    /// The planner refuses the object model.
    #[error("object: {0}")]
    ObjectModel(#[source] PlanError),
    /// The planner refuses its options or the gripper.
    #[error("grasp planning: {0}")]
    Planner(#[source] PlanError),
    /// The mark detector of the rendered camera refuses its parameters.
    #[error("rendered camera: {0}")]
    MarkDetector(#[source] MarkError),
    /// A noise level is not a valid standard deviation.
    #[error("{0}")]
    Noise(#[source] rand_distr::NormalError),
    /// The cell's controller refuses the scenario's servo, mark or camera settings.
    #[error("{0}")]
    Controller(#[source] CellError),
    /// A frame of the scene cannot be rendered.
    #[error("{0}")]
    Render(#[source] RenderError),
}

/// Why a scenario's geometry cannot be realised.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Infeasible {
    /// No joint solution for the pre-grasp from the seed joints.
    #[error("the pre-grasp is not reachable: {0}")]
    PreGraspUnreachable(#[source] ArmError),
    /// No joint solution for the grasp from the pre-grasp's.
    #[error("the grasp is not reachable: {0}")]
    GraspUnreachable(#[source] ArmError),
    /// The scenario's start joints are outside the arm's limits.
    #[error("start.joints_deg: {0}")]
    StartJoints(#[source] ArmError),
    /// No start pose satisfies the start's constraints (the last draw's reason).
    #[error("start: {0}")]
    Start(#[source] StartRejected),
    /// The simulated hand-eye calibration failed.
    #[error("hand-eye calibration: {0}")]
    Calibration(#[source] Box<CalibrationError>),
    /// A mark is behind the camera at the pre-grasp or the grasp.
    #[error("a mark is behind the camera at the goal")]
    MarkBehindAtGoal,
    /// A mark is outside the image (less 5 px) at the pre-grasp or the grasp.
    #[error("a mark is outside the image at the goal")]
    MarkOutsideAtGoal,
    /// The first rendered frame cannot be rendered.
    #[error("the first rendered frame: {0}")]
    FirstFrameRender(#[source] ObserveError),
    /// The marks cannot be found and labelled in the first rendered frame.
    #[error("the first rendered frame: {0}")]
    FirstFrameMarks(#[source] AcquireError),
    /// The alignment of the object's points gives no goal image.
    #[error("alignment: {0}")]
    Alignment(#[source] AlignError),
    /// The localization frame cannot be rendered.
    #[error("localization: cannot render the first frame: {0}")]
    LocalizationRender(#[source] RenderError),
    /// The localization frame is not a valid gray image.
    #[error("localization: {0}")]
    LocalizationImage(#[source] SegmentError),
    /// The object was not localized in its frame.
    #[error("localization failed: {0}")]
    LocalizationFailed(#[source] LocateError),
    /// The goal images give no goal (pose) for the controller.
    #[error("{0}")]
    Goal(#[source] GoalError),
    /// The planner found no feasible grasp; the counts of its rejection reasons.
    #[error("grasp planning found no feasible grasp ({})", counts(.rejected))]
    NoGrasp {
        /// Rejections by reason name.
        rejected: Vec<(&'static str, usize)>,
    },
    /// No pose could be estimated from the marks in the first frame.
    #[error("no pose at the start: {0}")]
    NoInitialPose(#[source] TrackError),
    /// The arm model gives no joint velocities for the commanded twist.
    #[error("arm: {0}")]
    Arm(#[source] ArmError),
    /// A batch trial found no feasible perturbation of its scenario in `max_draws` draws.
    #[error("trial {index}: no feasible draw in {max_draws}: {last}")]
    NoFeasibleDraw {
        /// The trial's index.
        index: u64,
        /// Draws tried.
        max_draws: u32,
        /// The last draw's reason.
        #[source]
        last: Box<Infeasible>,
    },
}

impl Infeasible {
    /// Whether the object's localization failed (the CLI's `run` prints these without the scenario prefix).
    pub fn is_localization(&self) -> bool {
        matches!(self, Self::LocalizationRender(_) | Self::LocalizationImage(_) | Self::LocalizationFailed(_))
    }
}

/// Why a drawn start pose was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StartRejected {
    /// No joint solution for the start pose from the pre-grasp's.
    #[error("the start pose is not reachable ({0})")]
    Unreachable(#[source] ArmError),
    /// A mark is behind the camera.
    #[error("a mark is behind the camera at the start")]
    MarkBehind,
    /// A mark is outside the image less 5 px (the marks' pixels, rounded).
    #[error("a mark is outside the image at the start ({0:?})")]
    MarkOutside([(f64, f64); 4]),
    /// The gripper collides with the object or the table.
    #[error("the gripper collides at the start")]
    Collides,
}

/// Reasons a calibration run fails.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// The scenario cannot be simulated.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// An option is out of range (the message names it).
    #[error("{0}")]
    BadOptions(#[source] BadCalibrationOption),
    /// Not enough stations could be found that are reachable and show all marks.
    #[error("only {found} of {wanted} stations are reachable with all marks in view")]
    TooFewStations {
        /// Stations found.
        found: usize,
        /// Stations wanted.
        wanted: usize,
    },
    /// The marks could not be detected or the pose not estimated at a station.
    #[error("station {station}: {cause}")]
    Observation {
        /// The station index.
        station: usize,
        /// What failed.
        #[source]
        cause: StationFailure,
    },
    /// The hand-eye calibration failed.
    #[error("hand-eye calibration: {0}")]
    HandEye(#[source] HandEyeError),
    /// The intrinsics could not be estimated from the stations' motion.
    #[error("intrinsics from motion: {0}")]
    Intrinsics(#[source] estimation::handeye::selfcal::SelfCalError),
}

/// A calibration option out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BadCalibrationOption {
    /// Fewer than 3 stations.
    #[error("stations: need at least 3, got {0}")]
    TooFewStations(usize),
    /// More than 1000 stations.
    #[error("stations: at most 1000, got {0}")]
    TooManyStations(usize),
    /// The pixel noise is negative or not finite.
    #[error("pixel_noise_px: must be finite and >= 0")]
    PixelNoise,
    /// The rotation range is not `0 <= min <= max < 180` degrees.
    #[error("rotation_range_deg: need 0 <= min <= max < 180")]
    RotationRange,
    /// The largest translation is negative or not finite.
    #[error("max_translation_m: must be finite and >= 0")]
    MaxTranslation,
    /// The pixel noise is not a valid standard deviation.
    #[error("{0}")]
    Noise(#[source] rand_distr::NormalError),
    /// The mark detector refuses its parameters.
    #[error("{0}")]
    Detector(#[source] MarkError),
}

/// Why a station could not be observed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StationFailure {
    /// Its frame cannot be rendered.
    #[error("{0}")]
    Render(#[source] RenderError),
    /// The marks cannot be found or labelled in its frame.
    #[error("{0}")]
    Marks(#[source] MarkError),
    /// No pose of the target from its marks.
    #[error("{0}")]
    Pose(#[source] PoseError),
}

/// Why a frame could not be rendered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObserveError {
    /// The frame could not be rendered.
    #[error("cannot render the frame: {0}")]
    Render(#[source] RenderError),
}

/// `reason: count, …` of a planner's rejections.
fn counts(rejected: &[(&'static str, usize)]) -> String {
    let parts: Vec<String> = rejected.iter().map(|(k, v)| format!("{k}: {v}")).collect();
    parts.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    #[test]
    fn messages_read_as_before_and_keep_their_source() {
        let arm = ArmError::Invalid("singular damped system");
        let e = SimError::from(Infeasible::PreGraspUnreachable(arm.clone()));
        assert_eq!(e.to_string(), format!("the pre-grasp is not reachable: {arm}"));
        assert_eq!(e.source().map(|s| s.to_string()), Some(arm.to_string()));
        let draw = Infeasible::NoFeasibleDraw {
            index: 3,
            max_draws: 20,
            last: Box::new(Infeasible::Start(StartRejected::MarkOutside([(1.0, 2.0); 4]))),
        };
        assert_eq!(
            draw.to_string(),
            "trial 3: no feasible draw in 20: start: a mark is outside the image at the start ([(1.0, 2.0), \
             (1.0, 2.0), (1.0, 2.0), (1.0, 2.0)])"
        );
        let none = Infeasible::NoGrasp { rejected: vec![("face_too_small", 2), ("collision", 5)] };
        assert_eq!(
            none.to_string(),
            "grasp planning found no feasible grasp (face_too_small: 2, collision: 5)"
        );
        assert!(Infeasible::LocalizationFailed(LocateError::NoComponent).is_localization());
        assert!(!Infeasible::MarkBehindAtGoal.is_localization());
    }
}
