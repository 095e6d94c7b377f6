//! The simulated grasp: a fixed camera watches the gripper of a simulated arm, and the cell runtime's
//! controller (`cell::Controller`) drives it to the pre-grasp, then to the grasp; then the fingers close.
//! This module is the driver: its camera renders frames (or, with `camera.observations = "ideal"`, gives
//! noisy analytic projections of the marks), its arm integrates the commanded twists (with the scenario's
//! latency), and it records the truth (trace, collisions, errors). The controller sees only the frames, its
//! intrinsics guess and its (inexact) model of the arm; the loop's logic (acquisition, tracking, the
//! lost-mark policy, the phases, the stop reasons) is the controller's.

use crate::approach::Approach;
use crate::error::{BadScenario, Infeasible};
use crate::goal::{Goals, ObjectLocalization, rms};
use crate::keep_out::keep_out_guard;
use crate::observe::{RenderedCamera, median};
use crate::report::{
    GraspError, GraspHold, GraspReport, LocalizationReport, RenderedTimings, Report, Seeds, Timings, TraceRow,
};
use crate::scenario::Scenario;
use crate::scenario::{Observations, TrackerKind};
use crate::stop::RunStop;
pub use crate::world::{CONTACT_TOLERANCE_M, SimError, World};
use cell::{
    ArmPrior, CellConfig, Controller, Frame, Observation, Output, PoseTrackerKind, Status, StopReason,
};
use geometry::{Point2, Pose, Vec3, Vec6, se3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use servo::JacobianMode;
use std::collections::VecDeque;
use std::time::Instant;

/// A finished simulation.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The report.
    pub report: Report,
    /// The per-iteration trace.
    pub trace: Vec<TraceRow>,
    /// The phase in which the run ended (1 pre-grasp, 2 grasp, 3 closing).
    pub phase: u8,
    /// The initial RMS image error (true marks against the pre-grasp goal, px).
    pub initial_error_px: f64,
    /// The Jacobian mode used.
    pub mode: JacobianMode,
    /// The object localization behind `s*` (`grasp.goal_source = "localization"`), for the overlay.
    pub localization: Option<crate::goal::ObjectLocalization>,
    /// The world the run played in (true arm, camera, object, grasp): what the report draws from.
    pub world: std::sync::Arc<World>,
    /// The true arm's joint angles at the start (rad).
    pub start_joints: [f64; 6],
}

fn pairs(s: &[Point2; 4]) -> [[f64; 2]; 4] {
    s.map(|p| [p.x, p.y])
}

/// Runs a scenario (with an optional override of the Jacobian mode).
pub fn run(scenario: &Scenario, mode: Option<JacobianMode>) -> Result<Outcome, SimError> {
    run_with(scenario, mode, None)
}

/// How the servo loop ended.
enum End {
    Converged,
    Stopped(RunStop),
}

/// Figures the loop gathers against the truth, and its timings.
#[derive(Default)]
struct Tally {
    largest_dz: f64,
    min_margin: f64,
    collisions: u32,
    in_collision: bool,
    max_mark_error: f64,
    last_measured: f64,
    step_times: Vec<f64>,
    track_times: Vec<f64>,
    detect_seconds: f64,
    pose_init_seconds: f64,
}

/// The simulated cell around the controller: the true arm at joints `q`, its command latency, the camera.
struct Cell<'w> {
    world: &'w std::sync::Arc<World>,
    camera: Option<RenderedCamera>,
    controller: Controller,
    rng: ChaCha8Rng,
    noise: Normal<f64>,
    q: [f64; 6],
    arm: DelayLine,
    tick: u32,
    phase: u8,
    z0: f64,
    start_rotation_deg: f64,
    tally: Tally,
    trace: Vec<TraceRow>,
    /// The intrinsics from the approach's frames and the goal recomputed with them.
    approach: Approach,
    /// Called after every period (audits of the loop).
    probe: &'w mut dyn FnMut(&Tick<'_>),
}

/// What a probe of [`run_probed`] sees after each control period.
pub struct Tick<'a> {
    /// The world (the truth).
    pub world: &'a World,
    /// The controller, after the frame.
    pub controller: &'a Controller,
    /// Its output for the frame.
    pub output: &'a Output,
    /// The true arm's joints after the period (rad).
    pub joints: [f64; 6],
}

