#!/usr/bin/env python3
"""The goal from the localization over many random starts: every built-in object and the cuboids of 3, 5 x 3.5
x 4.5, 6 x 4 x 5 and 8 x 6 x 5 cm, in the default cell and the other cells of docs/localization.md (a 1280x960
camera at 1400 px; an intrinsics guess 20 % short in focal length and 10 px off in principal point; the
5 x 3.5 x 4.5 cm cuboid is one of the cuboids), each from N random starts turned up to 170 deg (the
scenario's start sampler, `[start] random_max_rotation_deg`, `random_seed`; the camera's noise seed the
same). Every run is a plain `servograsp run --scenario FILE --out DIR` (rendered frames, planned grasp, the
goal from the localization, the intrinsics from the approach: the defaults).

Prints one markdown row per case: runs, converged, worst and 90th percentile of the lateral / depth /
rotation grasp errors (over the runs that give a report), runs with collisions, robot time (median, worst),
wall time (worst), the runs past the targets (lateral 1 mm, depth 3 mm, rotation 0.5 deg) and the failures
with their stop reasons; then every run that failed or missed a target, with its seed and drawn start.

    cargo build --release -p servograsp
    python3 bench/localized_starts.py [--bin target/release/servograsp] [--seeds 3] [--jobs 2]
                                      [--cells default,hires,guess] [--objects cuboid,box,...] [--json FILE]

Exit 1 when any run misses a target, collides or does not converge (the tables are printed anyway).
"""

import argparse
import collections
import concurrent.futures
import json
import math
import os
import sys
import tempfile

from servograsp_run import last_error_line, run_scenario

SHAPES = ["cuboid", "box", "l-block", "wedge", "house", "u-block"]
CUBOIDS = [[0.03, 0.03, 0.03], [0.05, 0.035, 0.045], [0.06, 0.04, 0.05], [0.08, 0.06, 0.05]]
CELLS = {
    "default": "[camera]\n",
    "hires": "[camera]\nintrinsics = { fx = 1400.0, fy = 1400.0, cx = 639.5, cy = 479.5, width = 1280, height = 960 }\n",
    "guess": "[camera]\nfocal_error = -0.2\nprincipal_point_error_px = [10.0, -10.0]\n",
}
CELL_NAMES = {"default": "default cell", "hires": "1280x960 at 1400 px", "guess": "guess -20 % / 10 px"}
TARGETS = {"lateral": 1.0, "depth": 3.0, "rotation": 0.5}


def objects():
    for s in SHAPES:
        yield s, f'[object]\nshape = "{s}"\n'
    for c in CUBOIDS:
        name = "cuboid " + "x".join(f"{100 * v:g}" for v in c) + " cm"
        yield name, f'[object]\nshape = "cuboid"\nsize_m = {c}\n'


def scenario(cell, obj_text, seed, max_deg):
    camera = CELLS[cell].replace("[camera]\n", f"[camera]\nseed = {seed}\n", 1)
    start = f"[start]\nrandom_max_rotation_deg = {max_deg}\nrandom_seed = {seed}\n"
    return camera + obj_text + start


def run_one(binary, work, cell, obj, obj_text, seed, max_deg):
    tag = f"{cell}-{obj.replace(' ', '_')}-{seed}"
    path = os.path.join(work, tag + ".toml")
    with open(path, "w") as f:
        f.write(scenario(cell, obj_text, seed, max_deg))
    r, p, wall = run_scenario(binary, path, os.path.join(work, tag))
    row = {"cell": cell, "object": obj, "seed": seed, "exit": p.returncode, "wall": wall}
    if r is None:
        row["failed"] = last_error_line(p, f"exit {p.returncode}")
        return row
    g = r["grasp_error"]
    a = r.get("approach_intrinsics") or {}
    row.update(
        converged=r["converged"],
        stop_reason=r.get("stop_reason"),
        start_deg=r.get("start_rotation_deg"),
        lateral=math.sqrt(max(g["translation_mm"] ** 2 - g["depth_mm"] ** 2, 0.0)),
        depth=abs(g["depth_mm"]),
        rotation=g["rotation_deg"],
        robot=r.get("robot_time_s"),
        collisions=r.get("collisions", 0),
        goal_px=r.get("goal_error_px"),
        k_applied=a.get("applied"),
        k_reason=a.get("reason"),
    )
    return row


