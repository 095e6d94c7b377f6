//! The grasp loop as a small state machine: phases pre-grasp → grasp → close, fed one frame at a time.
//!
//! Each frame: the marks (measured, or found and tracked in the image), the loss policy, one supervised
//! servo step `T = g Ĵ⁺ (s* − s)` (`servo::Supervisor`: the input checks, the stale-frame watchdog on the
//! frame stamps, and the Smith predictor that servos on the pose at the moment the command acts, for any
//! latency in seconds), the keep-out ([`crate::guard`]) and the twist to command. While a mark is missing
//! the twist decelerates to rest within the acceleration limits and then waits at rest (never dead
//! reckoning at speed). The pre-grasp is a pass-through waypoint (`servo::PassThrough`): once the marks are
//! within a few pixels of its goal image the grasp's goal is taken, the pose estimate and the twist kept
//! (without the rule, converging at the pre-grasp switches). Converging at the grasp ends the loop in the
//! close phase (the driver closes the fingers). In images, the pose predicted for the next frame from the
//! commands in effect predicts where the tracker looks.

use crate::approach_filter::ApproachFilter;
use crate::camera_only::CameraOnly;
use crate::config::CellConfig;
use crate::error::CellError;
use crate::goal::Goals;
use crate::guard::KeepOutGuard;
use crate::observe::{MarkTiming, Observation, Observer};
use crate::pose_tracker::AnyPoseTracker;
use crate::stop::StopReason;
use geometry::{Intrinsics, Point2, Point3, Pose, Twist, Vec6};
use robot::Arm;
use servo::{Goal, Servo, ServoState, StepError, StepOutput, Supervisor, SupervisorConfig, estimate_pose};
use std::time::Instant;

mod retarget;

/// The loop's phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Servoing to the pre-grasp (backed off along the approach axis).
    PreGrasp,
    /// Servoing to the grasp.
    Grasp,
    /// At the grasp: the fingers close (the driver's part).
    Close,
}

impl Phase {
    /// 1, 2 or 3, as in reports and traces.
    pub fn number(&self) -> u8 {
        match self {
            Self::PreGrasp => 1,
            Self::Grasp => 2,
            Self::Close => 3,
        }
    }
}

/// Where the loop is after a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Status {
    /// Servoing: send the twist.
    Running,
    /// The pre-grasp is reached; the next frame starts the grasp phase (no command this frame).
    PreGraspReached,
    /// The grasp is reached: close the fingers (the twist is zero from now on).
    Converged,
    /// Stopped without converging (the twist is zero from now on).
    Stopped(StopReason),
}

impl Status {
    /// `running`, `pre_grasp_reached`, `converged` or `stopped`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Running => "running",
            Self::PreGraspReached => "pre_grasp_reached",
            Self::Converged => "converged",
            Self::Stopped(_) => "stopped",
        }
    }
}

/// One frame in.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// Time stamp (s); carried to the output (the predictions use `servo.period_s`).
    pub stamp_s: f64,
    /// The image, the measured marks, or nothing.
    pub observation: Observation<'a>,
    /// The arm's joint readings (rad), when available: with an [`ArmPrior`] they give the rough pose that
    /// the first image's labelling keeps near.
    pub joints: Option<[f64; 6]>,
}

/// Seconds spent on one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timing {
    /// The marks (detection or tracking in the image).
    pub marks: MarkTiming,
    /// The first pose estimate (the frame that starts the servo).
    pub pose_init_s: Option<f64>,
    /// The servo step.
    pub step_s: Option<f64>,
}

/// One frame out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// The frame's time stamp (s).
    pub stamp_s: f64,
    /// The gripper's body twist to command, in G (m/s, rad/s); zero unless running.
    pub twist: Twist,
    /// Running, pre-grasp reached, converged or stopped.
    pub status: Status,
    /// The phase this frame served.
    pub phase: Phase,
    /// The marks measured in this frame (px; `None`: not seen).
    pub measured: [Option<Point2>; 4],
    /// RMS of the measured `s* − s` (px); NaN without a servo step in this frame.
    pub error_px: f64,
    /// Planned mode: the path's time parameter after this frame (0 before the first step).
    pub tau: f64,
    /// The servo step of this frame, when one was taken.
    pub step: Option<StepOutput>,
    /// Seconds spent.
    pub timing: Timing,
}

