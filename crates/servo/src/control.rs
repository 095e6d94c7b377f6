//! The control law `T = g Ĵ⁺ (s* − s)`: normal equations, a damped pseudo-inverse, the adaptive gain and
//! the velocity and acceleration limits.

use estimation::linalg::{Ldlt6, symmetric_from_upper};
use geometry::Vec6;
use nalgebra::{Matrix2x6, Matrix6, Vector2};

/// How the least-squares twist was solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Solver {
    /// Cholesky factorization of `JᵀJ` (well-conditioned, the usual case).
    Cholesky,
    /// Damped pseudo-inverse through the eigen-decomposition of `JᵀJ` (equal to a damped SVD of J:
    /// each singular value `σ` is inverted as `σ/(σ² + μ²)`), near rank deficiency.
    DampedSvd,
}

/// `JᵀJ` and `Jᵀe` of the stacked Jacobian and an error vector, accumulated mark by mark.
#[inline]
pub fn normal_equations<const N: usize>(
    jacobian: &[Matrix2x6<f64>; N],
    error: &[Vector2<f64>; N],
) -> (Matrix6<f64>, Vec6) {
    (normal_matrix(jacobian), transpose_times(jacobian, error))
}

/// `JᵀJ` of the stacked Jacobian, accumulated mark by mark (upper triangle on plain arrays, then mirrored:
/// nalgebra's generic `Jᵀ J` products were not inlined here and took most of the control law's time).
#[inline]
pub fn normal_matrix<const N: usize>(jacobian: &[Matrix2x6<f64>; N]) -> Matrix6<f64> {
    symmetric_from_upper(&normal_upper(jacobian))
}

/// The upper triangle of `JᵀJ` (row `a`, columns `a..6`; the rest zero), the sums of [`normal_matrix`].
#[inline(always)]
fn normal_upper<const N: usize>(jacobian: &[Matrix2x6<f64>; N]) -> [[f64; 6]; 6] {
    let mut h = [[0.0f64; 6]; 6];
    for j in jacobian {
        for a in 0..6 {
            let (ja0, ja1) = (j[(0, a)], j[(1, a)]);
            for b in a..6 {
                h[a][b] += ja0 * j[(0, b)] + ja1 * j[(1, b)];
            }
        }
    }
    h
}

/// `Jᵀv` of the stacked Jacobian and a per-mark vector.
#[inline]
pub fn transpose_times<const N: usize>(jacobian: &[Matrix2x6<f64>; N], v: &[Vector2<f64>; N]) -> Vec6 {
    let mut out = [0.0f64; 6];
    for (j, e) in jacobian.iter().zip(v) {
        for (a, o) in out.iter_mut().enumerate() {
            *o += j[(0, a)] * e.x + j[(1, a)] * e.y;
        }
    }
    Vec6::from(out)
}

/// A factorization of `JᵀJ` that solves `JᵀJ x = Jᵀv` for several right-hand sides (see
/// [`solve_least_squares`] for the choice between Cholesky and the damped pseudo-inverse).
#[derive(Debug, Clone, Copy)]
pub enum LeastSquares {
    /// The Cholesky (`L D Lᵀ`) factor.
    Cholesky(Ldlt6),
    /// Eigenvectors and the damped inverse eigenvalues `1/(λ_i + μ²)`.
    Damped(Matrix6<f64>, Vec6),
}

impl LeastSquares {
    /// Factors `jtj`: Cholesky when its estimated reciprocal condition number exceeds `min_rcond`,
    /// otherwise the damped eigen-decomposition with `μ² = damping² · λ_max`.
    #[inline]
    pub fn new(jtj: &Matrix6<f64>, min_rcond: f64, damping: f64) -> Self {
        match Ldlt6::new(jtj).filter(|f| well_conditioned(f, min_rcond)) {
            Some(f) => Self::Cholesky(f),
            None => Self::damped(jtj, damping),
        }
    }

