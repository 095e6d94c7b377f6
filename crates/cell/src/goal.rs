//! The loop's goals: the goal image `s*` of the pre-grasp (optional) and of the grasp, each with the gripper
//! pose the controller estimates from it (camera frame, with the controller's intrinsics).
//!
//! `s*` comes from a localization of the object (`s* = M·D·B_j`, the paper's section 4, with `M` the 3x4
//! camera matrix the localization fits), from a goal file, or is given directly.

use geometry::{Intrinsics, Point2, Point3, Pose};
use servo::{Goal, TrackError, estimate_pose};
use vision::matching::Localization;

/// Why the goals cannot be assembled.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GoalError {
    /// No pose estimate for a goal image.
    #[error("no pose for the goal image: {0}")]
    NoPose(#[source] TrackError),
    /// A goal mark projects at or behind the localized camera.
    #[error("localization: a goal mark is behind the camera")]
    BehindCamera,
}

/// The goals of one grasp, in the order the loop servos to them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goals {
    /// The pre-grasp (backed off along the approach axis), when the loop goes there first.
    pub pre_grasp: Option<Goal<4>>,
    /// The grasp.
    pub grasp: Goal<4>,
}

impl Goals {
    /// The goals of the goal images `s*` (px, marks `B_1..B_4`): each one's pose is estimated with the
    /// controller's intrinsics `k` from the marks' model in G (m).
    pub fn from_images(
        k: &Intrinsics,
        marks: &[Point3; 4],
        pre_grasp: Option<&[Point2; 4]>,
        grasp: &[Point2; 4],
    ) -> Result<Self, GoalError> {
        let pre_grasp = pre_grasp.map(|s| goal_from_image(k, marks, s)).transpose()?;
        Ok(Self { pre_grasp, grasp: goal_from_image(k, marks, grasp)? })
    }

    /// The goals in servo order.
    pub fn phases(&self) -> impl Iterator<Item = &Goal<4>> {
        self.pre_grasp.iter().chain(std::iter::once(&self.grasp))
    }
}

/// The goal of one goal image: `s*` and `camera_T_gripper` estimated from it.
pub fn goal_from_image(
    k: &Intrinsics,
    marks: &[Point3; 4],
    image: &[Point2; 4],
) -> Result<Goal<4>, GoalError> {
    let (pose, _) = estimate_pose(k, marks, image).map_err(GoalError::NoPose)?;
    Ok(Goal { image: *image, camera_T_gripper: pose })
}

/// The goal image `s*_j = M·D·B_j` of the marks `B_j` (G, m) with the gripper at `object_T_gripper`
/// (`D`, the pre-grasp or the grasp in the object frame), from a localization's camera matrix `M`.
pub fn localized_goal_image(
    localization: &Localization,
    object_T_gripper: &Pose,
    marks: &[Point3; 4],
) -> Result<[Point2; 4], GoalError> {
    let s = localization.goal_image(object_T_gripper, marks).ok_or(GoalError::BehindCamera)?;
    Ok(std::array::from_fn(|j| s[j]))
}

/// The controller's intrinsics: the user's guess when given, else the `K` recovered from the fitted camera
/// matrix `M` (alignment or localization), else `default`.
pub fn controller_intrinsics(
    guess: Option<Intrinsics>,
    from_camera_matrix: Option<Intrinsics>,
    default: Intrinsics,
) -> Intrinsics {
    guess.or(from_camera_matrix).unwrap_or(default)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests_support::{k, marks, pose_at};

    #[test]
    fn a_goal_image_gives_back_the_pose_that_made_it() {
        let truth = pose_at(0.02, -0.01, 0.55, [0.3, -0.2, 0.1]);
        let s = servo::project_marks(&k(), &truth, &marks()).unwrap();
        let g = goal_from_image(&k(), &marks(), &s).unwrap();
        assert!((g.camera_T_gripper.translation.vector - truth.translation.vector).norm() < 1e-6);
        assert!(g.camera_T_gripper.rotation.angle_to(&truth.rotation) < 1e-6);
        let goals = Goals::from_images(&k(), &marks(), None, &s).unwrap();
        assert_eq!(goals.phases().count(), 1);
        let goals = Goals::from_images(&k(), &marks(), Some(&s), &s).unwrap();
        assert_eq!(goals.phases().count(), 2);
        let bad = [Point2::new(f64::NAN, 0.0); 4];
        assert!(matches!(goal_from_image(&k(), &marks(), &bad), Err(GoalError::NoPose(_))));
    }

    #[test]
    fn the_guess_wins_over_the_camera_matrix() {
        let a = k();
        let b = Intrinsics { fx: 900.0, ..a };
        let c = Intrinsics { fx: 700.0, ..a };
        assert_eq!(controller_intrinsics(Some(a), Some(b), c), a);
        assert_eq!(controller_intrinsics(None, Some(b), c), b);
        assert_eq!(controller_intrinsics(None, None, c), c);
    }
}
