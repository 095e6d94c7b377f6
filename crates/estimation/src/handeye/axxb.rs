//! `A X = X B` solvers on relative motions (pairs of stations): Tsai–Lenz, Park–Martin, Horaud–Dornaika
//! (closed form and nonlinear) and Daniilidis.
//!
//! For stations `A_i X = Z B_i`, every pair `i < j` gives `A_ij X = X B_ij` with `A_ij = A_j⁻¹ A_i` and
//! `B_ij = B_j⁻¹ B_i` (all pairs, as OpenCV does). `Z` is then recovered from `X` by [`z_from_x`].

use super::HandEyeError;
use super::quat;
use crate::lm::{self, LeastSquares, LmOptions};
use geometry::{Mat3, Pose, Vec3, skew};
use nalgebra::{Matrix4, SMatrix, SVector, Translation3, UnitQuaternion, Vector4};

/// One side of a relative motion (`A` or `B`): its rotation matrix, translation and unit quaternion.
#[derive(Debug, Clone, Copy)]
pub struct MotionSide {
    /// Rotation.
    pub r: Mat3,
    /// Translation (metres).
    pub t: Vec3,
    /// Quaternion, `(w, x, y, z)`, `w ≥ 0`.
    pub q: Vector4<f64>,
}

impl MotionSide {
    /// The rotation matrix, translation and quaternion of `pose`.
    pub fn of(pose: &Pose) -> Self {
        Self {
            r: pose.rotation.to_rotation_matrix().into_inner(),
            t: pose.translation.vector,
            q: quat::wxyz(&pose.rotation),
        }
    }
}

/// One relative motion: `A X = X B`.
#[derive(Debug, Clone, Copy)]
pub struct Motion {
    /// The motion `A`.
    pub a: MotionSide,
    /// The motion `B`.
    pub b: MotionSide,
}

/// All relative motions `(A_j⁻¹ A_i, B_j⁻¹ B_i)`, `i < j`, of the stations `A_i X = Z B_i`.
pub fn motions(a: &[Pose], b: &[Pose]) -> Vec<Motion> {
    let n = a.len();
    let ainv: Vec<Pose> = a.iter().map(|p| p.inverse()).collect();
    let binv: Vec<Pose> = b.iter().map(|p| p.inverse()).collect();
    let mut out = Vec::with_capacity(n * (n.saturating_sub(1)) / 2);
    for i in 0..n {
        for j in i + 1..n {
            let aij = ainv[j] * a[i];
            let bij = binv[j] * b[i];
            out.push(Motion { a: MotionSide::of(&aij), b: MotionSide::of(&bij) });
        }
    }
    out
}

/// Tsai–Lenz rotation: `skew(P_A + P_B) P'_X = P_B − P_A` in least squares, with `P = 2 sin(θ/2) n` the
/// modified Rodrigues vectors and `P'_X = tan(θ_X/2) n_X`.
pub fn tsai_rotation(m: &[Motion]) -> Result<Mat3, HandEyeError> {
    let mut ata = Mat3::zeros();
    let mut atb = Vec3::zeros();
    for mo in m {
        // 2 sin(θ/2) n = 2 × (vector part of the unit quaternion with w ≥ 0).
        let pa = quat::vector(&mo.a.q) * 2.0;
        let pb = quat::vector(&mo.b.q) * 2.0;
        let s = skew(&(pa + pb));
        ata += s.transpose() * s;
        atb += s.transpose() * (pb - pa);
    }
    let p =
        ata.cholesky().ok_or(HandEyeError::Degenerate("Tsai-Lenz rotation system is singular"))?.solve(&atb);
    let angle = 2.0 * p.norm().atan();
    Ok(geometry::rotation::from_axis_angle(&p, angle).to_rotation_matrix().into_inner())
}

/// Park–Martin rotation: `R_X = (MᵀM)^{−1/2} Mᵀ` with `M = Σ β αᵀ`, `α = log R_A`, `β = log R_B`, computed as
/// the equivalent orthogonal Procrustes solution (SVD of `Σ α βᵀ`, `det = +1`).
pub fn park_rotation(m: &[Motion]) -> Result<Mat3, HandEyeError> {
    let mut h = Mat3::zeros();
    for mo in m {
        let alpha = log_so3(&mo.a.q);
        let beta = log_so3(&mo.b.q);
        h += alpha * beta.transpose();
    }
    procrustes(&h).ok_or(HandEyeError::Degenerate("Park-Martin: the rotation axes span less than a plane"))
}

