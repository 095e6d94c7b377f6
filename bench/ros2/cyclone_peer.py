#!/usr/bin/env python3
"""Wire compatibility of `servograsp ros2 servo` with Cyclone DDS (a standard ROS 2 vendor).

A Cyclone DDS participant (the `cyclonedds` Python package, no ROS install) plays a camera driver: it
publishes `sensor_msgs/Image` (mono8, rgb8 or bgr8; best effort or reliable) and `sensor_msgs/CameraInfo`
with the ROS 2 DDS type names and topic mangling, and subscribes to the node's
`geometry_msgs/TwistStamped` (reliable, keep last 10) and `std_msgs/String` status. It checks that every
image is answered by a twist with the image's stamp and the node's frame id, that the node uses the
CameraInfo, and measures image published -> twist received (p50, p99, max).

The images show the gripper's 4 white marks as disks drawn here (no code shared with the project's
renderer) at the goal file's goal image shifted by a few pixels, so the node labels them and servos.

    python3 bench/ros2/cyclone_peer.py --binary target/release/servograsp [--frames 300] [--rate 30]
        [--encoding mono8|rgb8|bgr8] [--reliable] [--domain 0]

The node is started by the script (with `--domain`, topics and frame id non-default) and stopped with
SIGINT; its JSON summary (latency inside the node) is printed with the figures. Discovery uses unicast to
127.0.0.1 (CYCLONEDDS_URI below), so it works without multicast on loopback.
"""

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field

CYCLONE_URI = """<CycloneDDS><Domain id="any"><General><Interfaces><NetworkInterface address="127.0.0.1"/>
</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>
<Peers><Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>"""
os.environ.setdefault("CYCLONEDDS_URI", CYCLONE_URI)

from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.qos import Policy, Qos  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402


