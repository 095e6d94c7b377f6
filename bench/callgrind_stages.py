#!/usr/bin/env python3
"""Instructions per `locate` call by stage, from a callgrind profile of `locate_independent`.

    RAYON_NUM_THREADS=1 valgrind --tool=callgrind --callgrind-out-file=OUT \
        target/release/examples/locate_independent DIR
    python3 bench/callgrind_stages.py OUT [--calls 40] [--top 25]

Exclusive instruction counts by symbol (callgrind_annotate), grouped by the module of the symbol (the first
rule that matches, in the order of STAGES), image decoding and scene loading left out; millions per call.
`--top N` also lists the N largest symbols with their stage.
"""

import argparse
import re
import subprocess

# (stage, patterns on the demangled symbol); the first match wins.
STAGES = [
    ("left out (image decoding, loading)", [r"jpeg", r"zune", r"png::", r"image::codecs", r"inflate", r"miniz",
                                           r"serde_json", r"independent::", r"fdeflate", r"_dl_", r"ld-linux"]),
    ("profile reads", [r"edgefit::bilinear", r"edgefit::derivative", r"edgefit::line_reads",
                       r"edgefit::portable_line_reads", r"edgefit::avx2::line_reads", r"edgefit::edge_peak",
                       r"edgefit::edge_points", r"evidence::Profile::", r"shading::"]),
    ("segment detector", [r"vision::segments::"]),
    ("coarse shift search", [r"vision::oriented_maps::", r"guess_search::coarse", r"guess_search::variants",
                             r"guess_search::level_samples"]),
    ("camera fits", [r"vision::camfit::", r"estimation::", r"nalgebra::", r"vision::edgefit::",
                     r"vision::residual_gate::"]),
    ("matching, correspondences, evidence", [r"vision::matching::", r"vision::evidence::", r"vision::edge_lines::",
                                             r"vision::gates::", r"vision::guess_search::", r"vision::locate::"]),
    ("junctions, network, wire frames", [r"vision::junctions::", r"vision::network::", r"vision::wireframe::",
                                         r"geometry::"]),
    ("memory", [r"memmove", r"memcpy", r"memset", r"malloc", r"free", r"realloc", r"calloc", r"alloc::alloc",
                r"__rust_alloc", r"__rust_dealloc", r"__rdl_", r"_int_", r"RawVec", r"raw_vec", r"mremap",
                r"brk", r"mmap", r"munmap", r"clear_page", r"page_fault"]),
]


def symbols(out_file):
    """(count, symbol) of every symbol's exclusive Ir."""
    text = subprocess.run(
        ["callgrind_annotate", "--inclusive=no", "--threshold=100", out_file],
        check=True, capture_output=True, text=True,
    ).stdout
    rows = []
    for line in text.splitlines():
        m = re.match(r"\s*([\d,]+)\s+(?:\([^)]*\)\s+)?(.*)$", line)
        if not m or ":" not in m.group(2):
            continue
        count = int(m.group(1).replace(",", ""))
        sym = m.group(2).split(" [", 1)[0]
        sym = sym.split(":", 1)[1] if re.match(r"^[^:]*\.(rs|c|S|h)?:", sym) or sym.startswith("???:") else sym
        rows.append((count, sym))
    return rows


def stage_of(sym):
    for name, pats in STAGES:
        if any(re.search(p, sym) for p in pats):
            return name
    return "other"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out_file")
    ap.add_argument("--calls", type=int, default=40)
    ap.add_argument("--top", type=int, default=0)
    a = ap.parse_args()
    rows = symbols(a.out_file)
    totals = {}
    for count, sym in rows:
        s = stage_of(sym)
        totals[s] = totals.get(s, 0) + count
    order = [s for s, _ in STAGES[1:]] + ["other"]
    total = 0
    for s in order:
        v = totals.get(s, 0) / a.calls / 1e6
        total += v
        print(f"| {s} | {v:.1f} |")
    print(f"| **total** | **{total:.1f}** |")
    left = totals.get(STAGES[0][0], 0) / a.calls / 1e6
    print(f"(left out: {left:.1f} M per call)")
    if a.top:
        for count, sym in sorted(rows, reverse=True)[: a.top]:
            print(f"{count / a.calls / 1e6:8.2f}  {stage_of(sym):<36} {sym[:140]}")


if __name__ == "__main__":
    main()
