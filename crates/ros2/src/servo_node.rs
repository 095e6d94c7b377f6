//! The servo node: images (and `CameraInfo`) in, the gripper's twist and a status out.
//!
//! On each `Image` the [`FrameController`] gives a twist, published as `TwistStamped` (stamp = the image's,
//! frame = the gripper's `frame_id`, the body twist in G) with a `std_msgs/String` status (JSON). Once
//! converged or stopped it stays so: after a stop the braking to rest within the acceleration limits, one
//! period per image ([`FrameController::brake`]), then a zero twist for every image. While running, a zero twist stamped now
//! when no image has come for [`WATCHDOG_S`]. On SIGINT/SIGTERM (the stop flag): the braking to rest from
//! the twist last published within the controller's acceleration limits, one control period apart
//! ([`crate::controller::braking_to_rest`], as after a final stop), then a zero twist, its acknowledgement
//! awaited, then nothing more.

use crate::camera::Camera;
use crate::controller::{FrameController, NodeOutput, RunStatus, braking_to_rest};
use crate::decode::{DecodeError, ImageFrame, ImageSeed};
use crate::msg::{CameraInfo, Header, StringMsg, Time, Twist, TwistStamped};
use crate::transport::{AckedWriter, COMMAND_QOS, SENSOR_QOS, Topics, Wire, WireError, publish, write};
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::{Publisher, Subscription};
use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use vision::GrayImage;

/// Seconds without an image after which a running node publishes a zero twist.
pub const WATCHDOG_S: f64 = 0.2;

/// How long the final zero twist's acknowledgement is awaited.
pub const ACK_WAIT: Duration = Duration::from_secs(3);

/// Topics, frame and domain of the servo node.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoNodeOptions {
    /// The image, camera info, twist and status topics.
    pub topics: Topics,
    /// The twist's `header.frame_id` (the gripper frame G).
    pub frame_id: String,
    /// DDS domain (`ROS_DOMAIN_ID`).
    pub domain: u16,
    /// The ROS node name.
    pub node_name: String,
}

impl Default for ServoNodeOptions {
    fn default() -> Self {
        Self {
            topics: Topics::default(),
            frame_id: "gripper".into(),
            domain: 0,
            node_name: "servograsp_servo".into(),
        }
    }
}

/// What a servo node did, for its final report.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ServoSummary {
    /// Images processed.
    pub images: u64,
    /// Images that could not be decoded.
    pub bad_images: u64,
    /// Twists published (including zero ones).
    pub twists: u64,
    /// Zero twists published by the watchdog.
    pub watchdog_twists: u64,
    /// The last status.
    pub status: RunStatus,
    /// The last stop reason.
    pub stop_reason: Option<String>,
    /// The last measured RMS image error (px).
    pub error_px: Option<f64>,
    /// Image taken from the reader to twist published (us): median, 99th percentile, largest.
    pub latency_us: [f64; 3],
    /// Whether the final zero twist was acknowledged by every matched reader.
    pub final_twist_acknowledged: bool,
    /// Twists of the braking to rest on SIGINT/SIGTERM (0 when the last twist published was zero).
    pub braking_twists: u64,
}

/// Why the node stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// DDS set-up or writing failed.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// The event loop failed.
    #[error("event loop: {0}")]
    Poll(#[from] std::io::Error),
}

struct Endpoints {
    images: Subscription<ImageFrame>,
    infos: Subscription<CameraInfo>,
    twist: AckedWriter<TwistStamped>,
    status: Publisher<StringMsg>,
}

/// The node's state between events.
struct Servoing<'a> {
    opts: &'a ServoNodeOptions,
    ep: Endpoints,
    controller: &'a mut dyn FrameController,
    /// The newest image, decoded into it while its sample is deserialized ([`ImageSeed`]).
    gray: RefCell<GrayImage>,
    camera: Option<Camera>,
    latched: Option<NodeOutput>,
    last_image: Option<Instant>,
    last_watchdog: Option<Instant>,
    /// The twist last published (G, m/s and rad/s): the shutdown brakes from it.
    last_twist: [f64; 6],
    latencies: Vec<f64>,
    summary: ServoSummary,
}

/// The status message: `status`, `error_px` (null when not measured), `stop_reason`, the twist's `stamp`
/// (s) and whether a `CameraInfo` gives the intrinsics (`camera_info`; else the goal file's).
fn status_json(out: &NodeOutput, stamp: &Time, camera_info: bool) -> String {
    serde_json::json!({
        "status": out.status,
        "error_px": out.error_px.is_finite().then_some(out.error_px),
        "stop_reason": out.stop_reason,
        "stamp": stamp.seconds(),
        "camera_info": camera_info,
    })
    .to_string()
}