@dataclass
class Time(IdlStruct, typename="builtin_interfaces.msg.dds_.Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs.msg.dds_.Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Image(IdlStruct, typename="sensor_msgs.msg.dds_.Image_"):
    header: Header
    height: uint32
    width: uint32
    encoding: str
    is_bigendian: uint8
    step: uint32
    data: sequence[uint8]


@dataclass
class RegionOfInterest(IdlStruct, typename="sensor_msgs.msg.dds_.RegionOfInterest_"):
    x_offset: uint32
    y_offset: uint32
    height: uint32
    width: uint32
    do_rectify: bool


@dataclass
class CameraInfo(IdlStruct, typename="sensor_msgs.msg.dds_.CameraInfo_"):
    header: Header
    height: uint32
    width: uint32
    distortion_model: str
    d: sequence[float64]
    k: array[float64, 9]
    r: array[float64, 9]
    p: array[float64, 12]
    binning_x: uint32
    binning_y: uint32
    roi: RegionOfInterest


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs.msg.dds_.Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Twist(IdlStruct, typename="geometry_msgs.msg.dds_.Twist_"):
    linear: Vector3
    angular: Vector3


@dataclass
class TwistStamped(IdlStruct, typename="geometry_msgs.msg.dds_.TwistStamped_"):
    header: Header
    twist: Twist


@dataclass
class String(IdlStruct, typename="std_msgs.msg.dds_.String_"):
    data: str


def draw_marks(width, height, centres, radius=7.0, background=40, mark=230):
    """Gray image (bytearray) with anti-aliased disks (4x4 supersampling at the disk edges)."""
    img = bytearray([background]) * (width * height)
    for cu, cv in centres:
        for v in range(max(0, int(cv - radius - 2)), min(height, int(cv + radius + 3))):
            for u in range(max(0, int(cu - radius - 2)), min(width, int(cu + radius + 3))):
                d = math.hypot(u - cu, v - cv)
                if d <= radius - 1.0:
                    cover = 1.0
                elif d >= radius + 1.0:
                    continue
                else:
                    hits = 0
                    for a in range(4):
                        for b in range(4):
                            if math.hypot(u - 0.375 + 0.25 * a - cu, v - 0.375 + 0.25 * b - cv) <= radius:
                                hits += 1
                    cover = hits / 16.0
                img[v * width + u] = round(background + cover * (mark - background))
    return img


def encode(gray, encoding):
    if encoding == "mono8":
        return bytes(gray), 1
    rgb = bytearray(3 * len(gray))
    rgb[0::3] = gray
    rgb[1::3] = gray
    rgb[2::3] = gray
    return bytes(rgb), 3


def percentile(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, round((len(s) - 1) * q))]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--binary", default="target/release/servograsp")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--rate", type=float, default=30.0)
    ap.add_argument("--encoding", default="mono8", choices=["mono8", "rgb8", "bgr8"])
    ap.add_argument("--reliable", action="store_true", help="publish images reliable (default best effort)")
    ap.add_argument("--domain", type=int, default=3)
    args = ap.parse_args()

    tmp = tempfile.mkdtemp()
    goal_path = os.path.join(tmp, "goal.json")
    subprocess.run([args.binary, "ros2", "sim", "--write-goal", goal_path, "--max-frames", "0"], check=True,
                   stdout=subprocess.DEVNULL)
    goal = json.load(open(goal_path))
    k = goal["intrinsics"]
    width, height = k["width"], k["height"]
    topics = {"image": "/cam0/image", "info": "/cam0/info", "twist": "/arm/twist_in", "status": "/sg/status"}
    frame_id = "tool0_marks"
    node = subprocess.Popen(
        [args.binary, "ros2", "servo", "--goal", goal_path, "--domain", str(args.domain),
         "--image-topic", topics["image"], "--camera-info-topic", topics["info"],
         "--twist-topic", topics["twist"], "--status-topic", topics["status"], "--frame-id", frame_id],
        stdout=subprocess.PIPE, text=True)

    dp = DomainParticipant(args.domain)
    img_qos = Qos(Policy.Reliability.Reliable(max_blocking_time=0) if args.reliable else Policy.Reliability.BestEffort,
                  Policy.History.KeepLast(2), Policy.Durability.Volatile)
    cmd_qos = Qos(Policy.Reliability.Reliable(max_blocking_time=int(1e9)), Policy.History.KeepLast(10),
                  Policy.Durability.Volatile)
    w_img = DataWriter(dp, Topic(dp, "rt" + topics["image"], Image), qos=img_qos)
    w_info = DataWriter(dp, Topic(dp, "rt" + topics["info"], CameraInfo), qos=img_qos)
    r_twist = DataReader(dp, Topic(dp, "rt" + topics["twist"], TwistStamped), qos=cmd_qos)
    r_status = DataReader(dp, Topic(dp, "rt" + topics["status"], String), qos=cmd_qos)

    shifted = [(u + 12.0, v - 8.0) for u, v in goal["goal_image"]]
    gray = draw_marks(width, height, shifted)
    data, bpp = encode(gray, args.encoding)
    kk = [k["fx"], k.get("skew", 0.0), k["cx"], 0.0, k["fy"], k["cy"], 0.0, 0.0, 1.0]
    info = CameraInfo(Header(Time(0, 0), "cam0_optical"), height, width, "plumb_bob", [0.0] * 5, kk,
                      [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], kk[:3] + [0.0] + kk[3:6] + [0.0] + kk[6:] + [0.0], 0, 0,
                      RegionOfInterest(0, 0, 0, 0, False))

    # Wait for discovery: both readers matched by the node's writers.
    t0 = time.time()
    while time.time() - t0 < 20 and not (r_twist.get_matched_publications() and r_status.get_matched_publications()):
        time.sleep(0.05)
    sent, got, statuses, camera_info_used, bad_frames = {}, {}, [], False, 0
    period = 1.0 / args.rate
    next_t = time.perf_counter()
    for i in range(args.frames + 20):
        if i < args.frames:
            now = time.time()
            stamp = Time(int(now), int((now % 1) * 1e9))
            info.header.stamp = stamp
            w_info.write(info)
            w_img.write(Image(Header(stamp, "cam0_optical"), height, width, args.encoding, 0, width * bpp, data))
            sent[(stamp.sec, stamp.nanosec)] = time.perf_counter()
        next_t += period
        while True:
            for t in r_twist.take(N=100):
                key = (t.header.stamp.sec, t.header.stamp.nanosec)
                if key in sent and key not in got:
                    got[key] = time.perf_counter()
                    if t.header.frame_id != frame_id:
                        bad_frames += 1
            for s in r_status.take(N=100):
                st = json.loads(s.data)
                statuses.append(st)
                camera_info_used = camera_info_used or bool(st.get("camera_info"))
            if time.perf_counter() >= next_t:
                break
            time.sleep(0.0005)
    node.send_signal(signal.SIGINT)
    out, _ = node.communicate(timeout=10)
    lat = [(got[key] - sent[key]) * 1e3 for key in got]
    summary = json.loads(out) if out.strip() else {}
    result = {
        "encoding": args.encoding,
        "image_reliability": "reliable" if args.reliable else "best_effort",
        "images_sent": len(sent),
        "twists_matched": len(got),
        "wrong_frame_id": bad_frames,
        "camera_info_used": camera_info_used,
        "last_status": statuses[-1] if statuses else None,
        "published_to_twist_ms": {"p50": percentile(lat, 0.5), "p99": percentile(lat, 0.99), "max": max(lat)}
        if lat else None,
        "node": summary,
        "node_exit_code": node.returncode,
    }
    print(json.dumps(result, indent=2))
    ok = len(got) >= 0.95 * len(sent) and bad_frames == 0 and camera_info_used and node.returncode == 0
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