/// The arm's rough kinematics and the camera's pose in the arm's base frame: with joint readings they give
/// the prior `camera_T_gripper = camera_T_base · base_T_gripper(q)` that the first labelling keeps near.
#[derive(Debug, Clone)]
pub struct ArmPrior {
    /// The controller's model of the arm.
    pub arm: Arm,
    /// The camera's pose guess, `camera_T_base`.
    pub camera_T_base: Pose,
}

/// The grasp loop fed one frame at a time.
#[derive(Debug, Clone)]
pub struct Controller {
    config: CellConfig,
    goals: Goals,
    intrinsics: Intrinsics,
    marks: [Point3; 4],
    arm: Option<ArmPrior>,
    camera_only: Option<CameraOnly>,
    servo: Servo<4>,
    /// The grasp phase's servo (its goal checked with the first phase's, so the switch cannot fail).
    grasp: Servo<4>,
    phase: Phase,
    status: Status,
    supervisor: Option<Supervisor<4>>,
    keep_out: Option<KeepOutGuard>,
    pose_tracker: AnyPoseTracker,
    observer: Observer,
    frames: u32,
    iterations: u32,
    /// The twist last sent (G): after a stop the loop brakes from it to rest within the acceleration
    /// limits.
    sent: Vec6,
    /// Planned mode: the path last checked against the keep-out ([`crate::route`]).
    routed: Option<servo::PosePath>,
    /// Planned mode: the intrusion into the grown keep-out the path started in, which its motion may stay
    /// within (`KeepOutGuard::check_estimated`) until the path's time parameter has passed the
    /// first of the pair, where the path has left it with room to spare ([`crate::route::Routed`]).
    allowed: Option<(f64, servo::Intrusion)>,
    /// Periods in a row the keep-out's past-the-grasp refusal was braked through ([`PAST_GRASP_HOLDS`]).
    holds: u32,
    /// The tracked poses filtered over the approach, for the keep-out ([`crate::approach_filter`]).
    approach_filter: Option<crate::approach_filter::ApproachFilter>,
}

/// A motion refused for running past the grasp along the corridor brakes for up to this many periods in a
/// row before the loop stops: the refusal comes from one frame's estimate of the depth (its noise reaches
/// the corridor's overshoot allowance now and then at the grasp), the braking is the motion the stop would
/// make, and the next frames' estimates decide.
pub const PAST_GRASP_HOLDS: u32 = 5;

/// What a servo step asks for.
enum Step {
    Twist(Vec6),
    PhaseDone,
}

impl Controller {
    /// A controller servoing to `goals` with the controller's intrinsics `intrinsics` and the marks' model
    /// `marks` (G, m, `B_1..B_4`).
    pub fn new(
        config: CellConfig,
        goals: Goals,
        intrinsics: Intrinsics,
        marks: [Point3; 4],
    ) -> Result<Self, CellError> {
        config.validate()?;
        intrinsics.validate().map_err(CellError::Intrinsics)?;
        if let Some(j) = marks.iter().position(|m| !m.iter().all(|v| v.is_finite())) {
            return Err(CellError::MarkModel(j));
        }
        let phase = if goals.pre_grasp.is_some() { Phase::PreGrasp } else { Phase::Grasp };
        let goal = goals.pre_grasp.unwrap_or(goals.grasp);
        Ok(Self {
            servo: Self::servo_for(&config, phase, goal, intrinsics, marks)?,
            grasp: Self::servo_for(&config, Phase::Grasp, goals.grasp, intrinsics, marks)?,
            observer: Observer::new(&config.marks, config.max_lost_frames).map_err(CellError::Marks)?,
            pose_tracker: AnyPoseTracker::new(config.pose_tracker, config.servo.noise_px),
            config,
            goals,
            intrinsics,
            marks,
            arm: None,
            camera_only: None,
            phase,
            status: Status::Running,
            supervisor: None,
            keep_out: None,
            frames: 0,
            iterations: 0,
            sent: Vec6::zeros(),
            routed: None,
            allowed: None,
            holds: 0,
            approach_filter: None,
        })
    }

