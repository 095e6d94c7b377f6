//! Eye-to-hand visual servoing (pure, no I/O): the image Jacobian of gripper marks seen by a fixed
//! camera, the control law `T = g Ĵ⁺ (s* − s)` with its Jacobian modes, and the servo step.
//!
//! The gripper twist `T = (V, Ω)` is the gripper's body twist expressed in its own frame G; image
//! coordinates are pixels; `camera_T_gripper` maps G into the camera frame C (docs/CONVENTIONS.md).

pub mod control;
pub mod error_filter;
pub mod jacobian;
pub mod keepout;
pub mod path;
pub mod pose_filter;
pub mod pose_noise;
pub mod predictor;
pub mod safety;
pub mod state_json;
pub mod step;
pub mod supervisor;
pub mod tracking;
pub mod watchdog;
pub mod waypoint;

pub use control::{AdaptiveGain, Solver, TwistLimits};
pub use estimation::pose::CheckedIntrinsics;
pub use jacobian::{
    JacobianError, image_jacobian, image_jacobian_into, mark_jacobian, project_marks, stacked_jacobian,
};
pub use keepout::{Corridor, Intrusion, KeepOut, OrientedBox, Plane};
pub use path::{PosePath, smoothstep};
pub use pose_filter::PoseFilter;
pub use pose_noise::{
    RESTART_FALSE_RATE, RESTART_FLOOR_PX, STOP_CONFIDENCE, STOP_Z, frames_for_pose_std,
    frames_for_pose_tolerance, norm_quantile, pose_covariance, residual_rms_quantile, restart_rms_px,
};
pub use predictor::{PredictorError, SmithPredictor};
pub use safety::{StepError, check_image, check_state, decelerate_to_rest, steps_to_rest};
pub use step::{
    BUDGET_BOUND_FACTOR, Goal, JacobianMode, PoseStd, Servo, ServoConfig, ServoError, ServoState, Status,
    StepOutput, StopReason,
};
pub use supervisor::{SupervisedOutput, Supervisor, SupervisorConfig};
pub use tracking::{
    GaussNewtonTracker, ParaperspectiveTracker, PoseTracker, TrackError, estimate_pose,
    estimate_pose_multistart,
};
pub use watchdog::{FrameWatchdog, Freshness};
pub use waypoint::PassThrough;
