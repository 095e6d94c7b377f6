#!/usr/bin/env python3
"""`servograsp locate` on real camera frames: ViSP's `mbt/cube` sequence (Debian's `visp-images-data`, Inria,
GPL-2; fetched into a cache, never part of this repository): 218 640x480 frames from a hand-held camera of an
8.4 cm cube covered with a printed comic texture, on a white sheet on a cluttered office table.

Reference poses: `bench/visp_reference/cube_reference.csv`, ViSP's model-based tracker run frame to frame from
the sequence's own initial pose (`bench/visp_reference/track_cube.cpp`; the list of frames dropped from the
reference, with the reason, is `DROPPED` below, see `check`).

Per frame the guess is the reference pose turned by 10 deg about a random axis through the cube's centre and
moved 5 cm in a random direction, the focal lengths scaled by 1 +- 10% (random sign), the principal point at the
image centre (seeded by `--seed` and the frame number). Scored as docs/localization.md defines a correct
success, at 4 px from the reference: a frame is localized when `locate` exits 0 with >= 6 correspondences (`matches` plus
`line_matches`), every vertex match within 4 px of its vertex's reference image and the `camera_matrix` putting
every visible vertex within 4 px of it; an exit 0 off by more than 8 px anywhere is a wrong success. The cube's
model has 24 rotational symmetries (its texture is not in the model): the error is that of the symmetry that
fits best (any correct pose of a symmetric object may be returned).

    cargo build --release -p servograsp
    python3 bench/locate_real.py fetch                      # apt-get download + dpkg -x, no root
    python3 bench/locate_real.py run [--split dev|held-out|all|both] [--bin target/release/servograsp]
    python3 bench/locate_real.py check [--frames 0,60,120] # overlays of the reference to /tmp, gradient check
    python3 bench/locate_real.py peer --tracker /tmp/track_cube [--peer-camera guess|true] # ViSP's edge tracker
    python3 bench/locate_real.py diag [--split dev] [--frames 3,7] # failure classes, hypotheses within 4 px

Splits: `held-out` is every 4th frame (frame % 4 == 3), kept out of every tuning; `dev` the others.
Data: `--data DIR` (the `ViSP-images` directory) or the cache `$XDG_CACHE_HOME/servograsp/visp-images`
(default `~/.cache/servograsp/visp-images`). Exit 2 when the data or the binary is missing.
Pure Python 3 (no numpy), so it runs anywhere the `servograsp` binary does.
"""

import argparse
import json
import math
import os
import random
import re
import resource
import shutil
import struct
import subprocess
import sys
import tempfile
import zlib

HERE = os.path.dirname(os.path.abspath(__file__))
REFERENCE = os.path.join(HERE, "visp_reference", "cube_reference.csv")
# The sequence's camera (mbt/cube.xml; no distortion given).
FX, FY, CX, CY = 547.7367575, 542.0744058, 338.7036994, 234.5083345
WIDTH, HEIGHT = 640, 480
# Frames whose reference is doubtful (see `check` and docs/localization.md "Real frames"): frame -> reason.
_DRIFT = ("fewer than 70% of the reference's edge samples have the image's gradient peak within 2 px "
          "(`check`: 0.68-0.70, the sequence's other frames 0.72-0.91); the overlay shows the silhouette "
          "against the tube about 2 px outside the cube: the tracker drifts in the last frames")
DROPPED = {215: _DRIFT, 216: _DRIFT, 217: _DRIFT}


def cache_dir():
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "servograsp", "visp-images")


def data_root(cache):
    return os.path.join(cache, "usr", "share", "visp-images-data", "ViSP-images")


