#!/usr/bin/env python3
"""Checks that every crate's `[dependencies]` hold to the table of docs/ARCHITECTURE.md.

For each crate under `crates/`:
- the table has a row for it;
- each project crate it depends on is one the table allows ("may import": a list of crates, "all of the above",
  or "all of the above but X"), and comes above it in the table (so the data flow has no cycle);
- each dependency it declares (project or third-party) is named in its sources (an unused dependency is an error).

Exit 0 when all hold; otherwise one line per violation on stderr and exit 1. Needs only Python 3.11.
"""

import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def table_rows(text):
    """The (crate, may_import) rows of the crate table, in order."""
    rows = []
    for line in text.splitlines():
        m = re.match(r"^\|\s*`([a-z0-9_-]+)`[^|]*\|[^|]*\|([^|]*)\|\s*$", line)
        if m:
            rows.append((m.group(1), m.group(2).strip()))
    return rows


def allowed_imports(rows, index, project):
    """The project crates that the row at `index` may import."""
    rule = rows[index][1]
    above = [name for name, _ in rows[:index]]
    m = re.match(r"all of the above(?: but (.*))?$", rule)
    if m:
        excluded = set(re.findall(r"[a-z0-9_]+", m.group(1) or ""))
        return {name for name in above if name not in excluded}
    named = set(re.findall(r"[a-z0-9_]+", rule))
    return {name for name in above if name in named and name in project}


def dependency_names(manifest):
    """The `[dependencies]` keys of a Cargo.toml (the names used in code)."""
    return list(manifest.get("dependencies", {}).keys())


def used_in_sources(crate_dir, dep, optional):
    """Whether the crate's sources name `dep` (as `dep::` or `use dep`): under src/, or for an optional
    dependency (a feature for examples or benches) anywhere in the crate."""
    ident = dep.replace("-", "_")
    pattern = re.compile(
        r"\b" + re.escape(ident) + r"\s*::|\buse\s+" + re.escape(ident) + r"\b|extern\s+crate\s+" + re.escape(ident)
    )
    root = crate_dir if optional else crate_dir / "src"
    for path in root.rglob("*.rs"):
        if "target" not in path.parts and pattern.search(path.read_text(encoding="utf-8")):
            return True
    return False


def main():
    rows = table_rows((ROOT / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8"))
    names = [name for name, _ in rows]
    crates = {}
    for manifest_path in sorted((ROOT / "crates").glob("*/Cargo.toml")):
        manifest = tomllib.loads(manifest_path.read_text(encoding="utf-8"))
        crates[manifest_path.parent.name] = (manifest_path.parent, manifest)
    project = set(crates)
    errors = []
    for crate, (crate_dir, manifest) in crates.items():
        if crate not in names:
            errors.append(f"docs/ARCHITECTURE.md has no row for crate `{crate}`")
            continue
        allowed = allowed_imports(rows, names.index(crate), project)
        for dep in dependency_names(manifest):
            if dep in project and dep not in allowed:
                errors.append(f"crates/{crate}/Cargo.toml: depends on `{dep}`, which its row in docs/ARCHITECTURE.md does not allow")
            spec = manifest["dependencies"][dep]
            optional = isinstance(spec, dict) and spec.get("optional", False)
            if not used_in_sources(crate_dir, dep, optional):
                errors.append(f"crates/{crate}/Cargo.toml: declares `{dep}` but no source file under src/ uses it")
    for name in names:
        if name not in project:
            errors.append(f"docs/ARCHITECTURE.md has a row for `{name}`, which is not a crate under crates/")
    for line in errors:
        print(line, file=sys.stderr)
    if not errors:
        print(f"architecture: {len(crates)} crates hold to docs/ARCHITECTURE.md")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
