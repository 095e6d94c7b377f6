//! Levenberg–Marquardt refinement of a pose on pixel reprojection error, allocation-free for any number of
//! points: the 6×6 normal equations are accumulated point by point.
//!
//! Parametrisation: inside the solver, a perturbation `δ_c = (v, ω)` in the camera frame, applied as
//! `R ← exp([ω]×)·R`, `t ← exp([ω]×)·t + v` (to first order `camera_T_model ← exp(δ_c)·camera_T_model`). The
//! Jacobian of the pixel of a point at `c = R P + t` is then `J_c = Π [I₃ | −[c]×]`, `Π` the 2×3 derivative of the
//! projection: cheaper than the body form. The body (model-frame) form,
//! `J = Π R [I₃ | −[P]×]`, is `J_c · Ad(camera_T_model)`; [`to_body`] converts normal matrices for covariances.

use geometry::camera::in_front;
use geometry::{Intrinsics, Mat3, Mat6, Point2, Point3, Pose, Vec3, Vec6};
use nalgebra::{Matrix2x6, Rotation3, Translation3, UnitQuaternion, Vector2};

use crate::linalg::Ldlt6;

/// The smallest pivot of a normal matrix the refinement factors, relative to its largest diagonal entry.
pub(crate) const PIVOT_FLOOR: f64 = 1e-14;

/// A rigid transform as a rotation matrix and a translation (metres), the working form of the solvers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RigidPose {
    /// Rotation of `camera_T_model`.
    pub r: Mat3,
    /// Translation of `camera_T_model`, metres.
    pub t: Vec3,
}

impl RigidPose {
    /// The working form of a [`Pose`]; its quaternion is renormalized first (a `UnitQuaternion` off unit
    /// norm by `ε` gives a matrix that is no longer a rotation: it scales the model, by up to about
    /// `1 + 2ε`, which the fit absorbs in depth).
    pub fn from_pose(pose: &Pose) -> Self {
        let q = UnitQuaternion::new_normalize(*pose.rotation.quaternion());
        Self { r: q.to_rotation_matrix().into_inner(), t: pose.translation.vector }
    }

    /// The [`Pose`] of this transform (the rotation must be orthonormal to rounding), with a unit quaternion.
    ///
    /// nalgebra's `from_rotation_matrix` does not normalize its result: without the renormalization a tracking
    /// loop that feeds each pose back as the next warm start amplified the norm error by up to ~9% per frame
    /// (at rotations around 120°–180°), from rounding to 5e-2 in 400 frames, and the tracked depth of a static
    /// object drifted by 0.3 m (servo retreats).
    pub fn to_pose(self) -> Pose {
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.r));
        Pose::from_parts(Translation3::from(self.t), UnitQuaternion::new_normalize(q.into_inner()))
    }

    /// The transform moved by the camera-frame perturbation `δ_c = (v, ω)`: `(exp([ω]×) R, exp([ω]×) t + v)`.
    #[inline]
    pub fn retract(&self, delta: &Vec6) -> Self {
        let v = Vec3::new(delta[0], delta[1], delta[2]);
        let w = Vec3::new(delta[3], delta[4], delta[5]);
        let e = rodrigues(&w);
        Self { r: e * self.r, t: e * self.t + v }
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.r.iter().chain(self.t.iter()).all(|v| v.is_finite())
    }
}

/// `exp([w]×)` by Rodrigues' formula (series below 0.01 rad: the refinement's steps, no trigonometry).
#[inline]
pub(crate) fn rodrigues(w: &Vec3) -> Mat3 {
    let theta2 = w.norm_squared();
    let (a, b) = if theta2 < 1e-4 {
        // sin θ/θ and (1 − cos θ)/θ² to θ⁴: the first omitted terms, θ⁶/5040 and θ⁶/40320, are below 2e-16.
        let t4 = theta2 * theta2;
        (1.0 - theta2 / 6.0 + t4 / 120.0, 0.5 - theta2 / 24.0 + t4 / 720.0)
    } else {
        let theta = theta2.sqrt();
        (theta.sin() / theta, (1.0 - theta.cos()) / theta2)
    };
    // I + a [w]× + b [w]×², with [w]×² = w wᵀ − θ² I, entry by entry.
    let d = 1.0 - b * theta2;
    let (x, y, z) = (w.x, w.y, w.z);
    Mat3::new(
        d + b * x * x,
        b * x * y - a * z,
        b * x * z + a * y,
        b * x * y + a * z,
        d + b * y * y,
        b * y * z - a * x,
        b * x * z - a * y,
        b * y * z + a * x,
        d + b * z * z,
    )
}

