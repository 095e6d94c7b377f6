//! Starting poses from n ≥ 4 points: iterative weak perspective (POSIT, DeMenthon–Davis), iterative
//! paraperspective (Horaud–Christy–Dornaika, the paper's ref. \[10\]) and coplanar POSIT with both branches
//! (Oberkampf–DeMenthon–Davis). docs/pose.md states the method.
//!
//! Model point 0 is the reference `P₀`; `dᵢ = Pᵢ − P₀`. The perspective correction `εᵢ = k·dᵢ / t_z` is recomputed
//! from `(k, t_z)` whenever needed, so nothing here allocates whatever the number of points.

use super::refine::RigidPose;
use geometry::{Intrinsics, Mat3, Point2, Point3, Vec3};

/// Which approximation of perspective the iteration starts from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Approximation {
    /// Weak perspective (scaled orthographic), POSIT.
    WeakPerspective,
    /// Paraperspective.
    Paraperspective,
}

/// The shape of a model point set, from the scatter `S = Σ dᵢdᵢᵀ` about `P₀`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ModelShape {
    /// `S⁻¹` when the points are not (nearly) coplanar.
    pub s_inv: Option<Mat3>,
    /// `S`.
    pub s: Mat3,
    /// Flatness `≈ √(e₃ / e₁)` (ratio of the thinnest to the widest extent; 0 for coplanar points).
    pub flatness: f64,
    /// Linearity `≈ √(e₂ / e₁)` (0 for collinear points).
    pub linearity: f64,
}

/// The scatter of `model` about its first point and its shape ratios (cheap invariants, no eigen-solver).
pub(crate) fn model_shape(model: &[Point3]) -> ModelShape {
    let p0 = model[0];
    let mut s = Mat3::zeros();
    for p in &model[1..] {
        let d = p - p0;
        s += d * d.transpose();
    }
    let tr = s.trace();
    let m2 = s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(1, 0)] + s[(0, 0)] * s[(2, 2)] - s[(0, 2)] * s[(2, 0)]
        + s[(1, 1)] * s[(2, 2)]
        - s[(1, 2)] * s[(2, 1)];
    let det = s.determinant();
    let (flatness, linearity) = if tr > 0.0 && tr.is_finite() {
        let lin = (m2.max(0.0) / (tr * tr)).sqrt();
        let flat = if m2 > 0.0 { (det.max(0.0) / (m2 * tr)).sqrt() } else { 0.0 };
        (flat, lin)
    } else {
        (0.0, 0.0)
    };
    let s_inv = if flatness > 1e-6 { s.try_inverse() } else { None };
    ModelShape { s_inv, s, flatness, linearity }
}

/// Up to this many points, normalised image coordinates live on the stack.
const STACK_POINTS: usize = 32;

/// Calls `f` with the normalised image coordinates `(x/z, y/z)` of `image` (on the stack for small sets).
fn with_normalized<R>(k: &Intrinsics, image: &[Point2], f: impl FnOnce(&[(f64, f64)]) -> R) -> R {
    let (ifx, ify) = (1.0 / k.fx, 1.0 / k.fy);
    let norm = |q: &Point2| {
        let yn = (q.y - k.cy) * ify;
        ((q.x - k.cx - k.skew * yn) * ifx, yn)
    };
    if image.len() <= STACK_POINTS {
        let mut buf = [(0.0, 0.0); STACK_POINTS];
        for (b, q) in buf.iter_mut().zip(image) {
            *b = norm(q);
        }
        f(&buf[..image.len()])
    } else {
        let v: Vec<(f64, f64)> = image.iter().map(norm).collect();
        f(&v)
    }
}

/// A rotation near `m` (rows i, j, k), by Newton's polar iteration `R ← ½(R + R⁻ᵀ)`; `None` when singular or
/// a reflection.
pub(crate) fn orthonormalize(m: &Mat3) -> Option<Mat3> {
    let mut r = *m;
    if r.determinant() <= 0.0 {
        return None;
    }
    for _ in 0..20 {
        let inv_t = r.try_inverse()?.transpose();
        let next = (r + inv_t) * 0.5;
        let change = (next - r).norm();
        r = next;
        if change < 1e-15 {
            break;
        }
    }
    r.iter().all(|v| v.is_finite()).then_some(r)
}

