//! The arm's numerical inverse kinematics as a problem of the off-line Levenberg–Marquardt driver
//! (`estimation::lm`): the body-frame pose error `ξ = log(forward(q)⁻¹ · target)` minimised over the joints.

use crate::arm::{Arm, ArmError, wrap_angle};
use estimation::lm::{self, Accept, Problem, Schedule, Shrink, Trial};
use geometry::{Pose, Vec6, se3};
use nalgebra::Matrix6;

/// Joint angles with their pose error `ξ`.
#[derive(Debug, Clone, Copy)]
struct Joints {
    /// The joint angles (rad).
    pub q: [f64; 6],
    /// `log(forward(q)⁻¹ · target)`: translation (m) then rotation (rad), in G.
    pub xi: Vec6,
}

/// Reaching `target` with `arm`.
struct Reach<'a> {
    pub arm: &'a Arm,
    pub target: &'a Pose,
}

impl Reach<'_> {
    /// `q` with its pose error.
    pub fn at(&self, q: [f64; 6]) -> Joints {
        Joints { q, xi: se3::log(&(self.arm.forward(&q).inverse() * self.target)) }
    }
}

/// Where the error counts as reached: 1e-10 m and 1e-10 rad.
fn reached(xi: &Vec6) -> bool {
    xi.fixed_rows::<3>(0).norm() < 1e-10 && xi.fixed_rows::<3>(3).norm() < 1e-10
}

impl Problem for Reach<'_> {
    type Param = Joints;
    type Linear = (Matrix6<f64>, Vec6);
    fn cost(&self, p: &Joints) -> Option<f64> {
        Some(p.xi.norm_squared())
    }
    fn linearize(&self, p: &Joints) -> Option<Self::Linear> {
        let j = self.arm.jacobian_gripper(&p.q);
        Some((j.transpose() * j, j.transpose() * p.xi))
    }
    /// Levenberg's damping `JᵀJ + λ diag(JᵀJ) + 10⁻¹² I`, each step kept within the linearization's reach
    /// (its largest joint change at most 0.3 rad: large steps come near singularities).
    fn trial(&self, p: &Joints, (jtj, g): &Self::Linear, lambda: f64) -> Trial<Joints> {
        let a = jtj + Matrix6::from_diagonal(&(jtj.diagonal() * lambda)) + Matrix6::identity() * 1e-12;
        let Some(chol) = a.cholesky() else {
            return Trial::Singular;
        };
        let mut dq = chol.solve(g);
        dq *= (0.3 / dq.amax()).min(1.0);
        let mut q = p.q;
        for i in 0..6 {
            q[i] += dq[i];
        }
        Trial::Step(self.at(q), dq.norm())
    }
    fn converged(&self, p: &Joints) -> bool {
        reached(&p.xi)
    }
}

/// The schedule the solver was tuned with: `λ` from 10⁻⁴, `/3` down to 10⁻¹², ×4 after a refused step (×10
/// after a singular one), 20 tries per step, 300 steps; only lower errors accepted, no other stopping rule.
const SCHEDULE: Schedule = Schedule {
    shrink: Shrink::Over(3.0),
    grow: 4.0,
    accept: Accept::Lower,
    ..Schedule::marquardt(1e-4, 300, 20, 0.0, 0.0)
};

/// Levenberg–Marquardt from `seed` towards `target`: the joints reached, whether or not at the target.
fn solve(arm: &Arm, target: &Pose, seed: &[f64; 6]) -> Joints {
    let reach = Reach { arm, target };
    let start = reach.at(*seed);
    lm::run(&reach, start, &SCHEDULE).map_or(start, |fit| fit.param)
}

impl Arm {
    /// Numerical inverse kinematics from `seed` (Levenberg–Marquardt on the body-frame pose error
    /// `log(forward(q)⁻¹ · target)`, through the off-line driver `estimation::lm`: a step is kept only when it
    /// lowers the error, and the damping adapts, so the solver neither overshoots near a singularity nor stalls
    /// where a fixed small damping would): joint angles in (−π, π] with `forward(q) = base_T_gripper` to
    /// 1e-10 m / rad, within the joint limits.
    pub fn inverse(&self, base_T_gripper: &Pose, seed: &[f64; 6]) -> Result<[f64; 6], ArmError> {
        let Joints { mut q, xi } = solve(self, base_T_gripper, seed);
        if !reached(&xi) {
            return Err(ArmError::IkFailed {
                translation_m: xi.fixed_rows::<3>(0).norm(),
                rotation_rad: xi.fixed_rows::<3>(3).norm(),
            });
        }
        // Joints are periodic: return the angles in (−π, π], the middle of every joint's range.
        for v in q.iter_mut() {
            *v = wrap_angle(*v);
        }
        self.check_limits(&q)?;
        Ok(q)
    }
}
