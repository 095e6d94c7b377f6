//! A 6-DOF serial arm: forward kinematics, geometric Jacobian, damped least squares, joint limits,
//! inverse kinematics and kinematic errors.

use crate::dh::{self, DhLink};
use geometry::{Pose, Vec3, Vec6};
use nalgebra::{Matrix6, Translation3};

/// Joint velocities (rad/s), one per joint.
pub type JointVelocities = [f64; 6];

/// Reasons an arm computation cannot be done.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArmError {
    /// A joint angle or a twist component is NaN or infinite.
    #[error("a joint angle or twist component is not finite")]
    NotFinite,
    /// The inverse kinematics did not reach the target.
    #[error("inverse kinematics did not converge (residual {translation_m:.2e} m, {rotation_rad:.2e} rad)")]
    IkFailed {
        /// Remaining translation error (m).
        translation_m: f64,
        /// Remaining rotation error (rad).
        rotation_rad: f64,
    },
    /// The inverse kinematics solution violates a joint limit.
    #[error("joint {joint} at {angle_rad:.3} rad is outside its limits")]
    OutsideLimits {
        /// Joint index (0-based).
        joint: usize,
        /// Its angle (rad).
        angle_rad: f64,
    },
    /// The arm description is invalid.
    #[error("invalid arm: {0}")]
    Invalid(&'static str),
}

/// A 6-DOF arm: DH links, the gripper on the flange, joint limits and speed limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Arm {
    /// The six links, base to flange.
    pub links: [DhLink; 6],
    /// The gripper frame G in the flange frame F.
    pub flange_T_gripper: Pose,
    /// Lower joint limits (rad).
    pub lower: [f64; 6],
    /// Upper joint limits (rad).
    pub upper: [f64; 6],
    /// Largest joint speed (rad/s), per joint.
    pub max_speed: [f64; 6],
}

impl Arm {
    /// A UR5e (published DH parameters, ±360° joint range except the elbow at ±180°, 180°/s) with a gripper
    /// whose frame G lies `tool_length` metres along the flange's z axis (same orientation).
    pub fn ur5e(tool_length: f64) -> Self {
        use std::f64::consts::{PI, TAU};
        Self {
            links: dh::ur5e(),
            flange_T_gripper: Pose::from_parts(Translation3::new(0.0, 0.0, tool_length), Default::default()),
            lower: [-TAU, -TAU, -PI, -TAU, -TAU, -TAU],
            upper: [TAU, TAU, PI, TAU, TAU, TAU],
            max_speed: [PI; 6],
        }
    }

    /// A copy with kinematic errors: every non-zero link length `a` and offset `d` scaled by
    /// `1 + s_i · length_error` and every joint offset shifted by `s_i · offset_error_rad`, with the fixed
    /// sign pattern `s = (+1, −1, +1, −1, +1, −1)` (a deterministic, reproducible worst-ish case).
    pub fn with_errors(&self, length_error: f64, offset_error_rad: f64) -> Self {
        let mut arm = self.clone();
        for (i, l) in arm.links.iter_mut().enumerate() {
            let s = if i % 2 == 0 { 1.0 } else { -1.0 };
            l.a *= 1.0 + s * length_error;
            l.d *= 1.0 + s * length_error;
            l.offset += s * offset_error_rad;
        }
        arm
    }

    /// Forward kinematics: `base_T_gripper` at joint angles `q` (rad).
    pub fn forward(&self, q: &[f64; 6]) -> Pose {
        let mut t = Pose::identity();
        for (l, &qi) in self.links.iter().zip(q) {
            t *= l.transform(qi);
        }
        t * self.flange_T_gripper
    }