/// The pose from the rows `i, j, k`, the reference depth `t_z` and the reference image point `(x₀, y₀)`:
/// `t = t_z (x₀, y₀, 1) − R P₀`.
fn assemble(i: &Vec3, j: &Vec3, kk: &Vec3, tz: f64, x0: f64, y0: f64, p0: &Point3) -> Option<RigidPose> {
    let m = Mat3::from_rows(&[i.transpose(), j.transpose(), kk.transpose()]);
    let r = orthonormalize(&m)?;
    let t = Vec3::new(x0, y0, 1.0) * tz - r * p0.coords;
    let pose = RigidPose { r, t };
    pose.is_finite().then_some(pose)
}

/// Iterative POSIT or paraperspective for non-coplanar points (`shape.s_inv` must be `Some`). Returns the
/// pose and the number of iterations, `None` when the iteration breaks down (non-finite or `t_z ≤ 0`).
pub(crate) fn non_coplanar(
    approx: Approximation,
    k: &Intrinsics,
    model: &[Point3],
    image: &[Point2],
    s_inv: &Mat3,
    max_iterations: usize,
    tolerance: f64,
) -> Option<(RigidPose, usize)> {
    with_normalized(k, image, |xy| {
        non_coplanar_normalized(approx, model, xy, s_inv, max_iterations, tolerance)
    })
}

fn non_coplanar_normalized(
    approx: Approximation,
    model: &[Point3],
    xy: &[(f64, f64)],
    s_inv: &Mat3,
    max_iterations: usize,
    tolerance: f64,
) -> Option<(RigidPose, usize)> {
    let p0 = model[0];
    let (x0, y0) = xy[0];
    // k / t_z of the previous iteration: ε = kz · d.
    let mut kz = Vec3::zeros();
    let mut out = None;
    let mut iterations = 0;
    while iterations < max_iterations.max(1) {
        iterations += 1;
        let mut sx = Vec3::zeros();
        let mut sy = Vec3::zeros();
        for (p, &(x, y)) in model[1..].iter().zip(&xy[1..]) {
            let d = p - p0;
            let e1 = 1.0 + kz.dot(&d);
            match approx {
                Approximation::WeakPerspective => {
                    sx += d * (x * e1 - x0);
                    sy += d * (y * e1 - y0);
                }
                Approximation::Paraperspective => {
                    sx += d * ((x - x0) * e1);
                    sy += d * ((y - y0) * e1);
                }
            }
        }
        let ii = s_inv * sx;
        let jj = s_inv * sy;
        let (ni, nj) = (ii.norm(), jj.norm());
        if !(ni > 0.0 && nj > 0.0 && ni.is_finite() && nj.is_finite()) {
            return None;
        }
        let (tz, ri, rj, rk) = match approx {
            Approximation::WeakPerspective => {
                let tz = 2.0 / (ni + nj);
                let ri = ii / ni;
                let rj = jj / nj;
                let rk = ri.cross(&rj);
                let nk = rk.norm();
                if nk <= 0.0 {
                    return None;
                }
                (tz, ri, rj, rk / nk)
            }
            Approximation::Paraperspective => {
                let tz = 0.5 * (((1.0 + x0 * x0) / (ni * ni)).sqrt() + ((1.0 + y0 * y0) / (nj * nj)).sqrt());
                let w = (ii * y0 - jj * x0) * tz;
                let rhs = ii.cross(&jj) * (tz * tz);
                // (I − [w]×)⁻¹ = (I + [w]× + w wᵀ) / (1 + |w|²); the scale does not matter.
                let kk = rhs + w.cross(&rhs) + w * w.dot(&rhs);
                let nk = kk.norm();
                if nk <= 0.0 || !nk.is_finite() {
                    return None;
                }
                let kk = kk / nk;
                (tz, ii * tz + kk * x0, jj * tz + kk * y0, kk)
            }
        };
        if !(tz > 0.0 && tz.is_finite()) {
            return None;
        }
        let new_kz = rk / tz;
        // max |Δε| over the points.
        let dk = new_kz - kz;
        let change = model[1..].iter().map(|p| dk.dot(&(p - p0)).abs()).fold(0.0, f64::max);
        kz = new_kz;
        out = Some((ri, rj, rk, tz));
        if change < tolerance {
            break;
        }
    }
    let (ri, rj, rk, tz) = out?;
    assemble(&ri, &rj, &rk, tz, x0, y0, &p0).map(|p| (p, iterations))
}

