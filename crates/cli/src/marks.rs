//! `servograsp marks`: find the gripper's white marks in one image.

use crate::error::CliError;
use crate::io::print_json;
use geometry::Point3;
use vision::GrayImage;
use vision::marks::{Blob, Detector, Labelling, MarkConfig, MarkError, MarkFinder};

/// Find mark-like blobs (bright disks) in an image file (PNG, JPEG, PGM/PPM).
#[derive(clap::Args, Debug)]
pub struct MarksArgs {
    /// The image file.
    #[arg(long)]
    pub image: String,
    /// Return the N blobs that best fit a set of alike marks, searched down to radius 1.5 px (exit 3 if
    /// there are none).
    #[arg(long)]
    pub expect: Option<usize>,
    /// The marks' model, or the camera's intrinsics.
    #[command(flatten)]
    pub camera: CameraArgs,
    /// The mark detection parameters.
    #[command(flatten)]
    pub detection: DetectionArgs,
}

/// The marks' model or the camera's intrinsics, shared by `marks` and `track`.
#[derive(clap::Args, Debug, Clone)]
pub struct CameraArgs {
    /// JSON `{"intrinsics": {...}, "marks": [[x, y, z], ...]}` (gripper frame, metres; coplanar marks too): with
    /// 4 marks, the set found (by `track`, in the first frame) is the one the marks' projected pattern fits (a
    /// pose within 1.5 px RMS), listed in the model's order B_1..B_4; the centres are undistorted with the
    /// model's intrinsics. `marks` needs `--expect 4` with it.
    #[arg(long)]
    pub model: Option<String>,
    /// Camera intrinsics JSON (`{"fx", "fy", "cx", "cy", "distortion": {...}}`), when there is no `--model`:
    /// with lens distortion, the centres printed are undistorted (the pixels a camera with the same K and no
    /// distortion would see).
    #[arg(long, conflicts_with = "model")]
    pub intrinsics: Option<String>,
}

impl CameraArgs {
    /// The model, read for `expect` marks, and the intrinsics to undistort with: the model's, or `--intrinsics`.
    pub fn read(&self, expect: usize) -> Result<(Option<Model>, Option<geometry::Intrinsics>), CliError> {
        let read_model =
            |path: &str| parse_model(&crate::io::read_text(path)?, &crate::io::place_of(path), expect);
        let model = self.model.as_deref().map(read_model).transpose()?;
        let k = match &model {
            Some(m) => Some(m.intrinsics()),
            None => self.intrinsics.as_deref().map(read_intrinsics).transpose()?,
        };
        Ok((model, k))
    }
}

/// Detection parameters shared by `marks` and `track`.
#[derive(clap::Args, Debug, Clone)]
pub struct DetectionArgs {
    /// Smallest mark radius, pixels.
    #[arg(long, default_value_t = MarkConfig::default().min_radius)]
    pub min_radius: f64,
    /// Largest mark radius, pixels.
    #[arg(long, default_value_t = MarkConfig::default().max_radius)]
    pub max_radius: f64,
    /// Least contrast of a mark over its surroundings, gray levels.
    #[arg(long, default_value_t = MarkConfig::default().min_contrast)]
    pub min_contrast: f64,
}

impl DetectionArgs {
    /// The mark configuration, validated.
    pub fn config(&self) -> Result<MarkConfig, CliError> {
        let cfg = MarkConfig {
            min_radius: self.min_radius,
            max_radius: self.max_radius,
            min_contrast: self.min_contrast,
            ..MarkConfig::default()
        };
        cfg.validate().map_err(|e| {
            CliError::BadInput(format!("{e}; check --min-radius, --max-radius, --min-contrast"))
        })?;
        Ok(cfg)
    }
}

/// Reads an image, mapping its errors to bad input.
pub fn open_image(path: &str) -> Result<GrayImage, CliError> {
    GrayImage::open(path).map_err(|e| CliError::BadInput(format!("{e}")))
}

/// Reads and validates a camera's intrinsics (the `--intrinsics` file).
pub fn read_intrinsics(path: &str) -> Result<geometry::Intrinsics, CliError> {
    let k: geometry::Intrinsics =
        crate::io::parse_json(&crate::io::read_text(path)?, &crate::io::place_of(path))?;
    k.validate().map_err(|e| CliError::BadInput(format!("`{path}`: {e}")))?;
    Ok(k)
}

