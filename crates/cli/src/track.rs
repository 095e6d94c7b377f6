//! `servograsp track`: follow the marks through a sequence of image files.

use crate::error::CliError;
use crate::io::read_json;
use crate::marks::{DetectionArgs, open_image, selection_failed};
use geometry::{Intrinsics, Point3};
use vision::marks::{MarkFinder, Tracker, label_marks};

/// Follow the marks through image files (sorted by name), one JSON line per frame.
#[derive(clap::Args, Debug)]
pub struct TrackArgs {
    /// A glob pattern of image files, e.g. 'frames/*.png' (quote it).
    #[arg(long)]
    pub images: String,
    /// Number of marks.
    #[arg(long, default_value_t = 4)]
    pub expect: usize,
    /// JSON `{"intrinsics": {...}, "marks": [[x, y, z], ...]}` (gripper frame, metres): with 4 marks, the
    /// first frame is labelled so that the output lists B_1..B_4 in this order.
    #[arg(long)]
    pub model: Option<String>,
    #[command(flatten)]
    pub detection: DetectionArgs,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Model {
    intrinsics: Intrinsics,
    marks: Vec<[f64; 3]>,
}

#[derive(serde::Serialize)]
struct Line<'a> {
    frame: &'a str,
    marks: Vec<Option<[f64; 2]>>,
}

/// Runs the subcommand.
pub fn run(args: TrackArgs) -> Result<(), CliError> {
    let cfg = args.detection.config()?;
    if args.expect == 0 {
        return Err(CliError::field("--expect", "must be at least 1"));
    }
    let model: Option<Model> = args.model.as_deref().map(read_json).transpose()?;
    if let Some(m) = &model {
        m.intrinsics.validate().map_err(|e| CliError::field("intrinsics", e))?;
        if m.marks.len() != args.expect || args.expect != 4 {
            return Err(CliError::field(
                "marks",
                format!("labelling needs 4 marks and --expect 4, got {}", m.marks.len()),
            ));
        }
    }
    let paths: Vec<String> = glob::glob(&args.images)
        .map_err(|e| CliError::field("--images", format!("bad pattern: {e}")))?
        .filter_map(|p| p.ok())
        .filter(|p| p.is_file())
        .map(|p| p.display().to_string())
        .collect();
    let mut paths = paths;
    paths.sort();
    if paths.is_empty() {
        return Err(CliError::field("--images", format!("no file matches `{}`", args.images)));
    }
    let mut tracker: Option<Tracker> = None;
    for path in &paths {
        let img = open_image(path)?;
        let tr = match tracker.as_mut() {
            Some(t) => t,
            None => {
                let mut finder = MarkFinder::new(&cfg).map_err(|e| CliError::BadInput(e.to_string()))?;
                let mut blobs = finder.find(&img, args.expect).map_err(|e| selection_failed(e, path))?;
                if let Some(m) = &model {
                    let pts: Vec<_> = blobs.iter().map(|b| b.centre).collect();
                    let marks: Vec<Point3> = m.marks.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect();
                    let lab =
                        label_marks(&pts, &marks, &m.intrinsics).map_err(|e| selection_failed(e, path))?;
                    if lab.is_ambiguous(3.0) {
                        eprintln!(
                            "servograsp: warning: labelling of {path} is ambiguous (best {:.3} px, runner-up {:.3} px)",
                            lab.error, lab.runner_up
                        );
                    }
                    blobs = lab.order.iter().map(|&i| blobs[i]).collect();
                }
                tracker.insert(Tracker::new(&blobs, &cfg).map_err(|e| CliError::BadInput(e.to_string()))?)
            }
        };
        let out = tr.update(&img, None);
        let name =
            std::path::Path::new(path).file_name().map_or(path.clone(), |n| n.to_string_lossy().into_owned());
        let line = Line { frame: &name, marks: out.iter().map(|p| p.map(|p| [p.x, p.y])).collect() };
        let text = serde_json::to_string(&line).map_err(|e| CliError::Failed(e.to_string()))?;
        println!("{text}");
    }
    Ok(())
}
