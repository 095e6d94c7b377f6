//! Hartley-normalised DLT for a 3×4 camera from 3-D ↔ 2-D correspondences, the 6-point minimal solver
//! used inside RANSAC, and the normalising similarities.
//!
//! Object points are centred and scaled to unit RMS distance from their centroid, image points likewise;
//! the DLT rows are `[Xᵀ, 0, −u Xᵀ]`, `[0, Xᵀ, −v Xᵀ]` and `m` is the unit vector minimising `‖A m‖`.
//! It is computed from the 12×12 normal matrix `AᵀA`, assembled in 4×4 blocks, by inverse iteration
//! started from the exact solution of the `‖m₃‖ = 1` problem (a 4×4 Schur complement); a full symmetric
//! eigen-decomposition is the fallback. That is 10x faster than the SVD of the 2n×12 matrix.

use geometry::{Point2, Point3};
use nalgebra::{Matrix3, Matrix3x4, Matrix4, SMatrix, SVector, Vector2, Vector4};

use crate::linalg::Cholesky;

/// `x̄ = s (x − c)` on image points (pixels), to unit RMS distance from the centroid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageNormaliser {
    /// Centroid, pixels.
    pub centre: Vector2<f64>,
    /// Scale, 1/pixels.
    pub scale: f64,
}

impl ImageNormaliser {
    /// The normaliser of a set of image points.
    pub fn new<'a>(points: impl Iterator<Item = &'a Point2> + Clone) -> Self {
        let (sum, n) = points.clone().fold((Vector2::zeros(), 0usize), |a, p| (a.0 + p.coords, a.1 + 1));
        let centre = sum / n.max(1) as f64;
        let ms = points.map(|p| (p.coords - centre).norm_squared()).sum::<f64>() / n.max(1) as f64;
        let scale = if ms > 0.0 { 1.0 / ms.sqrt() } else { 1.0 };
        Self { centre, scale }
    }
    /// The normalised coordinates of a pixel.
    #[inline]
    pub fn apply(&self, p: &Point2) -> Vector2<f64> {
        (p.coords - self.centre) * self.scale
    }
    /// The 3×3 matrix `T` of the normaliser on homogeneous pixels.
    pub fn matrix(&self) -> Matrix3<f64> {
        let s = self.scale;
        Matrix3::new(s, 0.0, -s * self.centre.x, 0.0, s, -s * self.centre.y, 0.0, 0.0, 1.0)
    }
    /// `T⁻¹`.
    pub fn inverse_matrix(&self) -> Matrix3<f64> {
        let s = 1.0 / self.scale;
        Matrix3::new(s, 0.0, self.centre.x, 0.0, s, self.centre.y, 0.0, 0.0, 1.0)
    }
}

/// `X̄ = s (X − c)` on object points (metres), to unit RMS distance from the centroid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectNormaliser {
    /// Centroid, metres.
    pub centre: Point3,
    /// Scale, 1/metres.
    pub scale: f64,
}

impl ObjectNormaliser {
    /// The normaliser of a set of object points.
    pub fn new<'a>(points: impl Iterator<Item = &'a Point3> + Clone) -> Self {
        let (sum, n) =
            points.clone().fold((nalgebra::Vector3::zeros(), 0usize), |a, p| (a.0 + p.coords, a.1 + 1));
        let centre = Point3::from(sum / n.max(1) as f64);
        let ms = points.map(|p| (p - centre).norm_squared()).sum::<f64>() / n.max(1) as f64;
        let scale = if ms > 0.0 { 1.0 / ms.sqrt() } else { 1.0 };
        Self { centre, scale }
    }
    /// The normalised homogeneous coordinates `(s (X − c), 1)`.
    #[inline]
    pub fn apply(&self, p: &Point3) -> Vector4<f64> {
        ((p - self.centre) * self.scale).push(1.0)
    }
    /// The 4×4 matrix `N` of the normaliser.
    pub fn matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity() * self.scale;
        m[(3, 3)] = 1.0;
        for i in 0..3 {
            m[(i, 3)] = -self.scale * self.centre[i];
        }
        m
    }
}

type M12 = SMatrix<f64, 12, 12>;
type V12 = SVector<f64, 12>;

fn to_matrix(m: &V12) -> Matrix3x4<f64> {
    Matrix3x4::from_fn(|r, c| m[4 * r + c])
}

