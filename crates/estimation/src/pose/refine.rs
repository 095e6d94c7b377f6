//! Levenberg–Marquardt refinement of a pose on pixel reprojection error, allocation-free for any number of
//! points: the 6×6 normal equations are accumulated point by point.
//!
//! Parametrisation: a body perturbation `δ = (v, ω)` of `camera_T_model = (R, t)`, applied as
//! `R ← R·exp([ω]×)`, `t ← t + R v` (to first order the body twist of ALGORITHMS.md section 0). The Jacobian of
//! the pixel of model point `P` is the section-2 image Jacobian with `P` in place of `B_j`:
//! `J = Π R [I₃ | −[P]×]`, `Π` the 2×3 derivative of the projection at the camera-frame point.

use geometry::{Intrinsics, Mat3, Mat6, Point2, Point3, Pose, Vec3, Vec6};
use nalgebra::{Matrix2x6, Rotation3, Translation3, UnitQuaternion, Vector2};

/// A rigid transform as a rotation matrix and a translation (metres), the working form of the solvers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RigidPose {
    /// Rotation of `camera_T_model`.
    pub r: Mat3,
    /// Translation of `camera_T_model`, metres.
    pub t: Vec3,
}

impl RigidPose {
    /// The working form of a [`Pose`].
    pub fn from_pose(pose: &Pose) -> Self {
        Self { r: pose.rotation.to_rotation_matrix().into_inner(), t: pose.translation.vector }
    }

    /// The [`Pose`] of this transform (the rotation must be orthonormal to rounding).
    pub fn to_pose(self) -> Pose {
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.r));
        Pose::from_parts(Translation3::from(self.t), q)
    }

    /// The transform moved by the body perturbation `δ = (v, ω)`: `(R exp([ω]×), t + R v)`.
    #[inline]
    pub fn retract(&self, delta: &Vec6) -> Self {
        let v = Vec3::new(delta[0], delta[1], delta[2]);
        let w = Vec3::new(delta[3], delta[4], delta[5]);
        Self { r: self.r * rodrigues(&w), t: self.t + self.r * v }
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.r.iter().chain(self.t.iter()).all(|v| v.is_finite())
    }
}

