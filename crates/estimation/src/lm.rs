//! Levenberg–Marquardt for the off-line estimators: one damped Gauss–Newton driver over a fixed-size parameter
//! step on a manifold.
//!
//! A problem gives, at parameters `p`, the cost `c(p) = Σ rᵀ W r` and the Gauss–Newton normal equations
//! `H = Σ Jᵀ W J`, `g = Σ Jᵀ W r` of the step `δ` (the residual's first-order change `r + J δ`), and a retraction
//! `p ⊕ δ` (for a pose `p · exp(δ)`). Each iteration solves `(H + λ diag(max(H_kk, floor))) δ = −g` by Cholesky
//! (Marquardt's scaling), accepts `p ⊕ δ` when it does not raise the cost (then `λ ← max(λ/10, 10⁻¹²)`), and
//! otherwise raises `λ` tenfold and tries again. It stops when no damping lowers the cost, when the relative
//! decrease or the step falls below the tolerances, or after `max_iterations`.
//!
//! The servo loop's per-frame pose refinement keeps its own allocation-free specialised solver
//! (`pose::refine`): it runs every frame, and its step count and damping schedule are tuned to a warm start.

use nalgebra::{SMatrix, SVector};

/// A nonlinear least-squares problem with a `D`-dimensional step.
pub trait LeastSquares<const D: usize> {
    /// The parameters (a pose, a pair of poses, ...).
    type Param: Clone;
    /// The cost `Σ rᵀ W r` at `p`, or `None` where it is undefined (a point behind a camera, say).
    fn cost(&self, p: &Self::Param) -> Option<f64>;
    /// The normal equations `(H, g)` of the step at `p`.
    fn normal_equations(&self, p: &Self::Param) -> Option<(SMatrix<f64, D, D>, SVector<f64, D>)>;
    /// `p ⊕ δ`.
    fn retract(&self, p: &Self::Param, step: &SVector<f64, D>) -> Self::Param;
}

/// The driver's settings.
#[derive(Debug, Clone, Copy)]
pub struct LmOptions {
    /// The starting damping `λ`.
    pub lambda: f64,
    /// Outer iterations at most (one accepted step each).
    pub max_iterations: usize,
    /// Damping increases tried per iteration before giving up.
    pub max_tries: usize,
    /// The least diagonal entry used in Marquardt's scaling.
    pub damping_floor: f64,
    /// Stop when an accepted step lowers the cost by at most this fraction of it.
    pub relative_tolerance: f64,
    /// Stop when an accepted step is shorter than this.
    pub step_tolerance: f64,
}

/// The outcome of [`minimize`].
#[derive(Debug, Clone)]
pub struct LmResult<P> {
    /// The parameters reached.
    pub param: P,
    /// Their cost.
    pub cost: f64,
    /// Steps accepted.
    pub accepted: usize,
}

/// Levenberg–Marquardt from `p0`; `None` when the cost at `p0` is undefined.
pub fn minimize<const D: usize, L: LeastSquares<D>>(
    problem: &L,
    p0: L::Param,
    options: &LmOptions,
) -> Option<LmResult<L::Param>> {
    let mut cost = problem.cost(&p0)?;
    let mut p = p0;
    let mut lambda = options.lambda;
    let mut accepted = 0;
    for _ in 0..options.max_iterations {
        let Some((h, g)) = problem.normal_equations(&p) else {
            break;
        };
        let Some((next, next_cost, step_norm)) = damped_step(problem, &p, cost, &h, &g, &mut lambda, options)
        else {
            break;
        };
        let converged =
            cost - next_cost <= options.relative_tolerance * cost || step_norm < options.step_tolerance;
        (p, cost) = (next, next_cost);
        accepted += 1;
        lambda = (lambda * 0.1).max(1e-12);
        if converged {
            break;
        }
    }
    Some(LmResult { param: p, cost, accepted })
}

/// The first damped step from `p` that does not raise the cost, raising `lambda` tenfold after each refusal:
/// `(p ⊕ δ, its cost, |δ|)`, or `None` after `max_tries` refusals.
fn damped_step<const D: usize, L: LeastSquares<D>>(
    problem: &L,
    p: &L::Param,
    cost: f64,
    h: &SMatrix<f64, D, D>,
    g: &SVector<f64, D>,
    lambda: &mut f64,
    options: &LmOptions,
) -> Option<(L::Param, f64, f64)> {
    for _ in 0..options.max_tries {
        let mut damped = *h;
        for k in 0..D {
            damped[(k, k)] += *lambda * h[(k, k)].max(options.damping_floor);
        }
        let Some(cholesky) = damped.cholesky() else {
            *lambda *= 10.0;
            continue;
        };
        let step = -cholesky.solve(g);
        let next = problem.retract(p, &step);
        match problem.cost(&next) {
            Some(next_cost) if next_cost <= cost => return Some((next, next_cost, step.norm())),
            _ => *lambda *= 10.0,
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    /// Rosenbrock's function as the residuals `(10 (y − x²), 1 − x)`: minimum 0 at (1, 1).
    struct Rosenbrock;

    impl LeastSquares<2> for Rosenbrock {
        type Param = Vector2<f64>;
        fn cost(&self, p: &Vector2<f64>) -> Option<f64> {
            Some((10.0 * (p.y - p.x * p.x)).powi(2) + (1.0 - p.x).powi(2))
        }
        fn normal_equations(&self, p: &Vector2<f64>) -> Option<(Matrix2<f64>, Vector2<f64>)> {
            let r = Vector2::new(10.0 * (p.y - p.x * p.x), 1.0 - p.x);
            let j = Matrix2::new(-20.0 * p.x, 10.0, -1.0, 0.0);
            Some((j.transpose() * j, j.transpose() * r))
        }
        fn retract(&self, p: &Vector2<f64>, step: &Vector2<f64>) -> Vector2<f64> {
            p + step
        }
    }

    const OPTIONS: LmOptions = LmOptions {
        lambda: 1e-3,
        max_iterations: 200,
        max_tries: 10,
        damping_floor: 1e-12,
        relative_tolerance: 1e-15,
        step_tolerance: 1e-14,
    };

    #[test]
    fn reaches_the_minimum_of_rosenbrock_from_far() {
        let fit = minimize(&Rosenbrock, Vector2::new(-1.2, 1.0), &OPTIONS).unwrap();
        assert!((fit.param - Vector2::new(1.0, 1.0)).norm() < 1e-8, "{:?}", fit.param);
        assert!(fit.cost < 1e-16);
    }

    #[test]
    fn never_raises_the_cost_and_stops_at_the_iteration_limit() {
        let start = Vector2::new(-1.2, 1.0);
        let c0 = Rosenbrock.cost(&start).unwrap();
        let short = LmOptions { max_iterations: 3, ..OPTIONS };
        let fit = minimize(&Rosenbrock, start, &short).unwrap();
        assert!(fit.accepted <= 3);
        assert!(fit.cost <= c0);
    }

    #[test]
    fn an_undefined_start_is_refused() {
        struct Undefined;
        impl LeastSquares<1> for Undefined {
            type Param = f64;
            fn cost(&self, _: &f64) -> Option<f64> {
                None
            }
            fn normal_equations(&self, _: &f64) -> Option<(SMatrix<f64, 1, 1>, SVector<f64, 1>)> {
                None
            }
            fn retract(&self, p: &f64, s: &SVector<f64, 1>) -> f64 {
                p + s[0]
            }
        }
        assert!(minimize(&Undefined, 0.0, &OPTIONS).is_none());
    }
}
