//! Arm kinematics: a 6-DOF arm described by standard Denavit–Hartenberg parameters (a UR5e by default),
//! forward kinematics, the geometric Jacobian, the damped-least-squares mapping of a gripper twist to joint
//! velocities, joint limits, numerical inverse kinematics, and kinematic errors (the controller's model of
//! the arm differs from the true arm by link-length and joint-offset errors).
//!
//! Frames: W (the arm's base), F (the flange), G (the gripper, `flange_T_gripper` fixed). Joint angles in
//! radians, lengths in metres. The gripper twist is the body twist of G expressed in G, `(v, ω)`.

pub mod arm;
pub mod dh;
mod ik;

pub use arm::{Arm, ArmError, JointVelocities, wrap_angle};
pub use dh::DhLink;
