//! The standard scenarios in `scenarios/`: they parse, and the default strategy converges on every one of
//! them without collision, also with an approximately calibrated camera and arm (the robustness check).

mod common;

use sim::scenario::{GoalSource, Scenario};
use sim::simulate::run;

fn scenarios() -> Vec<(String, Scenario)> {
    let out = common::standard_scenarios();
    assert!(out.len() >= 7, "{} scenarios", out.len());
    out
}

#[test]
fn the_default_file_is_the_built_in_default() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/default.toml"))
        .unwrap();
    assert_eq!(Scenario::from_toml(&text).unwrap(), Scenario::default());
}

#[test]
fn the_default_strategy_converges_on_every_standard_scenario() {
    for (name, sc) in scenarios() {
        let o = run(&sc, None).unwrap();
        let r = &o.report;
        assert!(r.converged, "{name}: {}", r.stop_reason);
        assert_eq!(r.collisions, 0, "{name}");
        assert!(r.final_image_error_px < 0.25, "{name}: {}", r.final_image_error_px);
        if sc.grasp.goal_source == GoalSource::Localization {
            // The goal image of a localized object: the grasp error follows its error.
            assert!(r.goal_error_px < 1.5, "{name}: {}", r.goal_error_px);
            assert!(r.grasp_error.translation_mm < 10.0, "{name}: {:?}", r.grasp_error);
        } else {
            assert!(r.grasp_error.translation_mm < 3.0, "{name}: {:?}", r.grasp_error);
        }
    }
}

#[test]
fn robust_to_the_approximate_calibration_and_arm() {
    for (name, mut sc) in scenarios() {
        sc.camera.focal_error = 0.2;
        sc.camera.principal_point_error_px = [30.0, 30.0];
        sc.arm.link_length_error = 0.05;
        let o = run(&sc, None).unwrap();
        assert!(o.report.converged, "{name}: {}", o.report.stop_reason);
        assert_eq!(o.report.collisions, 0, "{name}");
    }
}

#[test]
fn noise_free_exact_goal_gives_a_sub_millimetre_grasp() {
    // Noise-free analytic projections (rendered frames carry the renderer's noise and centroid errors).
    let mut sc = Scenario::default();
    sc.camera.observations = sim::scenario::Observations::Ideal;
    sc.camera.noise_px = 0.0;
    sc.grasp.goal_source = GoalSource::Truth;
    let o = run(&sc, None).unwrap();
    assert!(o.report.converged);
    assert!(o.report.final_image_error_px < 0.01, "{}", o.report.final_image_error_px);
    assert!(
        o.report.grasp_error.translation_mm < 0.1 && o.report.grasp_error.rotation_deg < 0.02,
        "{:?}",
        o.report.grasp_error
    );
    assert_eq!(o.report.goal_error_px, 0.0);
}

#[test]
fn dropped_frames_and_latency_still_converge() {
    let mut sc = Scenario::default();
    sc.camera.drop_rate = 0.2;
    sc.arm.latency_periods = 2;
    let o = run(&sc, None).unwrap();
    assert!(o.report.converged, "{}", o.report.stop_reason);
    assert!(o.trace.iter().any(|r| r.dropped));
}
