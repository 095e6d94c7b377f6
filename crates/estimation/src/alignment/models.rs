//! Camera parameterisations refined on reprojection error, a small fixed-size Levenberg–Marquardt, the
//! multi-start strategy of the constrained models and a scaled-orthographic (POSIT) pose used for starts.
//!
//! Everything here works on normalised coordinates (see `dlt.rs`): object points `X̄ = s_o (X − c_o)`,
//! image points `ū = s_i (u − c_i)`. A similarity of the object and of the image keeps the form
//! `K [R | t]` with square pixels, so the constrained models are refined in these coordinates too; residuals
//! are converted to pixels by `1/s_i`.

use crate::lm::{self, Trial};
use geometry::camera::in_front;
use nalgebra::{Cholesky, Matrix3, Matrix3x4, Rotation3, SMatrix, SVector, Vector2, Vector3, Vector4};
use std::marker::PhantomData;

/// A camera parameterisation with `D` local degrees of freedom.
pub(crate) trait Param<const D: usize>: Copy {
    /// Projection of a normalised homogeneous object point and its Jacobian w.r.t. the local parameters.
    fn project_jacobian(&self, x: &Vector4<f64>) -> Option<(Vector2<f64>, SMatrix<f64, 2, D>)>;
    /// Projection only.
    fn project(&self, x: &Vector4<f64>) -> Option<Vector2<f64>>;
    /// The parameters moved by a local step; `None` when the result is not a valid camera.
    fn retract(&self, delta: &SVector<f64, D>) -> Option<Self>;
    /// The 3×4 camera on normalised coordinates.
    fn camera(&self) -> Matrix3x4<f64>;
}

/// The general projective camera: 12 entries, unit Frobenius norm (11 degrees of freedom; the scale
/// direction has zero Jacobian and is removed by renormalising after each step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Projective(pub Matrix3x4<f64>);

impl Param<12> for Projective {
    #[inline]
    fn project_jacobian(&self, x: &Vector4<f64>) -> Option<(Vector2<f64>, SMatrix<f64, 2, 12>)> {
        let p = self.0 * x;
        if p.z.abs() < 1e-12 {
            return None;
        }
        let iz = 1.0 / p.z;
        let (u, v) = (p.x * iz, p.y * iz);
        let mut j = SMatrix::<f64, 2, 12>::zeros();
        for k in 0..4 {
            j[(0, k)] = x[k] * iz;
            j[(1, 4 + k)] = x[k] * iz;
            j[(0, 8 + k)] = -u * x[k] * iz;
            j[(1, 8 + k)] = -v * x[k] * iz;
        }
        Some((Vector2::new(u, v), j))
    }
    #[inline]
    fn project(&self, x: &Vector4<f64>) -> Option<Vector2<f64>> {
        let p = self.0 * x;
        (p.z.abs() >= 1e-12).then(|| Vector2::new(p.x / p.z, p.y / p.z))
    }
    fn retract(&self, d: &SVector<f64, 12>) -> Option<Self> {
        let m = self.0 + Matrix3x4::from_fn(|r, c| d[4 * r + c]);
        let n = m.norm();
        (n.is_finite() && n > 0.0).then(|| Projective(m / n))
    }
    fn camera(&self) -> Matrix3x4<f64> {
        self.0
    }
}

/// A finite camera `K [R | t]` with square pixels and zero skew, `K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pinhole {
    pub f: f64,
    pub cx: f64,
    pub cy: f64,
    pub r: Matrix3<f64>,
    pub t: Vector3<f64>,
}

impl Pinhole {
    /// Projection and the full 2×9 Jacobian w.r.t. `(f, cx, cy, ω, t)`, `R ← R exp([ω]×)`.
    #[inline]
    fn full_jacobian(&self, x: &Vector4<f64>) -> Option<(Vector2<f64>, SMatrix<f64, 2, 9>)> {
        let xe = Vector3::new(x.x, x.y, x.z) / x.w;
        let y = self.r * xe + self.t;
        if !in_front(y.z) {
            return None;
        }
        let iz = 1.0 / y.z;
        let (xn, yn) = (y.x * iz, y.y * iz);
        let f = self.f;
        // d(u,v)/dY.
        let a = SMatrix::<f64, 2, 3>::new(f * iz, 0.0, -f * xn * iz, 0.0, f * iz, -f * yn * iz);
        // dY/dω = −R [X]×.
        let dy_dw = -self.r * geometry::skew(&xe);
        let aw = a * dy_dw;
        let mut j = SMatrix::<f64, 2, 9>::zeros();
        j[(0, 0)] = xn;
        j[(1, 0)] = yn;
        j[(0, 1)] = 1.0;
        j[(1, 2)] = 1.0;
        j.fixed_view_mut::<2, 3>(0, 3).copy_from(&aw);
        j.fixed_view_mut::<2, 3>(0, 6).copy_from(&a);
        Some((Vector2::new(f * xn + self.cx, f * yn + self.cy), j))
    }