/// `exp([w]×)` by Rodrigues' formula (series near zero).
#[inline]
pub(crate) fn rodrigues(w: &Vec3) -> Mat3 {
    let theta2 = w.norm_squared();
    let (a, b) = if theta2 < 1e-8 {
        (1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0)
    } else {
        let theta = theta2.sqrt();
        (theta.sin() / theta, (1.0 - theta.cos()) / theta2)
    };
    let k = geometry::skew(w);
    Mat3::identity() + k * a + k * k * b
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
    if c.z <= 0.0 || !c.z.is_finite() {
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

/// The 2×6 Jacobian of the pixel of model point `p` with respect to the body perturbation, given the
/// camera-frame point `c = R p + t`.
#[inline]
pub(crate) fn point_jacobian(k: &Intrinsics, r: &Mat3, p: &Point3, c: &Vec3) -> Matrix2x6<f64> {
    let iz = 1.0 / c.z;
    let (xn, yn) = (c.x * iz, c.y * iz);
    // Π = d(u, v)/d(x, y, z).
    let p00 = k.fx * iz;
    let p01 = k.skew * iz;
    let p02 = -(k.fx * xn + k.skew * yn) * iz;
    let p11 = k.fy * iz;
    let p12 = -k.fy * yn * iz;
    // A = Π R (2×3), rows a0, a1.
    let a0 = Vec3::new(
        p00 * r[(0, 0)] + p01 * r[(1, 0)] + p02 * r[(2, 0)],
        p00 * r[(0, 1)] + p01 * r[(1, 1)] + p02 * r[(2, 1)],
        p00 * r[(0, 2)] + p01 * r[(1, 2)] + p02 * r[(2, 2)],
    );
    let a1 = Vec3::new(
        p11 * r[(1, 0)] + p12 * r[(2, 0)],
        p11 * r[(1, 1)] + p12 * r[(2, 1)],
        p11 * r[(1, 2)] + p12 * r[(2, 2)],
    );
    // −a [P]× = (P × a)ᵀ.
    let b0 = p.coords.cross(&a0);
    let b1 = p.coords.cross(&a1);
    Matrix2x6::new(a0.x, a0.y, a0.z, b0.x, b0.y, b0.z, a1.x, a1.y, a1.z, b1.x, b1.y, b1.z)
}

/// The Gauss–Newton normal matrix `JᵀJ` (px² per unit perturbation²), gradient `Jᵀr` and the sum of squared
/// residuals at `pose`; `None` when a point is not in front of the camera.
pub(crate) fn normal_equations(
    k: &Intrinsics,
    model: &[Point3],
    image: &[Point2],
    pose: &RigidPose,
) -> Option<(Mat6, Vec6, f64)> {
    let mut h = Mat6::zeros();
    let mut g = Vec6::zeros();
    let mut s = 0.0;
    for (p, q) in model.iter().zip(image) {
        let (r, c) = residual(k, pose, p, q)?;
        let j = point_jacobian(k, &pose.r, p, &c);
        h += j.tr_mul(&j);
        g += j.tr_mul(&r);
        s += r.norm_squared();
    }
    (s.is_finite()).then_some((h, g, s))
}

/// The outcome of a refinement.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Refined {
    /// The refined pose.
    pub pose: RigidPose,
    /// Sum of squared pixel residuals at `pose`, px².
    pub sse: f64,
    /// Normal matrix `JᵀJ` at (or one negligible step before) `pose`.
    pub normal: Mat6,
    /// Accepted iterations.
    pub iterations: usize,
    /// Whether the step or the cost decrease fell below tolerance.
    pub converged: bool,
}

/// Refines `start` by Levenberg–Marquardt (Gauss–Newton first, Marquardt damping when a step fails).
/// `None` when a model point is not in front of the camera at `start` or the normal matrix is degenerate.
pub(crate) fn refine(
    k: &Intrinsics,
    model: &[Point3],
    image: &[Point2],
    start: &RigidPose,
    max_iterations: usize,
) -> Option<Refined> {
    let mut pose = *start;
    let (mut h, mut g, mut sse) = normal_equations(k, model, image, &pose)?;
    let mut lambda = 0.0f64;
    let mut iterations = 0;
    let mut converged = false;
    let depth = pose.t.norm().max(1e-9);
    while iterations < max_iterations {
        if sse <= 1e-28 {
            converged = true;
            break;
        }
        let mut accepted = None;
        for _ in 0..12 {
            let mut a = h;
            if lambda > 0.0 {
                for i in 0..6 {
                    a[(i, i)] += lambda * (h[(i, i)] + 1e-12);
                }
            }
            let Some(chol) = a.cholesky() else {
                lambda = if lambda == 0.0 { 1e-6 } else { lambda * 10.0 };
                continue;
            };
            let delta = -chol.solve(&g);
            let cand = pose.retract(&delta);
            let cand_sse = sum_squares(k, model, image, &cand);
            if cand_sse <= sse {
                accepted = Some((delta, cand, cand_sse));
                lambda = if lambda < 1e-9 { 0.0 } else { lambda * 0.1 };
                break;
            }
            lambda = if lambda == 0.0 { 1e-4 } else { lambda * 10.0 };
        }
        let Some((delta, cand, cand_sse)) = accepted else {
            // No step decreases the cost: a minimum to the working precision.
            converged = true;
            break;
        };
        iterations += 1;
        let step = delta.fixed_rows::<3>(0).norm() / depth + delta.fixed_rows::<3>(3).norm();
        let decrease = sse - cand_sse;
        pose = cand;
        sse = cand_sse;
        if step < 1e-10 || decrease <= 1e-12 * sse {
            converged = true;
            break;
        }
        let (h2, g2, s2) = normal_equations(k, model, image, &pose)?;
        h = h2;
        g = g2;
        sse = s2;
    }
    if h.iter().any(|v| !v.is_finite()) || !pose.is_finite() {
        return None;
    }
    Some(Refined { pose, sse, normal: h, iterations, converged })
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
        let j = point_jacobian(&k, &pose.r, &p, &c);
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
    fn rodrigues_is_a_rotation_and_matches_nalgebra() {
        for w in [Vec3::new(0.3, -0.2, 1.1), Vec3::new(1e-6, 2e-6, -1e-6), Vec3::zeros()] {
            let r = rodrigues(&w);
            let expected = Rotation3::from_scaled_axis(w).into_inner();
            assert!((r - expected).norm() < 1e-14);
        }
    }
}