/// The controller's configuration for a world: the scenario's servo parameters (with the mode override),
/// the noise it expects on its marks, the loss policy, the latency and the pose tracker.
fn cell_config(world: &World, mode: Option<JacobianMode>) -> CellConfig {
    let sc = &world.scenario;
    let rendered = sc.camera.observations == Observations::Rendered;
    let mut servo = sc.servo;
    if let Some(m) = mode {
        servo.mode = m;
    }
    if servo.noise_px == 0.0 {
        // The noise the servo expects on its marks: the analytic noise, or the tracker's centroid noise.
        servo.noise_px = if rendered { cell::acquire::TRACKED_MARK_NOISE_PX } else { sc.camera.noise_px };
    }
    CellConfig {
        servo,
        max_lost_frames: sc.camera.max_lost_frames,
        latency_periods: sc.arm.latency_periods,
        max_frames: None,
        pose_tracker: match sc.pose_tracker {
            TrackerKind::Paraperspective => PoseTrackerKind::Paraperspective,
            TrackerKind::GaussNewton => PoseTrackerKind::GaussNewton,
        },
        marks: cell::mark_config(),
        latency_s: sc.arm.latency_s,
        ..CellConfig::default()
    }
}

/// The commands on their way to the arm: each acts `latency_s` after its issue, until the next one acts
/// (a true continuous delay: fractions of a period included).
struct DelayLine {
    latency_s: f64,
    /// The command acting now.
    acting: Vec6,
    /// The commands issued and not acting yet, with the time they start to act (s).
    pending: VecDeque<(f64, Vec6)>,
}

impl DelayLine {
    /// Whether every command acting or on its way is the zero twist.
    fn at_rest(&self) -> bool {
        self.acting == Vec6::zeros() && self.pending.iter().all(|(_, t)| *t == Vec6::zeros())
    }

    /// The command issued at `now_s`, then the pieces `(duration, twist)` of the period `[now_s, now_s +
    /// dt)` in order.
    fn period(&mut self, now_s: f64, dt: f64, twist: Vec6) -> Vec<(f64, Vec6)> {
        self.pending.push_back((now_s + self.latency_s, twist));
        let end = now_s + dt;
        let mut pieces = Vec::with_capacity(2);
        let mut t = now_s;
        // A command acts from its start; the slack absorbs the rounding of whole-period latencies.
        while let Some(&(start, next)) = self.pending.front() {
            if start > end - 1e-9 * dt {
                break;
            }
            let start = start.max(t);
            if start > t + 1e-9 * dt {
                pieces.push((start - t, self.acting));
            }
            t = start;
            self.acting = next;
            self.pending.pop_front();
        }
        pieces.push((end - t, self.acting));
        pieces
    }
}

/// Runs a scenario with optional overrides of the Jacobian mode and of the observation source.
pub fn run_with(
    scenario: &Scenario,
    mode: Option<JacobianMode>,
    observations: Option<Observations>,
) -> Result<Outcome, SimError> {
    run_guarded(scenario, mode, observations, true)
}

/// [`run_with`], with the controller's keep-out guard (`cell::KeepOutGuard`) on or off: off, a run shows
/// whether the motion a keep-out stop refused would have hit the table or the object (an audit of the
/// guard's stops; a cell always runs with it).
pub fn run_guarded(
    scenario: &Scenario,
    mode: Option<JacobianMode>,
    observations: Option<Observations>,
    keep_out: bool,
) -> Result<Outcome, SimError> {
    run_probed(scenario, mode, observations, keep_out, &mut |_| {})
}

