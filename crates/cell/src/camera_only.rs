//! A cell without the arm's joint readings: a node fed with camera images alone (a ROS 2 servo node
//! publishing twists to an arm driver it does not read back).
//!
//! Two rules differ from a cell that reads the arm: the first image's marks are labelled near the goal
//! pose ([`crate::label_near_goal`], the only pose known), and while a mark is missing the twist is zero
//! instead of held (nothing tells where a held twist took the arm; the pose estimate stays where it was).

/// The camera-only rules of a [`crate::Controller`] ([`crate::Controller::camera_only`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraOnly {
    /// Largest angle between a labelling's pose and the goal pose (rad).
    pub label_max_angle_rad: f64,
}

/// The default labelling angle: starts up to 60 deg from the goal about any axis, with a margin (rad).
pub const CAMERA_ONLY_LABEL_MAX_ANGLE_RAD: f64 = 75.0 * std::f64::consts::PI / 180.0;

impl Default for CameraOnly {
    fn default() -> Self {
        Self { label_max_angle_rad: CAMERA_ONLY_LABEL_MAX_ANGLE_RAD }
    }
}
