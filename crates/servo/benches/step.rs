//! One servo iteration with 4 marks: warm-started pose (estimation::pose::track), the image Jacobian and
//! the control law. Also the pieces alone.

use criterion::{Criterion, criterion_group, criterion_main};
use geometry::{Intrinsics, Point2, Point3, Vec6, se3};
use servo::*;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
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
    // A measured frame: the truth with a little noise; the previous pose one control period earlier.
    let mut image = project_marks(&k, &truth, &marks).unwrap();
    let noise = [0.3, -0.2, 0.1, 0.4, -0.5, 0.2, 0.0, -0.3];
    for j in 0..4 {
        image[j] += nalgebra::Vector2::new(noise[2 * j], noise[2 * j + 1]);
    }
    let previous = truth * se3::exp(&Vec6::new(0.001, -0.001, 0.002, 0.002, 0.001, -0.003));
    let goal = Goal { image: goal_image, camera_T_gripper: goal_pose };
    let mut group = c.benchmark_group("servo");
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
    let _: Point2 = image[0];
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
