#!/usr/bin/env python3
"""Independent test images of the gripper's marker plate: single frames and sequences with ground truth.

    python3 bench/imagegen/plates.py --out crates/vision/tests/data/marks            # the committed fixtures
    python3 bench/imagegen/plates.py --out /tmp/plates --full                        # the full sets
    python3 bench/imagegen/plates.py --check                                          # ground-truth self-check

Ground truth: for each printed disk, the centre of its image ellipse (the conic H^-T C H^-1 of the disk's
circle C under the plate's homography H), averaged over the sub-exposure poses when the frame is motion
blurred. This is the centre of symmetry of the imaged mark, the point a moments-based detector measures; it is
NOT the projection of the disk's 3-D centre (which lies up to a few hundredths of a pixel away at these
views). `--check` verifies it against the gray-level moments of noise-free renders.

Sets: every case is in the tuning set ("tune") or the held-out set ("held"), by seed; report them apart.
"""

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import plate_render as pr  # noqa: E402
import plate_scene as ps  # noqa: E402

MAX_VIEW_DEG = 75.0


def random_single_pose(rng):
    """A plate pose with the whole plate in view, every mark's viewing angle <= 75 deg and its minor
    semi-axis >= 1.6 px."""
    while True:
        z = rng.uniform(0.38, 1.0)
        u, v = rng.uniform(120, 520), rng.uniform(100, 380)
        centre = np.array([(u - pr.CX) * z / pr.FOCAL, (v - pr.CY) * z / pr.FOCAL, z])
        tilt = np.radians(MAX_VIEW_DEG) * np.sqrt(rng.uniform(0, 1))
        r, t = pr.plate_pose(centre, tilt, rng.uniform(0, 2 * np.pi), rng.uniform(0, 2 * np.pi))
        if pose_ok(r, t):
            return r, t


def pose_ok(r, t):
    info = ps.mark_info(r, t)
    corners = pr.project(pr.homography(r, t), np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * pr.PLATE_HALF)
    in_view = (corners[:, 0].min() > 2 and corners[:, 0].max() < pr.WIDTH - 3 and corners[:, 1].min() > 2
               and corners[:, 1].max() < pr.HEIGHT - 3)
    return in_view and all(ang <= MAX_VIEW_DEG + 0.5 and b >= 1.6 for a, b, ang, _ in info)


def trajectory(rng):
    """A smooth plate motion, as a function of time in [0, 1]: Lissajous in the image, depth, tilt swinging
    up to 75 deg and back, turning about its normal."""
    z0, zA = rng.uniform(0.5, 0.65), rng.uniform(0.05, 0.12)
    ua, va = rng.uniform(120, 170), rng.uniform(70, 110)
    w = rng.uniform(1.5, 2.5, 3) * 2 * np.pi
    ph = rng.uniform(0, 2 * np.pi, 3)
    spin0, spin_rate = rng.uniform(0, 2 * np.pi), rng.uniform(-2.5, 2.5)
    dir0, dir_rate = rng.uniform(0, 2 * np.pi), rng.uniform(-1.5, 1.5)
    tilt_max = np.radians(rng.uniform(66.0, 72.0))  # the off-axis view adds up to 3 deg

    def pose(s):
        z = z0 + zA * np.sin(w[2] * s + ph[2])
        u = pr.CX + ua * np.sin(w[0] * s + ph[0])
        v = pr.CY + va * np.sin(w[1] * s + ph[1])
        centre = np.array([(u - pr.CX) * z / pr.FOCAL, (v - pr.CY) * z / pr.FOCAL, z])
        tilt = tilt_max * 0.5 * (1 - np.cos(2 * np.pi * 1.5 * s))
        return pr.plate_pose(centre, tilt, dir0 + dir_rate * s, spin0 + spin_rate * s)

    return pose


def frame_params(rng):
    return {
        "photo": ps.PHOTOS[rng.integers(len(ps.PHOTOS))],
        "blobs": int(rng.integers(3, 16)),
        "big_disk": bool(rng.uniform() < 0.7),
        "highlights": int(rng.integers(2, 9)),
        "light": float(rng.uniform(0.0, 1.0)),
        "noise": float(rng.uniform(1.0, 6.0)),
        "quality": int(rng.integers(70, 96)),
    }


