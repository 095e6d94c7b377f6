#!/usr/bin/env python3
"""Per-leg timing of `servograsp ros2 servo` from a packet capture of the loopback interface.

`cyclone_peer.py --capture FILE` records the run with tcpdump (`tcpdump -i lo -w FILE udp`); this script
reads the capture (pcap, pure Python) and the RTPS submessages in it, and for each image sample (its
`writerSN`, its stamp read from the first fragment's serialized header) and each `TwistStamped` (its stamp,
from the DATA's payload) it gives, in the capture's clock (the kernel's, shared by both processes):

- `wire_img_ms`: first to last fragment of the image on the wire (the peer's sending);
- `node_ms`: last image fragment on the wire to the twist with that stamp on the wire (the node's DDS
  receive, reassembly, the node's processing and its DDS send);
- `repairs`: image fragments or twists sent more than once (retransmissions), and HEARTBEAT/ACKNACK counts.

With `--peer FILE` (the JSON lines of per-frame times that `cyclone_peer.py --legs FILE` writes: the image's
stamp, `write` called and returned, twist taken, all in `time.time()`), it adds the peer-side legs:
`write` called to the first fragment on the wire, and the twist on the wire to the twist taken by the peer.

    python3 bench/ros2/wire_legs.py capture.pcap --peer legs.jsonl
    python3 bench/ros2/wire_legs.py --self-test   # the parser on a synthetic capture of known times
"""

import argparse
import json
import struct
import sys

DATA, DATA_FRAG, HEARTBEAT, ACKNACK, HEARTBEAT_FRAG, NACK_FRAG, GAP = 0x15, 0x16, 0x07, 0x06, 0x13, 0x12, 0x08


def pcap_packets(path):
    """(time s, UDP payload, source port, destination port) of each IPv4/UDP packet of a pcap file (Ethernet
    or Linux cooked link types)."""
    with open(path, "rb") as f:
        head = f.read(24)
        magic = struct.unpack("<I", head[:4])[0]
        if magic in (0xA1B2C3D4, 0xA1B23C4D):
            end = "<"
        else:
            end = ">"
            magic = struct.unpack(">I", head[:4])[0]
        nano = magic == 0xA1B23C4D
        link = struct.unpack(end + "I", head[20:24])[0]
        offset = {1: 14, 113: 16, 276: 20, 0: 4}.get(link)
        if offset is None:
            raise SystemExit(f"link type {link} not handled")
        while True:
            rec = f.read(16)
            if len(rec) < 16:
                return
            sec, frac, caplen, _ = struct.unpack(end + "IIII", rec)
            pkt = f.read(caplen)
            t = sec + frac * (1e-9 if nano else 1e-6)
            ip = pkt[offset:]
            if len(ip) < 20 or ip[0] >> 4 != 4 or ip[9] != 17:
                continue
            ihl = (ip[0] & 15) * 4
            frag = struct.unpack(">H", ip[6:8])[0]
            if frag & 0x1FFF:  # a later IP fragment: no UDP header (tcpdump on lo sees whole datagrams)
                continue
            udp = ip[ihl:]
            sport, dport = struct.unpack(">HH", udp[:4])
            yield t, udp[8:], sport, dport


def submessages(rtps):
    """(id, flags, body) of each submessage of an RTPS message."""
    if rtps[:4] != b"RTPS":
        return
    i = 20
    while i + 4 <= len(rtps):
        sid, flags = rtps[i], rtps[i + 1]
        e = "<" if flags & 1 else ">"
        n = struct.unpack(e + "H", rtps[i + 2:i + 4])[0]
        body = rtps[i + 4:] if n == 0 else rtps[i + 4:i + 4 + n]
        yield sid, flags, body
        if n == 0:
            return
        i += 4 + n


def skip_inline_qos(body, at, e):
    """Index after an inline QoS parameter list starting at `at`."""
    while at + 4 <= len(body):
        pid, plen = struct.unpack(e + "HH", body[at:at + 4])
        at += 4 + plen
        if pid == 1:  # PID_SENTINEL
            break
    return at


def stamp_of(payload):
    """(sec, nanosec) of the header stamp at the start of a CDR payload (after its 4-byte encapsulation)."""
    if len(payload) < 12:
        return None
    e = "<" if payload[1] in (1, 3, 7, 9, 11) else ">"
    return struct.unpack(e + "iI", payload[4:12])