/// The DLT normal matrix `AᵀA` of the given normalised correspondences.
fn normal_matrix(x: &[Vector4<f64>], u: &[Vector2<f64>], idx: &[usize]) -> M12 {
    let mut s = Matrix4::zeros();
    let mut su = Matrix4::zeros();
    let mut sv = Matrix4::zeros();
    let mut sw = Matrix4::zeros();
    for &i in idx {
        let xx = x[i] * x[i].transpose();
        let (a, b) = (u[i].x, u[i].y);
        s += xx;
        su += xx * a;
        sv += xx * b;
        sw += xx * (a * a + b * b);
    }
    let mut ata = M12::zeros();
    ata.fixed_view_mut::<4, 4>(0, 0).copy_from(&s);
    ata.fixed_view_mut::<4, 4>(4, 4).copy_from(&s);
    ata.fixed_view_mut::<4, 4>(0, 8).copy_from(&(-su));
    ata.fixed_view_mut::<4, 4>(8, 0).copy_from(&(-su));
    ata.fixed_view_mut::<4, 4>(4, 8).copy_from(&(-sv));
    ata.fixed_view_mut::<4, 4>(8, 4).copy_from(&(-sv));
    ata.fixed_view_mut::<4, 4>(8, 8).copy_from(&sw);
    ata
}

/// Inverse iteration for the eigenvector of the smallest eigenvalue of a symmetric PSD `A`, from `v`
/// (unit); `None` when it does not converge to `1e-13` in 40 steps.
fn inverse_iteration<const N: usize>(a: &[[f64; N]; N], mut v: [f64; N]) -> Option<[f64; N]> {
    let trace: f64 = (0..N).map(|i| a[i][i]).sum();
    let mut shifted = *a;
    for i in 0..N {
        shifted[i][i] += 1e-13 * trace;
    }
    let l = Cholesky::new(&shifted)?;
    for _ in 0..40 {
        let mut w = v;
        l.solve_in_place(&mut w);
        let n = w.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(n.is_finite() && n > 0.0) {
            return None;
        }
        let dot: f64 = w.iter().zip(&v).map(|(a, b)| a * b).sum();
        let sign = if dot < 0.0 { -1.0 / n } else { 1.0 / n };
        let mut change = 0.0;
        for i in 0..N {
            let wi = w[i] * sign;
            change += (wi - v[i]) * (wi - v[i]);
            v[i] = wi;
        }
        if change < 1e-26 {
            return Some(v);
        }
    }
    None
}

fn to_array<const N: usize>(m: &SMatrix<f64, N, N>) -> [[f64; N]; N] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

/// The unit vector minimising `mᵀ A m` for a symmetric positive semi-definite 12×12 `A`.
fn smallest_eigenvector(ata: &M12) -> Option<V12> {
    let s = ata.fixed_view::<4, 4>(0, 0).into_owned();
    let su = -ata.fixed_view::<4, 4>(0, 8).into_owned();
    let sv = -ata.fixed_view::<4, 4>(4, 8).into_owned();
    let sw = ata.fixed_view::<4, 4>(8, 8).into_owned();
    // Start: minimise over m₁, m₂ exactly for a given m₃ (S m₁ = S_u m₃), then the 4×4 Schur complement.
    let start = Cholesky::new(&to_array(&s)).and_then(|l| {
        let solve_cols = |m: &nalgebra::Matrix4<f64>| {
            let mut out = nalgebra::Matrix4::zeros();
            for c in 0..4 {
                let mut b = [m[(0, c)], m[(1, c)], m[(2, c)], m[(3, c)]];
                l.solve_in_place(&mut b);
                out.set_column(c, &Vector4::from(b));
            }
            out
        };
        let a = solve_cols(&su);
        let b = solve_cols(&sv);
        let q = sw - su * a - sv * b;
        let q = (q + q.transpose()) * 0.5;
        let m3 = Vector4::from(inverse_iteration(&to_array(&q), [0.0, 0.0, 0.0, 1.0])?);
        let m1 = a * m3;
        let m2 = b * m3;
        let mut v = V12::zeros();
        v.fixed_rows_mut::<4>(0).copy_from(&m1);
        v.fixed_rows_mut::<4>(4).copy_from(&m2);
        v.fixed_rows_mut::<4>(8).copy_from(&m3);
        let n = v.norm();
        (n.is_finite() && n > 0.0).then(|| v / n)
    });
    if let Some(v) = start {
        let v0: [f64; 12] = std::array::from_fn(|i| v[i]);
        if let Some(v) = inverse_iteration(&to_array(ata), v0) {
            return Some(V12::from(v));
        }
    }
    // Fallback: a full symmetric eigen-decomposition.
    let eig = ata.symmetric_eigen();
    let v = eig.eigenvectors.column(eig.eigenvalues.imin()).into_owned();
    v.iter().all(|c| c.is_finite()).then_some(v)
}

/// The normalised DLT on `idx` (at least 6) of normalised correspondences; `None` when degenerate.
pub(crate) fn dlt_normalised(
    x: &[Vector4<f64>],
    u: &[Vector2<f64>],
    idx: &[usize],
) -> Option<Matrix3x4<f64>> {
    if idx.len() < 6 {
        return None;
    }
    let ata = normal_matrix(x, u, idx);
    smallest_eigenvector(&ata).map(|m| to_matrix(&m))
}

