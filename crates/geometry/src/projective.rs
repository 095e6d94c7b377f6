//! The projective basis of the paper (section 2): five object points `A_1..A_5` are sent to the canonical
//! basis `C_1..C_5 = (0,0,0,1), (1,0,0,1), (0,1,0,1), (0,0,1,1), (1,1,1,1)` by a 4×4 matrix `P`,
//! `ρ_i C_i = P A_i`. Any other point (an object vertex, a gripper mark `D B_j`) then has the projective
//! coordinates `X^p = P X`, which a 3×4 camera `M` maps to the image: `x ∝ M X^p`.
//!
//! Degeneracy is measured after centring the points on their centroid and scaling them to unit RMS distance
//! from it: a 4-subset is *coplanar* when `|det [Ā_a Ā_b Ā_c Ā_d]|` (homogeneous, last coordinate 1, i.e.
//! six times the tetrahedron's volume in units of the RMS radius) is below [`COPLANARITY_TOLERANCE`], and a
//! triple is *collinear* when twice its triangle's area, in the same units, is below
//! [`COLLINEARITY_TOLERANCE`].

use crate::Point3;
use nalgebra::{Matrix3, Matrix4, SMatrix, Vector4};

/// Relative tolerance for four basis points being coplanar: six times the tetrahedron's volume, in units
/// of the point set's RMS radius (cubed). A regular tetrahedron inscribed in the unit sphere scores 3.08.
pub const COPLANARITY_TOLERANCE: f64 = 1e-6;
/// Relative tolerance for three basis points being collinear: twice the triangle's area, in units of the
/// point set's RMS radius (squared). An equilateral triangle inscribed in the unit circle scores 2.6.
pub const COLLINEARITY_TOLERANCE: f64 = 1e-6;
/// Up to this many points, the best-conditioned five are found by exhaustive search (`C(15,5) = 3003`
/// subsets); above it by a greedy choice improved by single swaps until no swap helps.
pub const EXHAUSTIVE_SEARCH_MAX_POINTS: usize = 15;

/// Why a projective basis cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProjectiveError {
    /// Fewer points than needed.
    #[error("{got} object points given, at least {needed} are needed")]
    TooFewPoints {
        /// How many are needed.
        needed: usize,
        /// How many were given.
        got: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("object point {index} has a non-finite coordinate")]
    NotFinite {
        /// Index of the point in the input.
        index: usize,
    },
    /// The points' extent is zero or overflows (all points equal, or coordinates near `f64::MAX`).
    #[error("the object points have no usable extent (RMS distance from their centroid {0:e} m)")]
    BadExtent(f64),
    /// Three of the chosen basis points are collinear (no five points of the set avoid it).
    #[error(
        "object points {indices:?} are collinear (relative area {measure:.1e} < {COLLINEARITY_TOLERANCE:.0e}): \
         the points must span 3-D space"
    )]
    Collinear {
        /// The three points, indices in the input.
        indices: [usize; 3],
        /// Twice the triangle's area in units of the RMS radius squared.
        measure: f64,
    },
    /// Four of the chosen basis points are coplanar (no five points of the set avoid it).
    #[error(
        "object points {indices:?} are coplanar (relative volume {measure:.1e} < {COPLANARITY_TOLERANCE:.0e}): \
         no five points have every four in general position"
    )]
    Coplanar {
        /// The four points, indices in the input.
        indices: [usize; 4],
        /// Six times the tetrahedron's volume in units of the RMS radius cubed.
        measure: f64,
    },
}

/// The canonical projective basis `C_1..C_5` as homogeneous 4-vectors.
pub const CANONICAL_BASIS: [[f64; 4]; 5] = [
    [0.0, 0.0, 0.0, 1.0],
    [1.0, 0.0, 0.0, 1.0],
    [0.0, 1.0, 0.0, 1.0],
    [0.0, 0.0, 1.0, 1.0],
    [1.0, 1.0, 1.0, 1.0],
];

/// A projective basis: the 4×4 `P` taking homogeneous object coordinates (metres) to projective coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectiveBasis {
    /// `P`, scaled to unit Frobenius norm with `P A_5` having a positive last coordinate.
    pub matrix: Matrix4<f64>,
    /// Indices (in the input) of the five basis points `A_1..A_5`, in order.
    pub indices: [usize; 5],
    /// The smallest relative volume over the five 4-subsets (see the module doc; larger is better).
    pub conditioning: f64,
}

