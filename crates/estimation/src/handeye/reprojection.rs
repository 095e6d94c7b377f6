//! Final refinement on pixel reprojection error, when the image points of the target are given.
//!
//! Unknowns: `X`, `Z` and the true robot pose of every station `T_i = A_i exp(δa_i)` (nuisance parameters with
//! the prior `δa_i ~ N(0, Σ_A)` of the robot's noise; none when the robot noise is zero). The predicted
//! `camera_T_target_i` is `Z⁻¹ T_i X` (eye-to-hand) or `X⁻¹ T_i⁻¹ Z` (eye-in-hand), and the cost is
//! `Σ_ij ‖π(camera_T_target_i · P_j) − u_ij‖² / σ_px² + Σ_i δa_iᵀ Σ_A⁻¹ δa_i` — the maximum-likelihood
//! estimate with Gaussian pixel noise and robot-pose noise. Levenberg–Marquardt with the station blocks
//! eliminated (Schur complement), so one iteration costs `O(n)` and solves a 12×12 system.

use super::{HandEyeError, Setup};
use crate::lm::{self, Trial};
use crate::pose::point_jacobian;
use geometry::se3::{exp, log, twist_transform};
use geometry::{Intrinsics, Mat6, Point2, Point3, Pose, Vec6};
use nalgebra::{SMatrix, SVector};
use std::cell::Cell;

type Mat12 = SMatrix<f64, 12, 12>;
type Vec12 = SVector<f64, 12>;
type Mat6x12 = SMatrix<f64, 6, 12>;

/// The target's image points: where the camera saw the target points at every station.
#[derive(Debug, Clone, Copy)]
pub struct ImagePoints<'a> {
    /// The camera's intrinsics (pixels).
    pub intrinsics: &'a Intrinsics,
    /// The target points in the target frame (metres).
    pub target_points: &'a [Point3],
    /// Per station, the pixel of every target point (same order), `None` when not seen.
    pub pixels: &'a [Vec<Option<Point2>>],
    /// Pixel noise, standard deviation per coordinate (pixels).
    pub pixel_sigma: f64,
}

/// What the refinement returns.
#[derive(Debug, Clone)]
pub struct Refined {
    /// `X` (see [`super::solve`]).
    pub x: Pose,
    /// `Z`.
    pub z: Pose,
    /// The corrected robot poses `T_i` (equal to the measured ones when the robot noise is zero).
    pub robot_poses: Vec<Pose>,
    /// Root mean square reprojection error at the solution (pixels, per coordinate).
    pub rms_pixels: f64,
}

/// The predicted `camera_T_target` of a station from `X`, `Z` and the robot pose `t`.
pub(super) fn camera_T_target(setup: Setup, x: &Pose, z: &Pose, t: &Pose) -> Pose {
    match setup {
        Setup::EyeToHand => z.inverse() * t * x,
        Setup::EyeInHand => x.inverse() * t.inverse() * z,
    }
}

/// `∂ε/∂(δx, δz)` and `∂ε/∂δa` of the left perturbation `exp(ε) · camera_T_target` (see the module doc).
pub(super) fn station_maps(setup: Setup, x: &Pose, z: &Pose, t: &Pose, c: &Pose) -> (Mat6x12, Mat6) {
    let mut ep = Mat6x12::zeros();
    let ad_c = twist_transform(c);
    match setup {
        Setup::EyeToHand => {
            // C = exp(−δz) Z⁻¹ T exp(δa) X exp(δx).
            ep.fixed_view_mut::<6, 6>(0, 0).copy_from(&ad_c);
            ep.fixed_view_mut::<6, 6>(0, 6).copy_from(&(-Mat6::identity()));
            (ep, twist_transform(&(z.inverse() * t)))
        }
        Setup::EyeInHand => {
            // C = exp(−δx) X⁻¹ exp(−δa) T⁻¹ Z exp(δz).
            ep.fixed_view_mut::<6, 6>(0, 0).copy_from(&(-Mat6::identity()));
            ep.fixed_view_mut::<6, 6>(0, 6).copy_from(&ad_c);
            (ep, -twist_transform(&x.inverse()))
        }
    }
}

/// Pixel residuals and `Σ Lᵀ L`, `Σ Lᵀ e` in the camera-frame twist `ε` of one station; `None` when a point is
/// behind the camera.
pub(super) fn station_normal(
    images: &ImagePoints,
    i: usize,
    c: &Pose,
    want_normal: bool,
) -> Option<(f64, usize, Mat6, Vec6)> {
    let k = images.intrinsics;
    let w = 1.0 / (images.pixel_sigma * images.pixel_sigma);
    let (mut cost, mut count, mut m, mut g) = (0.0, 0usize, Mat6::zeros(), Vec6::zeros());
    for (p, u) in images.target_points.iter().zip(&images.pixels[i]) {
        let Some(u) = u else { continue };
        let q = c * p;
        let pred = k.project_pinhole(&q).ok()?;
        let e = nalgebra::Vector2::new(pred.x - u.x, pred.y - u.y);
        cost += w * e.norm_squared();
        count += 1;
        if want_normal {
            let l = point_jacobian(k, &q.coords);
            m += l.transpose() * l * w;
            g += l.transpose() * e * w;
        }
    }
    Some((cost, count, m, g))
}

