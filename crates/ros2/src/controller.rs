//! What the servo node drives: a [`FrameController`] turns each camera frame into a twist and a status.
//!
//! [`CellServo`] is the cell runtime's controller (`cell::Controller`) in its camera-only mode: it owns the
//! marks' acquisition (labelled near the goal pose: the goal file alone, no joint readings), tracking, the
//! loss policy (a zero twist while a mark is missing) and the servo step. This module only maps the
//! runtime's output to the node's status, retries the acquisition when it fails (a node keeps serving
//! until it is stopped), and gives the runtime pinhole images (a distorted camera's frames are rectified,
//! [`crate::rectify`]). The node only relies on the trait.

use crate::camera::Camera;
use crate::goal::GoalSpec;
use crate::rectify::Rectifier;
use cell::{CameraOnly, CellConfig, CellError, Controller, Frame, Goals, Observation, Status, StopReason};
use servo::{Goal, estimate_pose};
use vision::GrayImage;

/// The node-level status of a controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Servoing (or acquiring the marks).
    Running,
    /// The error is below the tolerance.
    Converged,
    /// Given up (see the stop reason).
    Stopped,
}

/// What one frame gives.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeOutput {
    /// The gripper's body twist in G, `[vx, vy, vz, ωx, ωy, ωz]` (m/s, rad/s).
    pub twist_G: [f64; 6],
    /// Running, converged or stopped.
    pub status: RunStatus,
    /// RMS image error `s* − s` (px); NaN when the marks are not measured in this frame.
    pub error_px: f64,
    /// Why it stopped (`status` stopped), or why the twist is zero while running (`marks_not_found`,
    /// `marks_not_labelled`, `marks_lost`, `no_initial_pose`); `None` otherwise.
    pub stop_reason: Option<String>,
}

impl NodeOutput {
    fn zero(status: RunStatus, reason: Option<&str>) -> Self {
        Self { twist_G: [0.0; 6], status, error_px: f64::NAN, stop_reason: reason.map(String::from) }
    }
}

/// A controller fed with timestamped frames.
pub trait FrameController {
    /// One frame (`stamp_s`: its acquisition time, s) to a twist and a status.
    fn on_frame(&mut self, stamp_s: f64, image: &GrayImage) -> NodeOutput;
    /// The camera's calibration changed (a `CameraInfo` arrived with a different one).
    fn set_camera(&mut self, camera: Camera);
    /// After a final stop: the next period of the braking to rest within the acceleration limits (the
    /// gripper's body twist in G); `None` once at rest, or for a controller that does not brake.
    fn brake(&mut self) -> Option<[f64; 6]> {
        None
    }
    /// The twist limits and the control period (s) the controller commands within; `None` for one that
    /// has none (the node then stops with a zero twist).
    fn limits(&self) -> Option<(servo::TwistLimits, f64)> {
        None
    }
}

/// The twists that bring the gripper from `last` (the twist last published, body twist in G) to rest within
/// `limits`' acceleration limits, one control period `dt` apart, as after a final stop
/// (`servo::decelerate_to_rest`, at most [`MAX_BRAKE_PERIODS`]); the last one is zero (empty when `last`
/// is).
pub fn braking_to_rest(last: &[f64; 6], limits: &servo::TwistLimits, dt: f64) -> Vec<[f64; 6]> {
    let mut t = geometry::Vec6::from_column_slice(last);
    // The periods the limits need at this rate (one more for the rounding), not a count fixed for one rate.
    let needed = servo::steps_to_rest(&t, limits, dt).saturating_add(1) as usize;
    let mut out = Vec::with_capacity(needed.min(MAX_BRAKE_PERIODS));
    while t != geometry::Vec6::zeros() && out.len() < needed.min(MAX_BRAKE_PERIODS) {
        t = servo::decelerate_to_rest(&t, limits, dt);
        out.push(std::array::from_fn(|i| t[i]));
    }
    out
}