/// Horaud–Dornaika closed-form rotation: `q_X` is the eigenvector of the smallest eigenvalue of
/// `Σ (Q(q_A) − W(q_B))ᵀ (Q(q_A) − W(q_B))`.
pub fn horaud_rotation(m: &[Motion]) -> Result<Mat3, HandEyeError> {
    let mut s = Matrix4::zeros();
    for mo in m {
        let d = quat::left(&mo.a.q) - quat::right(&mo.b.q);
        s += d.transpose() * d;
    }
    let eig = s.symmetric_eigen();
    let k = eig.eigenvalues.imin();
    let q: Vector4<f64> = eig.eigenvectors.column(k).into_owned();
    if !q.iter().all(|v| v.is_finite()) {
        return Err(HandEyeError::Degenerate("Horaud-Dornaika: eigen decomposition failed"));
    }
    Ok(quat::from_wxyz(&q).to_rotation_matrix().into_inner())
}

/// The translation of `X` given its rotation: least squares on `(R_A − I) t_X = R_X t_B − t_A`.
pub fn translation(m: &[Motion], rx: &Mat3) -> Result<Vec3, HandEyeError> {
    let mut ata = Mat3::zeros();
    let mut atb = Vec3::zeros();
    for mo in m {
        let c = mo.a.r - Mat3::identity();
        ata += c.transpose() * c;
        atb += c.transpose() * (rx * mo.b.t - mo.a.t);
    }
    Ok(ata.cholesky().ok_or(HandEyeError::Degenerate("the translation system is singular"))?.solve(&atb))
}

/// Daniilidis' dual-quaternion solution: the 2-D null space of the stacked `6 × 8` systems, combined so that
/// the result is a unit dual quaternion.
pub fn daniilidis(m: &[Motion]) -> Result<Pose, HandEyeError> {
    let mut s = SMatrix::<f64, 8, 8>::zeros();
    for mo in m {
        let (a, b) = (mo.a.q, mo.b.q);
        // Dual parts q' = ½ (0, t) ⊗ q.
        let ad = quat::mul(&Vector4::new(0.0, mo.a.t.x, mo.a.t.y, mo.a.t.z), &a) * 0.5;
        let bd = quat::mul(&Vector4::new(0.0, mo.b.t.x, mo.b.t.y, mo.b.t.z), &b) * 0.5;
        let (av, bv, adv, bdv) = (quat::vector(&a), quat::vector(&b), quat::vector(&ad), quat::vector(&bd));
        // T = [[U, 0], [U', U]] with U = [a − b, [a + b]×], U' = [a' − b', [a' + b']×] (3×4), so
        // TᵀT = [[UᵀU + U'ᵀU', U'ᵀU], [UᵀU', UᵀU]].
        let mut u = SMatrix::<f64, 3, 4>::zeros();
        u.fixed_view_mut::<3, 1>(0, 0).copy_from(&(av - bv));
        u.fixed_view_mut::<3, 3>(0, 1).copy_from(&skew(&(av + bv)));
        let mut ud = SMatrix::<f64, 3, 4>::zeros();
        ud.fixed_view_mut::<3, 1>(0, 0).copy_from(&(adv - bdv));
        ud.fixed_view_mut::<3, 3>(0, 1).copy_from(&skew(&(adv + bdv)));
        let utu = u.transpose() * u;
        let cross = ud.transpose() * u;
        let mut b00 = s.fixed_view_mut::<4, 4>(0, 0);
        b00 += utu + ud.transpose() * ud;
        let mut b01 = s.fixed_view_mut::<4, 4>(0, 4);
        b01 += cross;
        let mut b10 = s.fixed_view_mut::<4, 4>(4, 0);
        b10 += cross.transpose();
        let mut b11 = s.fixed_view_mut::<4, 4>(4, 4);
        b11 += utu;
    }
    let eig = s.symmetric_eigen();
    let mut idx: [usize; 8] = [0, 1, 2, 3, 4, 5, 6, 7];
    idx.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let v1: SVector<f64, 8> = eig.eigenvectors.column(idx[0]).into_owned();
    let v2: SVector<f64, 8> = eig.eigenvectors.column(idx[1]).into_owned();
    let (u1, w1) = (v1.fixed_rows::<4>(0).into_owned(), v1.fixed_rows::<4>(4).into_owned());
    let (u2, w2) = (v2.fixed_rows::<4>(0).into_owned(), v2.fixed_rows::<4>(4).into_owned());
    // x = λ1 v1 + λ2 v2 with |x_r| = 1 and x_r · x_d = 0.
    let (a, b, c) = (u1.dot(&w1), u1.dot(&w2) + u2.dot(&w1), u2.dot(&w2));
    let norm2 = |l1: f64, l2: f64| (u1 * l1 + u2 * l2).norm_squared();
    let candidates: [(f64, f64); 2] = if a.abs() >= c.abs() {
        // a s² + b s + c = 0 with s = λ1/λ2.
        let (s1, s2) = quadratic_roots(a, b, c)?;
        [(s1, 1.0), (s2, 1.0)]
    } else {
        // c s² + b s + a = 0 with s = λ2/λ1.
        let (s1, s2) = quadratic_roots(c, b, a)?;
        [(1.0, s1), (1.0, s2)]
    };
    // In the null space x = α (q, q') + β (0, q), and the constraint is αβ = 0: one root is the answer (β = 0),
    // the other has no rotation part (α = 0). Compare the rotation parts per unit of (λ1, λ2): an unnormalised
    // comparison picks the wrong root when v1 is nearly (0, q) and its root λ1/λ2 is huge.
    let rotation_part = |(l1, l2): (f64, f64)| norm2(l1, l2) / (l1 * l1 + l2 * l2);
    let (l1, l2) = if rotation_part(candidates[0]) >= rotation_part(candidates[1]) {
        candidates[0]
    } else {
        candidates[1]
    };
    let scale = 1.0 / norm2(l1, l2).sqrt();
    let qr = (u1 * l1 + u2 * l2) * scale;
    let qd = (w1 * l1 + w2 * l2) * scale;
    if !qr.iter().chain(qd.iter()).all(|v| v.is_finite()) {
        return Err(HandEyeError::Degenerate("Daniilidis: the dual-quaternion null space is degenerate"));
    }
    // t = 2 q_d ⊗ q_r*.
    let conj = Vector4::new(qr[0], -qr[1], -qr[2], -qr[3]);
    let t = quat::vector(&quat::mul(&qd, &conj)) * 2.0;
    Ok(Pose::from_parts(Translation3::from(t), quat::from_wxyz(&qr)))
}