    /// The damped eigen-decomposition of `jtj`, `μ² = damping² · λ_max` (the rare path, kept out of line).
    #[cold]
    fn damped(jtj: &Matrix6<f64>, damping: f64) -> Self {
        let eig = jtj.symmetric_eigen();
        let lmax = eig.eigenvalues.amax();
        let mu2 = damping * damping * lmax.max(f64::MIN_POSITIVE);
        let inv = eig.eigenvalues.map(|l| 1.0 / (l.max(0.0) + mu2));
        Self::Damped(eig.eigenvectors, inv)
    }

    /// [`Self::new`] of `JᵀJ` for the stacked Jacobian `jacobian`: the same factorization, `JᵀJ` factored from
    /// its upper triangle (mirrored into a full matrix only for the damped eigen-decomposition).
    #[inline(always)]
    pub fn of_jacobian<const N: usize>(jacobian: &[Matrix2x6<f64>; N], min_rcond: f64, damping: f64) -> Self {
        let h = normal_upper(jacobian);
        match Ldlt6::from_upper(&h).filter(|f| well_conditioned(f, min_rcond)) {
            Some(f) => Self::Cholesky(f),
            None => Self::damped(&symmetric_from_upper(&h), damping),
        }
    }

    /// The solution `x` of `JᵀJ x = rhs` (damped near rank deficiency).
    #[inline(always)]
    pub fn solve(&self, rhs: &Vec6) -> Vec6 {
        match self {
            Self::Cholesky(f) => f.solve_by_division(rhs),
            Self::Damped(v, inv) => v * (v.transpose() * rhs).component_mul(inv),
        }
    }

    /// Which method was used.
    pub fn solver(&self) -> Solver {
        match self {
            Self::Cholesky(_) => Solver::Cholesky,
            Self::Damped(..) => Solver::DampedSvd,
        }
    }
}

/// Whether the factor's estimated reciprocal condition number exceeds `min_rcond`: min d_i / max d_i
/// (= (min L_ii / max L_ii)² of the Cholesky factor) bounds it from above; cheap and adequate.
#[inline]
fn well_conditioned(f: &Ldlt6, min_rcond: f64) -> bool {
    let d = f.pivots();
    let (lo, hi) = d.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    lo > 0.0 && lo / hi > min_rcond
}

/// The least-squares solution `x = (JᵀJ)⁻¹ Jᵀe = J⁺e` by Cholesky when the system is well conditioned
/// (estimated reciprocal condition number of `JᵀJ` above `min_rcond`), otherwise the damped pseudo-inverse
/// `Σ v_i (v_iᵀ Jᵀe) / (λ_i + μ²)` with `μ² = damping² · λ_max` (`λ_i` the eigenvalues of `JᵀJ`).
pub fn solve_least_squares(jtj: &Matrix6<f64>, jte: &Vec6, min_rcond: f64, damping: f64) -> (Vec6, Solver) {
    let f = LeastSquares::new(jtj, min_rcond, damping);
    (f.solve(jte), f.solver())
}

/// A gain (1/s) high far from the goal and low near it, so that pixel noise averages out at the end:
/// `g(x) = near + (far − near)(1 − exp(−x / scale_px))`, `x` the RMS image error (pixels).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveGain {
    /// Gain far from the goal (1/s).
    pub far: f64,
    /// Gain at the goal (1/s).
    pub near: f64,
    /// Error at which the gain is 63% of the way from `near` to `far` (pixels).
    pub scale_px: f64,
}

impl Default for AdaptiveGain {
    fn default() -> Self {
        Self { far: 6.0, near: 2.0, scale_px: 5.0 }
    }
}

impl AdaptiveGain {
    /// The gain at an RMS error of `error_px` pixels (1/s).
    #[inline]
    pub fn at(&self, error_px: f64) -> f64 {
        self.near + (self.far - self.near) * (1.0 - (-error_px / self.scale_px.max(1e-9)).exp())
    }
}

/// Limits on the commanded gripper twist: speeds and accelerations (m/s, rad/s, m/s², rad/s²).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TwistLimits {
    /// Largest linear speed (m/s).
    pub linear_speed: f64,
    /// Largest angular speed (rad/s).
    pub angular_speed: f64,
    /// Largest linear acceleration (m/s²).
    pub linear_accel: f64,
    /// Largest angular acceleration (rad/s²).
    pub angular_accel: f64,
}

