//! The summary of a Monte Carlo batch: one record per (trial, mode), per-mode statistics
//! (`summary.json`, `summary.md`), success by start rotation, and histograms.

use crate::ReportError;
use plotters::prelude::*;
use sim::simulate::Outcome;
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

/// The result of one run of one trial with one Jacobian mode.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunRecord {
    /// Trial index.
    pub trial: u64,
    /// Jacobian mode name.
    pub mode: String,
    /// Angle of the start's rotation relative to the pre-grasp (deg).
    pub start_rotation_deg: f64,
    /// Both phases converged and the fingers closed.
    pub converged: bool,
    /// `converged` or why the run stopped.
    pub stop_reason: String,
    /// Servo iterations over both phases.
    pub iterations: u32,
    /// RMS of the true marks against the last phase's goal image at the end (px).
    pub final_image_error_px: f64,
    /// Distance of the final gripper origin from the planned grasp (mm).
    pub grasp_translation_mm: f64,
    /// Rotation angle of the final gripper frame against the planned grasp (deg).
    pub grasp_rotation_deg: f64,
    /// A true mark left the image at some point (or the servo stopped because a measured one did).
    pub mark_left_image: bool,
    /// Rendered observations: frames in which a mark was not found (0 with ideal observations).
    pub frames_with_lost_mark: u32,
    /// Robot time to grasp (s; `report.json`'s `robot_time_s`).
    #[serde(default)]
    pub robot_time_s: f64,
    /// Contacts of the fingers or the palm with the object or the table (`report.json`'s `collisions`).
    #[serde(default)]
    pub collisions: u32,
}

impl RunRecord {
    /// The record of a finished run.
    pub fn new(trial: u64, start_rotation_deg: f64, outcome: &Outcome) -> Self {
        let r = &outcome.report;
        Self {
            trial,
            mode: outcome.mode.name().to_string(),
            start_rotation_deg,
            converged: r.converged,
            stop_reason: r.stop_reason.clone(),
            iterations: r.iterations,
            final_image_error_px: r.final_image_error_px,
            grasp_translation_mm: r.grasp_error.translation_mm,
            grasp_rotation_deg: r.grasp_error.rotation_deg,
            mark_left_image: r.min_margin_to_image_border_px < 0.0 || r.stop_reason == "mark_left_image",
            frames_with_lost_mark: r.frames_with_lost_mark,
            robot_time_s: r.robot_time_s,
            collisions: r.collisions,
        }
    }
}

/// Median and 90th percentile (nearest rank) of the finite values; `None` when there are none.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Quantiles {
    /// Median.
    pub median: f64,
    /// 90th percentile.
    pub p90: f64,
}

/// The nearest-rank `q`-quantile (0..1) of sorted finite values.
fn rank(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    let i = ((q * n as f64).ceil() as usize).clamp(1, n) - 1;
    sorted[i]
}

/// Median and 90th percentile of the finite values (nearest rank).
pub fn quantiles(values: impl IntoIterator<Item = f64>) -> Option<Quantiles> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(Quantiles { median: rank(&v, 0.5), p90: rank(&v, 0.9) })
}

/// Success and field-of-view losses of the runs whose start rotation lies in `[from_deg, to_deg)`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RotationBin {
    /// Lower bound (deg, inclusive).
    pub from_deg: f64,
    /// Upper bound (deg, exclusive; inclusive for the last bin).
    pub to_deg: f64,
    /// Runs in the bin.
    pub runs: usize,
    /// Share of them that converged.
    pub success_rate: f64,
    /// Share of them in which a mark left the image.
    pub mark_left_image_share: f64,
}