fn percentiles(v: &mut [f64]) -> [f64; 3] {
    if v.is_empty() {
        return [f64::NAN; 3];
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    [at(0.5), at(0.99), v[v.len() - 1]]
}

impl Servoing<'_> {
    fn send(&mut self, twist_G: [f64; 6], stamp: Time, out: &NodeOutput) -> Result<(), NodeError> {
        let msg = TwistStamped {
            header: Header { stamp, frame_id: self.opts.frame_id.clone() },
            twist: Twist::from_array(twist_G),
        };
        write(&self.ep.twist, msg, &self.opts.topics.twist)?;
        self.last_twist = twist_G;
        self.summary.twists += 1;
        let status = StringMsg { data: status_json(out, &stamp, self.camera.is_some()) };
        publish(&self.ep.status, status, &self.opts.topics.status)?;
        self.summary.status = out.status;
        self.summary.stop_reason = out.stop_reason.clone();
        if out.error_px.is_finite() {
            self.summary.error_px = Some(out.error_px);
        }
        Ok(())
    }

    fn on_camera_info(&mut self, info: &CameraInfo) {
        let size = {
            let g = self.gray.borrow();
            (g.width() as u32, g.height() as u32)
        };
        match Camera::from_info(info, size) {
            Ok(c) if self.camera != Some(c) => {
                self.camera = Some(c);
                self.controller.set_camera(c);
            }
            Ok(_) => {}
            Err(e) if self.camera.is_none() => eprintln!("servograsp ros2 servo: ignoring CameraInfo: {e}"),
            Err(_) => {}
        }
    }

    fn on_image(&mut self, msg: &ImageFrame, received: Instant) -> Result<(), NodeError> {
        self.last_image = Some(received);
        self.last_watchdog = None;
        self.summary.images += 1;
        let out = match &self.latched {
            Some(l) => NodeOutput { twist_G: self.controller.brake().unwrap_or([0.0; 6]), ..l.clone() },
            None => match &msg.decoded {
                Some(Ok(())) => self.controller.on_frame(msg.header.stamp.seconds(), &self.gray.borrow()),
                // Not decoded (the seed decodes whenever nothing is latched).
                None => NodeOutput {
                    twist_G: [0.0; 6],
                    status: RunStatus::Running,
                    error_px: f64::NAN,
                    stop_reason: Some("bad_image".into()),
                },
                Some(Err(e)) => {
                    self.summary.bad_images += 1;
                    if self.summary.bad_images == 1 {
                        eprintln!("servograsp ros2 servo: {e}");
                    }
                    NodeOutput {
                        twist_G: [0.0; 6],
                        status: RunStatus::Running,
                        error_px: f64::NAN,
                        stop_reason: Some(bad_image_reason(e)),
                    }
                }
            },
        };
        if self.latched.is_none() && out.status != RunStatus::Running {
            self.latched = Some(out.clone());
        }
        self.send(out.twist_G, msg.header.stamp, &out)?;
        self.latencies.push(received.elapsed().as_secs_f64() * 1e6);
        Ok(())
    }

    fn watchdog(&mut self) -> Result<(), NodeError> {
        let (Some(last), None) = (self.last_image, &self.latched) else { return Ok(()) };
        let due = last.elapsed().as_secs_f64() >= WATCHDOG_S
            && self.last_watchdog.is_none_or(|t| t.elapsed().as_secs_f64() >= WATCHDOG_S);
        if due {
            let out = NodeOutput {
                twist_G: [0.0; 6],
                status: RunStatus::Running,
                error_px: f64::NAN,
                stop_reason: Some("no_image".into()),
            };
            self.send([0.0; 6], Time::now(), &out)?;
            self.summary.watchdog_twists += 1;
            self.last_watchdog = Some(Instant::now());
        }
        Ok(())
    }

    /// Takes everything queued; processes the newest image only (older ones are stale). Each image is
    /// decoded into `gray` as it is taken (unless the output is latched), so the newest one stays there.
    fn drain(&mut self) -> Result<(), NodeError> {
        while let Ok(Some((info, _))) = self.ep.infos.take() {
            self.on_camera_info(&info);
        }
        let mut newest = None;
        loop {
            let t = Instant::now();
            let seed = ImageSeed { gray: self.latched.is_none().then_some(&self.gray) };
            match self.ep.images.take_seed(seed) {
                Ok(Some((img, _))) => newest = Some((img, t)),
                Ok(None) => break,
                Err(e) => {
                    eprintln!("servograsp ros2 servo: cannot read an image: {e:?}");
                    break;
                }
            }
        }
        if let Some((img, t)) = newest {
            self.on_image(&img, t)?;
        }
        Ok(())
    }

    /// The braking to rest from the twist last published (one control period apart), then the zero twist.
    fn shutdown(&mut self) -> Result<(), NodeError> {
        let out = NodeOutput {
            twist_G: [0.0; 6],
            status: self.latched.as_ref().map_or(RunStatus::Stopped, |l| l.status),
            error_px: f64::NAN,
            stop_reason: Some("shutdown".into()),
        };
        // A failed send while braking ends the braking, never the final zero twist.
        let mut braking = Ok(());
        if let Some((limits, dt)) = self.controller.limits() {
            for twist_G in braking_to_rest(&self.last_twist, &limits, dt) {
                braking = self.send(twist_G, Time::now(), &NodeOutput { twist_G, ..out.clone() });
                if braking.is_err() {
                    break;
                }
                self.summary.braking_twists += 1;
                std::thread::sleep(Duration::try_from_secs_f64(dt).unwrap_or(Duration::ZERO));
            }
        }
        self.send([0.0; 6], Time::now(), &out)?;
        self.summary.final_twist_acknowledged =
            matches!(self.ep.twist.wait_for_acknowledgments(ACK_WAIT), Ok(true));
        braking
    }
}