/// Centring and isotropic scaling `x̄ = s (x − c)` to unit RMS distance from the centroid.
fn normaliser(points: &[Point3]) -> (Point3, f64) {
    let n = points.len() as f64;
    let c = points.iter().fold(nalgebra::Vector3::zeros(), |a, p| a + p.coords) / n;
    let rms = (points.iter().map(|p| (p.coords - c).norm_squared()).sum::<f64>() / n).sqrt();
    let s = if rms > 0.0 { 1.0 / rms } else { 1.0 };
    (Point3::from(c), s)
}

/// The 4×4 similarity `N` with `N (x, 1) = (s (x − c), 1)`.
fn normaliser_matrix(c: &Point3, s: f64) -> Matrix4<f64> {
    let mut m = Matrix4::identity() * s;
    m[(3, 3)] = 1.0;
    for i in 0..3 {
        m[(i, 3)] = -s * c[i];
    }
    m
}

#[inline]
fn volume(a: &Point3, b: &Point3, c: &Point3, d: &Point3) -> f64 {
    Matrix3::from_columns(&[b - a, c - a, d - a]).determinant().abs()
}

#[inline]
fn area(a: &Point3, b: &Point3, c: &Point3) -> f64 {
    (b - a).cross(&(c - a)).norm()
}

/// The smallest relative volume over the five 4-subsets of five (normalised) points, and the subset.
fn min_volume(p: &[Point3], idx: &[usize; 5]) -> (f64, [usize; 4]) {
    let mut best = (f64::INFINITY, [0; 4]);
    for skip in 0..5 {
        let mut q = [0usize; 4];
        let mut k = 0;
        for (j, &i) in idx.iter().enumerate() {
            if j != skip {
                q[k] = i;
                k += 1;
            }
        }
        let v = volume(&p[q[0]], &p[q[1]], &p[q[2]], &p[q[3]]);
        if v < best.0 {
            best = (v, q);
        }
    }
    best
}

fn check_finite(points: &[Point3]) -> Result<(), ProjectiveError> {
    if let Some(index) = points.iter().position(|p| !p.coords.iter().all(|v| v.is_finite())) {
        return Err(ProjectiveError::NotFinite { index });
    }
    let (c, _) = normaliser(points);
    let rms = (points.iter().map(|p| (p - c).norm_squared()).sum::<f64>() / points.len() as f64).sqrt();
    if !(rms.is_finite() && rms > 1e-150 && rms < 1e150) {
        return Err(ProjectiveError::BadExtent(rms));
    }
    Ok(())
}

/// The basis-change matrix `H(Q) = [Q_1..Q_4] diag(λ)`, `λ = [Q_1..Q_4]⁻¹ Q_5`, which maps
/// `(e_1, e_2, e_3, e_4, (1,1,1,1))` to `Q`. `None` when `Q_1..Q_4` are dependent.
pub fn basis_change(q: &[Vector4<f64>; 5]) -> Option<Matrix4<f64>> {
    let m = Matrix4::from_columns(&[q[0], q[1], q[2], q[3]]);
    let lambda = m.lu().solve(&q[4])?;
    if !lambda.iter().all(|v| v.is_finite()) {
        return None;
    }
    Some(m * Matrix4::from_diagonal(&lambda))
}

fn canonical(i: usize) -> Vector4<f64> {
    Vector4::from(CANONICAL_BASIS[i])
}

/// Scales `P` to unit Frobenius norm, sign such that `P A_5` has a positive last coordinate.
fn normalise_p(p: Matrix4<f64>, a5: &Vector4<f64>) -> Matrix4<f64> {
    let s = if (p * a5)[3] < 0.0 { -1.0 } else { 1.0 };
    p * (s / p.norm())
}

/// `P` by the basis change `P = H(C) H(A)⁻¹` (the paper's section 2, first method), on homogeneous points.
pub fn p_by_basis_change(a: &[Vector4<f64>; 5]) -> Option<Matrix4<f64>> {
    let c = [canonical(0), canonical(1), canonical(2), canonical(3), canonical(4)];
    let hc = basis_change(&c)?;
    let ha = basis_change(a)?.try_inverse()?;
    Some(normalise_p(hc * ha, &a[4]))
}

