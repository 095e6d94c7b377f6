//! Plots of one run, each as PNG and SVG: the RMS image error per iteration (log scale), the velocity
//! screw applied to the arm, the joint angles, and the gripper's 3-D path in the arm's base frame.

use crate::ReportError;
use crate::font::FAMILY;
use plotters::coord::Shift;
use plotters::prelude::*;
use sim::scenario::Scenario;
use sim::simulate::Outcome;
use std::path::Path;

/// The series of a run that the plots show.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSeries {
    /// Time of each row since the start (s); the first entry is the start (t = 0).
    pub time_s: Vec<f64>,
    /// RMS of the true marks against the current phase's goal image (px); the first entry is the start.
    pub error_px: Vec<f64>,
    /// Times at which the grasp phase began (s).
    pub phase_changes_s: Vec<f64>,
    /// The applied twist per row (G; m/s, rad/s), one entry per trace row.
    pub twist: Vec<[f64; 6]>,
    /// Joint angles per row (deg), one entry per trace row.
    pub joints_deg: Vec<[f64; 6]>,
    /// The true gripper origin per row, arm base frame W (m); the first entry is the start.
    pub path_m: Vec<[f64; 3]>,
    /// The planned grasp's origin in W (m).
    pub grasp_m: [f64; 3],
    /// The pre-grasp's origin in W (m).
    pub pregrasp_m: [f64; 3],
}

impl RunSeries {
    /// Extracts the series of a run (the world it played in is the outcome's).
    pub fn new(scenario: &Scenario, outcome: &Outcome) -> Result<Self, ReportError> {
        let world = &outcome.world;
        let q0 = outcome.start_joints;
        let dt = scenario.servo.period_s;
        let origin = |q: &[f64; 6]| {
            let v = world.true_arm.forward(q).translation.vector;
            [v.x, v.y, v.z]
        };
        let tr = &outcome.trace;
        let mut time_s = vec![0.0];
        let mut error_px = vec![outcome.initial_error_px];
        let mut path_m = vec![origin(&q0)];
        let mut phase_changes_s = Vec::new();
        for (i, r) in tr.iter().enumerate() {
            time_s.push(r.tick as f64 * dt);
            error_px.push(r.error_px);
            path_m.push(origin(&r.joints));
            if i > 0 && r.phase != tr[i - 1].phase {
                phase_changes_s.push(r.tick as f64 * dt);
            }
        }
        let p = |pose: &geometry::Pose| {
            let v = pose.translation.vector;
            [v.x, v.y, v.z]
        };
        Ok(Self {
            time_s,
            error_px,
            phase_changes_s,
            twist: tr.iter().map(|r| r.twist).collect(),
            joints_deg: tr.iter().map(|r| r.joints.map(f64::to_degrees)).collect(),
            path_m,
            grasp_m: p(&world.base_T_grasp),
            pregrasp_m: p(&world.base_T_pregrasp),
        })
    }
}

type DrawResult = Result<(), String>;

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    (lo - pad, hi + pad)
}

/// The image error per row on a log scale, with the grasp phase's start marked.
fn draw_error<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &RunSeries) -> DrawResult {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let floor = 1e-4;
    let ys: Vec<f64> = s.error_px.iter().map(|v| v.max(floor)).collect();
    let (lo, hi) =
        ys.iter().filter(|v| v.is_finite()).fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
    let (lo, hi) = if lo.is_finite() { (lo / 2.0, hi * 2.0) } else { (floor, 1.0) };
    let t1 = s.time_s.last().copied().unwrap_or(1.0).max(1e-3);
    let mut chart = ChartBuilder::on(root)
        .caption("RMS image error (true marks vs goal image)", (FAMILY, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t1, (lo..hi).log_scale())
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("error (px)")
        .label_style((FAMILY, 14))
        .draw()
        .map_err(|x| e(&x))?;
    chart
        .draw_series(LineSeries::new(s.time_s.iter().copied().zip(ys.iter().copied()), BLUE.stroke_width(2)))
        .map_err(|x| e(&x))?
        .label("error")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    for &t in &s.phase_changes_s {
        chart
            .draw_series(LineSeries::new(vec![(t, lo), (t, hi)], RED.mix(0.6)))
            .map_err(|x| e(&x))?
            .label("grasp phase starts")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.mix(0.6)));
    }
    crate::font::draw_legend(&mut chart, 14).map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))
}

/// Six series in two panels (first three, last three).
fn draw_six<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: [&str; 2],
    unit: [&str; 2],
    names: [&str; 6],
    t: &[f64],
    rows: &[[f64; 6]],
) -> DrawResult {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let panels = root.split_evenly((2, 1));
    let t1 = t.last().copied().unwrap_or(1.0).max(1e-3);
    let colors = [RED, GREEN, BLUE];
    for (p, area) in panels.iter().enumerate() {
        let (lo, hi) = range(rows.iter().flat_map(|r| r[3 * p..3 * p + 3].to_vec()));
        let mut chart = ChartBuilder::on(area)
            .caption(title[p], (FAMILY, 20))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t1, lo..hi)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(unit[p])
            .label_style((FAMILY, 13))
            .draw()
            .map_err(|x| e(&x))?;
        for k in 0..3 {
            let c = colors[k];
            chart
                .draw_series(LineSeries::new(
                    t.iter().copied().zip(rows.iter().map(|r| r[3 * p + k])),
                    c.stroke_width(2),
                ))
                .map_err(|x| e(&x))?
                .label(names[3 * p + k])
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        }
        crate::font::draw_legend(&mut chart, 13).map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))
}

