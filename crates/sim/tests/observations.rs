//! Rendered observations in the servo loop: the default scenario converges from rendered frames with the
//! marks' identity kept and no frame lost; one mark hidden for 10 frames does not stop it; the standard
//! scenarios keep identity and lose no frame.

mod common;

use sim::scenario::{HideMark, Observations, Scenario};
use sim::simulate::{run, run_with};

#[test]
fn the_default_scenario_converges_from_rendered_frames() {
    let sc = Scenario::default();
    assert_eq!(sc.camera.observations, Observations::Rendered);
    let o = run(&sc, None).unwrap();
    let r = &o.report;
    println!("{}", serde_json::to_string_pretty(r).unwrap());
    assert!(r.converged, "{}", r.stop_reason);
    assert_eq!(r.observations, "rendered");
    assert_eq!(r.frames_with_lost_mark, 0);
    // Identity kept: every measured mark within a fraction of a pixel of its own true projection.
    assert!(r.max_mark_error_px < 0.5, "{}", r.max_mark_error_px);
    assert!(r.final_image_error_px < 0.25, "{}", r.final_image_error_px);
    // The goal image comes from the object's localization: the grasp error follows its error.
    assert!(r.grasp_error.translation_mm < 10.0, "{:?}", r.grasp_error);
    assert!(r.timings_us.rendered.render_median.is_some() && r.timings_us.rendered.marks_median.is_some());
    // The measured marks of the trace are the tracked ones, not the truth plus analytic noise.
    let ideal = run_with(&sc, None, Some(Observations::Ideal)).unwrap();
    assert_eq!(ideal.report.observations, "ideal");
    assert!(ideal.report.timings_us.rendered.render_median.is_none());
    assert_ne!(ideal.trace[0].s, o.trace[0].s);
}

#[test]
fn one_mark_hidden_for_10_frames_the_loop_converges() {
    let mut sc = Scenario::default();
    sc.camera.hide_mark = Some(HideMark { mark: 2, first_frame: 50, frames: 10 });
    let o = run(&sc, None).unwrap();
    let r = &o.report;
    assert!(r.converged, "{}", r.stop_reason);
    // Lost exactly while hidden (the occluder is drawn from frame 50 to 59), back with its identity.
    assert!((10..=12).contains(&r.frames_with_lost_mark), "{}", r.frames_with_lost_mark);
    assert!(r.max_mark_error_px < 0.5, "{}", r.max_mark_error_px);
    for row in &o.trace[50..60] {
        assert!(row.s[1][0].is_nan(), "tick {}", row.tick);
        assert!(row.s[0][0].is_finite() && row.s[2][0].is_finite() && row.s[3][0].is_finite());
    }
    assert!(o.trace[62].s[1][0].is_finite());
    // Hidden for longer than `max_lost_frames`: the run stops and says why.
    sc.camera.hide_mark = Some(HideMark { mark: 2, first_frame: 50, frames: 100 });
    sc.camera.max_lost_frames = 20;
    let r = run(&sc, None).unwrap().report;
    assert!(!r.converged);
    assert_eq!(r.stop_reason, "marks_lost");
}

#[test]
fn identity_kept_and_no_frame_lost_over_the_standard_scenarios() {
    // The scenarios that hide a mark on purpose lose frames by design (tests/safety.rs runs them).
    for (name, sc) in common::standard_scenarios().into_iter().filter(|(_, sc)| sc.camera.hide_mark.is_none())
    {
        let o = run_with(&sc, None, Some(Observations::Rendered)).unwrap();
        let r = &o.report;
        println!(
            "{name}: {} after {} iterations, lost frames {}, max mark error {:.3} px, render {:?} us, marks {:?} us, total {:.0} ms",
            r.stop_reason,
            r.iterations,
            r.frames_with_lost_mark,
            r.max_mark_error_px,
            r.timings_us.rendered.render_median.map(f64::round),
            r.timings_us.rendered.marks_median.map(f64::round),
            r.timings_us.total / 1e3
        );
        assert!(r.converged, "{name}: {}", r.stop_reason);
        assert_eq!(r.frames_with_lost_mark, 0, "{name}");
        assert!(r.max_mark_error_px < 0.5, "{name}: {}", r.max_mark_error_px);
        assert_eq!(r.collisions, 0, "{name}");
    }
}
