#!/usr/bin/env bash
# The CPU benchmark of Montezuma's Revenge (docs/benchmarks.md): HACL+PPO over 3 seeds with the
# Table B.4 preset as printed, 3 with key-aware macro-states (--param key_macro_states=true) and
# 3 with the explorers' count bonus (--param explore_bonus=0.025, chosen on tuning seed 100),
# plain PPO (same image, same settings), PPO with the count bonus on HACL's cells (beta 0.01,
# chosen at 250k agent steps, and 0.03, chosen at 1M, in montezuma-count/), PPO with RND,
# and random play, 1M agent steps (4M emulator frames) each, two runs at a time with one torch
# thread each (faster in total than one run on both cores). Finished runs are skipped, and a
# killed run continues from its last checkpoint (every CHECKPOINT agent steps) when the script
# runs again. Then the plot and table: docs/results/montezuma/report.md.
# A run is FOLDER:METHOD:SEED[:NAME=VALUE], its JSON RESULTS/FOLDER/METHOD/seedSEED.json; a
# method's other settings go to a folder of their own (the report reads both).
set -euo pipefail
EXTRAS="${EXTRAS:-extra}"  # opencv for the executor image
source "$(dirname "$0")/_venv.sh"
source scripts/_malloc.sh  # glibc's allocator: keep freed memory (1.24x faster)
RESULTS="${RESULTS:-docs/results}"
FRAMES="${FRAMES:-1000000}"
CHECKPOINT="${CHECKPOINT:-100000}"
KEY=key_macro_states=true
BONUS=explore_bonus=0.025
COUNT=beta=0.03  # the count bonus's pick at 1M agent steps on tuning seed 100 (0.01 at 250k)
RUNS="${RUNS:-montezuma:random:0 montezuma:hacl:0 montezuma:hacl:1 montezuma:hacl:2 montezuma:ppo:0
    montezuma-key:hacl:0:$KEY montezuma-key:hacl:1:$KEY montezuma-key:hacl:2:$KEY
    montezuma:ppo-count:0 montezuma:ppo-count:1 montezuma:ppo-count:2
    montezuma:ppo-rnd:0 montezuma:ppo-rnd:1 montezuma:ppo-rnd:2
    montezuma-bonus:hacl:0:$BONUS montezuma-bonus:hacl:1:$BONUS montezuma-bonus:hacl:2:$BONUS
    montezuma-count:ppo-count:0:$COUNT montezuma-count:ppo-count:1:$COUNT montezuma-count:ppo-count:2:$COUNT}"
for run in $RUNS; do echo "$run"; done | xargs -P "${MAX_PARALLEL:-2}" -I{} sh -c \
    'f=$(echo {} | cut -d: -f1); m=$(echo {} | cut -d: -f2); s=$(echo {} | cut -d: -f3); p=$(echo {} | cut -s -d: -f4);
     "$0" -m sb3_hacl_bench.montezuma run --method "$m" --seed "$s" --frames "$1" --threads 1 --out "$2/$f" \
         --checkpoint-every "$3" ${p:+--param "$p"}' \
    "$PY" "$FRAMES" "$RESULTS" "$CHECKPOINT"
"$PY" -m sb3_hacl_bench.montezuma report "$RESULTS/montezuma" "$RESULTS/montezuma-key" "$RESULTS/montezuma-bonus" \
    "$RESULTS/montezuma-count" --img docs/img