    /// The same controller with the arm's rough kinematics for the first labelling.
    pub fn with_arm_prior(mut self, prior: ArmPrior) -> Self {
        self.arm = Some(prior);
        self
    }

    /// The same controller for a cell without joint readings ([`CameraOnly`]): the first image's marks
    /// labelled near the goal pose, a zero twist while a mark is missing.
    pub fn camera_only(mut self, rules: CameraOnly) -> Self {
        self.camera_only = Some(rules);
        self.observer.near_goal = Some(rules.label_max_angle_rad);
        self
    }

    /// The same controller with a keep-out: a twist whose motion (then the stop) would pass below the table
    /// or into the object outside the approach corridor stops the loop instead (`keep_out`).
    pub fn with_keep_out(mut self, guard: KeepOutGuard) -> Self {
        self.keep_out = Some(guard);
        self
    }

    /// The servo of a phase: the pre-grasp needs no averaging before stopping (the grasp's sets the pose).
    fn servo_for(
        config: &CellConfig,
        phase: Phase,
        goal: Goal<4>,
        k: Intrinsics,
        marks: [Point3; 4],
    ) -> Result<Servo<4>, CellError> {
        Servo::new(Self::phase_config(config, phase), marks, k, goal).map_err(|e| match e {
            servo::ServoError::Intrinsics(e) => CellError::Intrinsics(e),
            servo::ServoError::Config { field } => CellError::Servo(field),
            servo::ServoError::NonFiniteMark { mark } => CellError::MarkModel(mark),
            e => CellError::Goal(e),
        })
    }

    /// The servo parameters of a phase: the pre-grasp's without the averaging before stopping.
    fn phase_config(config: &CellConfig, phase: Phase) -> servo::ServoConfig {
        if phase == Phase::PreGrasp { config.servo.without_finishing() } else { config.servo }
    }