/// The gripper origin's path in W, with the pre-grasp and the grasp.
fn draw_path<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &RunSeries) -> DrawResult {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let all = || s.path_m.iter().copied().chain([s.grasp_m, s.pregrasp_m]);
    let (x0, x1) = range(all().map(|p| p[0]));
    let (y0, y1) = range(all().map(|p| p[1]));
    let (z0, z1) = range(all().map(|p| p[2]));
    let mut chart = ChartBuilder::on(root)
        .caption("Gripper origin in the arm's base frame (m)", (FAMILY, 22))
        .margin(20)
        .build_cartesian_3d(x0..x1, z0..z1, y0..y1)
        .map_err(|x| e(&x))?;
    chart.with_projection(|mut p| {
        p.pitch = 0.5;
        p.yaw = 0.6;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .label_style((FAMILY, 12))
        .light_grid_style(BLACK.mix(0.1))
        .max_light_lines(3)
        .draw()
        .map_err(|x| e(&x))?;
    chart
        .draw_series(LineSeries::new(s.path_m.iter().map(|p| (p[0], p[2], p[1])), BLUE.stroke_width(2)))
        .map_err(|x| e(&x))?
        .label("path (x, z up, y)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    let marker = |p: [f64; 3], c: RGBColor| Circle::new((p[0], p[2], p[1]), 5, c.filled());
    if let Some(&p) = s.path_m.first() {
        chart
            .draw_series([marker(p, BLACK)])
            .map_err(|x| e(&x))?
            .label("start")
            .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
    }
    chart
        .draw_series([marker(s.pregrasp_m, GREEN)])
        .map_err(|x| e(&x))?
        .label("pre-grasp")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, GREEN.filled()));
    chart
        .draw_series([marker(s.grasp_m, RED)])
        .map_err(|x| e(&x))?
        .label("grasp")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, RED.filled()));
    crate::font::draw_legend(&mut chart, 13).map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))
}

/// Draws one plot as `STEM.png` and `STEM.svg` in `dir`.
macro_rules! both {
    ($dir:expr, $stem:expr, $size:expr, $files:expr, |$root:ident| $body:expr) => {{
        let png = $dir.join(format!("{}.png", $stem));
        {
            let $root = BitMapBackend::new(&png, $size).into_drawing_area();
            $body.map_err(|why| ReportError::draw($stem, why))?;
        }
        let svg = $dir.join(format!("{}.svg", $stem));
        {
            let $root = SVGBackend::new(&svg, $size).into_drawing_area();
            $body.map_err(|why| ReportError::draw($stem, why))?;
        }
        $files.push(format!("{}.png", $stem));
        $files.push(format!("{}.svg", $stem));
    }};
}

/// One [`draw_six`] plot: its file stem, panel titles and units, series names and rows.
struct SixPlot<'a> {
    stem: &'static str,
    title: [&'static str; 2],
    unit: [&'static str; 2],
    names: [&'static str; 6],
    rows: &'a [[f64; 6]],
}

/// Writes `error`, `twist`, `joints` and `path3d` (PNG and SVG) into `dir`; returns the file names.
pub fn write_run_plots(
    dir: &Path,
    scenario: &Scenario,
    outcome: &Outcome,
) -> Result<Vec<String>, ReportError> {
    crate::font::ensure()?;
    let s = RunSeries::new(scenario, outcome)?;
    let mut files = Vec::new();
    both!(dir, "error", (800, 480), files, |root| draw_error(&root, &s));
    let t = &s.time_s[1..];
    let six = [
        SixPlot {
            stem: "twist",
            title: [
                "Velocity screw: translation (gripper frame)",
                "Velocity screw: rotation (gripper frame)",
            ],
            unit: ["m/s", "rad/s"],
            names: ["vx", "vy", "vz", "wx", "wy", "wz"],
            rows: &s.twist,
        },
        SixPlot {
            stem: "joints",
            title: ["Joint angles 1-3", "Joint angles 4-6"],
            unit: ["deg", "deg"],
            names: ["q1", "q2", "q3", "q4", "q5", "q6"],
            rows: &s.joints_deg,
        },
    ];
    for p in six {
        both!(dir, p.stem, (800, 640), files, |root| draw_six(&root, p.title, p.unit, p.names, t, p.rows));
    }
    both!(dir, "path3d", (720, 600), files, |root| draw_path(&root, &s));
    Ok(files)
}
