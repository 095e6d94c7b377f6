#!/usr/bin/env python3
"""Random starts to 170 deg in the default cell: rendered marks, the goal from the localization (the
defaults of `servograsp run`), several objects. One line per run (object, seed, the start's drawn
rotation, converged / stop reason, grasp error, robot time, collisions, wall time), then per object the
converged runs and the stop reasons.

    cargo build --release -p servograsp && python3 bench/starts_170.py [--seeds 20] [--objects cuboid,u-block]

The start sampler draws a start again when the marks' plate faces the camera at more than
`sim::world::MAX_START_FACING_DEG` (docs/servo.md, "The start sampler").
"""

import argparse
import collections
import os
import tempfile

from servograsp_run import last_error_line, run_scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TOOL = os.path.join(ROOT, "target", "release", "servograsp")


def run(obj, seed, max_deg, work):
    scenario = os.path.join(work, f"{obj}-{seed}.toml")
    with open(scenario, "w") as f:
        f.write(f'[object]\nshape = "{obj}"\n\n[start]\nrandom_max_rotation_deg = {max_deg}\nrandom_seed = {seed}\n')
    out = os.path.join(work, f"{obj}-{seed}")
    r, p, wall = run_scenario(TOOL, scenario, out)
    if r is None:
        line = last_error_line(p, "?")
        return {"object": obj, "seed": seed, "exit": p.returncode, "stop_reason": "no report: " + line, "wall_s": wall}
    e = r.get("grasp_error", {})
    return {
        "object": obj,
        "seed": seed,
        "exit": p.returncode,
        "start_rotation_deg": r.get("start_rotation_deg"),
        "converged": r.get("converged"),
        "stop_reason": r.get("stop_reason"),
        "mm": e.get("translation_mm"),
        "depth_mm": e.get("depth_mm"),
        "deg": e.get("rotation_deg"),
        "robot_time_s": r.get("robot_time_s"),
        "collisions": r.get("collisions"),
        "wall_s": wall,
    }


def fmt(v, d):
    return "-" if v is None else f"{v:.{d}f}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--objects", default="cuboid,u-block")
    ap.add_argument("--max-deg", type=float, default=170.0)
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as work:
        for obj in a.objects.split(","):
            for seed in range(1, a.seeds + 1):
                r = run(obj, seed, a.max_deg, work)
                rows.append(r)
                print(
                    f"{obj} seed {seed}: start {fmt(r.get('start_rotation_deg'), 0)} deg, {r['stop_reason']}, "
                    f"{fmt(r.get('mm'), 2)} mm (depth {fmt(r.get('depth_mm'), 2)}), {fmt(r.get('deg'), 3)} deg, "
                    f"robot {fmt(r.get('robot_time_s'), 2)} s, collisions {r.get('collisions')}, "
                    f"wall {r['wall_s']:.1f} s, exit {r['exit']}",
                    flush=True,
                )
    for obj in a.objects.split(","):
        rs = [r for r in rows if r["object"] == obj]
        ok = [r for r in rs if r.get("converged")]
        reasons = collections.Counter(r["stop_reason"] for r in rs)
        worst = lambda k: max((r[k] for r in ok if r.get(k) is not None), default=float("nan"))
        print(
            f"| {obj} | {len(rs)} | {len(ok)} | {dict(reasons)} | {worst('mm'):.2f} / {worst('depth_mm'):.2f} mm, "
            f"{worst('deg'):.3f} deg | {sum(r.get('collisions') or 0 for r in rs)} |"
        )


if __name__ == "__main__":
    main()
