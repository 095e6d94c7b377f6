//! Scenes of the independent generator (`bench/imagegen/scenes.py`): image, model, guess and truth, and the
//! verdict on a `locate` result by the definition of docs/localization.md ("Independent scenes").
//! Shared by the `locate_independent` example and the `locate_independent` test.
#![allow(dead_code)]

use geometry::Distortion;
use geometry::camera::Intrinsics;
use geometry::polyhedron::Polyhedron;
use geometry::{Point2, Point3, Pose};
use std::path::{Path, PathBuf};
use vision::GrayImage;
use vision::locate::Located;

/// The fixture directory.
pub fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/locate")
}

#[derive(serde::Deserialize)]
struct KFile {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    #[serde(default)]
    distortion: Distortion,
}

#[derive(serde::Deserialize)]
struct GuessFile {
    intrinsics: KFile,
    camera_T_object: [[f64; 4]; 4],
}

#[derive(serde::Deserialize)]
struct TruthFile {
    model: String,
    width: u32,
    height: u32,
    intrinsics: KFile,
    camera_matrix: [[f64; 4]; 3],
    vertices_px: Vec<[f64; 2]>,
    vertices_pinhole_px: Vec<[f64; 2]>,
    visible: Vec<bool>,
    object_px: f64,
}

/// One generated scene.
pub struct Scene {
    /// File stem.
    pub name: String,
    /// The image (gray).
    pub image: GrayImage,
    /// The model.
    pub model: Polyhedron,
    /// The guess's intrinsics (with the image's size).
    pub k_guess: Intrinsics,
    /// The guess's `camera_T_object`.
    pub guess: Pose,
    /// The true intrinsics.
    pub k_true: Intrinsics,
    /// The true pinhole camera `K [R | t]`.
    pub camera_matrix: nalgebra::Matrix3x4<f64>,
    /// Every vertex's true pinhole pixel.
    pub pinhole_px: Vec<Point2>,
    /// Every vertex's true pixel as seen (distortion included).
    pub seen_px: Vec<Point2>,
    /// Whether each vertex is visible.
    pub visible: Vec<bool>,
    /// Object size in the image, pixels.
    pub object_px: f64,
}

fn read<T: serde::de::DeserializeOwned>(p: &Path) -> T {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap())
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Every scene in `dir` (sorted by name); models from the fixture directory's `models/`.
pub fn load_dir(dir: &Path) -> Vec<Scene> {
    let mut names: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "jpg"))
        .collect();
    names.sort();
    names.iter().map(|p| load(p)).collect()
}

fn load(jpg: &Path) -> Scene {
    let stem = jpg.with_extension("");
    let name = stem.file_name().unwrap().to_string_lossy().to_string();
    let t: TruthFile = read(&PathBuf::from(format!("{}.truth.json", stem.display())));
    let g: GuessFile = read(&PathBuf::from(format!("{}.guess.json", stem.display())));
    let image = GrayImage::open(jpg).unwrap();
    assert_eq!((image.width() as u32, image.height() as u32), (t.width, t.height), "{name}");
    let text = std::fs::read_to_string(fixtures().join(format!("models/{}.json", t.model))).unwrap();
    let model = Polyhedron::from_json_str(&text).unwrap();
    let k =
        |f: &KFile| Intrinsics::new(f.fx, f.fy, f.cx, f.cy, t.width, t.height).with_distortion(f.distortion);
    let m = &t.camera_matrix;
    let camera_matrix = nalgebra::Matrix3x4::from_fn(|r, c| m[r][c]);
    let pt = |p: &[f64; 2]| Point2::new(p[0], p[1]);
    Scene {
        name,
        image,
        model,
        k_guess: k(&g.intrinsics),
        guess: geometry::se3::from_rows(&g.camera_T_object).unwrap(),
        k_true: k(&t.intrinsics),
        camera_matrix,
        pinhole_px: t.vertices_pinhole_px.iter().map(pt).collect(),
        seen_px: t.vertices_px.iter().map(pt).collect(),
        visible: t.visible,
        object_px: t.object_px,
    }
}

fn project(m: &nalgebra::Matrix3x4<f64>, p: &Point3) -> Option<Point2> {
    let h = m * p.to_homogeneous();
    (h.z > 1e-12).then(|| Point2::new(h.x / h.z, h.y / h.z))
}

/// The verdict on one `locate` call.
#[derive(Clone, Debug, PartialEq)]
pub enum Verdict {
    /// A correct success; the largest error of `M` over every model vertex (hidden ones too), pixels.
    Localized { goal_error_px: f64 },
    /// A success that misses the definition (why).
    Wrong(String),
    /// A typed failure (its message).
    Failed(String),
}

/// Judges a result: a success is correct when it has at least 6 correspondences (vertex matches plus
/// matched edges), every vertex match is within 3 px of its vertex's true image and `M` puts every visible
/// vertex within 3 px of its true image. Pixels are the pinhole camera's when the guess has distortion
/// (`locate` then works on the undistorted image), the image's otherwise.
pub fn judge<E: std::fmt::Display>(s: &Scene, r: &Result<Located, E>) -> Verdict {
    let l = match r {
        Ok(l) => &l.localization,
        Err(e) => return Verdict::Failed(e.to_string()),
    };
    let truth = if s.k_guess.is_distorted() { &s.pinhole_px } else { &s.seen_px };
    if l.correspondences() < 6 {
        return Verdict::Wrong(format!("{} correspondences", l.correspondences()));
    }
    for (i, p) in &l.matches {
        let e = (truth[*i] - p).norm();
        if e > 3.0 {
            return Verdict::Wrong(format!("vertex {i} matched {e:.1} px from its image"));
        }
    }
    let m = &l.alignment.camera_matrix;
    let mut worst: f64 = 0.0;
    for (i, v) in s.model.vertices().iter().enumerate() {
        let e = project(m, v).map_or(f64::INFINITY, |p| (p - s.pinhole_px[i]).norm());
        if s.visible[i] && e > 3.0 {
            return Verdict::Wrong(format!("M puts visible vertex {i} {e:.1} px off"));
        }
        worst = worst.max(e);
    }
    Verdict::Localized { goal_error_px: worst }
}

/// The true camera matrix reproduces the truth file's pinhole pixels (the generator's self-consistency).
pub fn truth_is_consistent(s: &Scene) -> bool {
    s.model
        .vertices()
        .iter()
        .zip(&s.pinhole_px)
        .all(|(v, p)| project(&s.camera_matrix, v).is_some_and(|q| (q - p).norm() < 1e-6))
        && s.pinhole_px.iter().zip(&s.seen_px).all(|(p, q)| (s.k_true.distort_pixel(p) - q).norm() < 1e-3)
}
