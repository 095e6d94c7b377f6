//! Images and what is found in them: the gripper marks, line segments, junctions, matching.

pub mod camfit;
pub mod edge_ends;
pub mod edge_lines;
pub mod edgefit;
pub mod evidence;
pub mod gates;
pub mod guess_search;
pub mod image;
pub mod junctions;
pub mod locate;
pub mod marks;
pub mod matching;
pub mod network;
pub mod oriented_maps;
pub mod residual_gate;
pub mod segments;
pub mod shading;
mod simd;
pub mod structure;
pub mod undistort;
pub mod wireframe;

pub use image::{ChannelOrder, GrayImage, ImageError, RgbImage};
