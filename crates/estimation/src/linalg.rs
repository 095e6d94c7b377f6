//! Small dense solvers written out for fixed sizes, the one home of the project's hand-written
//! factorizations: the square-root-free `L D Lᵀ` of a 6×6 normal matrix ([`Ldlt6`], the pose refinement's
//! and the control law's) and the Cholesky factor `L Lᵀ` of an `N×N` matrix on plain arrays ([`Cholesky`],
//! the DLT's 12×12 and 4×4 systems).
//!
//! Why hand-written: nalgebra's generic `Cholesky` took about 60% of a 4-point pose refinement (generic loops
//! and copies) and about twice as long as [`Ldlt6`] in the control law; on the DLT's 12×12 system the array
//! form is about 3x faster than the generic routine.

use geometry::{Mat6, Vec6};

/// The symmetric 6×6 matrix whose upper triangle is `rows` (row `i`, columns `i..6`; the rest is not read),
/// mirrored on plain arrays: nalgebra's `from_fn` was not inlined here (about 300 instructions a call).
#[inline]
pub fn symmetric_from_upper(rows: &[[f64; 6]; 6]) -> Mat6 {
    let mut full = *rows;
    for i in 1..6 {
        for j in 0..i {
            full[i][j] = rows[j][i];
        }
    }
    // Symmetric, so its rows are its columns (the arrays nalgebra takes).
    Mat6::from(full)
}

/// The `L D Lᵀ` factorization of a symmetric positive-definite 6×6 matrix: unit lower `L`, pivots `D`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ldlt6 {
    /// `L` below the diagonal (row-major), `1 / d_i` on it.
    l: [[f64; 6]; 6],
    /// The pivots `d_i`.
    d: [f64; 6],
}

impl Ldlt6 {
    /// Factors `a` (only its lower triangle is read); `None` unless every pivot is positive and finite.
    #[inline]
    pub fn new(a: &Mat6) -> Option<Self> {
        Self::with_min_pivot(a, 0.0)
    }

    /// Factors `a` (lower triangle) when every pivot is finite and above `relative ×` the largest diagonal
    /// entry of `a` (itself positive and finite); `None` otherwise.
    #[inline]
    pub fn with_relative_pivot(a: &Mat6, relative: f64) -> Option<Self> {
        let scale = (0..6).map(|i| a[(i, i)]).fold(0.0, f64::max);
        if !(scale > 0.0 && scale.is_finite()) {
            return None;
        }
        Self::with_min_pivot(a, relative * scale)
    }

    /// Factors the symmetric matrix whose upper triangle is `rows` (row `i`, columns `i..6`; the rest is not
    /// read), under the rule of [`Self::with_relative_pivot`]: the form the warm pose refinement accumulates.
    #[inline]
    pub fn from_upper_rows(rows: &[[f64; 6]; 6], relative: f64) -> Option<Self> {
        let scale = (0..6).map(|i| rows[i][i]).fold(0.0, f64::max);
        if !(scale > 0.0 && scale.is_finite()) {
            return None;
        }
        Self::factor(|i, j| rows[j][i], relative * scale)
    }

    /// [`Self::new`] of the symmetric matrix whose upper triangle is `rows` (row `i`, columns `i..6`; the rest
    /// is not read): the same factor, without mirroring the triangle into a full matrix first.
    #[inline]
    pub fn from_upper(rows: &[[f64; 6]; 6]) -> Option<Self> {
        Self::factor(|i, j| rows[j][i], 0.0)
    }

    /// Factors `a` (lower triangle) when every pivot is finite and above `min_pivot`.
    #[inline]
    fn with_min_pivot(a: &Mat6, min_pivot: f64) -> Option<Self> {
        Self::factor(|i, j| a[(i, j)], min_pivot)
    }

