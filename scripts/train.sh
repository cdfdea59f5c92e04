#!/usr/bin/env bash
# Set up .venv (first run only) and train GARL on kaist-like. Extra arguments pass through
# to `garl-warp train` (e.g. --method garl-no-e --num-worlds 64 --iterations 50).
source "$(dirname "${BASH_SOURCE[0]}")/_venv.sh"
if python -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)"; then
    budget=()  # GPU: the defaults (4096 worlds, 300 iterations)
else
    # A 2-core CPU: a budget that ends within 15 minutes, set-up included.
    budget=(--num-worlds 16 --hidden 32 --epochs 2 --iterations 400 --max-minutes 11)
fi
exec garl-warp train --method garl --map kaist-like "${budget[@]}" "$@"
