//! The servo step's reference frame: the default scenario's 4 marks (`scenarios/default.toml`,
//! `gripper.marks_m`) seen by a 640×480 camera at f = 800 px, a goal pose, the true pose a few centimetres
//! and degrees off it, its pixels with a fixed sub-pixel noise, and the tracked pose of one control period
//! earlier. The servo's benchmark and its CPU-time harness measure the same step on it.

use geometry::{Intrinsics, Point2, Point3, Pose, Vec6, se3};
use nalgebra::Vector2;

/// The default scenario's marks `B_j` in the gripper frame G (m): four disks, not coplanar.
pub fn default_marks() -> [Point3; 4] {
    [
        Point3::new(0.05, 0.04, -0.07),
        Point3::new(-0.05, 0.04, -0.10),
        Point3::new(-0.05, -0.04, -0.07),
        Point3::new(0.04, -0.05, -0.12),
    ]
}

/// One measured frame of the servo's reference setup.
#[derive(Debug, Clone, Copy)]
pub struct StepFrame {
    /// The camera: f = 800 px, 640×480, principal point at the image centre.
    pub intrinsics: Intrinsics,
    /// [`default_marks`].
    pub marks: [Point3; 4],
    /// `camera_T_gripper` at the goal.
    pub camera_T_goal: Pose,
    /// The marks' pixels at the goal, `s*`.
    pub goal_image: [Point2; 4],
    /// The true `camera_T_gripper` of the frame.
    pub camera_T_gripper: Pose,
    /// The marks' pixels at `camera_T_gripper` plus a fixed noise of up to 0.5 px.
    pub image: [Point2; 4],
    /// The pose tracked one control period earlier (a warm start).
    pub previous: Pose,
}

/// The marks' pixels at `camera_T_gripper` (all in front of the camera).
fn pixels(k: &Intrinsics, camera_T_gripper: &Pose, marks: &[Point3; 4]) -> [Point2; 4] {
    marks.map(|b| k.project(&(camera_T_gripper * b)).expect("the marks in front of the camera"))
}

/// The frame: the goal 0.75 m in front of the camera, the truth 5 cm and 25° off it.
pub fn step_frame() -> StepFrame {
    let k = Intrinsics::centred(800.0, 640, 480);
    let marks = default_marks();
    let camera_T_goal = se3::exp(&Vec6::new(0.01, -0.02, 0.75, 0.2, -0.1, 0.3));
    let truth = camera_T_goal * se3::exp(&Vec6::new(0.03, 0.02, -0.05, 0.1, 0.05, 0.4));
    let mut image = pixels(&k, &truth, &marks);
    let noise = [0.3, -0.2, 0.1, 0.4, -0.5, 0.2, 0.0, -0.3];
    for (j, q) in image.iter_mut().enumerate() {
        *q += Vector2::new(noise[2 * j], noise[2 * j + 1]);
    }
    StepFrame {
        intrinsics: k,
        marks,
        camera_T_goal,
        goal_image: pixels(&k, &camera_T_goal, &marks),
        camera_T_gripper: truth,
        image,
        previous: truth * se3::exp(&Vec6::new(0.001, -0.001, 0.002, 0.002, 0.001, -0.003)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_frame_is_its_pose_seen_with_the_stated_noise() {
        let f = step_frame();
        let k = &f.intrinsics;
        for j in 0..4 {
            // Independent of `pixels`: the pinhole written out, u = fx x/z + cx, v = fy y/z + cy.
            let p = f.camera_T_gripper * f.marks[j];
            let (u, v) = (800.0 * p.x / p.z + k.cx, 800.0 * p.y / p.z + k.cy);
            let d = (f.image[j].x - u).hypot(f.image[j].y - v);
            assert!(d > 0.0 && d <= 0.55, "mark {j}: {d} px");
            let g = f.camera_T_goal * f.marks[j];
            let e = (f.goal_image[j].x - (800.0 * g.x / g.z + k.cx))
                .hypot(f.goal_image[j].y - (800.0 * g.y / g.z + k.cy));
            assert!(e < 1e-9, "goal mark {j}: {e} px");
            assert!(
                f.goal_image[j].x > 0.0
                    && f.goal_image[j].x < 639.0
                    && f.image[j].y > 0.0
                    && f.image[j].y < 479.0
            );
        }
        let (r, t) = se3::distance(&f.previous, &f.camera_T_gripper);
        assert!(r < 0.01 && t < 0.01, "{r} rad, {t} m");
    }
}
