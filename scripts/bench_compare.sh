#!/usr/bin/env bash
# The comparison of docs/benchmarks.md: HACL with the graph planner against the exploration
# baselines, under the stays-solved rule, with the same budget for every method. Most important
# cells first; resumable (finished cells are skipped), in as many sittings as it takes.
# The baselines' settings come from scripts/sweep_baselines.sh. Then: sb3-hacl bench report docs/results/bench
set -euo pipefail
source "$(dirname "$0")/_venv.sh"
OUT="${OUT:-docs/results/bench}"
BENCH=("$VENV/bin/sb3-hacl" bench run --out "$OUT" --max-parallel "${MAX_PARALLEL:-2}")
SEEDS=(0 1 2 3 4 5 6 7 8 9)
ROBUSTNESS=$("$VENV/bin/python" -c "from sb3_hacl_bench.tasks import TASKS; print(' '.join(t for t, s in TASKS.items() if s.robustness))")
# headline: the mazes and the chain, 10 seeds, 2M frames
"${BENCH[@]}" --tasks maze15 maze20 --methods hacl-plan ppo-count --seeds "${SEEDS[@]}" --budget 2000000
"${BENCH[@]}" --tasks chain --methods hacl rppo-count --seeds "${SEEDS[@]}" --budget 2000000
# robustness: 10 generated layouts per size that no preset saw, one run each
"${BENCH[@]}" --tasks $ROBUSTNESS --methods hacl-plan ppo-count --seeds 0 --budget 2000000
# scale: Maze30 and Maze40, 3 seeds, 5M frames
"${BENCH[@]}" --tasks maze30 maze40 --methods hacl-plan ppo-count --seeds 0 1 2 --budget 5000000
# the other baselines
"${BENCH[@]}" --tasks maze15 maze20 --methods ppo-rnd dqn-her --seeds "${SEEDS[@]}" --budget 2000000
# Maze15 again at a 3,000-step check resolution (its 12,000-step one cannot resolve the gap)
"$VENV/bin/sb3-hacl" bench run --out docs/results/bench-resolution --max-parallel "${MAX_PARALLEL:-2}" \
    --tasks maze15 --methods hacl-plan ppo-count --seeds "${SEEDS[@]}" --budget 2000000 --check-freq 3000
# MiniGrid on fixed layouts, 3 seeds, 2M frames
"${BENCH[@]}" --tasks fourrooms multiroom4 --methods hacl-explore hacl-plan ppo-count ppo --seeds 0 1 2 --budget 2000000
# continuous actions: PointMaze Medium (3 seeds) and PointMaze15, 500k frames, checks every 25,000 steps
"${BENCH[@]}" --tasks pointmaze-medium --methods hacl-sac sac-her sac sac-count --seeds 0 1 2 --budget 500000 --check-freq 25000
"${BENCH[@]}" --tasks pointmaze15 --methods hacl-sac sac-her sac sac-count --seeds 0 1 2 --budget 500000 --check-freq 25000
