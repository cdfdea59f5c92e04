#!/usr/bin/env bash
# The whole GPU measurement, most valuable part first; every part writes its JSON into the
# output folder (first argument, default gpu-results/) as soon as it finishes, so a run cut
# short still leaves what it measured. Parts (PARTS, comma-separated, in this order):
#   tests    the suite on CUDA (parity on both presets, graph step vs plain launches) -> pytest.json
#   profile  per-stage time of a step                                                  -> profile.json
#   bench    `bench all`, one part at a time (BENCH_PARTS): backends (warp graph / plain, torch,
#            NumPy reference), table4, policy, scaling                              -> bench-PART.json
#   train    training iterations of GARL and the ablations, one run                    -> train.json
#   population  one run alone vs populations of POPULATIONS runs in one process        -> population.json
#   probe    one run alone vs PROBE_JOBS runs side by side on the card                 -> probe-*.json
#   learn    the Table III learning benchmark on each map                              -> learn-MAP.json
#   transfer the best transfer recipe at the card's budget: trained on kaist-like layouts,
#            evaluated on kaist (where the real data is beside the checkout) and ucla-like,
#            beside GARL trained on kaist at the same budget  -> learn-transfer-MAP.json,
#            transfer.json, transfer-runs.tgz (every run's folder, for --add-transfer; with
#            TRANSFER_RUN_DIR the folders stay there too, and a rerun continues them)
#   maddpg   MADDPG's fixes for its collapse, each measured: the reference behaviour, all
#            fixes, all but one, all with 4x and 10x the replay ratio and with the UGV entropy
#            bonus, MADDPG_SEEDS seeds each at the train.sh budget (MADDPG_VARIANTS picks
#            some by name)                                                              -> maddpg.json
#   tune     every method through the tuning grid at the train.sh budget, one process per
#            step size of a method (TUNE_SPLIT=lr, the default; =method: one per method) and
#            per setting and seed for methods that train run by run (=method: per setting),
#            TUNE_JOBS at a time; a rerun skips the pieces whose JSON is in OUT/tune (or in
#            TUNE_PIECES, copied there first)                                       -> tune.json
#   soak     SOAK_STEPS world-steps of random actions, every check, memory drift       -> soak.json
# Expects garl_warp and warp-lang importable (an installed .venv, or PYTHONPATH set to a
# source checkout); GARL_WARP_COMMIT names the commit that runs (`git rev-parse --short HEAD`
# of the tree that runs; it wins over a .git found there, which may be stale). Afterwards:
#   python -m garl_warp.bench.gpu_record OUT... --commit SHA --out benchmarks/results/NAME.json
set -uo pipefail
out="${1:-gpu-results}"
mkdir -p "$out"
export PYTHONUNBUFFERED=1
py="${PYTHON:-python3}"
part="${PARTS:-tests,profile,bench,train}"
has() { [[ ",$part," == *",$1,"* ]]; }
stamp() { echo "{\"part\": \"$1\", \"rc\": $2, \"seconds\": $3}" >> "$out/parts.jsonl"; }
"$py" - "$out/card.json" <<'PY'
import json, os, subprocess, sys
import torch, warp
q = subprocess.run(["nvidia-smi", "--query-gpu=name,driver_version,memory.total,clocks.max.sm",
                    "--format=csv,noheader"], capture_output=True, text=True).stdout.strip()
rec = {"nvidia_smi": q.splitlines(), "torch": torch.__version__, "warp": warp.__version__,
       "cuda_device": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
       "commit": os.environ.get("GARL_WARP_COMMIT", "unknown")}
json.dump(rec, open(sys.argv[1], "w"), indent=1)
print(rec)
PY
if has tests; then
    t0=$SECONDS
    timeout "${TEST_TIMEOUT:-240}" "$py" -m pytest -q -p no:cacheprovider ${PYTEST_ARGS:--n 8} ${TESTS:-tests} \
        -rfs --junitxml="$out/pytest.xml" 2>&1 | tail -40 | tee "$out/pytest.log"
    rc=${PIPESTATUS[0]}
    "$py" - "$out/pytest.xml" "$out/pytest.json" <<'PY'
import json, sys, xml.etree.ElementTree as ET
try:
    root = ET.parse(sys.argv[1]).getroot()
except (OSError, ET.ParseError) as e:
    json.dump({"error": f"no junit file: {e}"}, open(sys.argv[2], "w")); sys.exit()
