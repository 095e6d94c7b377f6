//! Pose of a rigid body from n ≥ 4 point correspondences with a calibrated camera: `camera_T_model` from model
//! points (metres, model frame) and their pixels.
//!
//! - [`estimate`]: from scratch. Iterative paraperspective (the paper's ref. \[10\], default) or iterative weak
//!   perspective (POSIT) for non-coplanar points, coplanar POSIT with both branches for flat point sets, then
//!   Levenberg–Marquardt on pixel reprojection error, and the pose covariance from the final Jacobian.
//! - [`track`]: the servo loop's hot path. Warm-started from the previous frame's pose, fixed-size and
//!   allocation-free; falls back to [`estimate`]'s solvers when the refinement diverges.
//!
//! The method and its measured accuracy and speed: `docs/pose.md`. Perturbations and covariances are in the
//! model (body) frame: `camera_T_model ← camera_T_model · exp(δ)`, `δ = (v, ω)` (metres, radians).

mod init;
mod p3p;
mod refine;
mod robust;
mod warm;

pub(crate) use refine::point_jacobian;
pub use robust::{RobustOptions, RobustSolution};

use geometry::{CameraError, Intrinsics, Point2, Point3, Pose};
use init::{Approximation, ModelShape};
use refine::{Refined, RigidPose};

/// A 6×6 matrix (pose covariances, ordered `(v, ω)`: metres², radians²).
pub type Matrix6 = geometry::Mat6;

/// The starting method of [`estimate`] for non-coplanar points (coplanar sets always use coplanar POSIT).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PoseMethod {
    /// Iterative paraperspective (Horaud, Christy, Dornaika 1997; the paper's ref. \[10\]).
    #[default]
    Paraperspective,
    /// Iterative weak perspective, POSIT (DeMenthon, Davis 1995).
    Posit,
}

/// Options of [`estimate`] and [`track_with_options`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseOptions {
    /// Starting method for non-coplanar points.
    pub method: PoseMethod,
    /// Maximum iterations of the paraperspective / POSIT loop.
    pub max_init_iterations: usize,
    /// The loop stops when the perspective corrections `εᵢ` change by less than this (dimensionless).
    pub init_tolerance: f64,
    /// With [`Self::refine`], the non-coplanar loop stops already at this change: Levenberg–Marquardt finishes
    /// the job faster than more iterations would (measured: docs/pose.md). The coplanar loop keeps
    /// `init_tolerance`, its branches need it.
    pub refined_init_tolerance: f64,
    /// Refine on pixel reprojection error (Levenberg–Marquardt); without it the result is the raw iteration.
    pub refine: bool,
    /// Maximum Levenberg–Marquardt iterations.
    pub max_refine_iterations: usize,
    /// The refinement stops after a Gauss–Newton step smaller than this (`|ω| + |v| / distance`, radians):
    /// convergence is quadratic on exact data, so the remaining error is of the order of its square.
    pub step_tolerance: f64,
    /// The same for [`track`]'s warm-started refinement while it converges fast (each step at least ten times
    /// smaller than the one before; otherwise `step_tolerance` applies). Looser by default (1e-3): the last
    /// step is taken without re-forming the normal equations once it is below this, which saves one of three
    /// Gauss–Newton evaluations per frame; the error left is below 1e-6 (radians, and relative in translation) on exact
    /// data, three to four orders below the error that 0.5 px image noise causes (docs/pose.md). Set it to
    /// `step_tolerance` (1e-6) for the estimator's exactness (1e-9 and better).
    pub track_step_tolerance: f64,
    /// [`track`]: after the last, small step take the Gauss–Newton model's cost, `‖r + Jδ‖²`, instead of
    /// evaluating the reprojection once more (only the depths of the points are computed there, to keep them in front). The
    /// pose is the same; the reported cost differs by the model's error, of the order of `‖r‖ ‖J′‖ ‖δ‖²`
    /// (measured below 1e-5 px RMS at 0.5 px noise, docs/pose.md). Off by default; the servo's tracker
    /// turns it on (it uses the cost only for the restart test).
    pub track_predicted_cost: bool,
    /// A refined solution with a larger RMS reprojection error (pixels) is treated as a failed start: other
    /// starts are tried, and [`track`] restarts from scratch.
    pub fallback_rms_px: f64,
    /// A second solution (the other coplanar branch, or another start's minimum) is returned in
    /// [`PoseSolution::alternatives`] when its RMS error exceeds the best one's by at most this (pixels).
    pub ambiguity_rms_px: f64,
    /// Point sets flatter than this (thinnest / widest extent, about `√(e₃/e₁)` of the scatter) use coplanar
    /// POSIT.
    pub coplanar_threshold: f64,
    /// The image noise (pixels, one standard deviation per coordinate) for the covariance; `None` estimates it
    /// from the residuals, `σ² = Σr² / (2n − 6)`.
    pub pixel_sigma: Option<f64>,
}