/// Statistics of one Jacobian mode over the feasible trials.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ModeSummary {
    /// Jacobian mode name.
    pub mode: String,
    /// Runs (feasible trials).
    pub runs: usize,
    /// Runs that converged.
    pub converged: usize,
    /// `converged / runs`.
    pub success_rate: f64,
    /// Iterations of the converged runs.
    pub iterations: Option<Quantiles>,
    /// Robot time to grasp of the converged runs (s).
    #[serde(default)]
    pub robot_time_s: Option<Quantiles>,
    /// Final image error of the converged runs (px).
    pub final_image_error_px: Option<Quantiles>,
    /// Grasp translation error of the converged runs (mm).
    pub grasp_translation_mm: Option<Quantiles>,
    /// Grasp rotation error of the converged runs (deg).
    pub grasp_rotation_deg: Option<Quantiles>,
    /// Share of all runs in which a mark left the image.
    pub mark_left_image_share: f64,
    /// Share of all runs with a frame in which the tracker lost a mark (rendered observations).
    pub mark_lost_share: f64,
    /// Runs with a collision (fingers or palm against the object or the table), converged or not.
    #[serde(default)]
    pub runs_with_collision: usize,
    /// How many runs ended for each reason (`converged` included).
    pub stop_reasons: BTreeMap<String, usize>,
    /// Success and field-of-view losses by start rotation.
    pub by_rotation: Vec<RotationBin>,
}

/// `summary.json`: the batch's settings and per-mode statistics (no timings, so that it is the same for
/// a seed whatever the number of threads).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BatchSummary {
    /// Batch seed.
    pub seed: u64,
    /// Trials drawn.
    pub trials: u64,
    /// Trials with no feasible draw (not run).
    pub infeasible_trials: u64,
    /// Where the measured marks come from (`ideal`: projected true marks plus noise; `rendered`: tracked
    /// in rendered frames).
    pub observations: String,
    /// The base scenario's name.
    pub scenario: String,
    /// The perturbation ranges.
    pub perturbation: sim::batch::Perturbation,
    /// One entry per mode, in the order asked.
    pub modes: Vec<ModeSummary>,
}

fn share(n: usize, d: usize) -> f64 {
    if d == 0 { f64::NAN } else { n as f64 / d as f64 }
}

/// Per-mode statistics of `records` (any order), modes in the order of `modes`; rotation bins of
/// `bin_deg` up to `max_rotation_deg`.
pub fn summarize_modes(
    records: &[RunRecord],
    modes: &[String],
    max_rotation_deg: f64,
    bin_deg: f64,
) -> Vec<ModeSummary> {
    let nbins = if max_rotation_deg > 0.0 && bin_deg > 0.0 {
        (max_rotation_deg / bin_deg).ceil().max(1.0) as usize
    } else {
        1
    };
    let width = if max_rotation_deg > 0.0 { max_rotation_deg / nbins as f64 } else { 0.0 };
    modes
        .iter()
        .map(|mode| {
            let mut rs: Vec<&RunRecord> = records.iter().filter(|r| &r.mode == mode).collect();
            rs.sort_by_key(|r| r.trial);
            let ok: Vec<&RunRecord> = rs.iter().copied().filter(|r| r.converged).collect();
            let mut stop_reasons = BTreeMap::new();
            for r in &rs {
                *stop_reasons.entry(r.stop_reason.clone()).or_insert(0) += 1;
            }
            let by_rotation = (0..nbins)
                .map(|b| {
                    let (lo, hi) = (b as f64 * width, (b + 1) as f64 * width);
                    let last = b + 1 == nbins;
                    let inb: Vec<&&RunRecord> = rs
                        .iter()
                        .filter(|r| {
                            r.start_rotation_deg >= lo && (r.start_rotation_deg < hi || last || width == 0.0)
                        })
                        .collect();
                    RotationBin {
                        from_deg: lo,
                        to_deg: hi,
                        runs: inb.len(),
                        success_rate: share(inb.iter().filter(|r| r.converged).count(), inb.len()),
                        mark_left_image_share: share(
                            inb.iter().filter(|r| r.mark_left_image).count(),
                            inb.len(),
                        ),
                    }
                })
                .collect();
            ModeSummary {
                mode: mode.clone(),
                runs: rs.len(),
                converged: ok.len(),
                success_rate: share(ok.len(), rs.len()),
                iterations: quantiles(ok.iter().map(|r| r.iterations as f64)),
                robot_time_s: quantiles(ok.iter().map(|r| r.robot_time_s)),
                final_image_error_px: quantiles(ok.iter().map(|r| r.final_image_error_px)),
                grasp_translation_mm: quantiles(ok.iter().map(|r| r.grasp_translation_mm)),
                grasp_rotation_deg: quantiles(ok.iter().map(|r| r.grasp_rotation_deg)),
                mark_left_image_share: share(rs.iter().filter(|r| r.mark_left_image).count(), rs.len()),
                mark_lost_share: share(rs.iter().filter(|r| r.frames_with_lost_mark > 0).count(), rs.len()),
                runs_with_collision: rs.iter().filter(|r| r.collisions > 0).count(),
                stop_reasons,
                by_rotation,
            }
        })
        .collect()
}