    /// The servo of the grasp phase: the current one's marks and intrinsics, the grasp's goal.
    fn grasp_servo(&self) -> Servo<4> {
        self.grasp
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The status after the last frame: running, converged or stopped (a frame budget spent by the last
    /// command shows here before the next frame).
    pub fn status(&self) -> Status {
        self.status
    }

    /// The goal being servoed to.
    pub fn goal(&self) -> &Goal<4> {
        self.servo.goal()
    }

    /// The goals.
    pub fn goals(&self) -> &Goals {
        &self.goals
    }

    /// The servo's state (`None` before the first measured frame).
    pub fn state(&self) -> Option<&ServoState<4>> {
        self.supervisor.as_ref().map(|s| &s.state)
    }

    /// Servo steps taken.
    pub fn iterations(&self) -> u32 {
        self.iterations
    }

    /// Frames commanded.
    pub fn frames(&self) -> u32 {
        self.frames
    }

    /// The frame budget across phases: `max_frames`, or without it the configuration's default
    /// ([`CellConfig::frame_budget`]) plus the grasp servo's budget beyond `servo.max_iterations` (the
    /// frames the noise sets at the grasp, `servo::Servo::iteration_budget`).
    pub fn frame_budget(&self) -> u32 {
        let extra = self.grasp.iteration_budget().saturating_sub(self.config.servo.max_iterations);
        match self.config.max_frames {
            Some(frames) => frames,
            None => self.config.frame_budget().saturating_add(extra),
        }
    }

    /// Frames with a mark missing.
    pub fn frames_with_lost_mark(&self) -> u32 {
        self.observer.frames_with_lost_mark
    }

    /// One frame, commanded at its own time stamp: the twist to command and the status.
    pub fn on_frame(&mut self, frame: &Frame<'_>) -> Output {
        self.on_frame_at(frame, frame.stamp_s)
    }

    /// One frame at loop time `now_s` (s, the frames' clock; `>=` the frame's stamp): the twist to command
    /// now and the status. A frame whose stamp was seen before is no news (the watchdog decelerates, then
    /// gives the zero twist after `stale_periods` periods).
    pub fn on_frame_at(&mut self, frame: &Frame<'_>, now_s: f64) -> Output {
        let mut out = Output {
            stamp_s: frame.stamp_s,
            twist: Twist::default(),
            status: self.status,
            phase: self.phase,
            measured: [None; 4],
            error_px: f64::NAN,
            tau: self.state().map_or(0.0, |s| s.tau),
            step: None,
            timing: Timing::default(),
        };
        if self.status != Status::Running {
            out.twist = self.brake();
            return out;
        }
        let seen = match self.measure(frame, &mut out) {
            Ok(s) => s,
            Err(r) => return self.stop(out, r),
        };
        let twist = match seen {
            None if self.camera_only.is_some() => Vec6::zeros(),
            None => self.decelerate(now_s),
            Some(s) => match self.servo_step(&s, frame.stamp_s, now_s, &mut out) {
                Ok(Step::Twist(t)) => t,
                Ok(Step::PhaseDone) => return self.finish_phase(out),
                Err(r) => return self.stop(out, r),
            },
        };
        let twist = match self.keep_out_twist(twist, now_s) {
            Ok(t) => t,
            Err(r) => return self.stop(out, StopReason::KeepOut(r)),
        };
        self.command(twist, now_s, &mut out);
        out
    }

    /// Without marks: the deceleration to rest within the acceleration limits, then rest.
    fn decelerate(&mut self, now_s: f64) -> Vec6 {
        self.supervisor
            .as_mut()
            .map_or(Vec6::zeros(), |s| s.without_marks(&self.servo, now_s).twist.to_vector())
    }

    /// The twist to send under the keep-out: `twist` when its motion then the stop is clear; else, where
    /// slowing down is allowed ([`Self::may_slow`]), the fastest of `twist / 2ᵏ` (`k = 1..=3`, within the
    /// acceleration limits of the twist last sent) whose motion is clear, recorded as the period's twist;
    /// past the grasp, the braking for up to [`PAST_GRASP_HOLDS`] periods in a row; else the intrusion
    /// (the loop stops and brakes).
    fn keep_out_twist(&mut self, twist: Vec6, now_s: f64) -> Result<Vec6, servo::Intrusion> {
        // The pose and its errors do not depend on the twist: estimated once for every candidate.
        let Some((pose, std)) = self.keep_out_pose() else { return Ok(twist) };
        let allowed = self.path_allowance();
        let Some(first) = self.keep_out_intrusion(&pose, &std, &twist, allowed) else {
            self.holds = 0;
            return Ok(twist);
        };
        let cfg = self.config.servo;
        if matches!(first, servo::Intrusion::PastGrasp { .. }) && self.holds < PAST_GRASP_HOLDS {
            self.holds += 1;
            let brake = servo::decelerate_to_rest(&self.sent, &cfg.limits, cfg.period_s);
            if let Some(sup) = &mut self.supervisor {
                sup.replace_twist(now_s, &brake);
            }
            return Ok(brake);
        }
        if !self.may_slow() {
            return Err(first);
        }
        for f in [0.5, 0.25, 0.125] {
            let slower = cfg.limits.apply(&(twist * f), &self.sent, cfg.period_s);
            if self.keep_out_intrusion(&pose, &std, &slower, allowed).is_none() {
                if let Some(sup) = &mut self.supervisor {
                    sup.replace_twist(now_s, &slower);
                }
                return Ok(slower);
            }
        }
        Err(first)
    }

    /// Along the planned path ([`Self::may_slow`]): the intrusion into the grown keep-out the path started
    /// in, until the path has left it (the time the route gave).
    fn path_allowance(&self) -> Option<servo::Intrusion> {
        let tau = self.state()?.tau;
        self.allowed.filter(|(until, _)| self.may_slow() && tau < *until).map(|(_, i)| i)
    }

    /// Whether the keep-out may slow the motion down rather than stop it: only along the planned path
    /// (`planned` mode, before its end), whose geometry is fixed in advance, so that a slower motion passes
    /// the object along it. The image laws push on toward their goal: slowed each time the guard refuses,
    /// they creep toward the object through the pose's noise (docs/experiments.md), so they stop.
    fn may_slow(&self) -> bool {
        self.config.servo.mode == servo::JacobianMode::Planned
            && self.state().is_some_and(|s| s.path.is_some() && s.tau < 1.0)
    }

    /// The keep-out's verdict on commanding `twist` from the pose it acts on: the filtered pose
    /// (`servo::Servo::filtered_pose_with_std`; one frame's depth is off by centimetres at 1 px of noise,
    /// which near the grasp reads as an intrusion that is not there), the tracked one before the filter
    /// starts, with the object's box grown by that pose's uncertainty (`cell::guard`); the motion may stay
    /// within `allowed` ([`Self::path_allowance`]).
    fn keep_out_intrusion(
        &self,
        pose: &Pose,
        std: &servo::PoseStd,
        twist: &Vec6,
        allowed: Option<servo::Intrusion>,
    ) -> Option<servo::Intrusion> {
        let cfg = &self.config.servo;
        self.keep_out.as_ref()?.check_estimated(pose, std, twist, &cfg.limits, cfg.period_s, allowed)
    }

    /// The supervised loop's parameters.
    fn supervisor_config(&self) -> SupervisorConfig {
        SupervisorConfig {
            latency_s: self.config.latency_seconds(),
            stale_periods: self.config.stale_periods,
        }
    }

    fn measure(&mut self, frame: &Frame<'_>, out: &mut Output) -> Result<Option<[Point2; 4]>, StopReason> {
        let arm = &self.arm;
        let goal = self.camera_only.map(|_| self.servo.goal().camera_T_gripper);
        let prior = || match (arm, frame.joints) {
            (Some(a), Some(q)) => Some(a.camera_T_base * a.arm.forward(&q)),
            _ => goal,
        };
        self.observer.observe(
            &frame.observation,
            &mut out.measured,
            &mut out.timing.marks,
            prior,
            &self.intrinsics,
            &self.marks,
        )
    }

    fn servo_step(
        &mut self,
        s: &[Point2; 4],
        frame_s: f64,
        now_s: f64,
        out: &mut Output,
    ) -> Result<Step, StopReason> {
        let loop_config = self.supervisor_config();
        let sup = match &mut self.supervisor {
            Some(sup) => sup,
            None => {
                let t0 = Instant::now();
                let (p, _) =
                    estimate_pose(&self.intrinsics, &self.marks, s).map_err(StopReason::NoInitialPose)?;
                out.timing.pose_init_s = Some(t0.elapsed().as_secs_f64());
                let sup = Supervisor::new(ServoState::new(p), loop_config)
                    .map_err(|_| StopReason::Refused(StepError::Config { field: "latency_s" }))?;
                self.supervisor.insert(sup)
            }
        };
        let t0 = Instant::now();
        let supervised =
            sup.step(&self.servo, s, frame_s, now_s, &mut self.pose_tracker).map_err(|e| match e {
                StepError::NonFiniteImage { .. } => StopReason::Servo(servo::StopReason::BadMeasurement),
                e => StopReason::Refused(e),
            })?;
        let Some(step) = supervised.step else {
            // The frame is no news: the watchdog's deceleration or zero twist.
            return Ok(Step::Twist(supervised.twist.to_vector()));
        };
        out.timing.step_s = Some(t0.elapsed().as_secs_f64());
        if self.keep_out.is_some() {
            let cfg = &self.config.servo;
            ApproachFilter::take_frame(&mut self.approach_filter, sup, cfg, &self.intrinsics, &self.marks);
        }
        if let Some(path) = sup.state.path
            && self.routed != Some(path)
            && let Some(guard) = &self.keep_out
        {
            // A path just planned: routed around the keep-out where the straight one passes through it.
            let routed = crate::route::route(guard, &self.servo, &path);
            sup.state.path = Some(routed.path);
            self.routed = Some(routed.path);
            let (pose, std) = self.servo.filtered_pose_with_std(&sup.state);
            let start = guard.intrusion_at(&pose, &std);
            self.allowed = start.filter(|_| routed.leaves_at > 0.0).map(|s| (routed.leaves_at, s));
        }
        self.iterations += 1;
        out.step = Some(step);
        out.error_px = step.error_px;
        out.tau = sup.state.tau;
        if self.observer.tracks_images()
            && let Some((_, tracked)) = sup.frame_pose()
        {
            self.observer.set_offsets(s, &self.intrinsics, &tracked, &self.marks);
        }
        match step.status {
            servo::Status::Running => {
                self.pass_waypoint(s);
                Ok(Step::Twist(step.twist.to_vector()))
            }
            servo::Status::Converged => {
                sup.state = sup.state.restart();
                self.observer.predicted = None;
                Ok(Step::PhaseDone)
            }
            servo::Status::Stopped(r) => Err(StopReason::Servo(r)),
        }
    }

    /// The pre-grasp as a pass-through waypoint: once the marks `s` are close enough to its goal image, the
    /// next frame servos to the grasp (this frame's twist, toward the pre-grasp, is still sent).
    fn pass_waypoint(&mut self, s: &[Point2; 4]) {
        let Some(rule) = self.config.pass_through else { return };
        if self.phase != Phase::PreGrasp
            || !rule.reached(&self.servo.goal().image, s, self.config.servo.noise_px)
        {
            return;
        }
        self.phase = Phase::Grasp;
        self.servo = self.grasp_servo();
        if let Some(sup) = &mut self.supervisor {
            sup.state = sup.state.restart();
        }
    }

    fn finish_phase(&mut self, mut out: Output) -> Output {
        // No command is sent this frame: the next phase (or the brake) starts from rest.
        self.sent = Vec6::zeros();
        if self.phase == Phase::PreGrasp {
            self.phase = Phase::Grasp;
            self.servo = self.grasp_servo();
            out.status = Status::PreGraspReached;
        } else {
            self.phase = Phase::Close;
            self.status = Status::Converged;
            out.status = Status::Converged;
        }
        out
    }

    fn stop(&mut self, mut out: Output, reason: StopReason) -> Output {
        self.status = Status::Stopped(reason);
        out.status = self.status;
        out.twist = self.brake();
        out
    }

    /// After a stop: the next period of the deceleration to rest from the twist last sent, within the
    /// acceleration limits (the stop the keep-out's prediction assumed), then rest. Converged: rest.
    fn brake(&mut self) -> Twist {
        let cfg = &self.config.servo;
        self.sent = match self.status {
            Status::Stopped(_) => servo::decelerate_to_rest(&self.sent, &cfg.limits, cfg.period_s),
            _ => Vec6::zeros(),
        };
        Twist::from_vector(&self.sent)
    }

    /// Whether the loop has stopped and its twist is at rest (nothing more to command).
    pub fn at_rest(&self) -> bool {
        match self.status {
            Status::Running | Status::PreGraspReached => false,
            Status::Stopped(_) => self.sent == Vec6::zeros(),
            Status::Converged => true,
        }
    }

    /// The keep-out guard, when the loop has one.
    pub fn keep_out(&self) -> Option<&KeepOutGuard> {
        self.keep_out.as_ref()
    }

    /// The pose the keep-out checks (`camera_T_gripper`, the filtered estimate the next command acts on)
    /// and its RMS errors: of the servo's filtered stop (`servo::Servo::filtered_pose_with_std`) and of the
    /// approach's pose filter ([`crate::approach_filter`]), the one with the smaller translation error;
    /// `None` before the first servo step.
    pub fn keep_out_pose(&self) -> Option<(Pose, servo::PoseStd)> {
        let sup = self.supervisor.as_ref()?;
        let servo = self.servo.filtered_pose_with_std(&sup.state);
        let approach = self.approach_filter.as_ref().and_then(|f| f.pose_for(sup));
        Some(match approach {
            Some(a) if a.1.translation_m < servo.1.translation_m => a,
            _ => servo,
        })
    }

    /// Commands `twist`: the next frame's prediction (images), the frame budget.
    fn command(&mut self, twist: Vec6, now_s: f64, out: &mut Output) {
        if self.observer.tracks_images()
            && let Some(next) =
                self.supervisor.as_ref().and_then(|s| s.pose_at(now_s + self.config.servo.period_s))
        {
            // The pose predicted for the next frame from the commands in effect (the latency included).
            self.observer.predict(&self.intrinsics, &next, &self.marks);
        }
        self.frames += 1;
        if self.frames >= self.frame_budget() {
            self.status = Status::Stopped(StopReason::FrameBudget);
        }
        self.sent = twist;
        out.twist = Twist::from_vector(&twist);
        out.status = Status::Running;
        out.tau = self.state().map_or(0.0, |s| s.tau);
    }
}