/// [`run_guarded`] with `probe` called after every control period.
pub fn run_probed(
    scenario: &Scenario,
    mode: Option<JacobianMode>,
    observations: Option<Observations>,
    keep_out: bool,
    probe: &mut dyn FnMut(&Tick<'_>),
) -> Result<Outcome, SimError> {
    let t_start = Instant::now();
    let mut world = World::new(scenario)?;
    if let Some(o) = observations {
        world.scenario.camera.observations = o;
    }
    let world = std::sync::Arc::new(world);
    let sc = &world.scenario;
    let config = cell_config(&world, mode);
    let q_pre = world.pregrasp_joints()?;
    world.grasp_joints(&q_pre)?;
    let q = world.start(&q_pre)?;
    let mut rng = ChaCha8Rng::seed_from_u64(sc.camera.seed);
    let noise = Normal::new(0.0, sc.camera.noise_px.max(1e-300)).map_err(BadScenario::Noise)?;
    // Goal images: through the true camera (plus the optional goal noise), or from the alignment.
    let goals = Goals::new(&world, &mut rng)?;
    let mut controller = Controller::new(config, goals.goals, goals.intrinsics, world.controller_marks)
        .map_err(BadScenario::Controller)?
        .with_arm_prior(ArmPrior { arm: world.model_arm.clone(), camera_T_base: world.camera_T_base });
    if keep_out {
        controller = controller.with_keep_out(keep_out_guard(&world, &goals.goals.grasp.camera_T_gripper));
    }
    let start_pose = world.true_arm.forward(&q);
    let first_goal = goals.goals.phases().next().unwrap_or(&goals.goals.grasp).image;
    let initial_error_px = world.true_image(&start_pose).map_or(f64::NAN, |s| rms(&s, &first_goal));
    let mut cell = Cell {
        world: &world,
        camera: (sc.camera.observations == Observations::Rendered).then(|| RenderedCamera::new(&world)),
        controller,
        rng,
        noise,
        q,
        arm: DelayLine {
            latency_s: sc.arm.latency_seconds(sc.servo.period_s),
            acting: Vec6::zeros(),
            pending: VecDeque::new(),
        },
        tick: 0,
        phase: 1,
        z0: (world.camera_T_base * start_pose * world.marks_centroid()).z,
        start_rotation_deg: se3::distance(&start_pose, &world.base_T_pregrasp).0.to_degrees(),
        tally: Tally { min_margin: f64::INFINITY, last_measured: f64::NAN, ..Tally::default() },
        trace: Vec::new(),
        approach: Approach::new(&world, &goals),
        probe,
    };
    let end = cell.servo_loop(&goals)?;
    let mut outcome = cell.finish(end, &goals, config.servo.mode, t_start);
    outcome.initial_error_px = initial_error_px;
    outcome.localization = goals.localization;
    outcome.start_joints = q;
    Ok(outcome)
}

impl Cell<'_> {
    /// Frames until the controller converges or something stops the run.
    fn servo_loop(&mut self, goals: &Goals) -> Result<End, SimError> {
        loop {
            self.phase = self.controller.phase().number();
            let base_T_g = self.world.true_arm.forward(&self.q);
            let Some(s_true) = self.world.true_image(&base_T_g) else {
                return Ok(End::Stopped(RunStop::MarkBehindCamera));
            };
            for p in &s_true {
                self.tally.min_margin = self.tally.min_margin.min(self.world.k_true.border_margin(p));
            }
            let dropped = self.rng.random::<f64>() < self.world.scenario.camera.drop_rate;
            let Some(out) = self.frame(dropped, &s_true, &base_T_g) else {
                return Ok(End::Stopped(RunStop::MarksNotFound));
            };
            self.tally.record(&out, &s_true);
            let now_s = self.tick as f64 * self.world.scenario.servo.period_s;
            self.approach.record(self.world, &self.q, &out.measured);
            self.approach.after_frame(self.world, goals, &mut self.controller, now_s);
            match out.status {
                Status::Running => {}
                Status::PreGraspReached => continue,
                Status::Converged => return Ok(End::Converged),
                Status::Stopped(StopReason::NoInitialPose(e)) => {
                    return Err(Infeasible::NoInitialPose(e).into());
                }
                Status::Stopped(r) => return self.brake(out, r),
            }
            self.move_arm(&out, dropped, &s_true)?;
            if self.world.true_arm.check_limits(&self.q).is_err() {
                return Ok(End::Stopped(RunStop::JointLimit));
            }
            if let Status::Stopped(r) = self.controller.status() {
                let frame = self.missing_frame();
                let out = self.controller.on_frame(&frame);
                return self.brake(out, r);
            }
        }
    }

    /// After the controller's stop `reason`: the arm carries out the braking the controller commands
    /// (`out` is its first period) and the commands still on their way, until it is at rest.
    fn brake(&mut self, mut out: Output, reason: StopReason) -> Result<End, SimError> {
        // Far more than the deceleration from the speed limits plus the latency take.
        for _ in 0..250 {
            if self.controller.at_rest() && self.arm.at_rest() {
                break;
            }
            let s_true = self.world.true_image(&self.world.true_arm.forward(&self.q));
            self.move_arm(&out, false, &s_true.unwrap_or([Point2::origin(); 4]))?;
            if self.world.true_arm.check_limits(&self.q).is_err() {
                return Ok(End::Stopped(RunStop::JointLimit));
            }
            let frame = self.missing_frame();
            out = self.controller.on_frame(&frame);
        }
        Ok(End::Stopped(RunStop::Cell(reason)))
    }

    /// A frame without an observation, at the current tick.
    fn missing_frame(&self) -> Frame<'static> {
        Frame {
            stamp_s: self.tick as f64 * self.world.scenario.servo.period_s,
            observation: Observation::Missing,
            joints: Some(self.q),
        }
    }

    /// This frame's observation handed to the controller: noisy analytic marks, or a rendered image
    /// (`None` when it cannot be rendered).
    fn frame(&mut self, dropped: bool, s_true: &[Point2; 4], base_T_g: &Pose) -> Option<Output> {
        let observation = match (&mut self.camera, dropped) {
            (_, true) => Observation::Missing,
            (None, false) => {
                let sigma = self.world.scenario.camera.noise_px;
                let s = if sigma == 0.0 {
                    *s_true
                } else {
                    s_true.map(|p| {
                        Point2::new(
                            p.x + self.noise.sample(&mut self.rng),
                            p.y + self.noise.sample(&mut self.rng),
                        )
                    })
                };
                Observation::Marks(s.map(Some))
            }
            (Some(cam), false) => Observation::Image(cam.render(self.tick, base_T_g).ok()?),
        };
        let frame = Frame {
            stamp_s: self.tick as f64 * self.world.scenario.servo.period_s,
            observation,
            joints: Some(self.q),
        };
        Some(self.controller.on_frame(&frame))
    }

    /// The arm executes for one period the commands acting in it (each `latency` after its issue); the
    /// truth is recorded.
    fn move_arm(&mut self, out: &Output, dropped: bool, s_true: &[Point2; 4]) -> Result<(), SimError> {
        let (world, sc) = (self.world, &self.world.scenario);
        let dt = sc.servo.period_s;
        let mut applied = Vec6::zeros();
        for (duration, twist) in self.arm.period(self.tick as f64 * dt, dt, out.twist.to_vector()) {
            let qd = world
                .model_arm
                .joint_velocities(&self.q, &twist, sc.arm.max_damping, sc.arm.singular_threshold)
                .map_err(Infeasible::Arm)?;
            for i in 0..6 {
                self.q[i] += qd[i] * duration;
            }
            applied = twist;
        }
        self.tick += 1;
        let base_T_g = world.true_arm.forward(&self.q);
        let dz = ((world.camera_T_base * base_T_g * world.marks_centroid()).z - self.z0).abs();
        self.tally.largest_dz = self.tally.largest_dz.max(dz);
        let pen = world.penetration(&base_T_g, sc.gripper.opening_m);
        let colliding = pen > CONTACT_TOLERANCE_M;
        if colliding && !self.tally.in_collision {
            self.tally.collisions += 1;
        }
        self.tally.in_collision = colliding;
        let s_after = world.true_image(&base_T_g).unwrap_or(*s_true);
        let goal = self.controller.goal().image;
        self.trace.push(TraceRow {
            phase: self.phase,
            tick: self.tick,
            dropped,
            tau: out.tau,
            s: out.measured.map(|m| m.map_or([f64::NAN; 2], |p| [p.x, p.y])),
            s_true: pairs(&s_after),
            s_goal: pairs(&goal),
            error_px: rms(&s_after, &goal),
            twist: std::array::from_fn(|i| applied[i]),
            joints: self.q,
            penetration_mm: pen * 1e3,
        });
        (self.probe)(&Tick { world, controller: &self.controller, output: out, joints: self.q });
        Ok(())
    }
}

