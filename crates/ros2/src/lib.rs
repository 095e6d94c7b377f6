//! servograsp on a ROS 2 network, speaking DDS directly (`ros2-client` over RustDDS; no ROS install).
//!
//! - [`servo_node`]: the servo node (`servograsp ros2 servo`): `sensor_msgs/Image` and
//!   `sensor_msgs/CameraInfo` in, `geometry_msgs/TwistStamped` (the gripper's body twist in G) and a
//!   `std_msgs/String` status (JSON) out, with a watchdog and a final zero twist on SIGINT/SIGTERM.
//! - [`cell_node`]: the simulated cell (`servograsp ros2 sim`): rendered frames and `CameraInfo` out,
//!   twists in, integrated on the simulated arm, `sensor_msgs/JointState` out.
//! - [`controller`]: what the servo node drives per frame ([`controller::FrameController`]): the cell
//!   runtime's `cell::Controller`; [`rectify`]: pinhole images of a distorted camera.
//! - [`msg`] (the messages' CDR layout), [`decode`] (mono8, rgb8, bgr8), [`camera`] (`CameraInfo`,
//!   plumb-bob distortion), [`goal`] (the goal file), [`transport`] (topics, types, QoS), [`signal`].
//!
//! Topics, types, QoS and frames: `docs/ros2.md`.

pub mod camera;
pub mod cell_node;
pub mod controller;
pub mod decode;
pub mod goal;
pub mod msg;
pub mod rectify;
pub mod servo_node;
pub mod signal;
pub mod sim_cell;
pub mod transport;
