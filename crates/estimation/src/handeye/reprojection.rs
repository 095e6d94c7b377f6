//! Final refinement on pixel reprojection error, when the image points of the target are given.
//!
//! Unknowns: `X`, `Z` and the true robot pose of every station `T_i = A_i exp(δa_i)` (nuisance parameters with
//! the prior `δa_i ~ N(0, Σ_A)` of the robot's noise; none when the robot noise is zero). The predicted
//! `camera_T_target_i` is `Z⁻¹ T_i X` (eye-to-hand) or `X⁻¹ T_i⁻¹ Z` (eye-in-hand), and the cost is
//! `Σ_ij ‖π(camera_T_target_i · P_j) − u_ij‖² / σ_px² + Σ_i δa_iᵀ Σ_A⁻¹ δa_i` — the maximum-likelihood
//! estimate with Gaussian pixel noise and robot-pose noise. Levenberg–Marquardt with the station blocks
//! eliminated (Schur complement), so one iteration costs `O(n)` and solves a 12×12 system.

use super::{HandEyeError, Setup};
use geometry::se3::{exp, log, twist_transform};
use geometry::{Intrinsics, Mat3, Mat6, Point2, Point3, Pose, Vec6, skew};
use nalgebra::{SMatrix, SVector};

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
fn camera_T_target(setup: Setup, x: &Pose, z: &Pose, t: &Pose) -> Pose {
    match setup {
        Setup::EyeToHand => z.inverse() * t * x,
        Setup::EyeInHand => x.inverse() * t.inverse() * z,
    }
}

/// `∂ε/∂(δx, δz)` and `∂ε/∂δa` of the left perturbation `exp(ε) · camera_T_target` (see the module doc).
fn station_maps(setup: Setup, x: &Pose, z: &Pose, t: &Pose, c: &Pose) -> (Mat6x12, Mat6) {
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
        if q.z <= 1e-9 {
            return None;
        }
        let (xn, yn) = (q.x / q.z, q.y / q.z);
        let pred = k.denormalize(xn, yn);
        let e = nalgebra::Vector2::new(pred.x - u.x, pred.y - u.y);
        cost += w * e.norm_squared();
        count += 1;
        if want_normal {
            let iz = 1.0 / q.z;
            let dpi = SMatrix::<f64, 2, 3>::new(
                k.fx * iz,
                k.skew * iz,
                -(k.fx * q.x + k.skew * q.y) * iz * iz,
                0.0,
                k.fy * iz,
                -k.fy * q.y * iz * iz,
            );
            let mut dq = SMatrix::<f64, 3, 6>::zeros();
            dq.fixed_view_mut::<3, 3>(0, 0).copy_from(&Mat3::identity());
            dq.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew(&q.coords)));
            let l = dpi * dq;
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

