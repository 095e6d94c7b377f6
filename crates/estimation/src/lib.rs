//! Estimators of servograsp: the projective camera `M` and the goal image (alignment), the pose of a rigid
//! body from one image, and hand-eye calibration.

pub mod alignment;
pub mod handeye;
pub mod linalg;
pub mod lm;
pub mod object_pose;
pub mod pose;
pub mod quality;
pub mod ransac;
