//! The simulator: scene, renderer, simulated arm and camera, and the grasp loop.
//!
//! A scenario ([`scenario::Scenario`], TOML) describes the arm with its kinematic errors, the fixed camera
//! (true and guessed intrinsics, noise, dropped frames), the object, the grasp, the gripper and its
//! marks, the start and the servo's parameters; [`simulate::run`] plays the grasp (pre-grasp, grasp,
//! closing) and returns a [`report::Report`] and a per-iteration trace.

pub mod approach;
pub mod batch;
pub mod calibration;
pub mod collision;
pub mod error;
pub mod goal;
pub mod grasp;
pub mod keep_out;
pub mod observe;
pub mod render;
pub mod report;
pub mod scenario;
pub mod simulate;
pub mod stop;
pub mod view;
pub mod world;
