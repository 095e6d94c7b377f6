//! Projective-invariant alignment (paper section 2; docs/alignment.md): from `n ≥ 6` object points
//! and their images, the 3×4 projective camera `M` acting on projective coordinates, and the goal image
//! `s*_j = M · P · D · B_j` of the gripper marks with a per-mark uncertainty.
//!
//! The camera is estimated on the object's own (centred, scaled) Euclidean coordinates and then expressed
//! on projective coordinates, `M = (M P) P⁻¹`. Because the object model is Euclidean, `M P` is a finite
//! camera `K [R | t]`; besides the paper's 11-dof projective camera the constrained models
//! [`CameraModel::SquarePixels`] (9 dof) and [`CameraModel::FocalOnly`] (7 dof) are offered, each refined
//! on reprojection error from several starts, and they expose the `K` they recover.
//!
//! Pipeline: normalise → seeded LO-MSAC over the 6-point minimal DLT solver (when [`AlignOptions::robust`])
//! → Hartley-normalised DLT on the inliers → Levenberg–Marquardt on pixel reprojection error for the chosen
//! model → inliers re-classified, refined again if they changed → `s*` and covariances.
//!
//! ```
//! use estimation::alignment::{align, AlignInput, AlignOptions, CameraModel};
//! use geometry::{Intrinsics, Point3, Pose, ProjectiveCamera, Vec3};
//!
//! let k = Intrinsics::centred(800.0, 640, 480);
//! let camera_T_object = Pose::new(Vec3::new(0.0, 0.0, 0.6), Vec3::new(0.3, -0.2, 0.1));
//! let camera = ProjectiveCamera::from_parts(&k.matrix(), &camera_T_object);
//! let object_points: Vec<Point3> = (0..8)
//!     .map(|i| Point3::new((i & 1) as f64 * 0.1, ((i >> 1) & 1) as f64 * 0.1, ((i >> 2) & 1) as f64 * 0.1))
//!     .collect();
//! let image_points = object_points.iter().map(|p| camera.project(p).ok()).collect();
//! let gripper_points = vec![Point3::new(0.02, 0.0, 0.0), Point3::new(-0.02, 0.0, 0.0),
//!                           Point3::new(0.0, 0.02, 0.01), Point3::new(0.0, -0.02, 0.02)];
//! let object_T_gripper = Pose::new(Vec3::new(0.05, 0.05, 0.17), Vec3::zeros());
//! let input = AlignInput { object_points, image_points, gripper_points, object_T_gripper, image_size: (640, 480) };
//! let options = AlignOptions { model: CameraModel::FocalOnly, ..AlignOptions::default() };
//! let a = align(&input, &options).unwrap();
//! let direct = camera.project(&(object_T_gripper * input.gripper_points[0])).unwrap();
//! assert!((a.goal_image_points[0] - direct).norm() < 1e-6);
//! assert!((a.intrinsics.unwrap().fx - 800.0).abs() < 1e-6);
//! ```

mod dlt;
mod models;

pub use dlt::{ImageNormaliser, ObjectNormaliser, dlt, dlt_svd};

use crate::ransac::{RansacOptions, RansacProblem, ransac};
use dlt::Normalised;
use geometry::{Intrinsics, Point2, Point3, Pose, ProjectiveBasis, ProjectiveCamera, ProjectiveError};
use models::{FocalOnly, Obs, Param, Pinhole, Projective, SquarePixels};
use nalgebra::{Matrix2, Matrix3, Matrix3x4, SMatrix, SVector, Vector2, Vector4};

/// Which camera `M · P` is estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CameraModel {
    /// The paper's general 3×4 projective camera (11 dof): Hartley-normalised DLT, refined.
    Projective,
    /// `K [R | t]` with square pixels and zero skew; focal length and principal point free (9 dof).
    SquarePixels,
    /// `K [R | t]` with square pixels, zero skew and the principal point at the image centre (7 dof).
    FocalOnly,
}

impl CameraModel {
    /// The model's name as written in JSON (`projective`, `square-pixels`, `focal-only`).
    pub fn name(&self) -> &'static str {
        match self {
            CameraModel::Projective => "projective",
            CameraModel::SquarePixels => "square-pixels",
            CameraModel::FocalOnly => "focal-only",
        }
    }

    /// Degrees of freedom of the camera.
    pub fn dof(&self) -> usize {
        match self {
            CameraModel::Projective => 11,
            CameraModel::SquarePixels => 9,
            CameraModel::FocalOnly => 7,
        }
    }

    /// All models, least constrained first.
    pub const ALL: [CameraModel; 3] =
        [CameraModel::Projective, CameraModel::SquarePixels, CameraModel::FocalOnly];
}

