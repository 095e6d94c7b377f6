//! Why a controller cannot be built.

use geometry::CameraError;
use vision::marks::MarkError;

/// A bad parameter of [`crate::Controller::new`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CellError {
    /// A servo parameter is invalid (its name under `servo`).
    #[error("servo.{0}: invalid value")]
    Servo(&'static str),
    /// The mark detection parameters are invalid.
    #[error("marks: {0}")]
    Marks(#[source] MarkError),
    /// `max_frames` is 0.
    #[error("max_frames: give at least 1")]
    MaxFrames,
    /// The controller's intrinsics are invalid.
    #[error("intrinsics: {0}")]
    Intrinsics(#[source] CameraError),
    /// `latency_s` is negative or not finite.
    #[error("latency_s: must be a finite number >= 0")]
    Latency,
    /// The pass-through rule's threshold is not a positive number.
    #[error("pass_through: blend_px must be > 0 and noise_factor >= 0")]
    PassThrough,
    /// A mark of the model (G) is not finite.
    #[error("marks model: mark {0} is not finite")]
    MarkModel(usize),
    /// A goal is not finite or outside the image.
    #[error("{0}")]
    Goal(#[source] servo::ServoError),
}