def parse(path):
    """Per image SN and per twist stamp: wire times; plus counters."""
    images, twists, counts = {}, {}, {"heartbeat": 0, "acknack": 0, "nack_frag": 0, "gap": 0,
                                       "image_frag_repeats": 0, "twist_repeats": 0, "datagrams": 0}
    seen_frags = set()
    for t, payload, sport, dport in pcap_packets(path):
        counts["datagrams"] += 1
        for sid, flags, body in submessages(payload):
            e = "<" if flags & 1 else ">"
            if sid in (HEARTBEAT, HEARTBEAT_FRAG):
                counts["heartbeat"] += 1
            elif sid == ACKNACK:
                counts["acknack"] += 1
            elif sid == NACK_FRAG:
                counts["nack_frag"] += 1
            elif sid == GAP:
                counts["gap"] += 1
            elif sid == DATA_FRAG and len(body) >= 32:
                writer = body[8:12]
                hi, lo = struct.unpack(e + "iI", body[12:20])
                sn = (hi << 32) | lo
                start, nfr, fsize, total = struct.unpack(e + "IHHI", body[20:32])
                at = 4 + struct.unpack(e + "H", body[2:4])[0]
                if flags & 2:
                    at = skip_inline_qos(body, at, e)
                key = (writer, sn)
                im = images.setdefault(key, {"first": t, "last": t, "frags": set(), "size": total,
                                             "fsize": fsize, "stamp": None, "port": dport})
                im["first"], im["last"] = min(im["first"], t), max(im["last"], t)
                for k in range(start, start + nfr):
                    if (key, k) in seen_frags:
                        counts["image_frag_repeats"] += 1
                    seen_frags.add((key, k))
                    im["frags"].add(k)
                if start == 1:
                    im["stamp"] = stamp_of(body[at:])
            elif sid == DATA and flags & 4 and len(body) >= 20:
                at = 4 + struct.unpack(e + "H", body[2:4])[0]
                if flags & 2:
                    at = skip_inline_qos(body, at, e)
                p = body[at:]
                # A TwistStamped: 4 (encapsulation) + 8 (stamp) + string + padding + 6 doubles.
                if 60 <= len(p) <= 140 and body[8:12][3] in (0x03, 0x02):
                    st = stamp_of(p)
                    if st is None or not (1e9 <= st[0] < 4e9 and st[1] < 1_000_000_000):
                        continue  # not a stamped message (e.g. the status string)
                    if st in twists:
                        counts["twist_repeats"] += 1
                        continue
                    twists[st] = {"wire": t, "len": len(p), "writer": body[8:12].hex()}
    return images, twists, counts


def pct(v, q):
    s = sorted(v)
    return round(s[min(len(s) - 1, round((len(s) - 1) * q))], 3) if s else None


def stats(v):
    return {"n": len(v), "p50": pct(v, 0.5), "p99": pct(v, 0.99), "max": pct(v, 1.0)}


def synthetic_capture(path, peer_path):
    """A capture with known times, built from the RTPS and pcap layouts: one 120,000-byte image sample in two
    DATA_FRAGs (t = 100.000 s and 100.002 s), its twist (same stamp) at 100.0035 s, a status string at
    100.0036 s; and the peer's times for that image (write called 99.9995 s, returned 100.0025 s, twist taken
    100.004 s)."""
    stamp = (1_800_000_000, 123_456_789)
    writer_img, writer_twist = bytes([0, 0, 0x12, 0x03]), bytes([0, 0, 0x14, 0x03])

    def datagram(t, submessage):
        rtps = b"RTPS" + bytes([2, 5, 1, 16]) + bytes(12) + submessage
        udp = struct.pack(">HHHH", 40000, 7413, 8 + len(rtps), 0) + rtps
        ip = struct.pack(">BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), 0, 0, 64, 17, 0, bytes([127, 0, 0, 1]),
                         bytes([127, 0, 0, 1])) + udp
        frame = bytes(12) + b"\x08\x00" + ip
        sec = int(t)
        return struct.pack("<IIII", sec, round((t - sec) * 1e6), len(frame), len(frame)) + frame

    def sub(sid, body):
        return struct.pack("<BBH", sid, 0x05, len(body)) + body

    sample = struct.pack("<4siI", bytes([0, 1, 0, 0]), *stamp) + bytes(120_000 - 12)
    frags = [sub(DATA_FRAG, struct.pack("<HH4s4siIIHHI", 0, 28, bytes(4), writer_img, 0, 7, k + 1, 1, 60_000,
                                          len(sample)) + sample[k * 60_000:(k + 1) * 60_000]) for k in (0, 1)]
    twist = struct.pack("<4siII8s4x", bytes([0, 1, 0, 0]), *stamp, 8, b"gripper\0") + bytes(48)
    status = struct.pack("<4sI", bytes([0, 1, 0, 0]), 60) + b'{"status": "running"}'.ljust(60, b" ")
    with open(path, "wb") as f:
        f.write(struct.pack("<IHHiIII", 0xA1B2C3D4, 2, 4, 0, 0, 262_144, 1))
        f.write(datagram(100.000, frags[0]))
        f.write(datagram(100.002, frags[1]))
        f.write(datagram(100.0035, sub(DATA, struct.pack("<HH4s4siI", 0, 16, bytes(4), writer_twist, 0, 3) + twist)))
        f.write(datagram(100.0036, sub(DATA, struct.pack("<HH4s4siI", 0, 16, bytes(4), writer_twist, 0, 4) + status)))
    with open(peer_path, "w") as f:
        f.write(json.dumps({"stamp": list(stamp), "write_called": 99.9995, "write_returned": 100.0025,
                            "twist_taken": 100.004}) + "\n")


