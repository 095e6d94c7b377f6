//! `servo::Servo::step` does not touch the heap: the benchmark's frame (`testkit::servo_frame`) stepped in
//! every Jacobian mode with the project's pose tracker, in the filtered stop and the finishing phase, checked
//! with a counting global allocator (this test binary only).

use servo::{
    Goal, JacobianMode, ParaperspectiveTracker, Servo, ServoConfig, ServoState, Status, project_marks,
};
use testkit::allocations::{Counting, allocations_during};
use testkit::servo_frame::{StepFrame, step_frame};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_step_does_not_allocate() {
    let StepFrame { intrinsics: k, marks, camera_T_goal, goal_image, camera_T_gripper, image, previous } =
        step_frame();
    let goal = Goal { image: goal_image, camera_T_gripper: camera_T_goal };
    for mode in JacobianMode::ALL {
        let servo =
            Servo::new(ServoConfig { mode, noise_px: 0.5, ..Default::default() }, marks, k, goal).unwrap();
        let mut tracker = ParaperspectiveTracker::default();
        let mut state = ServoState::new(previous);
        let n = allocations_during(|| {
            for _ in 0..20 {
                let out = servo.step(&mut state, std::hint::black_box(&image), &mut tracker);
                assert_eq!(out.status, Status::Running, "{mode:?}");
                state.camera_T_gripper = previous;
            }
        });
        assert_eq!(n, 0, "{mode:?}: the step allocated");
    }
    // The finishing phase near the goal (the Jacobian at the previous frame's pose).
    let near = Goal { image: project_marks(&k, &camera_T_gripper, &marks).unwrap(), camera_T_gripper };
    let config = ServoConfig { mode: JacobianMode::Current, noise_px: 0.5, ..Default::default() };
    let servo = Servo::new(config, marks, k, near).unwrap();
    let mut state = ServoState::new(previous);
    (state.iteration, state.finish_steps, state.best_px) = (200, 10, 0.1);
    let n = allocations_during(|| {
        std::hint::black_box(servo.step(&mut state, &image, &mut ParaperspectiveTracker::default()));
    });
    assert_eq!(n, 0, "the finishing step allocated");
    // The counter works.
    assert!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);
}
