//! The controller's parameters.

use crate::acquire::mark_config;
use crate::error::CellError;
use crate::pose_tracker::PoseTrackerKind;
use servo::ServoConfig;
use vision::marks::MarkConfig;

/// The loop's parameters: the servo's, the lost-mark policy, the command latency, the frame budget, the
/// pose tracker and the marks' detection.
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
        }
    }
}

impl CellConfig {
    /// The frame budget.
    pub fn frame_budget(&self) -> u32 {
        self.max_frames.unwrap_or_else(|| self.servo.max_iterations.saturating_mul(4).max(100))
    }

    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), CellError> {
        self.servo.validate().map_err(CellError::Servo)?;
        self.marks.validate().map_err(CellError::Marks)?;
        if self.max_frames == Some(0) {
            return Err(CellError::MaxFrames);
        }
        Ok(())
    }
}
