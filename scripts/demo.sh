#!/usr/bin/env bash
# The main job: install sb3-hacl, train HACL (PPO executor, the graph planner's preset) on Maze15
# until its policy is exactly optimal (the 73-step path) and still so 200k frames later, or 2M
# frames pass, then evaluate the saved agent with SB3's evaluate_policy. Output in demo_out/:
# agent.zip, graph.png, metrics.csv, summary.json.
set -euo pipefail
source "$(dirname "$0")/_venv.sh"
"$VENV/bin/sb3-hacl" train --env HACL/Maze15-v0 --preset maze15-plan --algo ppo --seed 0 --timesteps 2000000 \
    --stop-on-solve --threads 1 --no-progress-bar --out demo_out --overwrite
"$VENV/bin/sb3-hacl" evaluate demo_out/agent.zip --episodes 20
