//! The end of the servo on a kinematic gripper (the commanded body twist is applied exactly) with pixel
//! noise: the filtered stop (the default), the averaging before stopping (`ServoConfig::finish_px`) and
//! the retreat test against a goal farther from the camera than the start.

mod common;

use common::{marks, servo_towards};
use geometry::{Intrinsics, Point2, Pose, Vec6, se3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::Distribution;
use servo::*;

/// A standard normal sample.
fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    rand_distr::StandardNormal.sample(rng)
}

struct End {
    status: Status,
    iterations: u32,
    finish_steps: u32,
    /// RMS of the true marks against s* (px).
    final_px: f64,
    /// Translation error of the true pose against the goal (m).
    translation_m: f64,
    /// Rotation error of the true pose against the goal (rad).
    rotation_rad: f64,
}

/// Servo from `start` to `goal` with the true intrinsics and `noise_px` of Gaussian noise on the marks.
fn run(config: ServoConfig, start: Pose, goal: Pose, seed: u64) -> End {
    let k = Intrinsics::centred(800.0, 640, 480);
    let m = marks();
    let servo = servo_towards(config, &k, &goal);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let sigma = config.noise_px;
    let mut noisy =
        |s: [Point2; 4]| s.map(|p| Point2::new(p.x + sigma * gauss(&mut rng), p.y + sigma * gauss(&mut rng)));
    let mut pose = start;
    let (start_est, _) = estimate_pose(&k, &m, &noisy(project_marks(&k, &start, &m).unwrap())).unwrap();
    let mut state = ServoState::new(start_est);
    let mut tracker = ParaperspectiveTracker::default();
    loop {
        let s = noisy(project_marks(&k, &pose, &m).unwrap());
        let finish_steps = state.finish_steps;
        let out = servo.step(&mut state, &s, &mut tracker);
        if out.status != Status::Running {
            return End {
                status: out.status,
                iterations: state.iteration,
                finish_steps,
                final_px: common::rms_px(&k, &pose, &m, &servo.goal().image),
                translation_m: se3::distance(&pose, &goal).1,
                rotation_rad: se3::distance(&pose, &goal).0,
            };
        }
        pose = out.twist.integrate(&pose, config.period_s);
    }
}

/// The averaging before stopping (`finish_px`) instead of the default filtered stop.
fn averaging() -> ServoConfig {
    ServoConfig { finish_std_m: 0.0, finish_std_deg: 0.0, ..Default::default() }
}

fn goal() -> Pose {
    se3::exp(&Vec6::new(0.02, -0.01, 0.75, 0.2, -0.1, 0.3))
}

#[test]
fn averaging_before_stopping_reaches_the_noise_floor_it_promises() {
    let start = goal() * se3::exp(&Vec6::new(0.03, -0.02, 0.04, 0.1, 0.05, -0.2));
    let config = ServoConfig { mode: JacobianMode::Current, noise_px: 0.5, ..averaging() };
    let plain = config.without_finishing();
    let (mut sum_avg, mut sum_plain) = (0.0, 0.0);
    for seed in 0..6 {
        let a = run(config, start, goal(), seed);
        assert_eq!(a.status, Status::Converged, "seed {seed}");
        // It stops exactly when the averaged frames reach the promise, not before.
        assert!(config.finish_averaged_frames(a.finish_steps) >= config.finish_frames(4));
        assert!(config.finish_averaged_frames(a.finish_steps - 1) < config.finish_frames(4));
        // finish_px = 0.03 promises 0.03 px RMS of noise left (a chi distribution with 6 degrees of freedom
        // scaled to that RMS: 0.1 px is beyond 3 times the RMS).
        assert!(a.final_px < 0.1, "seed {seed}: {} px", a.final_px);
        let p = run(plain, start, goal(), seed);
        assert_eq!(p.status, Status::Converged, "seed {seed}");
        assert_eq!(p.finish_steps, 0);
        assert!(p.iterations < a.iterations);
        sum_avg += a.final_px * a.final_px;
        sum_plain += p.final_px * p.final_px;
        assert!(a.translation_m < 2e-3, "seed {seed}: {} m", a.translation_m);
    }
    let (rms_avg, rms_plain) = ((sum_avg / 6.0).sqrt(), (sum_plain / 6.0).sqrt());
    assert!(rms_avg < 0.05, "averaged: {rms_avg} px RMS over the seeds");
    assert!(rms_avg < 0.7 * rms_plain, "averaged {rms_avg} px against {rms_plain} px without averaging");
}

