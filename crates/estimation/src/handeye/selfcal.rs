//! The camera's intrinsics from the robot's own motion: bundle adjustment of `K` jointly with the hand-eye
//! unknowns on the target's pixels.
//!
//! Unknowns: `K = (f_x, f_y, c_x, c_y)` (the skew is held at the start's value, 0 for square pixels), `X` and `Z`
//! as in [`super::solve`] (eye-to-hand: `X = gripper_T_target`, `Z = base_T_camera`). Data: at `N` stations the
//! robot's `A_i = base_T_gripper_i` (the forward kinematics of the joint readings, held fixed) and the pixels
//! `u_ij` of the target points `P_j`, known in the target frame (that fixes the gauge, as in
//! [`super::reprojection`]). With the predicted `C_i = camera_T_target_i` (`Z⁻¹ A_i X` eye-to-hand,
//! `X⁻¹ A_i⁻¹ Z` eye-in-hand) the cost is the maximum-likelihood one for Gaussian pixel noise,
//! `Σ_ij ‖π_K(C_i P_j) − u_ij‖² / σ²`, with `π_K(q) = (f_x q_x/q_z + s q_y/q_z + c_x, f_y q_y/q_z + c_y)`.
//!
//! Why the motion makes `K` observable: in one view of a small target the focal length and the target's depth
//! trade off (`u − c ≈ f X / Z`); across stations the robot moves the target by known metric amounts, so its
//! depth changes are known and the focal length is fixed by how the image scale changes with them, and the
//! rotations about well-spread axes fix the principal point (as the views of a calibration plate do). With
//! pure translations `X`'s rotation is not observable, with rotations about one axis `X`'s translation along
//! it is not, and the fit is refused ([`SelfCalError`]); in between, the information matrix's condition is
//! checked and the covariance of `K` returned.
//!
//! Levenberg–Marquardt on [`crate::lm::minimize`] (16 unknowns, steps `K += δk`, `X ← X exp(δx)`,
//! `Z ← Z exp(δz)`), analytic Jacobian.

use super::reprojection::{ImagePoints, camera_T_target, check_image_points, station_maps};
use super::{HandEyeError, Setup, checks};
use crate::lm::{self, LeastSquares, LmOptions};
use crate::pose::point_jacobian;
use geometry::se3::exp;
use geometry::{Intrinsics, Pose, Vec6};
use nalgebra::{SMatrix, SVector};

/// The 16×16 normal matrix of `(f_x, f_y, c_x, c_y, δx, δz)`.
pub type Mat16 = SMatrix<f64, 16, 16>;
type Vec16 = SVector<f64, 16>;

/// Above this condition of the information matrix (scaled to a unit diagonal) a parameter is taken as not
/// observable: the data's relative precision on it would be below `1/√LIMIT` of the others'.
pub const CONDITION_LIMIT: f64 = 1e12;

/// Why the intrinsics cannot be estimated from the stations.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SelfCalError {
    /// The stations' motions cannot fix the hand-eye unknowns (too few stations, no rotation, one axis, a
    /// non-finite pose).
    #[error("{0}")]
    Stations(#[from] HandEyeError),
    /// The data fix the other unknowns but not this parameter (for example the focal length when the
    /// target neither turns nor moves in depth).
    #[error(
        "the {parameter} is not observable from these stations (information matrix condition {condition:.2e}, \
         limit {CONDITION_LIMIT:.0e}); rotate the gripper by 15-45 deg about several axes and move it in depth"
    )]
    Unobservable {
        /// The parameter with the largest share of the least-determined direction.
        parameter: &'static str,
        /// The condition of the scaled information matrix.
        condition: f64,
    },
    /// The start intrinsics are not a pinhole camera with positive focal lengths.
    #[error("intrinsics from motion: {0}")]
    BadStart(&'static str),
    /// A target point is at or behind the camera at the start.
    #[error("intrinsics from motion: a target point is behind the camera at the start")]
    BehindCamera,
}

