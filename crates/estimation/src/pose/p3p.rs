//! The minimal pose problem, P3P, after the structure of Lambda Twist (Persson & Nordberg, ECCV 2018): the
//! three distance constraints on the depths `Λ = (λ₁, λ₂, λ₃)` along the unit rays `yᵢ` are quadrics
//! `ΛᵀMᵢⱼΛ = aᵢⱼ`; two homogeneous combinations `D₁ = a₂₃M₁₂ − a₁₂M₂₃` and `D₂ = a₂₃M₁₃ − a₁₃M₂₃` both vanish at
//! `Λ`, so does every `D₀ = D₁ + γD₂`. A root of the cubic `det(D₁ + γD₂) = 0` makes `D₀` a degenerate conic,
//! a pair of planes through the origin; on each plane the remaining quadric gives the rays, the distance sum
//! the scale. Up to four solutions, each polished by Gauss–Newton on the three constraints. Derived for this
//! project from that structure and checked against noise-free data (tests below).

use super::refine::RigidPose;
use geometry::{Mat3, Point3, Vec3};
use nalgebra::Vector2;

/// The adjugate (transposed cofactor matrix) of a 3×3 matrix.
fn adjugate(m: &Mat3) -> Mat3 {
    let c =
        |r0: usize, r1: usize, c0: usize, c1: usize| m[(r0, c0)] * m[(r1, c1)] - m[(r0, c1)] * m[(r1, c0)];
    Mat3::new(
        c(1, 2, 1, 2),
        -c(0, 2, 1, 2),
        c(0, 1, 1, 2),
        -c(1, 2, 0, 2),
        c(0, 2, 0, 2),
        -c(0, 1, 0, 2),
        c(1, 2, 0, 1),
        -c(0, 2, 0, 1),
        c(0, 1, 0, 1),
    )
}

/// The real roots of `c₃x³ + c₂x² + c₁x + c₀` (degree dropping when leading coefficients vanish), each
/// polished by two Newton steps. Returns the roots and their count.
pub(crate) fn real_roots_cubic(c3: f64, c2: f64, c1: f64, c0: f64) -> ([f64; 3], usize) {
    let mut out = [0.0; 3];
    let scale = c3.abs().max(c2.abs()).max(c1.abs()).max(c0.abs());
    if !(scale > 0.0 && scale.is_finite()) {
        return (out, 0);
    }
    let n;
    if c3.abs() <= 1e-14 * scale {
        // Quadratic.
        if c2.abs() <= 1e-14 * scale {
            if c1 == 0.0 {
                return (out, 0);
            }
            out[0] = -c0 / c1;
            return (out, 1);
        }
        let disc = c1 * c1 - 4.0 * c2 * c0;
        if disc < 0.0 {
            return (out, 0);
        }
        let q = -0.5 * (c1 + c1.signum() * disc.sqrt());
        out[0] = q / c2;
        out[1] = if q != 0.0 { c0 / q } else { out[0] };
        return (out, 2);
    }
    let (a, b, c) = (c2 / c3, c1 / c3, c0 / c3);
    // Depressed cubic x = t − a/3: t³ + p t + q = 0.
    let p = b - a * a / 3.0;
    let q = 2.0 * a * a * a / 27.0 - a * b / 3.0 + c;
    let disc = q * q / 4.0 + p * p * p / 27.0;
    if disc > 0.0 {
        let s = disc.sqrt();
        let u = (-q / 2.0 + s).cbrt();
        let v = (-q / 2.0 - s).cbrt();
        out[0] = u + v - a / 3.0;
        n = 1;
    } else {
        // Three real roots (trigonometric form).
        let r = (-p / 3.0).max(0.0).sqrt();
        if r == 0.0 {
            out[0] = -a / 3.0;
            n = 1;
        } else {
            let phi = (-q / (2.0 * r * r * r)).clamp(-1.0, 1.0).acos();
            for (k, o) in out.iter_mut().enumerate() {
                *o = 2.0 * r * ((phi + 2.0 * std::f64::consts::PI * k as f64) / 3.0).cos() - a / 3.0;
            }
            n = 3;
        }
    }
    for x in out.iter_mut().take(n) {
        for _ in 0..2 {
            let f = ((c3 * *x + c2) * *x + c1) * *x + c0;
            let df = (3.0 * c3 * *x + 2.0 * c2) * *x + c1;
            if df != 0.0 {
                let step = f / df;
                if step.is_finite() {
                    *x -= step;
                }
            }
        }
    }
    (out, n)
}

