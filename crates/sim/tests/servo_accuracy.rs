//! The servo's accuracy targets in the whole simulation (0.5 px noise on the marks): the final true image
//! error and the grasp error with an exact goal image, the alignment-driven goal with few object points,
//! and `current` stopping early with a reason instead of running away. The full tables (20 seeds, every
//! scenario) come from `cargo run --release -p servograsp-sim --example servo_accuracy`.

use servo::JacobianMode;
use sim::scenario::{GoalSource, Scenario};
use sim::simulate::run;

/// A standard scenario with ideal observations (the analytic 0.5 px mark noise these targets are set for;
/// rendered frames are tested in `observations.rs`) and the exact goal image.
fn load(name: &str) -> Scenario {
    let path = format!("{}/../../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let mut sc = Scenario::from_toml(&std::fs::read_to_string(&path).unwrap()).unwrap();
    sc.camera.observations = sim::scenario::Observations::Ideal;
    sc.grasp.goal_source = GoalSource::Truth;
    sc
}

#[test]
fn noisy_marks_and_an_exact_goal_give_a_tenth_of_a_pixel_and_a_millimetre() {
    // The scenarios with the worst seeds before the averaging (coplanar square, tetrahedral marks).
    for name in ["tutorial-ibvs-4pts", "non-coplanar", "default"] {
        for seed in [100, 101, 102] {
            let mut sc = load(name);
            sc.camera.seed = seed;
            assert_eq!(sc.camera.noise_px, 0.5);
            let r = run(&sc, None).unwrap().report;
            assert!(r.converged, "{name} seed {seed}: {}", r.stop_reason);
            assert!(r.final_image_error_px <= 0.1, "{name} seed {seed}: {} px", r.final_image_error_px);
            assert!(r.grasp_error.translation_mm <= 1.0, "{name} seed {seed}: {:?}", r.grasp_error);
            assert!(r.grasp_error.rotation_deg <= 0.2, "{name} seed {seed}: {:?}", r.grasp_error);
        }
    }
}

#[test]
fn the_alignment_goal_converges_with_few_object_points() {
    // With 6 object points the focal-only K is poorly constrained (up to +50% focal length in these
    // seeds): every estimated depth is inflated alike, and the retreat test used to stop runs whose goal
    // lies farther from the camera than the start. Now every seed converges.
    for n in [6, 8] {
        for seed in 300..310 {
            let mut sc = load("default");
            sc.grasp.goal_source = GoalSource::Alignment;
            sc.grasp.object_points = n;
            sc.camera.seed = seed;
            let o = run(&sc, None).unwrap();
            let r = &o.report;
            assert!(r.converged, "{n} points, seed {seed}: {}", r.stop_reason);
            let g = &r.grasp_error;
            let lateral = (g.translation_mm.powi(2) - g.depth_mm.powi(2)).max(0.0).sqrt();
            // The goal image's error, not the servo, sets the grasp error: laterally a few millimetres,
            // along the optical axis up to 4 cm (enough for a fingertip to touch the table: collisions are
            // counted in docs/servo.md, not asserted here).
            assert!(lateral < 5.0, "{n} points, seed {seed}: {g:?}");
        }
    }
}

#[test]
fn current_stops_early_with_a_reason_instead_of_running_away() {
    for name in ["rotate-160", "rotate-180"] {
        let o = run(&load(name), Some(JacobianMode::Current)).unwrap();
        let r = &o.report;
        assert!(!r.converged, "{name}");
        // The keep-out (the predicted gripper below the table) stops it before the retreat test does.
        assert!(["retreat", "keep_out"].contains(&r.stop_reason.as_str()), "{name}: {}", r.stop_reason);
        assert!(r.largest_depth_change_m < 0.5, "{name}: {}", r.largest_depth_change_m);
        assert!(r.iterations < 100, "{name}: {}", r.iterations);
    }
}
