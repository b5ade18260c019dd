#!/usr/bin/env bash
# HACL+PPO on Montezuma's Revenge on a CUDA machine (SB3 picks the GPU by itself).
#   bash scripts/montezuma_gpu.sh            # the full run: 33M frames (the paper's 2500-point mark), seed 0
#   SEED=1 bash scripts/montezuma_gpu.sh     # another seed
#   SMOKE=1 bash scripts/montezuma_gpu.sh    # about ten minutes: steps/s and how far it got, then stop
#   METHOD=ppo-count bash scripts/montezuma_gpu.sh   # the baselines (ppo-count, ppo-rnd; docs/montezuma.md)
# Checkpoints every 500,000 steps; after an interruption, continue with:
#   .venv/bin/sb3-hacl train --resume runs/montezuma-gpu-seed0
# (the baselines: run the same command again; it continues from the last checkpoint)
# Set TORCH_SPEC to a CUDA build of torch for the machine (e.g. TORCH_SPEC=torch) on a fresh venv.
set -euo pipefail
export TORCH_SPEC="${TORCH_SPEC:-torch}"
EXTRAS="${EXTRAS:-extra}"
source "$(dirname "$0")/_venv.sh"
SEED="${SEED:-0}"
METHOD="${METHOD:-hacl}"
OUT="${OUT:-runs/montezuma-gpu-seed$SEED}"
FRAMES=33000000
if [ "${SMOKE:-0}" = "1" ]; then
    FRAMES="${SMOKE_FRAMES:-400000}"
    OUT="$OUT-smoke"
fi
"$PY" -c "import torch; print('torch', torch.__version__, 'cuda', torch.cuda.is_available())"
if [ "$METHOD" != "hacl" ]; then
    # the same PPO, image and life-loss episodes as HACL's executor, one JSON with the key-point curve
    start=$(date +%s)
    "$PY" -m sb3_hacl_bench.montezuma run --method "$METHOD" --seed "$SEED" --frames "$FRAMES" \
        --n-envs 10 --record-every 100000 --checkpoint-every 500000 --out "$OUT-baselines"
    end=$(date +%s)
    "$PY" -c "import json, sys; r = json.load(open(sys.argv[1])); print(json.dumps({'method': r['method'], 'frames': r['frames'], 'wall_seconds': int(sys.argv[2]), 'agent_steps_per_second': r['agent_steps_per_second'], 'first_reached': r['first_reached'], 'best_score': r['best_score']}, indent=1))" \
        "$OUT-baselines/$METHOD/seed$SEED.json" "$((end - start))"
    exit 0
fi
# Table B.4: 10 envs (1 HC-explore), executor step limit 300; the preset 'montezuma' holds the rest
start=$(date +%s)
"$VENV/bin/sb3-hacl" train --env ALE/MontezumaRevenge-v5 --preset montezuma --seed "$SEED" \
    --timesteps "$FRAMES" --n-envs 10 --vec-env subproc --checkpoint-freq 500000 \
    --eval-episodes 5 --no-progress-bar --out "$OUT"
end=$(date +%s)
"$PY" - "$OUT" "$start" "$end" <<'PY'
import csv, json, sys
out, start, end = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
summary = json.load(open(f"{out}/summary.json"))
rows = list(csv.DictReader(open(f"{out}/metrics.csv")))
last = {k: v for k, v in rows[-1].items() if v} if rows else {}
keys = [k for k in last if k.startswith("hacl/keypoint/") or k in ("hacl/rooms_visited", "hacl/n_macros", "hacl/n_targets")]
print(json.dumps({"frames": summary["frames"], "wall_seconds": end - start,
                  "frames_per_second": round(summary["frames"] / max(end - start, 1), 1),
                  **{k: last[k] for k in keys}, "evaluation": summary["evaluation"]}, indent=1))
PY