/// The pinhole pixel of a measured centre `p` of `path` (itself without distortion).
pub fn undistorted(
    k: Option<&geometry::Intrinsics>,
    p: geometry::Point2,
    path: &str,
) -> Result<[f64; 2], CliError> {
    let Some(k) = k else { return Ok([p.x, p.y]) };
    let q = k.undistort_pixel(&p).ok_or_else(|| {
        CliError::Failed(format!(
            "{path}: the mark at ({:.2}, {:.2}) is beyond the lens's usable field (cannot undistort it); check the \
             distortion coefficients",
            p.x, p.y
        ))
    })?;
    Ok([q.x, q.y])
}

/// The `--model` file: the intrinsics guess and the marks in the gripper frame (m), for the first frame's
/// labelling.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Model {
    intrinsics: geometry::Intrinsics,
    marks: Vec<[f64; 3]>,
}

/// Largest RMS reprojection error (pixels) of the model's pattern onto a set of blobs taken as the marks.
pub const MODEL_RMS_PX: f64 = 1.5;

impl Model {
    /// The 4 marks of `img` that are this model's projected pattern, in the model's order, and their
    /// labelling ([`MarkFinder::find_model`] within [`MODEL_RMS_PX`]).
    pub fn find(
        &self,
        finder: &mut MarkFinder,
        img: &vision::GrayImage,
    ) -> Result<(Vec<Blob>, Labelling), MarkError> {
        let marks: Vec<Point3> = self.marks.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect();
        finder.find_model(img, &marks, &self.intrinsics, MODEL_RMS_PX)
    }

    /// The camera's intrinsics.
    pub fn intrinsics(&self) -> geometry::Intrinsics {
        self.intrinsics
    }
}

/// The `--model` document read from `place`, checked for labelling `expect` marks: valid intrinsics, 4
/// finite marks.
pub fn parse_model(text: &str, place: &str, expect: usize) -> Result<Model, CliError> {
    let m: Model = crate::io::parse_json(text, place)?;
    m.intrinsics.validate().map_err(|e| CliError::field("intrinsics", e))?;
    if m.marks.len() != expect || expect != 4 {
        return Err(CliError::field(
            "marks",
            format!("labelling needs 4 marks and --expect 4, got {}", m.marks.len()),
        ));
    }
    if !m.marks.iter().flatten().all(|x| x.is_finite()) {
        return Err(CliError::field("marks", "values must be finite numbers"));
    }
    Ok(m)
}

/// Maps a selection failure to exit code 3 with the reason.
pub fn selection_failed(e: MarkError, path: &str) -> CliError {
    CliError::Failed(format!("{path}: {e}"))
}

#[derive(serde::Serialize)]
struct Output {
    marks: Vec<[f64; 2]>,
    areas: Vec<f64>,
}

/// Runs the subcommand.
pub fn run(args: MarksArgs) -> Result<(), CliError> {
    let cfg = args.detection.config()?;
    let (model, k) = args.camera.read(args.expect.unwrap_or(0))?;
    let img = open_image(&args.image)?;
    let blobs = match (args.expect, &model) {
        (Some(0), _) => return Err(CliError::field("--expect", "must be at least 1")),
        (Some(_), Some(m)) => {
            let mut finder = MarkFinder::new(&cfg).map_err(|e| CliError::BadInput(e.to_string()))?;
            m.find(&mut finder, &img).map_err(|e| selection_failed(e, &args.image))?.0
        }
        // The set at any size: coarse-to-fine passes until n alike marks are found.
        (Some(n), None) => MarkFinder::new(&cfg)
            .map_err(|e| CliError::BadInput(e.to_string()))?
            .find(&img, n)
            .map_err(|e| selection_failed(e, &args.image))?,
        (None, _) => {
            Detector::new(&cfg).map_err(|e| CliError::BadInput(e.to_string()))?.detect(&img).to_vec()
        }
    };
    let out = Output {
        marks: blobs
            .iter()
            .map(|b| undistorted(k.as_ref(), b.centre, &args.image))
            .collect::<Result<_, _>>()?,
        areas: blobs.iter().map(|b| b.area).collect(),
    };
    print_json(&out)
}