/// `P` by the paper's linear system (section 2, second method): for each point, with pivot
/// `l = argmax |c_l|`, the equations `c_l (P A_i)_k − c_k (P A_i)_l = 0`, `k ≠ l` (15 in all, 16 unknowns),
/// solved for the null vector by SVD.
pub fn p_by_linear_system(a: &[Vector4<f64>; 5]) -> Matrix4<f64> {
    // 15 equations padded with a zero row so that the SVD gives all 16 right singular vectors.
    let mut sys = SMatrix::<f64, 16, 16>::zeros();
    let mut row = 0;
    for (i, ai) in a.iter().enumerate() {
        let c = canonical(i);
        let l = c.iamax();
        for k in (0..4).filter(|&k| k != l) {
            for j in 0..4 {
                sys[(row, 4 * k + j)] += c[l] * ai[j];
                sys[(row, 4 * l + j)] -= c[k] * ai[j];
            }
            row += 1;
        }
    }
    let svd = sys.svd(false, true);
    let v_t = svd.v_t.expect("v_t requested");
    let imin = svd.singular_values.imin();
    let p = Matrix4::from_fn(|r, c| v_t[(imin, 4 * r + c)]);
    normalise_p(p, &a[4])
}

impl ProjectiveBasis {
    /// The basis of exactly these five points (metres, object frame), in this order.
    pub fn from_five(points: &[Point3; 5]) -> Result<Self, ProjectiveError> {
        check_finite(points)?;
        let (c, s) = normaliser(points);
        let norm: Vec<Point3> = points.iter().map(|p| Point3::from((p - c) * s)).collect();
        Self::build(points, &norm, [0, 1, 2, 3, 4], &c, s, true)
    }

    /// The best-conditioned basis among `n ≥ 6` object points (metres): the five that maximise the
    /// smallest relative volume of their 4-subsets (exhaustive up to [`EXHAUSTIVE_SEARCH_MAX_POINTS`]
    /// points, else greedy with swap improvement). A typed error when fewer than 6 points are given or
    /// when even the best five are degenerate.
    pub fn choose(points: &[Point3]) -> Result<Self, ProjectiveError> {
        if points.len() < 6 {
            return Err(ProjectiveError::TooFewPoints { needed: 6, got: points.len() });
        }
        check_finite(points)?;
        let (c, s) = normaliser(points);
        let norm: Vec<Point3> = points.iter().map(|p| Point3::from((p - c) * s)).collect();
        // A set that is collinear as a whole is reported as such (a planar one as coplanar, below).
        let (i0, i1, i2) = far_triangle(&norm);
        let measure = area(&norm[i0], &norm[i1], &norm[i2]);
        if measure.is_nan() || measure < COLLINEARITY_TOLERANCE {
            return Err(ProjectiveError::Collinear { indices: [i0, i1, i2], measure });
        }
        let idx = if points.len() <= EXHAUSTIVE_SEARCH_MAX_POINTS {
            exhaustive(&norm)
        } else {
            greedy_with_swaps(&norm)
        };
        Self::build(points, &norm, idx, &c, s, false)
    }

    fn build(
        points: &[Point3],
        norm: &[Point3],
        idx: [usize; 5],
        c: &Point3,
        s: f64,
        triples_first: bool,
    ) -> Result<Self, ProjectiveError> {
        let (conditioning, worst) = min_volume(norm, &idx);
        // Collinear triples first (for five given points): they are the more specific diagnosis. For a chosen
        // five, a whole set that is collinear was reported before; a planar one is reported as coplanar.
        for i in (0..5).filter(|_| triples_first) {
            for j in i + 1..5 {
                for k in j + 1..5 {
                    let measure = area(&norm[idx[i]], &norm[idx[j]], &norm[idx[k]]);
                    if measure.is_nan() || measure < COLLINEARITY_TOLERANCE {
                        return Err(ProjectiveError::Collinear {
                            indices: [idx[i], idx[j], idx[k]],
                            measure,
                        });
                    }
                }
            }
        }
        if conditioning.is_nan() || conditioning < COPLANARITY_TOLERANCE {
            return Err(ProjectiveError::Coplanar { indices: worst, measure: conditioning });
        }
        let a: [Vector4<f64>; 5] = std::array::from_fn(|i| norm[idx[i]].to_homogeneous());
        let p_norm =
            p_by_basis_change(&a).ok_or(ProjectiveError::Coplanar { indices: worst, measure: 0.0 })?;
        let p = p_norm * normaliser_matrix(c, s);
        let a5 = points[idx[4]].to_homogeneous();
        Ok(Self { matrix: normalise_p(p, &a5), indices: idx, conditioning })
    }

    /// The projective coordinates `P (x, 1)` of an object point (metres), scaled to unit norm.
    pub fn coordinates(&self, object_point: &Point3) -> Vector4<f64> {
        self.coordinates_h(&object_point.to_homogeneous())
    }