impl Tally {
    /// A frame's measurements against the truth, and its timings.
    fn record(&mut self, out: &Output, s_true: &[Point2; 4]) {
        for (j, m) in out.measured.iter().enumerate() {
            if let Some(p) = m {
                self.max_mark_error = self.max_mark_error.max((p - s_true[j]).norm());
            }
        }
        if out.step.is_some() {
            self.last_measured = out.error_px;
        }
        let t = &out.timing;
        self.step_times.extend(t.step_s);
        self.track_times.extend(t.marks.track_s);
        self.detect_seconds += t.marks.detect_s.unwrap_or(0.0);
        self.pose_init_seconds += t.pose_init_s.unwrap_or(0.0);
    }
}

impl Cell<'_> {
    /// Closes the fingers after convergence and writes the report.
    fn finish(mut self, end: End, goals: &Goals, mode: JacobianMode, t_start: Instant) -> Outcome {
        let world = self.world;
        let base_T_g = world.true_arm.forward(&self.q);
        let (mut converged, mut stop_reason) = match end {
            End::Converged => (true, "converged"),
            End::Stopped(r) => (false, r.name()),
        };
        // Close the fingers (coupled, symmetric) until the first pad touches the object.
        let mut closed_opening = None;
        if converged {
            self.phase = 3;
            match world.close_fingers(&base_T_g, &mut self.tally.in_collision) {
                Ok((width, n)) => {
                    self.tally.collisions += n;
                    closed_opening = Some(width);
                }
                Err(reason) => {
                    stop_reason = RunStop::Fingers(reason).name();
                    converged = false;
                }
            }
        }
        let timings = self.timings(goals.pose_seconds, t_start);
        let report = Report {
            converged,
            stop_reason: stop_reason.into(),
            iterations: self.controller.iterations(),
            final_image_error_px: final_error(world, &base_T_g, self.phase, self.controller.goals()),
            final_measured_error_px: self.tally.last_measured,
            goal_error_px: rms(&goals.goals.grasp.image, &goals.exact[1]),
            grasp_error: grasp_error(world, &base_T_g),
            largest_depth_change_m: self.tally.largest_dz,
            min_margin_to_image_border_px: self.tally.min_margin,
            collisions: self.tally.collisions,
            observations: world.scenario.camera.observations.name().into(),
            frames_with_lost_mark: self.controller.frames_with_lost_mark(),
            max_mark_error_px: self.tally.max_mark_error,
            timings_us: timings,
            grasp: grasp_report(world, &base_T_g, closed_opening),
            calibration: world.calibration,
            localization: goals.localization.as_ref().map(|l| localization_report(world, goals, l)),
            approach_intrinsics: self.approach.report.take(),
            scenario: world.scenario.name.clone(),
            jacobian_mode: mode.name().into(),
            seeds: Seeds { camera: world.scenario.camera.seed, start: world.scenario.start.random_seed },
            start_rotation_deg: self.start_rotation_deg,
            robot_time_s: self.tick as f64 * world.scenario.servo.period_s,
            tool_version: env!("CARGO_PKG_VERSION").into(),
        };
        Outcome {
            report,
            trace: self.trace,
            phase: self.phase,
            initial_error_px: f64::NAN,
            mode,
            localization: None,
            world: std::sync::Arc::clone(world),
            start_joints: [f64::NAN; 6],
        }
    }

    fn timings(&mut self, goal_pose_seconds: f64, t_start: Instant) -> Timings {
        let t = &mut self.tally;
        t.step_times.sort_by(f64::total_cmp);
        let median_step = t.step_times.get(t.step_times.len() / 2).copied().unwrap_or(f64::NAN);
        let us = |v: Option<f64>| v.map(|x| x * 1e6);
        let rendered = match &mut self.camera {
            Some(c) => RenderedTimings {
                render_median: us(median(&mut c.render_seconds)),
                marks_median: us(median(&mut t.track_times)),
                marks_max: us(t.track_times.last().copied()),
                marks_detection: Some(t.detect_seconds * 1e6),
            },
            None => RenderedTimings::default(),
        };
        Timings {
            total: t_start.elapsed().as_secs_f64() * 1e6,
            servo_step_median: median_step * 1e6,
            servo_step_max: t.step_times.last().copied().unwrap_or(f64::NAN) * 1e6,
            pose_initialization: (goal_pose_seconds + t.pose_init_seconds) * 1e6,
            rendered,
        }
    }
}

