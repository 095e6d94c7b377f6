//! One servo iteration with 4 marks: warm-started pose (estimation::pose::track), the image Jacobian and
//! the control law; also the pieces alone. Each target runs twice: in wall time (group `servo`) and in the
//! thread's CPU time (group `cpu/servo`, `benchtime::CpuTime`), which on a loaded machine leaves out the
//! time the thread waits for a core.
//!
//! `cargo bench -p servograsp-servo --bench step -- --warm-up-time 1 --measurement-time 3`

use criterion::Criterion;
use criterion::measurement::Measurement;
use servo::*;
use std::hint::black_box;
use testkit::servo_frame::{StepFrame, step_frame};

fn bench<M: Measurement + 'static>(c: &mut Criterion<M>, prefix: &str) {
    // A measured frame: the truth with a little noise; the previous pose one control period earlier.
    let StepFrame {
        intrinsics: k,
        marks,
        camera_T_goal,
        goal_image,
        camera_T_gripper: truth,
        image,
        previous,
    } = step_frame();
    let goal = Goal { image: goal_image, camera_T_gripper: camera_T_goal };
    let mut group = c.benchmark_group(format!("{prefix}servo"));
    for mode in [JacobianMode::Current, JacobianMode::Planned] {
        let servo =
            Servo::new(ServoConfig { mode, noise_px: 0.5, ..Default::default() }, marks, k, goal).unwrap();
        let mut warm = ServoState::new(previous);
        servo.step(&mut warm, &image, &mut ParaperspectiveTracker::default());
        warm.camera_T_gripper = previous;
        group.bench_function(format!("step_4_marks_{}", mode.name()), |b| {
            let mut tracker = ParaperspectiveTracker::default();
            b.iter(|| {
                let mut state = warm;
                black_box(servo.step(&mut state, black_box(&image), &mut tracker))
            })
        });
        if mode == JacobianMode::Current {
            group.bench_function("step_4_marks_current_gauss_newton_tracker", |b| {
                let mut tracker = GaussNewtonTracker::default();
                b.iter(|| {
                    let mut state = warm;
                    black_box(servo.step(&mut state, black_box(&image), &mut tracker))
                })
            });
        }
    }
    // The finishing (averaging) phase near the goal: the law uses the Jacobian at the goal pose.
    let near_goal = Goal { image: project_marks(&k, &truth, &marks).unwrap(), camera_T_gripper: truth };
    let servo = Servo::new(
        ServoConfig { mode: JacobianMode::Current, noise_px: 0.5, ..Default::default() },
        marks,
        k,
        near_goal,
    )
    .unwrap();
    let mut finishing = ServoState::new(previous);
    finishing.iteration = 200;
    finishing.finish_steps = 10;
    finishing.best_px = 0.1;
    assert_eq!(
        servo.step(&mut finishing.clone(), &image, &mut ParaperspectiveTracker::default()).status,
        Status::Running
    );
    group.bench_function("step_4_marks_current_finishing", |b| {
        let mut tracker = ParaperspectiveTracker::default();
        b.iter(|| {
            let mut state = finishing;
            black_box(servo.step(&mut state, black_box(&image), &mut tracker))
        })
    });
    group.bench_function("pose_track_4_marks", |b| {
        b.iter(|| estimation::pose::track(&k, &marks, black_box(&image), black_box(&previous)))
    });
    group.bench_function("jacobian_4_marks", |b| b.iter(|| image_jacobian(&k, black_box(&truth), &marks)));
    group.bench_function("control_law_4_marks", |b| {
        let jac = image_jacobian(&k, &truth, &marks).unwrap();
        let e: [nalgebra::Vector2<f64>; 4] = std::array::from_fn(|j| goal_image[j] - image[j]);
        b.iter(|| {
            let (jtj, jte) = control::normal_equations(black_box(&jac), black_box(&e));
            control::solve_least_squares(&jtj, &jte, 1e-12, 1e-3)
        })
    });
    group.finish();
}

benchtime::prefixed_main!(bench);
