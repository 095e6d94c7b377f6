"""One `servograsp run` of a scenario file, for the bench scripts: the report it wrote, or why there is none."""

import json
import os
import subprocess
import time


def run_scenario(binary, scenario, out):
    """Runs `binary run --scenario SCENARIO --out OUT`: (report.json's contents or None, the process, wall s).

    The report is removed after reading, so that a later run into the same OUT cannot be mistaken for it.
    """
    t0 = time.monotonic()
    p = subprocess.run([binary, "run", "--scenario", scenario, "--out", out], capture_output=True, text=True)
    wall = time.monotonic() - t0
    path = os.path.join(out, "report.json")
    try:
        with open(path) as f:
            report = json.load(f)
    except OSError:
        return None, p, wall
    os.remove(path)
    return report, p, wall


def last_error_line(p, default):
    """The last line the process wrote to stderr, or `default` when it wrote none."""
    return (p.stderr.strip().splitlines() or [default])[-1]
