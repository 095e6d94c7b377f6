//! Are the keep-out's stops real? The trials of `servograsp batch --seed SEED --observations ideal` (the
//! same draws) run with the guard; every run the keep-out stopped is run again without it, and counts as a
//! real stop when the unguarded run then collides with the table or the object (a false alarm when it
//! does not).
//!
//! `cargo run --release -p servograsp-sim --example keep_out_audit -- TRIALS SEED MODE...`
//! (defaults: 1000 trials, seed 1, modes current and initial; 2 threads).

#[path = "support/standard.rs"]
mod standard;
use servo::JacobianMode;
use sim::scenario::Scenario;
use sim::simulate::run_guarded;

/// A trial's verdict in one mode.
#[derive(Default, Clone, Copy)]
struct Tally {
    runs: u32,
    converged: u32,
    keep_out: u32,
    real: u32,
    collisions_guarded: u32,
}

fn main() {
    let (trials, seed, modes) = standard::trials_seed_modes();
    let results: Vec<Vec<Tally>> =
        standard::over_batch_trials(trials, seed, |tally: &mut Vec<Tally>, i, scenario| {
            tally.resize(modes.len(), Tally::default());
            for (m, t) in modes.iter().zip(tally.iter_mut()) {
                audit(scenario, *m, i, t);
            }
        });
    println!(
        "| mode | runs | converged | keep_out stops | real (collides without the guard) | false alarms | collisions with the guard |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (k, m) in modes.iter().enumerate() {
        let mut s = Tally::default();
        // A worker without trials (fewer than 2) has no tally.
        for r in results.iter().filter(|r| !r.is_empty()) {
            s.runs += r[k].runs;
            s.converged += r[k].converged;
            s.keep_out += r[k].keep_out;
            s.real += r[k].real;
            s.collisions_guarded += r[k].collisions_guarded;
        }
        println!(
            "| {} | {} | {} | {} | {} | {} | {} |",
            m.name(),
            s.runs,
            s.converged,
            s.keep_out,
            s.real,
            s.keep_out - s.real,
            s.collisions_guarded
        );
    }
}

/// Runs a trial with the guard and, if the keep-out stopped it, again without.
fn audit(scenario: &Scenario, mode: JacobianMode, index: u64, t: &mut Tally) {
    let Ok(guarded) = run_guarded(scenario, Some(mode), None, true) else { return };
    t.runs += 1;
    let r = &guarded.report;
    t.converged += u32::from(r.converged);
    t.collisions_guarded += u32::from(r.collisions > 0);
    if r.stop_reason != "keep_out" {
        return;
    }
    t.keep_out += 1;
    let Ok(free) = run_guarded(scenario, Some(mode), None, false) else { return };
    let hit = free.report.collisions > 0;
    t.real += u32::from(hit);
    if !hit {
        eprintln!(
            "trial {index} {}: false alarm? unguarded {} ({}), grasp error {:.2} mm",
            mode.name(),
            free.report.stop_reason,
            if free.report.converged { "converged" } else { "not converged" },
            free.report.grasp_error.translation_mm
        );
    }
}
