//! The standard scenarios of `scenarios/` under the servo's benchmark conditions (shared by the examples).
#![allow(dead_code)] // each example uses a part

use sim::scenario::Scenario;
use sim::simulate::Outcome;

/// The standard scenarios' file stems.
pub const SCENARIOS: [&str; 7] =
    ["default", "tutorial-ibvs-4pts", "rotate-90", "rotate-160", "rotate-180", "random-120", "non-coplanar"];

/// Loads `scenarios/{name}.toml` of the repository under the servo's benchmark conditions:
/// analytic mark noise (`camera.noise_px`) and the exact goal image (the default scenario localizes its object
/// and renders its frames).
pub fn load(name: &str) -> Scenario {
    let path = format!("{}/../../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut sc = Scenario::from_toml(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    sc.camera.observations = sim::scenario::Observations::Ideal;
    sc.grasp.goal_source = sim::scenario::GoalSource::Truth;
    sc
}

/// The built-in base of `servograsp batch`: the default scenario on the exact goal, ideal observations,
/// the planned grasp fixed once (as the batch does).
pub fn batch_base() -> Scenario {
    let mut s = Scenario::default();
    s.grasp.goal_source = sim::scenario::GoalSource::Truth;
    s.camera.observations = sim::scenario::Observations::Ideal;
    if let Ok(world) = sim::simulate::World::new(&s)
        && s.grasp.source == sim::scenario::GraspSource::Planned
    {
        let d = world.object_T_grasp;
        let (r, p, y) = geometry::rotation::to_rpy(&d.rotation);
        s.grasp.source = sim::scenario::GraspSource::Fixed;
        s.grasp.position_m = d.translation.vector.into();
        s.grasp.rpy_deg = [r.to_degrees(), p.to_degrees(), y.to_degrees()];
    }
    s
}

/// The grasp error across the approach axis (mm): the translation error without its depth part.
pub fn lateral_mm(o: &Outcome) -> f64 {
    let g = &o.report.grasp_error;
    (g.translation_mm.powi(2) - g.depth_mm.powi(2)).max(0.0).sqrt()
}

/// The `p` quantile (0 = min, 0.5 = median, 1 = max) of `v`, the nearest rank.
pub fn percentile(v: &[f64], p: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// Median and max of a column, `digits` after the point.
pub fn mm(v: &[f64], digits: usize) -> String {
    format!("{:.*} / {:.*}", digits, percentile(v, 0.5), digits, percentile(v, 1.0))
}

/// The goal image's error and the grasp errors of a table row's runs.
#[derive(Default)]
pub struct GraspErrors {
    /// `goal_error_px` of each run.
    pub goal_px: Vec<f64>,
    lateral_mm: Vec<f64>,
    depth_mm: Vec<f64>,
    rotation_deg: Vec<f64>,
}

impl GraspErrors {
    /// Adds a run's errors.
    pub fn push(&mut self, o: &Outcome) {
        self.goal_px.push(o.report.goal_error_px);
        self.lateral_mm.push(lateral_mm(o));
        self.depth_mm.push(o.report.grasp_error.depth_mm);
        self.rotation_deg.push(o.report.grasp_error.rotation_deg);
    }

    /// The lateral, depth and rotation columns (median / max): `lat | dep | rot`.
    pub fn grasp_cells(&self) -> String {
        format!("{} | {} | {}", mm(&self.lateral_mm, 2), mm(&self.depth_mm, 2), mm(&self.rotation_deg, 3))
    }
}

/// The keep-out examples' command line, `TRIALS SEED MODE...` (defaults: 1000 trials, seed 1, the modes
/// `current` and `initial`).
pub fn trials_seed_modes() -> (u64, u64, Vec<servo::JacobianMode>) {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let trials: u64 = args.first().and_then(|a| a.parse().ok()).unwrap_or(1000);
    let seed: u64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(1);
    let mut modes: Vec<servo::JacobianMode> = args.iter().skip(2).filter_map(|a| a.parse().ok()).collect();
    if modes.is_empty() {
        modes = vec![servo::JacobianMode::Current, servo::JacobianMode::Initial];
    }
    (trials, seed, modes)
}

/// The batch's trials `0..trials` (seed `seed`, drawn from [`batch_base`] with the default perturbation ranges,
/// as `servograsp batch` draws them) on two threads, every other trial each: each worker folds its trials
/// into `T::default()` with `each(&mut acc, trial index, trial scenario)`; the two workers' results.
pub fn over_batch_trials<T: Default + Send>(
    trials: u64,
    seed: u64,
    each: impl Fn(&mut T, u64, &Scenario) + Sync,
) -> Vec<T> {
    let base = batch_base();
    let ranges = sim::batch::Perturbation::default();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..2u64)
            .map(|worker| {
                let (base, ranges, each) = (&base, &ranges, &each);
                scope.spawn(move || {
                    let mut acc = T::default();
                    for i in (worker..trials).step_by(2) {
                        if let Ok(trial) = sim::batch::draw_trial(base, ranges, seed, i, 100) {
                            each(&mut acc, i, &trial.scenario);
                        }
                    }
                    acc
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().expect("worker")).collect()
    })
}