impl Default for PoseOptions {
    fn default() -> Self {
        Self {
            method: PoseMethod::Paraperspective,
            max_init_iterations: 30,
            init_tolerance: 1e-6,
            refined_init_tolerance: 1e-2,
            refine: true,
            max_refine_iterations: 30,
            step_tolerance: 1e-6,
            track_step_tolerance: 1e-3,
            track_predicted_cost: false,
            fallback_rms_px: 2.0,
            ambiguity_rms_px: 1.0,
            coplanar_threshold: 0.05,
            pixel_sigma: None,
        }
    }
}

/// Another pose that explains the image almost as well (the second coplanar branch).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseAlternative {
    /// Maps model coordinates into the camera frame (metres).
    pub camera_T_model: Pose,
    /// RMS pixel distance between the observed and reprojected points.
    pub reprojection_rms_px: f64,
}

/// The result of [`estimate`].
#[derive(Debug, Clone, PartialEq)]
pub struct PoseSolution {
    /// Maps model coordinates into the camera frame (metres).
    pub camera_T_model: Pose,
    /// RMS pixel distance between the observed and reprojected points (over points, `√(Σ|rᵢ|² / n)`).
    pub reprojection_rms_px: f64,
    /// Iterations: of the starting method plus of the refinement.
    pub iterations: usize,
    /// Covariance of the body perturbation `δ = (v, ω)` (metres², radians²), `σ² (JᵀJ)⁻¹` at the solution.
    pub covariance: Matrix6,
    /// Other poses within [`PoseOptions::ambiguity_rms_px`] of the best, best first (coplanar ambiguity).
    pub alternatives: Vec<PoseAlternative>,
}

/// The result of [`track`]: fixed-size, no heap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedPose {
    /// Maps model coordinates into the camera frame (metres).
    pub camera_T_model: Pose,
    /// RMS pixel distance between the observed and reprojected points.
    pub reprojection_rms_px: f64,
    /// Refinement iterations (plus the starting method's when restarted).
    pub iterations: usize,
    /// Whether the warm start diverged and the pose was computed from scratch.
    pub restarted: bool,
    /// The Gauss–Newton normal matrix `J_cᵀJ_c` at the solution for the perturbation in the *camera* frame,
    /// `camera_T_model ← exp(δ_c)·camera_T_model` (px² per unit of `δ_c`²; cheaper to form than the body one).
    pub normal_matrix: Matrix6,
    /// Sum of squared pixel residuals (px²).
    pub residual_sum_squares: f64,
    /// Number of points.
    pub points: usize,
}

impl TrackedPose {
    /// Covariance of the body perturbation `δ = (v, ω)` (metres², radians²) for image noise `pixel_sigma`
    /// (pixels), or the noise estimated from the residuals when `None`.
    pub fn covariance(&self, pixel_sigma: Option<f64>) -> Matrix6 {
        let pose = RigidPose::from_pose(&self.camera_T_model);
        covariance(&self.normal_matrix, &pose, self.residual_sum_squares, self.points, pixel_sigma)
    }
}