    /// Factors the symmetric matrix whose lower-triangle entry `(i, j)`, `j ≤ i`, is `lower(i, j)`, when every
    /// pivot is finite and above `min_pivot`.
    #[inline(always)]
    fn factor(lower: impl Fn(usize, usize) -> f64, min_pivot: f64) -> Option<Self> {
        let mut l = [[0.0f64; 6]; 6];
        for i in 0..6 {
            for j in 0..=i {
                l[i][j] = lower(i, j);
            }
        }
        let mut d = [0.0f64; 6];
        for j in 0..6 {
            let dj = l[j][j];
            // Finite as `dj − dj == 0` (NaN for ±∞ and NaN): two float comparisons, where `is_finite` next to
            // the pivot test compiled to an integer bit test.
            #[allow(clippy::eq_op)]
            if !(dj > min_pivot && dj - dj == 0.0) {
                return None;
            }
            d[j] = dj;
            let inv = 1.0 / dj;
            l[j][j] = inv;
            // Trailing update with the unscaled column, then scale it.
            for c in j + 1..6 {
                let lcj = l[c][j] * inv;
                for i in c..6 {
                    l[i][c] -= l[i][j] * lcj;
                }
            }
            for i in j + 1..6 {
                l[i][j] *= inv;
            }
        }
        Some(Self { l, d })
    }

    /// The pivots `d_i` (the squares of the Cholesky factor's diagonal).
    #[inline]
    pub fn pivots(&self) -> [f64; 6] {
        self.d
    }

    /// The solution of `L D Lᵀ x = b` (multiplying by the reciprocal pivots).
    #[inline]
    pub fn solve(&self, b: &Vec6) -> Vec6 {
        self.back_substitute(&self.forward(b), |y, i| y * self.l[i][i])
    }

    /// The solution of `L D Lᵀ x = b` dividing by the pivots: equal to [`Self::solve`] up to the last bit. The
    /// control law keeps this rounding, so that its twists, and the servo figures of docs/, stay bit for bit
    /// those measured before the solvers shared this home.
    #[inline]
    pub fn solve_by_division(&self, b: &Vec6) -> Vec6 {
        self.back_substitute(&self.forward(b), |y, i| y / self.d[i])
    }

    /// `y = L⁻¹ b`.
    #[inline]
    fn forward(&self, b: &Vec6) -> [f64; 6] {
        let l = &self.l;
        let mut y = [0.0f64; 6];
        for i in 0..6 {
            let mut sum = b[i];
            for m in 0..i {
                sum -= l[i][m] * y[m];
            }
            y[i] = sum;
        }
        y
    }

    /// `x = L⁻ᵀ D⁻¹ y`, with `D⁻¹` applied to each `y_i` by `scale`.
    #[inline]
    fn back_substitute(&self, y: &[f64; 6], scale: impl Fn(f64, usize) -> f64) -> Vec6 {
        let l = &self.l;
        let mut x = [0.0f64; 6];
        for i in (0..6).rev() {
            let mut sum = scale(y[i], i);
            for m in i + 1..6 {
                sum -= l[m][i] * x[m];
            }
            x[i] = sum;
        }
        Vec6::from(x)
    }

    /// The inverse `(L D Lᵀ)⁻¹`, symmetrized.
    pub fn inverse(&self) -> Mat6 {
        let mut inv = Mat6::zeros();
        for c in 0..6 {
            let mut e = Vec6::zeros();
            e[c] = 1.0;
            inv.set_column(c, &self.solve(&e));
        }
        (inv + inv.transpose()) * 0.5
    }
}

/// The Cholesky factor `L` (lower, `A = L Lᵀ`) of a symmetric positive-definite `N×N` matrix on arrays.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cholesky<const N: usize> {
    /// `L`, row-major, zero above the diagonal.
    l: [[f64; N]; N],
}

impl<const N: usize> Cholesky<N> {
    /// Factors `a` (lower triangle read); `None` unless every pivot is positive (NaN fails).
    #[inline]
    pub fn new(a: &[[f64; N]; N]) -> Option<Self> {
        let mut l = [[0.0; N]; N];
        for j in 0..N {
            let mut d = a[j][j];
            for k in 0..j {
                d -= l[j][k] * l[j][k];
            }
            if d.is_nan() || d <= 0.0 {
                return None;
            }
            let d = d.sqrt();
            l[j][j] = d;
            let inv = 1.0 / d;
            for i in j + 1..N {
                let mut s = a[i][j];
                for k in 0..j {
                    s -= l[i][k] * l[j][k];
                }
                l[i][j] = s * inv;
            }
        }
        Some(Self { l })
    }

