//! Why did a guarded run touch? The trials of `servograsp batch --seed SEED --observations ideal` run with
//! the keep-out guard; for every run whose true gripper touches the object or the table (penetration above
//! the collision tolerance), one line at its first touching period: what the guard saw (the estimated
//! gripper's signed clearance to the grown object box, the margin) against the truth (the true gripper's
//! clearance to the true box), the estimated pose's error relative to the estimated object, the speed, the
//! status (running, or braking after a stop); the clearances are those of the boxes' corners (positive
//! with a contact: an edge of the object in a box's face). While braking the estimate is the one at the
//! stop. On stderr, one line per `keep_out` stop (its path time τ and intrusion). Last, per mode: runs,
//! converged, `keep_out` stops, runs that touch.
//!
//! `cargo run --release -p servograsp-sim --example keep_out_probe -- TRIALS SEED MODE...`
//! (defaults: 1000 trials, seed 1, modes current and initial; 2 threads).

#[path = "support/standard.rs"]
mod standard;
use geometry::{Pose, se3};
use servo::JacobianMode;
use sim::keep_out::keep_out_guard;
use sim::simulate::{CONTACT_TOLERANCE_M, Tick, run_probed};

fn main() {
    let (trials, seed, modes) = standard::trials_seed_modes();
    type Worker = (Vec<String>, Vec<[u32; 4]>);
    let results: Vec<Worker> =
        standard::over_batch_trials(trials, seed, |(lines, tally): &mut Worker, i, scenario| {
            tally.resize(modes.len(), [0; 4]);
            for (m, t) in modes.iter().zip(tally.iter_mut()) {
                let Some((report, line)) = probe(scenario, *m, i) else { continue };
                t[0] += 1;
                t[1] += u32::from(report.converged);
                t[2] += u32::from(report.stop_reason == "keep_out");
                t[3] += u32::from(line.is_some());
                lines.extend(line);
            }
        });
    println!(
        "trial mode tick phase status sigma_px focal_err | est_clear_mm margin_mm in_corr_est | true_clear_mm \
         table_mm | rel_err_mm (x y z camera) rel_err_deg | speed_mps | stop"
    );
    for l in results.iter().flat_map(|r| &r.0) {
        println!("{l}");
    }
    println!("| mode | runs | converged | keep_out stops | runs that touch |");
    println!("|---|---|---|---|---|");
    for (k, m) in modes.iter().enumerate() {
        let sum = |c: usize| results.iter().map(|r| r.1.get(k).map_or(0, |t| t[c])).sum::<u32>();
        println!("| {} | {} | {} | {} | {} |", m.name(), sum(0), sum(1), sum(2), sum(3));
    }
}

/// The signed distance (m) of the outline `points` of a gripper at `world_T_gripper` to `keep_out`'s object
/// box grown by `margin_m` (negative inside).
fn clearance(
    keep_out: &servo::KeepOut,
    world_T_gripper: &Pose,
    guard: &cell::KeepOutGuard,
    margin_m: f64,
) -> f64 {
    let b = &keep_out.object;
    let to_box = b.world_T_box.inverse() * world_T_gripper;
    guard
        .boxes
        .iter()
        .flat_map(|g| g.corners())
        .map(|g| {
            let local = to_box * g;
            let d = local.coords.abs() - b.half_extents.add_scalar(margin_m);
            let outside = d.sup(&geometry::Vec3::zeros()).norm();
            if outside > 0.0 { outside } else { d.max() }
        })
        .fold(f64::INFINITY, f64::min)
}

fn probe(
    scenario: &sim::scenario::Scenario,
    mode: JacobianMode,
    index: u64,
) -> Option<(sim::report::Report, Option<String>)> {
    let mut line = None;
    let mut stopped_at = None;
    let mut tick = 0u32;
    let mut look = |t: &Tick<'_>| {
        tick += 1;
        if stopped_at.is_none() && !matches!(t.output.status, cell::Status::Running) {
            stopped_at = Some(tick);
            if let cell::Status::Stopped(cell::StopReason::KeepOut(i)) = t.output.status {
                let std = t.controller.keep_out_pose().map(|p| p.1);
                let state = t.controller.state();
                eprintln!(
                    "STOP {index} {} tick {tick} {:?} tau {:.3} v {:.3} bend_mm {:.0} {i:?} std {std:?}",
                    mode.name(),
                    t.controller.phase(),
                    t.output.tau,
                    state.map_or(f64::NAN, |s| s.twist.fixed_rows::<3>(0).norm()),
                    state.and_then(|s| s.path).map_or(f64::NAN, |p| p.bend().norm() * 1e3),
                );
            }
        }
        if line.is_some() {
            return;
        }
        let w = t.world;
        let base_T_g = w.true_arm.forward(&t.joints);
        let pen = w.penetration(&base_T_g, w.scenario.gripper.opening_m);
        if pen <= CONTACT_TOLERANCE_M {
            return;
        }
        let (Some(guard), Some((pose, std))) = (t.controller.keep_out(), t.controller.keep_out_pose()) else {
            return;
        };
        let truth = keep_out_guard(w, &(w.camera_T_base * w.base_T_grasp));
        // The guard's whole margin: the box's own, the pose's uncertainty and the scale term.
        let margin = guard.keep_out.object_margin_m + guard.growth_m(&pose, &std);
        let est = guard.base_T_camera * pose;
        let est_clear = clearance(&guard.keep_out, &est, guard, margin);
        let true_clear = clearance(&truth.keep_out, &base_T_g, &truth, 0.0);
        let table = w
            .gripper_boxes(&base_T_g, w.scenario.gripper.opening_m)
            .iter()
            .map(sim::collision::below_table)
            .fold(0.0, f64::max);
        // The estimated gripper in the estimated object's frame against the truth, in camera axes.
        let obj_est = guard.keep_out.object.world_T_box;
        let obj_true = truth.keep_out.object.world_T_box;
        let rel_est = obj_est.inverse() * est;
        let rel_true = obj_true.inverse() * base_T_g;
        let d = w.camera_T_base.rotation
            * (obj_true.rotation * (rel_est.translation.vector - rel_true.translation.vector));
        let (rot, _) = se3::distance(&rel_est, &rel_true);
        let v = t.output.twist.linear.norm();
        let sc = &w.scenario;
        let focal = sc.camera.focal_error;
        line = Some(format!(
            "{index} {} {tick} {:?} {} {:.2} {:+.3} | {:+.1} {:.1} {} | {:+.1} {:.1} | {:+.1} {:+.1} {:+.1} {:.2} | {:.3} | {:?}",
            mode.name(),
            t.controller.phase(),
            t.output.status.name(),
            sc.camera.noise_px,
            focal,
            est_clear * 1e3,
            margin * 1e3,
            guard.keep_out.in_corridor(&est),
            true_clear * 1e3,
            table * 1e3,
            d.x * 1e3,
            d.y * 1e3,
            d.z * 1e3,
            rot.to_degrees(),
            v,
            stopped_at,
        ));
    };
    let out = run_probed(scenario, Some(mode), None, true, &mut look).ok()?;
    let line = line.map(|l| format!("{l} {}", out.report.stop_reason));
    Some((out.report, line))
}
