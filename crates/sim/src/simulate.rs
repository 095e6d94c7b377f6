//! The simulated grasp: a fixed camera watches the gripper of a simulated arm; the servo drives it to the
//! pre-grasp, then to the grasp; then the fingers close. The controller sees only noisy mark pixels, its
//! intrinsics guess and its (inexact) model of the arm.

use crate::collision::Obb;
use crate::report::{GraspError, Report, Timings, TraceRow};
use crate::scenario::Scenario;
use crate::scenario::{GoalSource, TrackerKind};
use estimation::alignment::{AlignInput, AlignOptions, align};
use geometry::{Intrinsics, Point2, Point3, Pose, Vec3, se3};
use nalgebra::{Translation3, UnitQuaternion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use robot::Arm;
use servo::{
    GaussNewtonTracker, Goal, JacobianMode, ParaperspectiveTracker, PoseTracker, Servo, ServoState, Status,
    TrackError, estimate_pose, project_marks,
};
use std::collections::VecDeque;
use std::time::Instant;

/// Penetrations deeper than this count as collisions (m).
pub const CONTACT_TOLERANCE_M: f64 = 5e-4;

/// Reasons a scenario cannot be simulated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A value of the scenario is invalid (the message names the key).
    #[error("{0}")]
    BadScenario(String),
    /// The scenario's geometry cannot be realised (unreachable pose, marks out of view at the start).
    #[error("{0}")]
    Infeasible(String),
}

/// The fixed parts of a simulated world, built from a scenario.
#[derive(Debug, Clone)]
pub struct World {
    /// The simulated (true) arm.
    pub true_arm: Arm,
    /// The controller's model of the arm.
    pub model_arm: Arm,
    /// The camera in W.
    pub base_T_camera: Pose,
    /// Its inverse.
    pub camera_T_base: Pose,
    /// True intrinsics.
    pub k_true: Intrinsics,
    /// The controller's intrinsics.
    pub k_guess: Intrinsics,
    /// The object in W.
    pub base_T_object: Pose,
    /// The planned grasp in W.
    pub base_T_grasp: Pose,
    /// The pre-grasp in W.
    pub base_T_pregrasp: Pose,
    /// The marks in G.
    pub marks: [Point3; 4],
    /// The scenario.
    pub scenario: Scenario,
}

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
}

fn rms(a: &[Point2; 4], b: &[Point2; 4]) -> f64 {
    ((0..4).map(|j| (a[j] - b[j]).norm_squared()).sum::<f64>() / 4.0).sqrt()
}

fn pairs(s: &[Point2; 4]) -> [[f64; 2]; 4] {
    s.map(|p| [p.x, p.y])
}

impl World {
    /// Builds the world of a scenario.
    pub fn new(scenario: &Scenario) -> Result<Self, SimError> {
        scenario.validate().map_err(SimError::BadScenario)?;
        let a = &scenario.arm;
        let model_arm = Arm::ur5e(a.tool_length_m);
        let true_arm = model_arm.with_errors(a.link_length_error, a.joint_offset_error_deg.to_radians());
        let base_T_camera = scenario.camera.base_T_camera().map_err(|e| SimError::BadScenario(e.into()))?;
        let base_T_object = scenario.object.base_T_object();
        let base_T_grasp = base_T_object * scenario.grasp.object_T_grasp();
        let base_T_pregrasp =
            base_T_grasp * Pose::translation(0.0, 0.0, -scenario.grasp.pre_grasp_distance_m);
        Ok(Self {
            true_arm,
            model_arm,
            camera_T_base: base_T_camera.inverse(),
            base_T_camera,
            k_true: scenario.camera.intrinsics.intrinsics(),
            k_guess: scenario.camera.controller_intrinsics(),
            base_T_object,
            base_T_grasp,
            base_T_pregrasp,
            marks: scenario.gripper.marks().map_err(SimError::BadScenario)?,
            scenario: scenario.clone(),
        })
    }

    /// The deepest penetration of a finger or the palm into the object or the table (m), fingers open by
    /// `opening` (m).
    pub fn penetration(&self, base_T_gripper: &Pose, opening: f64) -> f64 {
        let g = &self.scenario.gripper;
        let [ft, fw, fl] = g.finger_m;
        let zc = g.fingertip_m - fl / 2.0;
        let half_f = Vec3::new(fw / 2.0, ft / 2.0, fl / 2.0);
        let left = Obb::new(base_T_gripper, Vec3::new(0.0, opening / 2.0 + ft / 2.0, zc), half_f);
        let right = Obb::new(base_T_gripper, Vec3::new(0.0, -opening / 2.0 - ft / 2.0, zc), half_f);
        let [px, py, pz] = g.palm_m;
        let palm = Obb::new(
            base_T_gripper,
            Vec3::new(0.0, 0.0, g.fingertip_m - fl - pz / 2.0),
            Vec3::new(px / 2.0, py / 2.0, pz / 2.0),
        );
        let s = self.scenario.object.size_m;
        let object =
            Obb::new(&self.base_T_object, Vec3::zeros(), Vec3::new(s[0] / 2.0, s[1] / 2.0, s[2] / 2.0));
        [left, right, palm].iter().map(|b| b.penetration(&object).max(b.below_table())).fold(0.0, f64::max)
    }

