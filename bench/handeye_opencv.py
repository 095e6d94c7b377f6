#!/usr/bin/env python3
"""Hand-eye calibration side by side: OpenCV (calibrateHandEye, calibrateRobotWorldHandEye) and
`servograsp calibrate` on identical data, both unknowns, both setups.

Data: 20 stations, noise 0.1 deg (rotation vector, per axis) and 0.5 mm (per axis) on BOTH the robot
poses and the camera poses, 200 trials; the stations: tool pointing down, rotated 10-45 deg about random axes,
moved within +-15 cm.

Run:   python3 bench/handeye_opencv.py [--trials 200] [--stations 20] [--bench] [--seed N]
       It creates a venv with opencv-python-headless (pip) in $VENV (default /tmp/servograsp-handeye-venv) if
       cv2 is missing and re-runs itself there; it builds `servograsp` with `cargo build --release` unless
       $SERVOGRASP names a binary. --bench also runs the criterion benchmark of estimation::handeye and prints
       its medians next to OpenCV's timings.

Conventions: a_T_b maps b coordinates into a. Robot gives base_T_gripper_i, camera gives camera_T_target_i.
  eye-to-hand: unknowns gripper_T_target, base_T_camera.  OpenCV: calibrateHandEye(gripper2base :=
    inv(base_T_gripper), target2cam := camera_T_target) -> "cam2gripper" = base_T_camera; calibrateRobotWorldHandEye(
    world2cam := inv(camera_T_target), base2gripper := inv(base_T_gripper)) -> base2world = inv(base_T_camera),
    gripper2cam = inv(gripper_T_target).
  eye-in-hand: unknowns gripper_T_camera, base_T_target.  OpenCV: calibrateHandEye(gripper2base := base_T_gripper,
    target2cam := camera_T_target) -> cam2gripper = gripper_T_camera; calibrateRobotWorldHandEye(world2cam :=
    camera_T_target, base2gripper := inv(base_T_gripper)) -> base2world = inv(base_T_target), gripper2cam =
    inv(gripper_T_camera).
  calibrateHandEye returns one unknown; the other is then the station average a user would compute
  (rotation: chordal mean, translation: mean), as servograsp does for its own A X = X B methods.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import timeit

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
VENV = os.environ.get("VENV", "/tmp/servograsp-handeye-venv")
OPENCV_PIN = os.environ.get("OPENCV_PIN", "opencv-python-headless==5.1.0.95")


def ensure_cv2():
    try:
        import cv2  # noqa: F401
        import numpy  # noqa: F401
        return
    except ImportError:
        pass
    py = os.path.join(VENV, "bin", "python")
    if os.path.abspath(sys.executable) == os.path.abspath(py):
        sys.exit("cv2 still missing inside the venv; check the pip output above")
    if not os.path.exists(py):
        print(f"creating {VENV} with {OPENCV_PIN} ...", file=sys.stderr)
        subprocess.check_call([sys.executable, "-m", "venv", VENV])
        pip = [py, "-m", "pip", "install", "-q", "--disable-pip-version-check"]
        subprocess.check_call(pip + ["numpy"])
        try:
            subprocess.check_call(pip + [OPENCV_PIN])
        except subprocess.CalledProcessError:
            print(f"{OPENCV_PIN} unavailable, installing the newest opencv-python-headless", file=sys.stderr)
            subprocess.check_call(pip + ["opencv-python-headless"])
    os.execv(py, [py] + sys.argv)


ensure_cv2()
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
import numpy as np  # noqa: E402
import cv2  # noqa: E402

cv2.setNumThreads(1)


# ------------------------------------------------------------------ data (as compare.py, section 3) --------
def rand_rot(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def expso3(w):
    return cv2.Rodrigues(np.asarray(w, dtype=np.float64).reshape(3, 1))[0]


def Tm(R, t):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.ravel(t)
    return T


def inv(T):
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


def perturb(T, rng, srot_deg=0.1, strans_m=0.5e-3):
    w = rng.normal(0, np.radians(srot_deg), 3)
    return Tm(T[:3, :3] @ expso3(w), T[:3, 3] + rng.normal(0, strans_m, 3))


def robot_poses(rng, n):
    R0 = np.diag([1.0, -1.0, -1.0])  # tool pointing down
    out = []
    for _ in range(n):
        ax = rng.normal(size=3)
        ax /= np.linalg.norm(ax)
        ang = np.radians(rng.uniform(10, 45))
        out.append(Tm(R0 @ expso3(ax * ang), np.array([0.5, 0.0, 0.4]) + rng.uniform(-0.15, 0.15, 3)))
    return out


def make_trial(rng, setup, n):
    """Measured base_T_gripper, camera_T_target and the true (X, Z) of A X = Z B."""
    if setup == "eye-to-hand":
        gTt = Tm(rand_rot(rng), rng.uniform(-0.05, 0.05, 3))
        bTc = Tm(rand_rot(rng), np.array([1.2, 0.0, 0.6]) + rng.uniform(-0.1, 0.1, 3))
        G = robot_poses(rng, n)
        C = [inv(bTc) @ g @ gTt for g in G]
        truth = {"gripper_T_target": gTt, "base_T_camera": bTc}
    else:
        gTc = Tm(rand_rot(rng), rng.uniform(-0.1, 0.1, 3))
        bTt = Tm(rand_rot(rng), np.array([0.6, 0.0, 0.0]))
        G = robot_poses(rng, n)
        C = [inv(gTc) @ inv(g) @ bTt for g in G]
        truth = {"gripper_T_camera": gTc, "base_T_target": bTt}
    robot = [perturb(g, rng) for g in G]
    camera = [perturb(c, rng) for c in C]
    return robot, camera, truth


# ------------------------------------------------------------------ OpenCV ---------------------------------
HE = {"TSAI": cv2.CALIB_HAND_EYE_TSAI, "PARK": cv2.CALIB_HAND_EYE_PARK, "HORAUD": cv2.CALIB_HAND_EYE_HORAUD,
      "ANDREFF": cv2.CALIB_HAND_EYE_ANDREFF, "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS}
RW = {"SHAH": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH, "LI": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI}


def mean_pose(Ts):
    U, _, Vt = np.linalg.svd(sum(T[:3, :3] for T in Ts))
    R = U @ np.diag([1, 1, np.linalg.det(U @ Vt)]) @ Vt
    return Tm(R, np.mean([T[:3, 3] for T in Ts], axis=0))


def split(Ts):
    return [T[:3, :3] for T in Ts], [T[:3, 3:].copy() for T in Ts]


def opencv_args(setup, robot, camera, method):
    """The call (function, args) that solves one trial, and a function mapping its output to our names."""
    if method in HE:
        g2b = robot if setup == "eye-in-hand" else [inv(g) for g in robot]
        args = (*split(g2b), *split(camera))

        def run():
            R, t = cv2.calibrateHandEye(*args, method=HE[method])
            X = Tm(R, t)
            if setup == "eye-in-hand":  # X = gripper_T_camera; base_T_target = mean of bTg gTc cTt
                return {"gripper_T_camera": X,
                        "base_T_target": mean_pose([g @ X @ c for g, c in zip(robot, camera)])}
            # X = base_T_camera; gripper_T_target = mean of inv(bTg) bTc cTt
            return {"base_T_camera": X,
                    "gripper_T_target": mean_pose([inv(g) @ X @ c for g, c in zip(robot, camera)])}
        return run
    w2c = camera if setup == "eye-in-hand" else [inv(c) for c in camera]
    args = (*split(w2c), *split([inv(g) for g in robot]))

    def run():
        Rbw, tbw, Rgc, tgc = cv2.calibrateRobotWorldHandEye(*args, method=RW[method])
        b2w, g2c = Tm(Rbw, tbw), Tm(Rgc, tgc)
        if setup == "eye-in-hand":
            return {"gripper_T_camera": inv(g2c), "base_T_target": inv(b2w)}
        return {"base_T_camera": inv(b2w), "gripper_T_target": inv(g2c)}
    return run


# ------------------------------------------------------------------ servograsp -----------------------------
SG_METHODS = ["tsai-lenz", "park-martin", "horaud-dornaika", "horaud-dornaika-nonlinear", "daniilidis",
              "dornaika-horaud", "shah", "li", "maximum-likelihood"]


def servograsp_binary():
    exe = os.environ.get("SERVOGRASP")
    if exe:
        return exe
    subprocess.check_call(["cargo", "build", "--release", "-q", "-p", "servograsp"], cwd=ROOT)
    return os.path.join(ROOT, "target", "release", "servograsp")


def servograsp_run(exe, path, setup, method):
    out = subprocess.run([exe, "calibrate", "--input", path, "--setup", setup, "--method", method],
                         capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"servograsp calibrate failed ({out.returncode}): {out.stderr.strip()}")
    v = json.loads(out.stdout)
    return {k: np.array(v[k]) for k in v if k.endswith(("_T_target", "_T_camera"))}


# ------------------------------------------------------------------ measuring ------------------------------
def rot_err_deg(Ra, Rb):
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def errors(est, truth):
    out = {}
    for k, T in truth.items():
        out[k] = (rot_err_deg(est[k][:3, :3], T[:3, :3]), 1e3 * float(np.linalg.norm(est[k][:3, 3] - T[:3, 3])))
    return out


def time_us(fn, target_s=0.004, repeat=5):
    """Median-of-repeats CPU microseconds per call (as compare.py: process time, one thread)."""
    t = timeit.Timer(fn, timer=time.process_time)
    number = 1
    while True:
        dt = t.timeit(number)
        if dt >= target_s or number >= 1 << 16:
            break
        number = max(number * 2, int(number * target_s / max(dt, 1e-9)) + 1)
    return 1e6 * float(np.median(t.repeat(repeat=repeat, number=number))) / number


def fmt(x):
    return "-" if x is None else (f"{x:.0f}" if x >= 100 else f"{x:.3g}")


def print_table(title, header, rows):
    print(f"\n== {title}")
    cells = [header] + [[c if isinstance(c, str) else fmt(c) for c in r] for r in rows]
    w = [max(len(r[i]) for r in cells) for i in range(len(header))]
    for k, r in enumerate(cells):
        print("  " + "  ".join(c.ljust(w[i]) if i < 2 else c.rjust(w[i]) for i, c in enumerate(r)))
        if k == 0:
            print("  " + "  ".join("-" * x for x in w))


def criterion_medians():
    """Runs the criterion bench and returns {(setup, method): median us}."""
    subprocess.check_call(["cargo", "bench", "-q", "-p", "servograsp-estimation", "--bench", "handeye", "--",
                           "--warm-up-time", "1", "--measurement-time", "3"], cwd=ROOT,
                          stdout=subprocess.DEVNULL)
    out = {}
    for setup in ("eye-to-hand", "eye-in-hand"):
        for m in SG_METHODS:
            for clock, group in (("cpu", "handeye-cpu"), ("wall", "handeye")):
                p = os.path.join(ROOT, "target", "criterion", f"{group}_{setup}_20", m, "new", "estimates.json")
                if os.path.exists(p):
                    out[(setup, m, clock)] = json.load(open(p))["median"]["point_estimate"] / 1e3
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--stations", type=int, default=20)
    ap.add_argument("--seed", type=int, default=20261213)
    ap.add_argument("--bench", action="store_true", help="also run the criterion benchmark (about 1 minute)")
    ap.add_argument("--json", default=None, help="write all figures to this file")
    a = ap.parse_args()
    exe = servograsp_binary()
    print(f"cv2 {cv2.__version__}, numpy {np.__version__}, servograsp {exe}; {a.trials} trials, "
          f"{a.stations} stations, noise 0.1 deg + 0.5 mm per axis on robot AND camera poses")
    speeds = criterion_medians() if a.bench else {}
    results = {}
    tmp = tempfile.mkdtemp(prefix="servograsp-handeye-")
    for setup in ("eye-to-hand", "eye-in-hand"):
        rng = np.random.default_rng([a.seed, 1 if setup == "eye-to-hand" else 2])
        trials = [make_trial(rng, setup, a.stations) for _ in range(a.trials)]
        names = list(trials[0][2].keys())
        if setup == "eye-to-hand":
            names = ["base_T_camera", "gripper_T_target"]
        paths = []
        for i, (robot, camera, _) in enumerate(trials):
            p = os.path.join(tmp, f"{setup}-{i}.json")
            with open(p, "w") as f:
                json.dump({"setup": setup, "robot_poses": [g.tolist() for g in robot],
                           "camera_poses": [c.tolist() for c in camera]}, f)
            paths.append(p)
        rows = []
        for lib, methods in (("opencv", list(HE) + list(RW)), ("servograsp", SG_METHODS)):
            for m in methods:
                errs = {k: ([], []) for k in names}
                for (robot, camera, truth), p in zip(trials, paths):
                    if lib == "opencv":
                        est = opencv_args(setup, robot, camera, m)()
                    else:
                        est = servograsp_run(exe, p, setup, m)
                    for k, (r, t) in errors(est, truth).items():
                        errs[k][0].append(r)
                        errs[k][1].append(t)
                if lib == "opencv":
                    us = float(np.median([time_us(opencv_args(setup, tr[0], tr[1], m)) for tr in trials[:3]]))
                    wall = None
                else:
                    us, wall = speeds.get((setup, m, "cpu")), speeds.get((setup, m, "wall"))
                rec = {"us_per_call": us, "wall_us_per_call": wall}
                row = [lib, m, us, wall]
                for k in names:
                    r, t = np.array(errs[k][0]), np.array(errs[k][1])
                    rec[k] = {"rot_med_deg": float(np.median(r)), "rot_p90_deg": float(np.percentile(r, 90)),
                              "mm_med": float(np.median(t)), "mm_p90": float(np.percentile(t, 90))}
                    row += [rec[k]["rot_med_deg"], rec[k]["mm_med"], rec[k]["rot_p90_deg"], rec[k]["mm_p90"]]
                results[f"{setup}/{lib}/{m}"] = rec
                rows.append(row)
        hdr = ["library", "method", "cpu us", "wall us"]
        for k in names:
            hdr += [f"{k} deg", "mm", "deg p90", "mm p90"]
        print_table(f"{setup}: median (and 90th percentile) error of both unknowns, {a.trials} trials", hdr, rows)
        # Best of each library per unknown (median rotation and median translation ranked separately).
        for k in names:
            for lib in ("opencv", "servograsp"):
                recs = {key.split("/")[2]: v[k] for key, v in results.items()
                        if key.startswith(f"{setup}/{lib}/")}
                br = min(recs, key=lambda m: recs[m]["rot_med_deg"])
                bt = min(recs, key=lambda m: recs[m]["mm_med"])
                print(f"   best {lib:10} {k:17} rotation {recs[br]['rot_med_deg']:.3f} deg ({br}), "
                      f"translation {recs[bt]['mm_med']:.3f} mm ({bt})")
    print("\ncpu us: CPU time per call; OpenCV: process_time, one thread, as compare.py; servograsp: criterion median "
          "of estimation::handeye::solve on the thread CPU clock (with --bench; '-' otherwise). wall us: criterion's "
          "wall-clock median. servograsp's accuracy runs through the `servograsp calibrate` binary on the same "
          "JSON-encoded data.")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"trials": a.trials, "stations": a.stations, "seed": a.seed, "opencv": cv2.__version__,
                       "results": results}, f, indent=1)


if __name__ == "__main__":
    main()
