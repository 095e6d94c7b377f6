//! The accuracy tables of `docs/servo.md`: final true image error and grasp error over noise seeds on every
//! standard scenario (default mode, 0.5 px noise, exact goal image), and the alignment-driven goal against
//! the number of object points.
//!
//! `cargo run --release -p servograsp-sim --example servo_accuracy -- [noise|alignment] [SEEDS] [--verbose]
//! [--noise-px SIGMA] [--first-seed S] [--scenario NAME]` from the repository root (both sections and 20
//! seeds when not given; the noise section at the scenarios' 0.5 px unless `--noise-px` says otherwise, from
//! seed 100 unless `--first-seed` says otherwise, over every standard scenario unless `--scenario` names one).

use sim::scenario::GoalSource;
use sim::simulate::run;

#[path = "support/standard.rs"]
mod standard;
use standard::{GraspErrors, SCENARIOS, lateral_mm, load, mm, percentile};

/// What the noise section runs: the seeds from `first_seed`, the scenarios (all when `only` is None).
struct NoiseRun<'a> {
    seeds: u64,
    first_seed: u64,
    only: Option<&'a str>,
}

fn noise(run_on: &NoiseRun, verbose: bool, sigma: Option<f64>) {
    let (seeds, first_seed) = (run_on.seeds, run_on.first_seed);
    let shown = sigma.map_or("0.5".to_string(), |s| s.to_string());
    println!(
        "Default mode, {shown} px noise on the marks, exact goal image, {seeds} noise seeds per scenario:"
    );
    println!();
    println!(
        "| scenario | converged | final image error (px): median / max | grasp translation (mm): median / max | depth (mm): median / max | lateral (mm): median / max | rotation (deg): median / max | iterations: median |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for name in SCENARIOS.iter().filter(|n| run_on.only.is_none_or(|o| o == **n)) {
        let (mut e, mut t, mut d, mut l, mut r, mut it) = (vec![], vec![], vec![], vec![], vec![], vec![]);
        let mut ok = 0;
        for seed in 0..seeds {
            let mut sc = load(name);
            sc.camera.seed = first_seed + seed;
            if let Some(s) = sigma {
                sc.camera.noise_px = s;
            }
            let o = run(&sc, None).expect("scenario runs");
            if o.report.converged {
                ok += 1;
            }
            let g = &o.report.grasp_error;
            if verbose {
                eprintln!(
                    "{name} seed {}: {} {} it, image {:.3} px, {:.2} mm (depth {:.2}), {:.3} deg",
                    first_seed + seed,
                    o.report.stop_reason,
                    o.report.iterations,
                    o.report.final_image_error_px,
                    g.translation_mm,
                    g.depth_mm,
                    g.rotation_deg
                );
            }
            e.push(o.report.final_image_error_px);
            t.push(g.translation_mm);
            d.push(g.depth_mm);
            l.push(lateral_mm(&o));
            r.push(g.rotation_deg);
            it.push(o.report.iterations as f64);
        }
        println!(
            "| {name} | {ok}/{seeds} | {} | {} | {} | {} | {} | {:.0} |",
            mm(&e, 3),
            mm(&t, 2),
            mm(&d, 2),
            mm(&l, 2),
            mm(&r, 3),
            percentile(&it, 0.5)
        );
    }
}

fn alignment(seeds: u64, verbose: bool) {
    println!(
        "Default scenario and mode, s* and K from the alignment of n object points with 0.5 px noise ({seeds} seeds):"
    );
    println!();
    println!(
        "| object points | converged | goal_error_px: median / max | lateral error (mm): median / max | depth error (mm): median / max | rotation (deg): median / max | collisions |"
    );
    println!("|---|---|---|---|---|---|---|");
    for n in [6, 8, 12, 20] {
        let mut errors = GraspErrors::default();
        let mut ok = 0;
        let mut failed = 0;
        let mut collisions = 0;
        for seed in 0..seeds {
            let mut sc = load("default");
            sc.grasp.goal_source = GoalSource::Alignment;
            sc.grasp.object_points = n;
            sc.camera.seed = 300 + seed;
            let o = match run(&sc, None) {
                Ok(o) => o,
                Err(e) => {
                    failed += 1;
                    if verbose {
                        eprintln!("n {n} seed {}: {e}", 300 + seed);
                    }
                    continue;
                }
            };
            if o.report.converged {
                ok += 1;
            }
            collisions += o.report.collisions;
            if verbose {
                eprintln!(
                    "n {n} seed {}: {} {} it, {} collisions, goal {:.2} px, lateral {:.2} mm, depth {:.2} mm, {:.3} deg",
                    300 + seed,
                    o.report.stop_reason,
                    o.report.iterations,
                    o.report.collisions,
                    o.report.goal_error_px,
                    lateral_mm(&o),
                    o.report.grasp_error.depth_mm,
                    o.report.grasp_error.rotation_deg
                );
            }
            errors.push(&o);
        }
        if errors.goal_px.is_empty() {
            println!("| {n} | 0/{seeds} (alignment failed {failed}) | - | - | - | - | - |");
            continue;
        }
        let fail = if failed > 0 { format!(" ({failed} without a goal)") } else { String::new() };
        println!(
            "| {n} | {ok}/{seeds}{fail} | {} | {} | {collisions} |",
            mm(&errors.goal_px, 2),
            errors.grasp_cells()
        );
    }
}

#[cfg_attr(test, allow(dead_code))]
fn main() {
    tables(&std::env::args().skip(1).collect::<Vec<_>>());
}

/// The sections named in `args` (all when none is), over the seeds `args` gives.
fn tables(args: &[String]) {
    let verbose = args.iter().any(|a| a == "--verbose");
    let at = |flag: &str| args.iter().position(|a| a == flag);
    let valued = [at("--noise-px"), at("--first-seed"), at("--scenario")];
    let value = |i: Option<usize>| i.and_then(|i| args.get(i + 1));
    let sigma = value(valued[0]).and_then(|a| a.parse::<f64>().ok());
    let first_seed = value(valued[1]).and_then(|a| a.parse::<u64>().ok()).unwrap_or(100);
    let only = value(valued[2]).map(String::as_str);
    let args: Vec<&String> = args
        .iter()
        .enumerate()
        .filter(|(i, _)| valued.iter().flatten().all(|s| *i != *s && *i != s + 1))
        .map(|p| p.1)
        .collect();
    let seeds = args.iter().find_map(|a| a.parse::<u64>().ok());
    let named: Vec<&&String> =
        args.iter().filter(|a| a.parse::<u64>().is_err() && **a != "--verbose").collect();
    let want = |s: &str| named.is_empty() || named.iter().any(|a| a.as_str() == s);
    if want("noise") {
        println!("### noise\n");
        noise(&NoiseRun { seeds: seeds.unwrap_or(20), first_seed, only }, verbose, sigma);
        println!();
    }
    if want("alignment") {
        println!("### alignment\n");
        alignment(seeds.unwrap_or(10), verbose);
        println!();
    }
}

#[cfg(test)]
mod tests {
    /// The harness runs end to end (one seed per row; the figures come from `cargo run --release`).
    #[test]
    fn the_tables_run() {
        super::tables(&["1".to_string()]);
    }
}