impl std::str::FromStr for CameraModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        CameraModel::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| {
            format!("unknown camera model `{s}` (expected projective, square-pixels or focal-only)")
        })
    }
}

/// What [`align`] needs: the object model, its image, the gripper marks and the grasp.
#[derive(Debug, Clone, PartialEq)]
pub struct AlignInput {
    /// Object points in the object frame, metres (`n ≥ 6`, not all coplanar).
    pub object_points: Vec<Point3>,
    /// Their images, pixels, in the same order; `None` = not seen (at least 6 must be seen).
    pub image_points: Vec<Option<Point2>>,
    /// The gripper's marks `B_j` in the gripper frame, metres.
    pub gripper_points: Vec<Point3>,
    /// The grasp `D = object_T_gripper` (gripper frame at the grasp, in the object frame).
    pub object_T_gripper: Pose,
    /// Image width and height, pixels (the image centre is `((w − 1)/2, (h − 1)/2)`).
    pub image_size: (u32, u32),
}

/// Settings of [`align`].
#[derive(Debug, Clone, PartialEq)]
pub struct AlignOptions {
    /// The camera model estimated. Default [`CameraModel::FocalOnly`]: the most accurate `s*` at every
    /// point count on the reference setup of docs/alignment.md, also with the true principal point 20 px off the image centre
    /// (see `docs/alignment.md`); an F-test warns when the data reject the centred principal point.
    pub model: CameraModel,
    /// Reject wrong correspondences with LO-MSAC (otherwise every seen point is used).
    pub robust: bool,
    /// Inlier threshold on the reprojection error, pixels.
    pub inlier_threshold_px: f64,
    /// RANSAC confidence of having drawn an all-inlier sample.
    pub confidence: f64,
    /// RANSAC sample cap.
    pub max_iterations: usize,
    /// RANSAC seed (results depend only on it).
    pub seed: u64,
    /// Warn when image noise is amplified more than this in the goal image (dimensionless, px per px).
    pub warn_noise_gain: f64,
    /// Use this projective basis instead of choosing the best-conditioned five object points.
    pub basis: Option<ProjectiveBasis>,
}

impl Default for AlignOptions {
    fn default() -> Self {
        Self {
            model: CameraModel::FocalOnly,
            robust: true,
            inlier_threshold_px: 3.0,
            confidence: 0.999,
            max_iterations: 1000,
            seed: 0,
            warn_noise_gain: 4.0,
            basis: None,
        }
    }
}

/// The result of [`align`].
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// The model that was estimated.
    pub model: CameraModel,
    /// The projective basis `P` (object homogeneous → projective coordinates).
    pub basis: ProjectiveBasis,
    /// `M` (3×4) acting on projective coordinates (the paper's eq. 2); `M · P = camera_matrix` exactly.
    pub projective_camera: Matrix3x4<f64>,
    /// `M · P` acting on object coordinates (metres → pixels), scaled so that its left 3×3 block has a
    /// positive determinant and its last row's first three entries have unit norm.
    pub camera_matrix: Matrix3x4<f64>,
    /// The intrinsics: recovered by the constrained models; for the projective model, the RQ
    /// decomposition of `camera_matrix` (with skew), when it is finite.
    pub intrinsics: Option<Intrinsics>,
    /// `camera_T_object` of the constrained models (from the refined `R`, `t`); for the projective model,
    /// that of the RQ decomposition.
    pub camera_T_object: Option<Pose>,
    /// Indices (into the input's object points) of the correspondences used, ascending.
    pub inliers: Vec<usize>,
    /// RMS over the inliers of the 2-D reprojection error, pixels.
    pub reprojection_rms_px: f64,
    /// Projective coordinates `B_j^p = P D B_j` of the gripper marks (unit norm).
    pub projective_gripper_points: Vec<Vector4<f64>>,
    /// The goal image `s*_j = M B_j^p`, pixels.
    pub goal_image_points: Vec<Point2>,
    /// Covariance of each goal point, pixels², propagated from the residual-estimated image noise.
    pub goal_covariances: Vec<Matrix2<f64>>,
    /// `sqrt(trace)` of each goal covariance: the RMS 2-D error to expect, pixels.
    pub goal_sigma_px: Vec<f64>,
    /// The largest noise gain over the marks: goal error per unit image noise (px per px).
    pub noise_gain: f64,
    /// Human-readable warnings (poorly constrained model, unreliable sigmas, many outliers).
    pub warnings: Vec<String>,
}