impl Default for TwistLimits {
    fn default() -> Self {
        Self { linear_speed: 0.25, angular_speed: 1.0, linear_accel: 1.0, angular_accel: 4.0 }
    }
}

impl TwistLimits {
    /// The twist closest in direction to `desired` within the speed limits, reached from `previous` within
    /// the acceleration limits over `dt` seconds. Both scalings are uniform (the direction is kept).
    ///
    /// The speed limits hold for every output, whatever `previous` is (they win over the acceleration
    /// limit: from a `previous` above them the output is scaled back onto them); from a `previous` within
    /// them the output is a convex combination of `previous` and the speed-limited `desired`, so the final
    /// scaling does nothing and the acceleration limits hold too. A non-finite input gives the zero twist.
    #[inline(always)]
    pub fn apply(&self, desired: &Vec6, previous: &Vec6, dt: f64) -> Vec6 {
        let speed = scale_to(desired, self.linear_speed, self.angular_speed);
        let wanted = desired * speed;
        let change = wanted - previous;
        let accel = scale_to(&change, self.linear_accel * dt, self.angular_accel * dt);
        self.clamp_speed(&(previous + change * accel))
    }

    /// `twist` scaled uniformly into the speed limits (unchanged when within them); zero when not finite.
    #[inline]
    pub fn clamp_speed(&self, twist: &Vec6) -> Vec6 {
        let out = twist * scale_to(twist, self.linear_speed, self.angular_speed);
        if all_finite(out.iter().copied()) { out } else { Vec6::zeros() }
    }

    /// Whether `twist` is finite and within the speed limits (with a relative slack of `1e-12`).
    pub fn admits(&self, twist: &Vec6) -> bool {
        let (l, a) = block_norms(twist);
        l <= self.linear_speed * (1.0 + 1e-12) && a <= self.angular_speed * (1.0 + 1e-12)
    }
}

/// The braking schedule of the law `T = g Ĵ⁺ e`: the factor `≤ 1` on `T` (equivalently on the gain) that
/// keeps the speed within `√(2 β a d)` of the remaining distance `d = ‖V‖/g` (the pose error the law
/// estimates, first order), for the linear and the angular parts (`a` their acceleration limits, `β =
/// fraction/2`). Near the goal, where `g d` is below that, the factor is 1 (the exponential law, asking for a
/// deceleration `g² d ≤ fraction · a`); farther away the speed follows the braking curve, whose
/// deceleration is `β a`. Either way the law never asks for more than `fraction · a`, so the acceleration
/// limits never cut its deceleration short (which overshoots the goal): `min(1, √(fraction · a / (g ‖V‖)))`.
#[inline(always)]
pub fn braking_scale(twist: &Vec6, gain: f64, limits: &TwistLimits, fraction: f64) -> f64 {
    let (v, w) = block_norms(twist);
    let part = |speed: f64, accel: f64| {
        let demand = gain * speed;
        if demand > fraction * accel { (fraction * accel / demand).sqrt() } else { 1.0 }
    };
    let s = part(v, limits.linear_accel).min(part(w, limits.angular_accel));
    if s.is_finite() { s } else { 1.0 }
}

/// The Euclidean norms of the linear and angular halves of `x`, without overflow for huge entries (NaN
/// when an entry is NaN).
#[inline]
fn block_norms(x: &Vec6) -> (f64, f64) {
    let norm = |v: nalgebra::Vector3<f64>| {
        let n = v.norm();
        // Finite or NaN: a square root of a sum of squares is never −∞, so one comparison (no class test).
        if n != f64::INFINITY {
            return n;
        }
        // Overflowed: rescale by the largest entry (infinite when an entry is).
        let m = v.amax();
        if m.is_finite() { m * (v / m).norm() } else { m }
    };
    (norm(x.fixed_rows::<3>(0).into_owned()), norm(x.fixed_rows::<3>(3).into_owned()))
}