    /// Solves `L Lᵀ x = b` in place.
    #[inline]
    pub fn solve_in_place(&self, b: &mut [f64; N]) {
        let l = &self.l;
        for i in 0..N {
            let mut s = b[i];
            for k in 0..i {
                s -= l[i][k] * b[k];
            }
            b[i] = s / l[i][i];
        }
        for i in (0..N).rev() {
            let mut s = b[i];
            for k in i + 1..N {
                s -= l[k][i] * b[k];
            }
            b[i] = s / l[i][i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A symmetric positive-definite 6×6 matrix `M Mᵀ + c I` from 36 entries.
    fn spd(entries: &[f64], c: f64) -> Mat6 {
        let m = Mat6::from_column_slice(entries);
        m * m.transpose() + Mat6::identity() * c
    }

    proptest! {
        #[test]
        fn ldlt_agrees_with_nalgebra_cholesky(
            entries in prop::collection::vec(-3.0..3.0f64, 36),
            b in prop::array::uniform6(-5.0..5.0f64),
            c in 0.1..2.0f64,
        ) {
            let a = spd(&entries, c);
            let b = Vec6::from(b);
            let f = Ldlt6::new(&a).unwrap();
            let ch = a.cholesky().unwrap();
            let expected = ch.solve(&b);
            prop_assert!((f.solve(&b) - expected).norm() <= 1e-9 * expected.norm().max(1.0));
            let l = ch.l();
            for (i, d) in f.pivots().iter().enumerate() {
                prop_assert!((d - l[(i, i)].powi(2)).abs() <= 1e-9 * d);
            }
            prop_assert!((f.inverse() * a - Mat6::identity()).norm() < 1e-8);
            let g = Ldlt6::with_relative_pivot(&a, 1e-14).unwrap();
            prop_assert_eq!(g.solve(&b), f.solve(&b));
            // The upper triangle on arrays (the lower one zeroed: it must not be read) factors alike.
            let upper: [[f64; 6]; 6] = std::array::from_fn(|i| std::array::from_fn(|j| if j >= i { a[(i, j)] } else { 0.0 }));
            prop_assert_eq!(Ldlt6::from_upper_rows(&upper, 1e-14).unwrap().solve(&b), g.solve(&b));
            // `from_upper` is `new` of the mirrored triangle, bit for bit (factor and solutions).
            let mirrored = Ldlt6::new(&symmetric_from_upper(&upper)).unwrap();
            prop_assert_eq!(Ldlt6::from_upper(&upper), Some(mirrored));
            prop_assert_eq!(mirrored, f);
            let x = f.solve(&b);
            prop_assert!((f.solve_by_division(&b) - x).norm() <= 1e-12 * x.norm().max(1.0));
        }

        #[test]
        fn array_cholesky_agrees_with_nalgebra(
            entries in prop::collection::vec(-3.0..3.0f64, 36),
            b in prop::array::uniform6(-5.0..5.0f64),
        ) {
            let a = spd(&entries, 0.5);
            let rows: [[f64; 6]; 6] = std::array::from_fn(|i| std::array::from_fn(|j| a[(i, j)]));
            let mut x = b;
            Cholesky::new(&rows).unwrap().solve_in_place(&mut x);
            let expected = a.cholesky().unwrap().solve(&Vec6::from(b));
            prop_assert!((Vec6::from(x) - expected).norm() <= 1e-9 * expected.norm().max(1.0));
        }
    }

    #[test]
    fn indefinite_singular_and_nan_matrices_are_refused() {
        let a = spd(&[0.5; 36], 1.0);
        assert!(Ldlt6::new(&(-a)).is_none());
        assert!(Ldlt6::new(&Mat6::zeros()).is_none());
        assert!(Ldlt6::new(&Mat6::from_element(f64::NAN)).is_none());
        assert!(Ldlt6::with_relative_pivot(&Mat6::zeros(), 1e-14).is_none());
        // A pivot of 1e-16 relative: accepted by `new`, refused with a relative floor of 1e-14.
        let mut near = Mat6::identity();
        near[(5, 5)] = 1e-16;
        assert!(Ldlt6::new(&near).is_some());
        assert!(Ldlt6::with_relative_pivot(&near, 1e-14).is_none());
        let rows = [[1.0, 2.0], [2.0, 1.0]];
        assert!(Cholesky::new(&rows).is_none());
        assert!(Cholesky::new(&[[f64::NAN]]).is_none());
    }
}