/// Why [`align`] failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AlignError {
    /// The object points do not give a projective basis.
    #[error("object_points: {0}")]
    Basis(#[from] ProjectiveError),
    /// `image_points` and `object_points` differ in length.
    #[error(
        "image_points has {image} entries but object_points has {object}; give one (or null) per object point"
    )]
    LengthMismatch {
        /// Number of object points.
        object: usize,
        /// Number of image entries.
        image: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("{field}[{index}] has a non-finite coordinate")]
    NotFinite {
        /// The input field.
        field: &'static str,
        /// Index in that field.
        index: usize,
    },
    /// The image size is zero.
    #[error("image_size must be positive, got {0}x{1}")]
    BadImageSize(u32, u32),
    /// Fewer than six object points are seen.
    #[error("only {got} object points are seen (non-null image_points), at least 6 are needed")]
    TooFewCorrespondences {
        /// How many are seen.
        got: usize,
    },
    /// The seen points do not determine a camera (coplanar or otherwise degenerate).
    #[error("the correspondences are degenerate for camera estimation: {0}")]
    Degenerate(&'static str),
    /// No camera is consistent with at least six correspondences.
    #[error("no camera agrees with at least 6 correspondences within {threshold_px} px")]
    NoConsensus {
        /// The inlier threshold, pixels.
        threshold_px: f64,
    },
    /// The refined camera is not usable (e.g. the object behind it).
    #[error("camera refinement failed: {0}")]
    RefinementFailed(&'static str),
    /// An option is out of range.
    #[error("invalid option: {0}")]
    BadOption(&'static str),
}

/// Smallest spread of the seen image points across their principal direction (px RMS): below it they lie
/// on one line (or one point) and determine no camera.
pub const MIN_IMAGE_SPREAD_PX: f64 = 1.0;

/// Refuses collinear (or coincident) image points: their scatter's smaller principal axis must be at
/// least [`MIN_IMAGE_SPREAD_PX`] RMS.
fn check_image_spread(img: &[Point2]) -> Result<(), AlignError> {
    let n = img.len() as f64;
    let c = img.iter().fold(Vector2::zeros(), |a, p| a + p.coords) / n;
    let cov = img.iter().fold(Matrix2::zeros(), |a, p| {
        let d = p.coords - c;
        a + d * d.transpose()
    }) / n;
    if cov.symmetric_eigenvalues().min().max(0.0).sqrt() < MIN_IMAGE_SPREAD_PX {
        return Err(AlignError::Degenerate("the seen image points are collinear (or coincide)"));
    }
    Ok(())
}

/// The DLT as a RANSAC problem on normalised correspondences.
struct DltProblem<'a> {
    x: &'a [Vector4<f64>],
    u: &'a [Vector2<f64>],
}

impl RansacProblem for DltProblem<'_> {
    type Model = Matrix3x4<f64>;
    fn num_data(&self) -> usize {
        self.x.len()
    }
    fn sample_size(&self) -> usize {
        6
    }
    fn fit_minimal(&self, sample: &[usize]) -> Option<Matrix3x4<f64>> {
        dlt::dlt_minimal(self.x, self.u, sample)
    }
    fn residual_sq(&self, m: &Matrix3x4<f64>, i: usize) -> f64 {
        dlt::residual_sq(m, &self.x[i], &self.u[i])
    }
    fn fit_nonminimal(&self, _m: &Matrix3x4<f64>, inliers: &[usize]) -> Option<Matrix3x4<f64>> {
        dlt::dlt_normalised(self.x, self.u, inliers)
    }
}

/// A refined camera of one of the models, on normalised coordinates.
#[derive(Debug, Clone, Copy)]
enum Fitted {
    Projective(Projective),
    SquarePixels(SquarePixels),
    FocalOnly(FocalOnly),
}

impl Fitted {
    fn camera(&self) -> Matrix3x4<f64> {
        match self {
            Fitted::Projective(p) => p.camera(),
            Fitted::SquarePixels(p) => p.camera(),
            Fitted::FocalOnly(p) => p.camera(),
        }
    }

    fn pinhole(&self) -> Option<Pinhole> {
        match self {
            Fitted::Projective(_) => None,
            Fitted::SquarePixels(p) => Some(p.0),
            Fitted::FocalOnly(p) => Some(p.0),
        }
    }

    fn cost(&self, obs: &Obs) -> f64 {
        match self {
            Fitted::Projective(p) => models::cost(p, obs),
            Fitted::SquarePixels(p) => models::cost(p, obs),
            Fitted::FocalOnly(p) => models::cost(p, obs),
        }
    }

