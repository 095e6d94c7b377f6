//! Closed-loop checks of the servo on a kinematic gripper (the commanded body twist is applied exactly):
//! every mode's behaviour on rotations about the optical axis, and the default's convergence.

mod common;

use common::{marks, servo_towards};
use geometry::{Intrinsics, Point3, Pose, Vec3, Vec6, se3};
use nalgebra::{Translation3, UnitQuaternion};
use servo::*;

struct Run {
    status: Status,
    iterations: u32,
    final_px: f64,
    largest_depth_change_m: f64,
    max_path_deviation_px: f64,
}

/// Servo from `start` to `goal` with the true intrinsics and no noise.
fn run(mode: JacobianMode, start: Pose, goal: Pose) -> Run {
    let servo = servo_towards(
        ServoConfig { mode, ..Default::default() },
        &Intrinsics::centred(800.0, 640, 480),
        &goal,
    );
    let (k, m, s_goal) = (*servo.intrinsics(), servo.marks(), servo.goal().image);
    let s0 = project_marks(&k, &start, m).unwrap();
    let (start_est, _) = estimate_pose(&k, m, &s0).unwrap();
    let mut state = ServoState::new(start_est);
    let mut tracker = ParaperspectiveTracker::default();
    let mut pose = start;
    let c = Point3::from(m.iter().fold(Vec3::zeros(), |a, p| a + p.coords) / 4.0);
    let z0 = (start * c).z;
    let mut dz: f64 = 0.0;
    let mut dev: f64 = 0.0;
    loop {
        let s = project_marks(&k, &pose, m).unwrap();
        for j in 0..4 {
            // Distance of the mark to the straight segment s0 -> s*.
            let a = s0[j].coords;
            let d = s_goal[j].coords - a;
            let t = ((s[j].coords - a).dot(&d) / d.norm_squared().max(1e-12)).clamp(0.0, 1.0);
            dev = dev.max((s[j].coords - (a + d * t)).norm());
        }
        let out = servo.step(&mut state, &s, &mut tracker);
        if out.status != Status::Running {
            return Run {
                status: out.status,
                iterations: state.iteration,
                final_px: common::rms_px(&k, &pose, m, &s_goal),
                largest_depth_change_m: dz,
                max_path_deviation_px: dev,
            };
        }
        pose = out.twist.integrate(&pose, servo.config().period_s);
        dz = dz.max(((pose * c).z - z0).abs());
    }
}

/// The goal pose and a start turned by `deg` degrees about the optical axis through the marks' centroid.
fn about_optical_axis(deg: f64) -> (Pose, Pose) {
    let goal = Pose::from_parts(
        Translation3::new(0.02, -0.01, 0.78),
        UnitQuaternion::from_axis_angle(&Vec3::x_axis(), 0.2),
    );
    let c = goal * Point3::from(marks().iter().fold(Vec3::zeros(), |a, p| a + p.coords) / 4.0);
    let turn = UnitQuaternion::from_axis_angle(&Vec3::z_axis(), deg.to_radians());
    let about = Pose::from_parts(Translation3::from(c.coords), turn) * Pose::translation(-c.x, -c.y, -c.z);
    (goal, about * goal)
}

#[test]
fn default_converges_about_the_optical_axis_up_to_180_degrees() {
    for deg in [30.0, 90.0, 160.0, 180.0] {
        let (goal, start) = about_optical_axis(deg);
        let r = run(JacobianMode::Planned, start, goal);
        assert_eq!(r.status, Status::Converged, "{deg} deg");
        assert!(r.final_px < 0.02, "{deg} deg: {} px", r.final_px);
        assert!(r.largest_depth_change_m < 0.05, "{deg} deg: {}", r.largest_depth_change_m);
        eprintln!("planned {deg}: {} iterations", r.iterations);
    }
}

#[test]
fn current_stops_early_at_180_degrees_with_a_reason() {
    let (goal, start) = about_optical_axis(180.0);
    let r = run(JacobianMode::Current, start, goal);
    assert!(matches!(r.status, Status::Stopped(_)), "{:?}", r.status);
    assert!(r.largest_depth_change_m < 0.5);
}

