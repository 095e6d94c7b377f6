//! The arm-reachability filter: inverse kinematics of the pre-grasp and the grasp within joint limits, away
//! from singularities.
//!
//! The test mirrors what the simulator does before servoing (`sim::simulate::run`): the pre-grasp
//! `base_T_object · object_T_gripper · Tz(−standoff)` is solved from the seed, then the grasp from the pre-grasp
//! solution. Both solutions must lie at least `joint_margin` inside every joint limit, and the smallest singular
//! value of the arm's body Jacobian at both must be at least `min_singular_value` (the servo's damped least
//! squares starts damping below its singular threshold). A cheap necessary condition is tried first: no DH link
//! can move the origin by more than `√(a² + d²)`, so a pose farther from the base than the sum of those and the
//! tool offset is unreachable whatever the joints. Optionally, the arm's joints must stay above the table.

pub use crate::grasp::ArmJoints;
use crate::grasp::Grasp;
use geometry::Pose;
use robot::Arm;

/// The arm, where the object stands in its base frame, and how the inverse kinematics is seeded.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmView {
    /// The arm model whose inverse kinematics decides (the simulator checks with its true arm).
    pub arm: Arm,
    /// The object frame in the arm's base frame W.
    pub base_T_object: Pose,
    /// Joint angles (rad) the pre-grasp's inverse kinematics starts from; the grasp starts from the pre-grasp
    /// solution.
    pub seed: [f64; 6],
    /// Smallest distance of every joint to its limits at both solutions (rad).
    pub joint_margin: f64,
    /// Smallest singular value of the body Jacobian at both solutions (0 disables the test).
    pub min_singular_value: f64,
    /// Lowest height above the base plane `z = 0` (the table top in the simulator) allowed for the origins of
    /// the DH frames after the shoulder (elbow, wrists, flange) at both solutions (m); `f64::NEG_INFINITY`
    /// disables the test. It rejects the kinematically valid "shoulder flipped" solutions that put the upper arm
    /// through the table, which the inverse kinematics finds from some seeds.
    pub min_joint_height: f64,
}

/// Why a grasp is not reachable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unreachable {
    /// Farther from the base than the arm's longest possible reach.
    OutOfReach,
    /// The inverse kinematics did not converge, or a joint is outside its limits (less the margin).
    NoSolution,
    /// A solution exists but the Jacobian's smallest singular value is below the threshold.
    NearSingular,
    /// A solution exists but an arm joint is below the allowed height (through the table).
    JointBelowTable,
}

impl ArmView {
    /// An upper bound on the distance from the base origin to the gripper origin (m).
    pub fn max_reach(&self) -> f64 {
        self.arm.links.iter().map(|l| l.a.hypot(l.d)).sum::<f64>()
            + self.arm.flange_T_gripper.translation.vector.norm()
    }

    /// The joint solutions of the pre-grasp and the grasp at `object_T_gripper`, the pre-grasp backed off by
    /// `standoff` along the approach (−z of the gripper).
    pub fn solve(&self, object_T_gripper: &Pose, standoff: f64) -> Result<ArmJoints, Unreachable> {
        let base_T_grasp = self.base_T_object * object_T_gripper;
        let base_T_pre = Grasp::pre_grasp_of(&base_T_grasp, standoff);
        let reach = self.max_reach();
        if base_T_grasp.translation.vector.norm() > reach || base_T_pre.translation.vector.norm() > reach {
            return Err(Unreachable::OutOfReach);
        }
        let pregrasp = self.arm.inverse(&base_T_pre, &self.seed).map_err(|_| Unreachable::NoSolution)?;
        let grasp = self.arm.inverse(&base_T_grasp, &pregrasp).map_err(|_| Unreachable::NoSolution)?;
        for q in [&pregrasp, &grasp] {
            let inside = (0..6).all(|i| {
                q[i] >= self.arm.lower[i] + self.joint_margin && q[i] <= self.arm.upper[i] - self.joint_margin
            });
            if !inside {
                return Err(Unreachable::NoSolution);
            }
            let mut frame = Pose::identity();
            for (k, (l, &qk)) in self.arm.links.iter().zip(q.iter()).enumerate() {
                frame *= l.transform(qk);
                if k >= 1 && frame.translation.vector.z < self.min_joint_height {
                    return Err(Unreachable::JointBelowTable);
                }
            }
            if self.min_singular_value > 0.0 {
                let s = self.arm.jacobian_gripper(q).singular_values().min();
                if s.is_nan() || s < self.min_singular_value {
                    return Err(Unreachable::NearSingular);
                }
            }
        }
        Ok(ArmJoints { pregrasp, grasp })
    }

    /// Checks the fields: a finite base pose and seed, margins finite and at least 0.
    pub fn validate(&self) -> Result<(), &'static str> {
        let t = self.base_T_object.translation.vector;
        if !(t.iter().all(|v| v.is_finite())
            && self.base_T_object.rotation.coords.iter().all(|v| v.is_finite()))
        {
            return Err("base_T_object must be finite");
        }
        if self.seed.iter().any(|v| !v.is_finite()) {
            return Err("the seed joints must be finite");
        }
        if !(self.joint_margin.is_finite() && self.joint_margin >= 0.0) {
            return Err("joint_margin must be a finite angle >= 0");
        }
        if self.min_joint_height.is_nan() || self.min_joint_height == f64::INFINITY {
            return Err("min_joint_height must be a number below +infinity");
        }
        if !(self.min_singular_value.is_finite() && self.min_singular_value >= 0.0) {
            return Err("min_singular_value must be finite and >= 0");
        }
        Ok(())
    }
}