cases, out = root.iter("testcase"), {"passed": [], "failed": [], "skipped": []}
for c in cases:
    name = f"{c.get('classname')}::{c.get('name')}"
    kind = "failed" if c.find("failure") is not None or c.find("error") is not None else (
        "skipped" if c.find("skipped") is not None else "passed")
    out[kind].append(name)
summary = {k: len(v) for k, v in out.items()}
cuda = [n for n in out["passed"] if "cuda" in n or "graph" in n]
json.dump({"summary": summary, "cuda_passed": cuda, "failed": out["failed"],
           "skipped": out["skipped"]}, open(sys.argv[2], "w"), indent=1)
print(summary, "cuda/graph cases passed:", len(cuda))
PY
    stamp tests "$rc" $((SECONDS - t0))
fi
if has profile; then
    t0=$SECONDS
    timeout 120 "$py" -m garl_warp.bench.profile --device cuda --worlds 1024,65536 --out "$out/profile.json" 2>&1 \
        | grep -v "^Module " | tee "$out/profile.log"
    stamp profile "${PIPESTATUS[0]}" $((SECONDS - t0))
fi
if has bench; then
    # One `bench all` per part, so each part's JSON exists as soon as that part is done.
    for bp in ${BENCH_PARTS:-backends table4 policy scaling}; do
        t0=$SECONDS
        timeout "${BENCH_TIMEOUT:-330}" "$py" -m garl_warp bench all --worlds "${WORLDS:-1,1024,4096,16384,65536,131072}" \
            ${DEVICES:+--devices $DEVICES} --parts "$bp" --out "$out/bench-$bp.json" \
            2>&1 | grep -v "^Module " | tee "$out/bench-$bp.log"
        stamp "bench-$bp" "${PIPESTATUS[0]}" $((SECONDS - t0))
    done
fi
if has train; then
    t0=$SECONDS
    timeout "${TRAIN_TIMEOUT:-200}" "$py" -m garl_warp.bench.train_bench --worlds "${TRAIN_WORLDS:-2048}" \
        --iterations "${TRAIN_ITERATIONS:-5}" --methods "${TRAIN_METHODS:-garl,garl-no-mc,garl-no-e,garl-no-mc-e}" \
        --device cuda --out "$out/train.json" 2>&1 | grep -v "^Module " | tee "$out/train.log"
    stamp train "${PIPESTATUS[0]}" $((SECONDS - t0))
fi
if has population; then
    # R runs of POP_WORLDS worlds each in one process against one run alone: the aggregate
    # training world-steps/s of a population. At about 7.5 MB per world (GARL, hidden 64;
    # docs/benchmarks.md) 8 x 1,024 worlds fit an 80 GB card; 20 x 1,024 fit neither an 80 GB
    # nor a 141 GB one.
    t0=$SECONDS
    timeout "${POP_TIMEOUT:-300}" "$py" -m garl_warp bench train --methods "${POP_METHOD:-garl}" \
        --populations "${POPULATIONS:-1,4,8}" --train-worlds "${POP_WORLDS:-1024}" \
        --train-iterations "${POP_ITERATIONS:-3}" --device cuda ${POP_SET:-} \
        --out "$out/population.json" 2>&1 | grep -v "^Module " | tee "$out/population.log"
    stamp population "${PIPESTATUS[0]}" $((SECONDS - t0))
fi
if has probe; then
    # Seconds per training iteration at the learning benchmark's size: one run alone, then
    # PROBE_JOBS runs at once (the learning part's --jobs), with their peak memory.
    t0=$SECONDS
    w="${LEARN_WORLDS:-1024}"
    timeout "${PROBE_TIMEOUT:-150}" "$py" -m garl_warp.bench.train_bench --worlds "$w" --iterations 3 \
        --methods garl --device cuda --out "$out/probe-1.json" 2>&1 | grep -v "^Module " | tee "$out/probe.log"
    for j in $(seq 1 "${PROBE_JOBS:-10}"); do
        timeout "${PROBE_TIMEOUT:-150}" "$py" -m garl_warp.bench.train_bench --worlds "$w" --iterations 3 \
            --methods garl --device cuda --seed "$j" --out "$out/probe-par-$j.json" > "$out/probe-par-$j.log" 2>&1 &
    done
    sleep 45; nvidia-smi --query-gpu=memory.used,utilization.gpu --format=csv | tee -a "$out/probe.log"
    wait
    grep -h "world-steps/s" "$out"/probe-par-*.log | tee -a "$out/probe.log"
    stamp probe 0 $((SECONDS - t0))