    #[inline]
    fn project_point(&self, x: &Vector4<f64>) -> Option<Vector2<f64>> {
        let xe = Vector3::new(x.x, x.y, x.z) / x.w;
        let y = self.r * xe + self.t;
        in_front(y.z).then(|| Vector2::new(self.f * y.x / y.z + self.cx, self.f * y.y / y.z + self.cy))
    }

    fn moved(&self, df: f64, dcx: f64, dcy: f64, dw: Vector3<f64>, dt: Vector3<f64>) -> Option<Self> {
        let f = self.f + df;
        if !(f > 0.0 && f.is_finite()) {
            return None;
        }
        let r = self.r * Rotation3::new(dw).into_inner();
        Some(Pinhole { f, cx: self.cx + dcx, cy: self.cy + dcy, r, t: self.t + dt })
    }

    fn matrix(&self) -> Matrix3x4<f64> {
        let k = Matrix3::new(self.f, 0.0, self.cx, 0.0, self.f, self.cy, 0.0, 0.0, 1.0);
        let mut rt = Matrix3x4::zeros();
        rt.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.r);
        rt.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.t);
        k * rt
    }
}

/// The pinhole camera with `D` of its 9 parameters `(f, cx, cy, ω, t)` free: all of them ([`SquarePixels`]), or
/// all but the principal point, fixed at the image centre ([`FocalOnly`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PinholeModel<const D: usize>(pub Pinhole);

/// Square pixels, free principal point: 9 degrees of freedom `(f, cx, cy, ω, t)`.
pub(crate) type SquarePixels = PinholeModel<9>;

/// Square pixels, principal point fixed (at the image centre): 7 degrees of freedom `(f, ω, t)`.
pub(crate) type FocalOnly = PinholeModel<7>;

impl<const D: usize> PinholeModel<D> {
    /// The model at `p`.
    pub(crate) const fn new(p: Pinhole) -> Self {
        const { assert!(D == 9 || D == 7, "a pinhole model frees all 9 parameters or all but cx, cy") };
        Self(p)
    }

    /// Which of the 9 parameters `(f, cx, cy, ω, t)` local parameter `i` is.
    const fn full_index(i: usize) -> usize {
        if D == 9 || i == 0 { i } else { i + 2 }
    }
}

impl<const D: usize> Param<D> for PinholeModel<D> {
    #[inline]
    fn project_jacobian(&self, x: &Vector4<f64>) -> Option<(Vector2<f64>, SMatrix<f64, 2, D>)> {
        let (p, j9) = self.0.full_jacobian(x)?;
        Some((p, SMatrix::from_fn(|r, c| j9[(r, Self::full_index(c))])))
    }
    #[inline]
    fn project(&self, x: &Vector4<f64>) -> Option<Vector2<f64>> {
        self.0.project_point(x)
    }
    fn retract(&self, d: &SVector<f64, D>) -> Option<Self> {
        let mut d9 = SVector::<f64, 9>::zeros();
        for i in 0..D {
            d9[Self::full_index(i)] = d[i];
        }
        let dw = Vector3::new(d9[3], d9[4], d9[5]);
        let dt = Vector3::new(d9[6], d9[7], d9[8]);
        self.0.moved(d9[0], d9[1], d9[2], dw, dt).map(Self)
    }
    fn camera(&self) -> Matrix3x4<f64> {
        self.0.matrix()
    }
}

/// Normalised correspondences `x[i] ↔ u[i]` restricted to `idx`.
#[derive(Clone, Copy)]
pub(crate) struct Obs<'a> {
    pub x: &'a [Vector4<f64>],
    pub u: &'a [Vector2<f64>],
    pub idx: &'a [usize],
}

