#!/usr/bin/env bash
# The package as a user installs it: build the wheel and the sdist (python -m build), check them
# (twine check --strict), install the wheel (not the checkout) into a fresh virtual environment, and
# run the quick-start job there on a small budget with `sb3-hacl train`, `evaluate` and `plot`,
# from a folder outside the checkout. Called by scripts/test.sh; needs the build and twine of the
# tests extra. PY: the interpreter that has them (default: the project's .venv).
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PY:-${VENV:-.venv}/bin/python}"
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
"$PY" -m build --outdir "$scratch/dist" . >"$scratch/build.log" 2>&1 || { cat "$scratch/build.log"; exit 1; }
if grep -qE "Warning|!!" "$scratch/build.log"; then  # setuptools' warnings (its "byte-compiling is disabled" note is not one)
    grep -E -B2 -A2 "Warning|!!" "$scratch/build.log"
    echo "wheel check: the build printed warnings" >&2
    exit 1
fi
"$PY" -m twine check --strict "$scratch"/dist/*
# the listing goes to a file first: `unzip -l | grep -q` under pipefail fails at random once the
# listing outgrows one pipe write (grep exits at its match and unzip dies of SIGPIPE, status 141)
unzip -l "$scratch"/dist/*.whl >"$scratch/wheel.txt"
for data in sb3_hacl/envs/layouts/maze15.txt sb3_hacl/presets/maze.json; do
    if grep -q "$data" "$scratch/wheel.txt"; then :; else
        echo "wheel check: the wheel lacks $data" >&2
        exit 1
    fi
done
if grep -qE "sb3_hacl_bench|sb3_hacl/bench" "$scratch/wheel.txt"; then
    echo "wheel check: the wheel holds the benchmark, which lives beside the library (benchmarks/)" >&2
    exit 1
fi
"${PYTHON:-python3}" -m venv "$scratch/venv"
"$scratch/venv/bin/python" -m pip install --quiet --upgrade pip
"$scratch/venv/bin/python" -m pip install --quiet "${TORCH_SPEC:-torch==2.13.0}"
"$scratch/venv/bin/python" -m pip install --quiet "$scratch"/dist/*.whl
cd "$scratch"  # nothing of the checkout is importable from here
"$scratch/venv/bin/python" -c "import sb3_hacl, sys; assert '$scratch/venv' in sb3_hacl.__file__, sb3_hacl.__file__"
"$scratch/venv/bin/sb3-hacl" train --env HACL/Maze15-v0 --preset maze15-plan --timesteps 20000 --n-envs 2 \
    --eval-episodes 2 --no-progress-bar --threads 1 --out run >"$scratch/train.log"
"$scratch/venv/bin/sb3-hacl" evaluate run/agent.zip --episodes 2
"$scratch/venv/bin/sb3-hacl" plot run
for file in run/agent.zip run/summary.json run/metrics.csv run/graph.png run/plots/curves.png run/plots/targets.png run/plots/curriculum.png; do
    [ -s "$file" ] || { echo "wheel check: $file is missing" >&2; exit 1; }
done
echo "wheel check: built, checked, installed in a fresh environment, and trained, evaluated and plotted from it"