/// The pixel residual `π(R P + t) − observed` and the camera-frame point, or `None` when `z ≤ 0`.
#[inline]
pub(crate) fn residual(
    k: &Intrinsics,
    pose: &RigidPose,
    p: &Point3,
    observed: &Point2,
) -> Option<(Vector2<f64>, Vec3)> {
    let c = pose.r * p.coords + pose.t;
    if !in_front(c.z) {
        return None;
    }
    let iz = 1.0 / c.z;
    let (xn, yn) = (c.x * iz, c.y * iz);
    let u = k.fx * xn + k.skew * yn + k.cx;
    let v = k.fy * yn + k.cy;
    Some((Vector2::new(u - observed.x, v - observed.y), c))
}

/// The sum of squared pixel residuals (px²); infinite when a point is not in front of the camera.
pub(crate) fn sum_squares(k: &Intrinsics, model: &[Point3], image: &[Point2], pose: &RigidPose) -> f64 {
    let mut s = 0.0;
    for (p, q) in model.iter().zip(image) {
        match residual(k, pose, p, q) {
            Some((r, _)) => s += r.norm_squared(),
            None => return f64::INFINITY,
        }
    }
    if s.is_finite() { s } else { f64::INFINITY }
}

/// The 2×6 Jacobian of the pixel of the camera-frame point `c` with respect to the camera-frame perturbation:
/// `Π [I₃ | −[c]×]`, whose rotational part is `(c × aᵢ)ᵀ` for the rows `aᵢ` of `Π`.
#[inline]
pub(crate) fn point_jacobian(k: &Intrinsics, c: &Vec3) -> Matrix2x6<f64> {
    let iz = 1.0 / c.z;
    let (xn, yn) = (c.x * iz, c.y * iz);
    // Π = d(u, v)/d(x, y, z).
    let a0 = Vec3::new(k.fx * iz, k.skew * iz, -(k.fx * xn + k.skew * yn) * iz);
    let a1 = Vec3::new(0.0, k.fy * iz, -k.fy * yn * iz);
    let b0 = c.cross(&a0);
    let b1 = c.cross(&a1);
    Matrix2x6::new(a0.x, a0.y, a0.z, b0.x, b0.y, b0.z, a1.x, a1.y, a1.z, b1.x, b1.y, b1.z)
}

/// The normal matrix of the body (model-frame) perturbation from that of the camera-frame one:
/// `Adᵀ H_c Ad` with `Ad = [[R, [t]×R], [0, R]]` (a body twist δ moves the pose as the camera twist `Ad δ`).
pub(crate) fn to_body(normal_camera: &Mat6, pose: &RigidPose) -> Mat6 {
    let ad = geometry::se3::twist_transform(&pose.to_pose());
    ad.transpose() * normal_camera * ad
}

/// The Gauss–Newton normal matrix `JᵀJ` (px² per unit perturbation²), gradient `Jᵀr` and the sum of squared
/// residuals at `pose`; `None` when a point is not in front of the camera. Plain arrays with fixed bounds
/// (nalgebra's generic `tr_mul` measured about 2x slower here).
pub(crate) fn normal_equations(
    k: &Intrinsics,
    model: &[Point3],
    image: &[Point2],
    pose: &RigidPose,
) -> Option<(Mat6, Vec6, f64)> {
    let mut h = [[0.0f64; 6]; 6];
    let mut g = [0.0f64; 6];
    let mut s = 0.0;
    let sparse = k.skew == 0.0;
    for (p, q) in model.iter().zip(image) {
        let (r, c) = residual(k, pose, p, q)?;
        let j = point_jacobian(k, &c);
        let j0: [f64; 6] = std::array::from_fn(|i| j[(0, i)]);
        let j1: [f64; 6] = std::array::from_fn(|i| j[(1, i)]);
        for a in 0..6 {
            g[a] += j0[a] * r[0] + j1[a] * r[1];
        }
        if sparse {
            // Without skew j0[1] = j1[0] = 0: rows 0 and 1 take one product each, the rest the upper
            // triangle (about 30 products instead of 72). Only the upper triangle is read.
            for b in 0..6 {
                h[0][b] += j0[0] * j0[b];
                h[1][b] += j1[1] * j1[b];
            }
            for a in 2..6 {
                for b in a..6 {
                    h[a][b] += j0[a] * j0[b] + j1[a] * j1[b];
                }
            }
        } else {
            for a in 0..6 {
                for b in a..6 {
                    h[a][b] += j0[a] * j0[b] + j1[a] * j1[b];
                }
            }
        }
        s += r.norm_squared();
    }
    if !s.is_finite() {
        return None;
    }
    let hm = Mat6::from_fn(|a, b| if a <= b { h[a][b] } else { h[b][a] });
    Some((hm, Vec6::from(g), s))
}