fn quadratic_roots(a: f64, b: f64, c: f64) -> Result<(f64, f64), HandEyeError> {
    if a == 0.0 {
        return Err(HandEyeError::Degenerate("Daniilidis: the dual-quaternion constraint is degenerate"));
    }
    let disc = (b * b - 4.0 * a * c).max(0.0).sqrt();
    // Numerically stable roots.
    let q = -0.5 * (b + b.signum() * disc);
    let r1 = q / a;
    let r2 = if q != 0.0 { c / q } else { r1 };
    Ok((r1, r2))
}

/// Horaud–Dornaika's nonlinear method: rotation and translation residuals of all motions minimised jointly,
/// `Σ w_r ‖R_A R_X − R_X R_B‖² + w_t ‖(R_A − I) t_X − R_X t_B + t_A‖²`, by Levenberg–Marquardt from
/// `init`. The unit-quaternion constraint that the paper enforces with a penalty is kept exactly here by
/// updating the rotation on SO(3) (`R ← R exp([δ]×)`). The weights are the inverse mean squared residuals at
/// `init` (so both terms count alike).
pub fn horaud_nonlinear(m: &[Motion], init: &Pose) -> Pose {
    let r = init.rotation.to_rotation_matrix().into_inner();
    let t = init.translation.vector;
    let (cr0, ct0) = motion_residuals(m, &r, &t);
    let n = m.len().max(1) as f64;
    let floor = 1e-30;
    let problem = MotionFit { m, wr: 1.0 / (cr0 / n).max(floor), wt: 1.0 / (ct0 / n).max(floor) };
    let options = LmOptions {
        lambda: 1e-6,
        max_iterations: 30,
        max_tries: 10,
        damping_floor: 1e-12,
        relative_tolerance: 1e-14,
        step_tolerance: 1e-15,
    };
    let (r, t) = lm::minimize(&problem, (r, t), &options).map_or((r, t), |fit| fit.param);
    Pose::from_parts(Translation3::from(t), quat::of_rotation(&r))
}

/// `(Σ ‖R_A R_X − R_X R_B‖², Σ ‖(R_A − I) t_X − R_X t_B + t_A‖²)` over the motions.
fn motion_residuals(m: &[Motion], r: &Mat3, t: &Vec3) -> (f64, f64) {
    let (mut cr, mut ct) = (0.0, 0.0);
    for mo in m {
        cr += (mo.a.r * r - r * mo.b.r).norm_squared();
        ct += ((mo.a.r - Mat3::identity()) * t - r * mo.b.t + mo.a.t).norm_squared();
    }
    (cr, ct)
}

/// Horaud–Dornaika's weighted rotation and translation residuals, over `(R_X, t_X)` with the step
/// `(δ, δt)`: `R ← R exp([δ]×)`, `t ← t + δt`.
struct MotionFit<'a> {
    m: &'a [Motion],
    wr: f64,
    wt: f64,
}