def p90(values):
    """The 90th percentile (nearest rank)."""
    v = sorted(values)
    return v[max(0, math.ceil(0.9 * len(v)) - 1)] if v else float("nan")


def median(values):
    v = sorted(values)
    n = len(v)
    return float("nan") if n == 0 else (v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2]))


def misses(row):
    """Why a run is not within the targets (empty when it is)."""
    if "failed" in row:
        return [row["failed"][:90]]
    out = []
    if not row["converged"]:
        out.append(f"not converged: {row['stop_reason']}")
    if row["collisions"]:
        out.append(f"{row['collisions']} collision(s)")
    for k, limit in TARGETS.items():
        if row[k] > limit:
            out.append(f"{k} {row[k]:.2f}")
    return out


def case_row(name, rows):
    done = [r for r in rows if "failed" not in r]
    conv = sum(1 for r in done if r["converged"])
    stats = " | ".join(
        f"{max((r[k] for r in done), default=float('nan')):.2f} / {p90([r[k] for r in done]):.2f}"
        for k in ("lateral", "depth", "rotation")
    )
    coll = sum(1 for r in done if r["collisions"])
    robot = [r["robot"] for r in done if r["robot"] is not None]
    wall = max((r["wall"] for r in rows), default=float("nan"))
    past = sum(1 for r in done if any(r[k] > v for k, v in TARGETS.items()))
    reasons = collections.Counter(
        r["failed"][:60] if "failed" in r else r["stop_reason"] for r in rows if "failed" in r or not r["converged"]
    )
    fails = "; ".join(f"{n}x {why}" for why, n in reasons.most_common()) or "-"
    return (f"| {name} | {len(rows)} | {conv} | {stats} | {coll} | {median(robot):.2f} / "
            f"{max(robot, default=float('nan')):.2f} | {wall:.1f} | {past} | {fails} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/servograsp")
    ap.add_argument("--seeds", type=int, default=3, help="random starts per case (seeds 1..N)")
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--max-deg", type=float, default=170.0)
    ap.add_argument("--jobs", type=int, default=1, help="runs at once (wall times grow with it)")
    ap.add_argument("--cells", default="default,hires,guess")
    ap.add_argument("--objects", default=None, help="comma-separated object names (default: all)")
    ap.add_argument("--json", default=None, help="write every run's row to this file")
    args = ap.parse_args()
    binary = os.path.abspath(args.bin)
    cells = args.cells.split(",")
    wanted = None if args.objects is None else set(args.objects.split(","))
    cases = [(c, o, t) for c in cells for o, t in objects() if wanted is None or o in wanted]
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    with tempfile.TemporaryDirectory() as work, concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
        futures = {
            (c, o, s): pool.submit(run_one, binary, work, c, o, t, s, args.max_deg)
            for c, o, t in cases
            for s in seeds
        }
        results = {k: f.result() for k, f in futures.items()}
    print("| case | runs | converged | lateral mm: worst / p90 | depth mm: worst / p90 | rotation deg: worst / p90 "
          "| runs with collisions | robot s: median / worst | wall s: worst | runs past a target | failures |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    bad = []
    for c, o, _ in cases:
        rows = [results[(c, o, s)] for s in seeds]
        print(case_row(f"{CELL_NAMES[c]}, {o}", rows), flush=True)
        bad += [(r, misses(r)) for r in rows if misses(r)]
    everything = list(results.values())
    print()
    print(case_row("all", everything))
    if bad:
        print("\n| cell | object | seed | start deg | lateral / depth mm / rotation deg | goal px | K applied | why |")
        print("|---|---|---|---|---|---|---|---|")
        for r, why in bad:
            if "failed" in r:
                print(f"| {r['cell']} | {r['object']} | {r['seed']} | | | | | {'; '.join(why)} |")
                continue
            start = "-" if r["start_deg"] is None else f"{r['start_deg']:.0f}"
            goal = "-" if r["goal_px"] is None else f"{r['goal_px']:.2f}"
            print(f"| {r['cell']} | {r['object']} | {r['seed']} | {start} | {r['lateral']:.2f} / {r['depth']:.2f} / "
                  f"{r['rotation']:.3f} | {goal} | {r['k_applied']} {r['k_reason'] or ''} | {'; '.join(why)} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(everything, f, indent=1)
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
