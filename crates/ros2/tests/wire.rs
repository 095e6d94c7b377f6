//! Over the wire on loopback: the simulated cell (`ros2 sim`) and the servo node (`ros2 servo`) as two
//! ROS 2 nodes (two DDS participants in this process, as two processes would be), and the default
//! scenario's grasp converging through them; then the servo's final zero twist on stop, and its braking to
//! rest when stopped in the middle of the motion.

use ros2::cell_node::{CellOptions, CellReport, run_cell};
use ros2::controller::{CellServo, RunStatus};
use ros2::goal::GoalSpec;
use ros2::msg::TwistStamped;
use ros2::servo_node::{ServoNodeOptions, ServoSummary, run_servo};
use ros2::sim_cell::SimCell;
use ros2::transport::{COMMAND_QOS, TWIST_TOPIC, Wire};
use sim::scenario::Scenario;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Listens to the twist topic on another thread until `stop`: every twist received, in order.
fn twist_listener(domain: u16, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<Vec<[f64; 6]>> {
    std::thread::spawn(move || {
        let mut wire = Wire::new("twist_listener", domain).unwrap();
        let twists = wire.subscription::<TwistStamped>(TWIST_TOPIC, &COMMAND_QOS).unwrap();
        let mut got = Vec::new();
        loop {
            // The last take after `stop` collects what arrived meanwhile.
            let last = stop.load(Ordering::SeqCst);
            while let Ok(Some((t, _))) = twists.take() {
                got.push(t.twist.to_array());
            }
            if last {
                return got;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    })
}

/// A DDS domain of this test run's own (ports differ per domain), so concurrent runs do not meet.
fn domain() -> u16 {
    100 + (std::process::id() % 100) as u16
}

/// Runs `cell` in lockstep for at most `max_frames` frames against a servo node on another thread, then stops
/// the node: the cell's report and the node's summary.
fn cell_and_servo(
    cell: &mut SimCell,
    goal: GoalSpec,
    domain: u16,
    max_frames: u64,
) -> (CellReport, ServoSummary) {
    let stop_servo = Arc::new(AtomicBool::new(false));
    let servo = {
        let stop = stop_servo.clone();
        std::thread::spawn(move || {
            let mut controller = CellServo::new(&goal).unwrap();
            let opts = ServoNodeOptions { domain, frame_id: "g".into(), ..ServoNodeOptions::default() };
            run_servo(&opts, &mut controller, &stop).unwrap()
        })
    };
    let opts = CellOptions { domain, lockstep: true, until_done: true, max_frames, ..CellOptions::default() };
    let report = run_cell(cell, &opts, &AtomicBool::new(false)).unwrap();
    stop_servo.store(true, Ordering::SeqCst);
    (report, servo.join().unwrap())
}

#[test]
fn the_default_scenario_converges_over_the_wire() {
    let mut cell = SimCell::new(&Scenario::default()).unwrap();
    let start = cell.state();
    let goal = *cell.goal();
    let domain = domain();
    let (report, summary) = cell_and_servo(&mut cell, goal, domain, 2000);
    eprintln!("start {start:?}\ncell {report:?}\nservo {summary:?}");
    assert_eq!(report.servo_status, "converged", "{report:?}");
    assert_eq!(summary.status, RunStatus::Converged);
    // `run` on this scenario: final image error below 0.1 px, grasp error a few mm (docs/experiments.md);
    // the goal image comes from the localization, so the grasp error is bounded by the goal's error.
    assert!(report.state.image_error_px < 0.5, "{report:?}");
    assert!(report.state.image_error_px < start.image_error_px / 100.0);
    assert!(report.state.grasp_error_mm < 10.0 && report.state.grasp_error_deg < 2.0, "{report:?}");
    assert!(summary.final_twist_acknowledged, "{summary:?}");
    assert!(summary.twists >= summary.images);
    // Converged: the last twist was zero, nothing to brake from.
    assert_eq!(summary.braking_twists, 0, "{summary:?}");

    // Stopped in the middle of the approach: the servo brakes from its last twist to rest, within the
    // acceleration limits, before the final zero twist. A third node on the twist topic sees them all.
    let stop_listener = Arc::new(AtomicBool::new(false));
    let listener = twist_listener(domain, stop_listener.clone());
    std::thread::sleep(Duration::from_millis(500));
    let mut cell = SimCell::new(&Scenario::default()).unwrap();
    let (report, summary) = cell_and_servo(&mut cell, goal, domain, 12);
    std::thread::sleep(Duration::from_millis(200));
    stop_listener.store(true, Ordering::SeqCst);
    let heard = listener.join().unwrap();
    eprintln!("cell {report:?}\nservo {summary:?}\nheard {heard:?}");
    assert_eq!(report.servo_status, "running", "{report:?}");
    assert_eq!((summary.status, summary.stop_reason.as_deref()), (RunStatus::Stopped, Some("shutdown")));
    assert!(summary.braking_twists >= 2 && summary.final_twist_acknowledged, "{summary:?}");
    // The tail heard: the last twist of the run, the braking twists, the final zero. The braking may reach
    // zero before the final zero twist, and a listener may miss one of two equal zeros at the end, so the
    // trailing zeros count once; the tail is the part from the last speed peak on, and it must hold every
    // braking twist (a braking twist that sped up would end it early).
    let braking = summary.braking_twists as usize;
    let (limits, dt) = (goal.config.limits, goal.config.period_s);
    let norms = |t: &[f64; 6]| {
        (t[..3].iter().map(|v| v * v).sum::<f64>().sqrt(), t[3..].iter().map(|v| v * v).sum::<f64>().sqrt())
    };
    let mut end = heard.len();
    while end >= 2 && heard[end - 1] == [0.0; 6] && heard[end - 2] == [0.0; 6] {
        end -= 1;
    }
    let speed = |t: &[f64; 6]| norms(t).0 + norms(t).1;
    let mut start = end.saturating_sub(1);
    while start > 0 && speed(&heard[start - 1]) >= speed(&heard[start]) {
        start -= 1;
    }
    let tail = &heard[start..end];
    assert!(
        tail.len() > braking,
        "{} twists from the last peak on, {braking} braking: {heard:?}",
        tail.len()
    );
    assert_eq!(tail[tail.len() - 1], [0.0; 6], "the final twist is zero");
    assert_ne!(tail[0], [0.0; 6], "the run's last twist was moving");
    for (i, pair) in tail.windows(2).enumerate() {
        let (v, w) = norms(&pair[1]);
        assert!(
            v <= limits.linear_speed * (1.0 + 1e-9) && w <= limits.angular_speed * (1.0 + 1e-9),
            "twist {i}: {v} m/s, {w} rad/s"
        );
        let change: [f64; 6] = std::array::from_fn(|k| pair[1][k] - pair[0][k]);
        let (dv, dw) = norms(&change);
        assert!(
            dv <= limits.linear_accel * dt * (1.0 + 1e-9) && dw <= limits.angular_accel * dt * (1.0 + 1e-9),
            "braking step {i}: {:.4} m/s² and {:.4} rad/s², limits {} and {}",
            dv / dt,
            dw / dt,
            limits.linear_accel,
            limits.angular_accel
        );
        // Braking: the speed never grows.
        let (v0, w0) = norms(&pair[0]);
        assert!(v <= v0 * (1.0 + 1e-12) && w <= w0 * (1.0 + 1e-12), "braking step {i} speeds up");
    }
}