    /// For each point: the projection, and `G (JᵀJ)⁻¹ Gᵀ` (normalised units² per unit noise variance).
    fn propagate(&self, obs: &Obs, points: &[Vector4<f64>]) -> Option<Vec<(Vector2<f64>, Matrix2<f64>)>> {
        fn go<const D: usize, P: Param<D>>(
            p: &P,
            obs: &Obs,
            points: &[Vector4<f64>],
            gauge: Option<&SVector<f64, D>>,
        ) -> Option<Vec<(Vector2<f64>, Matrix2<f64>)>> {
            let (jtj, _, _) = models::normal_equations(p, obs)?;
            // An unconstrained direction gives an unbounded covariance.
            let c = models::covariance_factor(&jtj, gauge).unwrap_or_else(|| SMatrix::identity() * 1e30);
            points
                .iter()
                .map(|x| {
                    let (q, g): (Vector2<f64>, SMatrix<f64, 2, D>) = p.project_jacobian(x)?;
                    Some((q, g * c * g.transpose()))
                })
                .collect()
        }
        match self {
            Fitted::Projective(p) => {
                let m = SVector::<f64, 12>::from_fn(|k, _| p.0[(k / 4, k % 4)]);
                go(p, obs, points, Some(&(m / m.norm())))
            }
            Fitted::SquarePixels(p) => go(p, obs, points, None),
            Fitted::FocalOnly(p) => go(p, obs, points, None),
        }
    }
}

/// Starts for the constrained models: the (refined-free) DLT camera decomposed, and scaled-orthographic
/// poses at a ladder of focal lengths.
fn focal_only_fit(obs: &Obs, c0: &Matrix3x4<f64>, centre: Vector2<f64>, ladder: &[f64]) -> Option<FocalOnly> {
    let mut starts = Vec::with_capacity(ladder.len() + 1);
    if let Some(p) = decomposed(c0) {
        starts.push(FocalOnly::new(Pinhole { cx: centre.x, cy: centre.y, ..p }));
    }
    for &f in ladder {
        if let Some((r, t)) = models::posit(obs, f, centre.x, centre.y) {
            starts.push(FocalOnly::new(Pinhole { f, cx: centre.x, cy: centre.y, r, t }));
        }
    }
    models::multi_start(&starts, obs).map(|fit| fit.param)
}

fn square_pixels_fit(
    obs: &Obs,
    c0: &Matrix3x4<f64>,
    centre: Vector2<f64>,
    ladder: &[f64],
) -> Option<SquarePixels> {
    let mut starts = Vec::with_capacity(2);
    if let Some(p) = decomposed(c0) {
        starts.push(SquarePixels::new(p));
    }
    if let Some(p) = focal_only_fit(obs, c0, centre, ladder) {
        starts.push(SquarePixels::new(p.0));
    }
    models::multi_start(&starts, obs).map(|fit| fit.param)
}

/// A square-pixel start from the RQ decomposition of a camera (mean focal length, skew dropped).
fn decomposed(c: &Matrix3x4<f64>) -> Option<Pinhole> {
    let parts = ProjectiveCamera { matrix: *c }.decompose().ok()?;
    let k = parts.k;
    let f = 0.5 * (k[(0, 0)] + k[(1, 1)]);
    (f > 0.0 && f.is_finite()).then_some(Pinhole {
        f,
        cx: k[(0, 2)],
        cy: k[(1, 2)],
        r: parts.rotation,
        t: parts.translation,
    })
}

fn refine(
    model: CameraModel,
    obs: &Obs,
    c0: &Matrix3x4<f64>,
    centre: Vector2<f64>,
    ladder: &[f64],
) -> Option<Fitted> {
    match model {
        CameraModel::Projective => {
            let start = Projective(c0 / c0.norm());
            models::levenberg_marquardt(start, obs, 100).map(|f| Fitted::Projective(f.param))
        }
        CameraModel::SquarePixels => square_pixels_fit(obs, c0, centre, ladder).map(Fitted::SquarePixels),
        CameraModel::FocalOnly => focal_only_fit(obs, c0, centre, ladder).map(Fitted::FocalOnly),
    }
}

/// Re-run the local refinement (single start) of an already fitted model on a new inlier set.
fn polish(fitted: &Fitted, obs: &Obs) -> Option<Fitted> {
    Some(match fitted {
        Fitted::Projective(p) => Fitted::Projective(models::levenberg_marquardt(*p, obs, 100)?.param),
        Fitted::SquarePixels(p) => Fitted::SquarePixels(models::levenberg_marquardt(*p, obs, 100)?.param),
        Fitted::FocalOnly(p) => Fitted::FocalOnly(models::levenberg_marquardt(*p, obs, 100)?.param),
    })
}

