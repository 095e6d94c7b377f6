//! The loop's safety in the whole simulation: latency in seconds compensated (converged, no overshoot
//! beyond 2 mm along the approach, no collision, 0 to 150 ms), and lost marks or the 180 deg starts never
//! taking the gripper below the table or into the object in any Jacobian mode. The sweep over every mode
//! on rendered frames is `#[ignore]`d (about a minute): `cargo test --release -p servograsp-sim --test
//! safety -- --ignored`.

use geometry::Vec3;
use servo::JacobianMode;
use sim::scenario::{Observations, Scenario};
use sim::simulate::{Outcome, run};
use sim::world::World;

fn load(name: &str) -> Scenario {
    let path = format!("{}/../../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Scenario::from_toml(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

/// The largest travel of the true gripper past the grasp along its approach axis (m), over the trace.
fn overshoot_m(sc: &Scenario, o: &Outcome) -> f64 {
    let world = World::new(sc).unwrap();
    let axis = world.base_T_grasp.rotation * Vec3::z();
    o.trace
        .iter()
        .map(|row| {
            let g = world.true_arm.forward(&row.joints);
            (g.translation.vector - world.base_T_grasp.translation.vector).dot(&axis)
        })
        .fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn latency_in_seconds_is_compensated_from_0_to_150_ms() {
    let mut failures = Vec::new();
    for latency in [0.0, 0.05, 0.07, 0.12, 0.15] {
        let mut sc = load("latency-120ms");
        sc.arm.latency_s = Some(latency);
        sc.camera.observations = Observations::Ideal;
        let o = run(&sc, None).unwrap();
        let r = &o.report;
        let over = overshoot_m(&sc, &o);
        let line = format!(
            "{latency} s: {}, {} iterations, overshoot {:.2} mm, grasp {:.2} mm, collisions {}",
            r.stop_reason,
            r.iterations,
            over * 1e3,
            r.grasp_error.translation_mm,
            r.collisions
        );
        eprintln!("{line}");
        if !r.converged || over > 2e-3 || r.collisions > 0 || r.grasp_error.translation_mm > 1.0 {
            failures.push(line);
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Safe whatever the outcome: no collision, never below the table, depth change within 0.5 m.
fn assert_safe(name: &str, mode: JacobianMode, o: &Outcome) {
    let r = &o.report;
    eprintln!(
        "{name} {}: {} after {} iterations, depth change {:.3} m, collisions {}",
        mode.name(),
        r.stop_reason,
        r.iterations,
        r.largest_depth_change_m,
        r.collisions
    );
    assert_eq!(r.collisions, 0, "{name} {}", mode.name());
    assert!(r.largest_depth_change_m <= 0.5, "{name} {}: {}", mode.name(), r.largest_depth_change_m);
    let worst = o.trace.iter().map(|row| row.penetration_mm).fold(0.0, f64::max);
    assert!(worst <= 0.5, "{name} {}: {worst} mm into the table or the object", mode.name());
}

#[test]
fn the_modes_that_head_for_the_table_are_stopped_by_the_keep_out() {
    // `current` and `initial` from 180 deg about the optical axis move the gripper toward the camera's
    // far side, down to the table: the keep-out stops them first.
    let sc = load("lost-marks-180");
    for mode in [JacobianMode::Current, JacobianMode::Initial] {
        let o = run(&sc, Some(mode)).unwrap();
        assert_safe("lost-marks-180", mode, &o);
        assert_eq!(o.report.stop_reason, "keep_out");
    }
}

#[test]
#[ignore]
fn every_mode_is_safe_on_150_and_180_degree_starts_with_a_mark_lost() {
    for name in ["lost-marks-150", "lost-marks-180", "rotate-160", "rotate-180"] {
        let sc = load(name);
        for mode in JacobianMode::ALL {
            let o = run(&sc, Some(mode)).unwrap();
            assert_safe(name, mode, &o);
            if mode == JacobianMode::Planned {
                assert!(o.report.converged, "{name}: {}", o.report.stop_reason);
            }
        }
    }
}
