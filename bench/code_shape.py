#!/usr/bin/env python3
"""Measures the shape of the workspace's Rust code against the limits of DEVELOPERS.md.

- Functions longer than a limit (default 80 lines, from the `fn` line to its closing brace) in the non-test
  library and binary sources (`crates/*/src`, without `tests.rs` files and `#[cfg(test)]` modules).
- Cycles among each crate's top-level modules: module `a` uses `b` when the non-test text of `a` (its file, or
  its folder) names `crate::b`, or `super::b` from a top-level file.

Usage: `python3 bench/code_shape.py [--limit 80] [--check]`. With `--check` it exits 1 when a function is over the
limit or a cycle exists. Needs only Python 3.
"""

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FN = re.compile(r"^\s*(?:pub(?:\([^)]*\))?\s+)?(?:const\s+)?(?:async\s+)?(?:unsafe\s+)?(?:extern\s+\"C\"\s+)?fn\s+(\w+)")


def strip_line(line, state):
    """The line without comments and string contents; `state` carries block comments across lines."""
    out, i = [], 0
    while i < len(line):
        if state["block"]:
            end = line.find("*/", i)
            if end < 0:
                return "".join(out)
            state["block"], i = False, end + 2
        elif line.startswith("//", i):
            break
        elif line.startswith("/*", i):
            state["block"], i = True, i + 2
        elif line[i] == '"':
            j = i + 1
            while j < len(line) and line[j] != '"':
                j += 2 if line[j] == "\\" else 1
            out.append('""')
            i = j + 1
        elif line[i] == "'" and i + 2 < len(line) and (line[i + 2] == "'" or line[i + 1] == "\\"):
            end = line.find("'", i + 2)
            out.append("' '")
            i = end + 1 if end > 0 else len(line)
        else:
            out.append(line[i])
            i += 1
    return "".join(out)


def code_lines(path):
    """The file's lines stripped of comments and strings, with `#[cfg(test)]` items blanked."""
    state, lines = {"block": False}, []
    for raw in path.read_text(encoding="utf-8").splitlines():
        lines.append(strip_line(raw, state))
    return blank_test_items(lines)


def blank_test_items(lines):
    """Blanks the item that follows each `#[cfg(test)]` (a test module or function)."""
    out, i = list(lines), 0
    while i < len(out):
        if "#[cfg(test)]" in out[i]:
            depth, j, opened = 0, i + 1, False
            while j < len(out):
                depth += out[j].count("{") - out[j].count("}")
                opened = opened or "{" in out[j]
                if (opened and depth <= 0) or (not opened and out[j].rstrip().endswith(";")):
                    break
                j += 1
            for k in range(i, min(j + 1, len(out))):
                out[k] = ""
            i = j
        i += 1
    return out


def long_functions(path, limit):
    """(name, first line, length) of each function in the file longer than `limit` lines."""
    lines, found = code_lines(path), []
    for i, line in enumerate(lines):
        m = FN.match(line)
        if not m:
            continue
        depth, opened = 0, False
        for j in range(i, len(lines)):
            depth += lines[j].count("{") - lines[j].count("}")
            if "{" in lines[j]:
                opened = True
            if not opened and lines[j].rstrip().endswith(";"):
                break
            if opened and depth <= 0:
                if j - i + 1 > limit:
                    found.append((m.group(1), i + 1, j - i + 1))
                break
    return found


def source_files(crate):
    for path in sorted((crate / "src").rglob("*.rs")):
        if path.name != "tests.rs" and "tests" not in path.relative_to(crate / "src").parts[:-1]:
            yield path


def top_module(crate_src, path):
    rel = path.relative_to(crate_src)
    if len(rel.parts) == 1:
        return None if rel.stem in ("lib", "main") else rel.stem
    return rel.parts[0]


def module_graph(crate):
    src, graph = crate / "src", {}
    for path in source_files(crate):
        module = top_module(src, path)
        if module is None:
            continue
        text = "\n".join(code_lines(path))
        targets = set(re.findall(r"\bcrate::(\w+)", text))
        if len(path.relative_to(src).parts) == 1:
            targets |= set(re.findall(r"\bsuper::(\w+)", text))
        graph.setdefault(module, set()).update(t for t in targets if t != module)
    modules = set(graph)
    return {m: {t for t in ts if t in modules} for m, ts in graph.items()}


def cycles(graph):
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--limit", type=int, default=80)
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args()
    crates = sorted(p.parent for p in (ROOT / "crates").glob("*/Cargo.toml"))
    long = []
    for crate in crates:
        for path in source_files(crate):
            for name, line, length in long_functions(path, args.limit):
                long.append((length, f"{path.relative_to(ROOT)}:{line}", name))
    print(f"functions over {args.limit} lines: {len(long)}")
    for length, place, name in sorted(long, reverse=True):
        print(f"  {length:4d}  {name}  {place}")
    found = [(crate.name, comp) for crate in crates for comp in cycles(module_graph(crate))]
    print(f"module cycles: {len(found)}")
    for crate, comp in found:
        print(f"  {crate}: {' <-> '.join(comp)}")
    return 1 if args.check and (long or found) else 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BrokenPipeError:
        sys.exit(0)
