#!/usr/bin/env bash
# The whole GPU measurement in one go: the test suite on CUDA (parity cases included), the
# per-stage profile, `bench all` up to 65536 worlds and `bench train`. Logs and JSON go to
# the folder given as the first argument (default gpu-results/). Expects garl_warp and
# warp-lang importable (an installed .venv, or PYTHONPATH set to a source checkout).
set -uo pipefail
out="${1:-gpu-results}"
mkdir -p "$out"
export PYTHONUNBUFFERED=1
py="${PYTHON:-python3}"
nvidia-smi -L | tee "$out/card.txt"
"$py" -c "import warp, torch; print('warp', warp.__version__, 'torch', torch.__version__)" | tee -a "$out/card.txt"
part="${PARTS:-tests,profile,bench,train}"
if [[ ",$part," == *",tests,"* ]]; then
    timeout "${TEST_TIMEOUT:-240}" "$py" -m pytest -q -p no:cacheprovider ${PYTEST_ARGS:--n 8} ${TESTS:-tests} -rf 2>&1 | tail -60 | tee "$out/pytest.log"
fi
if [[ ",$part," == *",profile,"* ]]; then
    "$py" -m garl_warp.bench.profile --device cuda --worlds 4096,65536 --out "$out/profile.json" 2>&1 | tee "$out/profile.log"
fi
if [[ ",$part," == *",bench,"* ]]; then
    timeout "${BENCH_TIMEOUT:-330}" "$py" -m garl_warp bench all --worlds "${WORLDS:-1,256,4096,16384,65536,131072}" \
        --parts "${BENCH_PARTS:-backends,scaling,policy,table4}" --out "$out/bench.json" 2>&1 | grep -v "^Module " | tee "$out/bench.log"
fi
if [[ ",$part," == *",train,"* ]]; then
    timeout "${TRAIN_TIMEOUT:-200}" "$py" -m garl_warp bench train --train-worlds 2048 --train-iterations 5 \
        --out "$out/train.json" 2>&1 | grep -v "^Module " | tee "$out/train.log"
fi
