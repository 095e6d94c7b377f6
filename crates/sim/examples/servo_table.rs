//! Prints the tables of `docs/servo.md`: every Jacobian mode on every standard scenario, the robustness to
//! calibration and arm errors, the straightness of the marks' paths, 1,000 random starts, and the grasp error
//! against the goal image's error (the noise and alignment tables are `servo_accuracy`'s).
//!
//! `cargo run --release -p servograsp-sim --example servo_table -- [SECTION...]` from the repository root;
//! sections: `modes`, `robust`, `straight`, `random`, `goal` (all when none is given).

use servo::JacobianMode;
use sim::simulate::{Outcome, run};

#[path = "support/standard.rs"]
mod standard;
use standard::{GraspErrors, SCENARIOS, load, percentile};

/// Seeds and draws per row are divided by this (1 for the figures; the test's smoke run sets more).
static SEED_DIVISOR: std::sync::OnceLock<u64> = std::sync::OnceLock::new();

/// `n` seeds or draws, divided by [`SEED_DIVISOR`] (at least 1).
fn scaled(n: u64) -> u64 {
    n.div_ceil(*SEED_DIVISOR.get().unwrap_or(&1))
}

fn status(o: &Outcome) -> String {
    if o.report.converged { "yes".into() } else { format!("no ({})", o.report.stop_reason) }
}

/// A run's first table cells: `| scenario | mode | converged | iterations`.
fn lead(name: &str, mode: JacobianMode, o: &Outcome) -> String {
    format!("| {name} | {} | {} | {}", mode.name(), status(o), o.report.iterations)
}

/// A run's last table cells: `final image error (px) | grasp error (mm / deg) | collisions |`.
fn tail(o: &Outcome) -> String {
    let r = &o.report;
    format!(
        "{:.3} | {:.2} / {:.3} | {} |",
        r.final_image_error_px, r.grasp_error.translation_mm, r.grasp_error.rotation_deg, r.collisions
    )
}

fn modes() {
    println!(
        "| scenario | mode | converged | iterations | largest depth change (m) | closest to border (px) | final image error (px) | grasp error (mm / deg) | collisions |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for name in SCENARIOS {
        let sc = load(name);
        for mode in JacobianMode::ALL {
            let o = run(&sc, Some(mode)).expect("scenario runs");
            let r = &o.report;
            println!(
                "{} | {:.3} | {:.1} | {}",
                lead(name, mode, &o),
                r.largest_depth_change_m,
                r.min_margin_to_image_border_px,
                tail(&o)
            );
        }
    }
}

fn robust() {
    println!(
        "Focal length +20%, principal point off by (30, 30) px, link lengths 5%, joint offsets 0.5 deg:"
    );
    println!();
    println!(
        "| scenario | mode | converged | iterations | final image error (px) | grasp error (mm / deg) | collisions |"
    );
    println!("|---|---|---|---|---|---|---|");
    for name in SCENARIOS {
        let mut sc = load(name);
        sc.camera.focal_error = 0.2;
        sc.camera.principal_point_error_px = [30.0, 30.0];
        sc.arm.link_length_error = 0.05;
        sc.arm.joint_offset_error_deg = 0.5;
        for mode in [JacobianMode::Planned, JacobianMode::Mean, JacobianMode::Current] {
            let o = run(&sc, Some(mode)).expect("scenario runs");
            println!("{} | {}", lead(name, mode, &o), tail(&o));
        }
    }
}

/// Largest distance of a true mark from the straight segment between its first and goal positions in the
/// pre-grasp phase, and whether the image error decreased at every step.
fn straightness(o: &Outcome) -> (f64, bool) {
    let rows: Vec<_> = o.trace.iter().filter(|r| r.phase == 1).collect();
    let Some(first) = rows.first() else { return (f64::NAN, false) };
    let mut dev: f64 = 0.0;
    let mut monotone = true;
    let mut last = f64::INFINITY;
    for r in &rows {
        for j in 0..4 {
            let a = nalgebra::Vector2::from(first.s_true[j]);
            let b = nalgebra::Vector2::from(r.s_goal[j]);
            let p = nalgebra::Vector2::from(r.s_true[j]);
            let d = b - a;
            let t = ((p - a).dot(&d) / d.norm_squared().max(1e-12)).clamp(0.0, 1.0);
            dev = dev.max((p - (a + d * t)).norm());
        }
        if r.error_px > last + 1e-9 {
            monotone = false;
        }
        last = r.error_px;
    }
    (dev, monotone)
}

