#!/usr/bin/env python3
"""`servograsp ros2 servo` against an external camera and a free-flying gripper on Cyclone DDS.

A Cyclone DDS participant (the `cyclonedds` Python package, a standard ROS 2 vendor's DDS; no ROS install)
plays the cell around the node:

- **the camera**: it renders the gripper's 4 marks, printed white disks (radius 5 mm, an irregular
  quadrilateral, the layout of bench/imagegen's marker plate) on a dark 110 mm plate, in true perspective
  (each pixel's 4x4 samples mapped to the plate's plane through the inverse homography), over a gray
  background with Gaussian noise; numpy only, no code shared with the project's renderer. It publishes
  `sensor_msgs/Image` (mono8, rgb8 or bgr8; best effort or reliable) and `sensor_msgs/CameraInfo` (the true
  intrinsics; the goal file holds a 5 % wrong guess) with the ROS 2 DDS type names and topic mangling.
- **the gripper**: it subscribes to the node's `geometry_msgs/TwistStamped` (reliable, keep last 10) and
  applies the newest twist for one period to the gripper before rendering the next frame,
  `camera_T_gripper <- camera_T_gripper exp(T dt)` (T the body twist in G); a twist stamped more than 0.1 s
  ago is ignored.

Per run it measures: image published -> twist received (matched by stamp; a thread of its own takes the
twists as they arrive, so the frame loop's rendering and sleeping do not delay them), the true marks' RMS error
against s* and when it first reaches 0.5 px after the first twist (limit 30 s), the watchdog's zero twist
after the images pause for 0.5 s while the node is running (and that servoing resumes), and the stop:
SIGINT, the final zero twist (`stop_reason` shutdown), exit code and time to exit. `--matrix` runs the
starts 25-60 deg about various axes and 3-8 cm off, every encoding and image QoS, and one run with every
option non-default (`--domain 3`, other topic names, another `--frame-id`); it prints one JSON object per run
and a summary, and exits 1 when a target is missed.

    python3 -m venv /tmp/ros2-peer-venv && /tmp/ros2-peer-venv/bin/pip install cyclonedds numpy
    chrt -f 20 /tmp/ros2-peer-venv/bin/python bench/ros2/cyclone_peer.py --binary target/release/servograsp --matrix

`chrt -f 20` (root) runs the peer and the node it starts at a real-time priority, so that a machine busy with
other work does not decide the latency's tail (docs/ros2.md). `--capture PREFIX --legs PREFIX` record each run's
loopback traffic (tcpdump) and the peer's per-image times, for the per-leg figures of bench/ros2/wire_legs.py.
Discovery uses unicast to 127.0.0.1 (CYCLONEDDS_URI below), so it works without multicast on loopback.
"""

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import types
from dataclasses import dataclass

CYCLONE_URI = """<CycloneDDS><Domain id="any"><General><Interfaces><NetworkInterface address="127.0.0.1"/>
</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>
<Peers><Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>"""
if "--multicast" not in sys.argv:
    os.environ.setdefault("CYCLONEDDS_URI", CYCLONE_URI)

import numpy as np  # noqa: E402
from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl._machinery import BytesMachine  # noqa: E402
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.qos import Policy, Qos  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402


def ros_message(ros_type, **fields):
    """The dataclass of the ROS 2 message `package/Name` with `fields` (name: IDL type, in order), under the
    DDS type name ROS 2 gives it, `package::msg::dds_::Name_`."""
    package, name = ros_type.split("/")
    namespace = {"__annotations__": fields, "__module__": __name__}
    cls = types.new_class(name, (IdlStruct,), {"typename": f"{package}.msg.dds_.{name}_"},
                          lambda ns: ns.update(namespace))
    return dataclass(cls)


def octets_as_bytes(cls, field):
    """Serialize the `sequence[uint8]` member `field` of `cls` from a `bytes` value in one copy (the same CDR
    bytes: a uint32 length, then the octets) instead of element by element (40-60 ms per 640x480 frame)."""
    cls.__idl__.populate()
    for machine in (cls.__idl__.v1_machine, cls.__idl__.v2_machine):
        if machine is not None:
            machine.members_machines[field] = BytesMachine()


