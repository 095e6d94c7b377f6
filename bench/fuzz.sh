#!/bin/sh
# The long fuzz run (docs/reliability.md): the in-process properties of crates/cli/tests/fuzz.rs with
# PROPTEST_CASES cases each, then RUNS whole-binary runs on mutated inputs under `ulimit -v 4194304` and a
# 30 s timeout (bench/fuzz_cli.py). Usage: sh bench/fuzz.sh [CASES] [RUNS]
set -e
CASES=${1:-100000}
RUNS=${2:-1000}
cd "$(dirname "$0")/.."
cargo build --release -p servograsp
PROPTEST_CASES=$CASES cargo test --release -p servograsp --test fuzz -- --test-threads 1
python3 bench/fuzz_cli.py --bin target/release/servograsp --runs "$RUNS" --timeout 30