def fetch(cache):
    """The ViSP-images directory, downloaded (apt-get download, no root) and unpacked (dpkg -x) when missing."""
    root = data_root(cache)
    if os.path.exists(os.path.join(root, "mbt", "cube", "image0000.pgm")):
        return root
    for tool in ("apt-get", "dpkg"):
        if shutil.which(tool) is None:
            fail(f"cannot fetch the data: `{tool}` is not installed; download Debian's visp-images-data "
                 f"package by hand and pass --data DIR (its usr/share/visp-images-data/ViSP-images)")
    os.makedirs(cache, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run(["apt-get", "download", "visp-images-data"], cwd=tmp, capture_output=True, text=True)
        debs = [f for f in os.listdir(tmp) if f.endswith(".deb")]
        if r.returncode != 0 or not debs:
            fail("cannot fetch the data: `apt-get download visp-images-data` failed "
                 f"({r.stderr.strip().splitlines()[-1] if r.stderr.strip() else 'no package'}); the package is in "
                 "Debian/Ubuntu's main archive (check the apt sources), or pass --data DIR")
        subprocess.run(["dpkg", "-x", os.path.join(tmp, debs[0]), cache], check=True)
    if not os.path.exists(os.path.join(root, "mbt", "cube", "image0000.pgm")):
        fail(f"the unpacked package has no mbt/cube frames under {root}")
    return root


def fail(msg, code=2):
    print(f"locate_real: {msg}", file=sys.stderr)
    sys.exit(code)


# ---------- small linear algebra (3-vectors, 3x3 matrices as lists) ----------
def mat_vec(m, v):
    return [sum(m[i][k] * v[k] for k in range(3)) for i in range(3)]


def mat_mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def add(a, b):
    return [x + y for x, y in zip(a, b)]


def sub(a, b):
    return [x - y for x, y in zip(a, b)]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def rodrigues(w):
    """Rotation matrix of the rotation vector w (theta-u, rad)."""
    th = math.sqrt(dot(w, w))
    if th < 1e-12:
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    k = [x / th for x in w]
    c, s = math.cos(th), math.sin(th)
    kx = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]]
    kk = mat_mul(kx, kx)
    return [[(1.0 if i == j else 0.0) + s * kx[i][j] + (1 - c) * kk[i][j] for j in range(3)] for i in range(3)]


def random_unit(rng):
    while True:
        v = [rng.gauss(0.0, 1.0) for _ in range(3)]
        n = math.sqrt(dot(v, v))
        if n > 1e-6:
            return [x / n for x in v]


# ---------- model, reference, projection ----------
def load_cao(path):
    """Vertices (m) and faces of a ViSP .cao file holding only 3-D points and faces from points."""
    rows = []
    with open(path) as f:
        for line in f:
            line = line.split("#")[0].strip()
            if line:
                rows.append(line.split())
    assert rows[0] == ["V1"], f"{path}: not a ViSP CAO V1 file"
    n = int(rows[1][0])
    verts = [[float(x) for x in r[:3]] for r in rows[2:2 + n]]
    at = 2 + n
    n_lines = int(rows[at][0])
    at += 1 + n_lines
    n_face_lines = int(rows[at][0])
    at += 1 + n_face_lines
    n_faces = int(rows[at][0])
    faces = [[int(x) for x in r[1:1 + int(r[0])]] for r in rows[at + 1:at + 1 + n_faces]]
    return verts, oriented_outwards(verts, faces)


def oriented_outwards(verts, faces):
    """Faces listed counter-clockwise seen from outside (servograsp's model format); a convex solid."""
    centre = [sum(v[i] for v in verts) / len(verts) for i in range(3)]
    out = []
    for f in faces:
        p = [verts[i] for i in f]
        n = [0.0, 0.0, 0.0]
        for a, b in zip(p, p[1:] + p[:1]):
            n = add(n, cross(a, b))
        fc = [sum(q[i] for q in p) / len(p) for i in range(3)]
        out.append(f if dot(n, sub(fc, centre)) > 0 else list(reversed(f)))
    return out