/// The most braking periods [`braking_to_rest`] gives, whatever the rate: it gives the
/// `servo::steps_to_rest` periods the limits need (7 from full speed with the default limits at 25 Hz, 7,000
/// at 25 kHz), bounded by this (100 s at 1 kHz).
pub const MAX_BRAKE_PERIODS: usize = 100_000;

/// Frames in a row with a mark lost after which the marks are acquired again over the whole image.
pub const REACQUIRE_AFTER_FRAMES: u32 = 10;

/// Why the controller cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerError {
    /// The goal image gives no pose with these marks and intrinsics.
    #[error("no gripper pose fits goal_image with these marks and intrinsics: {0}")]
    GoalPose(String),
    /// A parameter of the cell runtime is invalid (the goal file's `config` or `mark_detection`).
    #[error(transparent)]
    Cell(#[from] CellError),
}

/// The servo node's controller: `cell::Controller` (camera-only) for the goal file's goal.
#[derive(Debug, Clone)]
pub struct CellServo {
    goal: GoalSpec,
    camera: Camera,
    /// The controller as built, before any frame: the acquisition restarts from it.
    fresh: Controller,
    controller: Controller,
    rectifier: Option<Rectifier>,
    pinhole: GrayImage,
}

/// The runtime's parameters for the node: the goal file's servo and mark parameters; the marks acquired
/// again after [`REACQUIRE_AFTER_FRAMES`] frames with a mark lost.
pub fn cell_config(goal: &GoalSpec) -> CellConfig {
    CellConfig {
        servo: goal.config,
        marks: goal.mark_detection,
        max_lost_frames: REACQUIRE_AFTER_FRAMES,
        ..CellConfig::default()
    }
}

impl CellServo {
    /// The controller for a goal, with the goal file's intrinsics (no distortion) until
    /// [`FrameController::set_camera`].
    pub fn new(goal: &GoalSpec) -> Result<Self, ControllerError> {
        let camera = Camera::pinhole(goal.intrinsics);
        let fresh = Self::controller_for(goal, &camera)?;
        Ok(Self {
            goal: *goal,
            camera,
            controller: fresh.clone(),
            fresh,
            rectifier: None,
            pinhole: GrayImage::filled(1, 1, 0),
        })
    }

    /// The runtime for a camera: `s*` in its ideal pinhole pixels, the goal pose from the file when it is
    /// for these intrinsics, estimated from `s*` otherwise.
    fn controller_for(goal: &GoalSpec, camera: &Camera) -> Result<Controller, ControllerError> {
        let k = camera.intrinsics;
        let image = goal.goal_image.map(|p| camera.undistort(&p));
        let camera_T_gripper = match goal.goal_camera_T_gripper {
            Some(p) if *camera == Camera::pinhole(goal.intrinsics) => p,
            _ => {
                estimate_pose(&k, &goal.marks, &image)
                    .map_err(|e| ControllerError::GoalPose(e.to_string()))?
                    .0
            }
        };
        let goals = Goals { pre_grasp: None, grasp: Goal { image, camera_T_gripper } };
        Ok(Controller::new(cell_config(goal), goals, k, goal.marks)?.camera_only(CameraOnly::default()))
    }

    /// The runtime fed so far (for reports and tests).
    pub fn runtime(&self) -> &Controller {
        &self.controller
    }
}

/// Whether a stop is one the node retries from a fresh acquisition (the marks not seen, not labelled,
/// lost, or no pose from the first ones): a node keeps serving; any other stop is final.
pub fn retries(reason: &StopReason) -> bool {
    matches!(
        reason,
        StopReason::MarksNotFound
            | StopReason::MarksNotLabelled
            | StopReason::MarksLost { .. }
            | StopReason::NoInitialPose(_)
    )
}

