#!/bin/sh
# The long fuzz run (docs/reliability.md): the in-process properties of crates/cli/tests/fuzz.rs with
# PROPTEST_CASES cases each (the test profile: dependencies at opt-level 3), then RUNS whole-binary runs of
# each of `run`, `batch` and `locate` and EXTRA of each of `step`, `pose`, `align` and `plan` through the
# release binary on mutated inputs, under `ulimit -v 4194304` and a 30 s timeout (bench/fuzz_cli.py).
# Everything runs under `nice -n 19`. Usage: sh bench/fuzz.sh [CASES] [RUNS] [EXTRA]
set -e
CASES=${1:-100000}
RUNS=${2:-1000}
EXTRA=${3:-250}
cd "$(dirname "$0")/.."
nice -n 19 cargo build --release -p servograsp
PROPTEST_CASES=$CASES nice -n 19 cargo test -p servograsp --test fuzz -- --test-threads 1
nice -n 19 python3 bench/fuzz_cli.py --bin target/release/servograsp --runs "$RUNS" --extra "$EXTRA" --timeout 30