    /// The projective coordinates `P X` of a homogeneous object point, scaled to unit norm.
    pub fn coordinates_h(&self, x: &Vector4<f64>) -> Vector4<f64> {
        (self.matrix * x).normalize()
    }

    /// `P⁻¹` (projective coordinates back to homogeneous object coordinates).
    pub fn inverse(&self) -> Matrix4<f64> {
        // A basis that passed the conditioning checks is invertible.
        self.matrix.try_inverse().unwrap_or_else(Matrix4::zeros)
    }
}

/// All 5-subsets of `n ≤ 15` points: the one with the largest smallest 4-subset volume.
fn exhaustive(p: &[Point3]) -> [usize; 5] {
    let n = p.len();
    let mut best = (-1.0, [0, 1, 2, 3, 4]);
    for a in 0..n {
        for b in a + 1..n {
            for c in b + 1..n {
                for d in c + 1..n {
                    let v_abcd = volume(&p[a], &p[b], &p[c], &p[d]);
                    if v_abcd <= best.0 {
                        continue;
                    }
                    for e in d + 1..n {
                        let idx = [a, b, c, d, e];
                        let (v, _) = min_volume(p, &idx);
                        if v > best.0 {
                            best = (v, idx);
                        }
                    }
                }
            }
        }
    }
    best.1
}

/// A large triangle: the point farthest from the centroid, the one farthest from it, the one farthest
/// from their line.
fn far_triangle(p: &[Point3]) -> (usize, usize, usize) {
    let argmax = |f: &dyn Fn(usize) -> f64| -> usize {
        (0..p.len()).map(|i| (f(i), i)).fold((f64::NEG_INFINITY, 0), |a, b| if b.0 > a.0 { b } else { a }).1
    };
    let i0 = argmax(&|i| p[i].coords.norm_squared());
    let i1 = argmax(&|i| (p[i] - p[i0]).norm_squared());
    let i2 = argmax(&|i| area(&p[i0], &p[i1], &p[i]));
    (i0, i1, i2)
}