#[test]
fn at_1_px_the_pose_criterion_stops_sooner_within_the_grasp_tolerance() {
    // Averaging until the averaged pose's RMS errors are half the grasp tolerance (0.5 mm, 0.05 deg)
    // instead of until 0.03 px of image noise is left: the tolerance, not the pixels, sets the wait.
    let start = goal() * se3::exp(&Vec6::new(0.03, -0.02, 0.04, 0.1, 0.05, -0.2));
    let pixels = ServoConfig { mode: JacobianMode::Current, noise_px: 1.0, ..averaging() };
    let pose = ServoConfig { finish_std_m: 0.5e-3, finish_std_deg: 0.05, ..pixels };
    let (mut t_sq, mut r_sq) = (0.0, 0.0);
    let seeds = 8;
    let mut lines = Vec::new();
    for seed in 0..seeds {
        let a = run(pose, start, goal(), 40 + seed);
        let p = run(pixels, start, goal(), 40 + seed);
        let line = format!(
            "seed {seed}: {:?} after {} periods ({} finishing), {:.3} mm, {:.4} deg; pixel criterion {} periods",
            a.status,
            a.iterations,
            a.finish_steps,
            a.translation_m * 1e3,
            a.rotation_rad.to_degrees(),
            p.iterations
        );
        eprintln!("{line}");
        let ok = a.status == Status::Converged
            && a.translation_m < 1e-3
            && a.rotation_rad.to_degrees() < 0.1
            && a.iterations < p.iterations;
        if !ok {
            lines.push(line);
        }
        t_sq += a.translation_m.powi(2);
        r_sq += a.rotation_rad.powi(2);
    }
    let (t_rms, r_rms) = ((t_sq / seeds as f64).sqrt(), (r_sq / seeds as f64).sqrt());
    eprintln!("RMS over {seeds} seeds: {:.3} mm, {:.4} deg", t_rms * 1e3, r_rms.to_degrees());
    assert!(lines.is_empty(), "{lines:#?}");
}

#[test]
fn without_noise_there_is_nothing_to_average() {
    let config = ServoConfig { mode: JacobianMode::Current, ..Default::default() };
    assert_eq!(config.finish_frames(4), 0.0);
    let start = goal() * se3::exp(&Vec6::new(0.03, -0.02, 0.04, 0.1, 0.05, -0.2));
    let e = run(config, start, goal(), 0);
    assert_eq!(e.status, Status::Converged);
    assert_eq!(e.finish_steps, 0);
    assert!(e.final_px < 0.02, "{}", e.final_px);
}

#[test]
fn a_goal_farther_than_the_start_is_no_retreat() {
    // The goal 0.35 m farther from the camera than the start: beyond max_retreat_m (0.3) from the start,
    // but a move to the goal, not a runaway.
    let far = Pose::translation(0.0, 0.0, 0.35) * goal();
    let config = ServoConfig { mode: JacobianMode::Current, ..Default::default() };
    assert!(config.max_retreat_m < 0.35);
    let e = run(config, goal(), far, 0);
    assert_eq!(e.status, Status::Converged);
    assert!(e.final_px < 0.02, "{}", e.final_px);
}

