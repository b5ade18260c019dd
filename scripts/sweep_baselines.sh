#!/usr/bin/env bash
# The baselines' tuning sweeps (docs/baselines.md), on tuning seeds 100-102 that no reported
# run uses, with the benchmark's 2M budget and stays-solved rule. One folder per setting under
# docs/results/sweeps/<task>/<method>@<name>=<value>/. Resumable like the grid. Then:
# python -m sb3_hacl.bench.sweep docs/results/sweeps   (the table the defaults were chosen from)
set -euo pipefail
source "$(dirname "$0")/_venv.sh"
OUT="${OUT:-docs/results/sweeps}"
SEEDS=(${SEEDS:-100 101 102})
BENCH=("$VENV/bin/sb3-hacl" bench run --out "$OUT" --max-parallel "${MAX_PARALLEL:-2}" --seeds "${SEEDS[@]}")
sweep() {  # sweep TASKS METHOD NAME VALUE...
    local tasks=$1 method=$2 name=$3
    shift 3
    for value in "$@"; do
        "${BENCH[@]}" --tasks $tasks --methods "$method" --param "$name=$value"
    done
}
case "${1:-all}" in
    count|all) sweep "maze15 maze20" ppo-count beta 0.01 0.03 0.1 0.3 ;;&
    rnd|all) sweep "maze15 maze20" ppo-rnd int_coef 0.3 1 3 ;;&
    her|all) sweep "maze15 maze20" dqn-her n_sampled_goal 2 4 8 ;;&
    rppo|all) sweep "chain" rppo-count beta 0.01 0.03 0.1 0.3 ;;
    *) ;;
esac