/// The node's view of one runtime output.
pub fn node_output(out: &cell::Output) -> NodeOutput {
    let twist_G: [f64; 6] = std::array::from_fn(|i| out.twist.to_vector()[i]);
    match out.status {
        Status::Running | Status::PreGraspReached => {
            let lost = out.measured.iter().any(Option::is_none);
            NodeOutput {
                twist_G: if lost { [0.0; 6] } else { twist_G },
                status: RunStatus::Running,
                error_px: out.error_px,
                stop_reason: lost.then(|| "marks_lost".to_string()),
            }
        }
        Status::Converged => {
            NodeOutput { error_px: out.error_px, ..NodeOutput::zero(RunStatus::Converged, None) }
        }
        Status::Stopped(r) => {
            let status = if retries(&r) { RunStatus::Running } else { RunStatus::Stopped };
            // A final stop brakes from the twist last sent (the first period of it here; the node asks
            // for the others, `FrameController::brake`); a retried one starts afresh from rest.
            let twist_G = if retries(&r) { [0.0; 6] } else { twist_G };
            NodeOutput { twist_G, error_px: out.error_px, ..NodeOutput::zero(status, Some(r.name())) }
        }
    }
}

impl FrameController for CellServo {
    fn on_frame(&mut self, stamp_s: f64, image: &GrayImage) -> NodeOutput {
        let (w, h) = (image.width(), image.height());
        let image = if self.camera.is_distorted() {
            if !self.rectifier.as_ref().is_some_and(|r| r.fits(&self.camera, w, h)) {
                self.rectifier = Some(Rectifier::new(&self.camera, w, h));
            }
            if let Some(r) = &self.rectifier {
                r.apply(image, &mut self.pinhole);
            }
            &self.pinhole
        } else {
            image
        };
        let frame = Frame { stamp_s, observation: Observation::Image(image), joints: None };
        let out = self.controller.on_frame(&frame);
        if let Status::Stopped(r) = out.status
            && retries(&r)
        {
            self.controller = self.fresh.clone();
        }
        node_output(&out)
    }

    fn brake(&mut self) -> Option<[f64; 6]> {
        if self.controller.at_rest() {
            return None;
        }
        let frame = Frame { stamp_s: f64::NAN, observation: Observation::Missing, joints: None };
        let t = self.controller.on_frame(&frame).twist.to_vector();
        Some(std::array::from_fn(|i| t[i]))
    }

    fn limits(&self) -> Option<(servo::TwistLimits, f64)> {
        Some((self.goal.config.limits, self.goal.config.period_s))
    }