def read_reference(path=REFERENCE):
    """frame -> (R, t, projection_error_deg) from the committed reference CSV ('#' lines are provenance)."""
    ref = {}
    with open(path) as f:
        lines = [ln for ln in f if not ln.startswith("#")]
    head = lines[0].strip().split(",")
    for ln in lines[1:]:
        row = dict(zip(head, ln.strip().split(",")))
        t = [float(row[k]) for k in ("tx", "ty", "tz")]
        w = [float(row[k]) for k in ("tux", "tuy", "tuz")]
        ref[int(row["frame"])] = (rodrigues(w), t, float(row["projection_error_deg"]))
    return ref


def project(k, r, t, p):
    fx, fy, cx, cy = k
    x = add(mat_vec(r, p), t)
    return [fx * x[0] / x[2] + cx, fy * x[1] / x[2] + cy]


def visible_faces(verts, faces, r, t):
    vis = []
    for f in faces:
        p = [add(mat_vec(r, verts[i]), t) for i in f]
        n = cross(sub(p[1], p[0]), sub(p[2], p[0]))
        if dot(n, p[0]) < 0:
            vis.append(f)
    return vis


def visible_vertices(verts, faces, r, t):
    return sorted({i for f in visible_faces(verts, faces, r, t) for i in f})


def visible_edges(verts, faces, r, t):
    edges = set()
    for f in visible_faces(verts, faces, r, t):
        for a, b in zip(f, f[1:] + f[:1]):
            edges.add((min(a, b), max(a, b)))
    return sorted(edges)


def guess_for(frame, seed, r, t, verts):
    """The rough guess of a frame: intrinsics and camera_T_object (4x4), seeded by (seed, frame)."""
    rng = random.Random(seed * 100003 + frame)
    axis = random_unit(rng)
    q = rodrigues([math.radians(10.0) * a for a in axis])
    shift = [0.05 * d for d in random_unit(rng)]
    scale = 1.0 + (0.1 if rng.random() < 0.5 else -0.1)
    centre = [sum(v[i] for v in verts) / len(verts) for i in range(3)]
    c_cam = add(mat_vec(r, centre), t)
    rg = mat_mul(q, r)
    tg = add(add(mat_vec(q, sub(t, c_cam)), c_cam), shift)
    k = {"fx": FX * scale, "fy": FY * scale, "cx": (WIDTH - 1) / 2.0, "cy": (HEIGHT - 1) / 2.0}
    pose = [rg[0] + [tg[0]], rg[1] + [tg[1]], rg[2] + [tg[2]], [0.0, 0.0, 0.0, 1.0]]
    return k, pose


# ---------- images (PGM in, PNG out) ----------
def read_pgm(path):
    with open(path, "rb") as f:
        data = f.read()
    tokens, at = [], 0
    while len(tokens) < 4:
        m = re.compile(rb"\s*(#[^\n]*\n\s*)*(\S+)").match(data, at)
        tokens.append(m.group(2))
        at = m.end()
    assert tokens[0] == b"P5" and int(tokens[3]) < 256, f"{path}: not an 8-bit binary PGM"
    w, h = int(tokens[1]), int(tokens[2])
    return w, h, data[at + 1:at + 1 + w * h]


def write_png(path, w, h, rgb):
    raw = b"".join(b"\x00" + bytes(rgb[y * w * 3:(y + 1) * w * 3]) for y in range(h))

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def draw_line(rgb, w, h, a, b, colour):
    n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1]))) + 1
    for s in range(n + 1):
        u = a[0] + (b[0] - a[0]) * s / n
        v = a[1] + (b[1] - a[1]) * s / n
        x, y = int(round(u)), int(round(v))
        if 0 <= x < w and 0 <= y < h:
            rgb[(y * w + x) * 3:(y * w + x) * 3 + 3] = bytes(colour)


