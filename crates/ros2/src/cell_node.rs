//! The simulated cell as a ROS 2 node: it publishes the rendered frames (`sensor_msgs/Image`, mono8) and
//! the camera's `CameraInfo` at the scenario's rate, subscribes to the gripper twist, integrates each twist
//! for one period on the simulated arm, and publishes `sensor_msgs/JointState`. Each twist acts on the
//! next frame; twists older than [`MAX_TWIST_AGE_S`] are ignored.

use crate::decode::encode_mono8;
use crate::msg::{CameraInfo, Header, JointState, StringMsg, Time, TwistStamped};
use crate::servo_node::NodeError;
use crate::sim_cell::{CellState, JOINT_NAMES, SimCell};
use crate::transport::{CAMERA_QOS, COMMAND_QOS, SENSOR_QOS, Topics, Wire, WireError, publish};
use geometry::Intrinsics;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Twists stamped more than this before the frame they would act on are ignored (s).
pub const MAX_TWIST_AGE_S: f64 = 0.1;

/// Topics, frames, domain and pacing of the cell node.
#[derive(Debug, Clone, PartialEq)]
pub struct CellOptions {
    /// The image, camera info, twist and status topics.
    pub topics: Topics,
    /// `sensor_msgs/JointState` output.
    pub joint_state_topic: String,
    /// The images' `header.frame_id`.
    pub camera_frame_id: String,
    /// DDS domain.
    pub domain: u16,
    /// The ROS node name.
    pub node_name: String,
    /// Wait (up to [`LOCKSTEP_WAIT`]) for the twist answering each frame before the next one, instead of
    /// keeping the scenario's rate in wall time: simulated time then runs as fast as the servo answers.
    pub lockstep: bool,
    /// Stop after this many frames.
    pub max_frames: u64,
    /// Stop once the servo reports `converged` or `stopped` (then one more frame is published).
    pub until_done: bool,
}

impl Default for CellOptions {
    fn default() -> Self {
        Self {
            topics: Topics::default(),
            joint_state_topic: "/joint_states".into(),
            camera_frame_id: "camera_optical_frame".into(),
            domain: 0,
            node_name: "servograsp_sim".into(),
            lockstep: false,
            max_frames: 12_000,
            until_done: false,
        }
    }
}

/// In lockstep, how long a frame's twist is awaited.
pub const LOCKSTEP_WAIT: Duration = Duration::from_secs(1);

/// What the cell did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CellReport {
    /// The gripper against the goal at the end.
    #[serde(flatten)]
    pub state: CellState,
    /// The servo's last status (`running`, `converged`, `stopped`; `none` if it never spoke).
    pub servo_status: String,
    /// Twists received.
    pub twists_received: u64,
    /// Frames that got no fresh twist (the arm held still for that period).
    pub frames_without_twist: u64,
    /// Wall time of the run (s).
    pub seconds: f64,
}