/// What [`calibrate`] returns.
#[derive(Debug, Clone)]
pub struct SelfCalibration {
    /// The estimated intrinsics (the start's skew, image size and no distortion).
    pub intrinsics: Intrinsics,
    /// `X` (see [`super::solve`]).
    pub x: Pose,
    /// `Z`.
    pub z: Pose,
    /// Root mean square reprojection error at the solution (pixels, per coordinate).
    pub rms_pixels: f64,
    /// The first-order covariance `(Jᵀ J / σ²)⁻¹` of `(f_x, f_y, c_x, c_y, δx, δz)` with the stated pixel noise
    /// (pixels², and the twists' `(v, ω)` in metres and radians, right perturbations of `X` and `Z`).
    pub covariance: Mat16,
    /// The standard deviations of `(f_x, f_y, c_x, c_y)` (pixels): the square roots of `covariance`'s diagonal.
    pub intrinsics_sigma: [f64; 4],
    /// The condition of the information matrix scaled to a unit diagonal.
    pub condition: f64,
    /// Levenberg–Marquardt steps accepted.
    pub iterations: usize,
    /// The pixel coordinates fitted (two per point seen).
    pub coordinates: usize,
    /// The unknowns estimated: 16, or 10 with [`Unknowns::x_known`].
    pub unknowns: usize,
    /// The pixel noise `covariance` is stated at (px, [`ImagePoints::pixel_sigma`]).
    pub pixel_sigma: f64,
}

impl SelfCalibration {
    /// The pixel noise the residuals measure (px per coordinate): `rms √(m / (m − u))` for `m` coordinates and
    /// `u` unknowns, the unbiased estimate.
    pub fn measured_sigma_px(&self) -> f64 {
        let m = self.coordinates as f64;
        self.rms_pixels * (m / (m - self.unknowns as f64).max(1.0)).sqrt()
    }

    /// [`Self::intrinsics_sigma`] at the measured noise instead of the stated one (px).
    pub fn intrinsics_sigma_measured(&self) -> [f64; 4] {
        let scale = self.measured_sigma_px().max(1e-12) / self.pixel_sigma;
        self.intrinsics_sigma.map(|v| v * scale)
    }
}

/// The parameters of the fit: `(K, X, Z)`.
type Param = (Intrinsics, Pose, Pose);

/// The residual `π_K(q) − u` of the camera-frame point `q` seen at `u`, and its Jacobian in
/// `(f_x, f_y, c_x, c_y, δx, δz)` (`ep`: the station's map of `(δx, δz)` into the camera-frame twist); `None`
/// when `q` is behind the camera.
fn point_residual(
    k: &Intrinsics,
    q: &geometry::Point3,
    u: &geometry::Point2,
    ep: &SMatrix<f64, 6, 12>,
) -> Option<(nalgebra::Vector2<f64>, SMatrix<f64, 2, 16>)> {
    let pred = k.project_pinhole(q).ok()?;
    let (xn, yn) = (q.x / q.z, q.y / q.z);
    let mut j = SMatrix::<f64, 2, 16>::zeros();
    j.fixed_view_mut::<2, 4>(0, 0)
        .copy_from(&SMatrix::<f64, 2, 4>::new(xn, 0.0, 1.0, 0.0, 0.0, yn, 0.0, 1.0));
    j.fixed_view_mut::<2, 12>(0, 4).copy_from(&(point_jacobian(k, &q.coords) * ep));
    Some((nalgebra::Vector2::new(pred.x - u.x, pred.y - u.y), j))
}

/// What the fit estimates besides `K`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Unknowns {
    /// `X` is known (held at the start): the target points are known in the gripper frame (eye-to-hand: the
    /// marks' `B_j`), so only `K` and `Z` are estimated. The motion then needs no rotation: the target points
    /// seen at the stations, `A_i X P_j`, are a calibration object known in the base frame, and any motion
    /// that spreads them in depth fixes `K` and `Z`.
    pub x_known: bool,
}

/// The parameter indices of `δx` in `(f_x, f_y, c_x, c_y, δx, δz)`.
const X_BLOCK: std::ops::Range<usize> = 4..10;

/// The bundle-adjustment problem: the setup, the robot poses, the pixels and what is held fixed.
struct Bundle<'a> {
    setup: Setup,
    a: &'a [Pose],
    images: &'a ImagePoints<'a>,
    unknowns: Unknowns,
}

