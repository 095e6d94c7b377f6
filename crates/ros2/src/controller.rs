//! What the servo node drives: a [`FrameController`] turns each camera frame into a twist and a status.
//!
//! [`MarksServo`] is the ADAPTER built from today's library pieces (mark detection, selection and labelling
//! from the goal file alone, the marks tracker, `servo::Servo::step`); it is to be replaced by the cell
//! runtime's controller, which owns acquisition, tracking, the loss policy and the phases. The node only
//! relies on the trait.

use crate::camera::Camera;
use crate::goal::GoalSpec;
use geometry::{Point2, Pose, se3};
use nalgebra::Vector2;
use servo::{Goal, ParaperspectiveTracker, Servo, ServoState, Status, estimate_pose};
use vision::GrayImage;
use vision::marks::{Blob, Detector, MarkError, Tracker, label_marks_near, select_alike};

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
    /// `marks_lost`); `None` otherwise.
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
}

/// Largest angle between a labelling's pose and the goal pose (rad): the gripper starts up to 60 deg from
/// the goal about any axis, with a margin.
pub const LABEL_MAX_ANGLE_RAD: f64 = 75.0 * std::f64::consts::PI / 180.0;

/// Frames in a row with a mark lost after which the marks are acquired again over the whole image.
pub const REACQUIRE_AFTER_FRAMES: u32 = 10;

/// The adapter: detect, label and track the 4 marks, one servo step per frame (replaced by the cell
/// runtime's controller).
#[derive(Debug)]
pub struct MarksServo {
    goal: GoalSpec,
    camera: Camera,
    servo: Servo<4>,
    detector: Detector,
    tracker: Option<Tracker>,
    state: Option<ServoState<4>>,
    pose_tracker: ParaperspectiveTracker,
    /// Where the marks are expected in the next frame (camera pixels).
    predicted: Option<[Point2; 4]>,
    offsets: [Vector2<f64>; 4],
    lost_run: u32,
}

/// Why the adapter cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerError {
    /// The goal image gives no pose with these marks and intrinsics.
    #[error("no gripper pose fits goal_image with these marks and intrinsics: {0}")]
    GoalPose(String),
    /// The mark detection parameters are invalid.
    #[error("mark_detection: {0}")]
    Marks(MarkError),
}

impl MarksServo {
    /// The adapter for a goal, with the goal file's intrinsics (no distortion) until [`FrameController::set_camera`].
    pub fn new(goal: &GoalSpec) -> Result<Self, ControllerError> {
        let camera = Camera::pinhole(goal.intrinsics);
        Ok(Self {
            goal: *goal,
            camera,
            servo: Self::servo_for(goal, &camera)?,
            detector: Detector::new(&goal.mark_detection).map_err(ControllerError::Marks)?,
            tracker: None,
            state: None,
            pose_tracker: ParaperspectiveTracker::default(),
            predicted: None,
            offsets: [Vector2::zeros(); 4],
            lost_run: 0,
        })
    }

    fn servo_for(goal: &GoalSpec, camera: &Camera) -> Result<Servo<4>, ControllerError> {
        let k = camera.intrinsics;
        let image = goal.goal_image.map(|p| camera.undistort(&p));
        // The file's goal pose is for its own intrinsics; with another camera it is estimated again.
        let camera_T_gripper = match goal.goal_camera_T_gripper {
            Some(p) if *camera == Camera::pinhole(goal.intrinsics) => p,
            _ => {
                estimate_pose(&k, &goal.marks, &image)
                    .map_err(|e| ControllerError::GoalPose(e.to_string()))?
                    .0
            }
        };
        Ok(Servo {
            config: goal.config,
            marks: goal.marks,
            intrinsics: k,
            goal: Goal { image, camera_T_gripper },
        })
    }