    /// The marks' true pixels at a gripper pose in W.
    pub fn true_image(&self, base_T_gripper: &Pose) -> Option<[Point2; 4]> {
        project_marks(&self.k_true, &(self.camera_T_base * base_T_gripper), &self.marks).ok()
    }

    fn marks_centroid(&self) -> Point3 {
        Point3::from(self.marks.iter().fold(Vec3::zeros(), |a, p| a + p.coords) / 4.0)
    }

    /// A start pose (W) from the scenario's `[start]` relative to the pre-grasp, with its joint angles.
    pub fn start(&self, q_pre: &[f64; 6]) -> Result<[f64; 6], SimError> {
        let st = &self.scenario.start;
        if let Some(j) = st.joints_deg {
            let q = j.map(f64::to_radians);
            self.true_arm
                .check_limits(&q)
                .map_err(|e| SimError::Infeasible(format!("start.joints_deg: {e}")))?;
            return Ok(q);
        }
        let c_T_pre = self.camera_T_base * self.base_T_pregrasp;
        let c = (c_T_pre * self.marks_centroid()).coords;
        let about = |w: Vec3| {
            Pose::from_parts(Translation3::from(c), UnitQuaternion::from_scaled_axis(w))
                * Pose::from(Translation3::from(-c))
        };
        let fixed = Pose::from(Translation3::from(Vec3::from(st.translation_m)))
            * about(Vec3::from(st.rotation_deg.map(f64::to_radians)))
            * about(Vec3::z() * st.about_optical_axis_deg.to_radians());
        let mut rng = ChaCha8Rng::seed_from_u64(st.random_seed);
        let mut last = String::new();
        let tries = if st.random_max_rotation_deg > 0.0 { 1000 } else { 1 };
        for _ in 0..tries {
            let extra = if st.random_max_rotation_deg > 0.0 {
                let axis = loop {
                    let v = Vec3::new(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                    );
                    if v.norm() > 0.1 && v.norm() <= 1.0 {
                        break v.normalize();
                    }
                };
                let angle = rng.random_range(0.0..=st.random_max_rotation_deg).to_radians();
                let m = st.random_max_translation_m;
                let t =
                    Vec3::new(rng.random_range(-m..=m), rng.random_range(-m..=m), rng.random_range(-m..=m));
                Pose::from(Translation3::from(t)) * about(axis * angle)
            } else {
                Pose::identity()
            };
            let base_T_start = self.base_T_camera * extra * fixed * c_T_pre;
            match self.feasible_start(&base_T_start, q_pre) {
                Ok(q) => return Ok(q),
                Err(e) => last = e,
            }
        }
        Err(SimError::Infeasible(format!("start: {last}")))
    }