/// Sum of squared residuals (normalised image units); infinite when a point does not project.
pub(crate) fn cost<const D: usize, P: Param<D>>(p: &P, obs: &Obs) -> f64 {
    let mut c = 0.0;
    for &i in obs.idx {
        match p.project(&obs.x[i]) {
            Some(q) => c += (q - obs.u[i]).norm_squared(),
            None => return f64::INFINITY,
        }
    }
    c
}

/// `JᵀJ`, `Jᵀr` and the cost at `p`; `None` when a point does not project.
pub(crate) fn normal_equations<const D: usize, P: Param<D>>(
    p: &P,
    obs: &Obs,
) -> Option<(SMatrix<f64, D, D>, SVector<f64, D>, f64)> {
    let mut jtj = SMatrix::<f64, D, D>::zeros();
    let mut jtr = SVector::<f64, D>::zeros();
    let mut c = 0.0;
    for &i in obs.idx {
        let (q, j) = p.project_jacobian(&obs.x[i])?;
        let r = q - obs.u[i];
        c += r.norm_squared();
        // Upper triangle only (symmetric rank-2 update), mirrored below at the end.
        for a in 0..D {
            let (ja0, ja1) = (j[(0, a)], j[(1, a)]);
            jtr[a] += ja0 * r.x + ja1 * r.y;
            for b in a..D {
                jtj[(a, b)] += ja0 * j[(0, b)] + ja1 * j[(1, b)];
            }
        }
    }
    for a in 0..D {
        for b in 0..a {
            jtj[(a, b)] = jtj[(b, a)];
        }
    }
    Some((jtj, jtr, c))
}

/// The outcome of [`levenberg_marquardt`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fit<P> {
    pub param: P,
    /// Sum of squared residuals, normalised image units.
    pub cost: f64,
}

/// A camera parameterisation fitted to observations, as a problem of [`crate::lm::run`]: a point carries its
/// normal equations and cost (one pass over the observations gives all three).
struct Fitting<'a, 'o, P, const D: usize> {
    obs: &'a Obs<'o>,
    model: PhantomData<P>,
}

/// Parameters with their `JᵀJ`, `Jᵀr` and cost.
type Linearized<P, const D: usize> = (P, SMatrix<f64, D, D>, SVector<f64, D>, f64);

impl<const D: usize, P: Param<D>> lm::Problem for Fitting<'_, '_, P, D> {
    type Param = Linearized<P, D>;
    type Linear = ();
    fn cost(&self, p: &Self::Param) -> Option<f64> {
        Some(p.3)
    }
    fn linearize(&self, _: &Self::Param) -> Option<()> {
        Some(())
    }
    fn trial(&self, (p, jtj, jtr, _): &Self::Param, _: &(), lambda: f64) -> Trial<Self::Param> {
        let Some(delta) = lm::marquardt_step(jtj, jtr, lambda, 1e-12) else {
            return Trial::Singular;
        };
        match p.retract(&delta).and_then(|q| normal_equations(&q, self.obs).map(|(h, g, c)| (q, h, g, c))) {
            Some(next) => Trial::Step(next, delta.norm()),
            None => Trial::Undefined,
        }
    }
}

/// The alignment's schedule: `λ / 5` down to 10⁻¹², ×8 after a refused step (×10 after a singular one), up
/// to 10¹²; lower costs accepted; `max_iter` trials in all; converged at a relative decrease of 10⁻¹² or a
/// cost under 10⁻²⁸.
fn schedule(max_iter: usize) -> lm::Schedule {
    lm::Schedule {
        shrink: lm::Shrink::Over(5.0),
        grow: 8.0,
        lambda_max: 1e12,
        max_trials: max_iter,
        accept: lm::Accept::Lower,
        cost_tolerance: 1e-28,
        ..lm::Schedule::marquardt(1e-3, usize::MAX, usize::MAX, 1e-12, 0.0)
    }
}

/// Levenberg–Marquardt (Marquardt's diagonal scaling) from `p0`, at most `max_iter` trial steps, on
/// [`crate::lm::run`]. Allocation-free: every matrix is fixed-size.
pub(crate) fn levenberg_marquardt<const D: usize, P: Param<D>>(
    p0: P,
    obs: &Obs,
    max_iter: usize,
) -> Option<Fit<P>> {
    let (jtj, jtr, c) = normal_equations(&p0, obs)?;
    let fitting = Fitting::<P, D> { obs, model: PhantomData };
    let fit = lm::run(&fitting, (p0, jtj, jtr, c), &schedule(max_iter))?;
    Some(Fit { param: fit.param.0, cost: fit.cost })
}

