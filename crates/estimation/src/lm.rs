//! Levenberg–Marquardt for the off-line estimators: one damped Gauss–Newton driver ([`run`]) with the damping
//! schedule as data ([`Schedule`]), and its fixed-size form on a manifold ([`minimize`]).
//!
//! A [`Problem`] gives, at parameters `p`, its cost `c(p)`, a linearization (typically the Gauss–Newton normal
//! equations `H = Σ Jᵀ W J`, `g = Σ Jᵀ W r`) and, for a damping `λ`, the trial point of the damped step (for the
//! fixed-size form, `(H + λ diag(max(H_kk, floor))) δ = −g` by Cholesky, Marquardt's scaling, then `p ⊕ δ`).
//! Each iteration tries damped steps until one is accepted (its cost not higher, or lower, than the current
//! one), then shrinks `λ`; a refused step (a singular damped system, an undefined or higher cost) grows `λ`
//! and tries again. It stops when no damping is accepted within the tries, when `λ` grows past its cap, when
//! the relative decrease, the step or the cost falls below the tolerances, when the problem says it has
//! converged, or after the iteration or trial budget.
//!
//! The estimators on it: Horaud–Dornaika's nonlinear hand-eye, the maximum-likelihood hand-eye, the hand-eye
//! pixel refinement (its trial step eliminates the station blocks), the intrinsics from the robot's motion
//! (`handeye::selfcal`), the object's pose with known intrinsics (`object_pose`), the alignment's camera models, the
//! localization's robust camera fit (`vision::camfit`) and the arm's inverse kinematics (`robot::Arm::inverse`);
//! each keeps the schedule it was tuned with. The servo loop's per-frame pose refinement keeps its own
//! allocation-free specialised solver (`pose::refine`): it runs every frame, and its step count and damping
//! schedule are tuned to a warm start.

use nalgebra::{SMatrix, SVector};

/// A nonlinear least-squares problem for [`run`].
pub trait Problem {
    /// The parameters (with whatever the problem caches at them: residuals, normal equations).
    type Param;
    /// The linearization at a point (normal equations, say).
    type Linear;
    /// The cost at `p`, or `None` where it is undefined (a point behind a camera, say).
    fn cost(&self, p: &Self::Param) -> Option<f64>;
    /// The linearization at `p`; `None` stops the driver at `p`.
    fn linearize(&self, p: &Self::Param) -> Option<Self::Linear>;
    /// The trial point of the step damped by `lambda` from `p`.
    fn trial(&self, p: &Self::Param, linear: &Self::Linear, lambda: f64) -> Trial<Self::Param>;
    /// Whether `p` is already a solution (checked before each iteration); never, unless the problem says so.
    fn converged(&self, _p: &Self::Param) -> bool {
        false
    }
}

/// One damped step tried by [`run`].
#[derive(Debug, Clone)]
pub enum Trial<P> {
    /// The damped system is singular: `λ` grows by [`Schedule::grow_singular`].
    Singular,
    /// The step leaves the cost's domain: `λ` grows by [`Schedule::grow`].
    Undefined,
    /// The trial point and the length of its step.
    Step(P, f64),
}

/// How an accepted step shrinks `λ` (kept as each estimator was tuned: `λ · 0.1` and `λ / 10` round apart).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shrink {
    /// `λ · f`.
    Times(f64),
    /// `λ / d`.
    Over(f64),
}

/// Which trial costs are accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accept {
    /// A cost not higher than the current one.
    NotHigher,
    /// A cost lower than the current one.
    Lower,
}

/// The damping schedule and the stopping rules of [`run`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    /// The starting damping `λ`.
    pub lambda: f64,
    /// How an accepted step shrinks `λ`.
    pub shrink: Shrink,
    /// The least `λ` after a shrink.
    pub lambda_min: f64,
    /// The growth of `λ` after a refused step (an undefined or too high cost).
    pub grow: f64,
    /// The growth of `λ` after a singular damped system.
    pub grow_singular: f64,
    /// Give up when a growth brings `λ` to this or above.
    pub lambda_max: f64,
    /// Accepted steps at most.
    pub max_iterations: usize,
    /// Trials per accepted step at most.
    pub max_tries: usize,
    /// Trials in all at most.
    pub max_trials: usize,
    /// Which trial costs are accepted.
    pub accept: Accept,
    /// Stop when an accepted step lowers the cost by at most this fraction of it.
    pub relative_tolerance: f64,
    /// Stop when an accepted step is shorter than this.
    pub step_tolerance: f64,
    /// Stop when an accepted step brings the cost below this.
    pub cost_tolerance: f64,
}

impl Schedule {
    /// Marquardt's schedule (`λ · 0.1` down to 10⁻¹², ×10 up, no cap, costs not higher accepted) with the
    /// given start, budgets and tolerances (no cost tolerance).
    pub const fn marquardt(
        lambda: f64,
        max_iterations: usize,
        max_tries: usize,
        relative: f64,
        step: f64,
    ) -> Self {
        Schedule {
            lambda,
            shrink: Shrink::Times(0.1),
            lambda_min: 1e-12,
            grow: 10.0,
            grow_singular: 10.0,
            lambda_max: f64::INFINITY,
            max_iterations,
            max_tries,
            max_trials: usize::MAX,
            accept: Accept::NotHigher,
            relative_tolerance: relative,
            step_tolerance: step,
            cost_tolerance: 0.0,
        }
    }
}

/// The outcome of [`run`] and [`minimize`].
#[derive(Debug, Clone)]
pub struct LmResult<P> {
    /// The parameters reached.
    pub param: P,
    /// Their cost.
    pub cost: f64,
    /// Steps accepted.
    pub accepted: usize,
}

