//! `servograsp run`: the whole grasp in simulation (pre-grasp, grasp, closing), with a report and a trace.

use crate::error::CliError;
use crate::io::{print_line, write_files_atomically, write_text};
use servo::JacobianMode;
use sim::scenario::{Observations, Scenario};
use std::path::PathBuf;

/// Arguments of `servograsp run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The scenario and where its marks come from.
    #[command(flatten)]
    pub input: ScenarioArgs,
    /// Override the scenario's Jacobian mode: current, desired, initial, mean or planned.
    #[arg(long)]
    pub jacobian: Option<String>,
    /// Take the marks' geometry in the gripper frame from a simulated hand-eye calibration run (the
    /// scenario's `gripper.calibration_stations` stations) instead of the scenario's exact `marks_m`.
    #[arg(long)]
    pub calibrate: bool,
    /// Directory for report.json, trace.csv, the plots, the camera views and index.html.
    #[arg(long, default_value = "servograsp-run")]
    pub out: PathBuf,
}

/// The scenario file and the observations override, shared by `run` and `batch`.
#[derive(clap::Args, Debug)]
pub struct ScenarioArgs {
    /// Scenario file (TOML); the built-in default when absent (`batch`: the base, its start replaced by the
    /// draws).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Where the measured marks come from, overriding the scenario's `camera.observations`: `rendered`
    /// (rendered frames, marks detected and tracked; the default) or `ideal` (analytic projections plus noise,
    /// fast).
    #[arg(long)]
    pub observations: Option<String>,
}

impl ScenarioArgs {
    /// The scenario (`builtin()` without `--scenario`) with the `--observations` override.
    pub fn load(&self, builtin: impl FnOnce() -> Scenario) -> Result<Scenario, CliError> {
        let observations = self.observations.as_deref().map(str::parse::<Observations>).transpose();
        let observations = observations.map_err(|e| CliError::field("--observations", e))?;
        let mut scenario = match &self.scenario {
            Some(path) => crate::io::read_scenario(path)?,
            None => builtin(),
        };
        if let Some(o) = observations {
            scenario.camera.observations = o;
        }
        Ok(scenario)
    }
}

/// Runs the simulation; `Err(Failed)` (exit 3) when the servo stopped without converging.
pub fn run(args: RunArgs) -> Result<(), CliError> {
    let mut scenario = args.input.load(Scenario::default)?;
    if args.calibrate {
        scenario.gripper.marks_from = sim::scenario::MarksSource::Calibration;
    }
    let mode = match &args.jacobian {
        Some(m) => Some(m.parse::<JacobianMode>().map_err(|e| CliError::field("--jacobian", e))?),
        None => None,
    };
    let outcome = sim::simulate::run(&scenario, mode).map_err(|e| match e {
        sim::simulate::SimError::BadScenario(m) => CliError::BadInput(format!("scenario: {m}")),
        // Valid input, but the task cannot be done (an unverifiable localization, an unreachable pose, marks
        // out of view): exit code 3.
        sim::simulate::SimError::Infeasible(m) if m.is_localization() => CliError::Failed(m.to_string()),
        sim::simulate::SimError::Infeasible(m) => CliError::Failed(format!("scenario cannot be run: {m}")),
    })?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| CliError::BadInput(format!("cannot create `{}`: {e}", args.out.display())))?;
    let report_path = args.out.join("report.json");
    let text = serde_json::to_string_pretty(&outcome.report)
        .map_err(|e| CliError::Failed(format!("cannot encode the report: {e}")))?;
    write_text(&report_path, &(text + "\n"))?;
    let trace_path = args.out.join("trace.csv");
    write_text(&trace_path, &sim::report::trace_csv(&outcome.trace, scenario.servo.period_s))?;
    let pictures = write_files_atomically(&args.out, |dir| report::write_run(dir, &scenario, &outcome))
        .map_err(CliError::Failed)?;
    let mut lines = summary_lines(&scenario, &outcome);
    lines.push(format!("wrote {} and {}", report_path.display(), trace_path.display()));
    lines.push(format!("wrote {} pictures and index.html in {}", pictures.len() - 1, args.out.display()));
    // Every file is written before the summary is printed, so a closed standard output loses nothing.
    for line in &lines {
        print_line(line)?;
    }
    let r = &outcome.report;
    if r.converged {
        Ok(())
    } else {
        Err(CliError::Failed(format!("the servo stopped without converging: {}", r.stop_reason)))
    }
}