/// Runs 3 iterations from every start, then continues the best two to convergence; the best fit.
pub(crate) fn multi_start<const D: usize, P: Param<D>>(starts: &[P], obs: &Obs) -> Option<Fit<P>> {
    let mut screened: Vec<Fit<P>> = starts.iter().filter_map(|s| levenberg_marquardt(*s, obs, 3)).collect();
    screened.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    screened
        .iter()
        .take(2)
        .filter_map(|f| levenberg_marquardt(f.param, obs, 200))
        .min_by(|a, b| a.cost.total_cmp(&b.cost))
}

/// Scaled-orthographic pose iterated to full perspective (POSIT, DeMenthon & Davis), generalised so that
/// the reference point is the origin of the (normalised) object frame, whose image is solved for.
/// Image points are normalised coordinates `(u − c)/f`. Returns `(R, t)` of `camera_T_object`.
pub(crate) fn posit(obs: &Obs, f: f64, cx: f64, cy: f64) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    // A = [X_i, 1] (n×4): least squares via the 4×4 normal matrix, fixed for all iterations.
    let mut ata = nalgebra::Matrix4::<f64>::zeros();
    for &i in obs.idx {
        let a = obs.x[i] / obs.x[i].w;
        ata += a * a.transpose();
    }
    let ch = ata.cholesky()?;
    let mut rows = Matrix3::identity();
    let mut t = Vector3::new(0.0, 0.0, 1.0);
    let mut eps_scale = 0.0; // ε_i = k·X_i / t_z; zero at the first (weak-perspective) step.
    let mut k = Vector3::zeros();
    for _ in 0..20 {
        let mut bx = Vector4::zeros();
        let mut by = Vector4::zeros();
        for &i in obs.idx {
            let a = obs.x[i] / obs.x[i].w;
            let e = 1.0 + eps_scale * k.dot(&Vector3::new(a.x, a.y, a.z));
            let xn = (obs.u[i].x - cx) / f;
            let yn = (obs.u[i].y - cy) / f;
            bx += a * (xn * e);
            by += a * (yn * e);
        }
        let sx = ch.solve(&bx);
        let sy = ch.solve(&by);
        let ii = Vector3::new(sx.x, sx.y, sx.z);
        let jj = Vector3::new(sy.x, sy.y, sy.z);
        let (ni, nj) = (ii.norm(), jj.norm());
        if !(ni > 0.0 && nj > 0.0) {
            return None;
        }
        let tz = 2.0 / (ni + nj);
        let i_row = ii / ni;
        let j_row = jj / nj;
        let k_new = i_row.cross(&j_row).normalize();
        rows = Matrix3::from_rows(&[i_row.transpose(), j_row.transpose(), k_new.transpose()]);
        t = Vector3::new(sx.w * tz, sy.w * tz, tz);
        let change = (k_new - k).norm() + (1.0 / tz - eps_scale).abs();
        k = k_new;
        eps_scale = 1.0 / tz;
        if change < 1e-10 {
            break;
        }
    }
    // The nearest rotation once, at the end (the iteration only needs k = i × j).
    let r = geometry::rotation::nearest_rotation(&rows);
    (r.iter().all(|v| v.is_finite()) && t.z > 0.0).then_some((r, t))
}