/// The two real roots `(λ, μ)`, `−(λ, μ)` of `λ² − μ² = a`, `λ μ = b`.
fn branch_roots(a: f64, b: f64) -> (f64, f64) {
    let r = (a * a + 4.0 * b * b).sqrt();
    let lambda = ((r + a) * 0.5).max(0.0).sqrt();
    let mu = ((r - a) * 0.5).max(0.0).sqrt();
    (lambda, if b < 0.0 { -mu } else { mu })
}

/// Coplanar (or nearly coplanar) POSIT: both branches `I = I₀ ± λu`, `J = J₀ ± μu`, each iterated with its own
/// perspective correction, keeping at each iteration the sign that reprojects better. Returns the two converged
/// branches (entries 0, 1) and their first, weak-perspective poses (entries 2, 3), with iteration counts.
pub(crate) fn coplanar(
    k: &Intrinsics,
    model: &[Point3],
    image: &[Point2],
    shape: &ModelShape,
    max_iterations: usize,
    tolerance: f64,
) -> [Option<(RigidPose, usize)>; 4] {
    with_normalized(k, image, |xy| coplanar_normalized(k, model, image, xy, shape, max_iterations, tolerance))
}

/// One iteration's rows `i`, `j`, `k` of the rotation and the depth `tz` of the reference point.
type Rows = (Vec3, Vec3, Vec3, f64);

/// The model plane of a coplanar point set: the pseudo-inverse of its scatter restricted to the plane, and the
/// plane's normal (the scatter's smallest eigenvector); `None` when the points do not span a plane.
fn model_plane(shape: &ModelShape) -> Option<(Mat3, Vec3)> {
    let eig = shape.s.symmetric_eigen();
    // Sort eigenvalues: the smallest is the plane normal.
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let (e1, e2) = (eig.eigenvalues[idx[0]], eig.eigenvalues[idx[1]]);
    if !(e2 > 0.0 && e1 > 0.0) {
        return None;
    }
    let v1 = eig.eigenvectors.column(idx[0]).into_owned();
    let v2 = eig.eigenvectors.column(idx[1]).into_owned();
    let u = eig.eigenvectors.column(idx[2]).into_owned();
    Some((v1 * v1.transpose() / e1 + v2 * v2.transpose() / e2, u))
}

/// The rows of the candidate `(I, J) = (I0 + s λ u, J0 + s μ u)`, or `None` when they are degenerate.
fn candidate_rows(i0: &Vec3, j0: &Vec3, u: &Vec3, lambda: f64, mu: f64, s: f64) -> Option<Rows> {
    let ii = i0 + u * (s * lambda);
    let jj = j0 + u * (s * mu);
    let (ni, nj) = (ii.norm(), jj.norm());
    if !(ni > 0.0 && nj > 0.0) {
        return None;
    }
    let (ri, rj) = (ii / ni, jj / nj);
    let rk = ri.cross(&rj);
    let nk = rk.norm();
    if nk <= 0.0 {
        return None;
    }
    Some((ri, rj, rk / nk, 2.0 / (ni + nj)))
}

/// The coplanar POSIT iteration of one branch (`sign` picks the branch at the first iteration; after that the
/// candidate that reprojects better continues it). Returns the converged rows with the iteration count, and
/// the first iteration's (weak-perspective) rows.
struct CoplanarBranch<'a> {
    k: &'a Intrinsics,
    model: &'a [Point3],
    image: &'a [Point2],
    xy: &'a [(f64, f64)],
    pinv: Mat3,
    u: Vec3,
}

