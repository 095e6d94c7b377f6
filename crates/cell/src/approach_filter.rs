//! The pose the keep-out judges through the whole approach: the tracked poses of every frame filtered
//! with the commanded motion between them ([`servo::PoseFilter`]), so the keep-out's margin is the
//! filtered pose's uncertainty rather than one frame's (centimetres in depth at 1 px of noise).

use geometry::{Intrinsics, Mat6, Point3, Pose};
use servo::{PoseFilter, PoseStd, ServoConfig, Supervisor, control, image_jacobian, pose_covariance};

/// A gap between frames longer than this (s) starts the filter anew: the predictor's record of the
/// commands (16 periods) may no longer cover it.
pub const MAX_GAP_S: f64 = 0.5;

/// The relative error of the commanded motion as the tracked poses see it: the arm's execution and, in the
/// pose space of the controller's intrinsics, their scale error along the optical axis (a focal length
/// 20% off scales the tracked depths, not the commanded motion).
pub const MOTION_ERROR: f64 = 0.3;

/// The filter and the time stamp (s) of the last frame it took.
#[derive(Debug, Clone, Copy)]
pub struct ApproachFilter {
    stamp_s: f64,
    filter: PoseFilter,
}

/// One frame's pose covariance `σ² (ĴᵀĴ)⁻¹` at `pose` (G's body twist; `None` where no Jacobian exists).
fn frame_covariance(cfg: &ServoConfig, k: &Intrinsics, marks: &[Point3; 4], pose: &Pose) -> Option<Mat6> {
    let jac = image_jacobian(k, pose, marks).ok()?;
    let factor = control::LeastSquares::of_jacobian(&jac, cfg.min_rcond, cfg.damping);
    Some(pose_covariance(&factor, cfg.noise_px))
}

impl ApproachFilter {
    /// Takes the supervisor's newest tracked frame into `filter` (started at the first, or after a gap):
    /// predicted with the motion the commands made since the previous frame, updated with the tracked pose.
    pub fn take_frame(
        filter: &mut Option<Self>,
        sup: &Supervisor<4>,
        cfg: &ServoConfig,
        k: &Intrinsics,
        marks: &[Point3; 4],
    ) {
        let Some((stamp_s, tracked)) = sup.frame_pose() else { return };
        let Some(r) = frame_covariance(cfg, k, marks, &tracked) else {
            *filter = None;
            return;
        };
        match filter {
            Some(f) if stamp_s > f.stamp_s && stamp_s - f.stamp_s <= MAX_GAP_S => {
                let motion = sup.predictor().motion_between(f.stamp_s, stamp_s);
                f.filter.predict(&motion, MOTION_ERROR.max(cfg.filter_motion_error));
                f.filter.update(&tracked, &r);
                f.stamp_s = stamp_s;
            }
            Some(f) if stamp_s == f.stamp_s => {}
            _ => *filter = Some(Self { stamp_s, filter: PoseFilter::new(tracked, r) }),
        }
    }

    /// The filtered pose carried to where the servo's state is (the pose the last command acts on: the
    /// tracked frame moved by the motion still to come) and its RMS errors.
    pub fn pose_for(&self, sup: &Supervisor<4>) -> Option<(Pose, PoseStd)> {
        let (stamp_s, tracked) = sup.frame_pose()?;
        if stamp_s != self.stamp_s {
            return None;
        }
        let ahead = tracked.inverse() * sup.state.camera_T_gripper;
        let (t, r) = self.filter.std();
        Some((self.filter.pose * ahead, PoseStd { translation_m: t, rotation_rad: r }))
    }
}
