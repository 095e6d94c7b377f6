//! The supervised step: a stalled camera decelerates the gripper within the acceleration limits and then
//! stops it (the watchdog), lost marks decelerate it, and bad time stamps are refused.

mod common;

use geometry::{Intrinsics, Point2, Pose, Vec3, Vec6, se3};
use nalgebra::{Translation3, UnitQuaternion};
use servo::*;

fn setup() -> (Servo<4>, Pose, Pose) {
    let k = Intrinsics::centred(800.0, 640, 480);
    let m = common::marks();
    let goal = Pose::from_parts(
        Translation3::new(0.02, -0.01, 0.7),
        UnitQuaternion::from_scaled_axis(Vec3::new(2.6, 0.3, 0.2)),
    );
    let start = goal * se3::exp(&Vec6::new(0.03, -0.02, -0.12, 0.05, -0.05, 0.2));
    let s_goal = project_marks(&k, &goal, &m).unwrap();
    let config = ServoConfig { mode: JacobianMode::Current, ..Default::default() };
    (Servo::new(config, m, k, Goal { image: s_goal, camera_T_gripper: goal }).unwrap(), start, goal)
}

fn norms(t: &Vec6) -> (f64, f64) {
    (t.fixed_rows::<3>(0).norm(), t.fixed_rows::<3>(3).norm())
}

/// The supervised servo after ten live frames from `start` (each one new, the gripper moving as commanded).
struct Moving {
    sup: Supervisor<4>,
    tracker: ParaperspectiveTracker,
    /// The gripper's true pose after the ten frames.
    pose: Pose,
    /// The last twist.
    previous: Vec6,
    /// The last frame's marks.
    last_image: [Point2; 4],
}

fn ten_live_frames(servo: &Servo<4>, start: Pose) -> Moving {
    let (k, m, dt) = (*servo.intrinsics(), servo.marks(), servo.config().period_s);
    let mut sup = Supervisor::<4>::new(ServoState::new(start), SupervisorConfig::default()).unwrap();
    let mut tracker = ParaperspectiveTracker::default();
    let (mut pose, mut previous, mut last_image) = (start, Vec6::zeros(), [Point2::origin(); 4]);
    for i in 0..10 {
        let now = i as f64 * dt;
        last_image = project_marks(&k, &pose, m).unwrap();
        let out = sup.step(servo, &last_image, now, now, &mut tracker).unwrap();
        assert_eq!(out.frame, Freshness::New);
        previous = out.twist.to_vector();
        pose = out.twist.integrate(&pose, dt);
    }
    Moving { sup, tracker, pose, previous, last_image }
}

#[test]
fn a_stalled_camera_decelerates_then_stops() {
    let (servo, start, _) = setup();
    let (k, m, dt) = (*servo.intrinsics(), servo.marks(), servo.config().period_s);
    let lim = servo.config().limits;
    // Ten live frames get the gripper moving.
    let Moving { mut sup, mut tracker, pose, mut previous, last_image } = ten_live_frames(&servo, start);
    assert!(norms(&previous).0 > 0.05, "{previous}");
    // The camera stalls: the frame of t = 0.36 s is offered again and again.
    let frame_s = 9.0 * dt;
    for i in 10..20 {
        let now = i as f64 * dt;
        let out = sup.step(&servo, &last_image, frame_s, now, &mut tracker).unwrap();
        let t = out.twist.to_vector();
        let (dl, da) = norms(&(t - previous));
        let age_periods = i - 9;
        if age_periods <= 3 {
            assert!(matches!(out.frame, Freshness::Repeated { .. }), "{i}: {:?}", out.frame);
            assert!(
                dl <= lim.linear_accel * dt * (1.0 + 1e-9) && da <= lim.angular_accel * dt * (1.0 + 1e-9)
            );
            assert!(norms(&t).0 < norms(&previous).0, "{i}: not slowing down");
            assert!(t.dot(&previous) > 0.0);
        } else {
            assert!(matches!(out.frame, Freshness::Expired { .. }), "{i}: {:?}", out.frame);
            assert_eq!(t, Vec6::zeros());
        }
        previous = t;
    }
    // A new frame revives the servo.
    let now = 20.0 * dt;
    let image = project_marks(&k, &pose, m).unwrap();
    let out = sup.step(&servo, &image, now, now, &mut tracker).unwrap();
    assert_eq!(out.frame, Freshness::New);
    assert!(out.step.is_some());
}

#[test]
fn lost_marks_decelerate_to_rest_within_the_limits() {
    let (servo, start, _) = setup();
    let (dt, lim) = (servo.config().period_s, servo.config().limits);
    let Moving { mut sup, mut previous, .. } = ten_live_frames(&servo, start);
    let n = steps_to_rest(&previous, &lim, dt);
    assert!(n > 0);
    for i in 0..n {
        let t = sup.without_marks(&servo, (10 + i) as f64 * dt).twist.to_vector();
        let (dl, da) = norms(&(t - previous));
        assert!(dl <= lim.linear_accel * dt * (1.0 + 1e-9) && da <= lim.angular_accel * dt * (1.0 + 1e-9));
        previous = t;
    }
    assert_eq!(previous, Vec6::zeros());
}

#[test]
fn bad_time_stamps_are_refused_and_change_nothing() {
    let (servo, start, _) = setup();
    let image = project_marks(servo.intrinsics(), &start, servo.marks()).unwrap();
    let mut sup = Supervisor::<4>::new(ServoState::new(start), SupervisorConfig::default()).unwrap();
    let mut tracker = ParaperspectiveTracker::default();
    let before = sup;
    assert_eq!(sup.step(&servo, &image, f64::NAN, 0.0, &mut tracker), Err(StepError::NonFiniteTime));
    assert_eq!(sup.step(&servo, &image, 0.0, f64::INFINITY, &mut tracker), Err(StepError::NonFiniteTime));
    assert!(matches!(
        sup.step(&servo, &image, 0.5, 0.0, &mut tracker),
        Err(StepError::FrameFromTheFuture { .. })
    ));
    let mut bad = image;
    bad[0].x = f64::NAN;
    assert_eq!(sup.step(&servo, &bad, 0.0, 0.0, &mut tracker), Err(StepError::NonFiniteImage { mark: 0 }));
    assert_eq!(sup, before);
    assert!(
        Supervisor::<4>::new(
            ServoState::new(start),
            SupervisorConfig { latency_s: -0.1, ..Default::default() }
        )
        .is_err()
    );
}