def background(p, rng, near):
    bg = ps.photo(p["photo"], rng)
    ps.clutter(bg, rng, p["blobs"], p["big_disk"], near)
    ps.highlights(bg, rng, p["highlights"], None)
    return bg


def occluded(centres, axes, poly):
    """Whether each mark's ellipse (bounding circle + 2 px) meets the occluder polygon."""
    if poly is None:
        return [False] * len(centres)
    import cv2
    mask = np.zeros((pr.HEIGHT, pr.WIDTH), np.uint8)
    cv2.fillPoly(mask, [np.round(np.asarray(poly)).astype(np.int32)], 1)
    out = []
    for c, a in zip(centres, axes):
        m = np.zeros_like(mask)
        cv2.circle(m, (int(round(c[0])), int(round(c[1]))), int(np.ceil(a + 2)), 1, -1)
        out.append(bool((m & mask).any()))
    return out


def write_frame(out_dir, rel, img_bytes, entries, entry):
    path = os.path.join(out_dir, rel)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as f:
        f.write(img_bytes)
    entries.append(entry)


def entry_for(rel, set_name, seq, index, centres, info, hidden, p):
    return {
        "file": rel, "set": set_name, "sequence": seq, "index": index,
        "marks": [[round(float(c[0]), 5), round(float(c[1]), 5)] for c in centres],
        "visible": [bool(i[3] and not h) for i, h in zip(info, hidden)],
        "semi_axes_px": [[round(float(i[0]), 3), round(float(i[1]), 3)] for i in info],
        "view_angle_deg": [round(float(i[2]), 2) for i in info],
        "params": p,
    }


def singles(out_dir, set_name, seed, count, entries, prefix=None):
    rng = np.random.default_rng(seed)
    for k in range(count):
        r, t = random_single_pose(rng)
        p = frame_params(rng)
        near = pr.project(pr.homography(r, t), np.zeros((1, 2)))
        bg = background(p, rng, near)
        # Highlights on the plate too (drawn after the plate, as a specular reflection would be).
        img, centres = ps.expose([(r, t)], ps.lighting(rng, p["light"]), bg, None, 0)
        ps.highlights(img, rng, 2, pr.project(pr.homography(r, t), pr.MARKS * 1.6))
        data, ext = ps.degrade(img, rng, p["noise"], p["quality"])
        rel = f"singles/{prefix or set_name}_{k:03d}.{ext}"
        info = ps.mark_info(r, t)
        write_frame(out_dir, rel, data, entries, entry_for(rel, set_name, None, k, centres, info, [False] * 4, p))


