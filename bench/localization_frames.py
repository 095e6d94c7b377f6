#!/usr/bin/env python3
"""The goal image from one frame against the per-pixel median of K frames of the static object.

For each case and each camera seed, runs `servograsp run` with `grasp.localization_frames = 1` and `= K`
and reads, per grasp mark, the localized s* minus the true one (`localization.goal_error_per_mark_px`) and
the recomputed s* after the approach's intrinsics (`approach_intrinsics.goal_error_per_mark_px`). Over the
seeds it splits the error into its bias (the mean over the seeds, the same view in every frame) and its
scatter (the RMS about that mean, what the frames' noise leaves), and prints beside the scatter ratio
K/1 the ratio the median predicts for the image noise, sqrt(pi / (2K - 2 + pi)), and the localization's
own predicted error (`localization.predicted_goal_error_px`, its covariance's, mean over the seeds).

    cargo build --release -p servograsp
    python3 bench/localization_frames.py [--bin target/release/servograsp] [--seeds 20] [--frames 9]
"""

import argparse
import math
import os
import tempfile

from servograsp_run import run_scenario

CASES = [
    ("default cell, cuboid", '[object]\nshape = "cuboid"\n'),
    ("default cell, box", '[object]\nshape = "box"\n'),
    ("default cell, cuboid 8x6x5 cm", '[object]\nshape = "cuboid"\nsize_m = [0.08, 0.06, 0.05]\n'),
    ("default cell, wedge", '[object]\nshape = "wedge"\n'),
]


def errors(binary, text, seed, frames, workdir):
    path = os.path.join(workdir, "s.toml")
    with open(path, "w") as f:
        f.write(f"[camera]\nseed = {seed}\n" + text + f"[grasp]\nlocalization_frames = {frames}\n")
    r, _, _ = run_scenario(binary, path, os.path.join(workdir, "out"))
    if r is None or not r.get("localization"):
        return None
    loc = r["localization"]
    a = r.get("approach_intrinsics") or {}
    return loc.get("goal_error_per_mark_px"), a.get("goal_error_per_mark_px"), loc.get("predicted_goal_error_px")


def split(samples):
    """(bias, scatter, total) RMS over the marks' coordinates of per-seed 4x2 errors."""
    n = len(samples)
    if n < 2:
        return None
    coords = [[s[j][c] for s in samples] for j in range(4) for c in range(2)]
    means = [sum(v) / n for v in coords]
    bias = math.sqrt(sum(m * m for m in means) / 4)
    scatter = math.sqrt(sum(sum((x - m) ** 2 for x in v) / (n - 1) for v, m in zip(coords, means)) / 4)
    total = math.sqrt(sum(sum(x * x for x in v) / n for v in coords) / 4)
    return bias, scatter, total


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/servograsp")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--frames", type=int, default=9)
    args = ap.parse_args()
    binary = os.path.abspath(args.bin)
    k = args.frames
    factor = math.sqrt(math.pi / (2 * k - 2 + math.pi))
    print(f"| case | s* | runs | 1 frame: bias / scatter / RMS px | {k} frames: bias / scatter / RMS px | "
          f"scatter ratio (median predicts {factor:.2f}) | predicted px, 1 / {k} frames |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        for name, text in CASES:
            runs = {1: [], k: []}
            for seed in range(1, args.seeds + 1):
                a, b = errors(binary, text, seed, 1, d), errors(binary, text, seed, k, d)
                if a and b and a[0] and b[0]:
                    runs[1].append(a)
                    runs[k].append(b)
            for label, idx in [("localized", 0), ("after the approach's K", 1)]:
                one = [r[idx] for r in runs[1] if r[idx]]
                many = [r[idx] for r in runs[k] if r[idx]]
                s1, sk = split(one), split(many)
                if not s1 or not sk:
                    continue
                pred = ""
                if idx == 0:
                    p1 = [r[2] for r in runs[1] if r[2] is not None]
                    pk = [r[2] for r in runs[k] if r[2] is not None]
                    if p1 and pk:
                        pred = f"{sum(p1) / len(p1):.3f} / {sum(pk) / len(pk):.3f}"
                print(f"| {name} | {label} | {len(one)} | {s1[0]:.3f} / {s1[1]:.3f} / {s1[2]:.3f} | "
                      f"{sk[0]:.3f} / {sk[1]:.3f} / {sk[2]:.3f} | {sk[1] / s1[1]:.2f} | {pred} |", flush=True)


if __name__ == "__main__":
    main()
