//! The simulator: scene, renderer, simulated arm and camera, and the grasp loop.

pub mod render;