/// The two null directions `(α, β)` of the 2×2 quadratic form `[[f11, f12], [f12, f22]]`, when real.
fn form_nulls(f11: f64, f12: f64, f22: f64) -> Option<[Vector2<f64>; 2]> {
    let disc = f12 * f12 - f11 * f22;
    if disc < 0.0 {
        return None;
    }
    let sd = disc.sqrt();
    Some(if f11.abs() >= f22.abs() {
        [Vector2::new(-(f12 + sd), f11), Vector2::new(-(f12 - sd), f11)]
    } else {
        [Vector2::new(f22, -(f12 + sd)), Vector2::new(f22, -(f12 - sd))]
    })
}

/// Two unit vectors completing `n` (unit) to an orthonormal basis.
fn plane_basis(n: &Vec3) -> (Vec3, Vec3) {
    let a = if n.x.abs() < 0.9 { Vec3::x() } else { Vec3::y() };
    let b1 = n.cross(&a).normalize();
    (b1, n.cross(&b1))
}

/// The P3P equations `λᵢ² + λⱼ² − 2bᵢⱼλᵢλⱼ = aᵢⱼ` for the depths `λ` along the rays: `bᵢⱼ` the rays'
/// cosines, `aᵢⱼ` the squared model distances, written as the quadrics `λᵀ Mᵢⱼ λ = aᵢⱼ`.
struct P3pEquations {
    /// `(b12, b13, b23)`.
    b: (f64, f64, f64),
    /// `(a12, a13, a23)`.
    a: (f64, f64, f64),
    /// `D1 = M12 a23 − M23 a12` and `D2 = M13 a23 − M23 a13`: both vanish on every solution.
    d1: Mat3,
    d2: Mat3,
    /// `M12 + M13 + M23` and `a12 + a13 + a23`, which fix the scale of a solution direction.
    msum: Mat3,
    asum: f64,
}

impl P3pEquations {
    /// The equations, or `None` for a degenerate (collinear or coincident) model triangle.
    fn new(y: &[Vec3; 3], x: &[Point3; 3]) -> Option<Self> {
        let (b12, b13, b23) = (y[0].dot(&y[1]), y[0].dot(&y[2]), y[1].dot(&y[2]));
        let a12 = (x[0] - x[1]).norm_squared();
        let a13 = (x[0] - x[2]).norm_squared();
        let a23 = (x[1] - x[2]).norm_squared();
        let area = (x[1] - x[0]).cross(&(x[2] - x[0])).norm_squared();
        let amax = a12.max(a13).max(a23);
        if amax.is_nan() || amax <= 0.0 || area <= 1e-16 * amax * amax {
            return None;
        }
        let m12 = Mat3::new(1.0, -b12, 0.0, -b12, 1.0, 0.0, 0.0, 0.0, 0.0);
        let m13 = Mat3::new(1.0, 0.0, -b13, 0.0, 0.0, 0.0, -b13, 0.0, 1.0);
        let m23 = Mat3::new(0.0, 0.0, 0.0, 0.0, 1.0, -b23, 0.0, -b23, 1.0);
        Some(Self {
            b: (b12, b13, b23),
            a: (a12, a13, a23),
            d1: m12 * a23 - m23 * a12,
            d2: m13 * a23 - m23 * a13,
            msum: m12 + m13 + m23,
            asum: a12 + a13 + a23,
        })
    }

    /// The pair of planes through the origin that the degenerate conic `D1 + γ D2` splits into, for the root
    /// `γ` of `det(D1 + γ D2) = 0` whose planes are best separated.
    fn plane_pair(&self) -> Option<[Vec3; 2]> {
        let (d1, d2) = (&self.d1, &self.d2);
        // det(D1 + γ D2) = det D1 + γ tr(adj(D1) D2) + γ² tr(D1 adj(D2)) + γ³ det D2.
        let c0 = d1.determinant();
        let c1 = (adjugate(d1) * d2).trace();
        let c2 = (d1 * adjugate(d2)).trace();
        let c3 = d2.determinant();
        let (roots, nroots) = real_roots_cubic(c3, c2, c1, c0);
        let mut planes = None;
        let mut best_disc = 0.0;
        for &gamma in &roots[..nroots] {
            if let Some((pair, disc)) = split_degenerate_conic(&(d1 + d2 * gamma))
                && disc > best_disc
            {
                planes = Some(pair);
                best_disc = disc;
            }
        }
        planes
    }