/// RMS of the true marks at `base_T_g` against `s*` of the phase the run ended in (the grasp's once
/// closing).
fn final_error(world: &World, base_T_g: &Pose, phase: u8, goals: &cell::Goals) -> f64 {
    let s_final = world.true_image(base_T_g).unwrap_or([Point2::new(f64::NAN, f64::NAN); 4]);
    let goal = match (phase, &goals.pre_grasp) {
        (1, Some(pre)) => pre,
        _ => &goals.grasp,
    };
    rms(&s_final, &goal.image)
}

/// The true final gripper pose against the planned grasp.
fn grasp_error(world: &World, base_T_g: &Pose) -> GraspError {
    let (rot, trans) = se3::distance(base_T_g, &world.base_T_grasp);
    let axis = world.base_T_camera.rotation * Vec3::z();
    let depth = (base_T_g.translation.vector - world.base_T_grasp.translation.vector).dot(&axis).abs();
    GraspError { translation_mm: trans * 1e3, rotation_deg: rot.to_degrees(), depth_mm: depth * 1e3 }
}

/// The grasp: planned or fixed, its quality, and whether it holds at the pose reached (contacts at the
/// reached pose inside the friction cones).
fn grasp_report(world: &World, base_T_g: &Pose, closed_opening: Option<f64>) -> GraspReport {
    let sc = &world.scenario;
    let reached = match (closed_opening, sc.gripper.planning_gripper()) {
        (Some(_), Ok(gripper)) => planning::check_reached_grasp(
            &world.object,
            &world.object_T_grasp,
            &(world.base_T_object.inverse() * base_T_g),
            &gripper,
            sc.grasp.friction,
        )
        .ok(),
        _ => None,
    };
    GraspReport {
        source: if world.planned_grasp.is_some() { "planned" } else { "fixed" }.into(),
        object_T_gripper: se3::to_rows(&world.object_T_grasp),
        epsilon: world.planned_grasp.as_ref().map(|g| g.epsilon),
        score: world.planned_grasp.as_ref().map(|g| g.score),
        planned_opening_mm: world.planned_grasp.as_ref().map(|g| g.opening * 1e3),
        closed_opening_mm: closed_opening.map(|w| w * 1e3),
        reached: reached.as_ref().map(GraspHold::from),
    }
}