fn check_finite2(points: &[Option<Point2>]) -> Result<(), AlignError> {
    match points.iter().position(|p| p.is_some_and(|p| !(p.x.is_finite() && p.y.is_finite()))) {
        Some(index) => Err(AlignError::NotFinite { field: "image_points", index }),
        None => Ok(()),
    }
}

fn check_finite3(field: &'static str, points: &[Point3]) -> Result<(), AlignError> {
    match points.iter().position(|p| !p.coords.iter().all(|v| v.is_finite())) {
        Some(index) => Err(AlignError::NotFinite { field, index }),
        None => Ok(()),
    }
}

/// Refuses options and inputs that [`align`] cannot use (sizes, ranges, lengths, non-finite coordinates).
fn check_input(input: &AlignInput, options: &AlignOptions) -> Result<(), AlignError> {
    let (w, h) = input.image_size;
    if w == 0 || h == 0 {
        return Err(AlignError::BadImageSize(w, h));
    }
    if !(options.inlier_threshold_px > 0.0 && options.inlier_threshold_px.is_finite()) {
        return Err(AlignError::BadOption("inlier_threshold_px must be positive"));
    }
    if !(options.confidence > 0.0 && options.confidence < 1.0) {
        return Err(AlignError::BadOption("confidence must be in (0, 1)"));
    }
    let n = input.object_points.len();
    if input.image_points.len() != n {
        return Err(AlignError::LengthMismatch { object: n, image: input.image_points.len() });
    }
    check_finite3("object_points", &input.object_points)?;
    check_finite2(&input.image_points)?;
    check_finite3("gripper_points", &input.gripper_points)
}

/// The seen correspondences (indices into the input), normalised; refuses fewer than six, coplanar object
/// points and collinear image points.
fn seen_correspondences(input: &AlignInput) -> Result<(Vec<usize>, Normalised), AlignError> {
    let n = input.object_points.len();
    let seen: Vec<usize> = (0..n).filter(|&i| input.image_points[i].is_some()).collect();
    if seen.len() < 6 {
        return Err(AlignError::TooFewCorrespondences { got: seen.len() });
    }
    let obj: Vec<Point3> = seen.iter().map(|&i| input.object_points[i]).collect();
    let img: Vec<Point2> = seen.iter().filter_map(|&i| input.image_points[i]).collect();
    let nz = Normalised::new(&obj, &img);
    // Coplanar seen points leave the camera undetermined.
    let cov = nz.x.iter().fold(Matrix3::zeros(), |a, x| a + x.xyz() * x.xyz().transpose());
    let eig = cov.symmetric_eigenvalues();
    if eig.min() < 1e-9 * eig.max() {
        return Err(AlignError::Degenerate("the seen object points are coplanar"));
    }
    check_image_spread(&img)?;
    Ok((seen, nz))
}

/// The initial camera on normalised coordinates and its inliers: LO-MSAC over the minimal DLT when robust
/// (and more than six points), else the DLT on every point.
fn initial_camera(
    nz: &Normalised,
    options: &AlignOptions,
    threshold: f64,
) -> Result<(Matrix3x4<f64>, Vec<usize>), AlignError> {
    let all: Vec<usize> = (0..nz.x.len()).collect();
    if options.robust && nz.x.len() > 6 {
        let problem = DltProblem { x: &nz.x, u: &nz.u };
        let ropts = RansacOptions {
            threshold,
            confidence: options.confidence,
            max_iterations: options.max_iterations,
            min_iterations: 10,
            lo_steps: 4,
            seed: options.seed,
        };
        let r = ransac(&problem, &ropts).ok_or(AlignError::Degenerate(
            "no 6 of the correspondences determine a camera (image points coincident or collinear?)",
        ))?;
        if r.inliers.len() < 6 {
            return Err(AlignError::NoConsensus { threshold_px: options.inlier_threshold_px });
        }
        let m = dlt::dlt_normalised(&nz.x, &nz.u, &r.inliers).unwrap_or(r.model);
        Ok((m, r.inliers))
    } else {
        let m = dlt::dlt_normalised(&nz.x, &nz.u, &all)
            .ok_or(AlignError::Degenerate("the DLT has no solution"))?;
        Ok((m, all))
    }
}