Time = ros_message("builtin_interfaces/Time", sec=int32, nanosec=uint32)
Header = ros_message("std_msgs/Header", stamp=Time, frame_id=str)
Image = ros_message("sensor_msgs/Image", header=Header, height=uint32, width=uint32, encoding=str,
                    is_bigendian=uint8, step=uint32, data=sequence[uint8])
octets_as_bytes(Image, "data")
RegionOfInterest = ros_message("sensor_msgs/RegionOfInterest", x_offset=uint32, y_offset=uint32, height=uint32,
                               width=uint32, do_rectify=bool)
CameraInfo = ros_message("sensor_msgs/CameraInfo", header=Header, height=uint32, width=uint32,
                         distortion_model=str, d=sequence[float64], k=array[float64, 9], r=array[float64, 9],
                         p=array[float64, 12], binning_x=uint32, binning_y=uint32, roi=RegionOfInterest)
Vector3 = ros_message("geometry_msgs/Vector3", x=float64, y=float64, z=float64)
Twist = ros_message("geometry_msgs/Twist", linear=Vector3, angular=Vector3)
TwistStamped = ros_message("geometry_msgs/TwistStamped", header=Header, twist=Twist)
String = ros_message("std_msgs/String", data=str)


# The camera: 640x480, f = 800 px. The plate (gripper frame G, z = 0 plane, +z its printed face's normal).
WIDTH, HEIGHT = 640, 480
K = np.array([[800.0, 0.0, 319.5], [0.0, 800.0, 239.5], [0.0, 0.0, 1.0]])
MARKS_G = np.array([[-0.038, -0.030, 0.0], [0.036, -0.038, 0.0], [0.040, 0.034, 0.0], [-0.030, 0.040, 0.0]])
MARK_R = 0.005
PLATE_HALF = 0.055
BACKGROUND, PLATE, DISK, NOISE = 110.0, 35.0, 235.0, 2.0
TWIST_MAX_AGE_S = 0.1
SETTLE_S = 1.0
DEFAULT_TOPICS = {"image": "/camera/image_raw", "info": "/camera/camera_info",
                  "twist": "/servo_node/delta_twist_cmds", "status": "/servograsp/status"}


def rodrigues(w):
    """Rotation matrix of the rotation vector w (rad)."""
    th = np.linalg.norm(w)
    if th < 1e-12:
        return np.eye(3)
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / th
    return np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * k @ k


def se3_exp(xi):
    """exp of the twist xi = (v, w): a 4x4 rigid motion (translation V(w) v)."""
    v, w = np.asarray(xi[:3], float), np.asarray(xi[3:], float)
    th = np.linalg.norm(w)
    t = np.eye(4)
    t[:3, :3] = rodrigues(w)
    if th < 1e-9:
        t[:3, 3] = v
    else:
        k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        a, b = (1 - np.cos(th)) / th ** 2, (th - np.sin(th)) / th ** 3
        t[:3, 3] = (np.eye(3) + a * k + b * k @ k) @ v
    return t


def goal_pose():
    """camera_T_gripper at the goal: the plate 0.5 m in front, its face towards the camera, tilted 10 deg."""
    t = np.eye(4)
    t[:3, :3] = rodrigues([np.radians(10.0), 0.0, 0.0]) @ np.diag([1.0, -1.0, -1.0])
    t[:3, 3] = [0.0, 0.0, 0.5]
    return t


def start_pose(axis, angle_deg, offset_m):
    """The goal turned by angle_deg about axis (G) and moved by offset_m (camera frame)."""
    t = goal_pose() @ np.block([[rodrigues(np.radians(angle_deg) * np.asarray(axis) / np.linalg.norm(axis)),
                                 np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]])
    t[:3, 3] += offset_m
    return t


def project(t, pts=MARKS_G):
    p = (t[:3, :3] @ pts.T).T + t[:3, 3]
    uv = (K @ (p / p[:, 2:3]).T).T
    return uv[:, :2]