def sequence(out_dir, name, set_name, seed, frames, occlude, entries, centred):
    """A sequence whose fastest mark moves about 15 px a frame; with `occlude`, a dark finger covers mark 2
    (index 1) for 6 frames. With `centred`, the frames are centred on the most oblique view (75 deg at most),
    else they start face-on."""
    rng = np.random.default_rng(seed)
    pose = trajectory(rng)
    # Time step such that the fastest mark moves 15 px per frame at most.
    ss = np.linspace(0, 1, 2001)
    pts = np.array([pr.project(pr.homography(*pose(s)), pr.MARKS) for s in ss])
    speed = np.linalg.norm(np.diff(pts, axis=0), axis=2).max(axis=1) / (ss[1] - ss[0])
    dt = 14.8 / speed.max()
    start = (1.0 / 3.0 - 0.5 * frames * dt) if centred else 0.0
    p0 = frame_params(rng)
    bg = background(p0, rng, [])
    gain = ps.lighting(rng, p0["light"])
    occ_frames = range(frames // 3, frames // 3 + 6) if occlude else range(0)
    for k in range(frames):
        s = start + k * dt
        subs = [pose(s + dt * 0.4 * (j / 4 - 0.5)) for j in range(5)]
        r, t = subs[2]
        poly = None
        if k in occ_frames:
            c = pr.project(pr.homography(r, t), pr.MARKS[1:2])[0]
            d = np.array([1.0, 0.35])
            d /= np.linalg.norm(d)
            n = np.array([-d[1], d[0]])
            poly = [c - 200 * d - 14 * n, c + 30 * d - 14 * n, c + 30 * d + 14 * n, c - 200 * d + 14 * n]
        img, centres = ps.expose(subs, gain, bg, poly, 80)
        p = dict(p0, noise=float(rng.uniform(1.0, 6.0)))
        data, ext = ps.degrade(img, rng, p["noise"], p["quality"])
        rel = f"{name}/f{k:03d}.{ext}"
        info = ps.mark_info(r, t)
        hidden = occluded(centres, [i[0] for i in info], poly)
        write_frame(out_dir, rel, data, entries, entry_for(rel, set_name, name, k, centres, info, hidden, p))


def check():
    """Ground truth against the gray-level moments of noise-free single-pose renders (dark plate only)."""
    rng = np.random.default_rng(99)
    worst = 0.0
    for _ in range(20):
        r, t = random_single_pose(rng)
        h = pr.homography(r, t)
        layer, _ = pr.render_plate(h)
        img = layer * 255.0 - pr.PLATE_GRAY * 255.0
        vv, uu = np.mgrid[0:pr.HEIGHT, 0:pr.WIDTH]
        for m in pr.MARKS:
            c = pr.ellipse_centre(h, m, pr.MARK_R)
            a, _ = pr.ellipse_axes(h, m, pr.MARK_R)
            # Window: points of the plate within 1.6 mark radii of the disk's centre (no other disk there).
            inv = np.linalg.inv(h)
            q = inv @ np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)])
            q = (q[:2] / q[2]).T.reshape(pr.HEIGHT, pr.WIDTH, 2)
            win = (np.hypot(q[..., 0] - m[0], q[..., 1] - m[1]) < 1.6 * pr.MARK_R).astype(float)
            w = img * win
            mc = np.array([(w * uu).sum() / w.sum(), (w * vv).sum() / w.sum()])
            worst = max(worst, float(np.linalg.norm(mc - c)))
    print(f"moments of noise-free renders vs image-ellipse centres: max {worst:.4f} px over 80 marks")
    return worst


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", help="output directory")
    ap.add_argument("--full", action="store_true", help="the full sets (not committed) instead of the fixtures")
    ap.add_argument("--check", action="store_true", help="verify the ground truth against image moments")
    ap.add_argument("--extra-tune", type=int, default=0, metavar="N",
                    help="write only N further tuning singles (`singles/tune_x*`, seed 5000, set tune): more frames to "
                         "tune on, never the held-out ones")
    a = ap.parse_args()
    if a.check:
        sys.exit(0 if check() < 0.01 else 1)
    if not a.out:
        ap.error("--out is required")
    entries = []
    if a.full:
        n_single, n_seq, seq_len = 100, 3, 120
    else:
        n_single, n_seq, seq_len = 6, 1, 16
    centred = not a.full
    if a.extra_tune:
        n_single, n_seq = 0, 0
        singles(a.out, "tune", 5000, a.extra_tune, entries, prefix="tune_x")
    singles(a.out, "tune", 1000, n_single, entries)
    singles(a.out, "held", 2000, n_single, entries)
    for i in range(n_seq):
        sequence(a.out, f"tune_seq{i}", "tune", 3000 + i, seq_len, i % 2 == 1, entries, centred)
        sequence(a.out, f"held_seq{i}", "held", 4000 + i, seq_len, i % 2 == 0, entries, centred)
    truth = {
        "generator": "bench/imagegen/plates.py" + (" --full" if a.full else "")
                     + (f" --extra-tune {a.extra_tune}" if a.extra_tune else ""),
        "truth": "centre of the image ellipse of each printed disk (conic H^-T C H^-1), mean over the "
                 "sub-exposure poses; not the projection of the disk's centre",
        "pixel_convention": "the centre of pixel (u, v) is at (u, v)",
        "intrinsics": {"fx": pr.FOCAL, "fy": pr.FOCAL, "cx": pr.CX, "cy": pr.CY},
        "plate": {"marks_m": pr.MARKS.tolist(), "mark_radius_m": pr.MARK_R, "big_disk_radius_m": pr.BIG_R,
                  "half_side_m": pr.PLATE_HALF},
        "frames": entries,
    }
    with open(os.path.join(a.out, "truth.json"), "w") as f:
        json.dump(truth, f, indent=1)
    print(f"{len(entries)} frames in {a.out}")


if __name__ == "__main__":
    main()
