//! CPU time of one servo step (4 marks, warm-started pose, Jacobian, control law), measured with the
//! thread's on-CPU time from `/proc/thread-self/schedstat` (Linux), so that other processes competing for
//! the cores do not inflate it the way they inflate wall-clock benchmarks.
//!
//! `cargo run --release -p servograsp-servo --example step_cpu_time`

use geometry::{Intrinsics, Point3, Vec6, se3};
use servo::*;
use std::hint::black_box;

fn cpu_ns() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

#[cfg_attr(test, allow(dead_code))]
fn main() {
    measure(200_000);
}

/// The figures, each the best of 5 rounds of `n` calls.
fn measure(n: usize) {
    let k = Intrinsics::centred(800.0, 640, 480);
    let marks = [
        Point3::new(0.05, 0.04, -0.07),
        Point3::new(-0.05, 0.04, -0.10),
        Point3::new(-0.05, -0.04, -0.07),
        Point3::new(0.04, -0.05, -0.12),
    ];
    let goal_pose = se3::exp(&Vec6::new(0.01, -0.02, 0.75, 0.2, -0.1, 0.3));
    let goal_image = project_marks(&k, &goal_pose, &marks).unwrap();
    let truth = goal_pose * se3::exp(&Vec6::new(0.03, 0.02, -0.05, 0.1, 0.05, 0.4));
    let mut image = project_marks(&k, &truth, &marks).unwrap();
    let noise = [0.3, -0.2, 0.1, 0.4, -0.5, 0.2, 0.0, -0.3];
    for j in 0..4 {
        image[j] += nalgebra::Vector2::new(noise[2 * j], noise[2 * j + 1]);
    }
    let previous = truth * se3::exp(&Vec6::new(0.001, -0.001, 0.002, 0.002, 0.001, -0.003));
    let goal = Goal { image: goal_image, camera_T_gripper: goal_pose };
    for mode in [JacobianMode::Current, JacobianMode::Planned] {
        let servo = Servo {
            config: ServoConfig { mode, noise_px: 0.5, ..Default::default() },
            marks,
            intrinsics: k,
            goal,
        };
        let mut warm = ServoState::new(previous);
        servo.step(&mut warm, &image, &mut ParaperspectiveTracker::default());
        warm.camera_T_gripper = previous;
        for (name, gn) in [("estimation::pose::track", false), ("GaussNewtonTracker", true)] {
            let mut best = f64::INFINITY;
            for _ in 0..5 {
                let t0 = cpu_ns().expect("/proc/thread-self/schedstat is readable");
                for _ in 0..n {
                    let mut state = warm;
                    if gn {
                        black_box(servo.step(
                            &mut state,
                            black_box(&image),
                            &mut GaussNewtonTracker::default(),
                        ));
                    } else {
                        black_box(servo.step(
                            &mut state,
                            black_box(&image),
                            &mut ParaperspectiveTracker::default(),
                        ));
                    }
                }
                let t1 = cpu_ns().unwrap();
                best = best.min((t1 - t0) as f64 / n as f64);
            }
            println!("step, mode {}, tracker {name}: {:.0} ns CPU time (best of 5 x {n})", mode.name(), best);
        }
    }
    // The finishing (averaging) phase near the goal: the law uses the Jacobian at the goal pose.
    let near_goal = Goal { image: project_marks(&k, &truth, &marks).unwrap(), camera_T_gripper: truth };
    let servo = Servo {
        config: ServoConfig { mode: JacobianMode::Current, noise_px: 0.5, ..Default::default() },
        marks,
        intrinsics: k,
        goal: near_goal,
    };
    let mut finishing = ServoState::new(previous);
    finishing.iteration = 200;
    finishing.finish_steps = 10;
    finishing.best_px = 0.1;
    assert_eq!(
        servo.step(&mut finishing.clone(), &image, &mut ParaperspectiveTracker::default()).status,
        Status::Running
    );
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t0 = cpu_ns().unwrap();
        for _ in 0..n {
            let mut state = finishing;
            black_box(servo.step(&mut state, black_box(&image), &mut ParaperspectiveTracker::default()));
        }
        best = best.min((cpu_ns().unwrap() - t0) as f64 / n as f64);
    }
    println!("step, mode current, finishing phase, tracker estimation::pose::track: {best:.0} ns CPU time");
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t0 = cpu_ns().unwrap();
        for _ in 0..n {
            black_box(estimation::pose::track(&k, &marks, black_box(&image), black_box(&previous)).ok());
        }
        best = best.min((cpu_ns().unwrap() - t0) as f64 / n as f64);
    }
    println!("estimation::pose::track alone: {best:.0} ns CPU time");
}

#[cfg(test)]
mod tests {
    /// The harness runs end to end (rounds of 10 calls; the figures come from `cargo run --release`).
    #[test]
    fn the_measurement_runs() {
        super::measure(10);
    }
}
