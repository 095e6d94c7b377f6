//! Maximum-likelihood refinement of `A_i X = Z B_i` with noise on both pose sets.
//!
//! Noise model: every measured pose `M = (R, t)` is the true one perturbed as `(R exp([w]×), t + n)` with
//! `w ~ N(0, σ_r² I)`, `n ~ N(0, σ_t² I)` (to first order a body-frame twist with independent isotropic parts),
//! for the robot (`σ_rA`, `σ_tA`) and the camera (`σ_rB`, `σ_tB`). With `A = Ā exp(α)` and the camera side
//! `B = B̄ exp(G β)` (`G = I` when `B` is the measured pose, `G = −Ad(B⁻¹)` when `B` is its inverse), the
//! station residual `r_i = log(X⁻¹ A_i⁻¹ Z B_i) ≈ −Ad(X⁻¹) α_i + G_i β_i` has covariance
//! `C_i = Ad(X⁻¹) Σ_A Ad(X⁻¹)ᵀ + G_i Σ_B G_iᵀ`. Eliminating the true poses to first order (errors in
//! variables), the maximum-likelihood `(X, Z)` minimises `Σ r_iᵀ C_i⁻¹ r_i`; it is found by Levenberg–Marquardt
//! on SE(3) × SE(3) (`X ← X exp(δx)`, `Z ← Z exp(δz)`).
//!
//! When the noise levels are not given they are estimated from the residuals (a linear fit of `r_i r_iᵀ` to
//! `C_i(σ²)`, non-negative, with the `6n / (6n − 12)` degrees-of-freedom correction), and the fit is redone
//! once with the re-estimated levels.

use super::NoiseModel;
use crate::lm::{self, LeastSquares, LmOptions};
use geometry::se3::{log, twist_transform};
use geometry::{Mat6, Pose, Vec6, skew};
use nalgebra::{SMatrix, SVector};

type Mat12 = SMatrix<f64, 12, 12>;
type Vec12 = SVector<f64, 12>;

/// `P_t` and `P_r`: the projectors on the translation and rotation parts of a twist `(v, ω)`.
fn projector(rotation: bool) -> Mat6 {
    let mut p = Mat6::zeros();
    let o = if rotation { 3 } else { 0 };
    for k in 0..3 {
        p[(o + k, o + k)] = 1.0;
    }
    p
}

/// `ad(ξ) = [[ [ω]×, [v]× ], [0, [ω]×]]` of a twist `ξ = (v, ω)`.
fn ad(xi: &Vec6) -> Mat6 {
    let v = xi.fixed_rows::<3>(0).into_owned();
    let w = xi.fixed_rows::<3>(3).into_owned();
    let mut m = Mat6::zeros();
    let (sw, sv) = (skew(&w), skew(&v));
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&sw);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&sv);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&sw);
    m
}

/// The residual of station `i`: `log(X⁻¹ A⁻¹ Z B)`.
#[inline]
pub fn residual(x_inv: &Pose, a_inv: &Pose, z: &Pose, b: &Pose) -> Vec6 {
    log(&(x_inv * a_inv * z * b))
}

/// Variances `(σ_tA², σ_rA², σ_tB², σ_rB²)` in m² and rad².
#[derive(Debug, Clone, Copy)]
struct Variances([f64; 4]);

impl Variances {
    fn from_model(m: &NoiseModel) -> Self {
        Variances([
            m.robot_translation_m.powi(2),
            m.robot_rotation_rad.powi(2),
            m.camera_translation_m.powi(2),
            m.camera_rotation_rad.powi(2),
        ])
    }

    fn to_model(self) -> NoiseModel {
        NoiseModel {
            robot_translation_m: self.0[0].sqrt(),
            robot_rotation_rad: self.0[1].sqrt(),
            camera_translation_m: self.0[2].sqrt(),
            camera_rotation_rad: self.0[3].sqrt(),
        }
    }
}

/// The four basis matrices of `C_i = Σ_k σ_k² F_k`.
fn basis(k_x: &Mat6, g: &Mat6) -> [Mat6; 4] {
    let (pt, pr) = (projector(false), projector(true));
    [pt, k_x * pr * k_x.transpose(), g * pt * g.transpose(), g * pr * g.transpose()]
}

/// The camera-side factor `G_i` of station `i` (see the module doc).
fn g_factor(b: &Pose, b_inverted: bool) -> Mat6 {
    if b_inverted { twist_transform(&b.inverse()) } else { Mat6::identity() }
}