/// The minimal solver: the null vector of the 11 equations of 5½ correspondences (the `u` and `v`
/// equations of the first five, the `u` equation of the sixth). With `X₄` the first four points (rows),
/// the first eight equations give `m₁ = X₄⁻¹ diag(u₁..u₄) X₄ m₃` and `m₂ = X₄⁻¹ diag(v₁..v₄) X₄ m₃`;
/// the remaining three are linear in `m₃`, whose null vector is their 4-D cross product. `None` when the
/// first four points are coplanar or the three equations are dependent.
pub(crate) fn dlt_minimal(
    x: &[Vector4<f64>],
    u: &[Vector2<f64>],
    sample: &[usize],
) -> Option<Matrix3x4<f64>> {
    debug_assert!(sample.len() >= 6);
    let x4 = Matrix4::from_rows(&[
        x[sample[0]].transpose(),
        x[sample[1]].transpose(),
        x[sample[2]].transpose(),
        x[sample[3]].transpose(),
    ]);
    let det = x4.determinant();
    if det.abs() < 1e-9 {
        return None;
    }
    let x4_inv = x4.try_inverse()?;
    let du = Vector4::new(u[sample[0]].x, u[sample[1]].x, u[sample[2]].x, u[sample[3]].x);
    let dv = Vector4::new(u[sample[0]].y, u[sample[1]].y, u[sample[2]].y, u[sample[3]].y);
    // Equation x_kᵀ m₁ − u_k x_kᵀ m₃ = 0 with m₁ = X₄⁻¹ diag(d) X₄ m₃: the row X₄ᵀ diag(d) X₄⁻ᵀ x_k − u_k x_k.
    let row = |k: usize, d: &Vector4<f64>, uk: f64| -> Vector4<f64> {
        let xk = &x[sample[k]];
        let y = x4_inv.transpose() * xk;
        x4.transpose() * d.component_mul(&y) - xk * uk
    };
    let a = row(4, &du, u[sample[4]].x);
    let b = row(4, &dv, u[sample[4]].y);
    let c = row(5, &du, u[sample[5]].x);
    // 4-D cross product: m₃_i = (−1)^i det(minor without column i).
    const COLS: [[usize; 3]; 4] = [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]];
    let minor = |i: usize| -> f64 {
        let cols = COLS[i];
        Matrix3::new(
            a[cols[0]], a[cols[1]], a[cols[2]], b[cols[0]], b[cols[1]], b[cols[2]], c[cols[0]], c[cols[1]],
            c[cols[2]],
        )
        .determinant()
    };
    let m3 = Vector4::new(minor(0), -minor(1), minor(2), -minor(3));
    let n3 = m3.norm();
    if !(n3.is_finite() && n3 > 1e-300) {
        return None;
    }
    let m3 = m3 / n3;
    let xm = x4 * m3;
    let m1 = x4_inv * du.component_mul(&xm);
    let m2 = x4_inv * dv.component_mul(&xm);
    let m = Matrix3x4::from_rows(&[m1.transpose(), m2.transpose(), m3.transpose()]);
    let n = m.norm();
    (n.is_finite() && n > 0.0).then(|| m / n)
}

/// Squared residual (normalised image units) of correspondence `i` under a normalised camera.
#[inline]
pub(crate) fn residual_sq(m: &Matrix3x4<f64>, x: &Vector4<f64>, u: &Vector2<f64>) -> f64 {
    let p = m * x;
    if p.z.abs() < 1e-12 {
        return f64::INFINITY;
    }
    let iz = 1.0 / p.z;
    (p.x * iz - u.x).powi(2) + (p.y * iz - u.y).powi(2)
}

/// Normalised correspondences (object homogeneous 4-vectors, image 2-vectors) with their normalisers.
#[derive(Debug, Clone)]
pub(crate) struct Normalised {
    pub x: Vec<Vector4<f64>>,
    pub u: Vec<Vector2<f64>>,
    pub object: ObjectNormaliser,
    pub image: ImageNormaliser,
}

impl Normalised {
    pub fn new(object: &[Point3], image: &[Point2]) -> Self {
        let on = ObjectNormaliser::new(object.iter());
        let im = ImageNormaliser::new(image.iter());
        Self {
            x: object.iter().map(|p| on.apply(p)).collect(),
            u: image.iter().map(|p| im.apply(p)).collect(),
            object: on,
            image: im,
        }
    }

    /// The camera on original coordinates (metres → pixels) of a camera on normalised ones.
    pub fn denormalise(&self, m: &Matrix3x4<f64>) -> Matrix3x4<f64> {
        self.image.inverse_matrix() * m * self.object.matrix()
    }
}