impl Bundle<'_> {
    /// `Σ w e²` and, when asked, the normal equations `(Σ Jᵀ w J, Σ Jᵀ w e)`; `None` when a point is behind
    /// the camera.
    fn accumulate(&self, (k, x, z): &Param, normal: bool) -> Option<(f64, usize, Mat16, Vec16)> {
        let w = 1.0 / (self.images.pixel_sigma * self.images.pixel_sigma);
        let (mut cost, mut count, mut h, mut g) = (0.0, 0usize, Mat16::zeros(), Vec16::zeros());
        for (i, a) in self.a.iter().enumerate() {
            let c = camera_T_target(self.setup, x, z, a);
            let ep = station_maps(self.setup, x, z, a, &c).0;
            for (p, u) in self.images.target_points.iter().zip(&self.images.pixels[i]) {
                let Some(u) = u else { continue };
                let (e, j) = point_residual(k, &(c * p), u, &ep)?;
                cost += w * e.norm_squared();
                count += 1;
                if normal {
                    h += j.transpose() * j * w;
                    g += j.transpose() * e * w;
                }
            }
        }
        if normal && self.unknowns.x_known {
            // A held parameter: its row and column of the normal equations are the identity's, its step 0.
            for k in X_BLOCK {
                for l in 0..16 {
                    h[(k, l)] = 0.0;
                    h[(l, k)] = 0.0;
                }
                h[(k, k)] = 1.0;
                g[k] = 0.0;
            }
        }
        Some((cost, count, h, g))
    }
}

impl LeastSquares<16> for Bundle<'_> {
    type Param = Param;
    fn cost(&self, p: &Param) -> Option<f64> {
        self.accumulate(p, false).map(|r| r.0)
    }
    fn normal_equations(&self, p: &Param) -> Option<(Mat16, Vec16)> {
        self.accumulate(p, true).map(|(_, _, h, g)| (h, g))
    }
    fn retract(&self, (k, x, z): &Param, d: &Vec16) -> Param {
        let k = Intrinsics { fx: k.fx + d[0], fy: k.fy + d[1], cx: k.cx + d[2], cy: k.cy + d[3], ..*k };
        let dx: Vec6 = d.fixed_rows::<6>(4).into_owned();
        let dz: Vec6 = d.fixed_rows::<6>(10).into_owned();
        (k, x * exp(&dx), z * exp(&dz))
    }
}

/// The name of parameter `index` of `(f_x, f_y, c_x, c_y, δx, δz)` in a setup.
fn parameter_name(setup: Setup, index: usize) -> &'static str {
    let (x, z) = match setup {
        Setup::EyeToHand => (
            ["gripper_T_target translation", "gripper_T_target rotation"],
            ["base_T_camera translation", "base_T_camera rotation"],
        ),
        Setup::EyeInHand => (
            ["gripper_T_camera translation", "gripper_T_camera rotation"],
            ["base_T_target translation", "base_T_target rotation"],
        ),
    };
    match index {
        0 => "focal length f_x",
        1 => "focal length f_y",
        2 => "principal point c_x",
        3 => "principal point c_y",
        4..=6 => x[0],
        7..=9 => x[1],
        10..=12 => z[0],
        _ => z[1],
    }
}

/// The condition of the information matrix `h` scaled to a unit diagonal, or the parameter it cannot fix.
fn check_information(setup: Setup, h: &Mat16) -> Result<f64, SelfCalError> {
    let d = SVector::<f64, 16>::from_fn(|k, _| {
        let v = h[(k, k)];
        if v > 0.0 { 1.0 / v.sqrt() } else { 0.0 }
    });
    if let Some(k) = (0..16).find(|&k| d[k] == 0.0 || !d[k].is_finite()) {
        return Err(SelfCalError::Unobservable {
            parameter: parameter_name(setup, k),
            condition: f64::INFINITY,
        });
    }
    let scaled = Mat16::from_fn(|r, c| h[(r, c)] * d[r] * d[c]);
    let eig = scaled.symmetric_eigen();
    let (imin, lmin) = eig.eigenvalues.argmin();
    let lmax = eig.eigenvalues.max();
    let condition = if lmin > 0.0 { lmax / lmin } else { f64::INFINITY };
    if condition.is_nan() || condition > CONDITION_LIMIT {
        let v = eig.eigenvectors.column(imin);
        let worst = v.iamax();
        return Err(SelfCalError::Unobservable { parameter: parameter_name(setup, worst), condition });
    }
    Ok(condition)
}

