#!/usr/bin/env python3
"""Grasp error with the goal from the localization, without and with the intrinsics from the approach.

Runs `servograsp run --scenario FILE --out DIR` on the built-in shapes, cuboids of 3-8 cm and the other cells
of docs/localization.md (a 1280x960 camera at 1400 px; an intrinsics guess 20 % short in focal length and
10 px off in principal point), each with `grasp.intrinsics_from_approach` off ("before") and on (the
default, "after"), and prints one markdown row per case: lateral / depth / rotation error, robot time, wall
time, collisions, the approach's K error, and the recomputed goal image's error against its covariance (the
mean over the marks of `e_j^T S_j^-1 e_j`, 2 when the covariance explains the error, far above when a bias
the covariance does not hold dominates).

    cargo build --release -p servograsp
    python3 bench/approach_intrinsics.py [--bin target/release/servograsp] [--seeds 1] [--localization-frames K]
"""

import argparse
import math
import os
import tempfile

from servograsp_run import last_error_line, run_scenario

SHAPES = ["cuboid", "box", "l-block", "wedge", "house", "u-block"]
CUBOIDS = [[0.03, 0.03, 0.03], [0.05, 0.035, 0.045], [0.06, 0.04, 0.05], [0.08, 0.06, 0.05]]
BIG_CAMERA = "[camera.intrinsics]\nfx = 1400.0\nfy = 1400.0\ncx = 639.5\ncy = 479.5\nwidth = 1280\nheight = 960\n"
GUESS = "[camera]\nfocal_error = -0.2\nprincipal_point_error_px = [10.0, -10.0]\n"


def cases():
    for s in SHAPES:
        yield f"default cell, {s}", f'[object]\nshape = "{s}"\n'
    for c in CUBOIDS:
        name = "x".join(f"{100 * v:g}" for v in c)
        yield f"default cell, cuboid {name} cm", f'[object]\nshape = "cuboid"\nsize_m = {c}\n'
    for s in ["cuboid", "box", "wedge"]:
        yield f"1280x960 at 1400 px, {s}", BIG_CAMERA + f'[object]\nshape = "{s}"\n'
    for s in ["cuboid", "box", "wedge"]:
        yield f"guess -20 % / 10 px, {s}", GUESS + f'[object]\nshape = "{s}"\n'


def run(binary, text, seed, on, workdir, frames=None):
    path = os.path.join(workdir, "s.toml")
    seed_text = f"seed = {seed}\n"
    # The camera table may already be open: append the seed to it, or open it.
    if "[camera]\n" in text:
        text = text.replace("[camera]\n", "[camera]\n" + seed_text, 1)
    else:
        text = "[camera]\n" + seed_text + text
    text += f"[grasp]\nintrinsics_from_approach = {'true' if on else 'false'}\n"
    if frames is not None:
        text += f"localization_frames = {frames}\n"
    with open(path, "w") as f:
        f.write(text)
    r, p, wall = run_scenario(binary, path, os.path.join(workdir, "out"))
    if r is None:
        return {"failed": last_error_line(p, f"exit {p.returncode}")}
    g = r["grasp_error"]
    lateral = math.sqrt(max(g["translation_mm"] ** 2 - g["depth_mm"] ** 2, 0.0))
    a = r.get("approach_intrinsics") or {}
    return {
        "converged": r["converged"],
        "lateral": lateral,
        "depth": g["depth_mm"],
        "rotation": g["rotation_deg"],
        "robot": r["robot_time_s"],
        "wall": wall,
        "collisions": r["collisions"],
        "goal": r["goal_error_px"],
        "goal_after": a.get("goal_error_px"),
        "goal_predicted": a.get("predicted_goal_error_px"),
        "applied": a.get("applied"),
        "k_error": a.get("intrinsics_error_px"),
        "reason": a.get("reason"),
        "nees": nees(a.get("goal_error_per_mark_px"), a.get("goal_covariance_px2")),
    }


def nees(errors, covariances):
    """Mean over the marks of e^T S^-1 e (2x2 blocks); None without them."""
    if not errors or not covariances:
        return None
    total = 0.0
    for (u, v), ((a, b), (c, d)) in zip(errors, covariances):
        det = a * d - b * c
        if det <= 0.0:
            return None
        total += (d * u * u - (b + c) * u * v + a * v * v) / det
    return total / len(errors)


def fmt(r):
    if "failed" in r:
        return f"failed: {r['failed'][:60]}"
    c = "" if r["converged"] else " (not converged)"
    return (f"{r['lateral']:.2f} / {r['depth']:.2f} / {r['rotation']:.3f}, {r['robot']:.2f} s, "
            f"{r['wall']:.1f} s, {r['collisions']}{c}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/servograsp")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--localization-frames", type=int, default=None,
                    help="grasp.localization_frames of every run (default: the scenario default)")
    args = ap.parse_args()
    binary = os.path.abspath(args.bin)
    print("| case | seed | before: lateral / depth mm / rotation deg, robot s, wall s, collisions | after | "
          "goal px before / after (predicted after) | K error fx, cx px |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        for name, text in cases():
            for seed in range(1, args.seeds + 1):
                before = run(binary, text, seed, False, d, args.localization_frames)
                after = run(binary, text, seed, True, d, args.localization_frames)
                goal = (f"{after['goal']:.2f} / {after['goal_after']:.2f}"
                        if "failed" not in after and after["goal_after"] is not None else "")
                if goal and after.get("goal_predicted") is not None:
                    goal += f" (predicted {after['goal_predicted']:.2f})"
                if goal and after.get("nees") is not None:
                    goal += f", e'S^-1e {after['nees']:.1f}"
                k = after.get("k_error")
                kerr = f"{k[0]:+.1f}, {k[2]:+.1f}" if k else (after.get("reason") or "")
                if after.get("applied") is False:
                    kerr += f" (not applied: {after.get('reason')})"
                print(f"| {name} | {seed} | {fmt(before)} | {fmt(after)} | {goal} | {kerr} |", flush=True)


if __name__ == "__main__":
    main()