fn q(v: &Option<Quantiles>, digits: usize) -> String {
    match v {
        Some(q) => format!("{:.*} / {:.*}", digits, q.median, digits, q.p90),
        None => "–".into(),
    }
}

fn pct(v: f64) -> String {
    if v.is_finite() { format!("{:.1}%", v * 100.0) } else { "–".into() }
}

/// `summary.md`: the per-mode table, the stop reasons and the success by start rotation.
pub fn summary_markdown(s: &BatchSummary) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# Batch: {} trials, seed {}, observations `{}`\n\nBase scenario: {}. Infeasible trials (not run): {}.\n",
        s.trials, s.seed, s.observations, s.scenario, s.infeasible_trials
    );
    let p = &s.perturbation;
    let _ = writeln!(
        out,
        "Perturbations (uniform): start rotation 0..{} deg about a random axis, start translation ±{} m per \
         axis; object shift ±{} m, yaw ±{} deg; focal error ±{:.0}%, principal point ±{} px; link lengths \
         ±{:.1}%, joint offsets ±{} deg; pixel noise σ in 0..{} px.\n",
        p.max_rotation_deg,
        p.max_translation_m,
        p.object_shift_m,
        p.object_yaw_deg,
        p.focal_error * 100.0,
        p.principal_point_px,
        p.link_length_error * 100.0,
        p.joint_offset_deg,
        p.max_noise_px
    );
    out.push_str(
        "Iterations, robot time to grasp and errors: median / 90th percentile over the converged runs.\n\n\
         | mode | runs | success | iterations | robot time to grasp (s) | final image error (px) | \
         grasp error (mm) | grasp error (deg) | mark left the image | mark lost by the tracker | \
         runs with a collision |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for m in &s.modes {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            m.mode,
            m.runs,
            pct(m.success_rate),
            q(&m.iterations, 0),
            q(&m.robot_time_s, 2),
            q(&m.final_image_error_px, 3),
            q(&m.grasp_translation_mm, 2),
            q(&m.grasp_rotation_deg, 3),
            pct(m.mark_left_image_share),
            pct(m.mark_lost_share),
            m.runs_with_collision
        );
    }
    out.push_str("\n## Stop reasons\n\n| mode | reasons |\n|---|---|\n");
    for m in &s.modes {
        let r: Vec<String> = m.stop_reasons.iter().map(|(k, v)| format!("{k}: {v}")).collect();
        let _ = writeln!(out, "| {} | {} |", m.mode, r.join(", "));
    }
    if let Some(first) = s.modes.first() {
        out.push_str(
            "\n## Success (and share of runs with a mark out of view) by start rotation\n\n| mode |",
        );
        for b in &first.by_rotation {
            let _ = write!(out, " {:.0}–{:.0}° |", b.from_deg, b.to_deg);
        }
        out.push_str("\n|---|");
        for _ in &first.by_rotation {
            out.push_str("---|");
        }
        out.push('\n');
        for m in &s.modes {
            let _ = write!(out, "| {} |", m.mode);
            for b in &m.by_rotation {
                let _ =
                    write!(out, " {} ({}) n={} |", pct(b.success_rate), pct(b.mark_left_image_share), b.runs);
            }
            out.push('\n');
        }
    }
    out
}

/// Every record as CSV with a header line.
pub fn records_csv(records: &[RunRecord]) -> String {
    let mut out = String::from(
        "trial,mode,start_rotation_deg,converged,stop_reason,iterations,final_image_error_px,\
         grasp_translation_mm,grasp_rotation_deg,mark_left_image,frames_with_lost_mark,robot_time_s,collisions\n",
    );
    for r in records {
        let _ = writeln!(
            out,
            "{},{},{:.4},{},{},{},{:.6},{:.4},{:.5},{},{},{:.2},{}",
            r.trial,
            r.mode,
            r.start_rotation_deg,
            r.converged as u8,
            r.stop_reason,
            r.iterations,
            r.final_image_error_px,
            r.grasp_translation_mm,
            r.grasp_rotation_deg,
            r.mark_left_image as u8,
            r.frames_with_lost_mark,
            r.robot_time_s,
            r.collisions
        );
    }
    out
}