    /// The geometric Jacobian in the base frame: `(v, ω) = J q̇`, with `v` the velocity of the gripper
    /// origin and `ω` the angular velocity, both expressed in W.
    pub fn jacobian_base(&self, q: &[f64; 6]) -> Matrix6<f64> {
        let mut frames = [Pose::identity(); 7];
        for i in 0..6 {
            frames[i + 1] = frames[i] * self.links[i].transform(q[i]);
        }
        let tip = (frames[6] * self.flange_T_gripper).translation.vector;
        let mut j = Matrix6::zeros();
        for i in 0..6 {
            let z: Vec3 = frames[i].rotation * Vec3::z();
            let o = frames[i].translation.vector;
            let v = z.cross(&(tip - o));
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        j
    }

    /// The body Jacobian: the gripper's body twist in G, `T = J_G q̇` (`J_G = diag(Rᵀ, Rᵀ) J_W`).
    pub fn jacobian_gripper(&self, q: &[f64; 6]) -> Matrix6<f64> {
        let base_T_gripper = self.forward(q);
        let rt = base_T_gripper.rotation.inverse().to_rotation_matrix().into_inner();
        let jw = self.jacobian_base(q);
        let mut j = Matrix6::zeros();
        j.fixed_view_mut::<3, 6>(0, 0).copy_from(&(rt * jw.fixed_view::<3, 6>(0, 0)));
        j.fixed_view_mut::<3, 6>(3, 0).copy_from(&(rt * jw.fixed_view::<3, 6>(3, 0)));
        j
    }

    /// Joint velocities for a gripper body twist (in G) by damped least squares,
    /// `q̇ = Jᵀ (J Jᵀ + λ² I)⁻¹ T`, with `λ` growing as the smallest singular value of J falls below
    /// `singular_threshold` (Nakamura–Hanafusa), then scaled down uniformly to respect the speed limits.
    ///
    /// ```
    /// use geometry::Vec6;
    /// use robot::Arm;
    ///
    /// let arm = Arm::ur5e(0.15);
    /// let q = [0.3, -1.2, 1.4, -1.8, -1.57, 0.4];
    /// // 5 cm/s along the gripper's approach axis z (a body twist in G: (v, ω), m/s and rad/s).
    /// let twist = Vec6::new(0.0, 0.0, 0.05, 0.0, 0.0, 0.0);
    /// let qd = arm.joint_velocities(&q, &twist, 0.05, 0.02).unwrap();
    /// // Away from singularities the joints reproduce the twist: J_G q̇ = T.
    /// let reproduced = arm.jacobian_gripper(&q) * Vec6::from_row_slice(&qd);
    /// assert!((reproduced - twist).norm() < 1e-6);
    /// ```
    pub fn joint_velocities(
        &self,
        q: &[f64; 6],
        gripper_twist: &Vec6,
        max_damping: f64,
        singular_threshold: f64,
    ) -> Result<JointVelocities, ArmError> {
        if q.iter().chain(gripper_twist.iter()).any(|v| !v.is_finite()) {
            return Err(ArmError::NotFinite);
        }
        let j = self.jacobian_gripper(q);
        let jjt = j * j.transpose();
        let sigma_min = jjt.symmetric_eigenvalues().min().max(0.0).sqrt();
        let lambda2 = if sigma_min < singular_threshold {
            max_damping * max_damping * (1.0 - (sigma_min / singular_threshold).powi(2))
        } else {
            0.0
        };
        let a = jjt + Matrix6::identity() * (lambda2 + 1e-12);
        let y = a.cholesky().ok_or(ArmError::Invalid("singular damped system"))?.solve(gripper_twist);
        let qd = j.transpose() * y;
        let mut scale: f64 = 1.0;
        for i in 0..6 {
            let m = self.max_speed[i];
            if qd[i].abs() > m {
                scale = scale.min(m / qd[i].abs());
            }
        }
        Ok(std::array::from_fn(|i| qd[i] * scale))
    }

    /// Whether `q` is within the joint limits; the first joint outside them otherwise.
    pub fn check_limits(&self, q: &[f64; 6]) -> Result<(), ArmError> {
        for i in 0..6 {
            if !(self.lower[i]..=self.upper[i]).contains(&q[i]) {
                return Err(ArmError::OutsideLimits { joint: i, angle_rad: q[i] });
            }
        }
        Ok(())
    }
}

/// An angle wrapped into (−π, π] (rad).
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = a.rem_euclid(TAU);
    if w > PI { w - TAU } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::{Twist, se3};
    use proptest::prelude::*;

    fn joints() -> impl Strategy<Value = [f64; 6]> {
        prop::array::uniform6(-3.0..3.0f64)
    }

