# Sourced by train.sh and test.sh: create .venv in the repository root and install the
# project into it when missing or when pyproject.toml changed since the last install.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
py="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    "$py" -m venv .venv
fi
stamp=.venv/.garl_warp_installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
    .venv/bin/python -m pip install -q --upgrade pip >/dev/null
    if ! .venv/bin/python -c "import torch" 2>/dev/null; then
        # Without an NVIDIA GPU take the CPU wheel first: a bare "torch" would pull a
        # multi-GB CUDA build that a CPU-only machine cannot use.
        if command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi -L >/dev/null 2>&1; then
            .venv/bin/python -m pip install -q torch
        else
            .venv/bin/python -m pip install -q "torch==2.13.0" || .venv/bin/python -m pip install -q torch
        fi
    fi
    .venv/bin/python -m pip install -q -e ".[test]"
    touch "$stamp"
fi
export PATH="$root/.venv/bin:$PATH"
