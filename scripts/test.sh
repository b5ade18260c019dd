#!/usr/bin/env bash
# Install sb3-hacl with its test, zoo, bench and docs extras (rl-zoo3 and Ray are tested too), lint
# and type-check it, run the default test suite (slow tests excluded), build the documentation site
# with warnings as errors, and check the built wheel on its own (scripts/wheel_check.sh).
# Extra arguments go to pytest, e.g. `bash scripts/test.sh -m slow` for the learning checks.
set -euo pipefail
EXTRAS="${EXTRAS:-tests,zoo,bench,docs}"
source "$(dirname "$0")/_venv.sh"
"$PY" -m ruff check .
"$PY" -m mypy sb3_hacl benchmarks/sb3_hacl_bench
"$PY" -m pytest "$@"
# the documentation site, every warning an error (a broken reference fails here)
if [ "$#" -eq 0 ]; then
    site="$(mktemp -d)"
    "$PY" -m sphinx -W --keep-going -q -b html docs "$site"
    rm -rf "$site"
fi
# the wheel, installed on its own in a fresh environment, runs train, evaluate and plot (skip: WHEEL_CHECK=0)
if [ "${WHEEL_CHECK:-1}" != 0 ] && [ "$#" -eq 0 ]; then
    PY="$PY" bash scripts/wheel_check.sh
fi
