//! Helpers shared by the servo's closed-loop tests: the marks of their kinematic gripper and the error of
//! the true marks against the goal image.

#![allow(dead_code)]

use geometry::{Intrinsics, Point2, Point3, Pose};
use servo::{Goal, Servo, ServoConfig, estimate_pose, project_marks};

/// The tests' 4 marks in the gripper frame G (m), not coplanar.
pub fn marks() -> [Point3; 4] {
    [
        Point3::new(0.05, 0.04, -0.06),
        Point3::new(-0.05, 0.04, -0.10),
        Point3::new(-0.05, -0.04, -0.06),
        Point3::new(0.04, -0.05, -0.11),
    ]
}

/// RMS distance (px) of the marks `m` seen at the true `camera_T_gripper` from the goal image `s_goal`.
pub fn rms_px(k: &Intrinsics, camera_T_gripper: &Pose, m: &[Point3; 4], s_goal: &[Point2; 4]) -> f64 {
    let s = project_marks(k, camera_T_gripper, m).unwrap();
    ((0..4).map(|j| (s[j] - s_goal[j]).norm_squared()).sum::<f64>() / 4.0).sqrt()
}

/// The servo with `config` towards the tests' marks seen from `goal` through `k` (noise-free), its goal pose
/// estimated from that image.
pub fn servo_towards(config: ServoConfig, k: &Intrinsics, goal: &Pose) -> Servo<4> {
    let m = marks();
    let s_goal = project_marks(k, goal, &m).unwrap();
    let (goal_est, _) = estimate_pose(k, &m, &s_goal).unwrap();
    Servo::new(config, m, *k, Goal { image: s_goal, camera_T_gripper: goal_est }).unwrap()
}
