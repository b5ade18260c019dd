#!/usr/bin/env bash
# The recorded sweep of Montezuma's baselines (issue 17), before their real runs: ppo-count's beta
# and ppo-rnd's intrinsic coefficient, on a short budget, tuning seed 100 only (the reported runs
# use seeds 0-2). Two runs at a time, one torch thread each; every run is resumable
# (--checkpoint-every), so the script can be killed and run again. One folder per setting:
#   docs/results/montezuma-sweep/<method>@<name>=<value>/<method>/seed100.json
set -euo pipefail
EXTRAS="${EXTRAS:-extra}"
source "$(dirname "$0")/_venv.sh"
source scripts/_malloc.sh  # glibc's allocator: keep freed memory (1.24x faster)
OUT="${OUT:-docs/results/montezuma-sweep}"
PNG="${PNG:-montezuma_sweep.png}"  # the plot's name in docs/img (another OUT: another name)
FRAMES="${FRAMES:-250000}"
SETTINGS="${SETTINGS:-ppo-count:beta=0.003 ppo-count:beta=0.01 ppo-count:beta=0.03 ppo-rnd:int_coef=0.5 ppo-rnd:int_coef=1.0 ppo-rnd:int_coef=2.0}"
for setting in $SETTINGS; do echo "$setting"; done | xargs -P "${MAX_PARALLEL:-2}" -I{} sh -c \
    'm=$(echo {} | cut -d: -f1); p=$(echo {} | cut -d: -f2);
     "$0" -m sb3_hacl_bench.montezuma run --method "$m" --seed 100 --frames "$1" --threads 1 \
         --out "$2/$m@$p" --param "$p" --checkpoint-every 50000' \
    "$PY" "$FRAMES" "$OUT"
# one table and plot of every setting (HACL's key-aware study on seed 100 included)
"$PY" -m sb3_hacl_bench.montezuma report "$OUT"/*@* --md "$OUT/report.md" --img docs/img --png "$PNG"