/// Why no pose could be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// Fewer than 4 correspondences.
    #[error("{got} point correspondences given, at least {need} are needed")]
    TooFewPoints {
        /// Number given.
        got: usize,
        /// Number needed.
        need: usize,
    },
    /// The model and image point lists differ in length.
    #[error("{model} model points but {image} image points; give one image point per model point")]
    LengthMismatch {
        /// Model points.
        model: usize,
        /// Image points.
        image: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("{what} {index} has a non-finite coordinate")]
    NotFinite {
        /// `"model point"`, `"image point"` or `"previous pose"`.
        what: &'static str,
        /// Index of the offending point.
        index: usize,
    },
    /// The intrinsics are invalid.
    #[error("invalid intrinsics: {0}")]
    Intrinsics(#[from] CameraError),
    /// The model points are coincident or collinear: the pose is not determined.
    #[error("the model points are coincident or collinear; use at least 4 points not on one line")]
    DegenerateModel,
    /// The image points are coincident or collinear while the model points are not (a view along the model's
    /// plane, or wrong correspondences).
    #[error("the image points are coincident or collinear; the view is degenerate")]
    DegenerateImage,
    /// Every solution puts a model point on or behind the camera.
    #[error("no solution has all the model points in front of the camera")]
    BehindCamera,
    /// The robust estimator found too few correspondences that agree on one pose.
    #[error("only {found} correspondences agree on one pose, at least {need} are needed")]
    TooFewInliers {
        /// Inliers found.
        found: usize,
        /// Inliers needed.
        need: usize,
    },
    /// The iterations did not reach a pose that explains the image.
    #[error("no convergence: the best pose found reprojects with {rms_px:.3} px RMS")]
    NoConvergence {
        /// RMS reprojection error of the best pose found (pixels), infinite if none.
        rms_px: f64,
    },
}

/// The body-frame covariance `σ² (JᵀJ)⁻¹` from the camera-frame normal matrix at `pose`; `σ²` given or
/// `Σr² / (2n − 6)`; infinite entries when `JᵀJ` is singular.
fn covariance(
    normal_camera: &Matrix6,
    pose: &RigidPose,
    sse: f64,
    n: usize,
    pixel_sigma: Option<f64>,
) -> Matrix6 {
    let normal = &refine::to_body(normal_camera, pose);
    let sigma2 = match pixel_sigma {
        Some(s) => s * s,
        None => sse / ((2 * n).saturating_sub(6).max(1)) as f64,
    };
    match crate::linalg::Ldlt6::with_relative_pivot(normal, refine::PIVOT_FLOOR) {
        Some(f) => f.inverse() * sigma2,
        None => Matrix6::from_element(f64::INFINITY),
    }
}

/// Checks sizes, finiteness and intrinsics.
fn validate(k: &Intrinsics, model: &[Point3], image: &[Point2]) -> Result<(), PoseError> {
    k.validate()?;
    if model.len() != image.len() {
        return Err(PoseError::LengthMismatch { model: model.len(), image: image.len() });
    }
    if model.len() < 4 {
        return Err(PoseError::TooFewPoints { got: model.len(), need: 4 });
    }
    if let Some(i) = model.iter().position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite())) {
        return Err(PoseError::NotFinite { what: "model point", index: i });
    }
    if let Some(i) = image.iter().position(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return Err(PoseError::NotFinite { what: "image point", index: i });
    }
    Ok(())
}

/// Whether image points are (nearly) collinear or coincident, relative to their spread.
fn image_degenerate(image: &[Point2]) -> bool {
    let (_, [sxx, sxy, syy]) = geometry::scatter::scatter(image);
    let tr = sxx + syy;
    let det = sxx * syy - sxy * sxy;
    // Smallest / largest eigenvalue ≈ det / tr².
    tr.is_nan() || tr <= 0.0 || det <= 1e-12 * tr * tr
}

/// A solution candidate: a refined pose and the starting method's iterations (kept small: the normal matrix
/// is recomputed for the chosen one only).
#[derive(Debug, Clone, Copy)]
struct Candidate {
    refined: Lite,
    init_iterations: usize,
}

