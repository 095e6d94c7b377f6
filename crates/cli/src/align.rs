//! `servograsp align`: the projective camera `M` and the goal image `s*` of the gripper marks from the
//! object's points and their image (schema in `docs/alignment.md`).

use crate::error::CliError;
use crate::io::{parse_json, place_of, print_json, read_text};
use estimation::alignment::{AlignError, AlignInput, AlignOptions, Alignment, CameraModel, align};
use geometry::{Point2, Point3, ProjectiveError};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::{Map, Value};

/// Arguments of `servograsp align`.
#[derive(clap::Args, Debug)]
pub struct AlignArgs {
    /// JSON input file (`-` reads standard input).
    #[arg(long)]
    pub input: String,
}

const FIELDS: [&str; 6] =
    ["object_points", "image_points", "gripper_points", "object_T_gripper", "image_size", "model"];

/// Deserialises one field, naming it (and the element index for arrays) in the error.
fn field<T: DeserializeOwned>(obj: &Map<String, Value>, name: &str) -> Result<T, CliError> {
    let v = obj.get(name).ok_or_else(|| CliError::field(name, "missing"))?;
    serde_json::from_value(v.clone()).map_err(|e| CliError::field(name, e))
}

/// Deserialises an array field element by element so that the error names `field[i]`.
fn array_field<T: DeserializeOwned>(
    obj: &Map<String, Value>,
    name: &str,
    what: &str,
) -> Result<Vec<T>, CliError> {
    let v = obj.get(name).ok_or_else(|| CliError::field(name, "missing"))?;
    let arr = v.as_array().ok_or_else(|| CliError::field(name, format!("expected an array of {what}")))?;
    arr.iter()
        .enumerate()
        .map(|(i, e)| {
            serde_json::from_value(e.clone())
                .map_err(|err| CliError::field(&format!("{name}[{i}]"), format!("{err}; expected {what}")))
        })
        .collect()
}

fn parse(value: &Value, place: &str) -> Result<(AlignInput, CameraModel), CliError> {
    let obj =
        value.as_object().ok_or_else(|| CliError::BadInput(format!("{place}: expected a JSON object")))?;
    if let Some(k) = obj.keys().find(|k| !FIELDS.contains(&k.as_str())) {
        return Err(CliError::field(k, format!("unknown field (expected one of {})", FIELDS.join(", "))));
    }
    let object_points: Vec<[f64; 3]> = array_field(obj, "object_points", "[x, y, z] in metres")?;
    let image_points: Vec<Option<[f64; 2]>> = array_field(obj, "image_points", "[u, v] in pixels or null")?;
    let gripper_points: Vec<[f64; 3]> = array_field(obj, "gripper_points", "[x, y, z] in metres")?;
    let rows: [[f64; 4]; 4] = field(obj, "object_T_gripper")?;
    let object_T_gripper =
        geometry::se3::from_rows(&rows).map_err(|e| CliError::field("object_T_gripper", e))?;
    let size: [u32; 2] = field(obj, "image_size")?;
    let model = match obj.get("model") {
        None | Some(Value::Null) => AlignOptions::default().model,
        Some(Value::String(s)) => s.parse().map_err(|e: String| CliError::field("model", e))?,
        Some(_) => {
            return Err(CliError::field(
                "model",
                "expected a string: projective, square-pixels or focal-only",
            ));
        }
    };
    let input = AlignInput {
        object_points: object_points.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect(),
        image_points: image_points.iter().map(|p| p.map(|q| Point2::new(q[0], q[1]))).collect(),
        gripper_points: gripper_points.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect(),
        object_T_gripper,
        image_size: (size[0], size[1]),
    };
    Ok((input, model))
}

/// Maps a library error to the command line's: bad input names its field (exit 2), the rest exit 3.
fn cli_error(e: AlignError) -> CliError {
    match &e {
        AlignError::Basis(inner @ ProjectiveError::TooFewPoints { .. }) => {
            CliError::field("object_points", format!("{inner}; give at least 6 points, not all coplanar"))
        }
        AlignError::Basis(inner) => CliError::field("object_points", inner),
        AlignError::LengthMismatch { .. } | AlignError::TooFewCorrespondences { .. } => {
            CliError::field("image_points", e)
        }
        AlignError::Degenerate(_) => CliError::field("image_points", e),
        AlignError::NotFinite { field, .. } => CliError::field(field, e),
        AlignError::BadImageSize(..) => CliError::field("image_size", e),
        AlignError::BadOption(_) | AlignError::NoConsensus { .. } | AlignError::RefinementFailed(_) => {
            CliError::Failed(e.to_string())
        }
    }
}

fn rows3x4(m: &nalgebra::Matrix3x4<f64>) -> Vec<[f64; 4]> {
    (0..3).map(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)], m[(r, 3)]]).collect()
}

/// The intrinsics `K` of the fitted camera (pixels).
#[derive(Serialize)]
struct IntrinsicsOut {
    cx: f64,
    cy: f64,
    fx: f64,
    fy: f64,
}

/// The answer of `align` (keys as in docs/alignment.md, written in alphabetical order).
#[derive(Serialize)]
pub struct Output {
    camera_matrix: Vec<[f64; 4]>,
    goal_image_points: Vec<[f64; 2]>,
    /// Per coordinate; an unbounded sigma is written as null (JSON has no infinity).
    goal_sigma_px: Vec<f64>,
    inliers: Vec<usize>,
    intrinsics: Option<IntrinsicsOut>,
    model: &'static str,
    projective_camera: Vec<[f64; 4]>,
    reprojection_rms_px: f64,
    warnings: Vec<String>,
}

fn output(a: &Alignment) -> Output {
    Output {
        camera_matrix: rows3x4(&a.camera_matrix),
        goal_image_points: a.goal_image_points.iter().map(|p| [p.x, p.y]).collect(),
        goal_sigma_px: a.goal_sigma_px.clone(),
        inliers: a.inliers.clone(),
        intrinsics: a.intrinsics.map(|k| IntrinsicsOut { cx: k.cx, cy: k.cy, fx: k.fx, fy: k.fy }),
        model: a.model.name(),
        projective_camera: rows3x4(&a.projective_camera),
        reprojection_rms_px: a.reprojection_rms_px,
        warnings: a.warnings.clone(),
    }
}

/// The answer of `align` to an input document read from `place`: the camera `M` and the goal image, once
/// the quality gate (`estimation::quality::check_alignment`) has passed.
pub fn answer(text: &str, place: &str) -> Result<Output, CliError> {
    let value: Value = parse_json(text, place)?;
    let (input, model) = parse(&value, place)?;
    let options = AlignOptions { model, ..AlignOptions::default() };
    let a = align(&input, &options).map_err(cli_error)?;
    estimation::quality::check_alignment(&a, &input, &options)
        .map_err(|e| CliError::Failed(format!("alignment not trusted: {e}")))?;
    Ok(output(&a))
}

/// Runs `servograsp align`.
pub fn run(args: AlignArgs) -> Result<(), CliError> {
    print_json(&answer(&read_text(&args.input)?, &place_of(&args.input))?)
}