/// Refuses what cannot fix the unknowns whatever the pixels: too few stations, non-finite robot poses and,
/// with `X` unknown, no rotation between stations or rotations about one axis only (checks of
/// [`super::solve`]).
fn check_stations(a: &[Pose], start: &Intrinsics, unknowns: &Unknowns) -> Result<(), SelfCalError> {
    if let Some(index) = a.iter().position(|p| !checks::finite(p)) {
        return Err(HandEyeError::NonFinite { which: "robot", index }.into());
    }
    if a.len() < checks::MIN_STATIONS {
        return Err(HandEyeError::TooFewStations { given: a.len(), needed: checks::MIN_STATIONS }.into());
    }
    // With X known, translations alone may fix K and Z: the information check decides.
    if !unknowns.x_known {
        let (max_deg, spread_deg) = checks::motion_spread(a);
        if max_deg < checks::NO_ROTATION_DEG {
            return Err(HandEyeError::NoRotation { max_deg }.into());
        }
        if spread_deg < checks::PARALLEL_ERROR_DEG {
            return Err(HandEyeError::ParallelAxes { spread_deg }.into());
        }
    }
    if start.validate().is_err() {
        return Err(SelfCalError::BadStart("the start's focal lengths must be positive and finite"));
    }
    if start.is_distorted() {
        return Err(SelfCalError::BadStart("lens distortion is not estimated: give undistorted pixels"));
    }
    Ok(())
}

/// Estimates `K`, `X` and `Z` from the robot poses `a` (`base_T_gripper_i`, held fixed) and the target's
/// pixels, starting from `images.intrinsics` and `init = (X, Z)` (for example a hand-eye calibration on the
/// poses estimated with the guessed `K`); with [`Unknowns::x_known`], `X` is held at `init.0`.
///
/// Errors: the stations' checks of [`super::solve`] (too few, no rotation, one axis), the image points'
/// checks of [`super::reprojection::refine`], and [`SelfCalError::Unobservable`] when the information matrix
/// at the solution is singular or worse conditioned than [`CONDITION_LIMIT`].
pub fn calibrate(
    setup: Setup,
    a: &[Pose],
    images: &ImagePoints,
    init: (Pose, Pose),
    unknowns: &Unknowns,
) -> Result<SelfCalibration, SelfCalError> {
    check_image_points(images, a.len())?;
    check_stations(a, images.intrinsics, unknowns)?;
    let bundle = Bundle { setup, a, images, unknowns: *unknowns };
    let options = LmOptions {
        lambda: 1e-3,
        max_iterations: 100,
        max_tries: 10,
        damping_floor: 1e-12,
        relative_tolerance: 1e-15,
        step_tolerance: 1e-13,
    };
    let start = (*images.intrinsics, init.0, init.1);
    let fit = lm::minimize(&bundle, start, &options).ok_or(SelfCalError::BehindCamera)?;
    let (cost, count, h, _) = bundle.accumulate(&fit.param, true).ok_or(SelfCalError::BehindCamera)?;
    let condition = check_information(setup, &h)?;
    let mut covariance = h
        .try_inverse()
        .ok_or(SelfCalError::Unobservable { parameter: "information matrix", condition: f64::INFINITY })?;
    if unknowns.x_known {
        for k in X_BLOCK {
            covariance[(k, k)] = 0.0;
        }
    }
    let (intrinsics, x, z) = fit.param;
    let sigma = images.pixel_sigma;
    Ok(SelfCalibration {
        intrinsics,
        x,
        z,
        rms_pixels: (cost * sigma * sigma / (2 * count.max(1)) as f64).sqrt(),
        intrinsics_sigma: std::array::from_fn(|k| covariance[(k, k)].max(0.0).sqrt()),
        covariance,
        condition,
        iterations: fit.accepted,
        coordinates: 2 * count,
        unknowns: if unknowns.x_known { 16 - X_BLOCK.len() } else { 16 },
        pixel_sigma: sigma,
    })
}

#[cfg(test)]
#[path = "selfcal_tests.rs"]
mod tests;