fi
if has learn; then
    # Table III on each map: LEARN_METHODS x LEARN_SEEDS seeds, LEARN_JOBS runs at a time,
    # each capped at LEARN_MINUTES of training; γ per campus as the authors set it.
    for m in ${LEARN_MAPS:-kaist-like:0.8 ucla-like:0.7}; do
        t0=$SECONDS
        timeout "${LEARN_TIMEOUT:-570}" "$py" -m garl_warp bench learn --device cuda --map "${m%:*}" \
            --learn-worlds "${LEARN_WORLDS:-1024}" --seeds "${LEARN_SEEDS:-5}" --jobs "${LEARN_JOBS:-10}" \
            --world-steps "${LEARN_WORLD_STEPS:-2e7}" --methods "${LEARN_METHODS:-garl,garl-no-e,garl-no-mc,garl-no-mc-e}" \
            --set gamma="${m#*:}" --set max_minutes="${LEARN_MINUTES:-4}" ${LEARN_SET:-} \
            --eval-episodes "${LEARN_EVAL_EPISODES:-100}" \
            --out "$out/learn-${m%:*}.json" --plot "$out/learn-${m%:*}.png" 2>&1 | grep -v "^Module " | tee "$out/learn-${m%:*}.log"
        stamp "learn-${m%:*}" "${PIPESTATUS[0]}" $((SECONDS - t0))
    done
fi
if has transfer; then
    # README "The real campus kaist": many kaist-like layouts (one per iteration), the
    # relative memory scale and the stay mask, the recipe that transferred best at
    # scripts/train.sh's budget, here with TRANSFER_WORLDS worlds per run (16 there) over the
    # same 120 iterations; then GARL on kaist itself (the train.sh runs' settings) at the same
    # budget, the transfer score's denominator. Without the real data (../shared/maps) the
    # kaist runs are skipped and the kept runs get kaist later:
    #   python -m garl_warp.bench.learn_bench --add-transfer kaist OUT.json RESULT.json CKPT...
    # The runs' folders stay in TRANSFER_RUN_DIR where it is set (the part rerun with the
    # same folder continues them: a run longer than one call), else they go into the archive.
    rdir="${TRANSFER_RUN_DIR:-$out/transfer-runs}"
    w="${TRANSFER_WORLDS:-256}"
    steps=$((w * 100 * 120))
    has_kaist=$("$py" -c "from garl_warp.maps.real import REAL; print(int(REAL['kaist'].path.exists()))")
    maps="ucla-like"; [[ "$has_kaist" == 1 ]] && maps="kaist,ucla-like"
    declare -A tset=(
        [kaist-like]="--set map_seeds=120 --set ugv_memory_scale=relative --set ugv_stay_needs_release=true --transfer-maps $maps"
        [kaist]="--transfer-maps kaist-like,ucla-like")
    for m in ${TRANSFER_TRAIN:-kaist-like kaist}; do
        t0=$SECONDS
        [[ "$m" == kaist && "$has_kaist" != 1 ]] && { echo "transfer: no kaist data, kaist runs skipped" | tee -a "$out/transfer.log"; continue; }
        timeout "${TRANSFER_TIMEOUT:-560}" "$py" -m garl_warp bench learn --device cuda --map "$m" \
            --learn-worlds "$w" --seeds "${TRANSFER_SEEDS:-3}" --world-steps "$steps" --methods garl \
            --set hidden=32 --set epochs=4 --set max_minutes="${TRANSFER_MINUTES:-6}" ${tset[$m]} \
            --eval-episodes 50 --run-dir "$rdir" --out "$out/learn-transfer-$m.json" \
            2>&1 | grep -v "^Module " | tee -a "$out/transfer.log"
        stamp "transfer-$m" "${PIPESTATUS[0]}" $((SECONDS - t0))
    done
    if [[ -f "$out/learn-transfer-kaist-like.json" && -f "$out/learn-transfer-kaist.json" ]]; then
        "$py" -m garl_warp.bench.learn_bench --transfer "$out/transfer.json" \
            "$out/learn-transfer-kaist-like.json" "$out/learn-transfer-kaist.json" 2>&1 | tee -a "$out/transfer.log"
    fi
    # Only a few files come back from a lent machine: the run folders travel as one archive.
    tar -C "$(dirname "$rdir")" -czf "$out/transfer-runs.tgz" "$(basename "$rdir")" &&
        { [[ -n "${TRANSFER_RUN_DIR:-}" ]] || rm -rf "$rdir"; }
