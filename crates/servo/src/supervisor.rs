//! The servo step as a real loop calls it, once per control period: the frame's time stamp goes to the
//! stale-image watchdog, the tracked pose is carried forward to the moment the command will act (the
//! Smith predictor, `crate::predictor`), and every input is checked before anything is commanded.
//!
//! Per period: a **new** frame is servoed on the pose predicted for `t_now + L` (the image error seen
//! through the prediction: `ŝ = s + π(P_pred) − π(P_frame)`, which keeps the measurement's noise and
//! residual and adds the motion still to come); a **repeated** frame (no new one since) gives the
//! deceleration to rest ([`crate::safety::decelerate_to_rest`]: no dead reckoning at speed); and once no new
//! frame has come for `stale_periods` periods, the **zero twist** (the hard stop, which wins over the
//! acceleration limits like the speed limits do). Marks lost altogether ([`Supervisor::without_marks`]) get
//! the deceleration too. Fixed size and allocation-free.

use crate::jacobian::project_marks;
use crate::predictor::{PredictorError, SmithPredictor};
use crate::safety::{StepError, check_image, check_state, decelerate_to_rest};
use crate::step::{Servo, ServoState, StepOutput};
use crate::tracking::{Given, PoseTracker};
use crate::watchdog::{FrameWatchdog, Freshness};
use geometry::{Point2, Pose, Twist, Vec6};

/// Parameters of the supervised loop.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    /// Time from a command's issue to the arm's action (s), any value `>= 0`.
    pub latency_s: f64,
    /// No new frame for more than this many control periods: the zero twist.
    pub stale_periods: u32,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self { latency_s: 0.0, stale_periods: 3 }
    }
}

/// What one supervised period commanded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisedOutput {
    /// The twist to send to the arm now (G, m/s and rad/s).
    pub twist: Twist,
    /// Whether the frame was new, repeated or too old.
    pub frame: Freshness,
    /// The servo step's output, when a new frame was servoed.
    pub step: Option<StepOutput>,
}

/// The servo's state with the watchdog's and the predictor's memory (`H` commands remembered).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Supervisor<const N: usize, const H: usize = 16> {
    /// The servo's state (its `camera_T_gripper` is the pose predicted for the last command's action).
    pub state: ServoState<N>,
    config: SupervisorConfig,
    watchdog: FrameWatchdog,
    predictor: SmithPredictor<H>,
    /// The pose tracked in the newest frame, and that frame's time stamp (s).
    frame_pose: Option<(f64, Pose)>,
}

impl<const N: usize, const H: usize> Supervisor<N, H> {
    /// A loop starting from `state` with the arm at rest.
    pub fn new(state: ServoState<N>, config: SupervisorConfig) -> Result<Self, PredictorError> {
        Ok(Self {
            state,
            config,
            watchdog: FrameWatchdog::new(config.stale_periods),
            predictor: SmithPredictor::new(config.latency_s)?,
            frame_pose: None,
        })
    }

    /// The loop's parameters.
    pub fn config(&self) -> &SupervisorConfig {
        &self.config
    }

    /// The commands remembered for the prediction.
    pub fn predictor(&self) -> &SmithPredictor<H> {
        &self.predictor
    }

    /// The pose tracked in the newest servoed frame and that frame's time stamp (s).
    pub fn frame_pose(&self) -> Option<(f64, Pose)> {
        self.frame_pose
    }

    /// `camera_T_gripper` predicted at time `t_s` (s) from the newest tracked frame and the commands
    /// recorded since (`None` before the first tracked frame): where to look for the marks in a frame
    /// taken at `t_s`.
    pub fn pose_at(&self, t_s: f64) -> Option<Pose> {
        self.frame_pose.map(|(t, p)| p * self.predictor.motion_between(t, t_s))
    }