/// A refinement's outcome without its normal matrix.
#[derive(Debug, Clone, Copy)]
struct Lite {
    pose: RigidPose,
    sse: f64,
    iterations: usize,
    converged: bool,
}

impl Lite {
    fn of(r: &Refined) -> Self {
        Self { pose: r.pose, sse: r.sse, iterations: r.iterations, converged: r.converged }
    }
}

/// The normal matrix `JᵀJ` at a candidate's pose (zero-filled if it cannot be evaluated).
fn normal_at(k: &Intrinsics, model: &[Point3], image: &[Point2], c: &Lite) -> Matrix6 {
    refine::normal_equations(k, model, image, &c.pose).map_or(Matrix6::from_element(f64::NAN), |(h, _, _)| h)
}

/// At most this many candidates are kept (two coplanar branches plus fallback starts).
const MAX_CANDIDATES: usize = 8;

/// A fixed-capacity list of candidates, sorted by cost on demand.
#[derive(Debug, Clone, Copy)]
struct Candidates {
    items: [Option<Candidate>; MAX_CANDIDATES],
    len: usize,
    /// Whether some start was rejected because it put points behind the camera.
    behind: bool,
}

impl Candidates {
    fn new() -> Self {
        Self { items: [None; MAX_CANDIDATES], len: 0, behind: false }
    }

    fn push(&mut self, c: Candidate) {
        if self.len < MAX_CANDIDATES {
            self.items[self.len] = Some(c);
            self.len += 1;
        } else if let Some(worst) =
            self.items.iter_mut().flatten().max_by(|a, b| a.refined.sse.total_cmp(&b.refined.sse))
            && c.refined.sse < worst.refined.sse
        {
            *worst = c;
        }
    }

    fn best(&self) -> Option<Candidate> {
        self.items[..self.len]
            .iter()
            .flatten()
            .min_by(|a, b| a.refined.sse.total_cmp(&b.refined.sse))
            .copied()
    }

    fn iter(&self) -> impl Iterator<Item = &Candidate> {
        self.items[..self.len].iter().flatten()
    }
}

/// RMS over points of a sum of squared residuals.
#[inline]
fn rms(sse: f64, n: usize) -> f64 {
    (sse / n as f64).sqrt()
}

/// Refines (or only evaluates, without refinement) a start and records it.
fn add_start(
    k: &Intrinsics,
    model: &[Point3],
    image: &[Point2],
    start: &RigidPose,
    init_iterations: usize,
    options: &PoseOptions,
    out: &mut Candidates,
) {
    let refined = if options.refine {
        refine::refine(k, model, image, start, options.max_refine_iterations, options.step_tolerance, 0.0)
    } else {
        refine::normal_equations(k, model, image, start).map(|(normal, _, sse)| Refined {
            pose: *start,
            sse,
            normal,
            iterations: 0,
            converged: true,
        })
    };
    match refined {
        Some(refined) => out.push(Candidate { refined: Lite::of(&refined), init_iterations }),
        None => out.behind = true,
    }
}

