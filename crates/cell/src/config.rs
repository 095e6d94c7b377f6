//! The controller's parameters.

use crate::acquire::mark_config;
use crate::error::CellError;
use crate::pose_tracker::PoseTrackerKind;
use servo::{PassThrough, ServoConfig};
use vision::marks::MarkConfig;

/// The loop's parameters: the servo's, the lost-mark policy, the command latency, the frame budget, the
/// pose tracker, the marks' detection, the stale-frame watchdog and the pre-grasp's blending.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CellConfig {
    /// The servo step's parameters (`servo.period_s` is the frame period the predictions use).
    pub servo: ServoConfig,
    /// Give up (`marks_lost`) after this many frames in a row with a mark missing.
    pub max_lost_frames: u32,
    /// The arm executes each twist this many frame periods after it is commanded (the prediction of the
    /// marks and the dead reckoning of the pose use the twist in effect).
    pub latency_periods: u32,
    /// Frame budget across phases (frames commanded); `None`: 4 × `servo.max_iterations`, at least 100.
    pub max_frames: Option<u32>,
    /// The pose tracker of the servo step.
    pub pose_tracker: PoseTrackerKind,
    /// Mark detection and tracking in images.
    pub marks: MarkConfig,
    /// The latency in seconds, any value `>= 0` (not only whole periods); wins over `latency_periods`. The
    /// servo acts on the pose predicted for the moment its command acts (`servo::SmithPredictor`).
    pub latency_s: Option<f64>,
    /// No new frame (a frame stamp seen before) for more than this many periods: the zero twist.
    pub stale_periods: u32,
    /// The pre-grasp as a pass-through waypoint: the grasp's goal is taken once the marks are this close
    /// to the pre-grasp's goal image; `None`: converge at the pre-grasp first.
    pub pass_through: Option<PassThrough>,
}

impl Default for CellConfig {
    fn default() -> Self {
        Self {
            servo: ServoConfig::default(),
            max_lost_frames: 25,
            latency_periods: 0,
            max_frames: None,
            pose_tracker: PoseTrackerKind::default(),
            marks: mark_config(),
            latency_s: None,
            stale_periods: 3,
            pass_through: Some(PassThrough::default()),
        }
    }
}

impl CellConfig {
    /// The frame budget.
    pub fn frame_budget(&self) -> u32 {
        self.max_frames.unwrap_or_else(|| self.servo.max_iterations.saturating_mul(4).max(100))
    }

    /// The latency from a command's issue to the arm's action (s).
    pub fn latency_seconds(&self) -> f64 {
        self.latency_s.unwrap_or(self.latency_periods as f64 * self.servo.period_s)
    }

    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), CellError> {
        self.servo.validate().map_err(CellError::Servo)?;
        self.marks.validate().map_err(CellError::Marks)?;
        if self.max_frames == Some(0) {
            return Err(CellError::MaxFrames);
        }
        if self.latency_s.is_some_and(|l| !(l.is_finite() && l >= 0.0)) {
            return Err(CellError::Latency);
        }
        if self.pass_through.is_some_and(|p| {
            !(p.blend_px.is_finite()
                && p.blend_px > 0.0
                && p.noise_factor.is_finite()
                && p.noise_factor >= 0.0)
        }) {
            return Err(CellError::PassThrough);
        }
        Ok(())
    }
}