    fn set_camera(&mut self, camera: Camera) {
        if camera == self.camera {
            return;
        }
        if let Ok(c) = Self::controller_for(&self.goal, &camera) {
            // The pose and the filtered errors were in the old camera's pixels: start afresh.
            self.camera = camera;
            self.controller = c.clone();
            self.fresh = c;
            // The undistortion map is built now for the calibration's image size, not on the next frame,
            // whose latency it would be (15 ms for 640x480; `benches/decode.rs`).
            let (w, h) = (camera.intrinsics.width as usize, camera.intrinsics.height as usize);
            self.rectifier = camera.is_distorted().then(|| Rectifier::new(&camera, w, h));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::{Intrinsics, Pose, Vec3, se3};
    use nalgebra::{Translation3, UnitQuaternion};
    use testkit::plates::imagegen_plate as plate;

    fn goal_pose() -> Pose {
        Pose::translation(0.0, 0.0, 0.5)
    }

    /// The shutdown's braking: from the speed limits to rest within the acceleration limits, one period
    /// apart, in `servo::steps_to_rest` periods, ending at zero; from rest nothing; from a twist above the
    /// limits (a bad last command) onto the speed limits first, then the same.
    #[test]
    fn the_shutdown_brakes_to_rest_within_the_acceleration_limits() {
        let limits = servo::TwistLimits::default();
        let dt = 0.04;
        let norms = |t: &[f64; 6]| {
            let v = geometry::Vec6::from_column_slice(t);
            (v.fixed_rows::<3>(0).norm(), v.fixed_rows::<3>(3).norm())
        };
        for last in [
            [0.25, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.1, -0.1, 0.15, 0.5, 0.0, -0.7],
            [0.0, 0.0, 0.01, 0.0, 0.0, 0.0],
        ] {
            let twists = braking_to_rest(&last, &limits, dt);
            let steps = servo::steps_to_rest(&geometry::Vec6::from_column_slice(&last), &limits, dt);
            assert_eq!(twists.len(), steps as usize, "{last:?}");
            assert_eq!(twists.last(), Some(&[0.0; 6]));
            let mut before = last;
            for t in &twists {
                let d: [f64; 6] = std::array::from_fn(|i| t[i] - before[i]);
                let (dv, dw) = norms(&d);
                assert!(dv <= limits.linear_accel * dt * (1.0 + 1e-12), "{dv} from {before:?} to {t:?}");
                assert!(dw <= limits.angular_accel * dt * (1.0 + 1e-12), "{dw} from {before:?} to {t:?}");
                before = *t;
            }
        }
        // At 1 kHz the braking takes the periods the limits need, not a count fixed for 25 Hz.
        let fast = braking_to_rest(&[0.25, 0.0, 0.0, 0.0, 0.0, 0.0], &limits, 0.001);
        let steps = servo::steps_to_rest(
            &geometry::Vec6::from_column_slice(&[0.25, 0.0, 0.0, 0.0, 0.0, 0.0]),
            &limits,
            0.001,
        );
        assert_eq!((fast.len(), fast.last()), (steps as usize, Some(&[0.0; 6])));
        assert!(braking_to_rest(&[0.0; 6], &limits, dt).is_empty());
        let wild = braking_to_rest(&[1e308, 0.0, 0.0, 0.0, 0.0, -1e308], &limits, dt);
        let (v, w) = norms(&wild[0]);
        assert!(v <= limits.linear_speed * (1.0 + 1e-12) && w <= limits.angular_speed * (1.0 + 1e-12));
        assert!(wild.len() <= MAX_BRAKE_PERIODS && wild.last() == Some(&[0.0; 6]));
        // The node's controller brakes within its goal file's limits and period.
        let camera = Camera::pinhole(Intrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480));
        let goal = goal_for(&camera);
        let node = CellServo::new(&goal).unwrap();
        assert_eq!(node.limits(), Some((goal.config.limits, goal.config.period_s)));
    }

    #[test]
    fn a_final_stop_passes_the_braking_on_and_a_retried_one_starts_from_rest() {
        let braking = geometry::Twist::from_vector(&geometry::Vec6::new(0.0, 0.0, 0.2, 0.0, 0.1, 0.0));
        let out = |reason: StopReason| cell::Output {
            stamp_s: 1.0,
            twist: braking,
            status: Status::Stopped(reason),
            phase: cell::Phase::PreGrasp,
            measured: [None; 4],
            error_px: f64::NAN,
            tau: 0.0,
            step: None,
            timing: cell::Timing::default(),
        };
        let keep_out = servo::Intrusion::BelowTable { point: 0, depth_m: 0.001 };
        let stopped = node_output(&out(StopReason::KeepOut(keep_out)));
        assert_eq!((stopped.status, stopped.twist_G), (RunStatus::Stopped, [0.0, 0.0, 0.2, 0.0, 0.1, 0.0]));
        let retried = node_output(&out(StopReason::MarksNotFound));
        assert_eq!((retried.status, retried.twist_G), (RunStatus::Running, [0.0; 6]));
    }

    /// The camera's frame: the marks drawn at the pixels the (distorted) camera sees them.
    fn frame(camera: &Camera, camera_T_gripper: &Pose) -> GrayImage {
        let s = servo::project_marks(&camera.intrinsics, camera_T_gripper, &plate()).unwrap();
        let seen = s.map(|p| camera.distort(&p));
        GrayImage::from_vec(640, 480, testkit::disks::draw_disks(640, 480, 30, 220, &seen, 6.0)).unwrap()
    }

    /// The goal file of the camera: a 5 % wrong intrinsics guess (the CameraInfo's replace it), `s*` as
    /// the camera sees the marks at the goal pose.
    fn goal_for(camera: &Camera) -> GoalSpec {
        let s = servo::project_marks(&camera.intrinsics, &goal_pose(), &plate()).unwrap();
        GoalSpec {
            intrinsics: Intrinsics::new(760.0, 760.0, 322.0, 236.0, 640, 480),
            marks: plate(),
            goal_image: s.map(|p| camera.distort(&p)),
            goal_camera_T_gripper: None,
            config: servo::ServoConfig::default(),
            mark_detection: crate::goal::default_mark_detection(),
        }
    }

    #[test]
    fn a_plate_40_deg_off_converges_with_and_without_lens_distortion() {
        let k = Intrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480);
        let dt = servo::ServoConfig::default().period_s;
        for d in [[0.0; 5], [-0.25, 0.08, 0.001, -0.001, 0.0]] {
            let camera = Camera { intrinsics: k, d };
            let mut node = CellServo::new(&goal_for(&camera)).unwrap();
            node.set_camera(camera);
            let turn = UnitQuaternion::from_scaled_axis(Vec3::new(0.4, -1.0, 0.3).normalize() * 0.7);
            let mut g = Pose::from_parts(Translation3::new(0.04, -0.03, 0.53), turn);
            let mut last = None;
            for i in 0..400 {
                let out = node.on_frame(i as f64 * dt, &frame(&camera, &g));
                assert_ne!(out.status, RunStatus::Stopped, "{out:?}");
                if out.status == RunStatus::Converged {
                    last = Some(out);
                    break;
                }
                assert_eq!(out.stop_reason, None, "frame {i}");
                g *= se3::exp(&(geometry::Vec6::from_column_slice(&out.twist_G) * dt));
            }
            let out = last.expect("converged");
            assert!(out.error_px < 0.5 && out.twist_G == [0.0; 6], "{out:?}");
            let (dr, dt_m) = se3::distance(&g, &goal_pose());
            assert!(dr < 0.01 && dt_m < 0.003, "d = {d:?}: {dr} rad, {dt_m} m from the goal");
            // Converged stays converged: a zero twist for the next frame.
            let next = node.on_frame(9.0, &frame(&camera, &g));
            assert_eq!((next.status, next.twist_G), (RunStatus::Converged, [0.0; 6]));
        }
    }