impl LeastSquares<6> for MotionFit<'_> {
    type Param = (Mat3, Vec3);

    fn cost(&self, (r, t): &(Mat3, Vec3)) -> Option<f64> {
        let (cr, ct) = motion_residuals(self.m, r, t);
        Some(self.wr * cr + self.wt * ct)
    }

    fn normal_equations(&self, (r, t): &(Mat3, Vec3)) -> Option<(SMatrix<f64, 6, 6>, SVector<f64, 6>)> {
        let gens = [skew(&Vec3::x()), skew(&Vec3::y()), skew(&Vec3::z())];
        let mut h = SMatrix::<f64, 6, 6>::zeros();
        let mut g = SVector::<f64, 6>::zeros();
        for mo in self.m {
            // Rotation residual (9) and its Jacobian wrt δ (R ← R exp([δ]×)).
            let e = mo.a.r * r - r * mo.b.r;
            let mut jr = SMatrix::<f64, 9, 3>::zeros();
            for k in 0..3 {
                let d = mo.a.r * r * gens[k] - r * gens[k] * mo.b.r;
                jr.column_mut(k).copy_from_slice(d.as_slice());
            }
            let er = SVector::<f64, 9>::from_column_slice(e.as_slice());
            let hrr = jr.transpose() * jr * self.wr;
            let grr = jr.transpose() * er * self.wr;
            // Translation residual (3): (R_A − I) t − R t_B + t_A; d/dδ = R [t_B]×, d/dt = R_A − I.
            let et = (mo.a.r - Mat3::identity()) * t - r * mo.b.t + mo.a.t;
            let mut j = SMatrix::<f64, 3, 6>::zeros();
            j.fixed_view_mut::<3, 3>(0, 0).copy_from(&(r * skew(&mo.b.t)));
            j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(mo.a.r - Mat3::identity()));
            h += j.transpose() * j * self.wt;
            g += j.transpose() * et * self.wt;
            let mut hr = h.fixed_view_mut::<3, 3>(0, 0);
            hr += hrr;
            let mut gr = g.fixed_rows_mut::<3>(0);
            gr += grr;
        }
        Some((h, g))
    }

    fn retract(&self, (r, t): &(Mat3, Vec3), step: &SVector<f64, 6>) -> (Mat3, Vec3) {
        let dr = Vec3::new(step[0], step[1], step[2]);
        let r_new = r * UnitQuaternion::from_scaled_axis(dr).to_rotation_matrix().into_inner();
        (r_new, t + Vec3::new(step[3], step[4], step[5]))
    }
}

/// `Z` from `X` and the stations `A_i X = Z B_i`: `R_Z` = the chordal mean of `R_{A_i} R_X R_{B_i}ᵀ`, then
/// `t_Z` = the least-squares `mean(R_{A_i} t_X + t_{A_i} − R_Z t_{B_i})`.
pub fn z_from_x(a: &[Pose], b: &[Pose], x: &Pose) -> Pose {
    let mut h = Mat3::zeros();
    for (ai, bi) in a.iter().zip(b) {
        let zi = (ai.rotation * x.rotation * bi.rotation.inverse()).to_rotation_matrix().into_inner();
        h += zi;
    }
    let rz = geometry::rotation::nearest_rotation(&h);
    let qz = quat::of_rotation(&rz);
    let mut tz = Vec3::zeros();
    for (ai, bi) in a.iter().zip(b) {
        tz += ai.rotation * x.translation.vector + ai.translation.vector - qz * bi.translation.vector;
    }
    tz /= a.len().max(1) as f64;
    Pose::from_parts(Translation3::from(tz), qz)
}

/// The rotation vector `θ n` of a `(w, x, y, z)` unit quaternion with `w ≥ 0`.
fn log_so3(q: &Vector4<f64>) -> Vec3 {
    let v = quat::vector(q);
    let s = v.norm();
    if s < 1e-300 {
        return Vec3::zeros();
    }
    let angle = 2.0 * s.atan2(q[0]);
    v * (angle / s)
}

/// The rotation `R` maximising `tr(Rᵀ H)` (orthogonal Procrustes, `det R = +1`); `None` when `H` has rank < 2.
pub fn procrustes(h: &Mat3) -> Option<Mat3> {
    let svd = h.svd(true, true);
    let s = svd.singular_values;
    let smax = s.max();
    let mut sorted = [s[0], s[1], s[2]];
    sorted.sort_by(|a, b| b.total_cmp(a));
    if smax.is_nan() || smax <= 0.0 || sorted[1] <= 1e-12 * smax {
        return None;
    }
    let (u, v_t) = (svd.u?, svd.v_t?);
    let d = (u * v_t).determinant().signum();
    // Flip the direction of the smallest singular value.
    let k = s.imin();
    let mut fix = Mat3::identity();
    fix[(k, k)] = d;
    Some(u * fix * v_t)
}