/// All solution candidates from scratch (no heap).
fn solve_candidates(
    k: &Intrinsics,
    model: &[Point3],
    image: &[Point2],
    options: &PoseOptions,
) -> Result<Candidates, PoseError> {
    let shape: ModelShape = init::model_shape(model);
    if shape.linearity < 1e-7 {
        return Err(PoseError::DegenerateModel);
    }
    if image_degenerate(image) {
        return Err(PoseError::DegenerateImage);
    }
    let mut out = Candidates::new();
    let it = options.max_init_iterations;
    let tol = options.init_tolerance;
    let tol_nc = if options.refine { options.refined_init_tolerance.max(tol) } else { tol };
    match shape.s_inv {
        Some(s_inv) if shape.flatness >= options.coplanar_threshold => {
            let approx = match options.method {
                PoseMethod::Paraperspective => Approximation::Paraperspective,
                PoseMethod::Posit => Approximation::WeakPerspective,
            };
            if let Some((start, n)) = init::non_coplanar(approx, k, model, image, &s_inv, it, tol_nc) {
                add_start(k, model, image, &start, n, options, &mut out);
            }
            let good = out.best().is_some_and(|c| rms(c.refined.sse, model.len()) <= options.fallback_rms_px);
            if !good {
                // The other approximation as a second start.
                let other = match approx {
                    Approximation::Paraperspective => Approximation::WeakPerspective,
                    Approximation::WeakPerspective => Approximation::Paraperspective,
                };
                if let Some((start, n)) = init::non_coplanar(other, k, model, image, &s_inv, it, tol_nc) {
                    add_start(k, model, image, &start, n, options, &mut out);
                }
            }
        }
        _ => {
            // Both converged branches and their first-iteration poses: the iterations of the two branches
            // can drift into the same minimum, and skipping the first-iteration starts when they do not
            // measurably lost the true pose in 4 of 20,000 noise-free cases.
            for (start, n) in init::coplanar(k, model, image, &shape, it, tol).iter().flatten() {
                add_start(k, model, image, start, *n, options, &mut out);
            }
        }
    }
    // Nearly (not exactly) coplanar points, on the coplanar path: the plane's starts ignore the small relief, and a wrong minimum
    // can fit within the fallback threshold (a square with one corner raised 1.5 cm lost the noise-free pose
    // in some views): add the P3P starts, whose minima include the true one.
    let near_planar = shape.flatness < options.coplanar_threshold && shape.flatness > EXACTLY_PLANAR;
    let good = out.best().is_some_and(|c| rms(c.refined.sse, model.len()) <= options.fallback_rms_px);
    if !good || near_planar {
        p3p_starts(k, model, image, options, &mut out);
    }
    Ok(out)
}

/// Flatness below this counts as exactly planar (rounding of coplanar coordinates).
const EXACTLY_PLANAR: f64 = 1e-6;

/// Fallback starts: P3P on the four triples of the first four points, each solution scored on all points;
/// the best few are refined.
fn p3p_starts(
    k: &Intrinsics,
    model: &[Point3],
    image: &[Point2],
    options: &PoseOptions,
    out: &mut Candidates,
) {
    const TRIPLES: [[usize; 3]; 4] = [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]];
    let ray = |q: &Point2| {
        let (x, y) = k.normalize(q);
        geometry::Vec3::new(x, y, 1.0).normalize()
    };
    let mut scored =
        [(f64::INFINITY, RigidPose { r: geometry::Mat3::identity(), t: geometry::Vec3::zeros() }); 16];
    let mut m = 0;
    for t in &TRIPLES {
        let (sols, count) = p3p::p3p(&t.map(|i| ray(&image[i])), &t.map(|i| model[i]));
        for pose in &sols[..count] {
            let sse = refine::sum_squares(k, model, image, pose);
            if sse.is_finite() {
                scored[m] = (sse, *pose);
                m += 1;
            }
        }
    }
    scored[..m].sort_by(|a, b| a.0.total_cmp(&b.0));
    for (_, pose) in scored[..m].iter().take(4) {
        add_start(k, model, image, pose, 0, options, out);
    }
}

/// The error when no candidate is acceptable.
fn no_solution(c: &Candidates, n: usize) -> PoseError {
    match c.best() {
        Some(b) => PoseError::NoConvergence { rms_px: rms(b.refined.sse, n) },
        None if c.behind => PoseError::BehindCamera,
        None => PoseError::NoConvergence { rms_px: f64::INFINITY },
    }
}