    fn feasible_start(&self, base_T_start: &Pose, q_pre: &[f64; 6]) -> Result<[f64; 6], String> {
        let q = self
            .true_arm
            .inverse(base_T_start, q_pre)
            .map_err(|e| format!("the start pose is not reachable ({e})"))?;
        let s = self.true_image(base_T_start).ok_or("a mark is behind the camera at the start")?;
        if s.iter().any(|p| !self.k_true.contains(p, 5.0)) {
            return Err(format!(
                "a mark is outside the image at the start ({:?})",
                s.map(|p| (p.x.round(), p.y.round()))
            ));
        }
        if self.penetration(base_T_start, self.scenario.gripper.opening_m) > CONTACT_TOLERANCE_M {
            return Err("the gripper collides at the start".into());
        }
        Ok(q)
    }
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
    let t_start = Instant::now();
    let world = World::new(scenario)?;
    let sc = &world.scenario;
    let mut config = sc.servo;
    if let Some(m) = mode {
        config.mode = m;
    }
    if config.noise_px == 0.0 {
        config.noise_px = sc.camera.noise_px;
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
    let goal_noise = Normal::new(0.0, sc.grasp.goal_noise_px.max(1e-300))
        .map_err(|e| SimError::BadScenario(e.to_string()))?;
    let noisy = |s: &[Point2; 4], n: &Normal<f64>, sigma: f64, rng: &mut ChaCha8Rng| -> [Point2; 4] {
        if sigma == 0.0 {
            return *s;
        }
        s.map(|p| Point2::new(p.x + n.sample(rng), p.y + n.sample(rng)))
    };

    // Goal images: through the true camera (plus the optional goal noise), or from the alignment.
    let mut t_init = 0.0;
    let mut goals = Vec::with_capacity(2);
    let mut exact_goals = Vec::with_capacity(2);
    let targets = [world.base_T_pregrasp, world.base_T_grasp];
    let mut k_guess = world.k_guess;
    let mut aligned: Option<[[Point2; 4]; 2]> = None;
    if sc.grasp.goal_source == GoalSource::Alignment {
        let onoise = Normal::new(0.0, sc.grasp.object_point_noise_px.max(1e-300))
            .map_err(|e| SimError::BadScenario(e.to_string()))?;
        let object_points: Vec<Point3> =
            sc.object.points().into_iter().take(sc.grasp.object_points).collect();
        let camera_T_object = world.camera_T_base * world.base_T_object;
        let image_points: Vec<Option<Point2>> = object_points
            .iter()
            .map(|p| {
                world.k_true.project(&(camera_T_object * p)).ok().map(|q| {
                    if sc.grasp.object_point_noise_px > 0.0 {
                        Point2::new(q.x + onoise.sample(&mut rng), q.y + onoise.sample(&mut rng))
                    } else {
                        q
                    }
                })
            })
            .collect();
        let mut out = [[Point2::origin(); 4]; 2];
        for (i, target) in targets.iter().enumerate() {
            let input = AlignInput {
                object_points: object_points.clone(),
                image_points: image_points.clone(),
                gripper_points: world.marks.to_vec(),
                object_T_gripper: world.base_T_object.inverse() * target,
                image_size: (world.k_true.width, world.k_true.height),
            };
            let a = align(&input, &AlignOptions::default())
                .map_err(|e| SimError::Infeasible(format!("alignment: {e}")))?;
            out[i] = std::array::from_fn(|j| a.goal_image_points[j]);
            if i == 1
                && sc.camera.guess.is_none()
                && let Some(k) = a.intrinsics
            {
                k_guess = k;
            }
        }
        aligned = Some(out);
    }
    for (i, target) in targets.iter().enumerate() {
        let exact = world
            .true_image(target)
            .ok_or_else(|| SimError::Infeasible("a mark is behind the camera at the goal".into()))?;
        let image = match &aligned {
            Some(a) => a[i],
            None => noisy(&exact, &goal_noise, sc.grasp.goal_noise_px, &mut rng),
        };
        let t0 = Instant::now();
        let (pose, _) = estimate_pose(&k_guess, &world.marks, &image)
            .map_err(|e| SimError::Infeasible(format!("no pose for the goal image: {e}")))?;
        t_init += t0.elapsed().as_secs_f64();
        goals.push(Goal { image, camera_T_gripper: pose });
        exact_goals.push(exact);
    }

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

    'phases: for (pi, goal) in goals.iter().enumerate() {
        phase = pi as u8 + 1;
        let servo = Servo { config, marks: world.marks, intrinsics: k_guess, goal: *goal };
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
            let twist = if dropped {
                state.map_or(geometry::Vec6::zeros(), |s| s.twist)
            } else {
                let s = noisy(&s_true, &noise, sc.camera.noise_px, &mut rng);
                measured = pairs(&s);
                let st = match &mut state {
                    Some(st) => st,
                    None => {
                        let t0 = Instant::now();
                        let (p, _) = estimate_pose(&k_guess, &world.marks, &s)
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
                match out.status {
                    Status::Running => out.twist.to_vector(),
                    Status::Converged => {
                        *st = st.restart();
                        continue 'phases;
                    }
                    Status::Stopped(r) => {
                        stop_reason = r.name().into();
                        converged = false;
                        break 'phases;
                    }
                }
            };
            queue.push_back(twist);
            let applied = queue.pop_front().unwrap_or(twist);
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
    if converged {
        phase = 3;
        let gripper_T_object = base_T_g.inverse() * world.base_T_object;
        let y = gripper_T_object.rotation.inverse() * Vec3::y();
        let s = sc.object.size_m;
        let half = (0..3).map(|i| s[i] / 2.0 * y[i].abs()).sum::<f64>();
        let c = gripper_T_object.translation.vector.y;
        let width = 2.0 * (c + half).abs().max((c - half).abs());
        if width >= sc.gripper.opening_m {
            stop_reason = "object_wider_than_opening".into();
            converged = false;
        } else {
            // Sweep the closing and check every millimetre.
            let mut w = sc.gripper.opening_m;
            while w > width {
                w = (w - 1e-3).max(width);
                let colliding = world.penetration(&base_T_g, w) > CONTACT_TOLERANCE_M;
                if colliding && !in_collision {
                    collisions += 1;
                }
                in_collision = colliding;
            }
        }
    }

    let s_final = world.true_image(&base_T_g).unwrap_or([Point2::new(f64::NAN, f64::NAN); 4]);
    let gi = (phase.clamp(1, 2) - 1) as usize;
    let (rot, trans) = se3::distance(&base_T_g, &world.base_T_grasp);
    let axis = world.base_T_camera.rotation * Vec3::z();
    let depth = (base_T_g.translation.vector - world.base_T_grasp.translation.vector).dot(&axis).abs();
    step_times.sort_by(f64::total_cmp);
    let median = step_times.get(step_times.len() / 2).copied().unwrap_or(f64::NAN);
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
        timings_us: Timings {
            total: t_start.elapsed().as_secs_f64() * 1e6,
            servo_step_median: median * 1e6,
            servo_step_max: step_times.last().copied().unwrap_or(f64::NAN) * 1e6,
            pose_initialization: t_init * 1e6,
        },
    };
    Ok(Outcome { report, trace, phase, initial_error_px, mode: config.mode })
}
