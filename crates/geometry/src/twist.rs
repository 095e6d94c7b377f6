//! Velocity twists (screws): a linear and an angular velocity, with the frame they are expressed in
//! stated by the owner.

use crate::se3::{self, Pose};
use crate::{Vec3, Vec6};

/// A velocity twist `(v, ω)`: linear velocity in m/s and angular velocity in rad/s.
///
/// The type does not carry the frame; name the variable after it (`gripper_twist`: the gripper's
/// body twist, expressed in the gripper frame G, the paper's screw `T = (V, Ω)`).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Twist {
    /// Linear velocity (m/s).
    pub linear: Vec3,
    /// Angular velocity (rad/s).
    pub angular: Vec3,
}

impl Twist {
    /// A twist from its linear (m/s) and angular (rad/s) parts.
    pub fn new(linear: Vec3, angular: Vec3) -> Self {
        Self { linear, angular }
    }

    /// A twist from the 6-vector `(v, ω)`.
    pub fn from_vector(xi: &Vec6) -> Self {
        Self { linear: xi.fixed_rows::<3>(0).into_owned(), angular: xi.fixed_rows::<3>(3).into_owned() }
    }

    /// The 6-vector `(v, ω)`.
    pub fn to_vector(&self) -> Vec6 {
        Vec6::new(self.linear.x, self.linear.y, self.linear.z, self.angular.x, self.angular.y, self.angular.z)
    }

    /// The same motion expressed in frame `a`, given this twist in frame `b` and `a_T_b`.
    pub fn transformed(&self, a_T_b: &Pose) -> Self {
        Self::from_vector(&(se3::twist_transform(a_T_b) * self.to_vector()))
    }

    /// Applies this body twist for `dt` seconds: `a_T_b · exp(T dt)` (the twist is in frame `b`).
    pub fn integrate(&self, a_T_b: &Pose, dt: f64) -> Pose {
        a_T_b * se3::exp(&(self.to_vector() * dt))
    }
}