fi
if has maddpg; then
    t0=$SECONDS
    mkdir -p "$out/maddpg"
    # The runs' folders stay in TUNE_RUN_DIR: the part rerun with the same folder (carried
    # to a fresh machine) continues each population from its last checkpoint.
    common=(--device cuda --map "${TUNE_MAP:-kaist-like}" --world-steps "${TUNE_WORLD_STEPS:-192000}"
            --run-dir "${TUNE_RUN_DIR:-$out/tune/runs}"
            --learn-worlds "${TUNE_WORLDS:-16}" --seeds "${MADDPG_SEEDS:-2}" --methods maddpg
            --eval-episodes "${TUNE_EVAL_EPISODES:-50}" --set hidden=32 --jobs "${MADDPG_SEEDS:-2}"
            ${MADDPG_SET:-})
    all=(--set maddpg.reward_norm=true --set maddpg.warmup_iterations=5
         --set maddpg.uav_noise=0.3 --set maddpg.uav_noise_final=0.05
         --set maddpg.ugv_epsilon=0.3 --set maddpg.ugv_epsilon_final=0.05
         --set maddpg.uav_bound=disc --set maddpg.critic_warmup=true
         --set maddpg.uav_flight_terminal=true --set maddpg.critic_own_action=true)
    # cpu-recipe: the one measured above random on three CPU seeds of three (README) and the
    # tune part's; cpu-recipe-entropy-to-0.1 lets its bonus fall to 0.1 over the run; the
    # others keep a card's replay defaults (8192 episodes, batch 1024).
    recipe=("${all[@]}" --set maddpg.ugv_entropy=0.5 --set maddpg.buffer_episodes=256
            --set maddpg.update_every=25 --set maddpg.batch_size=256)
    declare -A variants=(
        [reference]=""
        [all]="${all[*]}"
        [no-reward-norm]="${all[*]/maddpg.reward_norm=true/maddpg.reward_norm=false}"
        [no-warmup]="${all[*]/maddpg.warmup_iterations=5/maddpg.warmup_iterations=0}"
        [no-noise-schedule]="$(echo "${all[*]}" | sed 's/maddpg.uav_noise=0.3/maddpg.uav_noise=0.1/; s/--set maddpg.uav_noise_final=0.05//')"
        [update-every-25]="${all[*]} --set maddpg.update_every=25"
        [update-every-10]="${all[*]} --set maddpg.update_every=10"
        [ugv-entropy-0.1]="${all[*]} --set maddpg.ugv_entropy=0.1"
        [ugv-entropy-0.5]="${all[*]} --set maddpg.ugv_entropy=0.5"
        [cpu-recipe]="${recipe[*]}"
        [cpu-recipe-entropy-to-0.1]="${recipe[*]} --set maddpg.ugv_entropy_final=0.1"
        [ugv-entropy-0.5-epsilon-floor]="$(echo "${all[*]}" | sed 's/maddpg.ugv_epsilon_final=0.05/maddpg.ugv_epsilon_final=0.3/') --set maddpg.ugv_entropy=0.5"
        [square-bound]="${all[*]/maddpg.uav_bound=disc/maddpg.uav_bound=square}"
        [no-critic-warmup]="${all[*]/maddpg.critic_warmup=true/maddpg.critic_warmup=false}"
        [no-flight-terminal]="${all[*]/maddpg.uav_flight_terminal=true/maddpg.uav_flight_terminal=false}"
        [no-own-action]="${all[*]/maddpg.critic_own_action=true/maddpg.critic_own_action=false}"
        [no-epsilon]="$(echo "${all[*]}" | sed 's/--set maddpg.ugv_epsilon=0.3 --set maddpg.ugv_epsilon_final=0.05//')")
    # MADDPG_VARIANTS picks some of them by name (default: all); MADDPG_SET adds settings to
    # every variant (e.g. `--set max_minutes=4`, so that a short time on the card still ends in an evaluation).
    for v in ${MADDPG_VARIANTS:-"${!variants[@]}"}; do
        timeout "${TUNE_TIMEOUT:-540}" "$py" -m garl_warp bench learn "${common[@]}" ${variants[$v]} \
            --out "$out/maddpg/$v.json" > "$out/maddpg/$v.log" 2>&1 &
    done
    wait
    "$py" - "$out/maddpg" "$out/maddpg.json" <<'PY' 2>&1 | tee "$out/maddpg.log"