/// Non-negative least-squares fit of the variances to the residual outer products.
fn estimate_variances(a: &[Pose], b: &[Pose], b_inverted: bool, x: &Pose, z: &Pose) -> Variances {
    let x_inv = x.inverse();
    let k_x = twist_transform(&x_inv);
    let n = a.len();
    let mut h = SMatrix::<f64, 4, 4>::zeros();
    let mut g = SVector::<f64, 4>::zeros();
    for (ai, bi) in a.iter().zip(b) {
        let r = residual(&x_inv, &ai.inverse(), z, bi);
        let f = basis(&k_x, &g_factor(bi, b_inverted));
        let rr = r * r.transpose();
        for k in 0..4 {
            g[k] += f[k].dot(&rr);
            for l in 0..4 {
                h[(k, l)] += f[k].dot(&f[l]);
            }
        }
    }
    let dof = (6 * n) as f64 / ((6 * n) as f64 - 12.0).max(1.0);
    g *= dof;
    // Active-set non-negative least squares, ridge-regularised (some splits are not identifiable).
    let ridge = 1e-9 * h.trace();
    let mut active = [true; 4];
    let mut sol = [0.0; 4];
    for _ in 0..4 {
        let idx: Vec<usize> = (0..4).filter(|&k| active[k]).collect();
        if idx.is_empty() {
            break;
        }
        let m = idx.len();
        let mut hs = nalgebra::DMatrix::<f64>::zeros(m, m);
        let mut gs = nalgebra::DVector::<f64>::zeros(m);
        for (p, &k) in idx.iter().enumerate() {
            gs[p] = g[k];
            for (q, &l) in idx.iter().enumerate() {
                hs[(p, q)] = h[(k, l)] + if p == q { ridge } else { 0.0 };
            }
        }
        let Some(s) = hs.cholesky().map(|c| c.solve(&gs)) else { break };
        sol = [0.0; 4];
        for (p, &k) in idx.iter().enumerate() {
            sol[k] = s[p];
        }
        let worst = idx.iter().copied().min_by(|&i, &j| sol[i].total_cmp(&sol[j]));
        match worst {
            Some(w) if sol[w] < 0.0 => active[w] = false,
            _ => break,
        }
    }
    for v in &mut sol {
        *v = v.max(0.0);
    }
    // Floors: keep both the rotation and the translation parts positive definite (noise-free data).
    let (mut st, mut sr) = (sol[0] + sol[2], sol[1] + sol[3]);
    if st.is_nan() || sr.is_nan() || st + sr <= 1e-300 {
        st = 1e-6;
        sr = 1e-6;
        sol = [st / 2.0, sr / 2.0, st / 2.0, sr / 2.0];
    }
    let min_r = 1e-8 * st;
    let min_t = 1e-8 * sr;
    if sr < min_r {
        sol[3] += min_r - sr;
    }
    if st < min_t {
        sol[0] += min_t - st;
    }
    Variances(sol)
}

/// Station weights `C_i⁻¹` at `x`.
fn weights(b: &[Pose], b_inverted: bool, x: &Pose, var: &Variances) -> Vec<Mat6> {
    let k_x = twist_transform(&x.inverse());
    b.iter()
        .map(|bi| {
            let f = basis(&k_x, &g_factor(bi, b_inverted));
            let c = f[0] * var.0[0] + f[1] * var.0[1] + f[2] * var.0[2] + f[3] * var.0[3];
            c.try_inverse().unwrap_or_else(Mat6::identity)
        })
        .collect()
}

fn cost(a_inv: &[Pose], b: &[Pose], w: &[Mat6], x: &Pose, z: &Pose) -> f64 {
    let x_inv = x.inverse();
    let mut c = 0.0;
    for ((ai, bi), wi) in a_inv.iter().zip(b).zip(w) {
        let r = residual(&x_inv, ai, z, bi);
        c += r.dot(&(wi * r));
    }
    c
}

/// Levenberg–Marquardt on `Σ r_iᵀ W_i r_i` from `(x, z)`, weights held fixed.
fn minimise(a_inv: &[Pose], b: &[Pose], w: &[Mat6], x: &mut Pose, z: &mut Pose, max_iter: usize) {
    let b_inv_ad: Vec<Mat6> = b.iter().map(|bi| twist_transform(&bi.inverse())).collect();
    let problem = StationFit { a_inv, b, w, b_inv_ad };
    let options = LmOptions {
        lambda: 1e-6,
        max_iterations: max_iter,
        max_tries: 8,
        damping_floor: 1e-300,
        relative_tolerance: 1e-10,
        step_tolerance: 1e-13,
    };
    if let Some(fit) = lm::minimize(&problem, (*x, *z), &options) {
        (*x, *z) = fit.param;
    }
}

/// The weighted station residuals over `(X, Z)`, with the steps `(δx, δz)`: `X ← X exp(δx)`,
/// `Z ← Z exp(δz)`.
struct StationFit<'a> {
    a_inv: &'a [Pose],
    b: &'a [Pose],
    w: &'a [Mat6],
    /// `Ad(B_i⁻¹)`.
    b_inv_ad: Vec<Mat6>,
}