    #[test]
    fn without_marks_it_keeps_acquiring_and_a_lost_mark_gives_a_zero_twist() {
        let camera = Camera::pinhole(Intrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480));
        let mut node = CellServo::new(&goal_for(&camera)).unwrap();
        node.set_camera(camera);
        let blank = GrayImage::filled(640, 480, 30);
        for _ in 0..3 {
            let out = node.on_frame(0.0, &blank);
            assert_eq!(
                (out.status, out.stop_reason.as_deref()),
                (RunStatus::Running, Some("marks_not_found"))
            );
            assert_eq!(out.twist_G, [0.0; 6]);
        }
        let g = Pose::translation(0.03, 0.0, 0.5);
        let out = node.on_frame(0.04, &frame(&camera, &g));
        assert_eq!((out.status, out.stop_reason.as_deref()), (RunStatus::Running, None));
        assert!(out.twist_G[0] < 0.0, "back towards x = 0: {out:?}");
        // The marks vanish: a zero twist, marks_lost, and after 10 frames the acquisition starts again.
        let reasons: Vec<Option<String>> = (0..12).map(|_| node.on_frame(0.08, &blank).stop_reason).collect();
        assert!(reasons[..10].iter().all(|r| r.as_deref() == Some("marks_lost")), "{reasons:?}");
        assert_eq!(reasons[11].as_deref(), Some("marks_not_found"), "{reasons:?}");
    }
}