/// Refines `(x, z)` on the reprojection error of `images`, with the robot poses `a` (`base_T_gripper_i`) free
/// within their noise `(rotation rad, translation m per axis)`; `(0, 0)` keeps them fixed.
pub fn refine(
    setup: Setup,
    a: &[Pose],
    images: &ImagePoints,
    robot_noise: (f64, f64),
    init: (Pose, Pose),
) -> Result<Refined, HandEyeError> {
    let n = a.len();
    if images.pixels.len() != n {
        return Err(HandEyeError::Degenerate("image points: one list of pixels per station is needed"));
    }
    if !(images.pixel_sigma.is_finite() && images.pixel_sigma > 0.0) {
        return Err(HandEyeError::Degenerate("image points: the pixel noise must be positive"));
    }
    if images.pixels.iter().any(|p| p.len() != images.target_points.len()) {
        return Err(HandEyeError::Degenerate("image points: one pixel (or null) per target point is needed"));
    }
    let prior = if robot_noise.0 > 0.0 && robot_noise.1 > 0.0 {
        let (sr, st) = (robot_noise.0.powi(2), robot_noise.1.powi(2));
        Some(Mat6::from_diagonal(&Vec6::new(1.0 / st, 1.0 / st, 1.0 / st, 1.0 / sr, 1.0 / sr, 1.0 / sr)))
    } else {
        None
    };
    let (mut x, mut z) = init;
    let mut t: Vec<Pose> = a.to_vec();
    let mut cost = total_cost(setup, images, a, &t, &x, &z, prior.as_ref())
        .ok_or(HandEyeError::Degenerate("image points: a target point is behind the camera at the start"))?;
    let mut lambda = 1e-4;
    for _ in 0..30 {
        // Per-station blocks.
        let mut hpp = Mat12::zeros();
        let mut gp = Vec12::zeros();
        let mut blocks: Vec<(SMatrix<f64, 12, 6>, Mat6, Vec6)> = Vec::with_capacity(n);
        for i in 0..n {
            let cam = camera_T_target(setup, &x, &z, &t[i]);
            let (_, _, m, g) = station_normal(images, i, &cam, true)
                .ok_or(HandEyeError::Degenerate("image points: a target point fell behind the camera"))?;
            let (ep, ea) = station_maps(setup, &x, &z, &t[i], &cam);
            hpp += ep.transpose() * m * ep;
            gp += ep.transpose() * g;
            if let Some(pinv) = &prior {
                let d = log(&(a[i].inverse() * t[i]));
                let hpa = ep.transpose() * m * ea;
                let haa = ea.transpose() * m * ea + pinv;
                let ga = ea.transpose() * g + pinv * d;
                blocks.push((hpa, haa, ga));
            }
        }
        let mut accepted = false;
        let mut converged = false;
        for _ in 0..8 {
            // Damped Schur complement.
            let mut hr = hpp;
            let mut gr = gp;
            for k in 0..12 {
                hr[(k, k)] += lambda * hpp[(k, k)].max(1e-300);
            }
            let mut haa_inv = Vec::with_capacity(blocks.len());
            let mut ok = true;
            for (hpa, haa, ga) in &blocks {
                let mut hd = *haa;
                for k in 0..6 {
                    hd[(k, k)] += lambda * haa[(k, k)];
                }
                let Some(inv) = hd.try_inverse() else {
                    ok = false;
                    break;
                };
                hr -= hpa * inv * hpa.transpose();
                gr -= hpa * inv * ga;
                haa_inv.push(inv);
            }
            let step = if ok { hr.cholesky().map(|c| -c.solve(&gr)) } else { None };
            let Some(step) = step else {
                lambda *= 10.0;
                continue;
            };
            let x_new = x * exp(&step.fixed_rows::<6>(0).into_owned());
            let z_new = z * exp(&step.fixed_rows::<6>(6).into_owned());
            let t_new: Vec<Pose> = if prior.is_some() {
                t.iter()
                    .zip(&blocks)
                    .zip(&haa_inv)
                    .map(|((ti, (hpa, _, ga)), inv)| {
                        let sa = -(inv * (ga + hpa.transpose() * step));
                        ti * exp(&sa)
                    })
                    .collect()
            } else {
                t.clone()
            };
            match total_cost(setup, images, a, &t_new, &x_new, &z_new, prior.as_ref()) {
                Some(c_new) if c_new <= cost => {
                    converged = cost - c_new <= 1e-12 * cost || step.norm() < 1e-14;
                    x = x_new;
                    z = z_new;
                    t = t_new;
                    cost = c_new;
                    lambda = (lambda * 0.1).max(1e-12);
                    accepted = true;
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        if !accepted || converged {
            break;
        }
    }
    let mut sq = 0.0;
    let mut count = 0usize;
    for i in 0..n {
        let cam = camera_T_target(setup, &x, &z, &t[i]);
        if let Some((c, k, _, _)) = station_normal(images, i, &cam, false) {
            sq += c * images.pixel_sigma * images.pixel_sigma;
            count += k;
        }
    }
    let rms_pixels = (sq / (2 * count.max(1)) as f64).sqrt();
    Ok(Refined { x, z, robot_poses: t, rms_pixels })
}

/// Projects the target points of a station: the pixels of `camera_T_target · P_j` (for tests and simulations).
pub fn project(intrinsics: &Intrinsics, camera_T_target: &Pose, points: &[Point3]) -> Vec<Option<Point2>> {
    points
        .iter()
        .map(|p| {
            let q = camera_T_target * p;
            (q.z > 1e-9).then(|| intrinsics.denormalize(q.x / q.z, q.y / q.z))
        })
        .collect()
}