fn bad_image_reason(e: &DecodeError) -> String {
    match e {
        DecodeError::Encoding(_) => "unsupported_encoding".into(),
        _ => "bad_image".into(),
    }
}

/// Runs the servo node until `stop` is set; returns what it did.
pub fn run_servo(
    opts: &ServoNodeOptions,
    controller: &mut dyn FrameController,
    stop: &AtomicBool,
) -> Result<ServoSummary, NodeError> {
    let mut wire = Wire::new(&opts.node_name, opts.domain)?;
    let mut ep = Endpoints {
        images: wire.subscription::<ImageFrame>(&opts.topics.image, &SENSOR_QOS)?,
        infos: wire.subscription::<CameraInfo>(&opts.topics.camera_info, &SENSOR_QOS)?,
        twist: wire.acked_writer::<TwistStamped>(&opts.topics.twist, &COMMAND_QOS)?,
        status: wire.publisher::<StringMsg>(&opts.topics.status, &COMMAND_QOS)?,
    };
    let mut poll = Poll::new()?;
    poll.registry().register(&mut ep.images, Token(0), Interest::READABLE)?;
    poll.registry().register(&mut ep.infos, Token(1), Interest::READABLE)?;
    let mut events = Events::with_capacity(16);
    let mut s = Servoing {
        opts,
        ep,
        controller,
        gray: RefCell::new(GrayImage::filled(1, 1, 0)),
        camera: None,
        latched: None,
        last_image: None,
        last_watchdog: None,
        last_twist: [0.0; 6],
        latencies: Vec::with_capacity(4096),
        summary: ServoSummary {
            images: 0,
            bad_images: 0,
            twists: 0,
            watchdog_twists: 0,
            status: RunStatus::Running,
            stop_reason: None,
            error_px: None,
            latency_us: [f64::NAN; 3],
            final_twist_acknowledged: false,
            braking_twists: 0,
        },
    };
    while !stop.load(Ordering::SeqCst) {
        // Wake at least every 20 ms for the stop flag and the watchdog (which fires within 0.22 s).
        match poll.poll(&mut events, Some(Duration::from_millis(20))) {
            // A signal (SIGINT, SIGTERM) interrupts the wait: the loop condition sees the flag.
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            r => r?,
        }
        s.drain()?;
        s.watchdog()?;
    }
    s.shutdown()?;
    s.summary.latency_us = percentiles(&mut s.latencies);
    drop(wire);
    Ok(s.summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_json_has_every_key() {
        let out = NodeOutput {
            twist_G: [0.0; 6],
            status: RunStatus::Running,
            error_px: f64::NAN,
            stop_reason: None,
        };
        let v: serde_json::Value =
            serde_json::from_str(&status_json(&out, &Time::from_seconds(2.5), true)).unwrap();
        assert_eq!(v["status"], "running");
        assert!(v["error_px"].is_null() && v["stop_reason"].is_null());
        assert_eq!((v["stamp"].as_f64(), v["camera_info"].as_bool()), (Some(2.5), Some(true)));
        let out = NodeOutput {
            status: RunStatus::Stopped,
            error_px: 1.5,
            stop_reason: Some("pose_lost".into()),
            ..out
        };
        let v: serde_json::Value = serde_json::from_str(&status_json(&out, &Time::default(), false)).unwrap();
        assert_eq!(
            (v["status"].as_str(), v["error_px"].as_f64(), v["stop_reason"].as_str()),
            (Some("stopped"), Some(1.5), Some("pose_lost"))
        );
    }

    #[test]
    fn percentiles_of_a_known_list() {
        let mut v: Vec<f64> = (1..=101).rev().map(f64::from).collect();
        assert_eq!(percentiles(&mut v), [51.0, 100.0, 101.0]);
        assert!(percentiles(&mut []).iter().all(|x| x.is_nan()));
    }
}
