//! `servograsp ros2 servo|sim`: the servo as a ROS 2 node, and the simulator as a ROS 2 cell (DDS spoken
//! directly; no ROS install). Topics, types, QoS and frames: docs/ros2.md.

use crate::error::CliError;
use crate::io::{parse_json, place_of, print_json, read_text, write_text};
use ros2::cell_node::{CellOptions, run_cell};
use ros2::controller::CellServo;
use ros2::goal::{GoalJson, GoalSpec};
use ros2::servo_node::{ServoNodeOptions, run_servo};
use ros2::sim_cell::SimCell;
use ros2::transport::{CAMERA_INFO_TOPIC, IMAGE_TOPIC, STATUS_TOPIC, TWIST_TOPIC, Topics};
use sim::scenario::Scenario;

/// Arguments of `servograsp ros2`.
#[derive(clap::Args, Debug)]
pub struct Ros2Args {
    #[command(subcommand)]
    command: Ros2Command,
}

#[derive(clap::Subcommand, Debug)]
enum Ros2Command {
    /// The servo node: images and CameraInfo in, the gripper twist (TwistStamped, in G) and a status out.
    Servo(ServoArgs),
    /// The simulated cell: rendered frames and CameraInfo out, twists in (integrated on the arm), JointState out.
    Sim(SimArgs),
}

/// The topics `ros2 servo` and `ros2 sim` share: what one publishes the other reads.
#[derive(clap::Args, Debug)]
struct TopicArgs {
    /// sensor_msgs/Image topic (the servo reads mono8, rgb8 or bgr8; the simulated cell writes mono8).
    #[arg(long, default_value = IMAGE_TOPIC)]
    image_topic: String,
    /// sensor_msgs/CameraInfo topic (in `servo`, its k and plumb-bob d replace the goal file's intrinsics).
    #[arg(long, default_value = CAMERA_INFO_TOPIC)]
    camera_info_topic: String,
    /// geometry_msgs/TwistStamped topic: the gripper's body twist in G (MoveIt Servo's default).
    #[arg(long, default_value = TWIST_TOPIC)]
    twist_topic: String,
    /// std_msgs/String status topic (JSON: status, error_px, stop_reason, stamp; watched by `sim --until-done`).
    #[arg(long, default_value = STATUS_TOPIC)]
    status_topic: String,
}

impl From<TopicArgs> for Topics {
    fn from(a: TopicArgs) -> Self {
        Self {
            image: a.image_topic,
            camera_info: a.camera_info_topic,
            twist: a.twist_topic,
            status: a.status_topic,
        }
    }
}

/// Arguments of `servograsp ros2 servo`.
#[derive(clap::Args, Debug)]
struct ServoArgs {
    /// Goal file (JSON): intrinsics, marks (G, m), goal_image (px), optional config.
    #[arg(long)]
    goal: String,
    // The topics: the servo reads the images and CameraInfo, writes the twist and the status.
    #[command(flatten)]
    topics: TopicArgs,
    /// The twist's header.frame_id (the gripper frame G).
    #[arg(long, default_value = "gripper")]
    frame_id: String,
    /// DDS domain (ROS_DOMAIN_ID).
    #[arg(long, default_value_t = 0)]
    domain: u16,
}

/// Arguments of `servograsp ros2 sim`.
#[derive(clap::Args, Debug)]
struct SimArgs {
    /// Scenario (TOML); the built-in default when absent.
    #[arg(long)]
    scenario: Option<String>,
    /// Write the goal file for `ros2 servo --goal` here (the grasp's goal image, as `run` computes it).
    #[arg(long)]
    write_goal: Option<String>,
    // The topics: the cell writes mono8 images and CameraInfo, reads the twist and the status.
    #[command(flatten)]
    topics: TopicArgs,
    /// sensor_msgs/JointState output topic.
    #[arg(long, default_value = "/joint_states")]
    joint_state_topic: String,
    /// The images' header.frame_id.
    #[arg(long, default_value = "camera_optical_frame")]
    frame_id: String,
    /// DDS domain (ROS_DOMAIN_ID).
    #[arg(long, default_value_t = 0)]
    domain: u16,
    /// Wait for each frame's twist (up to 1 s) instead of keeping the scenario's rate in wall time.
    #[arg(long)]
    lockstep: bool,
    /// Stop after this many frames.
    #[arg(long, default_value_t = 12_000)]
    max_frames: u64,
    /// Stop once the servo reports converged or stopped.
    #[arg(long)]
    until_done: bool,
}

fn install_signals() -> Result<(), CliError> {
    ros2::signal::install()
        .map_err(|e| CliError::Failed(format!("cannot install the SIGINT/SIGTERM handler: {e}")))
}

/// The servo node's controller for the goal file read from `path` (at most `io::MAX_INPUT_BYTES`), checked.
pub fn parse_goal(text: &str, path: &str) -> Result<CellServo, CliError> {
    let j: GoalJson = parse_json(text, &place_of(path))?;
    // Each servo key with its accepted range, as in scenarios and `step`.
    sim::scenario::check_servo_config("config", &j.config)
        .map_err(|e| CliError::BadInput(format!("`{path}`: {e}")))?;
    let goal = GoalSpec::from_json(&j).map_err(|e| CliError::BadInput(format!("`{path}`: {e}")))?;
    CellServo::new(&goal).map_err(|e| CliError::BadInput(format!("`{path}`: {e}")))
}

fn servo(a: ServoArgs) -> Result<(), CliError> {
    let mut controller = parse_goal(&read_text(&a.goal)?, &a.goal)?;
    let opts = ServoNodeOptions {
        topics: a.topics.into(),
        frame_id: a.frame_id,
        domain: a.domain,
        ..ServoNodeOptions::default()
    };
    install_signals()?;
    let summary = run_servo(&opts, &mut controller, ros2::signal::flag())
        .map_err(|e| CliError::Failed(e.to_string()))?;
    print_json(&summary)
}

fn sim(a: SimArgs) -> Result<(), CliError> {
    let scenario = match &a.scenario {
        Some(path) => crate::io::read_scenario(path)?,
        None => Scenario::default(),
    };
    let mut cell = SimCell::new(&scenario).map_err(|e| CliError::BadInput(format!("scenario: {e}")))?;
    if let Some(path) = &a.write_goal {
        let text = serde_json::to_string_pretty(&cell.goal().to_json())
            .map_err(|e| CliError::Failed(format!("cannot encode the goal file: {e}")))?;
        write_text(std::path::Path::new(path), &text)?;
    }
    let opts = CellOptions {
        topics: a.topics.into(),
        joint_state_topic: a.joint_state_topic,
        camera_frame_id: a.frame_id,
        domain: a.domain,
        lockstep: a.lockstep,
        max_frames: a.max_frames,
        until_done: a.until_done,
        ..CellOptions::default()
    };
    install_signals()?;
    let report =
        run_cell(&mut cell, &opts, ros2::signal::flag()).map_err(|e| CliError::Failed(e.to_string()))?;
    print_json(&report)
}

/// Runs `servograsp ros2 ...`.
pub fn run(args: Ros2Args) -> Result<(), CliError> {
    match args.command {
        Ros2Command::Servo(a) => servo(a),
        Ros2Command::Sim(a) => sim(a),
    }
}
