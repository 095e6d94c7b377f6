//! Images and what is found in them: the gripper marks, line segments, junctions, matching.

pub mod image;
pub mod marks;

pub use image::{GrayImage, ImageError, RgbImage};
pub mod junctions;
pub mod network;
pub mod segments;