/// The pose `camera_T_model` from n ≥ 4 model points (metres, model frame) and their pixels, from scratch.
///
/// Non-coplanar points: the [`PoseMethod`] iteration, then Levenberg–Marquardt on pixel reprojection error
/// (the maximum-likelihood pose under Gaussian pixel noise). Coplanar (flat) points: both coplanar POSIT
/// branches, each refined; the other is in [`PoseSolution::alternatives`] when it fits almost as well.
///
/// ```
/// use estimation::pose::{estimate, PoseOptions};
/// use geometry::{Intrinsics, Point3, Pose};
/// let k = Intrinsics::centred(800.0, 640, 480);
/// let model = [Point3::new(0.0, 0.0, 0.0), Point3::new(0.1, 0.0, 0.0), Point3::new(0.0, 0.1, 0.0),
///              Point3::new(0.0, 0.0, 0.1)];
/// let truth = Pose::translation(0.02, -0.01, 0.8) * Pose::rotation(nalgebra::Vector3::new(0.3, -0.2, 0.1));
/// let image: Vec<_> = model.iter().map(|p| k.project(&(truth * p)).unwrap()).collect();
/// let solution = estimate(&k, &model, &image, &PoseOptions::default()).unwrap();
/// assert!((solution.camera_T_model.translation.vector - truth.translation.vector).norm() < 1e-9);
/// ```
pub fn estimate(
    intrinsics: &Intrinsics,
    model_points: &[Point3],
    image_points: &[Point2],
    options: &PoseOptions,
) -> Result<PoseSolution, PoseError> {
    validate(intrinsics, model_points, image_points)?;
    let n = model_points.len();
    let cands = solve_candidates(intrinsics, model_points, image_points, options)?;
    let best = cands.best().ok_or_else(|| no_solution(&cands, n))?;
    let best_rms = rms(best.refined.sse, n);
    if options.refine && !best.refined.converged && best_rms > options.fallback_rms_px {
        return Err(PoseError::NoConvergence { rms_px: best_rms });
    }
    let best_pose = best.refined.pose.to_pose();
    let mut alternatives: Vec<PoseAlternative> = Vec::new();
    let mut order: [usize; MAX_CANDIDATES] = std::array::from_fn(|i| i);
    let sse_of = |i: usize| cands.items[i].map_or(f64::INFINITY, |c| c.refined.sse);
    order[..cands.len].sort_by(|&a, &b| sse_of(a).total_cmp(&sse_of(b)));
    for c in order[..cands.len].iter().filter_map(|&i| cands.items[i].as_ref()) {
        let r = rms(c.refined.sse, n);
        if r > best_rms + options.ambiguity_rms_px {
            continue;
        }
        let pose = c.refined.pose.to_pose();
        let distinct = |p: &Pose| {
            let (dr, dt) = geometry::se3::distance(p, &pose);
            dr > 1e-6 || dt > 1e-6 * (1.0 + pose.translation.vector.norm())
        };
        if distinct(&best_pose) && alternatives.iter().all(|a| distinct(&a.camera_T_model)) {
            alternatives.push(PoseAlternative { camera_T_model: pose, reprojection_rms_px: r });
        }
    }
    Ok(PoseSolution {
        camera_T_model: best_pose,
        reprojection_rms_px: best_rms,
        iterations: best.init_iterations + best.refined.iterations,
        covariance: covariance(
            &normal_at(intrinsics, model_points, image_points, &best.refined),
            &best.refined.pose,
            best.refined.sse,
            n,
            options.pixel_sigma,
        ),
        alternatives,
    })
}

/// [`track_with_options`] with the default options.
pub fn track<const N: usize>(
    intrinsics: &Intrinsics,
    model: &[Point3; N],
    image: &[Point2; N],
    previous_camera_T_model: &Pose,
) -> Result<TrackedPose, PoseError> {
    track_with_options(intrinsics, model, image, previous_camera_T_model, &PoseOptions::default())
}