#[test]
fn current_moves_marks_on_near_straight_lines() {
    let (goal, _) = about_optical_axis(0.0);
    let start = goal * se3::exp(&Vec6::new(0.04, -0.03, -0.05, 0.1, -0.1, 0.5));
    let r = run(JacobianMode::Current, start, goal);
    assert_eq!(r.status, Status::Converged);
    assert!(r.max_path_deviation_px < 2.0, "{}", r.max_path_deviation_px);
}

#[test]
fn mean_converges_at_180_degrees() {
    let (goal, start) = about_optical_axis(180.0);
    let r = run(JacobianMode::Mean, start, goal);
    assert_eq!(r.status, Status::Converged);
}

#[test]
fn default_converges_from_random_poses_up_to_120_degrees() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (goal, _) = about_optical_axis(0.0);
    let n = 40;
    for i in 0..n {
        let axis =
            Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        let angle = rng.random_range(0.0..120f64).to_radians();
        let w = axis.normalize() * angle;
        let t = Vec3::new(
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.05..0.05),
        );
        let start = goal * se3::exp(&Vec6::new(t.x, t.y, t.z, w.x, w.y, w.z));
        let k = Intrinsics::centred(800.0, 640, 480);
        // Only starts where all marks are in view and in front of the camera.
        let Ok(s0) = project_marks(&k, &start, &marks()) else { continue };
        if s0.iter().any(|p| !k.contains(p, 0.0)) {
            continue;
        }
        let r = run(JacobianMode::Planned, start, goal);
        assert_eq!(r.status, Status::Converged, "trial {i}: {:?}", r.status);
    }
}

/// The estimator as a public caller reaches it: `estimation::pose::track_pose_with_options`, which checks the
/// intrinsics on every call (the servo's tracker takes them checked once).
struct CheckingEveryFrame(ParaperspectiveTracker);

impl PoseTracker<4> for CheckingEveryFrame {
    fn track(
        &mut self,
        intrinsics: &CheckedIntrinsics,
        model: &[Point3; 4],
        image: &[geometry::Point2; 4],
        previous: &Pose,
    ) -> Result<Pose, TrackError> {
        estimation::pose::track_pose_with_options(intrinsics.get(), model, image, previous, &self.0.options)
            .map_err(|_| TrackError::Estimator("refused"))
    }
}

/// The intrinsics checked once change nothing: with 0.5 px of noise, every step of a whole grasp (the
/// planned path, the switch, the filtered stop) gives the same output and state, bit for bit, as the
/// estimator that checks them on every frame.
#[test]
fn the_tracker_with_intrinsics_checked_once_steps_bit_for_bit_as_the_checking_estimator() {
    use rand::{RngExt, SeedableRng};
    let k = Intrinsics::centred(800.0, 640, 480);
    let (goal, start) = about_optical_axis(60.0);
    let servo = servo_towards(ServoConfig { noise_px: 0.5, ..Default::default() }, &k, &goal);
    let m = *servo.marks();
    let (start_est, _) = estimate_pose(&k, &m, &project_marks(&k, &start, &m).unwrap()).unwrap();
    let (mut a, mut b) = (ServoState::new(start_est), ServoState::new(start_est));
    let mut fast = ParaperspectiveTracker::default();
    let mut checking = CheckingEveryFrame(ParaperspectiveTracker::default());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut pose = start;
    let mut steps = 0;
    loop {
        let s = project_marks(&k, &pose, &m)
            .unwrap()
            .map(|p| p + nalgebra::Vector2::new(rng.random_range(-0.8..0.8), rng.random_range(-0.8..0.8)));
        // Compared as printed (every float's shortest round-trip form, so bit for bit, NaN included).
        let out = servo.step(&mut a, &s, &mut fast);
        let other = servo.step(&mut b, &s, &mut checking);
        assert_eq!(format!("{out:?}"), format!("{other:?}"), "step {steps}");
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "state after step {steps}");
        steps += 1;
        if out.status != Status::Running || steps > 3000 {
            assert_eq!(out.status, Status::Converged);
            break;
        }
        pose = out.twist.integrate(&pose, servo.config().period_s);
    }
    assert!(steps > 50, "{steps} steps");
    eprintln!("{steps} steps alike");
}
