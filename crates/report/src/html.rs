//! `index.html` of a run: the report's figures in a table and every picture, PNG inline with a link to
//! its SVG where there is one.

use crate::ReportError;
use sim::scenario::Scenario;
use sim::simulate::Outcome;
use std::fmt::Write;
use std::path::Path;

/// Escapes text for HTML.
pub(crate) fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// The page's HTML.
pub fn index_html(scenario: &Scenario, outcome: &Outcome, files: &[String]) -> String {
    let mut h = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>servograsp run</title>\n\
         <style>body{font-family:sans-serif;margin:2em;max-width:1400px}table{border-collapse:collapse}\
         td{border:1px solid #ccc;padding:4px 10px}figure{display:inline-block;margin:8px;vertical-align:top}\
         img{max-width:660px;border:1px solid #ddd}</style>\n</head>\n<body>\n<h1>servograsp run</h1>\n<table>\n",
    );
    for (k, v) in &summary_rows(scenario, outcome) {
        let _ = writeln!(h, "<tr><td>{k}</td><td>{v}</td></tr>");
    }
    h.push_str("</table>\n<p>Files: <a href=\"report.json\">report.json</a>, <a href=\"trace.csv\">trace.csv</a></p>\n");
    h.push_str(&figures(files));
    h.push_str("</body>\n</html>\n");
    h
}

/// The summary table's rows (name, HTML-escaped value), empty values left out.
fn summary_rows(scenario: &Scenario, outcome: &Outcome) -> Vec<(&'static str, String)> {
    let r = &outcome.report;
    let mut rows: Vec<(&'static str, String)> = vec![
        ("scenario", escape(&scenario.name)),
        ("Jacobian mode", outcome.mode.name().into()),
        (
            "result",
            if r.converged { "converged".into() } else { format!("stopped ({})", escape(&r.stop_reason)) },
        ),
        ("iterations", r.iterations.to_string()),
        ("robot time to grasp", format!("{:.2} s", r.robot_time_s)),
        ("initial image error", format!("{:.2} px", outcome.initial_error_px)),
        ("final image error (true marks)", format!("{:.4} px", r.final_image_error_px)),
        ("final image error (measured)", format!("{:.4} px", r.final_measured_error_px)),
        ("goal image error", format!("{:.4} px", r.goal_error_px)),
        (
            "grasp error",
            format!(
                "{:.3} mm, {:.4} deg (depth {:.3} mm)",
                r.grasp_error.translation_mm, r.grasp_error.rotation_deg, r.grasp_error.depth_mm
            ),
        ),
        ("largest depth change", format!("{:.4} m", r.largest_depth_change_m)),
        ("closest approach to the image border", format!("{:.1} px", r.min_margin_to_image_border_px)),
        ("collisions", r.collisions.to_string()),
        (
            "servo step (median / max)",
            format!("{:.1} / {:.1} µs", r.timings_us.servo_step_median, r.timings_us.servo_step_max),
        ),
        ("observations", r.observations.clone()),
        ("frames with a mark lost", r.frames_with_lost_mark.to_string()),
        ("largest measured-mark error (against the truth)", format!("{:.3} px", r.max_mark_error_px)),
        (
            "render a frame (median)",
            r.timings_us.rendered.render_median.map_or(String::new(), |t| format!("{:.0} µs", t)),
        ),
        (
            "track the marks (median / max)",
            match (r.timings_us.rendered.marks_median, r.timings_us.rendered.marks_max) {
                (Some(a), Some(b)) => format!("{a:.1} / {b:.1} µs"),
                _ => String::new(),
            },
        ),
        ("simulated run, total", format!("{:.1} ms", r.timings_us.total / 1e3)),
    ];
    rows.retain(|(_, v)| !v.is_empty());
    rows
}

/// The pictures among `files`, each PNG inline with a link to its SVG where there is one.
fn figures(files: &[String]) -> String {
    let mut h = String::new();
    let captions = [
        (
            "view_first",
            "The camera's first view: the marks (circles), the goal marks of the pre-grasp (x) and the grasp (squares)",
        ),
        ("view_last", "The camera's last view, with the marks' image paths"),
        (
            "localization",
            "The object localized in one image: segments, junctions and the matched wire frame (paper's Figure 3)",
        ),
        ("error", "RMS image error per iteration (log scale)"),
        ("twist", "Velocity screw applied to the arm (gripper frame)"),
        ("joints", "Joint angles"),
        ("path3d", "The gripper's path in the arm's base frame"),
    ];
    for (stem, caption) in captions {
        let png = format!("{stem}.png");
        if !files.contains(&png) {
            continue;
        }
        let svg = format!("{stem}.svg");
        let link = if files.contains(&svg) { format!(" (<a href=\"{svg}\">SVG</a>)") } else { String::new() };
        let _ = writeln!(
            h,
            "<figure><img src=\"{png}\" alt=\"{stem}\"><figcaption>{caption}{link}</figcaption></figure>"
        );
    }
    h
}

/// Writes `index.html` into `dir`.
pub fn write_index(
    dir: &Path,
    scenario: &Scenario,
    outcome: &Outcome,
    files: &[String],
) -> Result<(), ReportError> {
    let path = dir.join("index.html");
    std::fs::write(&path, index_html(scenario, outcome, files)).map_err(|e| ReportError::write(&path, e))
}