    proptest! {
        #[test]
        fn geometric_jacobian_matches_finite_differences(q in joints(), k in 0usize..6) {
            let arm = Arm::ur5e(0.15).with_errors(0.03, 0.01);
            let h = 1e-6;
            let mut qp = q;
            qp[k] += h;
            let mut qm = q;
            qm[k] -= h;
            let (tp, tm) = (arm.forward(&qp), arm.forward(&qm));
            let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
            let w = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
            let j = arm.jacobian_base(&q);
            prop_assert!((j.fixed_view::<3, 1>(0, k) - v).norm() < 1e-7);
            prop_assert!((j.fixed_view::<3, 1>(3, k) - w).norm() < 1e-7);
            // Body twist: forward(q + h e_k) ≈ forward(q) · exp(J_G e_k h).
            let jg = arm.jacobian_gripper(&q).column(k).into_owned();
            let body = se3::log(&(tm.inverse() * tp)) / (2.0 * h);
            prop_assert!((jg - body).norm() < 1e-6, "{jg} vs {body}");
        }

        #[test]
        fn damped_least_squares_reproduces_the_twist_away_from_singularities(
            q in joints(), t in prop::array::uniform6(-0.1..0.1f64)
        ) {
            let arm = Arm::ur5e(0.15);
            let j = arm.jacobian_gripper(&q);
            prop_assume!(j.singular_values().min() > 0.05);
            let twist = Vec6::from(t);
            let qd = arm.joint_velocities(&q, &twist, 0.05, 0.01).unwrap();
            let back = j * Vec6::from(qd);
            prop_assert!((back - twist).norm() < 1e-8);
        }

        #[test]
        fn inverse_kinematics_round_trips(q in prop::array::uniform6(-2.0..2.0f64)) {
            let arm = Arm::ur5e(0.15);
            prop_assume!(arm.jacobian_gripper(&q).singular_values().min() > 0.05);
            let target = arm.forward(&q);
            let mut seed = q;
            for s in seed.iter_mut() { *s += 0.1; }
            let sol = arm.inverse(&target, &seed).unwrap();
            let (dr, dt) = se3::distance(&arm.forward(&sol), &target);
            prop_assert!(dr < 1e-9 && dt < 1e-9);
        }
    }

    #[test]
    fn integrating_joint_velocities_follows_the_body_twist() {
        let arm = Arm::ur5e(0.15);
        let q0 = [0.3, -1.2, 1.5, -1.8, -1.5, 0.4];
        let twist = Twist::new(Vec3::new(0.02, -0.01, 0.03), Vec3::new(0.1, 0.05, -0.2));
        let dt = 1e-3;
        let mut q = q0;
        let mut expected = arm.forward(&q0);
        for _ in 0..500 {
            let qd = arm.joint_velocities(&q, &twist.to_vector(), 0.05, 0.01).unwrap();
            // Midpoint integration of the joints.
            let mut qm = q;
            for i in 0..6 {
                qm[i] += 0.5 * dt * qd[i];
            }
            let qd = arm.joint_velocities(&qm, &twist.to_vector(), 0.05, 0.01).unwrap();
            for i in 0..6 {
                q[i] += dt * qd[i];
            }
            expected = twist.integrate(&expected, dt);
        }
        let (dr, dt_) = se3::distance(&arm.forward(&q), &expected);
        assert!(dr < 1e-6 && dt_ < 1e-6, "{dr} {dt_}");
    }

    #[test]
    fn speed_limits_and_bad_input() {
        let arm = Arm::ur5e(0.15);
        let q = [0.3, -1.2, 1.5, -1.8, -1.5, 0.4];
        let qd = arm.joint_velocities(&q, &Vec6::new(5.0, 0.0, 0.0, 0.0, 0.0, 9.0), 0.05, 0.01).unwrap();
        assert!(qd.iter().all(|v| v.abs() <= std::f64::consts::PI + 1e-12));
        assert!(qd.iter().any(|v| (v.abs() - std::f64::consts::PI).abs() < 1e-9));
        assert_eq!(
            arm.joint_velocities(&[f64::NAN; 6], &Vec6::zeros(), 0.05, 0.01),
            Err(ArmError::NotFinite)
        );
        assert!(matches!(
            arm.check_limits(&[0.0, 0.0, 4.0, 0.0, 0.0, 0.0]),
            Err(ArmError::OutsideLimits { joint: 2, .. })
        ));
    }

    #[test]
    fn kinematic_errors_move_the_gripper() {
        let arm = Arm::ur5e(0.15);
        let bad = arm.with_errors(0.05, 0.0);
        let q = [0.3, -1.2, 1.5, -1.8, -1.5, 0.4];
        let (_, dt) = se3::distance(&arm.forward(&q), &bad.forward(&q));
        assert!(dt > 0.01 && dt < 0.1, "{dt}");
        assert_eq!(bad.links[1].a, -0.425 * 0.95);
    }
}