/// Whether every value is finite: `v − v` is 0 exactly for a finite `v` and NaN for ±∞ and NaN, so the sum of
/// the differences is 0 exactly when all are finite (floating-point operations that vectorise; `is_finite`
/// compiles to an integer bit test of about ten instructions a value).
#[inline]
#[allow(clippy::eq_op)] // `v − v` on purpose.
pub(crate) fn all_finite(values: impl IntoIterator<Item = f64>) -> bool {
    values.into_iter().fold(0.0, |sum, v| sum + (v - v)) == 0.0
}

/// The factor `≤ 1` that brings the linear and angular norms of `x` within `lin` and `ang`.
#[inline]
fn scale_to(x: &Vec6, lin: f64, ang: f64) -> f64 {
    let (l, a) = block_norms(x);
    let mut s: f64 = 1.0;
    if l > lin {
        s = s.min(lin / l);
    }
    if a > ang {
        s = s.min(ang / a);
    }
    s
}

/// One period of the stop for lost marks: the twist after `previous` on the way to rest, as fast as the
/// acceleration limits allow, direction kept, within the speed limits (from a `previous` above them, onto
/// them first). Repeated, it reaches exactly zero after [`steps_to_rest`] periods and stays there.
pub fn decelerate_to_rest(previous: &Vec6, limits: &TwistLimits, dt: f64) -> Vec6 {
    limits.apply(&Vec6::zeros(), previous, dt)
}

