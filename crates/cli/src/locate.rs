//! `servograsp locate`: the object's model found in one image from a rough camera guess.

use crate::error::CliError;
use crate::io::{print_json, read_json, read_text};
use clap::Args;
use estimation::alignment::{AlignInput, AlignOptions, CameraModel, align};
use geometry::camera::Intrinsics;
use geometry::polyhedron::Polyhedron;
use geometry::{Point2, Point3};
use vision::locate::{LocateParams, Located, locate};
use vision::segments::GrayView;
use vision::{GrayImage, RgbImage};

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
    /// Write an overlay PNG: segments (green), junctions (red), the matched model (blue), matches (yellow).
    #[arg(long)]
    pub overlay: Option<String>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct IntrinsicsFile {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct GuessFile {
    intrinsics: IntrinsicsFile,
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

fn load_model(path: &str) -> Result<Polyhedron, CliError> {
    let text = read_text(path)?;
    let m = if path.to_ascii_lowercase().ends_with(".obj") {
        Polyhedron::from_obj_str(&text)
    } else {
        Polyhedron::from_json_str(&text)
    };
    m.map_err(|e| CliError::BadInput(format!("model `{path}`: {e}")))
}

/// Runs `servograsp locate`.
pub fn run(args: LocateArgs) -> Result<(), CliError> {
    let image = GrayImage::open(&args.image)
        .map_err(|e| CliError::BadInput(format!("image `{}`: {e}", args.image)))?;
    let model = load_model(&args.model)?;
    let guess: GuessFile = read_json(&args.camera_guess)?;
    let (w, h) = (image.width() as u32, image.height() as u32);
    let g = &guess.intrinsics;
    let k = Intrinsics::new(g.fx, g.fy, g.cx, g.cy, w, h);
    k.validate().map_err(|e| CliError::field("intrinsics", e))?;
    let pose = geometry::se3::from_rows(&guess.camera_T_object)
        .map_err(|e| CliError::field("camera_T_object", e))?;
    let grasp: Option<GraspFile> = match &args.grasp {
        Some(p) => Some(read_json(p)?),
        None => None,
    };
    let view = GrayView::new(image.width(), image.height(), image.data())
        .map_err(|e| CliError::BadInput(format!("image `{}`: {e}", args.image)))?;
    let located = locate(&view, &model, &k, &pose, &LocateParams::default())
        .map_err(|e| CliError::Failed(format!("localization failed: {e}")))?;
    let loc = &located.localization;
    let mut out = serde_json::json!({
        "matches": loc.matches.iter().map(|(i, p)| serde_json::json!([i, [p.x, p.y]])).collect::<Vec<_>>(),
        "camera_matrix": rows3x4(&loc.alignment.camera_matrix),
        "inlier_rms_px": loc.inlier_rms_px,
        "edge_support": loc.edge_support,
    });
    if let Some(gr) = grasp {
        let object_T_gripper = geometry::se3::from_rows(&gr.object_T_gripper)
            .map_err(|e| CliError::field("object_T_gripper", e))?;
        let mut image_points = vec![None; model.vertices().len()];
        for &(i, p) in &loc.matches {
            image_points[i] = Some(p);
        }
        let input = AlignInput {
            object_points: model.vertices().to_vec(),
            image_points,
            gripper_points: gr.gripper_points.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect(),
            object_T_gripper,
            image_size: (w, h),
        };
        let a = align(&input, &AlignOptions { model: CameraModel::FocalOnly, ..AlignOptions::default() })
            .map_err(|e| CliError::Failed(format!("goal image: {e}")))?;
        out["goal_image_points"] =
            serde_json::json!(a.goal_image_points.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>());
        out["goal_sigma_px"] = serde_json::json!(a.goal_sigma_px);
    }
    if let Some(path) = &args.overlay {
        draw_overlay(&image, &located)?
            .save(path)
            .map_err(|e| CliError::Failed(format!("overlay `{path}`: {e}")))?;
    }
    print_json(&out)
}

fn draw_line(buf: &mut [u8], w: usize, h: usize, a: Point2, b: Point2, c: [u8; 3]) {
    let n = (b - a).norm().ceil().max(1.0) as usize * 2;
    for i in 0..=n {
        let p = a + (b - a) * (i as f64 / n as f64);
        let (u, v) = (p.x.round(), p.y.round());
        if u >= 0.0 && v >= 0.0 && (u as usize) < w && (v as usize) < h {
            let o = 3 * (v as usize * w + u as usize);
            buf[o..o + 3].copy_from_slice(&c);
        }
    }
}

fn draw_cross(buf: &mut [u8], w: usize, h: usize, p: Point2, r: f64, c: [u8; 3]) {
    draw_line(buf, w, h, Point2::new(p.x - r, p.y), Point2::new(p.x + r, p.y), c);
    draw_line(buf, w, h, Point2::new(p.x, p.y - r), Point2::new(p.x, p.y + r), c);
}

/// The overlay: the image in gray, segments green, junctions red, the matched model blue, matches yellow.
fn draw_overlay(image: &GrayImage, l: &Located) -> Result<RgbImage, CliError> {
    let (w, h) = (image.width(), image.height());
    let mut buf: Vec<u8> = image.data().iter().flat_map(|&g| [g / 2, g / 2, g / 2]).collect();
    for s in &l.segments {
        draw_line(&mut buf, w, h, s.p0, s.p1, [0, 220, 0]);
    }
    for j in &l.junctions {
        draw_cross(&mut buf, w, h, j.position, 3.0, [230, 0, 0]);
    }
    for e in &l.localization.view.edges {
        draw_line(&mut buf, w, h, e.p0, e.p1, [60, 120, 255]);
    }
    for (_, p) in &l.localization.matches {
        draw_cross(&mut buf, w, h, *p, 5.0, [255, 230, 0]);
    }
    RgbImage::from_vec(w, h, buf).map_err(|e| CliError::Failed(format!("overlay: {e}")))
}