    /// The positive depth vectors `λ` on the plane with normal `n`, appended to `lambdas[..*nl]`.
    fn depths_on_plane(&self, n: &Vec3, lambdas: &mut [Vec3; 4], nl: &mut usize) {
        if !n.iter().all(|v| v.is_finite()) {
            return;
        }
        let (b1, b2) = plane_basis(n);
        // D1 and D2 are proportional on the plane; use the larger restriction.
        let restrict = |d: &Mat3| (b1.dot(&(d * b1)), b1.dot(&(d * b2)), b2.dot(&(d * b2)));
        let f_a = restrict(&self.d1);
        let f_b = restrict(&self.d2);
        let mag = |f: &(f64, f64, f64)| f.0.abs() + f.1.abs() + f.2.abs();
        let f = if mag(&f_a) >= mag(&f_b) { f_a } else { f_b };
        let Some(dirs) = form_nulls(f.0, f.1, f.2) else {
            return;
        };
        for dvec in dirs {
            let d = b1 * dvec.x + b2 * dvec.y;
            let quad = d.dot(&(self.msum * d));
            if quad.is_nan() || quad <= 0.0 {
                continue;
            }
            let mut l = d * (self.asum / quad).sqrt();
            if l.x < 0.0 {
                l = -l;
            }
            if l.x <= 0.0 || l.y <= 0.0 || l.z <= 0.0 {
                continue;
            }
            let (b12, b13, b23) = self.b;
            let (a12, a13, a23) = self.a;
            let l = polish(l, b12, b13, b23, a12, a13, a23);
            if l.iter().all(|v| *v > 0.0 && v.is_finite())
                && lambdas[..*nl].iter().all(|o| (o - l).norm() > 1e-9 * l.norm())
                && *nl < 4
            {
                lambdas[*nl] = l;
                *nl += 1;
            }
        }
    }
}

/// The two planes (unit normals) of a degenerate conic `D0` (rank 2) and how well they are separated (the
/// normalized discriminant of `D0` restricted to the plane orthogonal to its null vector), or `None` when the
/// conic is not a real pair of planes.
fn split_degenerate_conic(d0: &Mat3) -> Option<([Vec3; 2], f64)> {
    // Null vector: the largest cross product of two rows.
    let r0 = d0.row(0).transpose();
    let r1 = d0.row(1).transpose();
    let r2 = d0.row(2).transpose();
    let cands = [r0.cross(&r1), r0.cross(&r2), r1.cross(&r2)];
    let e3 = cands.iter().max_by(|a, b| a.norm_squared().total_cmp(&b.norm_squared()))?;
    let ne = e3.norm();
    if !(ne > 0.0 && ne.is_finite()) {
        return None;
    }
    let e3 = e3 / ne;
    let (p, q) = plane_basis(&e3);
    let (f11, f12, f22) = (p.dot(&(d0 * p)), p.dot(&(d0 * q)), q.dot(&(d0 * q)));
    let norm = f11.abs() + f12.abs() + f22.abs();
    if norm.is_nan() || norm <= 0.0 {
        return None;
    }
    let disc = (f12 * f12 - f11 * f22) / (norm * norm);
    let [u, v] = form_nulls(f11, f12, f22)?;
    // Line (α, β) in the (p, q) plane ⇒ plane normal ⊥ (α p + β q) and ⊥ e3.
    let n1 = e3.cross(&(p * u.x + q * u.y));
    let n2 = e3.cross(&(p * v.x + q * v.y));
    Some(([n1.normalize(), n2.normalize()], disc))
}

/// Up to four poses `camera_T_model` mapping the three model points onto the three unit rays `y` (camera
/// frame). Returns the poses and their count.
pub(crate) fn p3p(y: &[Vec3; 3], x: &[Point3; 3]) -> ([RigidPose; 4], usize) {
    let mut out = [RigidPose { r: Mat3::identity(), t: Vec3::zeros() }; 4];
    let Some(planes) = P3pEquations::new(y, x).and_then(|eq| eq.plane_pair().map(|pl| (eq, pl))) else {
        return (out, 0);
    };
    let (eq, planes) = planes;
    let mut lambdas: [Vec3; 4] = [Vec3::zeros(); 4];
    let mut nl = 0;
    for n in &planes {
        eq.depths_on_plane(n, &mut lambdas, &mut nl);
    }
    let mut count = 0;
    for l in &lambdas[..nl] {
        let c = [y[0] * l.x, y[1] * l.y, y[2] * l.z];
        if let Some(pose) = align_triangles(&c, x) {
            out[count] = pose;
            count += 1;
        }
    }
    (out, count)
}

