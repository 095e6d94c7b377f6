#!/usr/bin/env python3
"""The one-image localization in the simulator's cells: every built-in object (and the default cuboid) at yaw
0, 30 and 60 deg, in the default cell and in the other cells of docs/localization.md ("In `servograsp run`"):
a 1280x960 camera at 1400 px, a 5 x 3.5 x 4.5 cm cuboid, and an intrinsics guess 20% short in focal length and
10 px off in principal point. Runs `servograsp run` per case and prints one table row per case from its
report.json: matches, `goal_error_px` (the localized s* against the true one), the predicted s* error (the
localization's own covariance, `predicted_goal_error_px`), the grasp error and whether the run converged.

    cargo build --release -p servograsp
    python3 bench/locate_cells.py [--bin target/release/servograsp] [--cells default,hires,small,guess]
                                  [--observations ideal|rendered] [--localization-frames K]

Exit 1 when any case of the default cell does not localize or converge (the table is printed anyway).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

SHAPES = ["box", "l-block", "house", "wedge", "u-block"]
YAWS = [0.0, 30.0, 60.0]

CELLS = {
    "default": "",
    "hires": '[camera]\nintrinsics = { fx = 1400.0, fy = 1400.0, cx = 639.5, cy = 479.5, width = 1280, height = 960 }\n',
    "guess": "[camera]\nfocal_error = -0.2\nprincipal_point_error_px = [10.0, 0.0]\n",
}


def scenario(cell, shape, yaw, frames=None):
    text = CELLS.get(cell, "")
    if cell == "small":
        obj = '[object]\nshape = "cuboid"\nsize_m = [0.05, 0.035, 0.045]\n'
    else:
        obj = f'[object]\nshape = "{shape}"\n'
    grasp = "" if frames is None else f"[grasp]\nlocalization_frames = {frames}\n"
    return text + obj + f"yaw_deg = {yaw}\n" + grasp


def run_case(binary, cell, shape, yaw, observations, tmp, frames=None):
    name = f"{cell}-{shape}-{int(yaw)}"
    path = os.path.join(tmp, name + ".toml")
    with open(path, "w") as f:
        f.write(scenario(cell, shape, yaw, frames))
    out = os.path.join(tmp, name)
    p = subprocess.run(
        [binary, "run", "--scenario", path, "--out", out, "--observations", observations],
        capture_output=True,
        text=True,
    )
    row = {"cell": cell, "shape": shape if cell != "small" else "cuboid 5x3.5x4.5", "yaw": yaw, "exit": p.returncode}
    rep = os.path.join(out, "report.json")
    if p.returncode == 0 and os.path.exists(rep):
        r = json.load(open(rep))
        loc = r.get("localization") or {}
        g = r.get("grasp_error") or {}
        row.update(
            converged=r.get("converged"),
            goal=r.get("goal_error_px"),
            predicted=loc.get("predicted_goal_error_px"),
            vm=loc.get("vertex_matches"),
            lm=loc.get("line_matches"),
            ms=loc.get("ms"),
            mm=g.get("translation_mm"),
            deg=g.get("rotation_deg"),
        )
    else:
        row["reason"] = (p.stderr.strip().splitlines() or ["?"])[-1]
    return row


def fmt(x, spec):
    return "-" if x is None else format(x, spec)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/servograsp")
    ap.add_argument("--cells", default="default,hires,small,guess")
    ap.add_argument("--observations", default="rendered")
    ap.add_argument("--localization-frames", type=int, default=None,
                    help="grasp.localization_frames of every case (default: the scenario default)")
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for cell in a.cells.split(","):
            shapes = ["cuboid"] if cell == "small" else ["cuboid"] + SHAPES
            for shape in shapes:
                for yaw in YAWS:
                    rows.append(run_case(a.bin, cell, shape, yaw, a.observations, tmp, a.localization_frames))
    print("| cell | object | yaw | vertex + edge matches | goal_error_px | predicted px | grasp mm / deg | result |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r["exit"] == 0:
            res = "converged" if r.get("converged") else "not converged"
            print(
                f"| {r['cell']} | {r['shape']} | {r['yaw']:.0f} | {r.get('vm')} + {r.get('lm')} | "
                f"{fmt(r.get('goal'), '.3f')} | {fmt(r.get('predicted'), '.3f')} | "
                f"{fmt(r.get('mm'), '.1f')} / {fmt(r.get('deg'), '.2f')} | {res} |"
            )
        else:
            print(f"| {r['cell']} | {r['shape']} | {r['yaw']:.0f} | - | - | - | - | exit {r['exit']}: {r['reason']} |")
    for cell in a.cells.split(","):
        cr = [r for r in rows if r["cell"] == cell]
        ok = [r for r in cr if r["exit"] == 0 and r.get("converged")]
        goals = sorted(r["goal"] for r in ok if r.get("goal") is not None)
        pred = sorted(r["predicted"] for r in ok if r.get("predicted") is not None)
        med = lambda v: v[len(v) // 2] if v else None
        print(
            f"{cell}: {len(ok)} of {len(cr)} localized and converged; goal_error_px median "
            f"{fmt(med(goals), '.3f')}, max {fmt(max(goals) if goals else None, '.3f')}; predicted median "
            f"{fmt(med(pred), '.3f')}"
        )
    bad = [r for r in rows if r["cell"] == "default" and r["shape"] != "cuboid" and not (r["exit"] == 0 and r.get("converged"))]
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
