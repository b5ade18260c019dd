#!/usr/bin/env bash
# The CPU benchmark of Montezuma's Revenge (docs/benchmarks.md): HACL+PPO over 3 seeds, plain PPO
# (same image, same settings), PPO with the count bonus on HACL's cells, PPO with RND, and random
# play, 1M agent steps (4M emulator frames) each, two runs at a time with one torch thread each
# (faster in total than one run on both cores). Finished runs are skipped, and a killed run
# continues from its last checkpoint (every CHECKPOINT agent steps) when the script runs again.
# Then the plot and table: docs/results/montezuma/report.md.
set -euo pipefail
EXTRAS="${EXTRAS:-extra}"  # opencv for the executor image
source "$(dirname "$0")/_venv.sh"
source scripts/_malloc.sh  # glibc's allocator: keep freed memory (1.24x faster)
OUT="${OUT:-docs/results/montezuma}"
FRAMES="${FRAMES:-1000000}"
CHECKPOINT="${CHECKPOINT:-100000}"
RUNS="${RUNS:-random:0 hacl:0 hacl:1 hacl:2 ppo:0 ppo-count:0 ppo-count:1 ppo-count:2 ppo-rnd:0 ppo-rnd:1 ppo-rnd:2}"
for run in $RUNS; do echo "$run"; done | xargs -P "${MAX_PARALLEL:-2}" -I{} sh -c \
    'm=$(echo {} | cut -d: -f1); s=$(echo {} | cut -d: -f2);
     "$0" -m sb3_hacl.bench.montezuma run --method "$m" --seed "$s" --frames "$1" --threads 1 --out "$2" \
         --checkpoint-every "$3"' \
    "$PY" "$FRAMES" "$OUT" "$CHECKPOINT"
"$PY" -m sb3_hacl.bench.montezuma report "$OUT" --img docs/img