    /// One period with the newest frame `image`, taken at `frame_s`, at loop time `now_s` (both s, on one
    /// clock). Refuses non-finite input, a frame stamped after `now_s` and a bad configuration with a typed
    /// error, commanding nothing and changing nothing.
    pub fn step<P: PoseTracker<N>>(
        &mut self,
        servo: &Servo<N>,
        image: &[Point2; N],
        frame_s: f64,
        now_s: f64,
        tracker: &mut P,
    ) -> Result<SupervisedOutput, StepError> {
        if !(frame_s.is_finite() && now_s.is_finite()) {
            return Err(StepError::NonFiniteTime);
        }
        if frame_s > now_s + 1e-9 {
            return Err(StepError::FrameFromTheFuture { ahead_s: frame_s - now_s });
        }
        servo.config().validate().map_err(|field| StepError::Config { field })?;
        check_image(image)?;
        check_state(&self.state)?;
        let frame = self.watchdog.observe(frame_s, now_s, servo.config().period_s);
        let step = match frame {
            Freshness::New => Some(self.servo_new_frame(servo, image, (frame_s, now_s), tracker)),
            Freshness::Repeated { .. } => None,
            Freshness::Expired { .. } => {
                self.state.twist = Vec6::zeros();
                None
            }
        };
        if step.is_none() && matches!(frame, Freshness::Repeated { .. }) {
            self.state.twist =
                decelerate_to_rest(&self.state.twist, &servo.config().limits, servo.config().period_s);
        }
        let twist = step.map_or(self.state.twist, |s| s.twist.to_vector());
        self.predictor.record(now_s, &twist);
        Ok(SupervisedOutput { twist: Twist::from_vector(&twist), frame, step })
    }

    /// Replaces the twist sent in the period at `now_s` (s) by `twist` (G; a slower one the caller chose,
    /// within the acceleration limits of the previous period's): the state's twist, from which the next
    /// step's acceleration limits count, and the prediction's record (a later record at the same time
    /// supersedes the earlier one).
    pub fn replace_twist(&mut self, now_s: f64, twist: &Vec6) {
        self.state.twist = *twist;
        self.predictor.record(now_s, twist);
    }

    /// One period without a usable frame (the marks lost): the deceleration to rest.
    pub fn without_marks(&mut self, servo: &Servo<N>, now_s: f64) -> SupervisedOutput {
        let cfg = &servo.config();
        self.state.twist = decelerate_to_rest(&self.state.twist, &cfg.limits, cfg.period_s);
        self.predictor.record(now_s, &self.state.twist);
        let age_s = self.watchdog.newest_s().map_or(f64::INFINITY, |t| now_s - t);
        SupervisedOutput {
            twist: Twist::from_vector(&self.state.twist),
            frame: Freshness::Repeated { age_s },
            step: None,
        }
    }

    /// The servo step on a new frame taken at `frame_s` (at loop time `now_s`), through the prediction when a
    /// command still has to act.
    fn servo_new_frame<P: PoseTracker<N>>(
        &mut self,
        servo: &Servo<N>,
        image: &[Point2; N],
        (frame_s, now_s): (f64, f64),
        tracker: &mut P,
    ) -> StepOutput {
        let motion = self.predictor.motion(frame_s, now_s);
        if motion == Pose::identity() {
            let out = servo.step(&mut self.state, image, tracker);
            self.frame_pose = Some((frame_s, out.camera_T_gripper));
            return out;
        }
        let warm = match self.frame_pose {
            Some((t, p)) => p * self.predictor.motion_between(t, frame_s),
            None => self.state.camera_T_gripper,
        };
        let Ok(tracked) = tracker.track(servo.checked_intrinsics(), servo.marks(), image, &warm) else {
            // The step's own stop for a frame it cannot track.
            return servo.step(&mut self.state, image, tracker);
        };
        let tracked = Pose::from_parts(
            tracked.translation,
            nalgebra::UnitQuaternion::new_normalize(*tracked.rotation.quaternion()),
        );
        self.frame_pose = Some((frame_s, tracked));
        let predicted = tracked * motion;
        let seen = match (
            project_marks(servo.intrinsics(), &predicted, servo.marks()),
            project_marks(servo.intrinsics(), &tracked, servo.marks()),
        ) {
            (Ok(a), Ok(b)) => std::array::from_fn(|j| image[j] + (a[j] - b[j])),
            // A predicted mark behind the camera: the step's depth test on the predicted pose stops.
            _ => *image,
        };
        servo.step(&mut self.state, &seen, &mut Given(predicted))
    }
}
