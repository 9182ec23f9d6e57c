#!/usr/bin/env bash
# scipy's Levenberg–Marquardt beside probecal's identification on the same
# touch log: the 180 calibration touches of
# `probecal simulate --per-plane 61 --calibration 60`, the aligned difference
# model, the 23 parameters of §5.5 (21 unknowns once the two motions plane
# differences cannot see are left at nominal).
#
# Builds a virtual environment with numpy and scipy from the package registry
# under target/bench-venv on first use (not needed by the tests), then runs
# scripts/bench/scipy_lm.py: it checks that both sides solve the same problem
# (numpy's forward kinematics against the logged locations, its H against
# central differences, its answer against `probecal identify --solver lm`),
# then times scipy `least_squares(method="lm")` with its analytic Jacobian and
# `cargo bench --bench identify -- aligned_difference_model` in interleaved
# rounds and prints the ratio per round and its median.
#
#   scripts/bench-scipy.sh [--rounds 4] [--repeats 30]
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/bench-venv
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c 'import numpy, scipy' 2>/dev/null; then
    python3 -m venv "$venv"
    "$venv/bin/python" -m pip install --quiet numpy scipy
fi
cargo build --quiet --release --bin probecal
cargo bench --quiet --bench identify --no-run
PROBECAL_BENCH_VENV=1 exec "$venv/bin/python" scripts/bench/scipy_lm.py "$@"