def plate_coords(hinv, u0, u1, v0, v1, n):
    """Plate-plane coordinates (m) of n x n samples per pixel over columns u0..u1 and rows v0..v1, shaped
    (rows, columns, n, n)."""
    offs = (np.arange(n) + 0.5) / n - 0.5
    us = np.arange(u0, u1 + 1)[None, :, None, None] + offs[None, None, None, :]
    vs = np.arange(v0, v1 + 1)[:, None, None, None] + offs[None, None, :, None]
    us, vs = np.broadcast_arrays(us, vs)
    q = hinv @ np.stack([us.ravel(), vs.ravel(), np.ones(us.size)])
    return (q[0] / q[2]).reshape(us.shape), (q[1] / q[2]).reshape(us.shape)


def box(t, pts):
    """The pixel box (u0, u1, v0, v1) around the projections of plate points, clipped to the image."""
    uv = project(t, pts)
    u0, v0 = np.maximum(np.floor(uv.min(axis=0)).astype(int) - 1, 0)
    u1, v1 = np.minimum(np.ceil(uv.max(axis=0)).astype(int) + 1, [WIDTH - 1, HEIGHT - 1])
    return u0, u1, v0, v1


def render(t, rng):
    """The gray frame (uint8 HxW) of the plate at camera_T_gripper t. Each pixel's samples are mapped to the
    plate's plane by the inverse homography of H = K [r1 r2 t]: one sample per pixel for the plate, 4x4 over
    each disk's box (anti-aliased ellipses in true perspective)."""
    img = np.full((HEIGHT, WIDTH), BACKGROUND, np.float32)
    hinv = np.linalg.inv(K @ np.column_stack([t[:3, 0], t[:3, 1], t[:3, 3]]))
    square = np.array([[sx, sy, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    u0, u1, v0, v1 = box(t, PLATE_HALF * square)
    if u1 > u0 and v1 > v0:
        x, y = plate_coords(hinv, u0, u1, v0, v1, 1)
        inside = ((np.abs(x) <= PLATE_HALF) & (np.abs(y) <= PLATE_HALF))[:, :, 0, 0]
        img[v0:v1 + 1, u0:u1 + 1][inside] = PLATE
    for m in MARKS_G:
        u0, u1, v0, v1 = box(t, m + 1.3 * MARK_R * square)
        if u1 <= u0 or v1 <= v0:
            continue
        x, y = plate_coords(hinv, u0, u1, v0, v1, 4)
        cover = (((x - m[0]) ** 2 + (y - m[1]) ** 2) <= MARK_R ** 2).mean(axis=(2, 3))
        patch = img[v0:v1 + 1, u0:u1 + 1]
        patch += cover * (DISK - patch)
    img += noise_bank(rng)[rng.integers(NOISE_FRAMES)]
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


NOISE_FRAMES = 16
_NOISE = []


def noise_bank(rng):
    """Gaussian noise frames (sigma NOISE), drawn once; each frame takes one at random."""
    if not _NOISE:
        _NOISE.append(rng.normal(0.0, NOISE, (NOISE_FRAMES, HEIGHT, WIDTH)).astype(np.float32))
    return _NOISE[0]


def encode(gray, encoding):
    if encoding == "mono8":
        return gray.tobytes(), WIDTH
    rgb = np.repeat(gray[:, :, None], 3, axis=2)
    if encoding == "bgr8":
        rgb = rgb[:, :, ::-1]
    # A slight tint, so that the node's colour conversion matters (luma stays within 1 level).
    rgb = rgb.astype(np.int16)
    rgb[:, :, 0 if encoding == "rgb8" else 2] += 1
    return np.clip(rgb, 0, 255).astype(np.uint8).tobytes(), 3 * WIDTH


def stamp_of(now):
    sec = int(now)
    return Time(sec, int((now - sec) * 1e9))


def percentile(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, round((len(s) - 1) * q))] if s else None


def write_goal(path, rate):
    s_star = project(goal_pose())
    goal = {
        # A 5 % wrong guess: the CameraInfo's K replaces it.
        "intrinsics": {"fx": 760.0, "fy": 760.0, "cx": 322.0, "cy": 236.0, "width": WIDTH, "height": HEIGHT},
        "marks": MARKS_G.tolist(),
        "goal_image": s_star.tolist(),
        "config": {"period_s": 1.0 / rate},
    }
    with open(path, "w") as f:
        json.dump(goal, f)
    return s_star


class Peer:
    """The Cyclone DDS endpoints of one run."""

    def __init__(self, domain, topics, reliable):
        self.dp = DomainParticipant(domain)
        img_qos = Qos(Policy.Reliability.Reliable(max_blocking_time=int(1e8)) if reliable
                      else Policy.Reliability.BestEffort, Policy.History.KeepLast(2), Policy.Durability.Volatile)
        cmd_qos = Qos(Policy.Reliability.Reliable(max_blocking_time=int(1e9)), Policy.History.KeepLast(10),
                      Policy.Durability.Volatile)
        self.w_img = DataWriter(self.dp, Topic(self.dp, "rt" + topics["image"], Image), qos=img_qos)
        self.w_info = DataWriter(self.dp, Topic(self.dp, "rt" + topics["info"], CameraInfo), qos=img_qos)
        self.r_twist = DataReader(self.dp, Topic(self.dp, "rt" + topics["twist"], TwistStamped), qos=cmd_qos)
        self.r_status = DataReader(self.dp, Topic(self.dp, "rt" + topics["status"], String), qos=cmd_qos)
        kk = K.ravel().tolist()
        self.info = CameraInfo(Header(Time(0, 0), "cam0_optical"), HEIGHT, WIDTH, "plumb_bob", [0.0] * 5, kk,
                               [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], kk[:3] + [0.0] + kk[3:6] + [0.0] + kk[6:] + [0.0],
                               0, 0, RegionOfInterest(0, 0, 0, 0, False))

        self.received, self.lock, self.done = [], threading.Lock(), threading.Event()
        self.receiver = threading.Thread(target=self.receive, name="twist-receiver", daemon=True)
        self.receiver.start()

    def receive(self):
        """The receiving thread: blocks in a WaitSet on the twist and status readers (the GIL is released while
        it waits) and takes each sample as it arrives, stamped then. So a twist's arrival is timed whatever the
        main thread is doing (rendering, publishing, sleeping): polling from the frame loop alone took twists
        only while it waited for one, and a loop behind its schedule left them queued for whole frames."""
        ws = WaitSet(self.dp)
        mask = SampleState.NotRead | ViewState.Any | InstanceState.Any
        for r in (self.r_twist, self.r_status):
            ws.attach(ReadCondition(r, mask))
        while not self.done.is_set():
            ws.wait(duration(milliseconds=20))
            now = time.perf_counter()
            # Samples without data (the node's writers disposed on exit) are skipped.
            twists = [(now, t) for t in self.r_twist.take(N=100) if isinstance(t, TwistStamped)]
            statuses = [json.loads(s.data) for s in self.r_status.take(N=100) if isinstance(s, String)]
            if twists or statuses:
                with self.lock:
                    self.received.append((twists, statuses))

    def close(self):
        self.done.set()
        self.receiver.join(timeout=2)

    def matched(self):
        return bool(self.r_twist.get_matched_publications() and self.w_img.get_matched_subscriptions())

    def publish(self, gray, encoding):
        data, step = encode(gray, encoding)
        now = time.time()
        stamp = stamp_of(now)
        self.info.header.stamp = stamp
        self.w_info.write(self.info)
        msg = Image(Header(stamp, "cam0_optical"), HEIGHT, WIDTH, encoding, 0, step, data)
        t_write = time.perf_counter()
        self.w_img.write(msg)
        return (stamp.sec, stamp.nanosec), t_write, time.perf_counter()

    def take(self):
        """(twists as (received perf time, message), statuses as dicts) received since the last call."""
        with self.lock:
            got, self.received = self.received, []
        return [t for tw, _ in got for t in tw], [s for _, st in got for s in st]


@dataclass
class RunSpec:
    name: str
    axis: tuple
    angle_deg: float
    offset_m: tuple
    encoding: str = "mono8"
    reliable: bool = False
    non_default: bool = False


class Run:
    """One node, one start: servo to convergence (30 s limit), a 0.5 s pause of the images, SIGINT."""

    def __init__(self, spec, args, tmp, seed):
        self.spec, self.args = spec, args
        self.rate = args.rate
        self.dt = 1.0 / self.rate
        self.goal_path = os.path.join(tmp, f"goal-{spec.name}.json")
        self.s_star = write_goal(self.goal_path, self.rate)
        self.rng = np.random.default_rng(seed)
        noise_bank(self.rng)
        if spec.non_default:
            self.domain = 3
            self.topics = {"image": "/cam0/image", "info": "/cam0/info", "twist": "/arm/twist_in",
                           "status": "/sg/status"}
            self.frame_id = "tool0_marks"
        else:
            self.domain, self.topics, self.frame_id = args.domain, dict(DEFAULT_TOPICS), "gripper"
        self.pose = start_pose(spec.axis, spec.angle_deg, np.asarray(spec.offset_m))
        self.sent, self.got, self.statuses, self.bad_frame_id = {}, {}, [], 0
        self.last_twist = None  # (stamp seconds, 6-vector)
        self.first_twist_t = None
        self.reached_t = None
        self.watchdog = []
        self.converged_seen, self.nonzero_after_converged = False, 0
        self.write_ms = []
        self.write_called = {}  # stamp -> perf time of the image's `write` call
        self.wall = time.time() - time.perf_counter()  # perf time + wall = time.time() (the capture's clock)

    def command(self):
        cmd = [self.args.binary, "ros2", "servo", "--goal", self.goal_path]
        if self.spec.non_default:
            cmd += ["--domain", str(self.domain), "--image-topic", self.topics["image"],
                    "--camera-info-topic", self.topics["info"], "--twist-topic", self.topics["twist"],
                    "--status-topic", self.topics["status"], "--frame-id", self.frame_id]
        elif self.domain != 0:
            cmd += ["--domain", str(self.domain)]
        return cmd

    def rms(self):
        return float(np.sqrt(np.mean(np.sum((project(self.pose) - self.s_star) ** 2, axis=1))))

    def absorb(self, twists, statuses, pause_from=None):
        for recv, t in twists:
            key = (t.header.stamp.sec, t.header.stamp.nanosec)
            if t.header.frame_id != self.frame_id:
                self.bad_frame_id += 1
            tw = [t.twist.linear.x, t.twist.linear.y, t.twist.linear.z,
                  t.twist.angular.x, t.twist.angular.y, t.twist.angular.z]
            if key in self.sent and key not in self.got:
                self.got[key] = recv
                if self.first_twist_t is None and any(abs(x) > 0 for x in tw):
                    self.first_twist_t = recv
            elif key not in self.sent and pause_from is not None:
                self.watchdog.append((recv - pause_from, max(abs(x) for x in tw)))
            self.last_twist = (key[0] + key[1] * 1e-9, tw)
            if self.converged_seen and any(abs(x) > 0 for x in tw):
                self.nonzero_after_converged += 1
        self.statuses += statuses
        self.converged_seen = self.converged_seen or any(s["status"] == "converged" for s in statuses)

    def step_gripper(self):
        """The newest twist acts for one period, unless it is older than TWIST_MAX_AGE_S."""
        if self.last_twist is None:
            return
        stamp, tw = self.last_twist
        if time.time() - stamp <= TWIST_MAX_AGE_S:
            self.pose = self.pose @ se3_exp(np.asarray(tw) * self.dt)

    def frame(self, peer, deadline):
        self.step_gripper()
        key, t_write, t_pub = peer.publish(render(self.pose, self.rng), self.spec.encoding)
        self.sent[key] = t_pub
        self.write_called[key] = t_write
        self.write_ms.append((t_pub - t_write) * 1e3)
        while time.perf_counter() < deadline:
            twists, statuses = peer.take()
            self.absorb(twists, statuses)
            if key in self.got:
                break
            time.sleep(0.0005)
        if self.reached_t is None and self.first_twist_t is not None and self.rms() <= 0.5:
            self.reached_t = time.perf_counter() - self.first_twist_t

    def status(self):
        return self.statuses[-1]["status"] if self.statuses else None

    def servo(self, peer, frames):
        """Frames at the rate until `frames` are sent or the node is no longer running."""
        t_next = time.perf_counter()
        for _ in range(frames):
            t_next += self.dt
            self.frame(peer, t_next)
            if self.status() in ("converged", "stopped"):
                return
            if self.first_twist_t is not None and time.perf_counter() - self.first_twist_t > 30.0:
                return
            t_next = self.wait_until(t_next)

    def wait_until(self, t_next):
        """Sleeps until t_next; a frame late by more than a period restarts the schedule (no burst)."""
        now = time.perf_counter()
        if now > t_next + self.dt:
            return now
        time.sleep(max(0.0, t_next - now))
        return t_next

    def pause(self, peer, seconds):
        """No image for `seconds`: the node's watchdog twists, timed from the last image published."""
        t0 = max(self.sent.values())
        while time.perf_counter() - t0 < seconds:
            twists, statuses = peer.take()
            self.absorb(twists, statuses, pause_from=t0)
            time.sleep(0.0005)

    def execute(self):
        capture = start_capture(f"{self.args.capture}-{self.spec.name}.pcap") if self.args.capture else None
        node = subprocess.Popen(self.command(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            return self.drive(node)
        finally:
            # On any error, no node is left behind to answer the next run's images.
            if node.poll() is None:
                node.kill()
                node.wait()
            if capture is not None:
                time.sleep(1.0)  # tcpdump writes what it has taken when stopped; give it the last packets
                capture.send_signal(signal.SIGINT)
                capture.wait(timeout=10)
            if self.args.legs:
                self.write_legs()

    def write_legs(self):
        """One JSON line per image: its stamp, `write` called and returned, its twist taken (time.time())."""
        with open(f"{self.args.legs}-{self.spec.name}.jsonl", "w") as f:
            for key, t_pub in self.sent.items():
                got = self.got.get(key)
                f.write(json.dumps({"stamp": list(key), "write_called": self.write_called[key] + self.wall,
                                    "write_returned": t_pub + self.wall,
                                    "twist_taken": None if got is None else got + self.wall}) + "\n")

    def drive(self, node):
        peer = Peer(self.domain, self.topics, self.spec.reliable)
        t0 = time.time()
        while time.time() - t0 < 20 and not peer.matched():
            time.sleep(0.02)
        discovery_s = time.time() - t0
        # Matched on this side; the node's side of discovery may lag: twists written before its writer
        # matches this reader come late (by a heartbeat), so let discovery settle first.
        time.sleep(SETTLE_S)
        self.servo(peer, 15)
        self.pause(peer, 0.5)
        resumed_from = len(self.got)
        self.servo(peer, int(40 * self.rate))
        # A few frames after convergence: the node answers with zero twists and stays converged.
        self.servo_fixed(peer, 5)
        t_int = time.perf_counter()
        node.send_signal(signal.SIGINT)
        final = self.final(peer, node)
        exit_s = time.perf_counter() - t_int
        out, err = node.communicate(timeout=10)
        peer.close()
        return self.result(discovery_s, resumed_from, final, exit_s, node.returncode, out, err)

    def servo_fixed(self, peer, frames):
        t_next = time.perf_counter()
        for _ in range(frames):
            t_next += self.dt
            self.frame(peer, t_next)
            t_next = self.wait_until(t_next)

    def final(self, peer, node):
        """Waits for the node to exit while taking its last messages; the shutdown status seen."""
        deadline = time.perf_counter() + 6.0
        while time.perf_counter() < deadline and node.poll() is None:
            self.absorb(*peer.take())
            time.sleep(0.005)
        # The receiving thread may still be taking the last samples the node wrote before it exited.
        grace = time.perf_counter() + 0.5
        while time.perf_counter() < grace and not self.shutdown_seen():
            self.absorb(*peer.take())
            time.sleep(0.005)
        return self.shutdown_seen()

    def shutdown_seen(self):
        return any(s.get("stop_reason") == "shutdown" for s in self.statuses)

    def result(self, discovery_s, resumed_from, final, exit_s, code, out, err):
        lat = [(self.got[k] - self.sent[k]) * 1e3 for k in self.got]
        if self.args.outliers:
            t0 = min(self.sent.values())
            print(json.dumps({"run": self.spec.name, "sent_s_latency_ms_over_5": [
                [round(self.sent[k] - t0, 3), round(x, 2)] for k, x in zip(self.got, lat) if x > 5]}),
                file=sys.stderr)
        after = [s for s in self.statuses if s.get("stop_reason") != "shutdown"]
        converged_at = next((i for i, s in enumerate(after) if s["status"] == "converged"), None)
        sticky = converged_at is not None and all(s["status"] == "converged" for s in after[converged_at:])
        wd = [d for d, _ in self.watchdog]
        try:
            node = json.loads(out) if out.strip() else {}
        except json.JSONDecodeError:
            node = {"unparsed": out[-500:]}
        return {
            "run": self.spec.name, "axis": list(self.spec.axis), "angle_deg": self.spec.angle_deg,
            "offset_cm": [round(100 * x, 1) for x in self.spec.offset_m], "encoding": self.spec.encoding,
            "image_qos": "reliable" if self.spec.reliable else "best_effort", "domain": self.domain,
            "topics": self.topics, "frame_id": self.frame_id, "discovery_s": round(discovery_s, 2),
            "images_sent": len(self.sent), "twists_matched": len(self.got), "wrong_frame_id": self.bad_frame_id,
            "published_to_twist_ms": {"p50": percentile(lat, 0.5), "p99": percentile(lat, 0.99),
                                      "max": max(lat) if lat else None},
            "image_write_ms": {"p50": percentile(self.write_ms, 0.5), "p99": percentile(self.write_ms, 0.99)},
            "start_rms_px": float(np.sqrt(np.mean(np.sum((project(start_pose(
                self.spec.axis, self.spec.angle_deg, np.asarray(self.spec.offset_m))) - self.s_star) ** 2, 1)))),
            "final_rms_px": self.rms(), "reached_0_5px_after_s": self.reached_t,
            "status": after[-1]["status"] if after else None,
            "stop_reason": after[-1].get("stop_reason") if after else None,
            "converged_sticky": sticky, "nonzero_twists_after_converged": self.nonzero_after_converged,
            "camera_info_used": any(s.get("camera_info") for s in after),
            "watchdog_first_s": min(wd) if wd else None, "watchdog_twists": len(wd),
            "watchdog_zero": all(m == 0 for _, m in self.watchdog) and bool(wd),
            "resumed_after_pause": len(self.got) > resumed_from + 1,
            "shutdown_status_seen": final, "exit_code": code, "exit_s": round(exit_s, 3),
            "node": node, "node_stderr": err.strip()[-300:], "_latencies_ms": lat,
        }


def start_capture(path):
    """tcpdump on the loopback interface (UDP, whole packets) into `path`; returns once it listens."""
    cap = subprocess.Popen(["tcpdump", "-i", "lo", "-s", "0", "-B", "65536", "-U", "-w", path, "udp"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    line = cap.stderr.readline()
    if "listening" not in line:
        raise SystemExit(f"tcpdump did not start: {line.strip()}")
    return cap


def matrix():
    """Starts 25-60 deg about various axes (G) and 3-8 cm off; encodings and image QoS; all options changed."""
    starts = [
        ("z60", (0, 0, 1), 60, (0.03, -0.02, 0.0)),
        ("x50", (1, 0, 0), 50, (-0.02, 0.03, 0.05)),
        ("y45", (0, 1, 0), 45, (0.05, 0.02, -0.04)),
        ("xyz55", (1, -1, 1), 55, (-0.04, -0.03, 0.05)),
        ("xy35", (1, 1, 0), 35, (0.06, -0.05, 0.0)),
        ("yz25", (0, 1, -1), 25, (0.0, 0.03, -0.03)),
        ("zx40", (0.5, 0, 1), 40, (-0.05, 0.0, 0.06)),
        ("xz60", (1, 0, -0.3), 60, (0.03, 0.03, 0.03)),
    ]
    runs = [RunSpec(n, a, d, o) for n, a, d, o in starts]
    for enc in ("mono8", "rgb8", "bgr8"):
        for rel in (False, True):
            if enc != "mono8" or rel:
                runs.append(RunSpec(f"{enc}-{'rel' if rel else 'be'}", (1, 0.5, 0), 45, (0.04, -0.03, 0.02),
                                    enc, rel))
    runs.append(RunSpec("non-default", (0.3, 1, 0.2), 50, (-0.03, 0.04, 0.04), "bgr8", True, True))
    return runs


def met(r):
    lat = r["published_to_twist_ms"]
    return (r["status"] == "converged" and r["reached_0_5px_after_s"] is not None
            and r["reached_0_5px_after_s"] <= 30.0 and r["converged_sticky"] and r["wrong_frame_id"] == 0
            and r["nonzero_twists_after_converged"] == 0
            and lat["p99"] is not None and r["watchdog_first_s"] is not None and r["watchdog_first_s"] <= 0.3
            and r["watchdog_zero"] and r["resumed_after_pause"] and r["shutdown_status_seen"]
            and r["exit_code"] == 0 and r["camera_info_used"])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--binary", default="target/release/servograsp")
    ap.add_argument("--rate", type=float, default=25.0, help="frames per second (the goal's servo period)")
    ap.add_argument("--domain", type=int, default=0, help="domain of the runs with default options")
    ap.add_argument("--matrix", action="store_true", help="every run of the matrix (default: the first)")
    ap.add_argument("--only", help="comma-separated run names")
    ap.add_argument("--outliers", action="store_true",
                    help="print each run's frames answered after more than 5 ms (to stderr)")
    ap.add_argument("--capture", metavar="PREFIX",
                    help="record each run's loopback UDP traffic with tcpdump into PREFIX-RUN.pcap (root; "
                         "bench/ros2/wire_legs.py reads it)")
    ap.add_argument("--legs", metavar="PREFIX",
                    help="write each run's per-image peer times (time.time()) to PREFIX-RUN.jsonl")
    ap.add_argument("--multicast", action="store_true",
                    help="Cyclone DDS's default discovery (multicast) instead of unicast to 127.0.0.1")
    args = ap.parse_args()
    # The receiving thread gets the GIL back within 0.5 ms of a twist's arrival (Python's default: 5 ms).
    sys.setswitchinterval(0.0005)
    runs = matrix()
    if args.only:
        runs = [r for r in runs if r.name in args.only.split(",")]
    elif not args.matrix:
        runs = runs[:1]
    tmp = tempfile.mkdtemp()
    results = []
    for i, spec in enumerate(runs):
        r = Run(spec, args, tmp, seed=i).execute()
        r["targets_met"] = met(r)
        print(json.dumps({k: v for k, v in r.items() if k != "_latencies_ms"}), flush=True)
        results.append(r)
    pooled = {}
    for enc in ("mono8", "rgb8", "bgr8"):
        lat = [x for r in results if r["encoding"] == enc for x in r["_latencies_ms"]]
        if lat:
            pooled[enc] = {"frames": len(lat), "p50": percentile(lat, 0.5), "p99": percentile(lat, 0.99),
                           "over_10ms": sum(x > 10.0 for x in lat)}
    inside = {}
    for enc in ("mono8", "rgb8", "bgr8"):
        # The node's own image taken -> twist published (its summary's latency_us: p50, p99, largest).
        per_run = [r["node"]["latency_us"] for r in results
                   if r["encoding"] == enc and len(r["node"].get("latency_us") or []) == 3]
        if per_run:
            p50, p99 = [x[0] / 1e3 for x in per_run], [x[1] / 1e3 for x in per_run]
            inside[enc] = {"runs": len(per_run), "p50_ms": [min(p50), max(p50)], "p99_ms": [min(p99), max(p99)],
                           "runs_p99_within_2ms": sum(x <= 2.0 for x in p99)}
    lat = [r["published_to_twist_ms"]["p99"] for r in results if r["published_to_twist_ms"]["p99"] is not None]
    summary = {
        "runs": len(results), "targets_met": sum(r["targets_met"] for r in results),
        "worst_p99_ms": max(lat) if lat else None,
        "p50_ms_median": percentile([r["published_to_twist_ms"]["p50"] for r in results
                                     if r["published_to_twist_ms"]["p50"] is not None], 0.5),
        "slowest_reach_s": max((r["reached_0_5px_after_s"] or float("inf")) for r in results),
        "worst_final_rms_px": max(r["final_rms_px"] for r in results),
        "worst_watchdog_s": max((r["watchdog_first_s"] or float("inf")) for r in results),
        "longest_exit_s": max(r["exit_s"] for r in results),
        "published_to_twist_ms_pooled": pooled,
        "inside_node_ms": inside,
    }
    print(json.dumps({"summary": summary}), flush=True)
    ok = all(r["targets_met"] for r in results) and summary["worst_p99_ms"] is not None \
        and summary["worst_p99_ms"] <= 10.0
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
