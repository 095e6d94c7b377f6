#!/usr/bin/env python3
"""Whole-binary fuzzing of `servograsp`: mutated copies of the repository's example inputs, each run under a
memory limit (`ulimit -v`, 4 GiB by default) and a timeout. Counts panics (exit 101 or "internal error"),
aborts (killed by a signal), hangs (timeout), contract breaks (an exit code other than 0, 2, 3; exit 2 or 3
without exactly one non-empty stderr line; output on stdout with exit 2; Rust type names or parser excerpts in
the message) and the worst peak RSS of one run (`wait4`).

    python3 bench/fuzz_cli.py --bin target/release/servograsp --runs 1000 --extra 100 [--seed 1]
        [--timeout 30] [--only run,batch,locate] [--save DIR]

`--runs` runs each of `run`, `batch` and `locate`; `--extra` runs each of `step`, `pose`, `align` and
`plan`. The
variants are cheap ones that still read every input class: `--observations ideal`, one-trial batches with one
Jacobian mode on one thread, 640x480 localization images. Standard library only (CI has Python 3.11 and
nothing else).
"""
import argparse, json, math, os, random, re, resource, signal, struct, subprocess, sys, tempfile, time, zlib

NASTY = ["nan", "inf", "-inf", "1e308", "-1e308", "1e-300", "0", "-0.0", "-1", "4294967296", "4e9", "1e30",
         "18446744073709551615", "0.5", "100000"]
# The JSON inputs' nasty values are JSON numbers (JSON has no nan or inf); 1e400 overflows to infinity.
NASTY_JSON = ["1e308", "-1e308", "1e400", "1e-300", "0", "-0.0", "-1", "4294967296", "4e9", "1e30",
              "18446744073709551615", "0.5", "100000", "3", "null"]
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LOCATE = os.path.join(ROOT, "crates/vision/tests/data/locate")
SEEDS = os.path.join(ROOT, "bench/fuzz_seeds")
MAIN = ("run", "batch", "locate")
EXTRA = ("step", "pose", "align", "plan")
# What a message must not contain: Rust type names, the TOML parser's source excerpt.
LEAKS = re.compile(r"expected (struct|enum) [A-Z]|expected [ui](8|16|32|64|size)\b|expected f(32|64)\b|"
                   r"TOML parse error|\^\^\^|panicked")


def mutate_text(text, rng, json_text=False):
    """1 to 3 edits: a number scaled, or replaced by a nasty value (valid JSON numbers in JSON), a line
    deleted or duplicated, a cut, a character replaced."""
    nasty = NASTY_JSON if json_text else NASTY
    for _ in range(rng.randint(1, 3)):
        nums = [m.span() for m in re.finditer(r"(?<![\w.])-?\d+(\.\d+)?([eE][-+]?\d+)?", text)]
        r = rng.random()
        lines = text.split("\n")
        if r < 0.3 and nums:
            # A plausible value: the number scaled by 0.5 to 2 (valid inputs that are off).
            a, b = rng.choice(nums)
            text = text[:a] + repr(float(text[a:b]) * rng.uniform(0.5, 2.0)) + text[b:]
        elif r < 0.75 and nums:
            a, b = rng.choice(nums)
            text = text[:a] + rng.choice(nasty) + text[b:]
        elif r < 0.8 and lines:
            del lines[rng.randrange(len(lines))]
            text = "\n".join(lines)
        elif r < 0.85 and lines:
            k = rng.randrange(len(lines))
            lines.insert(k, lines[k])
            text = "\n".join(lines)
        elif r < 0.92:
            text = text[: rng.randrange(len(text) + 1)]
        elif text:
            i = rng.randrange(len(text))
            text = text[:i] + chr(rng.randrange(32, 127)) + text[i + 1 :]
    return text


