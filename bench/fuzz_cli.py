#!/usr/bin/env python3
"""Whole-binary fuzzing of `servograsp`: mutated copies of the repository's example inputs, each run under a
memory limit and a timeout. Counts panics (exit 101 or "internal error"), aborts (killed by a signal), hangs
(timeout), contract breaks (exit 2/3 without exactly one stderr line) and the worst peak RSS.

    python3 bench/fuzz_cli.py --bin target/release/servograsp --runs 1000 [--seed 1] [--timeout 30]

Standard library only (CI has Python 3.11 and nothing else).
"""
import argparse, json, os, random, re, resource, subprocess, sys, tempfile, time

NASTY = ["nan", "inf", "-inf", "1e308", "-1e308", "1e-300", "0", "-1", "4294967296", "4e9", "1e30", "0.5"]
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def mutate(text, rng):
    for _ in range(rng.randint(1, 3)):
        nums = [m.span() for m in re.finditer(r"(?<![\w.])-?\d+(\.\d+)?([eE][-+]?\d+)?", text)]
        r = rng.random()
        if r < 0.6 and nums:
            a, b = rng.choice(nums)
            text = text[:a] + rng.choice(NASTY) + text[b:]
        elif r < 0.7:
            lines = text.split("\n")
            del lines[rng.randrange(len(lines))]
            text = "\n".join(lines)
        elif r < 0.8:
            text = text[: rng.randrange(len(text) + 1)]
        elif text:
            i = rng.randrange(len(text))
            text = text[:i] + chr(rng.randrange(32, 127)) + text[i + 1 :]
    return text


def seeds():
    """(command template, seed text, suffix): {IN} is the mutated file, {OUT} a scratch directory."""
    out = []
    for name in sorted(os.listdir(os.path.join(ROOT, "scenarios"))):
        text = open(os.path.join(ROOT, "scenarios", name)).read()
        out.append((["run", "--observations", "ideal", "--scenario", "{IN}", "--out", "{OUT}"], text, ".toml"))
        out.append((["batch", "--trials", "2", "--observations", "ideal", "--scenario", "{IN}", "--out", "{OUT}"], text, ".toml"))
    pert = json.dumps({"max_rotation_deg": 120.0, "max_translation_m": 0.05, "object_shift_m": 0.05,
                       "object_yaw_deg": 45.0, "focal_error": 0.1, "principal_point_px": 10.0,
                       "link_length_error": 0.01, "joint_offset_deg": 0.5, "max_noise_px": 1.0}, indent=1)
    out.append((["batch", "--trials", "2", "--observations", "ideal", "--perturbation", "{IN}", "--out", "{OUT}"], pert, ".json"))
    marks = [[0.05, 0.04, -0.07], [-0.05, 0.04, -0.10], [-0.05, -0.04, -0.07], [0.04, -0.05, -0.12]]
    step = json.dumps({"intrinsics": {"fx": 800.0, "fy": 800.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480},
                       "marks": marks, "image": [[400.0, 300.0], [250.0, 300.0], [250.0, 180.0], [380.0, 170.0]],
                       "goal_image": [[420.0, 310.0], [240.0, 310.0], [240.0, 170.0], [400.0, 160.0]]}, indent=1)
    out.append((["step", "--input", "{IN}"], step, ".json"))
    pose = json.dumps({"intrinsics": {"fx": 800.0, "fy": 800.0, "cx": 319.5, "cy": 239.5}, "model_points": marks,
                       "image_points": [[400.0, 300.0], [250.0, 300.0], [250.0, 180.0], [380.0, 170.0]]}, indent=1)
    out.append((["pose", "--input", "{IN}"], pose, ".json"))
    out.append((["plan", "--object", "{IN}"], open(os.path.join(ROOT, "crates/cli/tests/fixtures/box.json")).read()
                if os.path.exists(os.path.join(ROOT, "crates/cli/tests/fixtures/box.json")) else
                json.dumps({"vertices": [[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0], [0, 0, 0.1], [0.1, 0, 0.1], [0.1, 0.1, 0.1], [0, 0.1, 0.1]],
                            "faces": [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]}, indent=1), ".json"))
    return out


def limit():
    mem = 4194304 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (mem, mem))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=os.path.join(ROOT, "target/release/servograsp"))
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=30.0)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    table = seeds()
    stats = {"runs": 0, "exit": {}, "panics": 0, "aborts": 0, "hangs": 0, "contract": 0, "worst_rss_mb": 0.0,
             "worst_s": 0.0}
    bad = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(a.runs):
            args, seed, suffix = table[i % len(table)]
            path = os.path.join(tmp, f"in{suffix}")
            text = mutate(seed, rng)
            open(path, "w").write(text)
            cmd = [a.bin] + [x.replace("{IN}", path).replace("{OUT}", os.path.join(tmp, "out")) for x in args]
            t0 = time.time()
            before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
            try:
                p = subprocess.run(cmd, capture_output=True, timeout=a.timeout, preexec_fn=limit)
            except subprocess.TimeoutExpired:
                stats["hangs"] += 1
                bad.append(("hang", args[0], text))
                continue
            dt = time.time() - t0
            stats["runs"] += 1
            stats["worst_s"] = max(stats["worst_s"], dt)
            rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
            stats["worst_rss_mb"] = max(stats["worst_rss_mb"], max(rss, before) / 1024)
            code = p.returncode
            stats["exit"][str(code)] = stats["exit"].get(str(code), 0) + 1
            err = p.stderr.decode(errors="replace")
            if code == 101 or "internal error" in err or "panicked" in err:
                stats["panics"] += 1
                bad.append(("panic", args[0], text))
            elif code < 0:
                stats["aborts"] += 1
                bad.append((f"signal {-code}", args[0], text))
            elif code in (2, 3) and len([l for l in err.splitlines() if l.strip()]) != 1:
                stats["contract"] += 1
                bad.append(("stderr lines", args[0], err))
    print(json.dumps(stats, indent=1))
    for kind, cmd, text in bad[:10]:
        print(f"--- {kind} in `{cmd}`:\n{text[:400]}", file=sys.stderr)
    return 1 if stats["panics"] or stats["aborts"] or stats["hangs"] or stats["contract"] else 0


if __name__ == "__main__":
    sys.exit(main())