/// The pose of this frame, warm-started from the previous frame's `camera_T_model`: Gauss–Newton /
/// Levenberg–Marquardt from the previous pose, no heap allocation. When the refinement fails (a point behind
/// the camera, no convergence, or an RMS error above [`PoseOptions::fallback_rms_px`]) the pose is computed
/// from scratch as in [`estimate`] (still without allocation), keeping among near-equivalent solutions the one
/// nearest the previous pose.
pub fn track_with_options<const N: usize>(
    intrinsics: &Intrinsics,
    model: &[Point3; N],
    image: &[Point2; N],
    previous_camera_T_model: &Pose,
    options: &PoseOptions,
) -> Result<TrackedPose, PoseError> {
    // The common case: plain Gauss–Newton steps from the previous pose (the steps `refine::refine` takes
    // there, on fixed-size arrays); anything else goes through that routine as before. The points' finiteness
    // is checked only off this path: a success implies it (a non-finite point gives a non-finite cost).
    if N >= 4 {
        intrinsics.validate()?;
    }
    let mut normal = Matrix6::zeros();
    if let Some(w) = warm_path(intrinsics, model, image, previous_camera_T_model, options, Some(&mut normal))?
    {
        return Ok(TrackedPose {
            camera_T_model: w.pose,
            reprojection_rms_px: rms(w.sse, N),
            iterations: w.iterations,
            restarted: false,
            normal_matrix: normal,
            residual_sum_squares: w.sse,
            points: N,
        });
    }
    track_off_warm_path(intrinsics, model, image, previous_camera_T_model, options)
}

/// [`track_with_options`]'s pose alone (the same pose, bit for bit, and the same errors): on the warm path
/// nothing else is formed or copied out (no normal matrix, no cost or iteration count), for a caller that
/// keeps only the pose, such as a servo loop.
pub fn track_pose_with_options<const N: usize>(
    intrinsics: &Intrinsics,
    model: &[Point3; N],
    image: &[Point2; N],
    previous_camera_T_model: &Pose,
    options: &PoseOptions,
) -> Result<Pose, PoseError> {
    // The point count is reported before the intrinsics, as on the warm path.
    if N >= 4 {
        intrinsics.validate()?;
    }
    track_pose_checked(&CheckedIntrinsics(*intrinsics), model, image, previous_camera_T_model, options)
}

/// Intrinsics checked once ([`Intrinsics::validate`]: finite, positive focal lengths, finite distortion),
/// for a tracking loop that keeps one camera: [`track_pose_checked`] does not check them again per frame.
/// Built only by [`CheckedIntrinsics::new`]; dereferences to the intrinsics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckedIntrinsics(Intrinsics);

impl CheckedIntrinsics {
    /// The intrinsics, once they pass [`Intrinsics::validate`]; its error otherwise.
    pub fn new(intrinsics: Intrinsics) -> Result<Self, CameraError> {
        intrinsics.validate()?;
        Ok(Self(intrinsics))
    }

    /// The checked intrinsics.
    #[inline]
    pub fn get(&self) -> &Intrinsics {
        &self.0
    }
}

impl std::ops::Deref for CheckedIntrinsics {
    type Target = Intrinsics;
    #[inline]
    fn deref(&self) -> &Intrinsics {
        &self.0
    }
}

/// [`track_pose_with_options`] with intrinsics checked beforehand: the same pose, bit for bit, and the same
/// errors, without the per-frame check of the intrinsics (a servo loop checks its camera once).
pub fn track_pose_checked<const N: usize>(
    intrinsics: &CheckedIntrinsics,
    model: &[Point3; N],
    image: &[Point2; N],
    previous_camera_T_model: &Pose,
    options: &PoseOptions,
) -> Result<Pose, PoseError> {
    let k = intrinsics.get();
    if let Some(w) = warm_path(k, model, image, previous_camera_T_model, options, None)? {
        return Ok(w.pose);
    }
    track_off_warm_path(k, model, image, previous_camera_T_model, options).map(|t| t.camera_T_model)
}