def png_header(w, h):
    """A PNG with an IHDR announcing w x h gray pixels and an empty image stream."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"")) + chunk(b"IEND", b"")


def mutate_image(data, rng):
    """Byte edits, a cut, or a header announcing a size of any magnitude (PNG or PGM)."""
    r = rng.random()
    if r < 0.15:
        w, h = rng.choice([1, 2, 640, 20000, 65535, 1 << 20, (1 << 31) - 1]), rng.choice([1, 480, 20000, 1 << 24])
        return png_header(w, h) if rng.random() < 0.5 else f"P5\n{w} {h}\n255\n".encode() + bytes(64)
    data = bytearray(data)
    for _ in range(rng.randint(1, 8)):
        if data:
            data[rng.randrange(len(data))] = rng.randrange(256)
    if r < 0.5:
        del data[rng.randrange(len(data) + 1):]
    return bytes(data)


def scenario_seeds():
    out = []
    for name in sorted(os.listdir(os.path.join(ROOT, "scenarios"))):
        if name.endswith(".toml"):
            out.append(open(os.path.join(ROOT, "scenarios", name)).read())
    return out


PERTURBATION = json.dumps({"max_rotation_deg": 120.0, "max_translation_m": 0.05, "object_shift_m": 0.05,
                           "object_yaw_deg": 45.0, "focal_error": 0.1, "principal_point_px": 10.0,
                           "link_length_error": 0.01, "joint_offset_deg": 0.5, "max_noise_px": 1.0}, indent=1)
MARKS = [[0.05, 0.04, -0.07], [-0.05, 0.04, -0.10], [-0.05, -0.04, -0.07], [0.04, -0.05, -0.12]]
STEP = json.dumps({"intrinsics": {"fx": 800.0, "fy": 800.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480},
                   "marks": MARKS, "image": [[400.0, 300.0], [250.0, 300.0], [250.0, 180.0], [380.0, 170.0]],
                   "goal_image": [[420.0, 310.0], [240.0, 310.0], [240.0, 170.0], [400.0, 160.0]]}, indent=1)
POSE = json.dumps({"intrinsics": {"fx": 800.0, "fy": 800.0, "cx": 319.5, "cy": 239.5}, "model_points": MARKS,
                   "image_points": [[400.0, 300.0], [250.0, 300.0], [250.0, 180.0], [380.0, 170.0]]}, indent=1)
CUBE = json.dumps({"vertices": [[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0], [0, 0, 0.1], [0.1, 0, 0.1],
                                [0.1, 0.1, 0.1], [0, 0.1, 0.1]],
                   "faces": [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]},
                  indent=1)


def align_seed():
    """12 object points of a box seen by a pinhole camera (f = 800 px, 0.7 m away, turned 0.4 rad)."""
    obj = [[x, y, z] for x in (0, 0.1) for y in (0, 0.08) for z in (0, 0.06)]
    obj += [[0.05, 0, 0], [0, 0.04, 0], [0.05, 0.08, 0.06], [0.1, 0.04, 0.06]]
    c, s = math.cos(0.4), math.sin(0.4)

    def project(p):
        x, y, z = c * p[0] - s * p[1] + 0.02, s * p[0] + c * p[1] - 0.03, p[2] + 0.7
        return [800 * x / z + 319.5, 800 * y / z + 239.5]
    return json.dumps({"object_points": obj, "image_points": [project(p) for p in obj],
                       "gripper_points": [[0, 0, -0.1], [0.02, 0, -0.1], [0, 0.02, -0.1], [0, 0, -0.12]],
                       "object_T_gripper": [[1, 0, 0, 0.05], [0, 1, 0, 0.04], [0, 0, 1, 0.2], [0, 0, 0, 1]],
                       "image_size": [640, 480]}, indent=1)


ALIGN = align_seed()


def make_input(cmd, rng, tmp):
    """The argument list of one fuzzed run of `cmd` and a description of what was mutated; writes the files."""
    out = os.path.join(tmp, "out")

    def put(name, data):
        path = os.path.join(tmp, name)
        open(path, "wb").write(data if isinstance(data, bytes) else data.encode())
        return path

    if cmd == "run":
        p = put("in.toml", mutate_text(rng.choice(scenario_seeds()), rng))
        return ["run", "--observations", "ideal", "--scenario", p, "--out", out], p
    if cmd == "batch":
        common = ["batch", "--trials", "1", "--jacobian", rng.choice(["current", "desired", "mean"]),
                  "--threads", "1", "--observations", "ideal", "--out", out]
        if rng.random() < 0.5:
            p = put("in.toml", mutate_text(rng.choice(scenario_seeds()), rng))
            return common + ["--scenario", p], p
        p = put("in.json", mutate_text(PERTURBATION, rng, True))
        return common + ["--perturbation", p], p
    if cmd == "locate":
        # Mostly the scene that localizes (bench/fuzz_seeds, written by the locate test), sometimes one of
        # the independent images, where localization fails at some stage.
        if rng.random() < 0.75:
            stem, model_path = os.path.join(SEEDS, "house"), os.path.join(SEEDS, "house.json")
        else:
            name = rng.choice(["box", "house", "wedge", "l-block", "u-block"])
            stem = os.path.join(LOCATE, "dev", f"{name}-640x480-000")
            model_path = os.path.join(LOCATE, "models", f"{name}.json")
        image, guess = open(stem + ".jpg", "rb").read(), open(stem + ".guess.json").read()
        model = open(model_path).read()
        which = rng.choice(["image", "guess", "guess", "model"])
        img = put("in.jpg", mutate_image(image, rng) if which == "image" else image)
        g = put("guess.json", mutate_text(guess, rng, True) if which == "guess" else guess)
        m = put("model.json", mutate_text(model, rng, True) if which == "model" else model)
        return ["locate", "--image", img, "--model", m, "--camera-guess", g], {"image": img, "guess": g,
                                                                              "model": m}[which]
    house = open(os.path.join(SEEDS, "house.json")).read()
    seed, suffix = {"step": (STEP, ".json"), "pose": (POSE, ".json"), "align": (ALIGN, ".json"),
                    "plan": (rng.choice([CUBE, house]), ".json")}[cmd]
    p = put("in" + suffix, mutate_text(seed, rng, True))
    flag = "--object" if cmd == "plan" else "--input"
    return [cmd, flag, p], p


def run_one(argv, timeout, mem_bytes):
    """Runs argv; returns (exit code or -signal or None on timeout, stdout, stderr, peak RSS MiB, CPU s)."""
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (mem_bytes, mem_bytes))
    with tempfile.TemporaryFile() as o, tempfile.TemporaryFile() as e:
        p = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=o, stderr=e, preexec_fn=limit)
        t0, status, ru = time.time(), None, None
        while True:
            pid, st, ru = os.wait4(p.pid, os.WNOHANG)
            if pid:
                status = st
                break
            if time.time() - t0 > timeout:
                p.send_signal(signal.SIGKILL)
                _, status, ru = os.wait4(p.pid, 0)
                status = None
                break
            time.sleep(0.002)
        p.returncode = 0  # reaped here; keep Popen from waiting again
        o.seek(0)
        e.seek(0)
        code = None if status is None else (os.WEXITSTATUS(status) if os.WIFEXITED(status) else -os.WTERMSIG(status))
        return code, o.read(), e.read().decode(errors="replace"), ru.ru_maxrss / 1024, ru.ru_utime + ru.ru_stime


def classify(code, out, err):
    """The failure kind of one run, or None."""
    lines = [l for l in err.splitlines() if l.strip()]
    if code is None:
        return "hang"
    if code == 101 or "internal error" in err or "panicked" in err:
        return "panic"
    if code < 0:
        return f"signal {-code}"
    if code not in (0, 2, 3):
        return f"exit {code}"
    if code in (2, 3) and len(lines) != 1:
        return "stderr lines"
    if code == 2 and out.strip():
        return "stdout on exit 2"
    if code in (2, 3) and LEAKS.search(err):
        return "internal names in the message"
    return None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=os.path.join(ROOT, "target/release/servograsp"))
    ap.add_argument("--runs", type=int, default=1000, help="runs of each of run, batch, locate")
    ap.add_argument("--extra", type=int, default=100, help="runs of each of step, pose, align, plan")
    ap.add_argument("--only", default=None, help="comma-separated commands to fuzz")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=30.0)
    ap.add_argument("--mem-kib", type=int, default=4194304, help="address-space limit (ulimit -v, KiB)")
    ap.add_argument("--save", default=None, help="directory to copy the failing inputs to")
    ap.add_argument("--messages", action="store_true", help="print the most frequent refusals per command")
    a = ap.parse_args()
    plan = [(c, a.runs) for c in MAIN] + [(c, a.extra) for c in EXTRA]
    if a.only:
        keep = a.only.split(",")
        plan = [(c, n) for c, n in plan if c in keep]
    rng = random.Random(a.seed)
    stats = {}
    bad = []
    messages = {}
    t_start = time.time()
    for cmd, n in plan:
        s = {"runs": 0, "exit": {}, "panics": 0, "aborts": 0, "hangs": 0, "contract": 0, "worst_rss_mib": 0.0,
             "worst_rss_input": None, "worst_cpu_s": 0.0, "cpu_s": 0.0}
        for i in range(n):
            with tempfile.TemporaryDirectory() as tmp:
                args, mutated = make_input(cmd, rng, tmp)
                code, out, err, rss, cpu = run_one([a.bin] + args, a.timeout, a.mem_kib * 1024)
                s["runs"] += 1
                s["cpu_s"] += cpu
                s["worst_cpu_s"] = max(s["worst_cpu_s"], cpu)
                key = "timeout" if code is None else str(code)
                s["exit"][key] = s["exit"].get(key, 0) + 1
                if rss > s["worst_rss_mib"]:
                    s["worst_rss_mib"] = rss
                    s["worst_rss_input"] = " ".join(args[:1] + [os.path.basename(x) for x in args[1:]])
                if a.messages and code in (2, 3):
                    msg = re.sub(r"`[^`]*`|[-\d.e+]+", "#", err.strip())[:90]
                    messages[(cmd, code, msg)] = messages.get((cmd, code, msg), 0) + 1
                kind = classify(code, out, err)
                if kind:
                    s[{"hang": "hangs", "panic": "panics"}.get(kind, "aborts" if kind.startswith("signal")
                                                                 else "contract")] += 1
                    bad.append((kind, cmd, args, err.strip()[:300]))
                    if a.save:
                        os.makedirs(a.save, exist_ok=True)
                        dst = os.path.join(a.save, f"{cmd}-{i}{os.path.splitext(mutated)[1]}")
                        open(dst, "wb").write(open(mutated, "rb").read())
        s["cpu_s"] = round(s["cpu_s"], 1)
        s["worst_rss_mib"] = round(s["worst_rss_mib"], 1)
        s["worst_cpu_s"] = round(s["worst_cpu_s"], 2)
        stats[cmd] = s
        print(f"{cmd}: {json.dumps(s)}", flush=True)
    total = {k: sum(s[k] for s in stats.values()) for k in ("runs", "panics", "aborts", "hangs", "contract")}
    total["worst_rss_mib"] = max((s["worst_rss_mib"] for s in stats.values()), default=0.0)
    total["cpu_s"] = round(sum(s["cpu_s"] for s in stats.values()), 1)
    total["wall_s"] = round(time.time() - t_start, 1)
    print("total: " + json.dumps(total))
    for (cmd, code, msg), k in sorted(messages.items(), key=lambda x: -x[1])[:40]:
        print(f"{k:5d} {cmd} exit {code}: {msg}", file=sys.stderr)
    for kind, cmd, args, err in bad[:20]:
        print(f"--- {kind} in `{cmd}`: {err}", file=sys.stderr)
    return 1 if total["panics"] or total["aborts"] or total["hangs"] or total["contract"] else 0


if __name__ == "__main__":
    sys.exit(main())
