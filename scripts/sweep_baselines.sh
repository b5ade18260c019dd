#!/usr/bin/env bash
# The baselines' tuning sweeps (docs/baselines.md), on tuning seeds that no reported run uses
# (100-102; 100-101 for the slower RND, HER and RecurrentPPO), with the benchmark's stays-solved
# rule and a 2M budget (1M for the slower three). One folder per setting under
# docs/results/sweeps/<task>/<method>@<name>=<value>/. Resumable like the grid. Then:
# python -m sb3_hacl_bench.sweep docs/results/sweeps   (the table the defaults were chosen from)
set -euo pipefail
source "$(dirname "$0")/_venv.sh"
OUT="${OUT:-docs/results/sweeps}"
BENCH=("$VENV/bin/sb3-hacl" bench run --out "$OUT" --max-parallel "${MAX_PARALLEL:-2}")
sweep() {  # sweep "SEEDS" BUDGET "TASKS" METHOD NAME VALUE...
    local seeds=$1 budget=$2 tasks=$3 method=$4 name=$5
    shift 5
    for value in "$@"; do
        "${BENCH[@]}" --seeds $seeds --budget "$budget" --tasks $tasks --methods "$method" --param "$name=$value"
    done
}
case "${1:-all}" in
    count|all) sweep "100 101 102" 2000000 "maze15 maze20" ppo-count beta 0.01 0.03 0.1 0.3 ;;&
    rnd|all) sweep "100 101" 1000000 "maze15 maze20" ppo-rnd int_coef 0.3 1 3 ;;&
    her|all) sweep "100 101" 1000000 "maze15 maze20" dqn-her n_sampled_goal 2 4 8 ;;&
    rppo|all) sweep "100 101" 1000000 "chain" rppo-count beta 0.03 0.1 0.3 ;;
    *) ;;
esac
