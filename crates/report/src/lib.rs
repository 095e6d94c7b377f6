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
    files.extend(overlay::write_views(dir, scenario, outcome)?);
    html::write_index(dir, scenario, outcome, &files)?;
    files.push("index.html".into());
    Ok(files)
}
