//! Latency compensation on a kinematic gripper behind a delay line: the command issued at `t` moves the
//! gripper from `t + L` until the next command takes over at its own issue time plus `L` (any `L` in
//! seconds). The servo, through `Supervisor` and its Smith predictor, must not overshoot the goal along the
//! approach by more than 2 mm from 0 to 150 ms; without the prediction it does.

mod common;

use common::servo_towards;
use geometry::{Intrinsics, Pose, Vec3, Vec6, se3};
use servo::*;
use std::collections::VecDeque;

/// The gripper behind a delay line: commands queue with the time they start to act.
struct DelayedArm {
    pose: Pose,
    time: f64,
    acting: Vec6,
    pending: VecDeque<(f64, Vec6)>,
}

impl DelayedArm {
    fn command(&mut self, issued_s: f64, latency_s: f64, twist: Vec6) {
        self.pending.push_back((issued_s + latency_s, twist));
    }

    /// Moves the gripper on to time `to`, switching commands exactly when they start to act.
    fn advance(&mut self, to: f64) {
        while let Some(&(start, twist)) = self.pending.front() {
            if start > to {
                break;
            }
            self.pose *= se3::exp(&(self.acting * (start - self.time).max(0.0)));
            self.time = self.time.max(start);
            self.acting = twist;
            self.pending.pop_front();
        }
        self.pose *= se3::exp(&(self.acting * (to - self.time)));
        self.time = to;
    }
}

struct Outcome {
    status: Status,
    /// Largest travel of the gripper's origin past the goal along the approach (m).
    overshoot_m: f64,
    /// Final distance to the goal once every queued command has acted (m).
    final_m: f64,
    periods: u32,
}

/// Servo from 10 cm before the goal along its approach axis (G's z), a few mm off and 2 degrees turned (a
/// pre-grasp reached to within a few pixels, the final approach of a grasp), with the
/// plant's latency `plant_s` and the predictor's `predicted_s`.
fn run(mode: JacobianMode, plant_s: f64, predicted_s: f64) -> Outcome {
    let goal = Pose::from_parts(
        nalgebra::Translation3::new(0.02, -0.01, 0.7),
        nalgebra::UnitQuaternion::from_scaled_axis(Vec3::new(2.6, 0.3, 0.2)),
    );
    let start = goal * se3::exp(&Vec6::new(0.004, -0.003, -0.10, 0.02, -0.015, 0.03));
    let servo = servo_towards(
        ServoConfig { mode, ..Default::default() },
        &Intrinsics::centred(800.0, 640, 480),
        &goal,
    );
    let (k, m) = (*servo.intrinsics(), servo.marks());
    let dt = servo.config().period_s;
    let (start_est, _) = estimate_pose(&k, m, &project_marks(&k, &start, m).unwrap()).unwrap();
    let loop_config = SupervisorConfig { latency_s: predicted_s, ..Default::default() };
    let mut sup = Supervisor::<4>::new(ServoState::new(start_est), loop_config).unwrap();
    let mut tracker = ParaperspectiveTracker::default();
    let mut arm = DelayedArm { pose: start, time: 0.0, acting: Vec6::zeros(), pending: VecDeque::new() };
    let approach: Vec3 = goal.rotation * Vec3::z();
    let past = |p: &Pose| (p.translation.vector - goal.translation.vector).dot(&approach);
    let mut overshoot: f64 = f64::NEG_INFINITY;
    for period in 0..3000u32 {
        let now = period as f64 * dt;
        let image = project_marks(&k, &arm.pose, m).unwrap();
        let out = sup.step(&servo, &image, now, now, &mut tracker).unwrap();
        arm.command(now, plant_s, out.twist.to_vector());
        let status = out.step.map_or(Status::Running, |s| s.status);
        // Fine steps to catch the largest excursion between frames.
        for sub in 1..=8 {
            arm.advance(now + dt * sub as f64 / 8.0);
            overshoot = overshoot.max(past(&arm.pose));
        }
        if status != Status::Running {
            arm.command(now + dt, plant_s, Vec6::zeros());
            for sub in 1..=80 {
                arm.advance(now + dt + (plant_s + dt) * sub as f64 / 80.0);
                overshoot = overshoot.max(past(&arm.pose));
            }
            let final_m = se3::distance(&arm.pose, &goal).1;
            return Outcome { status, overshoot_m: overshoot, final_m, periods: period + 1 };
        }
    }
    panic!("no end in 3000 periods");
}

#[test]
fn the_predictor_keeps_the_overshoot_within_2_mm_up_to_150_ms() {
    let mut failures = Vec::new();
    for mode in [JacobianMode::Planned, JacobianMode::Current] {
        for latency in [0.0, 0.025, 0.04, 0.07, 0.12, 0.15] {
            let o = run(mode, latency, latency);
            let line = format!(
                "{} {latency} s: {:?}, overshoot {:.2} mm, final {:.3} mm, {} periods",
                mode.name(),
                o.status,
                o.overshoot_m * 1e3,
                o.final_m * 1e3,
                o.periods
            );
            eprintln!("{line}");
            if o.status != Status::Converged || o.overshoot_m > 2e-3 || o.final_m > 1e-3 {
                failures.push(line);
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn without_the_prediction_the_same_latency_overshoots() {
    for mode in [JacobianMode::Planned, JacobianMode::Current] {
        let o = run(mode, 0.12, 0.0);
        eprintln!(
            "{} uncompensated 120 ms: {:?}, overshoot {:.2} mm",
            mode.name(),
            o.status,
            o.overshoot_m * 1e3
        );
        assert!(o.overshoot_m > 2e-3, "{} mm", o.overshoot_m * 1e3);
    }
}