/// The `CameraInfo` of a distortion-free pinhole camera.
pub fn camera_info(k: &Intrinsics, header: Header) -> CameraInfo {
    CameraInfo {
        header,
        height: k.height,
        width: k.width,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [k.fx, k.skew, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [k.fx, k.skew, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        ..Default::default()
    }
}

struct Cell<'a> {
    opts: &'a CellOptions,
    images: ros2_client::Publisher<crate::msg::Image>,
    infos: ros2_client::Publisher<CameraInfo>,
    joints: ros2_client::Publisher<JointState>,
    twists: ros2_client::Subscription<TwistStamped>,
    status: ros2_client::Subscription<StringMsg>,
    /// The newest twist received: its stamp and value.
    twist: Option<(Time, [f64; 6])>,
    servo_status: String,
    received: u64,
    without: u64,
}

impl Cell<'_> {
    fn publish_frame(&mut self, cell: &mut SimCell, stamp: Time) -> Result<(), NodeError> {
        let header = Header { stamp, frame_id: self.opts.camera_frame_id.clone() };
        let img =
            cell.render().map_err(|e| WireError::Write(self.opts.topics.image.clone(), e.to_string()))?;
        publish(&self.images, encode_mono8(img, header.clone()), &self.opts.topics.image)?;
        publish(&self.infos, camera_info(&cell.camera(), header), &self.opts.topics.camera_info)?;
        Ok(())
    }

    fn take(&mut self) {
        while let Ok(Some((t, _))) = self.twists.take() {
            self.received += 1;
            if self.twist.is_none_or(|(s, _)| t.header.stamp.seconds() >= s.seconds()) {
                self.twist = Some((t.header.stamp, t.twist.to_array()));
            }
        }
        while let Ok(Some((s, _))) = self.status.take() {
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&s.data)
                && let Some(st) = v["status"].as_str()
            {
                self.servo_status = st.to_string();
            }
        }
    }

    /// Waits until `deadline`, or in lockstep until the twist stamped `stamp` arrives.
    fn wait(&mut self, stamp: Time, deadline: Instant, stop: &AtomicBool) {
        loop {
            self.take();
            let answered = self.twist.is_some_and(|(s, _)| s == stamp);
            if (self.opts.lockstep && answered) || Instant::now() >= deadline || stop.load(Ordering::SeqCst) {
                return;
            }
            std::thread::sleep(Duration::from_micros(500));
        }
    }

    /// The twist to apply after the frame stamped `stamp`: the newest, unless it is too old.
    fn fresh_twist(&mut self, stamp: Time) -> [f64; 6] {
        match self.twist {
            Some((s, t)) if stamp.seconds() - s.seconds() <= MAX_TWIST_AGE_S => t,
            _ => {
                self.without += 1;
                [0.0; 6]
            }
        }
    }

    fn publish_joints(&self, cell: &SimCell) -> Result<(), NodeError> {
        let (q, qd) = cell.joints();
        let msg = JointState {
            header: Header { stamp: Time::now(), frame_id: String::new() },
            name: JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
            position: q.to_vec(),
            velocity: qd.to_vec(),
            effort: Vec::new(),
        };
        Ok(publish(&self.joints, msg, &self.opts.joint_state_topic)?)
    }
}

/// Runs the cell node until `stop`, `max_frames`, or (with `until_done`) the servo's end.
pub fn run_cell(cell: &mut SimCell, opts: &CellOptions, stop: &AtomicBool) -> Result<CellReport, NodeError> {
    let t0 = Instant::now();
    let mut wire = Wire::new(&opts.node_name, opts.domain)?;
    let mut c = Cell {
        opts,
        images: wire.publisher(&opts.topics.image, &CAMERA_QOS)?,
        infos: wire.publisher(&opts.topics.camera_info, &CAMERA_QOS)?,
        joints: wire.publisher(&opts.joint_state_topic, &COMMAND_QOS)?,
        twists: wire.subscription(&opts.topics.twist, &COMMAND_QOS)?,
        status: wire.subscription(&opts.topics.status, &SENSOR_QOS)?,
        twist: None,
        servo_status: "none".into(),
        received: 0,
        without: 0,
    };
    let dt = cell.period_s();
    let mut next = Instant::now();
    let mut done_frames = 0;
    while !stop.load(Ordering::SeqCst) && cell.state().frames < opts.max_frames && done_frames < 2 {
        let stamp = Time::now();
        c.publish_frame(cell, stamp)?;
        next += Duration::from_secs_f64(dt);
        let deadline = if opts.lockstep { Instant::now() + LOCKSTEP_WAIT } else { next };
        c.wait(stamp, deadline, stop);
        let twist = c.fresh_twist(stamp);
        cell.apply(&twist, dt).map_err(|e| WireError::Write(opts.topics.twist.clone(), e.to_string()))?;
        c.publish_joints(cell)?;
        if opts.lockstep {
            next = Instant::now();
        }
        if opts.until_done && (c.servo_status == "converged" || c.servo_status == "stopped") {
            done_frames += 1;
        }
    }
    let report = CellReport {
        state: cell.state(),
        servo_status: c.servo_status.clone(),
        twists_received: c.received,
        frames_without_twist: c.without,
        seconds: t0.elapsed().as_secs_f64(),
    };
    drop(c);
    drop(wire);
    Ok(report)
}