/// Counts of `values` in `bins` equal bins over `[lo, hi]` (values outside are clamped into the end bins;
/// non-finite values are skipped).
pub(crate) fn bin_counts(values: &[f64], lo: f64, hi: f64, bins: usize) -> Vec<usize> {
    let n = bins.max(1);
    let mut c = vec![0usize; n];
    let w = (hi - lo) / n as f64;
    for &v in values.iter().filter(|v| v.is_finite()) {
        let i = if w > 0.0 { ((v - lo) / w).floor() } else { 0.0 };
        c[(i.max(0.0) as usize).min(n - 1)] += 1;
    }
    c
}

/// A PNG of overlaid histograms (one outline per series), `log10_x` to bin the base-10 logarithm of
/// positive values.
pub fn histogram_png(
    path: &Path,
    title: &str,
    x_label: &str,
    series: &[(String, Vec<f64>)],
    log10_x: bool,
) -> Result<(), ReportError> {
    crate::font::ensure()?;
    let tr = |v: f64| if log10_x { if v > 0.0 { v.log10() } else { f64::NAN } } else { v };
    let data: Vec<(String, Vec<f64>)> = series
        .iter()
        .map(|(n, v)| (n.clone(), v.iter().map(|&x| tr(x)).filter(|x| x.is_finite()).collect()))
        .collect();
    let all: Vec<f64> = data.iter().flat_map(|(_, v)| v.iter().copied()).collect();
    let (mut lo, mut hi) =
        all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        (lo, hi) = (lo - 0.5, hi + 0.5);
    }
    let bins = 30;
    let counts: Vec<Vec<usize>> = data.iter().map(|(_, v)| bin_counts(v, lo, hi, bins)).collect();
    let ymax = counts.iter().flatten().copied().max().unwrap_or(1).max(1) as f64 * 1.05;
    let w = (hi - lo) / bins as f64;
    let draw = |e: &dyn std::fmt::Display| ReportError::draw(title, e);
    let root = BitMapBackend::new(path, (800, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (crate::font::FAMILY, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(lo..hi, 0.0..ymax)
        .map_err(|e| draw(&e))?;
    let xl = if log10_x { format!("log10 {x_label}") } else { x_label.to_string() };
    chart
        .configure_mesh()
        .x_desc(xl)
        .y_desc("runs")
        .label_style((crate::font::FAMILY, 14))
        .draw()
        .map_err(|e| draw(&e))?;
    for (i, ((name, _), c)) in data.iter().zip(&counts).enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let mut pts = vec![(lo, 0.0)];
        for (b, &n) in c.iter().enumerate() {
            let x0 = lo + b as f64 * w;
            pts.push((x0, n as f64));
            pts.push((x0 + w, n as f64));
        }
        pts.push((hi, 0.0));
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(|e| draw(&e))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    crate::font::draw_legend(&mut chart, 14).map_err(|e| draw(&e))?;
    root.present().map_err(|e| ReportError::write(path, e))?;
    Ok(())
}

/// Writes the batch's histograms (iterations, final image error, grasp error) into `dir`; returns the
/// file names.
pub fn write_histograms(
    dir: &Path,
    records: &[RunRecord],
    modes: &[String],
) -> Result<Vec<String>, ReportError> {
    type Pick = fn(&RunRecord) -> f64;
    let plots: [(&str, &str, &str, Pick, bool); 3] = [
        ("hist_iterations.png", "Iterations (converged runs)", "iterations", |r| r.iterations as f64, false),
        (
            "hist_final_image_error.png",
            "Final image error (converged runs)",
            "px",
            |r| r.final_image_error_px,
            true,
        ),
        (
            "hist_grasp_error.png",
            "Grasp translation error (converged runs)",
            "mm",
            |r| r.grasp_translation_mm,
            true,
        ),
    ];
    let mut files = Vec::new();
    for (name, title, label, pick, log) in plots {
        let series: Vec<(String, Vec<f64>)> = modes
            .iter()
            .map(|m| (m.clone(), records.iter().filter(|r| &r.mode == m && r.converged).map(pick).collect()))
            .collect();
        histogram_png(&dir.join(name), title, label, &series, log)?;
        files.push(name.to_string());
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(trial: u64, mode: &str, rot: f64, ok: bool, it: u32, left: bool) -> RunRecord {
        RunRecord {
            trial,
            mode: mode.into(),
            start_rotation_deg: rot,
            converged: ok,
            stop_reason: if ok { "converged".into() } else { "mark_left_image".into() },
            iterations: it,
            final_image_error_px: if ok { 0.01 * it as f64 } else { 50.0 },
            grasp_translation_mm: 0.1,
            grasp_rotation_deg: 0.01,
            mark_left_image: left,
            frames_with_lost_mark: if left { 3 } else { 0 },
            robot_time_s: 0.04 * it as f64,
            collisions: u32::from(left),
        }
    }

    #[test]
    fn quantiles_are_nearest_rank() {
        let q = quantiles((1..=10).map(f64::from)).unwrap();
        assert_eq!(q.median, 5.0);
        assert_eq!(q.p90, 9.0);
        let q = quantiles([3.0, f64::NAN, 1.0, 2.0]).unwrap();
        assert_eq!(q.median, 2.0);
        assert_eq!(q.p90, 3.0);
        assert!(quantiles([f64::NAN]).is_none());
    }

    #[test]
    fn summaries_count_by_mode_and_rotation() {
        let rs = vec![
            rec(0, "current", 10.0, true, 100, false),
            rec(1, "current", 100.0, true, 200, false),
            rec(0, "desired", 10.0, true, 150, false),
            rec(1, "desired", 100.0, false, 80, true),
            rec(2, "desired", 120.0, false, 90, true),
        ];
        let modes = vec!["current".to_string(), "desired".to_string()];
        let s = summarize_modes(&rs, &modes, 120.0, 60.0);
        assert_eq!(s[0].runs, 2);
        assert_eq!(s[0].success_rate, 1.0);
        assert_eq!(s[0].iterations.unwrap().median, 100.0);
        assert_eq!(s[1].runs, 3);
        assert!((s[1].success_rate - 1.0 / 3.0).abs() < 1e-12);
        assert!((s[1].mark_left_image_share - 2.0 / 3.0).abs() < 1e-12);
        assert!((s[1].mark_lost_share - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(s[0].mark_lost_share, 0.0);
        assert_eq!((s[0].runs_with_collision, s[1].runs_with_collision), (0, 2));
        assert_eq!(s[1].stop_reasons["mark_left_image"], 2);
        assert_eq!(s[1].by_rotation.len(), 2);
        // 120 deg falls in the last (closed) bin.
        assert_eq!(s[1].by_rotation[1].runs, 2);
        assert_eq!(s[1].by_rotation[1].success_rate, 0.0);
        assert_eq!(s[1].by_rotation[0].success_rate, 1.0);
        // Record order does not matter.
        let mut rev = rs.clone();
        rev.reverse();
        assert_eq!(summarize_modes(&rev, &modes, 120.0, 60.0), s);
    }

    #[test]
    fn bins_count_every_finite_value() {
        let c = bin_counts(&[0.0, 0.5, 1.0, 2.0, f64::NAN, -5.0], 0.0, 1.0, 2);
        // 0 and -5 (clamped) in the first bin; 0.5, 1.0 and 2.0 (clamped) in the second.
        assert_eq!(c, vec![2, 3]);
    }

    #[test]
    fn histograms_are_png_files() {
        let dir = std::env::temp_dir().join(format!("report-hist-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let rs = vec![rec(0, "current", 10.0, true, 100, false), rec(1, "current", 20.0, true, 130, false)];
        let files = write_histograms(&dir, &rs, &["current".to_string()]).unwrap();
        for f in files {
            let bytes = std::fs::read(dir.join(&f)).unwrap();
            assert_eq!(&bytes[1..4], b"PNG", "{f}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