/// The whole cost; `None` when a point falls behind the camera.
fn total_cost(
    setup: Setup,
    images: &ImagePoints,
    a: &[Pose],
    t: &[Pose],
    x: &Pose,
    z: &Pose,
    prior: Option<&Mat6>,
) -> Option<f64> {
    let mut c = 0.0;
    for i in 0..a.len() {
        let cam = camera_T_target(setup, x, z, &t[i]);
        c += station_normal(images, i, &cam, false)?.0;
        if let Some(pinv) = prior {
            let d = log(&(a[i].inverse() * t[i]));
            c += d.dot(&(pinv * d));
        }
    }
    Some(c)
}

/// The per-station blocks of the normal equations of the robot-pose corrections `δa_i`: `(H_pa, H_aa, g_a)`.
type StationBlock = (SMatrix<f64, 12, 6>, Mat6, Vec6);

/// The reprojection problem of [`refine`]: the measured robot poses, the image points and the robot-pose prior.
struct PixelFit<'a> {
    setup: Setup,
    a: &'a [Pose],
    images: &'a ImagePoints<'a>,
    /// `Σ_A⁻¹`, or `None` when the robot poses are held fixed.
    prior: Option<Mat6>,
    /// Why the normal equations could not be formed, when they could not.
    failure: Cell<Option<HandEyeError>>,
}

/// `(X, Z, T_i)`.
type Stations = (Pose, Pose, Vec<Pose>);

impl lm::Problem for PixelFit<'_> {
    type Param = Stations;
    type Linear = (Mat12, Vec12, Vec<StationBlock>);
    fn cost(&self, (x, z, t): &Stations) -> Option<f64> {
        self.cost_at(x, z, t)
    }
    fn linearize(&self, (x, z, t): &Stations) -> Option<Self::Linear> {
        self.normal_equations(x, z, t).map_err(|e| self.failure.set(Some(e))).ok()
    }
    fn trial(&self, (x, z, t): &Stations, (hpp, gp, blocks): &Self::Linear, lambda: f64) -> Trial<Stations> {
        match self.schur_step(hpp, gp, blocks, lambda) {
            Some((step, haa_inv)) => Trial::Step(self.apply((x, z, t), &step, blocks, &haa_inv), step.norm()),
            None => Trial::Singular,
        }
    }
}

impl PixelFit<'_> {
    /// The normal equations of `(δx, δz)` and, with a prior, the station blocks of `δa_i`.
    fn normal_equations(
        &self,
        x: &Pose,
        z: &Pose,
        t: &[Pose],
    ) -> Result<(Mat12, Vec12, Vec<StationBlock>), HandEyeError> {
        let mut hpp = Mat12::zeros();
        let mut gp = Vec12::zeros();
        let mut blocks = Vec::with_capacity(if self.prior.is_some() { t.len() } else { 0 });
        for i in 0..t.len() {
            let cam = camera_T_target(self.setup, x, z, &t[i]);
            let (_, _, m, g) = station_normal(self.images, i, &cam, true)
                .ok_or(HandEyeError::Degenerate("image points: a target point fell behind the camera"))?;
            let (ep, ea) = station_maps(self.setup, x, z, &t[i], &cam);
            hpp += ep.transpose() * m * ep;
            gp += ep.transpose() * g;
            if let Some(pinv) = &self.prior {
                let d = log(&(self.a[i].inverse() * t[i]));
                blocks.push((
                    ep.transpose() * m * ea,
                    ea.transpose() * m * ea + pinv,
                    ea.transpose() * g + pinv * d,
                ));
            }
        }
        Ok((hpp, gp, blocks))
    }

    /// The damped step of `(δx, δz)` with the station blocks eliminated (Schur complement), and the inverses of
    /// the damped station blocks; `None` when a damped system is singular.
    fn schur_step(
        &self,
        hpp: &Mat12,
        gp: &Vec12,
        blocks: &[StationBlock],
        lambda: f64,
    ) -> Option<(Vec12, Vec<Mat6>)> {
        let mut hr = *hpp;
        let mut gr = *gp;
        for k in 0..12 {
            hr[(k, k)] += lambda * hpp[(k, k)].max(1e-300);
        }
        let mut haa_inv = Vec::with_capacity(blocks.len());
        for (hpa, haa, ga) in blocks {
            let mut hd = *haa;
            for k in 0..6 {
                hd[(k, k)] += lambda * haa[(k, k)];
            }
            let inv = hd.try_inverse()?;
            hr -= hpa * inv * hpa.transpose();
            gr -= hpa * inv * ga;
            haa_inv.push(inv);
        }
        let step = -hr.cholesky()?.solve(&gr);
        Some((step, haa_inv))
    }

    /// `(X, Z, T_i)` moved by the step, the station corrections back-substituted.
    fn apply(
        &self,
        (x, z, t): (&Pose, &Pose, &[Pose]),
        step: &Vec12,
        blocks: &[StationBlock],
        haa_inv: &[Mat6],
    ) -> (Pose, Pose, Vec<Pose>) {
        let x_new = x * exp(&step.fixed_rows::<6>(0).into_owned());
        let z_new = z * exp(&step.fixed_rows::<6>(6).into_owned());
        let t_new: Vec<Pose> = if self.prior.is_some() {
            t.iter()
                .zip(blocks)
                .zip(haa_inv)
                .map(|((ti, (hpa, _, ga)), inv)| ti * exp(&(-(inv * (ga + hpa.transpose() * step)))))
                .collect()
        } else {
            t.to_vec()
        };
        (x_new, z_new, t_new)
    }

    /// The whole cost; `None` when a point falls behind the camera.
    fn cost_at(&self, x: &Pose, z: &Pose, t: &[Pose]) -> Option<f64> {
        total_cost(self.setup, self.images, self.a, t, x, z, self.prior.as_ref())
    }

    /// The root mean square reprojection error (pixels, per coordinate) over the points seen.
    fn rms_pixels(&self, x: &Pose, z: &Pose, t: &[Pose]) -> f64 {
        let (mut sq, mut count) = (0.0, 0usize);
        for i in 0..t.len() {
            let cam = camera_T_target(self.setup, x, z, &t[i]);
            if let Some((c, k, _, _)) = station_normal(self.images, i, &cam, false) {
                sq += c * self.images.pixel_sigma * self.images.pixel_sigma;
                count += k;
            }
        }
        (sq / (2 * count.max(1)) as f64).sqrt()
    }
}