/// The number of periods [`decelerate_to_rest`] takes from `previous` (within the speed limits) to zero:
/// `⌈max(‖V‖ / (a_lin dt), ‖Ω‖ / (a_ang dt))⌉`.
pub fn steps_to_rest(previous: &Vec6, limits: &TwistLimits, dt: f64) -> u32 {
    let t = limits.clamp_speed(previous);
    let lin = t.fixed_rows::<3>(0).norm() / (limits.linear_accel * dt);
    let ang = t.fixed_rows::<3>(3).norm() / (limits.angular_accel * dt);
    // The tiny slack absorbs the rounding of the repeated subtraction.
    (lin.max(ang) - 1e-9).ceil().max(0.0) as u32
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    fn random_j(seed: u64) -> [Matrix2x6<f64>; 4] {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        std::array::from_fn(|_| Matrix2x6::from_fn(|_, _| rng.random_range(-500.0..500.0)))
    }

    #[test]
    fn all_finite_is_every_value_finite() {
        let special = [0.0, -0.0, 1.0, -3.5, f64::MAX, f64::MIN, f64::MIN_POSITIVE, 5e-324, f64::INFINITY];
        let special = special.into_iter().chain([f64::NEG_INFINITY, f64::NAN]);
        for a in special.clone() {
            for b in special.clone() {
                assert_eq!(all_finite([a, b]), a.is_finite() && b.is_finite(), "{a}, {b}");
            }
        }
        assert!(all_finite([]));
        for e in -1074..=1023 {
            let v = 2f64.powi(e);
            assert!(all_finite([v, -v, v * 1.5]), "2^{e}");
        }
    }

    #[test]
    fn block_norms_are_the_norms_nan_and_overflow_alike() {
        // The plain norm where it does not overflow (to the bit, below), NaN with a NaN entry, the rescaled norm of
        // huge entries, infinite with an infinite entry.
        let cases = [
            (Vec6::new(3.0, -4.0, 12.0, 0.0, -0.0, 2.0), 13.0, 2.0),
            (Vec6::new(f64::NAN, 0.0, 0.0, 1.0, 2.0, 2.0), f64::NAN, 3.0),
            (Vec6::new(3e200, 4e200, 0.0, 0.0, f64::NEG_INFINITY, 0.0), 5e200, f64::INFINITY),
            (Vec6::new(f64::INFINITY, 1.0, 0.0, -1e300, -1e300, 0.0), f64::INFINITY, 2f64.sqrt() * 1e300),
        ];
        for (x, lin, ang) in cases {
            let (l, a) = block_norms(&x);
            for (got, want) in [(l, lin), (a, ang)] {
                let close = got == want || (got - want).abs() <= 1e-15 * want.abs();
                assert!(close || (got.is_nan() && want.is_nan()), "{x:?}: {got} vs {want}");
            }
        }
        let x = Vec6::new(0.3, -0.2, 0.1, 1.5, -0.5, 0.25);
        assert_eq!(block_norms(&x), (x.fixed_rows::<3>(0).norm(), x.fixed_rows::<3>(3).norm()));
    }

    #[test]
    fn the_factor_of_the_jacobian_is_that_of_its_normal_matrix_bit_for_bit() {
        // `of_jacobian` (JᵀJ factored from its upper triangle) against `new` of `normal_matrix`, the former
        // path: well-conditioned (Cholesky) and rank-deficient (damped) systems, the same solutions to the bit.
        for seed in 0..50 {
            let j = random_j(seed);
            let deficient = [j[0], j[1], j[0], j[1]];
            for jac in [j, deficient] {
                let rhs = transpose_times(&jac, &std::array::from_fn(|i| Vector2::new(i as f64 - 1.5, 0.5)));
                let (a, b) = (
                    LeastSquares::of_jacobian(&jac, 1e-10, 1e-3),
                    LeastSquares::new(&normal_matrix(&jac), 1e-10, 1e-3),
                );
                assert_eq!(a.solver(), b.solver(), "seed {seed}");
                assert_eq!(a.solve(&rhs), b.solve(&rhs), "seed {seed}");
                // And the normal matrix is JᵀJ of the stacked Jacobian.
                let mut stacked = nalgebra::SMatrix::<f64, 8, 6>::zeros();
                for (i, ji) in jac.iter().enumerate() {
                    stacked.fixed_view_mut::<2, 6>(2 * i, 0).copy_from(ji);
                }
                let direct = stacked.transpose() * stacked;
                assert!((normal_matrix(&jac) - direct).norm() <= 1e-12 * direct.norm());
            }
        }
    }

    #[test]
    fn cholesky_solution_equals_the_svd_pseudo_inverse() {
        let j = random_j(1);
        let e: [Vector2<f64>; 4] = std::array::from_fn(|i| Vector2::new(i as f64 - 1.5, 2.0 - i as f64));
        let (jtj, jte) = normal_equations(&j, &e);
        let (x, solver) = solve_least_squares(&jtj, &jte, 1e-10, 1e-3);
        assert_eq!(solver, Solver::Cholesky);
        let mut big = DMatrix::zeros(8, 6);
        let mut ev = nalgebra::DVector::zeros(8);
        for i in 0..4 {
            big.fixed_view_mut::<2, 6>(2 * i, 0).copy_from(&j[i]);
            ev.fixed_rows_mut::<2>(2 * i).copy_from(&e[i]);
        }
        let pinv = big.clone().pseudo_inverse(1e-12).unwrap();
        let expected = pinv * ev;
        assert!((x - Vec6::from_column_slice(expected.as_slice())).norm() < 1e-9 * expected.norm());
    }

    #[test]
    fn rank_deficient_systems_use_the_damped_pseudo_inverse() {
        // Two marks only: rank 4, JᵀJ singular.
        let j = random_j(2);
        let j2 = [j[0], j[1], j[0], j[1]];
        let e = [
            Vector2::new(1.0, 2.0),
            Vector2::new(-1.0, 0.5),
            Vector2::new(1.0, 2.0),
            Vector2::new(-1.0, 0.5),
        ];
        let (jtj, jte) = normal_equations(&j2, &e);
        let (x, solver) = solve_least_squares(&jtj, &jte, 1e-10, 1e-4);
        assert_eq!(solver, Solver::DampedSvd);
        assert!(x.iter().all(|v| v.is_finite()));
        // The damped solution is (nearly) the minimum-norm least-squares one: it fits the reachable error.
        let mut big = DMatrix::zeros(8, 6);
        let mut ev = nalgebra::DVector::zeros(8);
        for i in 0..4 {
            big.fixed_view_mut::<2, 6>(2 * i, 0).copy_from(&j2[i]);
            ev.fixed_rows_mut::<2>(2 * i).copy_from(&e[i]);
        }
        let min_norm = big.pseudo_inverse(1e-9).unwrap() * ev;
        let diff = (x - Vec6::from_column_slice(min_norm.as_slice())).norm();
        assert!(diff < 1e-3 * min_norm.norm(), "{diff}");
    }

    #[test]
    fn normal_equations_match_the_stacked_products() {
        let j = random_j(4);
        let e: [Vector2<f64>; 4] =
            std::array::from_fn(|i| Vector2::new(0.5 * i as f64 - 1.0, 1.5 - i as f64));
        let (jtj, jte) = normal_equations(&j, &e);
        let mut big = DMatrix::zeros(8, 6);
        let mut ev = nalgebra::DVector::zeros(8);
        for i in 0..4 {
            big.fixed_view_mut::<2, 6>(2 * i, 0).copy_from(&j[i]);
            ev.fixed_rows_mut::<2>(2 * i).copy_from(&e[i]);
        }
        let expected_h = Matrix6::from_column_slice((big.transpose() * &big).as_slice());
        let expected_g = big.transpose() * ev;
        assert!((jtj - expected_h).norm() < 1e-9 * expected_h.norm());
        assert!((jte - Vec6::from_column_slice(expected_g.as_slice())).norm() < 1e-9 * expected_g.norm());
        assert_eq!(jtj, jtj.transpose());
    }

    #[test]
    fn braking_keeps_the_asked_deceleration_within_the_limit() {
        // The law T = g Ĵ⁺e along a line: V = g d, and with the braking factor V' = b V. Its deceleration
        // at distance d is dV'/dt = (dV'/dd) V' (finite differences), which must stay within 0.9 a.
        let lim = TwistLimits::default();
        let g = 6.0;
        let speed = |d: f64| {
            let t = Vec6::new(g * d, 0.0, 0.0, 0.0, 0.0, 0.0);
            t[0] * braking_scale(&t, g, &lim, 0.9)
        };
        let mut worst: f64 = 0.0;
        for i in 1..2000 {
            let d = i as f64 * 1e-4;
            let h = 1e-7;
            let decel = (speed(d + h) - speed(d - h)) / (2.0 * h) * speed(d);
            worst = worst.max(decel);
            // The braking curve above the switch, the exponential law below it.
            let switch = 0.9 * lim.linear_accel / (g * g);
            let expected = if d < switch { g * d } else { (0.9 * lim.linear_accel * d).sqrt() };
            assert!((speed(d) - expected).abs() < 1e-12, "{d}");
        }
        assert!(worst <= 0.9 * lim.linear_accel * (1.0 + 1e-6) && worst > 0.85, "{worst}");
        // Angular: the same with 4 rad/s².
        let t = Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 3.0);
        assert!((braking_scale(&t, g, &lim, 0.9) - (0.9f64 * 4.0 / 18.0).sqrt()).abs() < 1e-12);
        assert_eq!(braking_scale(&Vec6::zeros(), g, &lim, 0.9), 1.0);
    }

    #[test]
    fn gain_is_high_far_and_low_near() {
        let g = AdaptiveGain { far: 6.0, near: 1.0, scale_px: 10.0 };
        assert!((g.at(0.0) - 1.0).abs() < 1e-12);
        assert!(g.at(1000.0) > 5.999);
        assert!(g.at(5.0) < g.at(20.0));
    }

    #[test]
    fn limits_keep_the_direction_and_bound_speed_and_acceleration() {
        let lim =
            TwistLimits { linear_speed: 0.1, angular_speed: 0.5, linear_accel: 1.0, angular_accel: 2.0 };
        let desired = Vec6::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let mut t = Vec6::zeros();
        for _ in 0..100 {
            let next = lim.apply(&desired, &t, 0.01);
            let d = next - t;
            assert!(d.fixed_rows::<3>(0).norm() <= 0.01 + 1e-12);
            assert!(d.fixed_rows::<3>(3).norm() <= 0.02 + 1e-12);
            t = next;
        }
        assert!((t - Vec6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.1)).norm() < 1e-12, "{t}");
    }
}
