//! `servograsp batch`: Monte Carlo trials of the simulated grasp, comparing the Jacobian modes.
//!
//! Every trial perturbs the base scenario from its own seed (`sim::batch::draw_trial`: object pose, start
//! pose, calibration and kinematic errors, pixel noise), and every mode runs the same trials, so the
//! results (and `summary.json`) depend on the seed only, not on the number of threads.

use crate::error::CliError;
use crate::io::{print_line, read_text, write_files_atomically, write_text};
use crate::messages::plain_serde_message;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use report::batch::{BatchSummary, RunRecord};
use servo::JacobianMode;
use sim::batch::{Perturbation, draw_trial};
use sim::scenario::{GraspSource, Scenario};
use sim::simulate::SimError;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `servograsp batch`.
#[derive(clap::Args, Debug)]
pub struct BatchArgs {
    /// Number of trials (each run with every mode asked).
    #[arg(long)]
    pub trials: u64,
    /// Batch seed (trial i draws from a generator seeded by the seed and i only).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Comma-separated Jacobian modes (current, desired, initial, mean, planned); all when absent.
    #[arg(long)]
    pub jacobian: Option<String>,
    /// The base scenario and where its marks come from.
    #[command(flatten)]
    pub input: crate::run::ScenarioArgs,
    /// Worker threads; all cores when absent.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Perturbation ranges (JSON file with any of the keys of `sim::batch::Perturbation`); defaults
    /// otherwise.
    #[arg(long)]
    pub perturbation: Option<String>,
    /// Largest start rotation (deg), overriding the perturbation file.
    #[arg(long)]
    pub max_rotation_deg: Option<f64>,
    /// Output directory for summary.json, summary.md, runs.csv and the histograms.
    #[arg(long)]
    pub out: PathBuf,
}

/// Redraws of a trial before it counts as infeasible.
const MAX_DRAWS: u32 = 100;

/// Largest number of trials of one batch (a 10^6-trial batch already takes days of CPU).
pub const MAX_TRIALS: u64 = 1_000_000;

/// Largest number of worker threads.
pub const MAX_THREADS: usize = 256;

/// Width of the start-rotation bins of the summary (deg).
const BIN_DEG: f64 = 30.0;

fn parse_modes(text: Option<&str>) -> Result<Vec<JacobianMode>, CliError> {
    let Some(text) = text else { return Ok(JacobianMode::ALL.to_vec()) };
    let mut modes = Vec::new();
    for name in text.split(',').map(str::trim) {
        let m = name.parse::<JacobianMode>().map_err(|e| CliError::field("--jacobian", e))?;
        if modes.contains(&m) {
            return Err(CliError::field("--jacobian", format!("mode `{name}` given twice")));
        }
        modes.push(m);
    }
    Ok(modes)
}

/// Checks the flags' counts against their bounds.
fn check_counts(args: &BatchArgs) -> Result<(), CliError> {
    if !(1..=MAX_TRIALS).contains(&args.trials) {
        return Err(CliError::field("--trials", format!("must be 1 to {MAX_TRIALS}, got {}", args.trials)));
    }
    if let Some(n) = args.threads
        && !(1..=MAX_THREADS).contains(&n)
    {
        return Err(CliError::field("--threads", format!("must be 1 to {MAX_THREADS}, got {n}")));
    }
    Ok(())
}

/// The perturbation ranges read from `path` (any of the keys of `sim::batch::Perturbation`, the defaults for
/// the others), with the `--max-rotation-deg` override, checked against their bounds.
pub fn parse_perturbation(
    text: &str,
    path: &str,
    max_rotation_deg: Option<f64>,
) -> Result<Perturbation, CliError> {
    let mut ranges = serde_json::from_str::<Perturbation>(text).map_err(|e| {
        CliError::BadInput(format!("perturbation `{path}`: {}", plain_serde_message(&e.to_string())))
    })?;
    if let Some(r) = max_rotation_deg {
        ranges.max_rotation_deg = r;
    }
    ranges.validate().map_err(|e| CliError::BadInput(format!("perturbation: {e}")))?;
    Ok(ranges)
}

/// The base scenario (with the `--observations` override) and the validated perturbation ranges.
fn load_inputs(args: &BatchArgs) -> Result<(Scenario, Perturbation), CliError> {
    // The batch compares servo laws: its built-in base servos to the exact goal image (give a scenario with
    // `grasp.goal_source = "localization"` to localize the object in every trial).
    let base = args.input.load(|| {
        let mut s = Scenario::default();
        s.grasp.goal_source = sim::scenario::GoalSource::Truth;
        s
    })?;
    let ranges = match &args.perturbation {
        Some(path) => parse_perturbation(&read_text(path)?, path, args.max_rotation_deg)?,
        None => parse_perturbation("{}", "the defaults", args.max_rotation_deg)?,
    };
    Ok((base, ranges))
}

