//! The robot time to grasp against the bound the pixel noise sets (docs/servo.md, "The filtered stop").
//!
//! The bound: the frames of averaging after which the 0.999 quantiles of the grasp pose's translation and
//! rotation error norms are the grasp tolerance (twice the servo's `finish_std_m`, `finish_std_deg`), `m =
//! max((q_t / tol_m)², (q_r / tol_rad)²)` with `q` the quantiles of `Σ = σ² (ĴᵀĴ)⁻¹`, one frame's pose
//! covariance at the grasp (true camera, the controller's marks), times the control period
//! (`servo::frames_for_pose_tolerance`).
//!
//! - `noise_bound run SIGMA SEEDS`: the default scenario on the exact goal with ideal observations and
//!   `SIGMA` px of noise, camera seeds 1..=SEEDS, every mode given after them (default `planned`);
//! - `noise_bound batch TRIALS SEED`: the trials of `servograsp batch --seed SEED --observations ideal`
//!   (the same draws) in the default mode: the time, the bound and their ratio, and the quartiles.
//!
//! `cargo run --release -p servograsp-sim --example noise_bound -- run 1 8`

#[path = "support/standard.rs"]
mod standard;
use servo::{
    JacobianMode, STOP_Z, ServoConfig, control, frames_for_pose_tolerance, image_jacobian, pose_covariance,
};
use sim::batch::{Perturbation, draw_trial};
use sim::scenario::Scenario;
use sim::simulate::{World, run_guarded};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize, d: f64| args.get(i).and_then(|a| a.parse().ok()).unwrap_or(d);
    match args.first().map(String::as_str) {
        Some("batch") => batch(num(1, 1000.0) as u64, num(2, 1.0) as u64),
        _ => {
            let modes: Vec<JacobianMode> = args.iter().skip(3).filter_map(|a| a.parse().ok()).collect();
            let modes = if modes.is_empty() { vec![JacobianMode::Planned] } else { modes };
            run(num(1, 1.0), num(2, 8.0) as u64, &modes)
        }
    }
}

/// The bound (s) for a scenario's grasp at its noise.
fn bound_s(sc: &Scenario) -> Option<f64> {
    let world = World::new(sc).ok()?;
    let camera_T_grasp = world.camera_T_base * world.base_T_grasp;
    let jac = image_jacobian(&world.k_true, &camera_T_grasp, &world.controller_marks).ok()?;
    let factor = control::LeastSquares::of_jacobian(&jac, 1e-12, 1e-3);
    let cfg: ServoConfig = sc.servo;
    let cov = pose_covariance(&factor, sc.camera.noise_px);
    let (tol_m, tol_rad) = (2.0 * cfg.finish_std_m, 2.0 * cfg.finish_std_deg.to_radians());
    Some(frames_for_pose_tolerance(&cov, tol_m, tol_rad, STOP_Z) * cfg.period_s)
}

fn run(sigma: f64, seeds: u64, modes: &[JacobianMode]) {
    let mut sc = standard::batch_base();
    sc.camera.noise_px = sigma;
    println!(
        "| mode | seed | converged | robot time (s) | grasp phase (s) | bound (s) | time / bound | grasp error (mm) | (deg) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for &mode in modes {
        for seed in 1..=seeds {
            sc.camera.seed = seed;
            let (Some(bound), Ok(o)) = (bound_s(&sc), run_guarded(&sc, Some(mode), None, true)) else {
                println!("| {} | {seed} | cannot be run | | | | | | |", mode.name());
                continue;
            };
            let r = &o.report;
            let grasp_s = o.trace.iter().filter(|t| t.phase == 2).count() as f64 * sc.servo.period_s;
            println!(
                "| {} | {seed} | {} | {:.2} | {:.2} | {:.2} | {:.3} | {:.3} | {:.4} |",
                mode.name(),
                r.stop_reason,
                r.robot_time_s,
                grasp_s,
                bound,
                r.robot_time_s / bound,
                r.grasp_error.translation_mm,
                r.grasp_error.rotation_deg
            );
        }
    }
}

fn batch(trials: u64, seed: u64) {
    let base = standard::batch_base();
    let ranges = Perturbation::default();
    let rows: Vec<(f64, f64, f64)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..2u64)
            .map(|w| {
                let base = &base;
                scope.spawn(move || {
                    let mut rows = Vec::new();
                    for i in (w..trials).step_by(2) {
                        let Ok(t) = draw_trial(base, &ranges, seed, i, 100) else { continue };
                        let (Some(b), Ok(o)) =
                            (bound_s(&t.scenario), run_guarded(&t.scenario, None, None, true))
                        else {
                            continue;
                        };
                        if o.report.converged {
                            rows.push((t.scenario.camera.noise_px, o.report.robot_time_s, b));
                        }
                    }
                    rows
                })
            })
            .collect();
        workers.into_iter().flat_map(|h| h.join().expect("worker")).collect()
    });
    let quartiles = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v.get(((v.len() as f64 - 1.0) * p).round() as usize).copied().unwrap_or(f64::NAN);
        format!("{:.2} / {:.2} / {:.2} / {:.2}", q(0.25), q(0.5), q(0.75), q(0.9))
    };
    println!("{} converged runs (default mode); quartiles 25% / 50% / 75% / 90%:", rows.len());
    println!("- robot time (s): {}", quartiles(rows.iter().map(|r| r.1).collect()));
    println!("- noise bound (s): {}", quartiles(rows.iter().map(|r| r.2).collect()));
    println!("- time - bound (s): {}", quartiles(rows.iter().map(|r| r.1 - r.2).collect()));
    let noisy: Vec<f64> = rows.iter().filter(|r| r.0 > 0.5).map(|r| r.1 / r.2).collect();
    println!("- time / bound, noise above 0.5 px ({} runs): {}", noisy.len(), quartiles(noisy.clone()));
}