def gradient_offsets(w, h, pix, a, b, reach=6):
    """Along the image segment a-b, every 2 px: the signed offset (px) along the normal, within +-reach, of the
    largest Sobel gradient component across the segment, and that component's magnitude (gray levels/px)."""
    d = sub(b, a)
    length = math.hypot(d[0], d[1])
    if length < 10:
        return []
    tx, ty = d[0] / length, d[1] / length
    nx, ny = -ty, tx
    out = []
    for s in range(4, int(length) - 4, 2):
        best = (0.0, 0)
        for o in range(-reach, reach + 1):
            x = int(round(a[0] + tx * s + nx * o))
            y = int(round(a[1] + ty * s + ny * o))
            if not (1 <= x < w - 1 and 1 <= y < h - 1):
                continue
            g = lambda i, j: pix[(y + j) * w + x + i]  # noqa: E731
            gx = (g(1, -1) + 2 * g(1, 0) + g(1, 1) - g(-1, -1) - 2 * g(-1, 0) - g(-1, 1)) / 8.0
            gy = (g(-1, 1) + 2 * g(0, 1) + g(1, 1) - g(-1, -1) - 2 * g(0, -1) - g(1, -1)) / 8.0
            across = abs(gx * nx + gy * ny)
            if across > best[0]:
                best = (across, o)
        out.append((best[1], best[0]))
    return out


def rotation_vector(r):
    """theta-u (rad) of a rotation matrix (away from theta = pi, which the guesses never reach)."""
    c = max(-1.0, min(1.0, (r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0))
    th = math.acos(c)
    v = [r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]]
    if th < 1e-9:
        return [x / 2.0 for x in v]
    return [x * th / (2.0 * math.sin(th)) for x in v]


# ---------- subcommands ----------
def frames_of(split, ref):
    frames = sorted(f for f in ref if f not in DROPPED)
    if split == "dev":
        return [f for f in frames if f % 4 != 3]
    if split == "held-out":
        return [f for f in frames if f % 4 == 3]
    return frames


def cmd_check(args, root):
    """The reference against the image: gradient peaks along each visible edge's normal, overlays to /tmp."""
    verts, faces = load_cao(os.path.join(root, "mbt", "cube.cao"))
    ref = read_reference()
    k = (FX, FY, CX, CY)
    show = {int(x) for x in args.frames.split(",")} if args.frames else set()
    print("frame,projection_error_deg,samples,within_1px,within_2px,median_abs_offset_px,weakest_edge_within_2px")
    for frame in sorted(ref):
        r, t, perr = ref[frame]
        w, h, pix = read_pgm(os.path.join(root, "mbt", "cube", f"image{frame:04d}.pgm"))
        offs, worst = [], 1.0
        for a, b in visible_edges(verts, faces, r, t):
            o = gradient_offsets(w, h, pix, project(k, r, t, verts[a]), project(k, r, t, verts[b]))
            if o:
                offs += o
                worst = min(worst, sum(abs(x) <= 2 for x, _ in o) / len(o))
        ab = sorted(abs(x) for x, _ in offs)
        n = max(1, len(ab))
        print(f"{frame},{perr:.2f},{len(ab)},{sum(x <= 1 for x in ab) / n:.3f},{sum(x <= 2 for x in ab) / n:.3f},"
              f"{ab[len(ab) // 2] if ab else float('nan')},{worst:.3f}")
        if frame in show:
            rgb = bytearray(b"".join(bytes((p, p, p)) for p in pix))
            for a, b in visible_edges(verts, faces, r, t):
                draw_line(rgb, w, h, project(k, r, t, verts[a]), project(k, r, t, verts[b]), (255, 0, 0))
            out = os.path.join(args.out, f"reference_{frame:04d}.png")
            write_png(out, w, h, rgb)
            print(f"# wrote {out}", file=sys.stderr)


def symmetries(verts):
    """The vertex permutations of the model's rotational symmetries about its centre (the 24 of a cube): the
    model alone cannot tell these poses apart, so any of them is a correct localization."""
    centre = [sum(v[i] for v in verts) / len(verts) for i in range(3)]
    perms = []
    for cols in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
        for signs in ((a, b, c) for a in (1, -1) for b in (1, -1) for c in (1, -1)):
            m = [[signs[i] if j == cols[i] else 0 for j in range(3)] for i in range(3)]
            if abs(dot(m[0], cross(m[1], m[2])) - 1) > 1e-9:
                continue
            perm = []
            for v in verts:
                q = add(mat_vec(m, sub(v, centre)), centre)
                near = [j for j, w in enumerate(verts) if math.dist(q, w) < 1e-6]
                perm.append(near[0] if near else None)
            if None not in perm:
                perms.append(perm)
    return perms


