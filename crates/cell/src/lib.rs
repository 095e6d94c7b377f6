//! The cell runtime: the grasp loop as library code, fed with timestamped frames from a real or simulated
//! camera (and, when available, the arm's joint readings), emitting the gripper's body twist (in G) and a
//! typed status.
//!
//! A [`Controller`] owns what turns the pure servo step (`servo::Servo::step`, the control law
//! `T = g Ĵ⁺ (s* − s)` of Horaud, Dornaika, Bard and Laugier 1997, section 5) into a working loop: mark
//! acquisition in the first image ([`acquire`]: detect, select, label by the image or by the arm's prior),
//! tracking, the lost-mark policy ([`observe`]), the goals ([`goal`]: `s*` from a localization, a goal
//! file or given), the phases pre-grasp → grasp → close and the stop reasons ([`StopReason`]).
//! The simulator (`sim`), `servograsp step --stream` and a robot node are thin drivers of it.
//!
//! ```
//! use cell::{CellConfig, Controller, Frame, Goals, Observation, Status};
//! use geometry::{Intrinsics, Point3, Pose};
//!
//! let k = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640, 480);
//! // Four marks on the gripper (G, m), not coplanar.
//! let marks = [
//!     Point3::new(0.03, 0.0, 0.0),
//!     Point3::new(0.0, 0.03, 0.0),
//!     Point3::new(-0.03, 0.0, 0.01),
//!     Point3::new(0.0, -0.03, 0.02),
//! ];
//! // The goal image: the marks seen with the gripper 0.5 m in front of the camera.
//! let goal_pose = Pose::translation(0.0, 0.0, 0.5);
//! let s_goal = servo::project_marks(&k, &goal_pose, &marks).unwrap();
//! let goals = Goals::from_images(&k, &marks, None, &s_goal).unwrap();
//! let mut controller = Controller::new(CellConfig::default(), goals, k, marks).unwrap();
//!
//! // The gripper 2 cm off: the twist moves it back.
//! let now = Pose::translation(0.02, 0.0, 0.5);
//! let s = servo::project_marks(&k, &now, &marks).unwrap();
//! let frame = Frame { stamp_s: 0.0, observation: Observation::Marks(s.map(Some)), joints: None };
//! let out = controller.on_frame(&frame);
//! assert_eq!(out.status, Status::Running);
//! assert!(out.twist.linear.x < 0.0, "the gripper moves back towards x = 0");
//! ```

pub mod acquire;
pub mod approach_filter;
pub mod camera_only;
pub mod config;
pub mod controller;
pub mod error;
pub mod goal;
pub mod guard;
pub mod label_near_goal;
pub mod observe;
pub mod pose_tracker;
pub mod replay;
pub mod route;
pub mod static_view;
pub mod stop;
#[cfg(test)]
mod tests_support;

pub use acquire::{AcquireError, Acquirer, label_by_prior, mark_config};
pub use camera_only::CameraOnly;
pub use config::CellConfig;
pub use controller::{ArmPrior, Controller, Frame, Output, Phase, Status, Timing};
pub use error::CellError;
pub use goal::{GoalError, Goals};
pub use guard::KeepOutGuard;
pub use label_near_goal::label_near_goal;
pub use observe::{MarkTiming, Observation};
pub use pose_tracker::{AnyPoseTracker, PoseTrackerKind};
pub use stop::StopReason;