/// Gauss–Newton on `λᵢ² + λⱼ² − 2bᵢⱼλᵢλⱼ = aᵢⱼ`, kept only while it reduces the residual.
fn polish(mut l: Vec3, b12: f64, b13: f64, b23: f64, a12: f64, a13: f64, a23: f64) -> Vec3 {
    let res = |l: &Vec3| {
        Vec3::new(
            l.x * l.x + l.y * l.y - 2.0 * b12 * l.x * l.y - a12,
            l.x * l.x + l.z * l.z - 2.0 * b13 * l.x * l.z - a13,
            l.y * l.y + l.z * l.z - 2.0 * b23 * l.y * l.z - a23,
        )
    };
    let mut r = res(&l);
    for _ in 0..5 {
        let j = Mat3::new(
            2.0 * (l.x - b12 * l.y),
            2.0 * (l.y - b12 * l.x),
            0.0,
            2.0 * (l.x - b13 * l.z),
            0.0,
            2.0 * (l.z - b13 * l.x),
            0.0,
            2.0 * (l.y - b23 * l.z),
            2.0 * (l.z - b23 * l.y),
        );
        let Some(ji) = j.try_inverse() else { break };
        let next = l - ji * r;
        let rn = res(&next);
        if rn.norm_squared() < r.norm_squared() {
            l = next;
            r = rn;
        } else {
            break;
        }
    }
    l
}

/// The rigid transform mapping the model triangle `x` onto the camera-frame triangle `c` (orthonormal frames
/// built on both, translation through the centroids).
fn align_triangles(c: &[Vec3; 3], x: &[Point3; 3]) -> Option<RigidPose> {
    let frame = |p0: &Vec3, p1: &Vec3, p2: &Vec3| -> Option<Mat3> {
        let e1 = (p1 - p0).try_normalize(1e-300)?;
        let e3 = e1.cross(&(p2 - p0)).try_normalize(1e-300)?;
        let e2 = e3.cross(&e1);
        Some(Mat3::from_columns(&[e1, e2, e3]))
    };
    let fc = frame(&c[0], &c[1], &c[2])?;
    let fw = frame(&x[0].coords, &x[1].coords, &x[2].coords)?;
    let r = fc * fw.transpose();
    let cc = (c[0] + c[1] + c[2]) / 3.0;
    let cw = (x[0].coords + x[1].coords + x[2].coords) / 3.0;
    let pose = RigidPose { r, t: cc - r * cw };
    pose.is_finite().then_some(pose)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn cubic_roots() {
        // (x − 1)(x + 2)(x − 3) = x³ − 2x² − 5x + 6.
        let (r, n) = real_roots_cubic(1.0, -2.0, -5.0, 6.0);
        assert_eq!(n, 3);
        let mut r = r;
        r.sort_by(f64::total_cmp);
        assert!((r[0] + 2.0).abs() < 1e-12 && (r[1] - 1.0).abs() < 1e-12 && (r[2] - 3.0).abs() < 1e-12);
        // x³ + x + 1: one real root.
        let (r, n) = real_roots_cubic(2.0, 0.0, 2.0, 2.0);
        assert_eq!(n, 1);
        assert!((r[0].powi(3) + r[0] + 1.0).abs() < 1e-12);
        // Degenerate to a quadratic: x² − 1.
        let (_, n) = real_roots_cubic(0.0, 1.0, 0.0, -1.0);
        assert_eq!(n, 2);
    }

    #[test]
    fn noise_free_triangles_are_solved_exactly() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut found = 0;
        let trials = 2000;
        for _ in 0..trials {
            let x: [Point3; 3] = std::array::from_fn(|_| {
                Point3::new(
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.1..0.1),
                )
            });
            let w = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let truth = RigidPose {
                r: nalgebra::Rotation3::from_scaled_axis(w).into_inner(),
                t: Vec3::new(
                    rng.random_range(-0.2..0.2),
                    rng.random_range(-0.2..0.2),
                    rng.random_range(0.5..1.5),
                ),
            };
            let y: [Vec3; 3] = std::array::from_fn(|i| (truth.r * x[i].coords + truth.t).normalize());
            let (sols, n) = p3p(&y, &x);
            // Every solution reprojects onto the rays.
            for s in &sols[..n] {
                for i in 0..3 {
                    let c = s.r * x[i].coords + s.t;
                    assert!((c.normalize() - y[i]).norm() < 1e-7, "a solution off the rays");
                }
            }
            if sols[..n].iter().any(|s| (s.r - truth.r).norm() < 1e-8 && (s.t - truth.t).norm() < 1e-8) {
                found += 1;
            }
        }
        // Near-degenerate random triangles (almost collinear, rays almost parallel) may lose precision.
        assert!(found >= trials * 999 / 1000, "{found} of {trials}");
    }
}
