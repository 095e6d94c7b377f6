//! Localization rate on scenes of the independent generator (`bench/imagegen/scenes.py`), by the definition
//! of docs/localization.md: localized %, wrong successes, goal error (the largest error of `M` over every
//! model vertex, hidden ones too), thread CPU time per `locate` call. One row per directory.
//!
//! `cargo run --release -p servograsp-vision --example locate_independent -- DIR [DIR ...]`
//! (`LOCATE_DEBUG=1` prints every failure; `FINAL_EDGE_FIT=1` turns on `MatchParams::final_edge_fit`;
//! `EVIDENCE_MIN_SUPPORT=x`, `EVIDENCE_MIN_RATIO=x`, `EVIDENCE_MIN_GRADIENT=x` set `MatchParams::evidence`'s acceptance limits).

#[path = "../tests/support/independent.rs"]
#[allow(missing_docs)]
mod independent;

use independent::{Verdict, judge, load_dir};
use vision::locate::{LocateParams, locate};
use vision::segments::GrayView;

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[cfg_attr(test, allow(dead_code))]
fn main() {
    let dirs: Vec<String> = std::env::args().skip(1).collect();
    table(&dirs);
}

/// One row per directory of scenes.
fn table(dirs: &[String]) {
    let debug = std::env::var("LOCATE_DEBUG").is_ok();
    let mut params = LocateParams::default();
    params.matching.final_edge_fit = std::env::var("FINAL_EDGE_FIT").is_ok();
    if let Some(v) = std::env::var("EVIDENCE_MIN_SUPPORT").ok().and_then(|v| v.parse().ok()) {
        params.matching.evidence.min_support = v;
    }
    if let Some(v) = std::env::var("EVIDENCE_MIN_RATIO").ok().and_then(|v| v.parse().ok()) {
        params.matching.evidence.min_ratio = v;
    }
    if let Some(v) = std::env::var("EVIDENCE_MIN_GRADIENT").ok().and_then(|v| v.parse().ok()) {
        params.matching.evidence.min_gradient_support = v;
    }
    println!(
        "| set | scenes | localized | % | wrong successes | failed | goal error median px | goal error max px | ms CPU median | ms CPU max |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for dir in dirs {
        let scenes = load_dir(std::path::Path::new(dir));
        let (mut ok, mut wrong, mut failed) = (0, 0, 0);
        let (mut goal, mut ms) = (Vec::new(), Vec::new());
        for s in &scenes {
            let view = GrayView::new(s.image.width(), s.image.height(), s.image.data()).unwrap();
            let t0 = benchtime::thread_cpu_ns();
            let r = locate(&view, &s.model, &s.k_guess, &s.guess, &params);
            ms.push((benchtime::thread_cpu_ns() - t0) * 1e-6);
            match judge(s, &r) {
                Verdict::Localized { goal_error_px } => {
                    ok += 1;
                    goal.push(goal_error_px);
                }
                Verdict::Wrong(why) => {
                    wrong += 1;
                    println!("WRONG {}: {why}", s.name);
                }
                Verdict::Failed(why) => {
                    failed += 1;
                    if debug {
                        println!("failed {} ({:.0} px): {why}", s.name, s.object_px);
                    }
                }
            }
        }
        let n = scenes.len();
        let gmax = goal.iter().copied().fold(f64::NAN, f64::max);
        let mmax = ms.iter().copied().fold(f64::NAN, f64::max);
        println!(
            "| {dir} | {n} | {ok} | {:.0}% | {wrong} | {failed} | {:.2} | {gmax:.2} | {:.1} | {mmax:.1} |",
            100.0 * ok as f64 / n.max(1) as f64,
            quantile(&mut goal, 0.5),
            quantile(&mut ms, 0.5),
        );
    }
}

#[cfg(test)]
mod tests {
    /// The harness runs end to end on the committed `heldout` fixtures (5 scenes; the figures of
    /// docs/localization.md come from `cargo run --release` on every set).
    #[test]
    fn the_table_runs() {
        super::table(&[super::independent::fixtures().join("heldout").display().to_string()]);
    }
}