/// The printed summary of a run, one entry per line.
fn summary_lines(scenario: &Scenario, outcome: &sim::simulate::Outcome) -> Vec<String> {
    let mut lines = Vec::new();
    let r = &outcome.report;
    lines.push(format!(
        "scenario: {} (jacobian: {}, observations: {})",
        scenario.name,
        outcome.mode.name(),
        outcome.report.observations
    ));
    lines.push(format!(
        "{} after {} iterations; initial error {:.1} px, final image error {:.3} px (measured {:.3} px)",
        if r.converged { "converged".to_string() } else { format!("stopped ({})", r.stop_reason) },
        r.iterations,
        outcome.initial_error_px,
        r.final_image_error_px,
        r.final_measured_error_px,
    ));
    lines.push(format!(
        "grasp error {:.2} mm, {:.3} deg (depth {:.2} mm); largest depth change {:.3} m; closest to border {:.1} px; collisions {}",
        r.grasp_error.translation_mm,
        r.grasp_error.rotation_deg,
        r.grasp_error.depth_mm,
        r.largest_depth_change_m,
        r.min_margin_to_image_border_px,
        r.collisions,
    ));
    if let Some(h) = &r.grasp.reached {
        let margin = h.cone_margins_deg.iter().copied().fold(f64::INFINITY, f64::min);
        lines.push(format!(
            "grasp ({}): {} at the reached pose, epsilon {:.3} (planned {:.3}), friction-cone margin {:.1} deg",
            r.grasp.source,
            if h.holds {
                "holds".to_string()
            } else {
                format!("fails ({})", h.failure.as_deref().unwrap_or("?"))
            },
            h.epsilon,
            h.planned_epsilon,
            margin
        ));
    }
    let t = &r.timings_us;
    if let (Some(render), Some(marks)) = (t.rendered.render_median, t.rendered.marks_median) {
        lines.push(format!(
            "rendered frames: {:.2} ms to render, {:.1} us to track the marks (median); frames with a mark lost {}; largest mark error {:.3} px",
            render / 1e3,
            marks,
            r.frames_with_lost_mark,
            r.max_mark_error_px
        ));
    }
    if let Some(l) = &r.localization {
        lines.push(format!(
            "object localized in {}: {} vertex and {} edge matches, {:.2} px RMS, goal image off by {:.2} px ({:.0} ms)",
            if l.frames == 1 { "one image".to_string() } else { format!("the median of {} frames", l.frames) },
            l.vertex_matches, l.line_matches, l.inlier_rms_px, r.goal_error_px, l.ms
        ));
    }
    if let Some(c) = &r.calibration {
        lines.push(format!(
            "hand-eye calibration ({} stations): marks off by {:.2} mm RMS ({:.2} mm worst); camera {:.3} deg, {:.2} mm",
            c.stations,
            c.marks_rms_error_mm,
            c.marks_max_error_mm,
            c.base_T_camera_error_deg,
            c.base_T_camera_error_mm
        ));
        if let (Some(k), Some(sd)) = (c.intrinsics, c.intrinsics_sigma_px) {
            let e = c.intrinsics_error_px;
            lines.push(format!(
                "intrinsics from the stations' motion: fx {:.1} fy {:.1} cx {:.1} cy {:.1} px (sigma {:.1} {:.1} {:.1} {:.1}; off by {:.1} {:.1} {:.1} {:.1})",
                k[0], k[1], k[2], k[3], sd[0], sd[1], sd[2], sd[3], e[0], e[1], e[2], e[3]
            ));
        }
    }
    lines
}