/// Re-classifies every point with the refined camera and refines again while the inlier set changes (at
/// most three rounds).
fn reclassify(
    nz: &Normalised,
    threshold: f64,
    fitted: &mut Fitted,
    inl: &mut Vec<usize>,
) -> Result<(), AlignError> {
    for _ in 0..3 {
        let cam = fitted.camera();
        let next: Vec<usize> = (0..nz.x.len())
            .filter(|&i| dlt::residual_sq(&cam, &nz.x[i], &nz.u[i]) < threshold * threshold)
            .collect();
        if next == *inl || next.len() < 6 {
            break;
        }
        *inl = next;
        let obs = Obs { x: &nz.x, u: &nz.u, idx: inl };
        *fitted = polish(fitted, &obs)
            .ok_or(AlignError::RefinementFailed("refinement on the new inliers failed"))?;
    }
    Ok(())
}

/// Re-inclusion: a rejected point within 3 thresholds may be an inlier that the model, fitted without it,
/// predicts poorly (high leverage, e.g. the 11-dof model with few points). Accepts it when the model
/// refitted with it explains it and every other inlier within the threshold; repeats until none is accepted.
fn reinclude(nz: &Normalised, threshold: f64, fitted: &mut Fitted, inl: &mut Vec<usize>) {
    let t2 = threshold * threshold;
    loop {
        let cam = fitted.camera();
        let mut cands: Vec<(f64, usize)> = (0..nz.x.len())
            .filter(|i| !inl.contains(i))
            .map(|i| (dlt::residual_sq(&cam, &nz.x[i], &nz.u[i]), i))
            .filter(|(r2, _)| *r2 < 9.0 * t2)
            .collect();
        cands.sort_by(|a, b| a.0.total_cmp(&b.0));
        let accepted = cands.iter().find_map(|&(_, c)| {
            let mut trial = inl.clone();
            trial.push(c);
            trial.sort_unstable();
            let obs = Obs { x: &nz.x, u: &nz.u, idx: &trial };
            let f2 = polish(fitted, &obs)?;
            let cam2 = f2.camera();
            trial.iter().all(|&i| dlt::residual_sq(&cam2, &nz.x[i], &nz.u[i]) < t2).then_some((f2, trial))
        });
        match accepted {
            Some((f2, trial)) => {
                *fitted = f2;
                *inl = trial;
            }
            None => break,
        }
    }
}

/// The goal image `s*_j = M · (P D B_j)` with its covariances (from the model's parameter covariance and
/// the residual-estimated noise `sigma2_px`, pixels²).
struct Goal {
    projective_gripper_points: Vec<Vector4<f64>>,
    goal_image_points: Vec<Point2>,
    goal_covariances: Vec<Matrix2<f64>>,
    goal_sigma_px: Vec<f64>,
    noise_gain: f64,
}

fn goal_image(
    input: &AlignInput,
    basis: &ProjectiveBasis,
    projective_camera: &Matrix3x4<f64>,
    nz: &Normalised,
    fitted: &Fitted,
    obs: &Obs,
    sigma2_px: f64,
) -> Result<Goal, AlignError> {
    let marks: Vec<Point3> = input.gripper_points.iter().map(|b| input.object_T_gripper * b).collect();
    let projective_gripper_points: Vec<Vector4<f64>> = marks.iter().map(|m| basis.coordinates(m)).collect();
    let goal_image_points: Vec<Point2> = projective_gripper_points
        .iter()
        .map(|xp| {
            let p = projective_camera * xp;
            Point2::new(p.x / p.z, p.y / p.z)
        })
        .collect();
    let marks_n: Vec<Vector4<f64>> = marks.iter().map(|m| nz.object.apply(m)).collect();
    let prop = fitted
        .propagate(obs, &marks_n)
        .ok_or(AlignError::RefinementFailed("a gripper mark is behind the recovered camera"))?;
    let goal_covariances: Vec<Matrix2<f64>> = prop.iter().map(|(_, g)| g * sigma2_px).collect();
    let goal_sigma_px: Vec<f64> = goal_covariances.iter().map(|c| c.trace().max(0.0).sqrt()).collect();
    let noise_gain = prop.iter().map(|(_, g)| g.trace().max(0.0).sqrt()).fold(0.0, f64::max);
    Ok(Goal { projective_gripper_points, goal_image_points, goal_covariances, goal_sigma_px, noise_gain })
}