/// The outcome of a refinement.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Refined {
    /// The refined pose.
    pub pose: RigidPose,
    /// Sum of squared pixel residuals at `pose`, px².
    pub sse: f64,
    /// Normal matrix `J_cᵀJ_c` of the camera-frame perturbation at (or one negligible step before) `pose`.
    pub normal: Mat6,
    /// Accepted iterations.
    pub iterations: usize,
    /// Whether the step or the cost decrease fell below tolerance.
    pub converged: bool,
}

/// Refines `start` by Levenberg–Marquardt (Gauss–Newton first, Marquardt damping when a step fails), until a
/// step is smaller than `step_tolerance` (`|ω| + |v|/depth`, radians), or smaller than `fast_tolerance` while
/// converging fast, or the cost stops decreasing.
/// `None` when a model point is not in front of the camera at `start` or the normal matrix is degenerate.
pub(crate) fn refine(
    k: &Intrinsics,
    model: &[Point3],
    image: &[Point2],
    start: &RigidPose,
    max_iterations: usize,
    step_tolerance: f64,
    fast_tolerance: f64,
) -> Option<Refined> {
    let mut pose = *start;
    // The size of the last accepted step, to tell fast (quadratic) convergence from slow.
    let mut last_step: Option<f64> = None;
    let (mut h, mut g, mut sse) = normal_equations(k, model, image, &pose)?;
    let mut lambda = 0.0f64;
    let mut iterations = 0;
    let depth = pose.t.norm().max(1e-9);
    while iterations < max_iterations {
        if sse <= 1e-28 {
            return finish(pose, sse, h, iterations, true);
        }
        // The normal equations are evaluated at each candidate: an accepted step needs no second pass.
        let mut accepted = None;
        for _ in 0..12 {
            let mut a = h;
            if lambda > 0.0 {
                for i in 0..6 {
                    a[(i, i)] += lambda * (h[(i, i)] + 1e-12);
                }
            }
            let Some(l) = Ldlt6::with_relative_pivot(&a, PIVOT_FLOOR) else {
                lambda = if lambda == 0.0 { 1e-6 } else { lambda * 10.0 };
                continue;
            };
            let delta = -l.solve(&g);
            let cand = pose.retract(&delta);
            let step = scaled_norm(&delta, depth);
            // Take a small Gauss–Newton step without re-forming the normal equations and stop: below
            // `step_tolerance` always; below `fast_tolerance` when the steps shrink at least tenfold per
            // iteration (the error left is then of the order of the step times that ratio, or its square).
            let fast = step < fast_tolerance && last_step.is_some_and(|p| step < 0.1 * p);
            if lambda == 0.0 && (step < step_tolerance || fast) {
                return take_last_step(k, model, image, (pose, sse), cand, h, iterations);
            }
            if let Some((h2, g2, s2)) = normal_equations(k, model, image, &cand)
                && s2 <= sse
            {
                accepted = Some((step, cand, h2, g2, s2));
                lambda = if lambda < 1e-9 { 0.0 } else { lambda * 0.1 };
                break;
            }
            lambda = if lambda == 0.0 { 1e-4 } else { lambda * 10.0 };
        }
        let Some((step, cand, h2, g2, s2)) = accepted else {
            // No step decreases the cost: a minimum to the working precision.
            return finish(pose, sse, h, iterations, true);
        };
        iterations += 1;
        let decrease = sse - s2;
        (pose, h, g, sse) = (cand, h2, g2, s2);
        last_step = Some(step);
        // Gauss–Newton converges quadratically on exact data and fast on small residuals: the error left after
        // a step below tolerance is of the order of its square.
        if step < step_tolerance || decrease <= 1e-12 * sse {
            return finish(pose, sse, h, iterations, true);
        }
    }
    finish(pose, sse, h, iterations, false)
}