/// Greedy choice (far pair, largest triangle, largest tetrahedron, best fifth) improved by swaps.
fn greedy_with_swaps(p: &[Point3]) -> [usize; 5] {
    let n = p.len();
    let argmax = |f: &dyn Fn(usize) -> f64, used: &[usize]| -> usize {
        (0..n)
            .filter(|i| !used.contains(i))
            .map(|i| (f(i), i))
            .fold((f64::NEG_INFINITY, 0), |a, b| if b.0 > a.0 { b } else { a })
            .1
    };
    let (i0, i1, i2) = far_triangle(p);
    let i3 = argmax(&|i| volume(&p[i0], &p[i1], &p[i2], &p[i]), &[i0, i1, i2]);
    let i4 = argmax(&|i| min_volume(p, &[i0, i1, i2, i3, i]).0, &[i0, i1, i2, i3]);
    let mut idx = [i0, i1, i2, i3, i4];
    let mut score = min_volume(p, &idx).0;
    for _round in 0..20 {
        let mut improved = false;
        for slot in 0..5 {
            for cand in 0..n {
                if idx.contains(&cand) {
                    continue;
                }
                let mut trial = idx;
                trial[slot] = cand;
                let v = min_volume(p, &trial).0;
                if v > score * (1.0 + 1e-12) {
                    idx = trial;
                    score = v;
                    improved = true;
                }
            }
        }
        if !improved {
            break;
        }
    }
    idx
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cube() -> Vec<Point3> {
        let mut v = Vec::new();
        for i in 0..8 {
            v.push(Point3::new(
                (i & 1) as f64 * 0.1,
                ((i >> 1) & 1) as f64 * 0.1,
                ((i >> 2) & 1) as f64 * 0.1,
            ));
        }
        v
    }

    fn same_up_to_scale(a: &Matrix4<f64>, b: &Matrix4<f64>) -> f64 {
        let a = a / a.norm();
        let b = b / b.norm();
        (a - b).norm().min((a + b).norm())
    }

    #[test]
    fn basis_points_map_to_the_canonical_basis() {
        let pts = cube();
        let basis = ProjectiveBasis::choose(&pts).unwrap();
        for (k, &i) in basis.indices.iter().enumerate() {
            let x = basis.matrix * pts[i].to_homogeneous();
            let c = canonical(k);
            // x ∝ c: the 2x2 minors vanish.
            let rho = x.dot(&c) / c.norm_squared();
            assert!((x - c * rho).norm() < 1e-12 * x.norm(), "{x} vs {c}");
            assert!(rho.abs() > 1e-3);
        }
        assert!(basis.conditioning > 0.1);
    }

    #[test]
    fn too_few_coplanar_collinear_and_nan_are_errors() {
        let pts = cube();
        assert_eq!(
            ProjectiveBasis::choose(&pts[..5]),
            Err(ProjectiveError::TooFewPoints { needed: 6, got: 5 })
        );
        // All on the plane z = 0.
        let flat: Vec<Point3> = (0..8).map(|i| Point3::new((i % 3) as f64, (i / 3) as f64, 0.0)).collect();
        assert!(matches!(ProjectiveBasis::choose(&flat), Err(ProjectiveError::Coplanar { .. })));
        // Nearly flat: 1e-8 relative out of plane is still coplanar; 1e-4 is not.
        let mut nearly = flat.clone();
        nearly[4].z = 1e-8;
        assert!(matches!(ProjectiveBasis::choose(&nearly), Err(ProjectiveError::Coplanar { .. })));
        nearly[4].z = 1e-2;
        nearly[7].z = -1e-2;
        assert!(ProjectiveBasis::choose(&nearly).is_ok());
        let line: Vec<Point3> = (0..7).map(|i| Point3::new(i as f64, 2.0 * i as f64, 0.5)).collect();
        assert!(matches!(ProjectiveBasis::choose(&line), Err(ProjectiveError::Collinear { .. })));
        assert!(matches!(
            ProjectiveBasis::choose(&[Point3::new(1.0, 2.0, 3.0); 7]),
            Err(ProjectiveError::BadExtent(_))
        ));
        let mut huge = pts.clone();
        huge[0].x = 1e300;
        assert!(matches!(ProjectiveBasis::choose(&huge), Err(ProjectiveError::BadExtent(_))));
        let mut bad = pts.clone();
        bad[3].y = f64::NAN;
        assert_eq!(ProjectiveBasis::choose(&bad), Err(ProjectiveError::NotFinite { index: 3 }));
        // Five points with three collinear.
        let five = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(2.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
        ];
        assert!(matches!(
            ProjectiveBasis::from_five(&five),
            Err(ProjectiveError::Collinear { indices: [0, 1, 2], .. })
        ));
    }

    #[test]
    fn greedy_matches_exhaustive_closely() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..20 {
            let pts: Vec<Point3> = (0..14)
                .map(|_| {
                    Point3::new(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-0.5..0.5),
                    )
                })
                .collect();
            let (c, s) = normaliser(&pts);
            let norm: Vec<Point3> = pts.iter().map(|p| Point3::from((p - c) * s)).collect();
            let e = min_volume(&norm, &exhaustive(&norm)).0;
            let g = min_volume(&norm, &greedy_with_swaps(&norm)).0;
            assert!(g <= e * (1.0 + 1e-12));
            assert!(g > 0.5 * e, "greedy {g} vs exhaustive {e}");
        }
    }

    proptest! {
        #[test]
        fn both_methods_agree(coords in prop::array::uniform15(-1.0..1.0f64)) {
            let pts: [Point3; 5] = std::array::from_fn(|i| Point3::new(coords[3 * i], coords[3 * i + 1], coords[3 * i + 2]));
            let basis = ProjectiveBasis::from_five(&pts);
            prop_assume!(basis.as_ref().map(|b| b.conditioning > 1e-2).unwrap_or(false));
            let basis = basis.unwrap();
            let a: [Vector4<f64>; 5] = std::array::from_fn(|i| pts[i].to_homogeneous());
            let p1 = p_by_basis_change(&a).unwrap();
            let p2 = p_by_linear_system(&a);
            prop_assert!(same_up_to_scale(&p1, &p2) < 1e-9, "{p1} vs {p2}");
            prop_assert!(same_up_to_scale(&p1, &basis.matrix) < 1e-9);
            // P A_i ∝ C_i for both.
            for (i, ai) in a.iter().enumerate() {
                for p in [&p1, &p2] {
                    let x = p * ai;
                    let c = canonical(i);
                    let rho = x.dot(&c) / c.norm_squared();
                    prop_assert!((x - c * rho).norm() < 1e-9 * x.norm());
                }
            }
        }

        #[test]
        fn coordinates_round_trip(coords in prop::array::uniform3(-1.0..1.0f64)) {
            let basis = ProjectiveBasis::choose(&cube()).unwrap();
            let x = Point3::new(coords[0], coords[1], coords[2]);
            let xp = basis.coordinates(&x);
            let back = basis.inverse() * xp;
            prop_assert!((Point3::from_homogeneous(back).unwrap() - x).norm() < 1e-12);
        }
    }
}