/// Levenberg–Marquardt from `p0` on `schedule`; `None` when the cost at `p0` is undefined.
pub fn run<P: Problem>(problem: &P, p0: P::Param, schedule: &Schedule) -> Option<LmResult<P::Param>> {
    let mut cost = problem.cost(&p0)?;
    let mut p = p0;
    let mut damping = Damping { lambda: schedule.lambda, trials: 0 };
    let mut accepted = 0;
    while accepted < schedule.max_iterations && !problem.converged(&p) {
        let Some(linear) = problem.linearize(&p) else {
            break;
        };
        let Some((next, next_cost, step_norm)) = damping.step(problem, &p, &linear, cost, schedule) else {
            break;
        };
        let converged = cost - next_cost <= schedule.relative_tolerance * cost
            || step_norm < schedule.step_tolerance
            || next_cost < schedule.cost_tolerance;
        (p, cost) = (next, next_cost);
        accepted += 1;
        damping.lambda = match schedule.shrink {
            Shrink::Times(f) => damping.lambda * f,
            Shrink::Over(d) => damping.lambda / d,
        }
        .max(schedule.lambda_min);
        if converged {
            break;
        }
    }
    Some(LmResult { param: p, cost, accepted })
}

/// The driver's damping `λ` and the trials it has spent.
struct Damping {
    lambda: f64,
    trials: usize,
}

impl Damping {
    /// The first accepted damped step from `p`: `(trial point, its cost, step length)`, or `None` when the tries,
    /// the trials or the damping's cap run out first.
    fn step<P: Problem>(
        &mut self,
        problem: &P,
        p: &P::Param,
        linear: &P::Linear,
        cost: f64,
        schedule: &Schedule,
    ) -> Option<(P::Param, f64, f64)> {
        for _ in 0..schedule.max_tries {
            if self.trials >= schedule.max_trials {
                return None;
            }
            self.trials += 1;
            let growth = match problem.trial(p, linear, self.lambda) {
                Trial::Singular => schedule.grow_singular,
                Trial::Undefined => schedule.grow,
                Trial::Step(next, step_norm) => match problem.cost(&next) {
                    Some(c) if accepts(schedule.accept, c, cost) => return Some((next, c, step_norm)),
                    _ => schedule.grow,
                },
            };
            self.lambda *= growth;
            if self.lambda >= schedule.lambda_max {
                return None;
            }
        }
        None
    }
}

/// Whether a trial cost `c` is accepted against the current `cost`.
fn accepts(rule: Accept, c: f64, cost: f64) -> bool {
    match rule {
        Accept::NotHigher => c <= cost,
        Accept::Lower => c < cost,
    }
}

/// The Marquardt step `δ` of `(H + λ diag(max(H_kk, floor))) δ = −g` by Cholesky; `None` when singular.
pub fn marquardt_step<const D: usize>(
    h: &SMatrix<f64, D, D>,
    g: &SVector<f64, D>,
    lambda: f64,
    floor: f64,
) -> Option<SVector<f64, D>> {
    let mut damped = *h;
    for k in 0..D {
        damped[(k, k)] += lambda * h[(k, k)].max(floor);
    }
    Some(-damped.cholesky()?.solve(g))
}

/// A nonlinear least-squares problem with a `D`-dimensional step on a manifold, for [`minimize`].
pub trait LeastSquares<const D: usize> {
    /// The parameters (a pose, a pair of poses, ...).
    type Param;
    /// The cost `Σ rᵀ W r` at `p`, or `None` where it is undefined (a point behind a camera, say).
    fn cost(&self, p: &Self::Param) -> Option<f64>;
    /// The normal equations `(H, g)` of the step at `p`.
    fn normal_equations(&self, p: &Self::Param) -> Option<(SMatrix<f64, D, D>, SVector<f64, D>)>;
    /// `p ⊕ δ`.
    fn retract(&self, p: &Self::Param, step: &SVector<f64, D>) -> Self::Param;
}

/// The settings of [`minimize`]: Marquardt's schedule ([`Schedule::marquardt`]) and scaling floor.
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

/// A [`LeastSquares`] problem as a [`Problem`]: the Marquardt step of its normal equations, retracted.
struct Fixed<'a, L, const D: usize> {
    problem: &'a L,
    floor: f64,
}

impl<L: LeastSquares<D>, const D: usize> Problem for Fixed<'_, L, D> {
    type Param = L::Param;
    type Linear = (SMatrix<f64, D, D>, SVector<f64, D>);
    fn cost(&self, p: &L::Param) -> Option<f64> {
        self.problem.cost(p)
    }
    fn linearize(&self, p: &L::Param) -> Option<Self::Linear> {
        self.problem.normal_equations(p)
    }
    fn trial(&self, p: &L::Param, (h, g): &Self::Linear, lambda: f64) -> Trial<L::Param> {
        match marquardt_step(h, g, lambda, self.floor) {
            Some(step) => Trial::Step(self.problem.retract(p, &step), step.norm()),
            None => Trial::Singular,
        }
    }
}

/// Levenberg–Marquardt from `p0` with Marquardt's schedule; `None` when the cost at `p0` is undefined.
pub fn minimize<const D: usize, L: LeastSquares<D>>(
    problem: &L,
    p0: L::Param,
    options: &LmOptions,
) -> Option<LmResult<L::Param>> {
    let schedule = Schedule::marquardt(
        options.lambda,
        options.max_iterations,
        options.max_tries,
        options.relative_tolerance,
        options.step_tolerance,
    );
    run(&Fixed { problem, floor: options.damping_floor }, p0, &schedule)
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