/// The tracking path's check of the point count (the intrinsics are the caller's to check), then its warm
/// Gauss–Newton steps with `options`' tolerances (the normal matrix written into `normal` when given): the
/// result when the steps succeed within [`PoseOptions::fallback_rms_px`], None when the pose must be found
/// off this path.
#[inline(always)]
fn warm_path<const N: usize>(
    intrinsics: &Intrinsics,
    model: &[Point3; N],
    image: &[Point2; N],
    previous_camera_T_model: &Pose,
    options: &PoseOptions,
    normal: Option<&mut Matrix6>,
) -> Result<Option<warm::Warm>, PoseError> {
    if N < 4 {
        return Err(PoseError::TooFewPoints { got: N, need: 4 });
    }
    let warm = warm::refine(
        intrinsics,
        model,
        image,
        previous_camera_T_model,
        options.max_refine_iterations,
        options.step_tolerance,
        options.track_step_tolerance,
        options.track_predicted_cost,
        normal,
    );
    Ok(warm.filter(|w| rms(w.sse, N) <= options.fallback_rms_px))
}

/// [`track_with_options`] where the warm steps gave up: the damped refinement from the previous pose, then
/// the pose from scratch.
#[inline(never)]
fn track_off_warm_path<const N: usize>(
    intrinsics: &Intrinsics,
    model: &[Point3; N],
    image: &[Point2; N],
    previous_camera_T_model: &Pose,
    options: &PoseOptions,
) -> Result<TrackedPose, PoseError> {
    validate(intrinsics, model, image)?;
    let prev = RigidPose::from_pose(previous_camera_T_model);
    if !prev.is_finite() {
        return Err(PoseError::NotFinite { what: "previous pose", index: 0 });
    }
    if let Some(r) = refine::refine(
        intrinsics,
        model,
        image,
        &prev,
        options.max_refine_iterations,
        options.step_tolerance,
        options.track_step_tolerance,
    ) && r.converged
        && rms(r.sse, N) <= options.fallback_rms_px
    {
        return Ok(tracked(&r, r.iterations, false, N));
    }
    let cands = solve_candidates(intrinsics, model, image, options)?;
    let best = cands.best().ok_or_else(|| no_solution(&cands, N))?;
    // Among solutions that fit about as well as the best, the one nearest the previous pose; not one that
    // the test below refuses (an unconverged fit above the threshold) while another passes it.
    let limit = rms(best.refined.sse, N) + options.ambiguity_rms_px;
    let prev_pose = previous_camera_T_model;
    let acceptable = |c: &Candidate| c.refined.converged || rms(c.refined.sse, N) <= options.fallback_rms_px;
    let chosen = cands
        .iter()
        .filter(|c| rms(c.refined.sse, N) <= limit && acceptable(c))
        .min_by(|a, b| {
            let da = geometry::se3::distance(&a.refined.pose.to_pose(), prev_pose).0;
            let db = geometry::se3::distance(&b.refined.pose.to_pose(), prev_pose).0;
            da.total_cmp(&db)
        })
        .copied()
        .unwrap_or(best);
    if !chosen.refined.converged && rms(chosen.refined.sse, N) > options.fallback_rms_px {
        return Err(PoseError::NoConvergence { rms_px: rms(chosen.refined.sse, N) });
    }
    let full = Refined {
        pose: chosen.refined.pose,
        sse: chosen.refined.sse,
        normal: normal_at(intrinsics, model, image, &chosen.refined),
        iterations: chosen.refined.iterations,
        converged: chosen.refined.converged,
    };
    Ok(tracked(&full, chosen.init_iterations + chosen.refined.iterations, true, N))
}

/// The pose from correspondences that include outliers: seeded RANSAC over P3P (Lambda Twist structure), MSAC
/// scoring, then Levenberg–Marquardt on the consensus set until it stops changing.
pub fn robust(
    intrinsics: &Intrinsics,
    model_points: &[Point3],
    image_points: &[Point2],
    options: &RobustOptions,
) -> Result<RobustSolution, PoseError> {
    robust::robust(intrinsics, model_points, image_points, options)
}

fn tracked(r: &Refined, iterations: usize, restarted: bool, n: usize) -> TrackedPose {
    TrackedPose {
        camera_T_model: r.pose.to_pose(),
        reprojection_rms_px: rms(r.sse, n),
        iterations,
        restarted,
        normal_matrix: r.normal,
        residual_sum_squares: r.sse,
        points: n,
    }
}

#[cfg(test)]
mod tests;
