//! The simulated grasp: a fixed camera watches the gripper of a simulated arm; the servo drives it to the
//! pre-grasp, then to the grasp; then the fingers close. The controller sees only mark pixels (tracked in
//! rendered frames, or noisy analytic projections with `camera.observations = "ideal"`), its intrinsics
//! guess and its (inexact) model of the arm.
//!
//! **A lost mark** (rendered observations: hidden, out of the image, not found by the tracker). The servo
//! step is fixed-size over the 4 marks, so while a mark is missing the loop holds the last command (the
//! arm keeps its twist, within the acceleration limits already applied to it), dead-reckons the pose
//! estimate with that twist (`camera_T_gripper · exp(T dt)`) and feeds the tracker the marks predicted
//! from it; the tracker predicts the missing mark from the visible ones and re-detects it over the whole
//! image every 5th frame. When all 4 are back the servo resumes; after `camera.max_lost_frames` frames in a
//! row with a mark missing the run stops with `marks_lost`, and at once with `mark_left_image` when the
//! missing mark's predicted position is outside the image.

use crate::goal::Goals;
use crate::observe::{RenderedCamera, median};
use crate::report::{GraspError, GraspHold, GraspReport, LocalizationReport, Report, Timings, TraceRow};
use crate::scenario::Scenario;
use crate::scenario::{Observations, TrackerKind};
pub use crate::world::{CONTACT_TOLERANCE_M, SimError, World};
use geometry::{Intrinsics, Point2, Point3, Pose, Vec3, se3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use servo::{
    GaussNewtonTracker, JacobianMode, ParaperspectiveTracker, PoseTracker, Servo, ServoState, Status,
    TrackError, estimate_pose,
};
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
}

fn rms(a: &[Point2; 4], b: &[Point2; 4]) -> f64 {
    ((0..4).map(|j| (a[j] - b[j]).norm_squared()).sum::<f64>() / 4.0).sqrt()
}

fn pairs(s: &[Point2; 4]) -> [[f64; 2]; 4] {
    s.map(|p| [p.x, p.y])
}

/// The scenario's choice of pose tracker.
enum AnyTracker {
    Paraperspective(ParaperspectiveTracker),
    GaussNewton(GaussNewtonTracker),
}

impl PoseTracker<4> for AnyTracker {
    #[inline]
    fn track(
        &mut self,
        k: &Intrinsics,
        model: &[Point3; 4],
        image: &[Point2; 4],
        previous: &Pose,
    ) -> Result<Pose, TrackError> {
        match self {
            AnyTracker::Paraperspective(t) => t.track(k, model, image, previous),
            AnyTracker::GaussNewton(t) => t.track(k, model, image, previous),
        }
    }
}

/// Runs a scenario (with an optional override of the Jacobian mode).
pub fn run(scenario: &Scenario, mode: Option<JacobianMode>) -> Result<Outcome, SimError> {
    run_with(scenario, mode, None)
}