    /// Whole-image detection, selection of 4 alike blobs and labelling near the goal pose.
    fn acquire(&mut self, image: &GrayImage) -> Result<[Blob; 4], &'static str> {
        let blobs = self.detector.detect(image);
        let chosen = select_alike(blobs, 4).map_err(|_| "marks_not_found")?;
        let centres: Vec<Point2> = chosen.iter().map(|b| self.camera.undistort(&b.centre)).collect();
        let k = &self.servo.intrinsics;
        let prior = &self.servo.goal.camera_T_gripper;
        let order = match label_marks_near(&centres, &self.goal.marks, k, prior, LABEL_MAX_ANGLE_RAD) {
            Ok(l) => l.order,
            // Coplanar marks: no image-only labelling exists; the goal pose decides when it does so clearly.
            Err(MarkError::BadLabellingInput(_)) => {
                cell::label_by_prior(&centres, &self.goal.marks, k, prior)
                    .map_err(|_| "marks_not_labelled")?
            }
            Err(_) => return Err("marks_not_labelled"),
        };
        Ok(order.map(|i| chosen[i]))
    }

    /// The marks of this frame (camera pixels), acquiring them first when not tracked.
    fn measure(&mut self, image: &GrayImage) -> Result<[Point2; 4], &'static str> {
        if let Some(tr) = &mut self.tracker {
            let found = tr.update(image, self.predicted.as_ref().map(|p| p.as_slice()));
            if found.iter().all(Option::is_some) {
                self.lost_run = 0;
                return Ok(std::array::from_fn(|j| found[j].unwrap_or(Point2::origin())));
            }
            self.lost_run += 1;
            if self.lost_run > REACQUIRE_AFTER_FRAMES {
                self.tracker = None;
                self.state = None;
                self.predicted = None;
            }
            return Err("marks_lost");
        }
        let blobs = self.acquire(image)?;
        self.tracker = Some(Tracker::new(&blobs, &self.goal.mark_detection).map_err(|_| "marks_not_found")?);
        self.lost_run = 0;
        Ok(blobs.map(|b| b.centre))
    }

    /// The marks expected at the next frame after `twist_G` acts for one period, plus the last offsets
    /// between measured and reprojected marks (camera pixels).
    fn predict(&mut self, measured: &[Point2; 4], twist_G: &geometry::Vec6) {
        let Some(st) = &self.state else { return };
        let k = &self.servo.intrinsics;
        if let Ok(r) = servo::project_marks(k, &st.camera_T_gripper, &self.goal.marks) {
            for j in 0..4 {
                self.offsets[j] = measured[j] - r[j];
            }
        }
        let next: Pose = st.camera_T_gripper * se3::exp(&(twist_G * self.goal.config.period_s));
        self.predicted = servo::project_marks(k, &next, &self.goal.marks)
            .ok()
            .map(|r| std::array::from_fn(|j| self.camera.distort(&(r[j] + self.offsets[j]))));
    }
}

impl FrameController for MarksServo {
    fn on_frame(&mut self, _stamp_s: f64, image: &GrayImage) -> NodeOutput {
        let raw = match self.measure(image) {
            Ok(s) => s,
            Err(reason) => return NodeOutput::zero(RunStatus::Running, Some(reason)),
        };
        let s = raw.map(|p| self.camera.undistort(&p));
        let k = self.servo.intrinsics;
        let st = match &mut self.state {
            Some(st) => st,
            None => match estimate_pose(&k, &self.goal.marks, &s) {
                Ok((p, _)) => self.state.insert(ServoState::new(p)),
                Err(_) => return NodeOutput::zero(RunStatus::Running, Some("pose_lost")),
            },
        };
        let out = self.servo.step(st, &s, &mut self.pose_tracker);
        let (status, reason, twist) = match out.status {
            Status::Running => (RunStatus::Running, None, out.twist.to_vector()),
            Status::Converged => (RunStatus::Converged, None, geometry::Vec6::zeros()),
            Status::Stopped(r) => (RunStatus::Stopped, Some(r.name().to_string()), geometry::Vec6::zeros()),
        };
        self.predict(&s, &twist);
        NodeOutput {
            twist_G: std::array::from_fn(|i| twist[i]),
            status,
            error_px: out.error_px,
            stop_reason: reason,
        }
    }

    fn set_camera(&mut self, camera: Camera) {
        if camera == self.camera {
            return;
        }
        if let Ok(servo) = Self::servo_for(&self.goal, &camera) {
            self.camera = camera;
            self.servo = servo;
            // The pose and the filtered errors were in the old camera's pixels: start the servo afresh.
            self.state = None;
            self.predicted = None;
        }
    }
}