/// The intrinsics and `camera_T_object`, in pixels and object metres: the constrained models' own `K`,
/// `R`, `t`; for the projective model the RQ decomposition of `camera_matrix` (none when it fails).
fn intrinsics_and_pose(
    fitted: &Fitted,
    nz: &Normalised,
    camera_matrix: &Matrix3x4<f64>,
    (w, h): (u32, u32),
) -> (Option<Intrinsics>, Option<Pose>) {
    let s_img = nz.image.scale;
    match fitted.pinhole() {
        Some(p) => {
            let f = p.f / s_img;
            let cx = p.cx / s_img + nz.image.centre.x;
            let cy = p.cy / s_img + nz.image.centre.y;
            let k = Intrinsics::new(f, f, cx, cy, w, h);
            // Object normalisation: X̄ = s (X − c) ⇒ R X̄ + t̄ = s (R X + (t̄/s − R c)).
            let so = nz.object.scale;
            let t = p.t / so - p.r * nz.object.centre.coords;
            (Some(k), Some(geometry::se3::pose_from_parts(&p.r, &t)))
        }
        None => match (ProjectiveCamera { matrix: *camera_matrix }).decompose() {
            Ok(parts) => (
                Some(Intrinsics::from_matrix(&parts.k, w, h)),
                Some(geometry::se3::pose_from_parts(&parts.rotation, &parts.translation)),
            ),
            Err(_) => (None, None),
        },
    }
}

/// What the fit says about its own reliability, for [`Alignment::warnings`].
struct FitQuality {
    cost_n: f64,
    s_img: f64,
    noise_gain: f64,
    redundancy: isize,
    inliers: usize,
    seen: usize,
}

/// The human-readable warnings: a rejected centred principal point, a poorly constrained model, too few
/// residual degrees of freedom, a majority of rejected correspondences.
fn warnings(
    fitted: &Fitted,
    obs: &Obs,
    nz: &Normalised,
    q: &FitQuality,
    options: &AlignOptions,
) -> Vec<String> {
    let mut warnings = Vec::new();
    if let Fitted::FocalOnly(fo) = fitted
        && let Some(w) = principal_point_test(fo, obs, q.cost_n, q.s_img, &nz.image)
    {
        warnings.push(w);
    }
    if q.noise_gain > options.warn_noise_gain {
        warnings.push(format!(
            "model `{}` is poorly constrained by these {} points: image noise is amplified up to {:.1}x in the goal \
             image; use more points, spread in depth, or a more constrained model",
            options.model.name(),
            q.inliers,
            q.noise_gain
        ));
    }
    if q.redundancy < 4 {
        warnings.push(format!(
            "only {} residual degrees of freedom ({} points, {} parameters): goal_sigma_px, estimated from the \
             residuals, is unreliable",
            q.redundancy.max(0),
            q.inliers,
            options.model.dof()
        ));
    }
    if options.robust && q.inliers < q.seen {
        let out = q.seen - q.inliers;
        if 2 * out > q.seen {
            warnings.push(format!("{out} of {} correspondences were rejected as wrong", q.seen));
        }
    }
    warnings
}

/// Estimates `M` and the goal image of the gripper marks (see the module doc). One call does it all; with
/// true correspondences and `robust: false` it is the simulator's `s*` and `K` guess.
pub fn align(input: &AlignInput, options: &AlignOptions) -> Result<Alignment, AlignError> {
    check_input(input, options)?;
    let (w, h) = input.image_size;
    let basis = match options.basis {
        Some(b) => b,
        None => ProjectiveBasis::choose(&input.object_points)?,
    };
    let (seen, nz) = seen_correspondences(input)?;
    let s_img = nz.image.scale;
    let threshold = options.inlier_threshold_px * s_img;
    let (c0, mut inl) = initial_camera(&nz, options, threshold)?;

    // Principal point (image centre) and a ladder of focal lengths for the starts, in normalised units.
    let (ucx, ucy) = geometry::camera::image_centre(w, h);
    let centre = nz.image.apply(&Point2::new(ucx, ucy));
    let size = w.max(h) as f64;
    let ladder: Vec<f64> = [0.5, 0.8, 1.25, 2.0, 3.2].iter().map(|k| k * size * s_img).collect();
    let mut fitted = refine(options.model, &Obs { x: &nz.x, u: &nz.u, idx: &inl }, &c0, centre, &ladder)
        .ok_or(AlignError::RefinementFailed("no start of the model converged with the object in front"))?;
    if options.robust {
        reclassify(&nz, threshold, &mut fitted, &mut inl)?;
        reinclude(&nz, threshold, &mut fitted, &mut inl);
    }
    let obs = Obs { x: &nz.x, u: &nz.u, idx: &inl };
    let cost_n = fitted.cost(&obs);
    if !cost_n.is_finite() {
        return Err(AlignError::RefinementFailed("an inlier projects to infinity"));
    }

    // Back to object metres → pixels.
    let camera_matrix = ProjectiveCamera { matrix: nz.denormalise(&fitted.camera()) }.normalized().matrix;
    let projective_camera = camera_matrix * basis.inverse();
    let redundancy = 2 * inl.len() as isize - options.model.dof() as isize;
    let sigma2_px = if redundancy > 0 { cost_n / (s_img * s_img) / redundancy as f64 } else { f64::NAN };
    let goal = goal_image(input, &basis, &projective_camera, &nz, &fitted, &obs, sigma2_px)?;
    let (intrinsics, camera_T_object) = intrinsics_and_pose(&fitted, &nz, &camera_matrix, (w, h));
    let quality = FitQuality {
        cost_n,
        s_img,
        noise_gain: goal.noise_gain,
        redundancy,
        inliers: inl.len(),
        seen: seen.len(),
    };
    let warnings = warnings(&fitted, &obs, &nz, &quality, options);
    if !goal.goal_image_points.iter().all(|p| p.x.is_finite() && p.y.is_finite()) {
        return Err(AlignError::RefinementFailed("a gripper mark projects to infinity"));
    }

    Ok(Alignment {
        model: options.model,
        basis,
        projective_camera,
        camera_matrix,
        intrinsics,
        camera_T_object,
        inliers: inl.iter().map(|&i| seen[i]).collect(),
        reprojection_rms_px: (cost_n / inl.len() as f64).sqrt() / s_img,
        projective_gripper_points: goal.projective_gripper_points,
        goal_image_points: goal.goal_image_points,
        goal_covariances: goal.goal_covariances,
        goal_sigma_px: goal.goal_sigma_px,
        noise_gain: goal.noise_gain,
        warnings,
    })
}