/// Runs a scenario with optional overrides of the Jacobian mode and of the observation source.
pub fn run_with(
    scenario: &Scenario,
    mode: Option<JacobianMode>,
    observations: Option<Observations>,
) -> Result<Outcome, SimError> {
    let t_start = Instant::now();
    let mut world = World::new(scenario)?;
    if let Some(o) = observations {
        world.scenario.camera.observations = o;
    }
    let world = world;
    let sc = &world.scenario;
    let rendered = sc.camera.observations == Observations::Rendered;
    let mut camera = if rendered {
        Some(RenderedCamera::new(&world).map_err(|e| SimError::BadScenario(e.to_string()))?)
    } else {
        None
    };
    let mut config = sc.servo;
    if let Some(m) = mode {
        config.mode = m;
    }
    if config.noise_px == 0.0 {
        // The noise the servo expects on its marks: the analytic noise, or the tracker's centroid noise.
        config.noise_px = if rendered { crate::observe::RENDERED_MARK_NOISE_PX } else { sc.camera.noise_px };
    }
    let dt = config.period_s;
    let seed = world.scenario.arm.seed_joints_deg.map(f64::to_radians);
    let q_pre = world
        .true_arm
        .inverse(&world.base_T_pregrasp, &seed)
        .map_err(|e| SimError::Infeasible(format!("the pre-grasp is not reachable: {e}")))?;
    world
        .true_arm
        .inverse(&world.base_T_grasp, &q_pre)
        .map_err(|e| SimError::Infeasible(format!("the grasp is not reachable: {e}")))?;
    let mut q = world.start(&q_pre)?;

    let mut rng = ChaCha8Rng::seed_from_u64(sc.camera.seed);
    let noise =
        Normal::new(0.0, sc.camera.noise_px.max(1e-300)).map_err(|e| SimError::BadScenario(e.to_string()))?;
    let noisy = |s: &[Point2; 4], n: &Normal<f64>, sigma: f64, rng: &mut ChaCha8Rng| -> [Point2; 4] {
        if sigma == 0.0 {
            return *s;
        }
        s.map(|p| Point2::new(p.x + n.sample(rng), p.y + n.sample(rng)))
    };

    // Goal images: through the true camera (plus the optional goal noise), or from the alignment.
    let goals = Goals::new(&world, &mut rng)?;
    let mut t_init = goals.pose_seconds;
    let k_guess = goals.intrinsics;
    let exact_goals = goals.exact;
    let localization = goals.localization;
    let goals = goals.goals;

    let mut tracker = match sc.pose_tracker {
        TrackerKind::Paraperspective => AnyTracker::Paraperspective(ParaperspectiveTracker::default()),
        TrackerKind::GaussNewton => AnyTracker::GaussNewton(GaussNewtonTracker::default()),
    };
    let mut trace = Vec::new();
    let mut step_times = Vec::new();
    let mut queue: VecDeque<geometry::Vec6> =
        std::iter::repeat_n(geometry::Vec6::zeros(), sc.arm.latency_periods as usize).collect();
    let mut state: Option<ServoState<4>> = None;
    let c_marks = world.marks_centroid();
    let start_pose = world.true_arm.forward(&q);
    let z0 = (world.camera_T_base * start_pose * c_marks).z;
    let initial_error_px = world.true_image(&start_pose).map_or(f64::NAN, |s| rms(&s, &goals[0].image));
    let mut largest_dz: f64 = 0.0;
    let mut min_margin = f64::INFINITY;
    let mut collisions = 0u32;
    let mut in_collision = false;
    let mut iterations = 0u32;
    let mut tick = 0u32;
    let mut last_measured = f64::NAN;
    let mut stop_reason = String::from("converged");
    let mut converged = true;
    let mut phase = 1u8;
    let budget = config.max_iterations.saturating_mul(4).max(100);
    // Rendered observations: the marks predicted for the next frame, the reprojection offsets of the last
    // measurement, the current run of frames with a mark missing, and diagnostics against the truth.
    let mut predicted: Option<[Point2; 4]> = None;
    let mut offsets = [nalgebra::Vector2::<f64>::zeros(); 4];
    let mut lost_run = 0u32;
    let mut frames_with_lost_mark = 0u32;
    let mut max_mark_error: f64 = 0.0;

    'phases: for (pi, goal) in goals.iter().enumerate() {
        phase = pi as u8 + 1;
        let config = if pi + 1 < goals.len() { config.without_finishing() } else { config };
        let servo = Servo { config, marks: world.controller_marks, intrinsics: k_guess, goal: *goal };
        loop {
            let base_T_g = world.true_arm.forward(&q);
            let Some(s_true) = world.true_image(&base_T_g) else {
                stop_reason = "mark_behind_camera".into();
                converged = false;
                break 'phases;
            };
            for p in &s_true {
                min_margin = min_margin.min(world.k_true.border_margin(p));
            }
            let dropped = rng.random::<f64>() < sc.camera.drop_rate;
            let mut measured = [[f64::NAN; 2]; 4];
            // The marks seen in this frame: all 4, or None while one is missing (rendered only).
            let seen = match (&mut camera, dropped) {
                (_, true) => None,
                (None, false) => {
                    let s = noisy(&s_true, &noise, sc.camera.noise_px, &mut rng);
                    for j in 0..4 {
                        max_mark_error = max_mark_error.max((s[j] - s_true[j]).norm());
                    }
                    Some(s)
                }
                (Some(cam), false) => {
                    let prior = world.camera_T_base * world.model_arm.forward(&q);
                    let found = match cam.observe(
                        tick,
                        &base_T_g,
                        predicted.as_ref(),
                        &prior,
                        &k_guess,
                        &world.controller_marks,
                    ) {
                        Ok(f) => f,
                        Err(e) => {
                            stop_reason = e.stop_reason().into();
                            converged = false;
                            break 'phases;
                        }
                    };
                    for (j, f) in found.iter().enumerate() {
                        if let Some(p) = f {
                            measured[j] = [p.x, p.y];
                            max_mark_error = max_mark_error.max((p - s_true[j]).norm());
                        }
                    }
                    if found.iter().all(Option::is_some) {
                        lost_run = 0;
                        Some(found.map(|p| p.unwrap_or(Point2::origin())))
                    } else {
                        lost_run += 1;
                        frames_with_lost_mark += 1;
                        // A missing mark predicted out of the image has left it: stop as the servo would.
                        let left = predicted.as_ref().is_some_and(|p| {
                            (0..4).any(|j| found[j].is_none() && k_guess.border_margin(&p[j]) < 0.0)
                        });
                        if left {
                            stop_reason = "mark_left_image".into();
                            converged = false;
                            break 'phases;
                        }
                        if lost_run > sc.camera.max_lost_frames {
                            stop_reason = "marks_lost".into();
                            converged = false;
                            break 'phases;
                        }
                        None
                    }
                }
            };
            let twist = match seen {
                None => state.map_or(geometry::Vec6::zeros(), |s| s.twist),
                Some(s) => {
                    measured = pairs(&s);
                    let st = match &mut state {
                        Some(st) => st,
                        None => {
                            let t0 = Instant::now();
                            let (p, _) = estimate_pose(&k_guess, &world.controller_marks, &s)
                                .map_err(|e| SimError::Infeasible(format!("no pose at the start: {e}")))?;
                            t_init += t0.elapsed().as_secs_f64();
                            state.insert(ServoState::new(p))
                        }
                    };
                    let t0 = Instant::now();
                    let out = servo.step(st, &s, &mut tracker);
                    step_times.push(t0.elapsed().as_secs_f64());
                    iterations += 1;
                    last_measured = out.error_px;
                    if rendered
                        && let Ok(r) =
                            servo::project_marks(&k_guess, &st.camera_T_gripper, &world.controller_marks)
                    {
                        for j in 0..4 {
                            offsets[j] = s[j] - r[j];
                        }
                    }
                    match out.status {
                        Status::Running => out.twist.to_vector(),
                        Status::Converged => {
                            *st = st.restart();
                            predicted = None;
                            continue 'phases;
                        }
                        Status::Stopped(r) => {
                            stop_reason = r.name().into();
                            converged = false;
                            break 'phases;
                        }
                    }
                }
            };
            queue.push_back(twist);
            let applied = queue.pop_front().unwrap_or(twist);
            if rendered && let Some(st) = &mut state {
                // The pose expected at the next frame after the command applied in this period; without a
                // measurement in this frame it also replaces the pose estimate (dead reckoning).
                let next = st.camera_T_gripper * se3::exp(&(applied * dt));
                if seen.is_none() {
                    st.camera_T_gripper = next;
                }
                predicted = servo::project_marks(&k_guess, &next, &world.controller_marks)
                    .ok()
                    .map(|r| std::array::from_fn(|j| r[j] + offsets[j]));
            }
            let qd = world
                .model_arm
                .joint_velocities(&q, &applied, sc.arm.max_damping, sc.arm.singular_threshold)
                .map_err(|e| SimError::Infeasible(format!("arm: {e}")))?;
            for i in 0..6 {
                q[i] += qd[i] * dt;
            }
            tick += 1;
            let base_T_g = world.true_arm.forward(&q);
            let dz = ((world.camera_T_base * base_T_g * c_marks).z - z0).abs();
            largest_dz = largest_dz.max(dz);
            let pen = world.penetration(&base_T_g, sc.gripper.opening_m);
            let colliding = pen > CONTACT_TOLERANCE_M;
            if colliding && !in_collision {
                collisions += 1;
            }
            in_collision = colliding;
            let s_after = world.true_image(&base_T_g).unwrap_or(s_true);
            trace.push(TraceRow {
                phase,
                tick,
                dropped,
                tau: state.map_or(0.0, |s| s.tau),
                s: measured,
                s_true: pairs(&s_after),
                s_goal: pairs(&goal.image),
                error_px: rms(&s_after, &goal.image),
                twist: std::array::from_fn(|i| applied[i]),
                joints: q,
                penetration_mm: pen * 1e3,
            });
            if world.true_arm.check_limits(&q).is_err() {
                stop_reason = "joint_limit".into();
                converged = false;
                break 'phases;
            }
            if tick >= budget {
                stop_reason = "iteration_budget".into();
                converged = false;
                break 'phases;
            }
        }
    }

    // Close the fingers (coupled, symmetric) until the first pad touches the object.
    let base_T_g = world.true_arm.forward(&q);
    let mut closed_opening = None;
    if converged {
        phase = 3;
        match world.close_fingers(&base_T_g, &mut in_collision) {
            Ok((width, n)) => {
                collisions += n;
                closed_opening = Some(width);
            }
            Err(reason) => {
                stop_reason = reason.into();
                converged = false;
            }
        }
    }

    // Does the grasp hold at the pose reached? (Contacts at the reached pose inside the friction cones.)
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
    let s_final = world.true_image(&base_T_g).unwrap_or([Point2::new(f64::NAN, f64::NAN); 4]);
    let gi = (phase.clamp(1, 2) - 1) as usize;
    let (rot, trans) = se3::distance(&base_T_g, &world.base_T_grasp);
    let axis = world.base_T_camera.rotation * Vec3::z();
    let depth = (base_T_g.translation.vector - world.base_T_grasp.translation.vector).dot(&axis).abs();
    step_times.sort_by(f64::total_cmp);
    let median_step = step_times.get(step_times.len() / 2).copied().unwrap_or(f64::NAN);
    let us = |v: Option<f64>| v.map(|x| x * 1e6);
    let (render_median, marks_median, marks_max, marks_detection) = match &mut camera {
        Some(c) => (
            us(median(&mut c.render_seconds)),
            us(median(&mut c.track_seconds)),
            us(c.track_seconds.last().copied()),
            Some(c.detect_seconds * 1e6),
        ),
        None => (None, None, None, None),
    };
    let report = Report {
        converged,
        stop_reason,
        iterations,
        final_image_error_px: rms(&s_final, &goals[gi].image),
        final_measured_error_px: last_measured,
        goal_error_px: rms(&goals[1].image, &exact_goals[1]),
        grasp_error: GraspError {
            translation_mm: trans * 1e3,
            rotation_deg: rot.to_degrees(),
            depth_mm: depth * 1e3,
        },
        largest_depth_change_m: largest_dz,
        min_margin_to_image_border_px: min_margin,
        collisions,
        observations: sc.camera.observations.name().into(),
        frames_with_lost_mark,
        max_mark_error_px: max_mark_error,
        timings_us: Timings {
            total: t_start.elapsed().as_secs_f64() * 1e6,
            servo_step_median: median_step * 1e6,
            servo_step_max: step_times.last().copied().unwrap_or(f64::NAN) * 1e6,
            pose_initialization: t_init * 1e6,
            render_median,
            marks_median,
            marks_max,
            marks_detection,
        },
        grasp: GraspReport {
            source: if world.planned_grasp.is_some() { "planned" } else { "fixed" }.into(),
            object_T_gripper: se3::to_rows(&world.object_T_grasp),
            epsilon: world.planned_grasp.as_ref().map(|g| g.epsilon),
            score: world.planned_grasp.as_ref().map(|g| g.score),
            planned_opening_mm: world.planned_grasp.as_ref().map(|g| g.opening * 1e3),
            closed_opening_mm: closed_opening.map(|w| w * 1e3),
            reached: reached.as_ref().map(GraspHold::from),
        },
        calibration: world.calibration,
        localization: localization.as_ref().map(|l| {
            let loc = &l.located.localization;
            let (rot, trans) =
                se3::distance(&l.camera_T_object_guess, &(world.camera_T_base * world.base_T_object));
            LocalizationReport {
                vertex_matches: loc.matches.len(),
                line_matches: loc.line_matches.len(),
                inlier_rms_px: loc.inlier_rms_px,
                line_rms_px: loc.line_rms_px,
                gradient_support: loc.gradient_support,
                guess_error_deg: rot.to_degrees(),
                guess_error_mm: trans * 1e3,
                ms: l.seconds * 1e3,
            }
        }),
    };
    Ok(Outcome { report, trace, phase, initial_error_px, mode: config.mode, localization })
}
