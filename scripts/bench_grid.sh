#!/usr/bin/env bash
# The full benchmark grid of docs/benchmarks.md, in the order that gives the headline numbers
# first. Every method gets the same 2M-frame budget, at least twice the largest frames-to-solve
# of HACL on each task (issue 4). Resumable: run it again to continue (finished cells are
# skipped), in as many sittings as it takes. Then: sb3-hacl bench report docs/results/bench
set -euo pipefail
source "$(dirname "$0")/_venv.sh"
OUT="${OUT:-docs/results/bench}"
# The reproduction grid keeps the rule its committed cells ran under (first optimal check = solved).
BENCH=("$VENV/bin/sb3-hacl" bench run --out "$OUT" --max-parallel "${MAX_PARALLEL:-2}" --rule first-optimal)
"${BENCH[@]}" --tasks chain maze15 maze20 --methods hacl --seeds 0 1 2 3 4
"${BENCH[@]}" --tasks chain maze15 maze20 --methods hacl-nocl hacl-no2hl hacl-noabs hacl-random hacl-paper --seeds 0 1 2 3 4
"${BENCH[@]}" --tasks chain maze15 maze20 --methods ppo a2c dqn --flat-seeds 0 1 2 --flat-budget "${FLAT_BUDGET:-2000000}"