/// The Hartley-normalised DLT camera `x ∝ C (X, 1)` (object metres → pixels) from `n ≥ 6` pairs;
/// `None` when the pairs are degenerate (fewer than 6, coplanar, not finite).
pub fn dlt(object: &[Point3], image: &[Point2]) -> Option<Matrix3x4<f64>> {
    if object.len() != image.len() || object.len() < 6 {
        return None;
    }
    let nz = Normalised::new(object, image);
    let idx: Vec<usize> = (0..object.len()).collect();
    let m = dlt_normalised(&nz.x, &nz.u, &idx)?;
    Some(nz.denormalise(&m))
}

/// The same DLT through the SVD of the full `2n × 12` matrix: a slow reference for tests.
pub fn dlt_svd(object: &[Point3], image: &[Point2]) -> Option<Matrix3x4<f64>> {
    if object.len() != image.len() || object.len() < 6 {
        return None;
    }
    let nz = Normalised::new(object, image);
    let n = object.len();
    let mut a = nalgebra::DMatrix::<f64>::zeros(2 * n, 12);
    for i in 0..n {
        for j in 0..4 {
            a[(2 * i, j)] = nz.x[i][j];
            a[(2 * i, 8 + j)] = -nz.u[i].x * nz.x[i][j];
            a[(2 * i + 1, 4 + j)] = nz.x[i][j];
            a[(2 * i + 1, 8 + j)] = -nz.u[i].y * nz.x[i][j];
        }
    }
    let svd = a.svd(false, true);
    let vt = svd.v_t?;
    let k = svd.singular_values.imin();
    let m = Matrix3x4::from_fn(|r, c| vt[(k, 4 * r + c)]);
    Some(nz.denormalise(&m))
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::{Intrinsics, Pose, ProjectiveCamera, Vec3};
    use rand::{RngExt, SeedableRng};

    fn same_up_to_scale(a: &Matrix3x4<f64>, b: &Matrix3x4<f64>) -> f64 {
        let a = a / a.norm();
        let b = b / b.norm();
        (a - b).norm().min((a + b).norm())
    }

    fn scene(seed: u64, n: usize, noise: f64) -> (Vec<Point3>, Vec<Point2>, Matrix3x4<f64>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let k = Intrinsics::new(800.0, 810.0, 330.0, 235.0, 640, 480).matrix();
        let axis =
            Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        let pose = Pose::new(Vec3::new(0.02, -0.01, 0.6), axis);
        let cam = ProjectiveCamera::from_parts(&k, &pose);
        let obj = testkit::pose_setup::cube_points(&mut rng, n, 0.05);
        let img = obj
            .iter()
            .map(|p| {
                let q = cam.project(p).unwrap();
                Point2::new(
                    q.x + noise * rng.random_range(-1.0..1.0),
                    q.y + noise * rng.random_range(-1.0..1.0),
                )
            })
            .collect();
        (obj, img, cam.matrix)
    }

    #[test]
    fn noise_free_dlt_is_exact_and_matches_svd() {
        for seed in 0..20 {
            let (obj, img, truth) = scene(seed, 6 + seed as usize, 0.0);
            let m = dlt(&obj, &img).unwrap();
            assert!(same_up_to_scale(&m, &truth) < 1e-9, "seed {seed}");
            let r = dlt_svd(&obj, &img).unwrap();
            assert!(same_up_to_scale(&m, &r) < 1e-9);
        }
    }

    #[test]
    fn noisy_dlt_matches_the_svd_reference() {
        for seed in 0..20 {
            let (obj, img, _) = scene(100 + seed, 6 + 2 * seed as usize, 1.0);
            let m = dlt(&obj, &img).unwrap();
            let r = dlt_svd(&obj, &img).unwrap();
            assert!(same_up_to_scale(&m, &r) < 1e-8, "seed {seed}: {}", same_up_to_scale(&m, &r));
        }
    }

    #[test]
    fn minimal_solver_is_exact_noise_free_and_rejects_degenerate_samples() {
        let (obj, img, truth) = scene(5, 6, 0.0);
        let nz = Normalised::new(&obj, &img);
        let m = dlt_minimal(&nz.x, &nz.u, &[0, 1, 2, 3, 4, 5]).unwrap();
        assert!(same_up_to_scale(&nz.denormalise(&m), &truth) < 1e-9);
        // Coplanar object points: no unique camera.
        let flat: Vec<Point3> = obj.iter().map(|p| Point3::new(p.x, p.y, 0.0)).collect();
        let nz = Normalised::new(&flat, &img);
        assert!(dlt_minimal(&nz.x, &nz.u, &[0, 1, 2, 3, 4, 5]).is_none());
        assert!(dlt(&obj[..5], &img[..5]).is_none());
    }
}