/// The parameter covariance factor `(JᵀJ)⁻¹`; with a unit `gauge` direction `g` (`J g = 0`, the scale of
/// the projective camera), the pseudo-inverse `(JᵀJ + g gᵀ)⁻¹ − g gᵀ`. `None` when `JᵀJ` is singular
/// (a direction the data do not constrain).
pub(crate) fn covariance_factor<const D: usize>(
    jtj: &SMatrix<f64, D, D>,
    gauge: Option<&SVector<f64, D>>,
) -> Option<SMatrix<f64, D, D>> {
    let scale = (0..D).map(|k| jtj[(k, k)]).fold(0.0, f64::max);
    let gg = gauge.map(|g| g * g.transpose()).unwrap_or_else(SMatrix::zeros);
    // Scale-free regularisation check: a pivot far below the largest diagonal entry is a null direction.
    let a = jtj + gg * scale;
    let ch = Cholesky::new(a)?;
    let l = ch.l();
    if (0..D).any(|k| l[(k, k)] * l[(k, k)] < 1e-14 * scale) {
        return None;
    }
    Some(ch.inverse() - gg / scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_pinhole() -> Pinhole {
        Pinhole {
            f: 19.0,
            cx: 0.3,
            cy: -0.2,
            r: Rotation3::new(Vector3::new(0.3, -0.5, 0.2)).into_inner(),
            t: Vector3::new(0.1, -0.2, 12.0),
        }
    }

    fn numeric<const D: usize, P: Param<D>>(p: &P, x: &Vector4<f64>) -> SMatrix<f64, 2, D> {
        let mut j = SMatrix::<f64, 2, D>::zeros();
        for k in 0..D {
            let mut d = SVector::<f64, D>::zeros();
            let h = 1e-6;
            d[k] = h;
            let a = p.retract(&d).unwrap().project(x).unwrap();
            d[k] = -h;
            let b = p.retract(&d).unwrap().project(x).unwrap();
            j.set_column(k, &((a - b) / (2.0 * h)));
        }
        j
    }

    #[test]
    fn jacobians_match_finite_differences() {
        let x = Vector4::new(0.7, -1.1, 0.4, 1.0);
        let p = sample_pinhole();
        let sq = SquarePixels::new(p);
        let (_, j) = sq.project_jacobian(&x).unwrap();
        assert!((j - numeric(&sq, &x)).norm() < 1e-6 * j.norm(), "{j} {}", numeric(&sq, &x));
        let fo = FocalOnly::new(p);
        let (_, j) = fo.project_jacobian(&x).unwrap();
        assert!((j - numeric(&fo, &x)).norm() < 1e-6 * j.norm());
        // The projective one: no renormalisation inside the finite difference (it is scale invariant).
        let pr = Projective(p.matrix() / p.matrix().norm());
        let (_, j) = pr.project_jacobian(&x).unwrap();
        let jn = numeric(&pr, &x);
        // Renormalisation removes the component along m; compare on the complement.
        let m = SVector::<f64, 12>::from_fn(|k, _| pr.0[(k / 4, k % 4)]);
        let proj = SMatrix::<f64, 12, 12>::identity() - m * m.transpose();
        assert!((j * proj - jn * proj).norm() < 1e-6 * j.norm());
        assert!((j * m).norm() < 1e-12 * j.norm(), "no change along the scale direction");
    }

    #[test]
    fn posit_recovers_a_pose_and_lm_converges_from_it() {
        let truth = sample_pinhole();
        let x: Vec<Vector4<f64>> = (0..12)
            .map(|i| {
                let a = i as f64;
                Vector4::new((a * 1.3).sin(), (a * 2.1).cos(), (a * 0.7).sin() * 0.8, 1.0)
            })
            .collect();
        let u: Vec<Vector2<f64>> = x.iter().map(|p| truth.project_point(p).unwrap()).collect();
        let idx: Vec<usize> = (0..12).collect();
        let obs = Obs { x: &x, u: &u, idx: &idx };
        let (r, t) = posit(&obs, truth.f, truth.cx, truth.cy).unwrap();
        assert!((r - truth.r).norm() < 1e-6, "{r} vs {}", truth.r);
        assert!((t - truth.t).norm() < 1e-5 * truth.t.norm());
        // From a wrong focal length, LM finds the exact camera again.
        let (r, t) = posit(&obs, 1.5 * truth.f, truth.cx, truth.cy).unwrap();
        let start = FocalOnly::new(Pinhole { f: 1.5 * truth.f, r, t, ..truth });
        let fit = multi_start(&[start], &obs).unwrap();
        assert!(fit.cost < 1e-20, "{}", fit.cost);
        assert!((fit.param.0.f - truth.f).abs() < 1e-8);
        let start = SquarePixels::new(Pinhole { cx: 0.0, cy: 0.0, ..fit.param.0 });
        let fit = multi_start(&[start], &obs).unwrap();
        assert!((fit.param.0.cx - truth.cx).abs() < 1e-8 && fit.cost < 1e-20);
    }
}