def score(out, verts, faces, r, t, perms):
    """(max error px over the vertex matches and the visible vertices through camera_matrix, for the model
    symmetry that fits best; correspondences)."""
    k = (FX, FY, CX, CY)
    m = out["camera_matrix"]
    ref = [project(k, r, t, v) for v in verts]
    best = float("inf")
    for perm in perms:
        errs = [math.hypot(uv[0] - ref[perm[v]][0], uv[1] - ref[perm[v]][1]) for v, uv in out["matches"]]
        for v in range(len(verts)):
            if perm[v] not in set(visible_vertices(verts, faces, r, t)):
                continue
            q = [sum(m[i][j] * (verts[v] + [1.0])[j] for j in range(4)) for i in range(3)]
            p = ref[perm[v]]
            errs.append(math.hypot(q[0] / q[2] - p[0], q[1] / q[2] - p[1]) if q[2] > 0 else float("inf"))
        best = min(best, max(errs))
    return best, len(out["matches"]) + len(out.get("line_matches", []))


def reason_class(stderr):
    line = stderr.strip().splitlines()[-1] if stderr.strip() else "no message"
    line = re.sub(r"\(best[^)]*\)?.*", "(best ...)", line)
    return re.sub(r"\d+(\.\d+)?", "#", line)


def quantile(v, q):
    v = sorted(v)
    return v[int(round((len(v) - 1) * q))] if v else float("nan")


def cmd_run(args, root):
    verts, faces = load_cao(os.path.join(root, "mbt", "cube.cao"))
    ref = read_reference()
    if not os.path.exists(args.bin):
        fail(f"no binary at {args.bin}: run `cargo build --release -p servograsp` or pass --bin")
    splits = ["dev", "held-out"] if args.split == "both" else [args.split]
    with tempfile.TemporaryDirectory() as tmp:
        model = os.path.join(tmp, "cube.json")
        with open(model, "w") as f:
            json.dump({"vertices": verts, "faces": faces}, f)
        for split in splits:
            summarize(split, [run_frame(args, root, tmp, model, verts, faces, ref, fr)
                              for fr in frames_of(split, ref)])