#[test]
fn a_static_gripper_keeps_its_tracked_depth_through_a_long_finishing_phase() {
    // Batch trial 2 of `servograsp batch --jacobian planned --seed 1`: the true gripper stays at the goal,
    // the marks carry 0.8 px of noise and the controller's focal length is 6.7% short. The tracked pose
    // (fed back as each frame's warm start) used to drift in depth from 0.58 m to 0.90 m over ~400 frames
    // — a quaternion norm error amplified frame after frame — until the retreat test stopped the servo.
    let k_true = Intrinsics::centred(800.0, 640, 480);
    let k_guess = Intrinsics::new(746.1, 746.1, 324.1, 239.7, 640, 480);
    let m = marks();
    let axis = nalgebra::Unit::new_normalize(geometry::Vec3::new(0.9, 0.3, -0.2));
    for angle_deg in [120.0f64, 170.0] {
        let truth = Pose::from_parts(
            nalgebra::Translation3::new(0.03, -0.02, 0.6),
            nalgebra::UnitQuaternion::from_axis_angle(&axis, angle_deg.to_radians()),
        );
        let clean = project_marks(&k_true, &truth, &m).unwrap();
        let (goal_est, _) = estimate_pose(&k_guess, &m, &clean).unwrap();
        let config = ServoConfig {
            mode: JacobianMode::Current,
            noise_px: 0.8,
            finish_px: 1e-3,
            max_iterations: 10_000,
            ..averaging()
        };
        let servo =
            Servo::new(config, m, k_guess, Goal { image: clean, camera_T_gripper: goal_est }).unwrap();
        let depth = |p: &Pose| m.iter().map(|x| (p * x).z).sum::<f64>() / 4.0;
        let reference = depth(&goal_est);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut state = ServoState::new(goal_est);
        let mut tracker = ParaperspectiveTracker::default();
        for i in 0..1600 {
            let s = clean.map(|p| Point2::new(p.x + 0.8 * gauss(&mut rng), p.y + 0.8 * gauss(&mut rng)));
            let out = servo.step(&mut state, &s, &mut tracker);
            assert_eq!(out.status, Status::Running, "{angle_deg} deg, step {i}");
            let dz = depth(&state.camera_T_gripper) - reference;
            assert!(dz.abs() < 0.03, "{angle_deg} deg, step {i}: tracked depth off by {dz:.3} m");
        }
        assert!(state.finish_steps > 1500, "{angle_deg} deg: {} finishing steps", state.finish_steps);
    }
}

/// The bound the noise sets on the time at the goal (periods): the frames of averaging after which the
/// 0.999 quantiles of the pose's error norms are the tolerance, twice `finish_std_m`, `finish_std_deg`,
/// from one frame's covariance at the goal.
fn noise_bound_periods(config: &ServoConfig) -> f64 {
    let k = Intrinsics::centred(800.0, 640, 480);
    let jac = image_jacobian(&k, &goal(), &marks()).unwrap();
    let factor = control::LeastSquares::of_jacobian(&jac, 1e-12, 1e-3);
    let cov = pose_covariance(&factor, config.noise_px);
    let (tol_m, tol_rad) = (2.0 * config.finish_std_m, 2.0 * config.finish_std_deg.to_radians());
    frames_for_pose_tolerance(&cov, tol_m, tol_rad, STOP_Z)
}

#[test]
fn at_1_px_the_filtered_stop_takes_the_time_the_noise_bound_sets() {
    // The default: the law on the filtered error at the scheduled gain, stopping once the grasp error is
    // within the tolerance (1 mm, 0.1 deg) with 0.999 confidence. The periods it takes against the bound
    // (the frames of averaging a static pose needs), and the grasp error against the tolerance.
    let start = goal() * se3::exp(&Vec6::new(0.03, -0.02, 0.04, 0.1, 0.05, -0.2));
    let config = ServoConfig { mode: JacobianMode::Current, noise_px: 1.0, ..Default::default() };
    assert!(config.filtered_stop());
    let bound = noise_bound_periods(&config);
    let seeds = 8;
    let (mut t_sq, mut r_sq, mut worst_ratio) = (0.0, 0.0, 0.0f64);
    let mut bad = Vec::new();
    for seed in 0..seeds {
        let a = run(config, start, goal(), 40 + seed);
        let ratio = a.iterations as f64 / bound;
        let line = format!(
            "seed {seed}: {:?} after {} periods ({ratio:.3} x the bound {bound:.0}), {:.3} mm, {:.4} deg",
            a.status,
            a.iterations,
            a.translation_m * 1e3,
            a.rotation_rad.to_degrees(),
        );
        eprintln!("{line}");
        if a.status != Status::Converged
            || a.translation_m >= 1e-3
            || a.rotation_rad.to_degrees() >= 0.1
            || ratio > 1.2
        {
            bad.push(line);
        }
        worst_ratio = worst_ratio.max(ratio);
        t_sq += a.translation_m.powi(2);
        r_sq += a.rotation_rad.powi(2);
    }
    let (t_rms, r_rms) = ((t_sq / seeds as f64).sqrt(), (r_sq / seeds as f64).sqrt());
    eprintln!(
        "RMS over {seeds} seeds: {:.3} mm, {:.4} deg; worst {worst_ratio:.3} x the bound",
        t_rms * 1e3,
        r_rms.to_degrees()
    );
    assert!(bad.is_empty(), "{bad:#?}");
    // The filter's promise: the RMS errors over the seeds near the half tolerance asked (8 seeds: a wide
    // sampling spread, so within a factor 1.6).
    assert!(t_rms < 1.6 * config.finish_std_m, "{t_rms} m RMS");
    assert!(r_rms < 1.6 * config.finish_std_deg.to_radians(), "{r_rms} rad RMS");
}

