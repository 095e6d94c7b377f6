//! `servograsp locate`: the object's model found in one image from a rough camera guess.

use crate::error::CliError;
use crate::io::{check_image_path, parse_json, place_of, print_json, read_text, write_atomically};
use crate::messages::plain_serde_message;
use clap::Args;
use geometry::camera::Intrinsics;
use geometry::polyhedron::Polyhedron;
use geometry::{Point2, Point3, Pose};
use vision::GrayImage;
use vision::locate::{LocateParams, locate};
use vision::segments::GrayView;

/// Arguments of `servograsp locate`.
#[derive(Args, Debug)]
pub struct LocateArgs {
    /// The image (PNG, JPEG or PNM; converted to gray).
    #[arg(long)]
    pub image: String,
    /// The object model: JSON `{"vertices","faces"}` or Wavefront OBJ (by the `.obj` extension).
    #[arg(long)]
    pub model: String,
    /// The camera guess: `{"intrinsics": {"fx","fy","cx","cy"}, "camera_T_object": [[4x4]]}`.
    #[arg(long)]
    pub camera_guess: String,
    /// Optional grasp: `{"object_T_gripper": [[4x4]], "gripper_points": [[x,y,z],...]}`; adds the goal image.
    #[arg(long)]
    pub grasp: Option<String>,
    /// Write an overlay PNG: segments (green), junctions (red), the matched model (blue), segments matched to
    /// model edges (cyan), vertex matches (yellow).
    #[arg(long)]
    pub overlay: Option<String>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct GuessFile {
    /// The intrinsics guess; its image size is the image's.
    intrinsics: Intrinsics,
    camera_T_object: [[f64; 4]; 4],
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct GraspFile {
    object_T_gripper: [[f64; 4]; 4],
    gripper_points: Vec<[f64; 3]>,
}

fn rows3x4(m: &nalgebra::Matrix3x4<f64>) -> Vec<[f64; 4]> {
    (0..3).map(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)], m[(r, 3)]]).collect()
}

/// The object model read from `path` (Wavefront OBJ by the `.obj` extension, else JSON).
pub fn parse_model(text: &str, path: &str) -> Result<Polyhedron, CliError> {
    let m = if path.to_ascii_lowercase().ends_with(".obj") {
        Polyhedron::from_obj_str(text)
    } else {
        Polyhedron::from_json_str(text)
    };
    m.map_err(|e| CliError::BadInput(format!("model `{path}`: {}", plain_serde_message(&e.to_string()))))
}

/// The camera guess read from `place` for an image of `size` pixels: its intrinsics (with the image's size)
/// and `camera_T_object`, checked.
pub fn parse_guess(text: &str, place: &str, size: (u32, u32)) -> Result<(Intrinsics, Pose), CliError> {
    let guess: GuessFile = parse_json(text, place)?;
    let k = Intrinsics { width: size.0, height: size.1, ..guess.intrinsics };
    k.validate().map_err(|e| CliError::field("intrinsics", e))?;
    let pose = geometry::se3::from_rows(&guess.camera_T_object)
        .map_err(|e| CliError::field("camera_T_object", e))?;
    Ok((k, pose))
}

/// The grasp read from `place`: `object_T_gripper` and the gripper's marks (G, m), checked.
pub fn parse_grasp(text: &str, place: &str) -> Result<(Pose, Vec<Point3>), CliError> {
    let gr: GraspFile = parse_json(text, place)?;
    let object_T_gripper =
        geometry::se3::from_rows(&gr.object_T_gripper).map_err(|e| CliError::field("object_T_gripper", e))?;
    if !gr.gripper_points.iter().flatten().all(|x| x.is_finite()) {
        return Err(CliError::field("gripper_points", "values must be finite numbers"));
    }
    Ok((object_T_gripper, gr.gripper_points.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect()))
}

/// Runs `servograsp locate`.
pub fn run(args: LocateArgs) -> Result<(), CliError> {
    if let Some(path) = &args.overlay {
        check_image_path("--overlay", path)?;
    }
    let image = GrayImage::open(&args.image)
        .map_err(|e| CliError::BadInput(format!("image `{}`: {e}", args.image)))?;
    let model = parse_model(&read_text(&args.model)?, &args.model)?;
    let size = (image.width() as u32, image.height() as u32);
    let (k, pose) = parse_guess(&read_text(&args.camera_guess)?, &place_of(&args.camera_guess), size)?;
    let grasp = match &args.grasp {
        Some(p) => Some(parse_grasp(&read_text(p)?, &place_of(p))?),
        None => None,
    };
    let view = GrayView::new(image.width(), image.height(), image.data())
        .map_err(|e| CliError::BadInput(format!("image `{}`: {e}", args.image)))?;
    let located = locate(&view, &model, &k, &pose, &LocateParams::default())
        .map_err(|e| CliError::Failed(format!("localization failed: {e}")))?;
    let loc = &located.localization;
    // Pixels out are the image's: the search ran on the pinhole image when the camera has distortion.
    let seen = |p: &Point2| {
        let q = k.distort_pixel(p);
        [q.x, q.y]
    };
    let mut out = serde_json::json!({
        "matches": loc.matches.iter().map(|(i, p)| serde_json::json!([i, seen(p)])).collect::<Vec<_>>(),
        "camera_matrix": rows3x4(&loc.alignment.camera_matrix),
        "inlier_rms_px": loc.inlier_rms_px,
        "line_matches": loc
            .line_matches
            .iter()
            .map(|l| {
                let sg = &located.segments[l.segment];
                serde_json::json!({"edge": l.edge, "segment": [seen(&sg.p0), seen(&sg.p1)]})
            })
            .chain(loc.edge_lines.iter().map(|l| {
                serde_json::json!({"edge": l.edge, "segment": [seen(&l.p0), seen(&l.p1)], "edge_points": l.points})
            }))
            .collect::<Vec<_>>(),
        "line_rms_px": loc.line_rms_px,
        "edge_support": loc.edge_support,
        "gradient_support": loc.gradient_support,
    });
    if let Some(t) = &loc.residual_test {
        out["residual_test"] = serde_json::json!({
            "vertex_dof": t.vertex_dof,
            "line_dof": t.line_dof,
            "vertex_rms_px": t.vertex_var.sqrt(),
            "line_end_rms_px": t.line_var.sqrt(),
            "statistic": t.statistic,
            "p_value": t.p_value,
        });
    }
    if let Some(r) = &loc.vertex_risk {
        out["vertex_risk"] = serde_json::json!({"vertex": r.vertex, "sigma_px": r.sigma_px, "risk": r.risk});
    }
    if let Some((object_T_gripper, gripper_points)) = grasp {
        let goal = loc
            .goal_image(&object_T_gripper, &gripper_points)
            .ok_or_else(|| CliError::Failed("goal image: a gripper mark is behind the camera".into()))?;
        out["goal_image_points"] = serde_json::json!(goal.iter().map(seen).collect::<Vec<_>>());
    }
    if let Some(path) = &args.overlay {
        let pinhole = match &located.pinhole_image {
            Some(p) => GrayView::new(image.width(), image.height(), p)
                .map_err(|e| CliError::Failed(format!("overlay: {e}")))?,
            None => view,
        };
        let picture = vision::locate::overlay(&pinhole, &located)
            .map_err(|e| CliError::Failed(format!("overlay: {e}")))?;
        // Written whole or not at all: an unsupported extension leaves no file behind.
        write_atomically(std::path::Path::new(path), |tmp| picture.save(tmp))
            .map_err(|e| CliError::field("--overlay", format!("cannot write `{path}`: {e}")))?;
    }
    print_json(&out)
}
