#!/usr/bin/env bash
# The whole GPU measurement in one go: the test suite on CUDA (parity cases included), the
# per-stage profile, `bench all` up to 65536 worlds, `bench train`, a probe of training
# runs side by side on the one card, and the Table III learning benchmark (docs/learning.md). Logs and JSON go to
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
    timeout "${BENCH_TIMEOUT:-330}" "$py" -m garl_warp bench all --worlds "${WORLDS:-1,256,4096,16384,65536,131072}" ${DEVICES:+--devices $DEVICES} \
        --parts "${BENCH_PARTS:-backends,scaling,policy,table4}" --out "$out/bench.json" 2>&1 | grep -v "^Module " | tee "$out/bench.log"
fi
if [[ ",$part," == *",train,"* ]]; then
    timeout "${TRAIN_TIMEOUT:-200}" "$py" -m garl_warp.bench.train_bench --worlds 2048 --iterations "${TRAIN_ITERATIONS:-5}" \
        --methods "${TRAIN_METHODS:-garl,garl-no-mc,garl-no-e,garl-no-mc-e}" --device cuda --out "$out/train.json" 2>&1 | grep -v "^Module " | tee "$out/train.log"
fi
if [[ ",$part," == *",probe,"* ]]; then
    # Seconds per training iteration at the learning benchmark's size: one run alone, then
    # PROBE_JOBS runs at once (the learning part's --jobs), with their peak memory.
    w="${LEARN_WORLDS:-1024}"
    timeout "${PROBE_TIMEOUT:-150}" "$py" -m garl_warp.bench.train_bench --worlds "$w" --iterations 3 \
        --methods garl,garl-no-mc-e --device cuda --out "$out/probe-1.json" 2>&1 | grep -v "^Module " | tee "$out/probe.log"
    for j in $(seq 1 "${PROBE_JOBS:-10}"); do
        timeout "${PROBE_TIMEOUT:-150}" "$py" -m garl_warp.bench.train_bench --worlds "$w" --iterations 3 \
            --methods garl --device cuda --seed "$j" --out "$out/probe-par-$j.json" > "$out/probe-par-$j.log" 2>&1 &
    done
    sleep 45; nvidia-smi --query-gpu=memory.used,utilization.gpu --format=csv | tee -a "$out/probe.log"
    wait
    grep -h "world-steps/s" "$out"/probe-par-*.log | tee -a "$out/probe.log"
fi
if [[ ",$part," == *",learn,"* ]]; then
    # Table III on each map: 4 methods x LEARN_SEEDS seeds, LEARN_JOBS runs at a time, each
    # capped at LEARN_MINUTES of training; γ per campus as the authors set it.
    for m in ${LEARN_MAPS:-kaist-like:0.8 ucla-like:0.7}; do
        timeout "${LEARN_TIMEOUT:-570}" "$py" -m garl_warp bench learn --device cuda --map "${m%:*}" \
            --learn-worlds "${LEARN_WORLDS:-1024}" --seeds "${LEARN_SEEDS:-5}" --jobs "${LEARN_JOBS:-10}" \
            --world-steps "${LEARN_WORLD_STEPS:-2e7}" --methods "${LEARN_METHODS:-garl,garl-no-e,garl-no-mc,garl-no-mc-e}" \
            --set gamma="${m#*:}" --set max_minutes="${LEARN_MINUTES:-4}" ${LEARN_SET:-} --eval-episodes 100 \
            --out "$out/learn-${m%:*}.json" --plot "$out/learn-${m%:*}.png" 2>&1 | grep -v "^Module " | tee "$out/learn-${m%:*}.log"
    done
fi