/// Checks that the image points fit the stations: one list per station, one entry per target point, a
/// positive pixel noise.
pub(super) fn check_image_points(images: &ImagePoints, stations: usize) -> Result<(), HandEyeError> {
    if images.pixels.len() != stations {
        return Err(HandEyeError::Degenerate("image points: one list of pixels per station is needed"));
    }
    if !(images.pixel_sigma.is_finite() && images.pixel_sigma > 0.0) {
        return Err(HandEyeError::Degenerate("image points: the pixel noise must be positive"));
    }
    if images.pixels.iter().any(|p| p.len() != images.target_points.len()) {
        return Err(HandEyeError::Degenerate("image points: one pixel (or null) per target point is needed"));
    }
    Ok(())
}

/// `Σ_A⁻¹` of the robot noise `(rotation rad, translation m per axis)`, `None` when either is zero.
fn robot_prior(robot_noise: (f64, f64)) -> Option<Mat6> {
    (robot_noise.0 > 0.0 && robot_noise.1 > 0.0).then(|| {
        let (sr, st) = (robot_noise.0.powi(2), robot_noise.1.powi(2));
        Mat6::from_diagonal(&Vec6::new(1.0 / st, 1.0 / st, 1.0 / st, 1.0 / sr, 1.0 / sr, 1.0 / sr))
    })
}

/// Refines `(x, z)` on the reprojection error of `images`, with the robot poses `a` (`base_T_gripper_i`) free
/// within their noise `(rotation rad, translation m per axis)`; `(0, 0)` keeps them fixed.
///
/// Levenberg–Marquardt on [`crate::lm::run`] with Marquardt's schedule, the step of the station corrections
/// eliminated from each damped system.
pub fn refine(
    setup: Setup,
    a: &[Pose],
    images: &ImagePoints,
    robot_noise: (f64, f64),
    init: (Pose, Pose),
) -> Result<Refined, HandEyeError> {
    check_image_points(images, a.len())?;
    let fit = PixelFit { setup, a, images, prior: robot_prior(robot_noise), failure: Cell::new(None) };
    let start = (init.0, init.1, a.to_vec());
    let schedule = lm::Schedule::marquardt(1e-4, 30, 8, 1e-12, 1e-14);
    let (x, z, t) = lm::run(&fit, start, &schedule)
        .ok_or(HandEyeError::Degenerate("image points: a target point is behind the camera at the start"))?
        .param;
    if let Some(e) = fit.failure.take() {
        return Err(e);
    }
    let rms_pixels = fit.rms_pixels(&x, &z, &t);
    Ok(Refined { x, z, robot_poses: t, rms_pixels })
}

/// Projects the target points of a station: the pixels of `camera_T_target · P_j` (for tests and simulations).
pub fn project(intrinsics: &Intrinsics, camera_T_target: &Pose, points: &[Point3]) -> Vec<Option<Point2>> {
    points.iter().map(|p| intrinsics.project_pinhole(&(camera_T_target * p)).ok()).collect()
}