fn straight() {
    println!(
        "Noise-free, pre-grasp phase: largest deviation of a mark from its straight image path, monotonic error:"
    );
    println!();
    println!("| scenario | mode | converged | largest deviation (px) | error decreases monotonically |");
    println!("|---|---|---|---|---|");
    for name in ["default", "tutorial-ibvs-4pts", "rotate-90"] {
        for mode in JacobianMode::ALL {
            let mut sc = load(name);
            sc.camera.noise_px = 0.0;
            let o = run(&sc, Some(mode)).expect("scenario runs");
            let (dev, mono) = straightness(&o);
            println!(
                "| {name} | {} | {} | {dev:.2} | {} |",
                mode.name(),
                status(&o),
                if mono { "yes" } else { "no" }
            );
        }
    }
}

fn random() {
    let n = scaled(1000);
    println!("{n} random starts (rotation up to 120 deg about a random axis, up to 5 cm), 0.5 px noise:");
    println!();
    println!(
        "| mode | converged | stop reasons | iterations: median | largest depth change (m): max | collisions |"
    );
    println!("|---|---|---|---|---|---|");
    for mode in JacobianMode::ALL {
        let mut ok = 0;
        let mut reasons = std::collections::BTreeMap::<String, usize>::new();
        let (mut it, mut dz, mut coll) = (vec![], vec![], 0);
        for seed in 0..n {
            let mut sc = load("random-120");
            sc.start.random_seed = 1000 + seed;
            sc.camera.seed = 1000 + seed;
            let o = run(&sc, Some(mode)).expect("scenario runs");
            if o.report.converged {
                ok += 1;
                it.push(o.report.iterations as f64);
            } else {
                *reasons.entry(o.report.stop_reason.clone()).or_default() += 1;
            }
            dz.push(o.report.largest_depth_change_m);
            coll += o.report.collisions;
        }
        let reasons: Vec<String> = reasons.iter().map(|(k, v)| format!("{k}: {v}")).collect();
        println!(
            "| {} | {ok}/{n} | {} | {:.0} | {:.3} | {coll} |",
            mode.name(),
            if reasons.is_empty() { "-".into() } else { reasons.join(", ") },
            if it.is_empty() { f64::NAN } else { percentile(&it, 0.5) },
            percentile(&dz, 1.0)
        );
    }
}

fn goal() {
    let seeds = scaled(20);
    println!(
        "Default scenario and mode, 0.5 px noise on the marks, noise on the goal image s* ({seeds} seeds):"
    );
    println!();
    println!(
        "| goal noise (px) | goal_error_px: median | lateral error (mm): median / max | depth error (mm): median / max | rotation (deg): median / max |"
    );
    println!("|---|---|---|---|---|");
    for sigma in [0.0, 0.5, 1.0, 2.0, 4.0] {
        let mut errors = GraspErrors::default();
        for seed in 0..seeds {
            let mut sc = load("default");
            sc.grasp.goal_noise_px = sigma;
            sc.camera.seed = 200 + seed;
            errors.push(&run(&sc, None).expect("scenario runs"));
        }
        println!("| {sigma} | {:.2} | {} |", percentile(&errors.goal_px, 0.5), errors.grasp_cells());
    }
}

#[cfg_attr(test, allow(dead_code))]
fn main() {
    tables(&std::env::args().skip(1).collect::<Vec<_>>());
}

/// The sections named in `args` (all when none is).
fn tables(args: &[String]) {
    let want = |s: &str| args.is_empty() || args.iter().any(|a| a == s);
    let sections: [(&str, fn()); 5] =
        [("modes", modes), ("robust", robust), ("straight", straight), ("random", random), ("goal", goal)];
    for (name, f) in sections {
        if want(name) {
            println!("### {name}\n");
            f();
            println!();
        }
    }
}

#[cfg(test)]
mod tests {
    /// The harness runs end to end (one seed or draw per row; the figures come from `cargo run --release`).
    #[test]
    fn the_tables_run() {
        super::SEED_DIVISOR.set(1_000).unwrap();
        super::tables(&[]);
    }
}
