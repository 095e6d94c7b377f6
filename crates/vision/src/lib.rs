//! Images and what is found in them: the gripper marks, line segments, junctions, matching.

pub mod junctions;
pub mod network;
pub mod segments;
pub mod wireframe;
