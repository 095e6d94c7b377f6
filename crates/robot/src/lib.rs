//! Arm kinematics: a 6-DOF arm, forward kinematics, geometric Jacobian, joint-velocity mapping.