/// Upper 0.1% points of the F(2, r) distribution, by residual degrees of freedom `r` (a table lookup at
/// the largest tabulated `r` not above the actual one, which is conservative).
const F2_999: [(usize, f64); 16] = [
    (1, 1998.5),
    (2, 999.0),
    (3, 148.5),
    (4, 61.25),
    (5, 37.12),
    (6, 27.0),
    (7, 21.69),
    (8, 18.49),
    (9, 16.39),
    (10, 14.91),
    (12, 12.97),
    (15, 11.34),
    (20, 9.95),
    (30, 8.77),
    (60, 7.77),
    (120, 7.32),
];

/// For the focal-only model: an F-test (0.1% false alarms) of the principal point at the image centre
/// against a free one (square-pixels refined from the focal-only solution). A warning when rejected.
fn principal_point_test(
    fo: &FocalOnly,
    obs: &Obs,
    cost_fo: f64,
    s_img: f64,
    image: &ImageNormaliser,
) -> Option<String> {
    let r = (2 * obs.idx.len()).checked_sub(9).filter(|&r| r > 0)?;
    let sq = models::levenberg_marquardt(SquarePixels::new(fo.0), obs, 50)?;
    if !(sq.cost > 0.0 && sq.cost < cost_fo) {
        return None;
    }
    let f = ((cost_fo - sq.cost) / 2.0) / (sq.cost / r as f64);
    let crit = F2_999.iter().rev().find(|(k, _)| *k <= r).map(|x| x.1).unwrap_or(F2_999[0].1);
    (f > crit).then(|| {
        let (cx, cy) = (sq.param.0.cx / s_img + image.centre.x, sq.param.0.cy / s_img + image.centre.y);
        let (dx, dy) = (sq.param.0.cx - fo.0.cx, sq.param.0.cy - fo.0.cy);
        format!(
            "the data reject a principal point at the image centre (F = {f:.1} > {crit:.1}): it looks like ({cx:.1}, {cy:.1}), ({:.1}, {:.1}) px off; consider model `square-pixels`",
            dx / s_img,
            dy / s_img
        )
    })
}

/// Convenience for the simulator: `align` with every point seen and no outlier rejection.
pub fn align_exact(
    object_points: &[Point3],
    image_points: &[Point2],
    gripper_points: &[Point3],
    object_T_gripper: &Pose,
    image_size: (u32, u32),
    model: CameraModel,
) -> Result<Alignment, AlignError> {
    let input = AlignInput {
        object_points: object_points.to_vec(),
        image_points: image_points.iter().map(|p| Some(*p)).collect(),
        gripper_points: gripper_points.to_vec(),
        object_T_gripper: *object_T_gripper,
        image_size,
    };
    align(&input, &AlignOptions { model, robust: false, ..AlignOptions::default() })
}

pub mod scene;

#[cfg(test)]
mod tests;