def self_test():
    """The legs of the synthetic capture are its known times (to the capture's microseconds)."""
    import tempfile
    d = tempfile.mkdtemp()
    cap, peer = f"{d}/t.pcap", f"{d}/t.jsonl"
    synthetic_capture(cap, peer)
    out = legs(cap, peer)
    want = {"image_on_wire_ms": 2.0, "last_fragment_to_twist_on_wire_ms": 1.5,
            "write_called_to_first_fragment_ms": 0.5, "twist_on_wire_to_taken_ms": 0.5,
            "write_returned_to_twist_taken_ms": 1.5}
    bad = {k: out[k]["p50"] for k, v in want.items() if out[k]["n"] != 1 or abs(out[k]["p50"] - v) > 0.002}
    if out["images_complete_on_wire"] != 1 or out["twists_on_wire"] != 1 or bad:
        raise SystemExit(f"self-test failed: {bad or out}")
    print("wire_legs self-test: 1 passed, 0 failed")


def legs(pcap, peer_path=None, listing=False):
    """The per-leg figures of a capture (and of the peer's per-image times when given)."""
    images, twists, counts = parse(pcap)
    big = {k: v for k, v in images.items() if v["size"] > 100_000 and v["stamp"] is not None}
    complete = {k: v for k, v in big.items() if len(v["frags"]) * v["fsize"] >= v["size"]}
    wire = [(v["last"] - v["first"]) * 1e3 for v in complete.values()]
    node = []
    rows = []
    by_stamp = {v["stamp"]: v for v in complete.values()}
    for st, v in by_stamp.items():
        tw = twists.get(st)
        if tw is not None:
            node.append((tw["wire"] - v["last"]) * 1e3)
        rows.append((v["first"], st, (v["last"] - v["first"]) * 1e3,
                     None if tw is None else (tw["wire"] - v["last"]) * 1e3))
    out = {"images": len(big), "images_complete_on_wire": len(complete), "twists_on_wire": len(twists),
           "image_on_wire_ms": stats(wire), "last_fragment_to_twist_on_wire_ms": stats(node), "counts": counts}
    if peer_path:
        peer = [json.loads(line) for line in open(peer_path)]
        pub, back, total = [], [], []
        for p in peer:
            st = tuple(p["stamp"])
            v = by_stamp.get(st)
            if v is not None:
                pub.append((v["first"] - p["write_called"]) * 1e3)
            tw = twists.get(st)
            if tw is not None and p.get("twist_taken") is not None:
                back.append((p["twist_taken"] - tw["wire"]) * 1e3)
            if p.get("twist_taken") is not None:
                total.append((p["twist_taken"] - p["write_returned"]) * 1e3)
        out["write_called_to_first_fragment_ms"] = stats(pub)
        out["twist_on_wire_to_taken_ms"] = stats(back)
        out["write_returned_to_twist_taken_ms"] = stats(total)
    if listing:
        t0 = min(r[0] for r in rows) if rows else 0
        for r in sorted(rows):
            print(json.dumps({"t": round(r[0] - t0, 3), "stamp": r[1], "wire_ms": round(r[2], 2),
                              "node_ms": None if r[3] is None else round(r[3], 2)}), file=sys.stderr)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pcap", nargs="?")
    ap.add_argument("--peer", help="JSON lines of the peer's per-frame times (cyclone_peer.py --legs)")
    ap.add_argument("--list", action="store_true", help="one line per image (to stderr)")
    ap.add_argument("--self-test", action="store_true", help="check the parser on a synthetic capture")
    args = ap.parse_args()
    if args.self_test:
        self_test()
        return
    if not args.pcap:
        ap.error("a capture file is needed")
    print(json.dumps(legs(args.pcap, args.peer, args.list)))


if __name__ == "__main__":
    main()
