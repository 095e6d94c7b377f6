//! `servograsp pose`: the pose of a rigid body from n ≥ 4 model points and their pixels (calibrated camera).
//!
//! Input (JSON, a file or `-` for standard input):
//! `{"intrinsics": {"fx", "fy", "cx", "cy", "skew"?, "width"?, "height"?, "distortion"?} (as
//! `geometry::Intrinsics`), "model_points": [[x, y, z], ...] (metres, model frame), "image_points": [[u, v], ...]
//! (pixels), "method"?: "paraperspective" | "posit" | "robust", "threshold_px"?: f, "seed"?: n}` (the last two
//! for `robust`).
//! Output: `{"camera_T_model": 4×4 rows, "reprojection_rms_px", "iterations", "alternatives": [{"camera_T_model",
//! "reprojection_rms_px"}], "covariance": 6×6 rows over (v, ω) in the model frame (null when undefined: a singular normal matrix, as from
//! 4 coplanar inliers), "inliers"?: [bool]}`.

use crate::error::CliError;
use crate::io::{parse_json, place_of, print_json, read_text};
use estimation::pose::{self, PoseError, PoseMethod, PoseOptions, PoseSolution, RobustOptions};
use estimation::quality::POSE_MAX_RMS_PX;
use geometry::{Intrinsics, Point2, Point3};
use serde::{Deserialize, Serialize};

/// Arguments of `servograsp pose`.
#[derive(clap::Args, Debug)]
pub struct PoseArgs {
    /// The input JSON file (`-` = standard input).
    #[arg(long)]
    pub input: String,
}

/// The estimation method of the input.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
enum Method {
    #[default]
    Paraperspective,
    Posit,
    Robust,
}

/// The input document.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Input {
    intrinsics: Intrinsics,
    model_points: Vec<[f64; 3]>,
    image_points: Vec<[f64; 2]>,
    #[serde(default)]
    method: Option<Method>,
    #[serde(default)]
    threshold_px: Option<f64>,
    #[serde(default)]
    seed: Option<u64>,
}

#[derive(Debug, Serialize)]
struct AlternativeOutput {
    camera_T_model: [[f64; 4]; 4],
    reprojection_rms_px: f64,
}

/// The answer of `pose` (the keys of the module's documentation).
#[derive(Debug, Serialize)]
pub struct Output {
    camera_T_model: [[f64; 4]; 4],
    reprojection_rms_px: f64,
    iterations: usize,
    alternatives: Vec<AlternativeOutput>,
    /// `None` (null) when undefined: the estimator gives infinite entries for a singular normal matrix.
    covariance: Option<[[f64; 6]; 6]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    inliers: Option<Vec<bool>>,
}

/// Maps a pose error to the command line's error, naming the input field.
fn map_error(e: PoseError) -> CliError {
    match &e {
        PoseError::TooFewPoints { .. } => CliError::field("model_points", e),
        PoseError::LengthMismatch { .. } => CliError::field("image_points", e),
        PoseError::NotFinite { what, index } => {
            let field = if *what == "model point" { "model_points" } else { "image_points" };
            CliError::field(&format!("{field}[{index}]"), e)
        }
        PoseError::Intrinsics(_) => CliError::field("intrinsics", e),
        PoseError::DegenerateModel => CliError::field("model_points", e),
        PoseError::DegenerateImage => CliError::field("image_points", e),
        PoseError::BehindCamera | PoseError::NoConvergence { .. } | PoseError::TooFewInliers { .. } => {
            CliError::Failed(format!("no pose: {e}"))
        }
    }
}

fn rows6(m: &pose::Matrix6) -> [[f64; 6]; 6] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

impl AlternativeOutput {
    fn of(a: &pose::PoseAlternative) -> Self {
        let camera_T_model = geometry::se3::to_rows(&a.camera_T_model);
        AlternativeOutput { camera_T_model, reprojection_rms_px: a.reprojection_rms_px }
    }
}

fn output(s: &PoseSolution, inliers: Option<Vec<bool>>) -> Output {
    Output {
        camera_T_model: geometry::se3::to_rows(&s.camera_T_model),
        reprojection_rms_px: s.reprojection_rms_px,
        iterations: s.iterations,
        alternatives: s.alternatives.iter().map(AlternativeOutput::of).collect(),
        covariance: s.covariance.iter().all(|v| v.is_finite()).then(|| rows6(&s.covariance)),
        inliers,
    }
}

/// The quality gate on the pose's RMS reprojection error (`estimation::quality`): exit code 3 above it.
fn gate(rms_px: f64, max_px: f64) -> Result<(), CliError> {
    estimation::quality::check_pose(rms_px, max_px)
        .map_err(|e| CliError::Failed(format!("pose not trusted: {e}")))
}

/// Runs `servograsp pose`.
pub fn run(args: PoseArgs) -> Result<(), CliError> {
    print_json(&answer(&read_text(&args.input)?, &place_of(&args.input))?)
}

/// The answer of `pose` to an input document read from `place`, once the quality gate on its reprojection
/// error has passed.
pub fn answer(text: &str, place: &str) -> Result<Output, CliError> {
    let input: Input = parse_json(text, place)?;
    let seen_k = input.intrinsics;
    seen_k.validate().map_err(|e| CliError::field("intrinsics", e))?;
    let intrinsics = seen_k.pinhole();
    let model: Vec<Point3> = input.model_points.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect();
    let image = input
        .image_points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            seen_k.undistort_pixel(&Point2::new(p[0], p[1])).ok_or_else(|| {
                CliError::field(
                    &format!("image_points[{i}]"),
                    "beyond the lens's usable field (cannot undistort)",
                )
            })
        })
        .collect::<Result<Vec<Point2>, CliError>>()?;
    let method = input.method.unwrap_or_default();
    if method != Method::Robust && (input.threshold_px.is_some() || input.seed.is_some()) {
        let field = if input.threshold_px.is_some() { "threshold_px" } else { "seed" };
        return Err(CliError::field(
            field,
            "only used with \"method\": \"robust\"; remove it or set the method",
        ));
    }
    let out = match method {
        Method::Paraperspective | Method::Posit => {
            let pose_method =
                if method == Method::Posit { PoseMethod::Posit } else { PoseMethod::Paraperspective };
            let options = PoseOptions { method: pose_method, ..PoseOptions::default() };
            let s = pose::estimate(&intrinsics, &model, &image, &options).map_err(map_error)?;
            gate(s.reprojection_rms_px, POSE_MAX_RMS_PX)?;
            output(&s, None)
        }
        Method::Robust => {
            let mut options = RobustOptions::default();
            if let Some(t) = input.threshold_px {
                if !(t.is_finite() && t > 0.0) {
                    return Err(CliError::field(
                        "threshold_px",
                        format!("must be a positive number of pixels, got {t}"),
                    ));
                }
                options.threshold_px = t;
            }
            options.seed = input.seed.unwrap_or(0);
            let r = pose::robust(&intrinsics, &model, &image, &options).map_err(map_error)?;
            // Over the inliers, which reproject within the threshold each.
            gate(r.solution.reprojection_rms_px, options.threshold_px.max(POSE_MAX_RMS_PX))?;
            output(&r.solution, Some(r.inliers))
        }
    };
    Ok(out)
}
