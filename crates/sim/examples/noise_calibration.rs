//! Is the filtered stop's claimed pose covariance true? Over noise seeds, the true pose errors at the stop
//! (known in the simulator) against the covariance `Σ = P (ĴᵀĴ)⁻¹` the filter claims there, whitened:
//! `z = L⁻¹ δ` with `Σ = L Lᵀ` should be N(0, I) (docs/servo.md, "The filtered stop").
//!
//! Two errors per run, in G's twist coordinates (m, rad): the filtered pose's (the estimate against the
//! true pose at the stopping frame) and the grasp's (the true pose against the planned grasp).
//!
//! `cargo run --release -p servograsp-sim --example noise_calibration -- [SIGMA] [SEEDS] [--verbose]`

#[path = "support/standard.rs"]
mod standard;
use geometry::{Mat6, Pose, Vec6, se3};
use servo::{control, image_jacobian};
use sim::simulate::{Tick, run_probed};
use standard::{SCENARIOS, load};

/// What the probe keeps of the last servo step of the grasp phase before the stop.
#[derive(Clone, Copy)]
struct AtStop {
    var: f64,
    remaining: [nalgebra::Vector2<f64>; 4],
    filtered: Pose,
    tracked: Pose,
}

/// One run's whitened errors: (filtered pose against the truth, grasp against the plan), 6 each, and the
/// claimed RMS rotation (rad) and the true grasp rotation error (rad).
struct Run {
    z_filter: Vec6,
    z_grasp: Vec6,
    z_est: Vec6,
    eig: geometry::Vec3,
    claimed_rot: f64,
    grasp_rot: f64,
}

fn whiten(cov: &Mat6, d: &Vec6) -> Option<Vec6> {
    let l = cov.cholesky()?.l();
    l.solve_lower_triangular(d)
}

fn one(name: &str, seed: u64, sigma: f64) -> Option<Run> {
    let mut sc = load(name);
    sc.camera.seed = seed;
    sc.camera.noise_px = sigma;
    // The loop ends at the converged frame without a probe: the last probe is the step before it, and its
    // joints (after that period's motion) are those of the stopping frame.
    let mut last: Option<(AtStop, [f64; 6])> = None;
    let mut probe = |t: &Tick<'_>| {
        if t.controller.phase() != cell::Phase::Grasp {
            return;
        }
        let (Some(s), Some((filtered, _))) = (t.controller.state(), t.controller.keep_out_pose()) else {
            return;
        };
        last = Some((
            AtStop { var: s.filter_var, remaining: s.filtered, filtered, tracked: s.camera_T_gripper },
            t.joints,
        ));
    };
    let o = run_probed(&sc, None, None, true, &mut probe).ok()?;
    if !o.report.converged {
        return None;
    }
    let (a, q) = last?;
    let w = &o.world;
    let truth = w.camera_T_base * w.true_arm.forward(&q);
    let goal = w.camera_T_base * w.base_T_grasp;
    let jac = image_jacobian(&w.k_guess, &a.tracked, &w.controller_marks).ok()?;
    let factor = control::LeastSquares::of_jacobian(&jac, 1e-12, 1e-3);
    // The stopping frame's update on top of the previous frame's variance (at rest: P σ²/(P + σ²)).
    let var = a.var * sigma * sigma / (a.var + sigma * sigma);
    let cov = servo::pose_covariance(&factor, var.sqrt());
    let d_filter = se3::log(&(truth.inverse() * a.filtered));
    let d_grasp = se3::log(&(goal.inverse() * truth));
    let x = servo::error_filter::correction(&jac, &factor, &a.remaining);
    let d_est = d_grasp + x;
    let claimed_rot = (cov[(3, 3)] + cov[(4, 4)] + cov[(5, 5)]).sqrt();
    Some(Run {
        z_filter: whiten(&cov, &d_filter)?,
        z_est: whiten(&cov, &d_est)?,
        eig: cov.fixed_view::<3, 3>(3, 3).into_owned().symmetric_eigenvalues(),
        z_grasp: whiten(&cov, &d_grasp)?,
        claimed_rot,
        grasp_rot: d_grasp.fixed_rows::<3>(3).norm(),
    })
}

fn stats(z: &[Vec6]) -> (Vec6, Vec6) {
    let n = z.len() as f64;
    let mean = z.iter().sum::<Vec6>() / n;
    let var = z.iter().map(|v| (v - mean).component_mul(&(v - mean))).sum::<Vec6>() / (n - 1.0).max(1.0);
    (mean, var.map(f64::sqrt))
}

fn fmt(v: &Vec6) -> String {
    v.iter().map(|x| format!("{x:+.2}")).collect::<Vec<_>>().join(" ")
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let nums: Vec<f64> = args.iter().filter_map(|a| a.parse().ok()).collect();
    let sigma = nums.first().copied().unwrap_or(0.5);
    let seeds = nums.get(1).copied().unwrap_or(20.0) as u64;
    let verbose = args.iter().any(|a| a == "--verbose");
    println!(
        "{sigma} px, seeds 100..{}: whitened errors z = L⁻¹ δ (t x y z, r x y z), N(0, I) if Σ is true",
        100 + seeds
    );
    let mut all_f = vec![];
    let mut all_g = vec![];
    let mut all_e = vec![];
    for name in SCENARIOS {
        let mut zf = vec![];
        let mut zg = vec![];
        let mut ze = vec![];
        let mut worst: f64 = 0.0;
        let mut claimed = 0.0;
        for seed in 100..100 + seeds {
            let Some(r) = one(name, seed, sigma) else {
                println!("{name} seed {seed}: no stop");
                continue;
            };
            if verbose {
                println!(
                    "{name} {seed}: rot {:.4} deg (claimed RMS {:.4}, eig {:.2e} {:.2e} {:.2e}), z_grasp {} z_est {}",
                    r.grasp_rot.to_degrees(),
                    r.claimed_rot.to_degrees(),
                    r.eig[0],
                    r.eig[1],
                    r.eig[2],
                    fmt(&r.z_grasp),
                    fmt(&r.z_est)
                );
            }
            worst = worst.max(r.grasp_rot);
            claimed = r.claimed_rot;
            zf.push(r.z_filter);
            zg.push(r.z_grasp);
            ze.push(r.z_est);
        }
        let (mf, sf) = stats(&zf);
        let (mg, sg) = stats(&zg);
        println!(
            "{name}: n {} | filter: mean {} std {} | grasp: mean {} std {} | rot max {:.4} deg, claimed RMS {:.4}",
            zf.len(),
            fmt(&mf),
            fmt(&sf),
            fmt(&mg),
            fmt(&sg),
            worst.to_degrees(),
            claimed.to_degrees()
        );
        all_f.extend(zf);
        all_g.extend(zg);
        all_e.extend(ze);
    }
    let (mf, sf) = stats(&all_f);
    let (mg, sg) = stats(&all_g);
    let (me, se) = stats(&all_e);
    println!("all, estimation error (grasp error + the correction left): mean {} std {}", fmt(&me), fmt(&se));
    println!(
        "all: n {} | filter: mean {} std {} | grasp: mean {} std {}",
        all_f.len(),
        fmt(&mf),
        fmt(&sf),
        fmt(&mg),
        fmt(&sg)
    );
}
