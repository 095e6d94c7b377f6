//! Monte Carlo accuracy of the goal image `s*` on the reference setup of docs/alignment.md (f = 800 px, 10 cm object at 0.6 m,
//! marks 12 cm off the object, 0.5 px noise, 500 trials per row): median and 90th percentile of the
//! per-mark error against the true projection of `D B_j`, for 6, 8, 12, 20 points and each model; then
//! 30% wrong correspondences among 20 points; then a principal point 20 px off the image centre.
//!
//! Run: `cargo run --release -p servograsp-estimation --example alignment_accuracy [trials]`

use estimation::alignment::scene::{SceneConfig, scene};
use estimation::alignment::{AlignOptions, CameraModel, align};

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let k = ((v.len() - 1) as f64 * q).round() as usize;
    v[k]
}

struct Row {
    median: f64,
    p90: f64,
    all_inliers: f64,
    clean: f64,
    failures: usize,
    /// Share of marks whose error is within 2 goal_sigma_px (≈ 98% for a calibrated isotropic sigma).
    within_2_sigma: f64,
    /// Share of alignments with a warning.
    warned: f64,
}

fn run(cfg: &SceneConfig, model: CameraModel, robust: bool, trials: u64) -> Row {
    run_with(cfg, model, robust, trials, false)
}

/// `drop_wrong`: remove the wrong correspondences (mark them unseen) first: the oracle reference.
fn run_with(cfg: &SceneConfig, model: CameraModel, robust: bool, trials: u64, drop_wrong: bool) -> Row {
    let mut errs = Vec::new();
    let (mut all_in, mut clean, mut failures) = (0, 0, 0);
    let (mut within, mut marks, mut warned) = (0, 0, 0);
    for seed in 0..trials {
        let mut s = scene(cfg, seed);
        if drop_wrong {
            for &i in &s.outliers {
                s.input.image_points[i] = None;
            }
        }
        let opts = AlignOptions { model, robust, seed, ..AlignOptions::default() };
        match align(&s.input, &opts) {
            Ok(a) => {
                for (j, p) in a.goal_image_points.iter().enumerate() {
                    let e = (p - s.true_goal[j]).norm();
                    errs.push(e);
                    marks += 1;
                    if e <= 2.0 * a.goal_sigma_px[j] {
                        within += 1;
                    }
                }
                if !a.warnings.is_empty() {
                    warned += 1;
                }
                let truth: Vec<usize> = (0..cfg.n_points).filter(|i| !s.outliers.contains(i)).collect();
                let truth = if drop_wrong { a.inliers.clone() } else { truth };
                if truth.iter().all(|i| a.inliers.contains(i)) {
                    all_in += 1;
                }
                if a.inliers == truth {
                    clean += 1;
                }
            }
            Err(_) => failures += 1,
        }
    }
    let n = trials as f64;
    Row {
        median: percentile(&mut errs, 0.5),
        p90: percentile(&mut errs, 0.9),
        all_inliers: 100.0 * all_in as f64 / n,
        clean: 100.0 * clean as f64 / n,
        failures,
        within_2_sigma: 100.0 * within as f64 / marks.max(1) as f64,
        warned: 100.0 * warned as f64 / n,
    }
}

#[cfg_attr(test, allow(dead_code))]
fn main() {
    tables(std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(500));
}

/// The tables for `trials` trials per row.
fn tables(trials: u64) {
    println!(
        "## s* error, 0.5 px noise, {trials} trials (median / p90, px; all correspondences right, robust off)\n"
    );
    println!(
        "| points | projective (11 dof) | square-pixels (9 dof) | focal-only (7 dof) | square / projective median |"
    );
    println!("|---|---|---|---|---|");
    let mut sigma_rows = Vec::new();
    for n in [6, 8, 12, 20] {
        let cfg = SceneConfig { n_points: n, ..SceneConfig::default() };
        let rows: Vec<Row> = CameraModel::ALL.iter().map(|&m| run(&cfg, m, false, trials)).collect();
        let cells: Vec<String> = rows
            .iter()
            .map(|r| {
                let fail = if r.failures > 0 { format!(" ({} failed)", r.failures) } else { String::new() };
                format!("{:.2} / {:.2}{fail}", r.median, r.p90)
            })
            .collect();
        let ratio = rows[1].median / rows[0].median;
        println!("| {n} | {} | {} | {} | {ratio:.2} |", cells[0], cells[1], cells[2]);
        sigma_rows.push((n, rows));
    }

    println!(
        "\n## goal_sigma_px: share of marks within 2 sigma (≈ 98% if calibrated) / share of runs with a warning\n"
    );
    println!("| points | projective | square-pixels | focal-only |");
    println!("|---|---|---|---|");
    for (n, rows) in &sigma_rows {
        let c: Vec<String> =
            rows.iter().map(|r| format!("{:.1}% / {:.0}%", r.within_2_sigma, r.warned)).collect();
        println!("| {n} | {} | {} | {} |", c[0], c[1], c[2]);
    }

    println!("\n## 20 points, robust (default options) with wrong correspondences (median / p90, px)\n");
    println!(
        "| model | wrong | with them, robust | the right ones alone | all inliers found | inliers exact | failures |"
    );
    println!("|---|---|---|---|---|---|---|");
    for fraction in [0.0, 0.3, 0.4] {
        for m in CameraModel::ALL {
            let cfg = SceneConfig { n_points: 20, outlier_fraction: fraction, ..SceneConfig::default() };
            let out = run(&cfg, m, true, trials);
            let oracle = run_with(&cfg, m, false, trials, true);
            println!(
                "| {} | {:.0}% | {:.2} / {:.2} | {:.2} / {:.2} | {:.1}% | {:.1}% | {} |",
                m.name(),
                100.0 * fraction,
                out.median,
                out.p90,
                oracle.median,
                oracle.p90,
                out.all_inliers,
                out.clean,
                out.failures
            );
        }
    }

    println!("\n## True principal point 20 px off the image centre (median / p90, px)\n");
    println!("| points | projective | square-pixels | focal-only |");
    println!("|---|---|---|---|");
    for n in [6, 12, 20] {
        let cfg = SceneConfig { n_points: n, principal_offset_px: (16.0, -12.0), ..SceneConfig::default() };
        let r: Vec<String> = CameraModel::ALL
            .iter()
            .map(|&m| {
                let r = run(&cfg, m, false, trials);
                format!("{:.2} / {:.2}", r.median, r.p90)
            })
            .collect();
        println!("| {n} | {} | {} | {} |", r[0], r[1], r[2]);
    }
}

#[cfg(test)]
mod tests {
    /// The harness runs end to end (2 trials per row; the figures come from `cargo run --release`).
    #[test]
    fn the_tables_run() {
        super::tables(2);
    }
}
