//! `servograsp track`: follow the marks through a sequence of image files.

use crate::error::CliError;
use crate::io::print_line;
use crate::marks::{CameraArgs, DetectionArgs, open_image, selection_failed};
use vision::marks::{MarkFinder, Tracker};

/// Follow the marks through image files (sorted by name), one JSON line per frame.
#[derive(clap::Args, Debug)]
pub struct TrackArgs {
    /// A glob pattern of image files, e.g. 'frames/*.png' (quote it).
    #[arg(long)]
    pub images: String,
    /// Number of marks.
    #[arg(long, default_value_t = 4)]
    pub expect: usize,
    /// The marks' model, or the camera's intrinsics.
    #[command(flatten)]
    pub camera: CameraArgs,
    /// The mark detection parameters.
    #[command(flatten)]
    pub detection: DetectionArgs,
}

#[derive(serde::Serialize)]
struct Line<'a> {
    frame: &'a str,
    marks: Vec<Option<[f64; 2]>>,
}

/// Refuses a sequence whose frames differ in size (read from the headers, before any line is printed).
fn check_sizes(paths: &[String]) -> Result<(), CliError> {
    let size = |p: &String| vision::image::dimensions(p).map_err(|e| CliError::BadInput(e.to_string()));
    let first = size(&paths[0])?;
    for path in &paths[1..] {
        let s = size(path)?;
        if s != first {
            return Err(CliError::BadInput(format!(
                "image `{path}` is {}x{} pixels but the sequence's first frame `{}` is {}x{}; every frame must \
                 have the same size",
                s.0, s.1, paths[0], first.0, first.1
            )));
        }
    }
    Ok(())
}

/// Runs the subcommand.
pub fn run(args: TrackArgs) -> Result<(), CliError> {
    let cfg = args.detection.config()?;
    if args.expect == 0 {
        return Err(CliError::field("--expect", "must be at least 1"));
    }
    let (model, k) = args.camera.read(args.expect)?;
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
    check_sizes(&paths)?;
    let mut tracker: Option<Tracker> = None;
    // Warnings are printed once every frame is done, so that an error stays the only line on stderr.
    let mut warnings = Vec::new();
    for path in &paths {
        let img = open_image(path)?;
        let tr = match tracker.as_mut() {
            Some(t) => t,
            None => {
                let mut finder = MarkFinder::new(&cfg).map_err(|e| CliError::BadInput(e.to_string()))?;
                let blobs = match &model {
                    // The set that is the model's projected pattern, in the model's order.
                    Some(m) => {
                        let (blobs, lab) =
                            m.find(&mut finder, &img).map_err(|e| selection_failed(e, path))?;
                        if lab.is_ambiguous(3.0) {
                            warnings.push(format!(
                                "servograsp: warning: labelling of {path} is ambiguous (best {:.3} px, runner-up {:.3} px)",
                                lab.error, lab.runner_up
                            ));
                        }
                        blobs
                    }
                    None => finder.find(&img, args.expect).map_err(|e| selection_failed(e, path))?,
                };
                let mut t = Tracker::new(&blobs, &cfg).map_err(|e| CliError::BadInput(e.to_string()))?;
                t.set_camera(k).map_err(|e| CliError::BadInput(e.to_string()))?;
                tracker.insert(t)
            }
        };
        let out = tr.update(&img, None);
        let name =
            std::path::Path::new(path).file_name().map_or(path.clone(), |n| n.to_string_lossy().into_owned());
        let line = Line { frame: &name, marks: out.iter().map(|p| p.map(|p| [p.x, p.y])).collect() };
        let text = serde_json::to_string(&line).map_err(|e| CliError::Failed(e.to_string()))?;
        print_line(&text)?;
    }
    for w in &warnings {
        eprintln!("{w}");
    }
    Ok(())
}