impl LeastSquares<12> for StationFit<'_> {
    type Param = (Pose, Pose);

    fn cost(&self, (x, z): &(Pose, Pose)) -> Option<f64> {
        Some(cost(self.a_inv, self.b, self.w, x, z))
    }

    fn normal_equations(&self, (x, z): &(Pose, Pose)) -> Option<(Mat12, Vec12)> {
        let x_inv = x.inverse();
        let mut h = Mat12::zeros();
        let mut g = Vec12::zeros();
        for (((ai, bi), wi), adb) in self.a_inv.iter().zip(self.b).zip(self.w).zip(&self.b_inv_ad) {
            let r = residual(&x_inv, ai, z, bi);
            let half = ad(&r) * 0.5;
            // r(δx, δz) ≈ r − (I − ½ad r) δx + (I + ½ad r) Ad(B⁻¹) δz.
            let jx = -(Mat6::identity() - half);
            let jz = (Mat6::identity() + half) * adb;
            let mut j = SMatrix::<f64, 6, 12>::zeros();
            j.fixed_view_mut::<6, 6>(0, 0).copy_from(&jx);
            j.fixed_view_mut::<6, 6>(0, 6).copy_from(&jz);
            let jtw = j.transpose() * wi;
            h += jtw * j;
            g += jtw * r;
        }
        Some((h, g))
    }

    fn retract(&self, (x, z): &(Pose, Pose), step: &Vec12) -> (Pose, Pose) {
        (
            *x * geometry::se3::exp(&step.fixed_rows::<6>(0).into_owned()),
            *z * geometry::se3::exp(&step.fixed_rows::<6>(6).into_owned()),
        )
    }
}

/// The maximum-likelihood `(X, Z)` from `init`; `noise` = known levels, or `None` to estimate them. Returns
/// the refined unknowns and the noise levels used.
pub fn refine(
    a: &[Pose],
    b: &[Pose],
    b_inverted: bool,
    init: (Pose, Pose),
    noise: Option<&NoiseModel>,
) -> (Pose, Pose, NoiseModel) {
    let a_inv: Vec<Pose> = a.iter().map(|p| p.inverse()).collect();
    let (mut x, mut z) = init;
    let rounds = if noise.is_some() { 1 } else { 2 };
    let mut var = Variances([0.0; 4]);
    for round in 0..rounds {
        var = match noise {
            Some(m) => Variances::from_model(m),
            None => estimate_variances(a, b, b_inverted, &x, &z),
        };
        let w = weights(b, b_inverted, &x, &var);
        // The first of two rounds only needs to bring the residuals near their final size.
        let max_iter = if round + 1 < rounds { 4 } else { 20 };
        minimise(&a_inv, b, &w, &mut x, &mut z, max_iter);
    }
    (x, z, var.to_model())
}

/// The Cramér–Rao bound of `(δx, δz)` (12×12 covariance, twists in the frames of `X` and `Z`) at the true
/// unknowns `X` (and the `B_i` it implies) for known noise: `(Σ J_iᵀ C_i⁻¹ J_i)⁻¹`. `None` if the information matrix is singular.
pub fn cramer_rao(b: &[Pose], b_inverted: bool, x: &Pose, noise: &NoiseModel) -> Option<Mat12> {
    let var = Variances::from_model(noise);
    let w = weights(b, b_inverted, x, &var);
    let mut h = Mat12::zeros();
    for (bi, wi) in b.iter().zip(&w) {
        let mut j = SMatrix::<f64, 6, 12>::zeros();
        j.fixed_view_mut::<6, 6>(0, 0).copy_from(&(-Mat6::identity()));
        j.fixed_view_mut::<6, 6>(0, 6).copy_from(&twist_transform(&bi.inverse()));
        h += j.transpose() * wi * j;
    }
    h.try_inverse()
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::se3::exp;

    #[test]
    fn residual_jacobian_matches_finite_differences() {
        let x = exp(&Vec6::new(0.02, -0.03, 0.05, 0.4, -0.2, 1.0));
        let z = exp(&Vec6::new(1.2, 0.1, 0.6, -1.0, 0.3, 0.2));
        let a = exp(&Vec6::new(0.5, 0.0, 0.4, 2.0, 0.5, -0.3));
        // A B that makes a non-zero residual.
        let b = z.inverse() * a * x * exp(&Vec6::new(0.01, -0.02, 0.005, 0.03, 0.02, -0.04));
        let (x_inv, a_inv) = (x.inverse(), a.inverse());
        let r0 = residual(&x_inv, &a_inv, &z, &b);
        let half = ad(&r0) * 0.5;
        let jx = -(Mat6::identity() - half);
        let jz = (Mat6::identity() + half) * twist_transform(&b.inverse());
        let h = 1e-6;
        for k in 0..6 {
            let mut d = Vec6::zeros();
            d[k] = h;
            let rx = (residual(&(x * exp(&d)).inverse(), &a_inv, &z, &b)
                - residual(&(x * exp(&-d)).inverse(), &a_inv, &z, &b))
                / (2.0 * h);
            let rz = (residual(&x_inv, &a_inv, &(z * exp(&d)), &b)
                - residual(&x_inv, &a_inv, &(z * exp(&-d)), &b))
                / (2.0 * h);
            // First-order BCH Jacobians: error O(|r|²) with |r| ≈ 0.05.
            assert!((rx - jx.column(k)).norm() < 5e-3, "x {k}: {rx} vs {}", jx.column(k));
            assert!((rz - jz.column(k)).norm() < 5e-3, "z {k}: {rz} vs {}", jz.column(k));
        }
    }
}
