#!/usr/bin/env bash
# Install sb3-hacl with its test, zoo and bench extras (rl-zoo3 and Ray are tested too), lint and
# type-check it, and run the default test suite (slow tests excluded).
# Extra arguments go to pytest, e.g. `bash scripts/test.sh -m slow` for the learning checks.
set -euo pipefail
EXTRAS="${EXTRAS:-tests,zoo,bench}"
source "$(dirname "$0")/_venv.sh"
"$PY" -m ruff check .
"$PY" -m mypy sb3_hacl
"$PY" -m pytest "$@"