fn localization_report(world: &World, goals: &Goals, l: &ObjectLocalization) -> LocalizationReport {
    let (a, b) = (&goals.goals.grasp.image, &goals.exact[1]);
    let loc = &l.located.localization;
    let (rot, trans) = se3::distance(&l.camera_T_object_guess, &(world.camera_T_base * world.base_T_object));
    let object_T_grasp = world.base_T_object.inverse() * world.base_T_grasp;
    LocalizationReport {
        frames: l.frames,
        fused_refused: l.fused_refused.is_some(),
        vertex_matches: loc.matches.len(),
        line_matches: loc.line_matches.len(),
        inlier_rms_px: loc.inlier_rms_px,
        line_rms_px: loc.line_rms_px,
        gradient_support: loc.gradient_support,
        guess_error_deg: rot.to_degrees(),
        guess_error_mm: trans * 1e3,
        ms: l.seconds * 1e3,
        predicted_goal_error_px: loc.goal_image_sigma_px(&object_T_grasp, &world.controller_marks),
        goal_covariance_px2: crate::approach::localization_goal_covariance(
            loc,
            &object_T_grasp,
            &world.controller_marks,
        ),
        goal_error_per_mark_px: Some(std::array::from_fn(|j| [a[j].x - b[j].x, a[j].y - b[j].y])),
    }
}
