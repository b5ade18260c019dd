#!/usr/bin/env bash
# The main job: install sb3-hacl, seed state graphs of Maze15 from 200 random-walk episodes for
# three deltas (the paper's Section 5.2), and write their pictures to demo_out/.
set -euo pipefail
source "$(dirname "$0")/_venv.sh"
"$VENV/bin/sb3-hacl" delta --env HACL/Maze15-v0 --episodes 200 --deltas "sqrt(2)" 2 3 --seed 0 --out demo_out
echo "Pictures of the state graphs and their target sets: demo_out/graph_delta_*.png"