#[test]
fn the_iteration_budget_follows_the_noise_bound() {
    // With the filtered stop the budget is `max_iterations` plus twice the frames the noise sets at the goal
    // (`m ∝ σ²`), so a bound above `max_iterations` no longer spends the budget before the stop.
    let k = Intrinsics::centred(800.0, 640, 480);
    let config =
        ServoConfig { mode: JacobianMode::Current, noise_px: 1.0, max_iterations: 300, ..Default::default() };
    let bound = noise_bound_periods(&config);
    assert!(bound > 1000.0, "{bound}");
    let budget = |c: ServoConfig| servo_towards(c, &k, &goal()).iteration_budget() as f64;
    assert!((budget(config) - (300.0 + BUDGET_BOUND_FACTOR * bound)).abs() <= 1.0, "{}", budget(config));
    // A quarter of the variance, a quarter of the bound.
    let half = ServoConfig { noise_px: 0.5, ..config };
    assert!((budget(half) - (300.0 + BUDGET_BOUND_FACTOR * bound / 4.0)).abs() <= 1.0, "{}", budget(half));
    // Without noise, or without the filtered stop, `max_iterations` alone.
    assert_eq!(budget(ServoConfig { noise_px: 0.0, ..config }), 300.0);
    assert_eq!(budget(ServoConfig { finish_std_m: 0.0, ..config }), 300.0);
    // The run: converged within 1.2 times the bound, where 300 iterations would have stopped it.
    let start = goal() * se3::exp(&Vec6::new(0.03, -0.02, 0.04, 0.1, 0.05, -0.2));
    let a = run(config, start, goal(), 40);
    assert_eq!(a.status, Status::Converged);
    assert!(
        a.iterations > 300 && (a.iterations as f64) < 1.2 * bound,
        "{} periods, bound {bound:.0}",
        a.iterations
    );
    assert!(a.translation_m < 1e-3 && a.rotation_rad.to_degrees() < 0.1);
}