def run_frame(args, root, tmp, model, verts, faces, ref, frame):
    r, t, _ = ref[frame]
    k, pose = guess_for(frame, args.seed, r, t, verts)
    guess = os.path.join(tmp, "guess.json")
    with open(guess, "w") as f:
        json.dump({"intrinsics": k, "camera_T_object": pose}, f)
    image = os.path.join(root, "mbt", "cube", f"image{frame:04d}.pgm")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run([args.bin, "locate", "--image", image, "--model", model, "--camera-guess", guess],
                       capture_output=True, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    rg, tg = [row[:3] for row in pose[:3]], [row[3] for row in pose[:3]]
    kg = (k["fx"], k["fy"], k["cx"], k["cy"])
    start = max(math.dist(project(kg, rg, tg, verts[i]), project((FX, FY, CX, CY), r, t, verts[i]))
                for i in visible_vertices(verts, faces, r, t))
    res = {"frame": frame, "rc": p.returncode, "cpu": cpu, "start": start}
    if p.returncode == 0:
        out = json.loads(p.stdout)
        res["err"], res["n"] = score(out, verts, faces, r, t, symmetries(verts))
        res["residual_test"] = out.get("residual_test")
    else:
        res["reason"] = reason_class(p.stderr)
    if args.verbose:
        detail = f"err {res['err']:.2f} px, {res['n']} corr" if p.returncode == 0 else p.stderr.strip()
        rt = res.get("residual_test")
        if rt:
            detail += (f", residual test F({rt['vertex_dof']}, {rt['line_dof']}) {rt['statistic']:.2f} "
                       f"p {rt['p_value']:.2e}")
        print(f"frame {frame}: exit {p.returncode}, {detail}, {cpu * 1e3:.0f} ms CPU", flush=True)
    return res


def summarize(split, results):
    n = len(results)
    ok = [r for r in results if r["rc"] == 0 and r["n"] >= 6 and r["err"] <= 4.0]
    off = [r for r in results if r["rc"] == 0 and r not in ok and r["err"] <= 8.0]
    wrong = [r for r in results if r["rc"] == 0 and r["err"] > 8.0]
    other = [r for r in results if r["rc"] not in (0, 3)]
    print(f"## split {split}: {n} frames; the guess puts the visible vertices up to "
          f"{quantile([r['start'] for r in results], 0.5):.0f} px (median; max {max(r['start'] for r in results):.0f}) "
          f"from their reference images")
    print(f"localized (exit 0, >= 6 correspondences, within 4 px): {len(ok)} of {n} ({100.0 * len(ok) / max(n, 1):.1f}%)")
    print(f"exit 0 but missing the 4 px / 6-correspondence definition (within 8 px): {len(off)} "
          f"{[(r['frame'], round(r['err'], 2), r['n']) for r in off]}")
    print(f"wrong successes (exit 0, off by more than 8 px): {len(wrong)} "
          f"{[(r['frame'], round(r['err'], 1)) for r in wrong]}")
    if other:
        print(f"unexpected exit codes: {[(r['frame'], r['rc']) for r in other]}")
    reasons = {}
    for r in results:
        if r["rc"] == 3:
            reasons.setdefault(r["reason"], []).append(r["frame"])
    for why, frs in sorted(reasons.items(), key=lambda kv: -len(kv[1])):
        print(f"  exit 3 x{len(frs)}: {why}  frames {frs[:12]}{' ...' if len(frs) > 12 else ''}")
    errs = [r["err"] for r in ok]
    if errs:
        print(f"error of the localized frames: median {quantile(errs, 0.5):.2f} px, max {max(errs):.2f} px")
    cpu = [r["cpu"] * 1e3 for r in results]
    print(f"CPU per `servograsp locate` process (image load included): median {quantile(cpu, 0.5):.0f} ms, "
          f"p90 {quantile(cpu, 0.9):.0f} ms, max {max(cpu):.0f} ms")


def cmd_peer(args, root):
    """ViSP's edge tracker on each frame alone, started from the same guess, `--iters` tracking passes."""
    verts, faces = load_cao(os.path.join(root, "mbt", "cube.cao"))
    ref = read_reference()
    with tempfile.TemporaryDirectory() as tmp:
        gpath, opath = os.path.join(tmp, "guesses.csv"), os.path.join(tmp, "peer.csv")
        with open(gpath, "w") as f:
            f.write("frame,fx,fy,cx,cy,tx,ty,tz,tux,tuy,tuz\n")
            for fr in frames_of("all", ref):
                r, t, _ = ref[fr]
                k, pose = guess_for(fr, args.seed, r, t, verts)
                w = rotation_vector([row[:3] for row in pose[:3]])
                if args.peer_camera == "true":
                    k = {"fx": FX, "fy": FY, "cx": CX, "cy": CY}
                vals = [k["fx"], k["fy"], k["cx"], k["cy"]] + [row[3] for row in pose[:3]] + w
                f.write(f"{fr}," + ",".join(f"{x:.9f}" for x in vals) + "\n")
        p = subprocess.run([args.tracker, "peer", root, gpath, str(args.iters), opath], capture_output=True, text=True)
        if p.returncode != 0:
            fail(f"the ViSP tracker failed: {p.stderr.strip()}")
        with open(opath) as f:
            rows = [ln.strip().split(",") for ln in f][1:]
        guesses = {}
        with open(gpath) as f:
            for ln in list(f)[1:]:
                v = [float(x) for x in ln.split(",")]
                guesses[int(v[0])] = v[1:5]
    for split in ("dev", "held-out"):
        keep = set(frames_of(split, ref))
        errs, cpu = [], []
        for row in rows:
            fr = int(row[0])
            if fr not in keep:
                continue
            v = [float(x) for x in row[1:]]
            rp, tp = rodrigues(v[3:6]), v[0:3]
            r, t, _ = ref[fr]
            e = max(math.hypot(*sub(project(guesses[fr], rp, tp, verts[i]), project((FX, FY, CX, CY), r, t, verts[i])))
                    for i in visible_vertices(verts, faces, r, t))  # started from the guess: no symmetry swap
            errs.append(e)
            cpu.append(v[7] * 1e3)
        n = max(1, len(errs))
        print(f"## ViSP edge tracker from the guess ({args.iters} passes on the one image, {args.peer_camera} "
              f"camera), split {split}: "
              f"{len(errs)} frames; within 4 px {sum(e <= 4 for e in errs)} ({100.0 * sum(e <= 4 for e in errs) / n:.1f}%), "
              f"within 8 px {sum(e <= 8 for e in errs)}, median {quantile(errs, 0.5):.1f} px; "
              f"CPU median {quantile(cpu, 0.5):.1f} ms")


def cmd_diag(args, root):
    """Failure classes: a manifest for the `locate_real` example of servograsp-vision, then runs it."""
    verts, faces = load_cao(os.path.join(root, "mbt", "cube.cao"))
    ref = read_reference()
    frames = []
    only = {int(f) for f in args.frames.split(",") if f}
    for fr in frames_of(args.split if args.split != "both" else "dev", ref):
        if only and fr not in only:
            continue
        r, t, _ = ref[fr]
        k, pose = guess_for(fr, args.seed, r, t, verts)
        vis = set(visible_vertices(verts, faces, r, t))
        frames.append({"frame": fr, "image": os.path.join(root, "mbt", "cube", f"image{fr:04d}.pgm"),
                       "intrinsics": k, "camera_T_object": pose,
                       "reference_px": [project((FX, FY, CX, CY), r, t, v) for v in verts],
                       "visible": [i in vis for i in range(len(verts))]})
    with tempfile.TemporaryDirectory() as tmp:
        manifest = os.path.join(tmp, "manifest.json")
        with open(manifest, "w") as f:
            json.dump({"model": {"vertices": verts, "faces": faces}, "frames": frames}, f)
        subprocess.run(["cargo", "run", "-q", "--release", "-p", "servograsp-vision", "--example", "locate_real",
                        "--", manifest], check=True, cwd=os.path.join(HERE, ".."))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("command", choices=["fetch", "check", "run", "peer", "diag"])
    ap.add_argument("--data", help="the ViSP-images directory (default: fetched into the cache)")
    ap.add_argument("--bin", default=os.path.join(HERE, "..", "target", "release", "servograsp"))
    ap.add_argument("--split", default="both", choices=["dev", "held-out", "all", "both"])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--frames", default="", help="check: frames to overlay; diag: frames to diagnose (comma-separated, within the split)")
    ap.add_argument("--out", default="/tmp", help="check: directory of the overlays")
    ap.add_argument("--tracker", default="/tmp/track_cube", help="peer: the built bench/visp_reference program")
    ap.add_argument("--iters", type=int, default=10, help="peer: tracking passes on each frame")
    ap.add_argument("--peer-camera", default="guess", choices=["guess", "true"],
                    help="peer: the guess's intrinsics (as servograsp gets them) or the sequence's calibrated ones")
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args(argv)
    root = args.data or fetch(cache_dir())
    if not os.path.exists(os.path.join(root, "mbt", "cube", "image0000.pgm")):
        fail(f"no mbt/cube/image0000.pgm under {root}: pass the ViSP-images directory as --data")
    if args.command == "fetch":
        print(root)
    else:
        {"check": cmd_check, "run": cmd_run, "peer": cmd_peer, "diag": cmd_diag}[args.command](args, root)


if __name__ == "__main__":
    main()
