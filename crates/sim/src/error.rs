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

/// `thiserror` enums, each variant followed by its message: `Variant(#[source] Cause) => ("prefix: {0}"),` is
/// `#[error("prefix: {0}")] Variant(#[source] Cause),`. The derive, given first, goes on every enum.
macro_rules! reasons {
    (#[$derive:meta] $($(#[$m:meta])* pub enum $name:ident {
        $($(#[$vm:meta])* $v:ident $(($($t:tt)*))? $({$($f:tt)*})? => ($($msg:tt)*),)*
    })*) => {
        $(
            $(#[$m])*
            #[$derive]
            pub enum $name {
                $($(#[$vm])* #[error($($msg)*)] $v $(($($t)*))? $({$($f)*})?,)*
            }
        )*
    };
}

reasons! {
    #[derive(Debug, Clone, PartialEq, thiserror::Error)]
    /// Reasons a scenario cannot be simulated.
    pub enum SimError {
        /// A value of the scenario is invalid.
        BadScenario(#[from] BadScenario) => (transparent),
        /// The scenario's geometry cannot be realised (unreachable pose, marks out of view at the start).
        Infeasible(#[from] Infeasible) => (transparent),
    }

    /// A scenario the simulator refuses: the message names the key when it is one value.
    pub enum BadScenario {
        /// A value fails the scenario's checks (the message names the key and the accepted range).
        Invalid(String) => ("{0}"),
        /// The planner refuses the object model.
        ObjectModel(#[source] PlanError) => ("object: {0}"),
        /// The planner refuses its options or the gripper.
        Planner(#[source] PlanError) => ("grasp planning: {0}"),
        /// The mark detector of the rendered camera refuses its parameters.
        MarkDetector(#[source] MarkError) => ("rendered camera: {0}"),
        /// A noise level is not a valid standard deviation.
        Noise(#[source] rand_distr::NormalError) => ("{0}"),
        /// The cell's controller refuses the scenario's servo, mark or camera settings.
        Controller(#[source] CellError) => ("{0}"),
        /// A frame of the scene cannot be rendered.
        Render(#[source] RenderError) => ("{0}"),
    }

    /// Why a scenario's geometry cannot be realised.
    pub enum Infeasible {
        /// No joint solution for the pre-grasp from the seed joints.
        PreGraspUnreachable(#[source] ArmError) => ("the pre-grasp is not reachable: {0}"),
        /// No joint solution for the grasp from the pre-grasp's.
        GraspUnreachable(#[source] ArmError) => ("the grasp is not reachable: {0}"),
        /// The scenario's start joints are outside the arm's limits.
        StartJoints(#[source] ArmError) => ("start.joints_deg: {0}"),
        /// No start pose satisfies the start's constraints (the last draw's reason).
        Start(#[source] StartRejected) => ("start: {0}"),
        /// The simulated hand-eye calibration failed.
        Calibration(#[source] Box<CalibrationError>) => ("hand-eye calibration: {0}"),
        /// A mark is behind the camera at the pre-grasp or the grasp.
        MarkBehindAtGoal => ("a mark is behind the camera at the goal"),
        /// A mark is outside the image (less 5 px) at the pre-grasp or the grasp.
        MarkOutsideAtGoal => ("a mark is outside the image at the goal"),
        /// The first rendered frame cannot be rendered.
        FirstFrameRender(#[source] ObserveError) => ("the first rendered frame: {0}"),
        /// The marks cannot be found and labelled in the first rendered frame.
        FirstFrameMarks(#[source] AcquireError) => ("the first rendered frame: {0}"),
        /// The alignment of the object's points gives no goal image.
        Alignment(#[source] AlignError) => ("alignment: {0}"),
        /// The localization frame cannot be rendered.
        LocalizationRender(#[source] RenderError) => ("localization: cannot render the first frame: {0}"),
        /// The localization's frames cannot be fused.
        LocalizationFrames(#[source] cell::static_view::FuseError) => ("localization: {0}"),
        /// The localization frame is not a valid gray image.
        LocalizationImage(#[source] SegmentError) => ("localization: {0}"),
        /// The object was not localized in its frame.
        LocalizationFailed(#[source] LocateError) => ("localization failed: {0}"),
        /// The goal images give no goal (pose) for the controller.
        Goal(#[source] GoalError) => ("{0}"),
        /// The planner found no feasible grasp; the counts of its rejection reasons.
        NoGrasp {
            /// Rejections by reason name.
            rejected: Vec<(&'static str, usize)>,
        } => ("grasp planning found no feasible grasp ({})", counts(.rejected)),
        /// No pose could be estimated from the marks in the first frame.
        NoInitialPose(#[source] TrackError) => ("no pose at the start: {0}"),
        /// The arm model gives no joint velocities for the commanded twist.
        Arm(#[source] ArmError) => ("arm: {0}"),
        /// A batch trial found no feasible perturbation of its scenario in `max_draws` draws.
        NoFeasibleDraw {
            /// The trial's index.
            index: u64,
            /// Draws tried.
            max_draws: u32,
            /// The last draw's reason.
            #[source]
            last: Box<Infeasible>,
        } => ("trial {index}: no feasible draw in {max_draws}: {last}"),
    }

    /// Why a drawn start pose was refused.
    pub enum StartRejected {
        /// No joint solution for the start pose from the pre-grasp's.
        Unreachable(#[source] ArmError) => ("the start pose is not reachable ({0})"),
        /// A mark is behind the camera.
        MarkBehind => ("a mark is behind the camera at the start"),
        /// A mark is not inside the image: a given start's centre 5 px in, a drawn start's whole disk with
        /// `sim::world::START_DISK_MARGIN_PX` to spare (the marks' pixels, rounded).
        MarkOutside([(f64, f64); 4]) => ("a mark is outside the image at the start ({0:?})"),
        /// The gripper collides with the object or the table.
        Collides => ("the gripper collides at the start"),
        /// The marks' plate faces away from the camera: its normal is this far (deg) from the direction to
        /// the camera, more than `world::MAX_START_FACING_DEG`.
        FacingAway(f64) => ("the marks' plate faces away from the camera at the start ({0:.0} deg from it)"),
        /// Two marks' disks touch in the image (a drawn start): marks `{0}` and `{1}`, their centres this
        /// far apart (px).
        MarksTouch(usize, usize, f64) => ("marks {0} and {1} touch in the image at the start ({2:.1} px apart)"),
    }

    /// Reasons a calibration run fails.
    pub enum CalibrationError {
        /// The scenario cannot be simulated.
        Sim(#[from] SimError) => (transparent),
        /// An option is out of range (the message names it).
        BadOptions(#[source] BadCalibrationOption) => ("{0}"),
        /// Not enough stations could be found that are reachable and show all marks.
        TooFewStations {
            /// Stations found.
            found: usize,
            /// Stations wanted.
            wanted: usize,
        } => ("only {found} of {wanted} stations are reachable with all marks in view"),
        /// The marks could not be detected or the pose not estimated at a station.
        Observation {
            /// The station index.
            station: usize,
            /// What failed.
            #[source]
            cause: StationFailure,
        } => ("station {station}: {cause}"),
        /// The hand-eye calibration failed.
        HandEye(#[source] HandEyeError) => ("hand-eye calibration: {0}"),
        /// The intrinsics could not be estimated from the stations' motion.
        Intrinsics(#[source] estimation::handeye::selfcal::SelfCalError) => ("intrinsics from motion: {0}"),
    }

    /// A calibration option out of range.
    pub enum BadCalibrationOption {
        /// Fewer than 3 stations.
        TooFewStations(usize) => ("stations: need at least 3, got {0}"),
        /// More than 1000 stations.
        TooManyStations(usize) => ("stations: at most 1000, got {0}"),
        /// The pixel noise is negative or not finite.
        PixelNoise => ("pixel_noise_px: must be finite and >= 0"),
        /// The rotation range is not `0 <= min <= max < 180` degrees.
        RotationRange => ("rotation_range_deg: need 0 <= min <= max < 180"),
        /// The largest translation is negative or not finite.
        MaxTranslation => ("max_translation_m: must be finite and >= 0"),
        /// The pixel noise is not a valid standard deviation.
        Noise(#[source] rand_distr::NormalError) => ("{0}"),
        /// The mark detector refuses its parameters.
        Detector(#[source] MarkError) => ("{0}"),
    }

    /// Why a station could not be observed.
    pub enum StationFailure {
        /// Its frame cannot be rendered.
        Render(#[source] RenderError) => ("{0}"),
        /// The marks cannot be found or labelled in its frame.
        Marks(#[source] MarkError) => ("{0}"),
        /// No pose of the target from its marks.
        Pose(#[source] PoseError) => ("{0}"),
    }

    /// Why a frame could not be rendered.
    pub enum ObserveError {
        /// The frame could not be rendered.
        Render(#[source] RenderError) => ("cannot render the frame: {0}"),
    }
}

impl Infeasible {
    /// Whether the object's localization failed (the CLI's `run` prints these without the scenario prefix).
    pub fn is_localization(&self) -> bool {
        matches!(
            self,
            Self::LocalizationRender(_)
                | Self::LocalizationFrames(_)
                | Self::LocalizationImage(_)
                | Self::LocalizationFailed(_)
        )
    }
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
