//! Pictures and summaries of simulated grasps: plots of a run (image error on a log scale, velocity
//! screw, joint angles, the gripper's 3-D path) as PNG and SVG, the camera's first and last views with
//! the goal marks, the tracked marks and their image paths (the paper's Figure 3, bottom), an
//! `index.html` that shows them with the report's figures, and the per-mode summary of a Monte Carlo
//! batch (`summary.json`, `summary.md`, histograms).
//!
//! Text is drawn with an embedded font (DejaVu Sans, Bitstream Vera licence, `assets/`), so no system
//! font library is needed.

pub mod batch;
pub mod font;
pub mod html;
pub mod overlay;
pub mod plots;

use std::path::{Path, PathBuf};

/// Reasons pictures or summaries cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be created or written.
    #[error("cannot write `{path}`: {what}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        what: String,
    },
    /// The data cannot be drawn (a renderer or plotting error, an invalid scenario).
    #[error("cannot draw {what}: {why}")]
    Draw {
        /// The picture.
        what: String,
        /// What went wrong.
        why: String,
    },
}

impl ReportError {
    pub(crate) fn write(path: &Path, what: impl std::fmt::Display) -> Self {
        ReportError::Write { path: path.to_path_buf(), what: what.to_string() }
    }
    pub(crate) fn draw(what: &str, why: impl std::fmt::Display) -> Self {
        ReportError::Draw { what: what.to_string(), why: why.to_string() }
    }
}

/// Writes every picture of a run into `dir` (which must exist) and `index.html`; returns the files
/// written (relative names).
pub fn write_run(
    dir: &Path,
    scenario: &sim::scenario::Scenario,
    outcome: &sim::simulate::Outcome,
) -> Result<Vec<String>, ReportError> {
    let mut files = plots::write_run_plots(dir, scenario, outcome)?;
    files.extend(overlay::write_views(dir, outcome)?);
    html::write_index(dir, scenario, outcome, &files)?;
    files.push("index.html".into());
    Ok(files)
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_run_writes_every_picture_and_an_index_that_shows_them() {
        let sc = sim::scenario::Scenario::default();
        let outcome = sim::simulate::run(&sc, Some(servo::JacobianMode::Current)).unwrap();
        let dir = std::env::temp_dir().join(format!("report-run-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let files = super::write_run(&dir, &sc, &outcome).unwrap();
        let html = std::fs::read_to_string(dir.join("index.html")).unwrap();
        for stem in ["error", "twist", "joints", "path3d"] {
            let png = std::fs::read(dir.join(format!("{stem}.png"))).unwrap();
            assert_eq!(&png[1..4], b"PNG");
            let svg = std::fs::read_to_string(dir.join(format!("{stem}.svg"))).unwrap();
            assert!(svg.contains("<svg") && svg.contains("<text"), "{stem}.svg has no text");
            assert!(html.contains(&format!("src=\"{stem}.png\"")));
            assert!(html.contains(&format!("href=\"{stem}.svg\"")));
        }
        for f in ["view_first.png", "view_last.png"] {
            assert!(files.contains(&f.to_string()));
            assert!(html.contains(&format!("src=\"{f}\"")));
            let png = std::fs::read(dir.join(f)).unwrap();
            let img = image::load_from_memory(&png).unwrap();
            assert_eq!((img.width(), img.height()), (640, 480), "{f}");
        }
        assert!(html.contains("current"));
        assert!(html.contains(&format!("{}", outcome.report.iterations)));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