/// Runs the batch.
pub fn run(args: BatchArgs) -> Result<(), CliError> {
    check_counts(&args)?;
    let modes = parse_modes(args.jacobian.as_deref())?;
    let (mut base, ranges) = load_inputs(&args)?;
    // An invalid base is bad input; catch it before spawning the workers.
    let world = sim::simulate::World::new(&base).map_err(|e| match e {
        SimError::BadScenario(m) => CliError::BadInput(format!("scenario: {m}")),
        SimError::Infeasible(m) => CliError::Failed(format!("scenario cannot be run: {m}")),
    })?;
    // Plan once per object shape, not per trial: every trial servos to the base's planned grasp D (object
    // frame); draws where it is not reachable are redrawn.
    if base.grasp.source == GraspSource::Planned {
        let d = world.object_T_grasp;
        let (r, p, y) = geometry::rotation::to_rpy(&d.rotation);
        base.grasp.source = GraspSource::Fixed;
        base.grasp.position_m = d.translation.vector.into();
        base.grasp.rpy_deg = [r.to_degrees(), p.to_degrees(), y.to_degrees()];
    }
    std::fs::create_dir_all(&args.out)
        .map_err(|e| CliError::BadInput(format!("cannot create `{}`: {e}", args.out.display())))?;

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .map_err(|e| CliError::Failed(format!("cannot start the worker threads: {e}")))?;
    let bar = ProgressBar::with_draw_target(Some(args.trials), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} trials, eta {eta}")
            .map_err(|e| CliError::Failed(format!("progress bar: {e}")))?
            .progress_chars("=> "),
    );
    let t0 = Instant::now();
    // One task per trial: draw it, then run every mode on it. Collecting keeps the trial order.
    let results: Vec<Result<Vec<RunRecord>, SimError>> = pool.install(|| {
        (0..args.trials)
            .into_par_iter()
            .map(|i| {
                let out = run_trial(&base, &ranges, args.seed, i, &modes);
                bar.inc(1);
                out
            })
            .collect()
    });
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();

    let threads = pool.current_num_threads();
    finish(&args, &base, ranges, &modes, results, wall, threads)
}

/// Writes the summary, the runs and the histograms, then prints the rates; exit code 3 when no trial was
/// feasible.
fn finish(
    args: &BatchArgs,
    base: &Scenario,
    ranges: Perturbation,
    modes: &[JacobianMode],
    results: Vec<Result<Vec<RunRecord>, SimError>>,
    wall: f64,
    threads: usize,
) -> Result<(), CliError> {
    let mut records = Vec::with_capacity(results.len() * modes.len());
    let mut infeasible = 0u64;
    for r in results {
        match r {
            Ok(rs) => records.extend(rs),
            Err(SimError::Infeasible(_)) => infeasible += 1,
            Err(SimError::BadScenario(m)) => return Err(CliError::BadInput(format!("scenario: {m}"))),
        }
    }
    let names: Vec<String> = modes.iter().map(|m| m.name().to_string()).collect();
    let summary = BatchSummary {
        seed: args.seed,
        trials: args.trials,
        infeasible_trials: infeasible,
        observations: base.camera.observations.name().to_string(),
        scenario: base.name.clone(),
        perturbation: ranges,
        modes: report::batch::summarize_modes(&records, &names, ranges.max_rotation_deg, BIN_DEG),
    };
    let write = |name: &str, text: String| write_text(&args.out.join(name), &text);
    let json = serde_json::to_string_pretty(&summary)
        .map_err(|e| CliError::Failed(format!("cannot encode the summary: {e}")))?;
    write("summary.json", json + "\n")?;
    write("summary.md", report::batch::summary_markdown(&summary))?;
    write("runs.csv", report::batch::records_csv(&records))?;
    if infeasible == args.trials {
        // No trial could be drawn: the summary says so, and there are no rates to print.
        return Err(CliError::Failed(format!(
            "no feasible trial in {} (each redrawn up to {MAX_DRAWS} times); wrote summary.json in {}; \
             narrow the perturbation ranges",
            args.trials,
            args.out.display()
        )));
    }
    let hists =
        write_files_atomically(&args.out, |dir| report::batch::write_histograms(dir, &records, &names))
            .map_err(CliError::Failed)?;

    print_line(&format!(
        "{} trials ({} infeasible) x {} modes in {:.1} s on {} threads",
        args.trials,
        infeasible,
        modes.len(),
        wall,
        threads
    ))?;
    for m in &summary.modes {
        print_line(&format!(
            "{:>8}: success {:5.1}%, mark left the image {:5.1}%, median iterations {}",
            m.mode,
            m.success_rate * 100.0,
            m.mark_left_image_share * 100.0,
            m.iterations.map_or("-".into(), |q| format!("{:.0}", q.median)),
        ))?;
    }
    print_line(&format!(
        "wrote summary.json, summary.md, runs.csv, {} in {}",
        hists.join(", "),
        args.out.display()
    ))
}

/// Draws trial `i` and runs it with every mode.
fn run_trial(
    base: &Scenario,
    ranges: &Perturbation,
    seed: u64,
    i: u64,
    modes: &[JacobianMode],
) -> Result<Vec<RunRecord>, SimError> {
    let trial = draw_trial(base, ranges, seed, i, MAX_DRAWS)?;
    modes
        .iter()
        .map(|&m| {
            let outcome = sim::simulate::run(&trial.scenario, Some(m))?;
            Ok(RunRecord::new(i, trial.start_rotation_deg, &outcome))
        })
        .collect()
}
