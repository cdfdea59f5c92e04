#!/usr/bin/env bash
# Set up .venv (first run only), train GARL on kaist-like, then evaluate the kept model
# (best.pt) on 50 held-out episodes with random and greedy on the same episodes. Extra
# arguments pass through to `garl-warp train` (e.g. --method garl-no-e --seed 1).
source "$(dirname "${BASH_SOURCE[0]}")/_venv.sh"
if python -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)"; then
    budget=()  # GPU: the defaults (4096 worlds, 300 iterations)
else
    # A CPU: 120 iterations x 16 worlds (192k world-steps) or 14 minutes, whichever comes
    # first (a 2-core box stops after about 60: benchmarks/results/trainsh-cpu-2core.json;
    # docs/learning.md). --max-minutes covers training and the evaluation after it (training
    # stops early enough for the evaluation's estimated time); 14 leaves a minute of the 15
    # for start-up on a loaded box.
    budget=(--num-worlds 16 --hidden 32 --epochs 4 --iterations 120 --max-minutes 14)
fi
exec garl-warp train --method garl --map kaist-like --eval-episodes 50 "${budget[@]}" "$@"