/// Takes a final step below tolerance without re-forming the normal equations (only the cost is evaluated);
/// keeps `current` if the step cannot be evaluated.
fn take_last_step(
    k: &Intrinsics,
    model: &[Point3],
    image: &[Point2],
    current: (RigidPose, f64),
    cand: RigidPose,
    h: Mat6,
    iterations: usize,
) -> Option<Refined> {
    let final_sse = sum_squares(k, model, image, &cand);
    if final_sse.is_finite() {
        finish(cand, final_sse, h, iterations + 1, true)
    } else {
        finish(current.0, current.1, h, iterations, true)
    }
}

fn finish(pose: RigidPose, sse: f64, normal: Mat6, iterations: usize, converged: bool) -> Option<Refined> {
    if normal.iter().any(|v| !v.is_finite()) || !pose.is_finite() {
        return None;
    }
    Some(Refined { pose, sse, normal, iterations, converged })
}

/// The size of a perturbation: `|ω| + |v| / depth` (radians; metres per metre of distance).
#[inline]
fn scaled_norm(delta: &Vec6, depth: f64) -> f64 {
    delta.fixed_rows::<3>(0).norm() / depth + delta.fixed_rows::<3>(3).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobian_matches_finite_differences() {
        let k = Intrinsics { skew: 1.5, ..Intrinsics::new(800.0, 780.0, 320.0, 240.0, 640, 480) };
        let pose = RigidPose::from_pose(&geometry::se3::exp(&Vec6::new(0.05, -0.02, 0.8, 0.3, -0.5, 0.2)));
        let p = Point3::new(0.04, -0.03, 0.05);
        let obs = Point2::new(0.0, 0.0);
        let (_, c) = residual(&k, &pose, &p, &obs).unwrap();
        let j = point_jacobian(&k, &c);
        let h = 1e-6;
        for i in 0..6 {
            let mut d = Vec6::zeros();
            d[i] = h;
            let (rp, _) = residual(&k, &pose.retract(&d), &p, &obs).unwrap();
            let (rm, _) = residual(&k, &pose.retract(&(-d)), &p, &obs).unwrap();
            let fd = (rp - rm) / (2.0 * h);
            assert!(
                (fd - j.column(i)).norm() < 1e-5 * (1.0 + fd.norm()),
                "column {i}: {fd} vs {}",
                j.column(i)
            );
        }
    }

    #[test]
    fn body_normal_matrix_matches_finite_differences_of_the_body_twist() {
        // J_body by finite differences of camera_T_model · exp(δ) (geometry's SE(3) exponential), compared
        // with to_body of the analytic camera-frame normal matrix.
        let k = Intrinsics::new(800.0, 790.0, 320.0, 240.0, 640, 480);
        let pose = geometry::se3::exp(&Vec6::new(0.05, -0.02, 0.8, 0.3, -0.5, 0.2));
        let rp = RigidPose::from_pose(&pose);
        let model =
            [Point3::new(0.04, -0.03, 0.05), Point3::new(-0.05, 0.02, 0.0), Point3::new(0.0, 0.06, -0.04)];
        let image = [Point2::origin(); 3];
        let (hc, _, _) = normal_equations(&k, &model, &image, &rp).unwrap();
        let hb = to_body(&hc, &rp);
        let eps = 1e-6;
        let pixel = |pose: &Pose, p: &Point3| k.project(&(pose * p)).unwrap().coords;
        let mut fd = Mat6::zeros();
        for p in &model {
            let mut j = nalgebra::Matrix2x6::<f64>::zeros();
            for i in 0..6 {
                let mut d = Vec6::zeros();
                d[i] = eps;
                let plus = pixel(&(pose * geometry::se3::exp(&d)), p);
                let minus = pixel(&(pose * geometry::se3::exp(&(-d))), p);
                j.set_column(i, &((plus - minus) / (2.0 * eps)));
            }
            fd += j.transpose() * j;
        }
        assert!((hb - fd).norm() < 1e-5 * fd.norm(), "{hb} vs {fd}");
    }

    #[test]
    fn rodrigues_is_a_rotation_and_matches_nalgebra() {
        for w in [
            Vec3::new(0.3, -0.2, 1.1),
            Vec3::new(0.006, -0.0057, 0.0049),
            Vec3::new(0.0058, -0.0058, 0.0058),
            Vec3::new(1e-6, 2e-6, -1e-6),
            Vec3::zeros(),
        ] {
            let r = rodrigues(&w);
            let expected = Rotation3::from_scaled_axis(w).into_inner();
            assert!((r - expected).norm() < 1e-14);
        }
    }
}