impl CoplanarBranch<'_> {
    /// The candidate rows of one iteration at the current `kz` (the rotation's third row over `tz`).
    fn iterate(&self, kz: &Vec3, sign: f64, first: bool) -> Option<Rows> {
        let (p0, (x0, y0)) = (self.model[0], self.xy[0]);
        let mut sx = Vec3::zeros();
        let mut sy = Vec3::zeros();
        for (p, &(x, y)) in self.model[1..].iter().zip(&self.xy[1..]) {
            let d = p - p0;
            let e = 1.0 + kz.dot(&d);
            sx += d * (x * e - x0);
            sy += d * (y * e - y0);
        }
        let i0 = self.pinv * sx;
        let j0 = self.pinv * sy;
        let (lambda, mu) = branch_roots(j0.norm_squared() - i0.norm_squared(), -i0.dot(&j0));
        // The two candidates of this iteration; keep the one continuing this branch.
        let mut best: Option<(f64, Rows)> = None;
        for s in [sign, -sign] {
            let Some(rows) = candidate_rows(&i0, &j0, &self.u, lambda, mu, s) else {
                continue;
            };
            let (ri, rj, rk, tz) = rows;
            // Keep the candidate that reprojects better (first iteration: this branch's sign).
            let score = if first {
                if s == sign { 1.0 } else { -1.0 }
            } else {
                // Scored with the rows as they are (orthogonal up to the weak-perspective error): enough
                // to choose a sign, and no orthonormalisation per candidate.
                let r = Mat3::from_rows(&[ri.transpose(), rj.transpose(), rk.transpose()]);
                let pose = RigidPose { r, t: Vec3::new(x0, y0, 1.0) * tz - r * p0.coords };
                -super::refine::sum_squares(self.k, self.model, self.image, &pose)
            };
            if best.is_none_or(|bst| score > bst.0) {
                best = Some((score, rows));
            }
        }
        best.map(|(_, rows)| rows).filter(|rows| rows.3 > 0.0 && rows.3.is_finite())
    }

    /// Runs the branch to convergence: `(final rows and iterations, first iteration's rows)`; the final rows
    /// are `None` when an iteration fails.
    fn run(&self, sign: f64, max_iterations: usize, tolerance: f64) -> (Option<(Rows, usize)>, Option<Rows>) {
        let p0 = self.model[0];
        let mut kz = Vec3::zeros();
        let (mut out, mut weak) = (None, None);
        let mut iterations = 0;
        while iterations < max_iterations.max(1) {
            iterations += 1;
            let Some(rows) = self.iterate(&kz, sign, iterations == 1) else {
                return (None, weak);
            };
            let new_kz = rows.2 / rows.3;
            let dk = new_kz - kz;
            let change = self.model[1..].iter().map(|p| dk.dot(&(p - p0)).abs()).fold(0.0, f64::max);
            kz = new_kz;
            out = Some(rows);
            if iterations == 1 {
                weak = Some(rows);
            }
            if change < tolerance {
                break;
            }
        }
        (out.map(|rows| (rows, iterations)), weak)
    }
}

fn coplanar_normalized(
    k: &Intrinsics,
    model: &[Point3],
    image: &[Point2],
    xy: &[(f64, f64)],
    shape: &ModelShape,
    max_iterations: usize,
    tolerance: f64,
) -> [Option<(RigidPose, usize)>; 4] {
    let Some((pinv, u)) = model_plane(shape) else {
        return [None; 4];
    };
    let (p0, (x0, y0)) = (model[0], xy[0]);
    let branch = CoplanarBranch { k, model, image, xy, pinv, u };
    let mut result = [None; 4];
    for b in 0..2 {
        let sign = if b == 0 { 1.0 } else { -1.0 };
        let (end, weak) = branch.run(sign, max_iterations, tolerance);
        // The weak-perspective pose of this branch, a second start for the refinement.
        result[2 + b] =
            weak.and_then(|(ri, rj, rk, tz)| assemble(&ri, &rj, &rk, tz, x0, y0, &p0)).map(|p| (p, 1));
        result[b] =
            end.and_then(|((ri, rj, rk, tz), n)| assemble(&ri, &rj, &rk, tz, x0, y0, &p0).map(|p| (p, n)));
    }
    result
}