/// The filtered stop's law, checked against nalgebra's SVD pseudo-inverse of the stacked Jacobian: from a
/// settled state at rest, the filter's update `ē ← ē + K (e − ē)` (`K = P/(P + σ²)`), the projected error
/// `‖Ĵ Ĵ⁺ ē‖` RMS over the marks, the gain at it, and the twist `g Ĵ⁺ ē` (small enough for the limits and
/// the braking to leave it alone) all come out of the step's single solve.
#[test]
fn the_filtered_law_is_the_gain_at_the_projected_error_times_the_pseudo_inverse() {
    let testkit::servo_frame::StepFrame {
        intrinsics: k,
        marks,
        camera_T_gripper: truth,
        image,
        previous,
        ..
    } = testkit::servo_frame::step_frame();
    // The goal 2 mm and 0.2 degrees from the measured pose: a twist well within the limits.
    let camera_T_goal = truth * se3::exp(&Vec6::new(0.002, -0.001, 0.001, 0.002, 0.001, -0.003));
    let goal_image = project_marks(&k, &camera_T_goal, &marks).unwrap();
    let config = ServoConfig { mode: JacobianMode::Current, noise_px: 0.5, ..Default::default() };
    let goal = Goal { image: goal_image, camera_T_gripper: camera_T_goal };
    let servo = Servo::new(config, marks, k, goal).unwrap();
    let mut state = ServoState::new(previous);
    state.iteration = 50;
    state.best_px = 1.0;
    state.filter_var = 0.01;
    let prior: [nalgebra::Vector2<f64>; 4] =
        std::array::from_fn(|j| goal_image[j] - image[j] + nalgebra::Vector2::new(0.3, -0.2) * j as f64);
    state.filtered = prior;
    let mut tracker = ParaperspectiveTracker::default();
    let out = servo.step(&mut state, &image, &mut tracker);
    assert_eq!(out.status, Status::Running);
    let gain_k = 0.01 / (0.01 + 0.25);
    let filtered: [nalgebra::Vector2<f64>; 4] =
        std::array::from_fn(|j| prior[j] + (goal_image[j] - image[j] - prior[j]) * gain_k);
    let jac = stacked_jacobian(&k, &out.camera_T_gripper, &marks).unwrap();
    let e = nalgebra::DVector::from_iterator(8, filtered.iter().flat_map(|v| [v.x, v.y]));
    let pinv = jac.clone().pseudo_inverse(1e-12).unwrap();
    let x = &pinv * &e;
    let projected = ((&jac * &x).norm_squared() / 4.0).sqrt();
    assert!((out.projected_px - projected).abs() < 1e-9 * projected, "{} vs {projected}", out.projected_px);
    let g = config.gain.at(projected);
    assert!((out.gain - g).abs() < 1e-12, "{} vs {g}", out.gain);
    let twist = out.twist.to_vector();
    assert!(
        config.limits.admits(&(x.fixed_rows::<6>(0) * g * 2.0)),
        "the check needs a twist within the limits"
    );
    for i in 0..6 {
        assert!(
            (twist[i] - g * x[i]).abs() < 1e-9 * x.norm() * g,
            "coordinate {i}: {} vs {}",
            twist[i],
            g * x[i]
        );
    }
}

/// The filtered pose's RMS errors against the SVD pseudo-inverse: `Σ = v J⁺ J⁺ᵀ` (= `v (JᵀJ)⁻¹`) with `v`
/// one frame's `σ²` before the filter runs and the filter's `P` once it does.
#[test]
fn the_filtered_pose_std_is_the_traces_of_the_pose_covariance() {
    let testkit::servo_frame::StepFrame { intrinsics: k, marks, camera_T_goal, goal_image, previous, .. } =
        testkit::servo_frame::step_frame();
    let config = ServoConfig { mode: JacobianMode::Current, noise_px: 0.5, ..Default::default() };
    let servo =
        Servo::new(config, marks, k, Goal { image: goal_image, camera_T_gripper: camera_T_goal }).unwrap();
    let jac = stacked_jacobian(&k, &previous, &marks).unwrap();
    let pinv = jac.pseudo_inverse(1e-12).unwrap();
    let cov = &pinv * pinv.transpose();
    let tr = |o: usize| (0..3).map(|i| cov[(o + i, o + i)]).sum::<f64>();
    let mut state = ServoState::new(previous);
    for (var, filtering) in [(0.25, false), (0.01, true)] {
        state.filter_var = if filtering { var } else { 0.0 };
        let (pose, std) = servo.filtered_pose_with_std(&state);
        let (t, r) = ((var * tr(0)).sqrt(), (var * tr(3)).sqrt());
        assert!((std.translation_m - t).abs() < 1e-9 * t, "{} vs {t}", std.translation_m);
        assert!((std.rotation_rad - r).abs() < 1e-9 * r, "{} vs {r}", std.rotation_rad);
        assert!(t > 0.0 && r > 0.0);
        // Before the filter runs the pose is the tracked one; with it, moved by the filter's correction.
        assert_eq!(pose == previous, !filtering);
        assert!((std.point_m(0.1) - (t + 0.1 * r)).abs() < 1e-15);
    }
}