import json, pathlib, sys
rows = {}
for p in sorted(pathlib.Path(sys.argv[1]).glob("*.json")):
    r = json.loads(p.read_text())
    s = r["summary"]["maddpg"]
    rows[p.stem] = {"overrides": r["overrides"], "summary": s,
                    "random": r["eval"]["random"]["efficiency"]["mean"]}
    b, f = s["best_efficiency"], s["final_efficiency"]
    print(f"{p.stem:<20} λ best {b['mean']:.3f} ± {b['ci95']:.3f}  final {f['mean']:.3f} ± "
          f"{f['ci95']:.3f}  (random {rows[p.stem]['random']:.3f})")
json.dump(rows, open(sys.argv[2], "w"), indent=1)
PY
    stamp maddpg 0 $((SECONDS - t0))
fi
if has tune; then
    t0=$SECONDS
    mkdir -p "$out/tune"
    # The runs' folders stay in TUNE_RUN_DIR: the part rerun with the same folder (carried
    # to a fresh machine) continues each population from its last checkpoint.
    common=(--device cuda --map "${TUNE_MAP:-kaist-like}" --world-steps "${TUNE_WORLD_STEPS:-192000}"
            --run-dir "${TUNE_RUN_DIR:-$out/tune/runs}"
            --learn-worlds "${TUNE_WORLDS:-16}" --seeds "${TUNE_SEEDS:-2}"
            --eval-episodes "${TUNE_EVAL_EPISODES:-50}"
            # population_calls=vmap: what the committed pieces ran with (each IPPO method's
            # runs called under vmap); pieces of another TUNE_SET do not combine with them.
            ${TUNE_SET:---set hidden=32 --set epochs=4 --set population_calls=vmap}
            # MADDPG is swept from its recipe that the CPU measured above random on three
            # seeds of three at this budget (README): its fixes against the collapse, the
            # UGV entropy bonus 0.5, a replay of 256 episodes, a gradient step every 25
            # world-steps on 256 transitions (set here, since a card's defaults are 8192
            # and 1024; with those and the bonus at 0.1 its greedy UGVs never released on
            # an H200). The IPPO methods ignore maddpg.* fields, and pieces combine when
            # the MADDPG pieces agree on them (python -m garl_warp.bench.tune), so another
            # TUNE_MADDPG_SET reruns MADDPG's pieces only.
            ${TUNE_MADDPG_SET:---set maddpg.reward_norm=true --set maddpg.warmup_iterations=5
            --set maddpg.uav_noise_final=0.05
            --set maddpg.ugv_epsilon=0.3 --set maddpg.ugv_epsilon_final=0.05
            --set maddpg.uav_bound=disc --set maddpg.critic_warmup=true
            --set maddpg.uav_flight_terminal=true --set maddpg.critic_own_action=true
            --set maddpg.ugv_entropy=0.5 --set maddpg.buffer_episodes=256
            --set maddpg.update_every=25 --set maddpg.batch_size=256})
    # One process per piece; a piece whose JSON is already in $out/tune is skipped, so a sweep
    # can span machines by carrying those JSONs (a few hundred kB each) and rerunning the part.
    # At most TUNE_JOBS pieces at a time (ours, default 8), so that in a short time on a card the first
    # ones finish instead of all being cut; every piece ends by TUNE_TIMEOUT after the part's
    # start, and none is started with less than a minute left.
    (( ${TUNE_JOBS:-8} >= 1 )) || { echo "gpu.sh: TUNE_JOBS must be >= 1, got ${TUNE_JOBS}" >&2; exit 2; }
    # TUNE_PIECES: a folder of pieces finished on an earlier machine (their JSONs, e.g. the
    # committed benchmarks/results/tune-cuda-trainsh), copied in without overwriting, so
    # that the part skips them and the sweep goes on where that machine left it.
    if [[ -n "${TUNE_PIECES:-}" ]]; then
        compgen -G "$TUNE_PIECES/*.json" > /dev/null ||
            { echo "gpu.sh: TUNE_PIECES $TUNE_PIECES holds no piece (*.json)" >&2; exit 2; }
        # (not cp -n, whose meaning newer coreutils are changing)
        for f in "$TUNE_PIECES"/*.json; do [[ -e "$out/tune/${f##*/}" ]] || cp "$f" "$out/tune/"; done
    fi
    piece() {
        local name=$1; shift
        if [[ -s "$out/tune/$name.json" ]]; then echo "tune: $name is done, skipped"; return; fi
        while (( $(jobs -rp | wc -l) >= ${TUNE_JOBS:-8} )); do wait -n; done
        local left=$(( ${TUNE_TIMEOUT:-540} - (SECONDS - t0) ))
        if (( left < 60 )); then echo "tune: $name not started, ${left} s left"; return; fi
        timeout "$left" "$py" -m garl_warp bench tune "${common[@]}" "$@" \
            --out "$out/tune/$name.json" > "$out/tune/$name.log" 2>&1 &
    }
    # Methods that train together: the whole grid as one population, or with TUNE_SPLIT=lr
    # one population per step size (smaller pieces, each more likely to end within one machine's time).
    # (A method's whole-grid piece done earlier also counts as done in split mode.)
    # The grid's axes, space-separated (each is a --lr/--ent/--noise list, comma-separated)
    lrs=${TUNE_LRS:-3e-4 1e-3 3e-3}; ents=${TUNE_ENTS:-0.003 0.01}; noises=${TUNE_NOISES:-0.1 0.3}
    for m in ${TUNE_METHODS:-garl cubicmap gam gat dgn ic3net}; do
        if [[ "${TUNE_SPLIT:-lr}" == lr ]]; then
            [[ -s "$out/tune/$m.json" ]] && { echo "tune: $m is done, skipped"; continue; }
            for lr in $lrs; do piece "$m-$lr" --methods "$m" --lr "$lr" --ent "${ents// /,}"; done
        else
            # pieces split by step size would train their runs twice: go on with those instead
            if compgen -G "$out/tune/$m-[0-9]*.json" > /dev/null; then
                echo "tune: $m has pieces split by step size; not trained as a whole (TUNE_SPLIT=lr goes on with them)"
                continue
            fi
            piece "$m" --methods "$m" --lr "${lrs// /,}" --ent "${ents// /,}"
        fi
    done
    # Methods that train run by run: one process per setting (its seeds one after the other),
    # with TUNE_SPLIT=lr one per setting and seed (half as long: on a shared card a setting's
    # two seeds took most of a call, and a piece cut in its evaluation is lost with the
    # machine). A setting's piece done earlier also counts as done for its seeds.
    for m in ${TUNE_LONE:-ae-comm maddpg}; do
        if [[ "$m" == maddpg ]]; then second=(--noise "$noises"); else second=(--ent "$ents"); fi
        for lr in $lrs; do
            for x in ${second[1]}; do
                if [[ "${TUNE_SPLIT:-lr}" == lr ]]; then
                    [[ -s "$out/tune/$m-$lr-$x.json" ]] && { echo "tune: $m-$lr-$x is done, skipped"; continue; }
                    for ((s = 0; s < ${TUNE_SEEDS:-2}; s++)); do
                        piece "$m-$lr-$x-seed$s" --methods "$m" --lr "$lr" "${second[0]}" "$x" \
                            --seeds 1 --seed-start "$s"
                    done
                elif compgen -G "$out/tune/$m-$lr-$x-seed*.json" > /dev/null; then
                    echo "tune: $m-$lr-$x has pieces split by seed; not trained as a whole (TUNE_SPLIT=lr goes on with them)"
                else
                    piece "$m-$lr-$x" --methods "$m" --lr "$lr" "${second[0]}" "$x"
                fi
            done
        done
    done
    wait
    "$py" -m garl_warp.bench.tune "$out/tune.json" "$out"/tune/*.json 2>&1 | tee "$out/tune.log"
    stamp tune "${PIPESTATUS[0]}" $((SECONDS - t0))
fi
if has soak; then
    t0=$SECONDS
    timeout "${SOAK_TIMEOUT:-300}" "$py" -m garl_warp bench soak --devices cuda --soak-worlds "${SOAK_WORLDS:-65536}" \
        --world-steps "${SOAK_STEPS:-1e9}" --out "$out/soak.json" 2>&1 | grep -v "^Module " | tail -20 | tee "$out/soak.log"
    stamp soak "${PIPESTATUS[0]}" $((SECONDS - t0))
fi
cat "$out/parts.jsonl" 2>/dev/null
