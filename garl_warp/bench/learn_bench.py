"""The learning benchmark: methods x seeds at a fixed world-step budget, paired by seed.

Every (method, seed) run trains from scratch for ``ceil(world_steps / (worlds * T))``
iterations, then its last checkpoint and its ``best.pt`` (best running mean of the
training lambda) are evaluated on the held-out episodes of ``training.evaluation``
(stochastic policy), where random and greedy are run once on the same episodes. Per run:
final and best lambda with psi xi zeta beta, the area under the training curve, the
world-steps at which the running training lambda first passes the random and the greedy
lambda, the normalised score (lambda - lambda_random) / (lambda_greedy - lambda_random),
the UGV/UAV swap test (learned UGVs with greedy UAVs and the reverse), wall time. Per
method: means with 95 % intervals over seeds; per pair of methods: the seed-paired
difference of the final lambda. JSON plus a plot of the curves.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch

from garl_warp.training.evaluation import EVAL_EPISODES

from ..io import write_json
from ..metrics import PAPER_METRICS, TABLE_METRICS
from ..models import METHODS
from ..models.registry import get_method
from ..paper import AUTHORS_BUDGET
from .env_bench import device_name, machine_info

METRICS = tuple(m.key for m in TABLE_METRICS)
LEARN_WORLDS = 16
"""Worlds per training run when none is asked for."""
LEARN_WORLD_STEPS = 200_000
"""World-steps per training run when none is asked for."""
LEARN_SEEDS = 5
"""Seeds (runs per method) when none are asked for: 0, 1, ..."""


def parse_overrides(items: list[str] | None, env: bool = False) -> dict:
    """``["key=value", ...]`` -> TrainConfig (or, with ``env``, EnvConfig) overrides, typed
    by the field's annotation; ``maddpg.FIELD=VALUE`` sets a MADDPGConfig field (kept as
    that dotted key; :func:`train_kwargs` nests them)."""
    from garl_warp.env.config import EnvConfig
    from garl_warp.training.config import MADDPGConfig, TrainConfig

    known = {f.name: f for f in fields(EnvConfig if env else TrainConfig)}
    if not env:
        known.update({f"maddpg.{f.name}": f for f in fields(MADDPGConfig)})
    flag = "--env" if env else "--set"
    out = {}
    for item in items or ():
        key, sep, raw = item.partition("=")
        if not sep or key not in known or key in ("env", "maddpg"):
            raise ValueError(f"{flag} {item!r}: expected FIELD=VALUE with FIELD one of "
                             f"{sorted(k for k in known if k not in ('env', 'maddpg'))}")
        # The annotation names the type (fields may default to None); bool before int.
        kind = str(known[key].type)
        if "bool" in kind:
            if raw not in ("true", "false"):
                raise ValueError(f"{flag} {item!r}: {key} takes true or false")
            out[key] = raw == "true"
        elif "int" in kind or "float" in kind:
            try:
                out[key] = float(raw) if "float" in kind else int(float(raw))
            except ValueError:
                raise ValueError(f"{flag} {item!r}: {key} takes a number") from None
        else:
            out[key] = raw
    return out


def train_kwargs(overrides: dict) -> dict:
    """Overrides as ``TrainConfig`` keyword arguments: ``maddpg.FIELD`` entries become one
    ``maddpg`` config (on top of a ``maddpg`` config already there)."""
    from dataclasses import asdict

    from garl_warp.training.config import MADDPGConfig

    nested = {k[len("maddpg."):]: v for k, v in overrides.items() if k.startswith("maddpg.")}
    out = {k: v for k, v in overrides.items() if not k.startswith("maddpg.")}
    if nested:
        base = out.get("maddpg") or MADDPGConfig()
        out["maddpg"] = MADDPGConfig(**{**asdict(base), **nested})
    return out


def _first_pass(steps: list[int], running: list[float], level: float) -> int | None:
    for s, r in zip(steps, running, strict=True):
        if r > level:
            return s
    return None


def _interval_dict(values: list[float]) -> dict:
    from garl_warp.training.evaluation import interval

    vals = [v for v in values if v is not None and math.isfinite(v)]
    if not vals:
        return {"mean": None, "ci95": None, "n": 0}
    m, h = interval(vals)
    return {"mean": m, "ci95": h, "n": len(vals)}


def _config(method: str, seed: int, map_name: str, num_worlds: int, iterations: int,
            device: str, overrides: dict, env_overrides: dict, run_dir: str):
    from garl_warp.env.config import EnvConfig
    from garl_warp.training.config import TrainConfig

    # max_minutes (a --set field) caps a run's wall time; the run then reports the
    # world-steps it reached. Uncapped by default (0): a benchmark's budget is its
    # world-steps, not the 14 minutes a CPU training gets when none is asked for.
    overrides = {"max_minutes": 0.0, **train_kwargs(overrides)}
    # A checkpoint every tenth of the run: a benchmark killed outright (a machine taken back)
    # and rerun with the same --run-dir continues from the last one (_unfinished).
    return TrainConfig(method=method, map=map_name, num_worlds=num_worlds,
                       iterations=iterations, device=device, seed=seed, run_dir=run_dir,
                       checkpoint_every=max(1, iterations // 10),
                       env=EnvConfig.from_kwargs(**env_overrides), **overrides)


def _unfinished(cfg, tmp_root: str | None, seeds: tuple[int, ...] | None = None,
                variants: list[dict] | None = None) -> Path | None:
    """The folder under ``cfg.run_dir`` that an earlier benchmark left for this run (a
    lone run of ``cfg``) or population (``seeds`` with ``variants``), with every run's
    checkpoint and the same settings (bar ``iterations``, ``max_minutes`` and
    ``checkpoint_every``, which follow the budget and change no result), newest
    first; None for a temporary folder or where there is none. The benchmark continues
    it (``--resume``, exact) instead of training anew: a finished run is read back."""
    import json

    from garl_warp.training import run
    from garl_warp.training.checkpoint import CHECKPOINT
    from garl_warp.training.ippo import PER_RUN_FIELDS, check_variants
    from garl_warp.training.population import POPULATION_FILE

    root = Path(str(cfg.run_dir))
    if (tmp_root is not None and str(root) == tmp_root) or not root.is_dir():
        return None
    # A run saves its resolved configuration (device-dependent defaults filled in, e.g.
    # MADDPG's replay size): compare that, or a MADDPG run is never found again.
    cfg = cfg.resolved()

    def settings_of(folder: Path) -> dict | None:
        try:
            if not (folder / CHECKPOINT).is_file():
                return None
            return json.loads((folder / "config.json").read_text())
        except (OSError, ValueError):
            return None

    if seeds is None:
        for d in sorted(root.glob(run.run_folder_glob(cfg, str(cfg.seed))), reverse=True):
            saved = settings_of(d)
            if saved is not None and run.same_settings(saved, cfg, ignore=("checkpoint_every",)):
                return d
        return None
    want = check_variants(variants, len(seeds))
    for pop in sorted(root.glob(run.run_folder_glob(cfg, "pop-*")), reverse=True):
        try:
            meta = json.loads((pop / POPULATION_FILE).read_text())
        except (OSError, ValueError):
            continue
        if meta.get("seeds") != list(seeds) or check_variants(meta.get("variants"),
                                                              len(seeds)) != want:
            continue
        if meta.get("base") != {k: getattr(cfg, k) for k in PER_RUN_FIELDS}:
            continue
        saved = [settings_of(pop / d) for d in meta["runs"]]
        if all(x is not None for x in saved) and run.same_settings(
                saved[0], cfg, ignore=("seed", "checkpoint_every", *PER_RUN_FIELDS)):
            return pop
    return None


def _record(method: str, seed: int, hist: list[dict], cfg, run_dir: Path, wall: float,
            population: int, T: int, tmp_root: str | None, env, per_world: int,
            lam_random: float, lam_greedy: float, transfer: dict | None = None) -> dict:
    """One trained run's record: its curve and both its checkpoints evaluated on the
    held-out episodes (module docstring); with ``transfer`` (map -> :class:`Held`) its
    ``best.pt`` on each of those campuses' held-out episodes too."""
    from garl_warp.training.checkpoint import BEST_CHECKPOINT
    from garl_warp.training.config import jsonable
    from garl_warp.training.evaluation import checkpoint_policy, compare, normalised_score

    num_worlds = cfg.num_worlds
    steps = [r["iteration"] * num_worlds * T for r in hist]
    lam = [r["efficiency"] for r in hist]
    k = cfg.best_window
    running = [float(np.mean(lam[max(0, i - k + 1):i + 1])) for i in range(len(lam))]
    config = jsonable(cfg)
    if tmp_root is not None and str(cfg.run_dir) == tmp_root:
        config["run_dir"] = "(a temporary folder)"
    rec = {"method": method, "seed": seed, "iterations": len(hist), "world_steps": steps[-1],
           "wall_s": wall, "population": population, "device": device_name(env.device),
           "config": config,
           "curve": {"world_steps": steps, "efficiency": lam, "running": running,
                     **{m: [r[m] for r in hist] for m in METRICS if m != "efficiency"}},
           "auc": float(np.mean(lam)),
           "world_steps_to_random": _first_pass(steps, running, lam_random),
           "world_steps_to_greedy": _first_pass(steps, running, lam_greedy),
           "running_at_authors_budget": next((r for st, r in zip(steps, running, strict=True)
                                              if st >= AUTHORS_BUDGET), None)}
    ckpts = {"final": run_dir / "checkpoint.pt", "best": run_dir / BEST_CHECKPOINT}
    for which, path in ckpts.items():
        if not path.is_file():  # fewer iterations than the best window
            path = ckpts["final"]
        make, _ = checkpoint_policy(path, env)
        res = compare(env, per_world, {"learned": make}, baselines=False,
                      swaps=which == "final")
        pol = res["policies"]
        rec[which] = {m: pol["learned"][m]["mean"] for m in METRICS}
        rec[which]["normalised_score"] = normalised_score(pol["learned"]["efficiency"]["mean"],
                                                          lam_random, lam_greedy)
        if which == "final":
            rec["swap"] = {n: pol[n]["efficiency"]["mean"] for n in pol if n != "learned"}
    best = ckpts["best"] if ckpts["best"].is_file() else ckpts["final"]
    rec["transfer"] = {name: _transferred(best, name, held)
                       for name, held in (transfer or {}).items()}
    return rec


def _transferred(checkpoint: Path, name: str, held: Held, state: dict | None = None) -> dict:
    """A checkpoint's metrics (and normalised score) on the held-out episodes ``held`` of
    the campus ``name``; ``state``: the checkpoint already loaded, if it is."""
    from garl_warp.training.evaluation import checkpoint_policy, compare, normalised_score

    make, _ = checkpoint_policy(checkpoint, held.env, target=f"map {name}", state=state)
    pol = compare(held.env, held.per_world, {"learned": make}, baselines=False,
                  swaps=False)["policies"]["learned"]
    out = {m: pol[m]["mean"] for m in METRICS}
    out["normalised_score"] = normalised_score(pol["efficiency"]["mean"], held.lam_random,
                                               held.lam_greedy)
    return out


def add_transfer(result: dict, map_name: str, checkpoints: list[str | Path],
                 device: str = "cpu") -> dict:
    """``result`` (a ``bench learn`` result) with its runs' ``best.pt`` evaluated on one
    more campus, ``map_name``, as ``--transfer-maps`` would have done during the benchmark:
    the same held-out episodes (their count is the result's), random and greedy on them,
    each run's metrics there, the summary recomputed. ``checkpoints``: one per run, in the
    result's run order, each that run's (its method and seed are checked). For a result
    trained where the campus's data is not (a card without the real maps): evaluate its
    kept checkpoints later where it is. ``result["transfer_added"][map_name]`` records
    where this evaluation ran."""
    from garl_warp.training.checkpoint import load_checkpoint

    runs = result["runs"]
    if len(checkpoints) != len(runs):
        raise ValueError(f"--add-transfer: {len(checkpoints)} checkpoint(s) for the result's "
                         f"{len(runs)} run(s); give one per run, in its order")
    if map_name in result.get("transfer_maps", []):
        raise ValueError(f"--add-transfer {map_name}: the result was already evaluated there")
    states = [load_checkpoint(path, device) for path in checkpoints]
    for rec, path, state in zip(runs, checkpoints, states, strict=True):
        cfg = state["config"]
        if (cfg.get("method"), cfg.get("seed")) != (rec["method"], rec["seed"]):
            raise ValueError(f"{path}: a checkpoint of {cfg.get('method')!r} seed "
                             f"{cfg.get('seed')}, where the result's run is {rec['method']!r} "
                             f"seed {rec['seed']}")
    held = held_out(map_name, result.get("env_overrides", {}), result["eval"]["episodes"],
                    device)
    out = {**result, "runs": [dict(r) for r in runs]}
    for rec, path, state in zip(out["runs"], checkpoints, states, strict=True):
        rec["transfer"] = {**rec.get("transfer", {}),
                           map_name: _transferred(Path(path), map_name, held, state)}
    out["transfer_maps"] = [*result.get("transfer_maps", []), map_name]
    out["transfer"] = {**result.get("transfer", {}), map_name: held.baselines}
    out["transfer_added"] = {**result.get("transfer_added", {}),
                             map_name: {"device": device, "machine": machine_info()}}
    return summarise_runs(out)


@dataclass
class Held:
    """The held-out episodes of one campus: its evaluation env, episodes per world, and
    the random and greedy λ on them."""

    env: object
    per_world: int
    lam_random: float
    lam_greedy: float
    baselines: dict


def budget(map_name: str, env_overrides: dict, world_steps: int, num_worlds: int
           ) -> tuple[int, int]:
    """(slots per episode, iterations per run) of a ``world_steps`` budget at
    ``num_worlds`` worlds per run."""
    from garl_warp.env import make_env

    T = make_env(map_name, num_worlds=1, device="cpu", validate=False,
                 **env_overrides).cfg.episode_slots
    return T, max(1, math.ceil(world_steps / (num_worlds * T)))


def held_out(map_name: str, env_overrides: dict, episodes: int, device: str) -> Held:
    """The held-out episodes of ``map_name`` (``training.evaluation``'s seed) with random
    and greedy run on them."""
    from garl_warp.training.evaluation import EVAL_SEED, compare, eval_env

    env, per_world = eval_env(map_name, env_overrides, episodes, None, device, EVAL_SEED)
    base = compare(env, per_world, {}, baselines=True, swaps=False)["policies"]
    return Held(env, per_world, base["random"]["efficiency"]["mean"],
                base["greedy"]["efficiency"]["mean"],
                {"random": base["random"], "greedy": base["greedy"]})


class Interrupted(KeyboardInterrupt):
    """A training of the benchmark stopped on signal ``signum``: the benchmark ends there
    (with the signal's exit status), since a run cut short of the budget is not its
    result. Its runs live in a temporary folder, which goes with it."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = int(signum)


def _finished(tr) -> None:
    """:class:`Interrupted` if the trainer ``tr`` stopped on a signal."""
    if tr.interrupted is not None:
        raise Interrupted(tr.interrupted)


def run_one(method: str, seed: int, map_name: str, num_worlds: int, iterations: int,
            device: str, overrides: dict, env_overrides: dict, run_dir: str, env,
            per_world: int, lam_random: float, lam_greedy: float,
            tmp_root: str | None = None, transfer: dict | None = None) -> dict:
    """Train one (method, seed) alone and evaluate it; see the module docstring."""
    from garl_warp.training import make_trainer

    cfg = _config(method, seed, map_name, num_worlds, iterations, device, overrides,
                  env_overrides, run_dir)
    found = _unfinished(cfg, tmp_root)
    if found is not None:
        cfg.resume = str(found)
    t0 = time.perf_counter()
    tr = make_trainer(cfg)
    start = tr.iteration
    hist = tr.train(progress=max(1, iterations // 10))
    _finished(tr)
    wall = time.perf_counter() - t0
    T, cfg, folder = tr.env.cfg.episode_slots, tr.cfg, tr.run_dir
    del tr
    rec = _record(method, seed, hist, cfg, folder, wall, 1, T, tmp_root, env, per_world,
                  lam_random, lam_greedy, transfer)
    if found is not None:
        rec["continued_from_iteration"] = start
    return rec


def run_population(method: str, seeds: tuple[int, ...], map_name: str, num_worlds: int,
                   iterations: int, device: str, overrides: dict, env_overrides: dict,
                   run_dir: str, env, per_world: int, lam_random: float, lam_greedy: float,
                   tmp_root: str | None = None, transfer: dict | None = None,
                   variants: list[dict] | None = None) -> list[dict]:
    """Train every seed of ``method`` together, as one population
    (:class:`garl_warp.training.population.PopulationTrainer`: each run learns what it
    would alone), and evaluate each run as :func:`run_one` does. ``wall_s`` of every
    record is the population's wall time. ``variants``: per run, its settings of a sweep
    (``seeds`` may then repeat)."""
    from garl_warp.training.population import PopulationTrainer

    cfg = _config(method, seeds[0], map_name, num_worlds, iterations, device, overrides,
                  env_overrides, run_dir)
    found = _unfinished(cfg, tmp_root, seeds, variants)
    if found is not None:
        cfg.resume = str(found)
    t0 = time.perf_counter()
    tr = PopulationTrainer(cfg, seeds, variants=variants)
    start = tr.iteration
    hists = tr.train(progress=max(1, iterations // 10))
    _finished(tr)
    wall = time.perf_counter() - t0
    T = tr.env.cfg.episode_slots
    cfgs = [tr.run_config(r) for r in range(len(seeds))]
    dirs = list(tr.run_dirs)
    del tr
    recs = [_record(method, s, h, c, d, wall, len(seeds), T, tmp_root, env, per_world,
                    lam_random, lam_greedy, transfer)
            for s, h, c, d in zip(seeds, hists, cfgs, dirs, strict=True)]
    if found is not None:
        for rec in recs:
            rec["continued_from_iteration"] = start
    return recs


def run_learn_bench(methods: tuple[str, ...] = METHODS,
                    seeds: tuple[int, ...] = tuple(range(LEARN_SEEDS)),
                    world_steps: int = LEARN_WORLD_STEPS, num_worlds: int = LEARN_WORLDS,
                    map_name: str = "kaist-like", device: str = "auto",
                    eval_episodes: int = EVAL_EPISODES, overrides: dict | None = None,
                    env_overrides: dict | None = None, out: str | None = None, plot: str | None = None,
                    run_dir: str | None = None, population: bool = True,
                    tuned: bool = False, transfer_maps: tuple[str, ...] = ()) -> dict:
    """Run the benchmark (module docstring); returns the JSON-ready dict.

    With ``tuned`` each method trains with the setting its tuning sweep chose
    (:attr:`garl_warp.models.registry.Method.tuned`; ``overrides`` win), recorded in
    each run's ``config``.

    With ``population`` the seeds of a method that trains together
    (:attr:`garl_warp.models.registry.Method.trains_together`) are one population in one
    process (:func:`run_population`); the others, or every method without it, train one
    seed after the other (:func:`run_one`). Both give each seed the run it would get
    alone (to float32 rounding, ``tests/test_population.py``)."""
    from garl_warp.training.evaluation import EVAL_SEED

    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    overrides, env_overrides = dict(overrides or {}), dict(env_overrides or {})
    if world_steps < 1 or num_worlds < 1 or not seeds or not methods:
        raise ValueError("bench learn needs world_steps >= 1, worlds >= 1, and at least one "
                         "seed and method")
    T, iterations = budget(map_name, env_overrides, world_steps, num_worlds)
    held = held_out(map_name, env_overrides, eval_episodes, device)
    env, per_world, lam_random, lam_greedy = (held.env, held.per_world, held.lam_random,
                                              held.lam_greedy)
    base = held.baselines
    print(f"held-out episodes: {per_world * env.num_worlds}; random λ {lam_random:.4f}, "
          f"greedy λ {lam_greedy:.4f}; {iterations} iterations x {num_worlds} worlds x {T} "
          f"slots per run", flush=True)
    transfer = {m: held_out(m, env_overrides, eval_episodes, device) for m in transfer_maps}
    for m, h in transfer.items():
        print(f"transfer to {m}: random λ {h.lam_random:.4f}, greedy λ {h.lam_greedy:.4f}",
              flush=True)
    result = {"machine": machine_info(), "device": device, "map": map_name,
              "worlds": num_worlds, "world_steps": iterations * num_worlds * T,
              "iterations": iterations, "seeds": list(seeds), "methods": list(methods),
              "overrides": overrides, "env_overrides": env_overrides,
              "population": population, "tuned": tuned,
              "transfer_maps": list(transfer_maps),
              "transfer": {m: h.baselines for m, h in transfer.items()},
              "eval": {"seed": EVAL_SEED,
                                               "episodes": per_world * env.num_worlds,
                                               "random": base["random"], "greedy": base["greedy"]},
              "runs": []}
    with tempfile.TemporaryDirectory() as tmp:
        for method in methods:
            shared = (map_name, num_worlds, iterations, device,
                      method_overrides(method, overrides, tuned), env_overrides,
                      run_dir or tmp, env, per_world, lam_random, lam_greedy, tmp)
            if population and len(seeds) > 1 and get_method(method).trains_together:
                recs = run_population(method, tuple(seeds), *shared, transfer=transfer)
            else:
                recs = (run_one(method, seed, *shared, transfer=transfer) for seed in seeds)
            for rec in recs:
                result["runs"].append(rec)
                f, b = rec["final"], rec["best"]
                print(f"{method:<13} seed {rec['seed']}: λ final {f['efficiency']:.4f} "
                      f"(score {f['normalised_score']:.3f}) best {b['efficiency']:.4f} "
                      f"(score {b['normalised_score']:.3f}); swap {rec['swap']}; "
                      f"{rec['wall_s']:.0f} s" + (f" (a population of {rec['population']})"
                                                  if rec["population"] > 1 else ""),
                      flush=True)
                if out:  # the runs so far, so that a long benchmark cut short keeps them
                    write_json(out, summarise_runs({**result, "methods": list(dict.fromkeys(
                        r["method"] for r in result["runs"]))}))
    return report(summarise_runs(result), out, plot)


def method_overrides(method: str, overrides: dict, tuned: bool) -> dict:
    """``overrides`` on top of ``method``'s tuned setting where ``tuned`` (and it has
    one)."""
    setting = get_method(method).tuned if tuned else None
    return {**(setting or {}), **overrides}


def report(result: dict, out: str | None, plot: str | None) -> dict:
    """Print the summary table, write the JSON and the plot where asked; returns
    ``result``."""
    print(format_summary(result))
    if out:
        print(f"wrote {write_json(out, result)}")
    if plot:
        print(f"wrote {plot_curves(result, plot)}")
    return result


def run_parallel(methods: tuple[str, ...], seeds: tuple[int, ...], jobs: int, args: list[str],
                 out: str | None = None, plot: str | None = None,
                 population: bool = True, tuned: bool = False) -> dict:
    """The benchmark with ``jobs`` trainings at a time, each in its own process
    (``garl-warp bench learn ARGS --methods M --seeds N --seed-start S``), joined with
    :func:`combine` into one result; ``out`` is rewritten after every finished process.
    With ``population`` a method that trains together is one process of all its seeds
    (a population, :func:`run_population`), any other method one process per seed.

    One GPU runs several small training processes at once faster than one after the other
    (each is bound by kernel launches, not by the card). ``args`` are the command-line
    arguments every run shares (map, worlds, budget, --set, --env, --eval-episodes, device).
    Seeds of one process must be consecutive: ``seeds`` is a range.
    """
    if jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {jobs}")
    # (method, first seed, seeds) per process.
    parts = [(m, seeds[0], len(seeds)) if population and len(seeds) > 1
             and get_method(m).trains_together else None for m in methods]
    parts = [p for m, p in zip(methods, parts, strict=True) for p in
             ([p] if p else [(m, s, 1) for s in seeds])]
    pairs = [(m, s) for m in methods for s in seeds]
    # Torch's CPU threads of all runs together should not exceed the machine's cores.
    threads = str(max(1, (os.cpu_count() or 1) // min(jobs, len(parts))))
    child_env = {**os.environ, "OMP_NUM_THREADS": threads, "MKL_NUM_THREADS": threads}
    extra = ([] if population else ["--no-population"]) + (["--tuned"] if tuned else [])
    with tempfile.TemporaryDirectory() as tmp:
        waiting, running, done, failed = list(parts), {}, {}, []
        while waiting or running:
            while waiting and len(running) < jobs:
                key = waiting.pop(0)
                m, s, n = key
                part = Path(tmp) / f"{m}__{s}__{n}.json"
                log = open(part.with_suffix(".log"), "w")  # noqa: SIM115 - closed below
                cmd = [sys.executable, "-m", "garl_warp", "bench", "learn", *args, *extra,
                       "--methods", m, "--seeds", str(n), "--seed-start", str(s),
                       "--out", str(part)]
                running[key] = (subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                                 env=child_env), log, part)
            time.sleep(1.0)
            for key, (proc, log, part) in list(running.items()):
                if proc.poll() is None:
                    continue
                log.close()
                del running[key]
                text = Path(log.name).read_text().splitlines()
                m, s, n = key
                if proc.returncode == 0 and part.is_file():
                    done[key] = str(part)
                    for line in (t for t in text if t.startswith(m + " ")):
                        print(line, flush=True)
                    if out:
                        write_json(out, combine([done[k] for k in parts if k in done]))
                elif proc.returncode in (128 + signal.SIGINT, 128 + signal.SIGTERM):
                    # A child's training stopped by a signal: the benchmark stops with it.
                    for other, olog, _ in running.values():
                        other.terminate()
                        other.wait()
                        olog.close()
                    raise Interrupted(proc.returncode - 128)
                else:
                    failed += [(m, seed) for seed in range(s, s + n)]
                    print(f"{m} seeds {s}..{s + n - 1} failed (exit {proc.returncode}): "
                          + " | ".join(text[-3:]), flush=True)
        if not done:
            raise RuntimeError(f"bench learn: every run failed ({failed})")
        # In the order of the pairs, whatever order the runs finished in.
        result = combine([done[k] for k in parts if k in done])
        order = {p: i for i, p in enumerate(pairs)}
        result["runs"].sort(key=lambda r: order[(r["method"], r["seed"])])
        result = summarise_runs(result)
    result["failed_runs"] = [{"method": m, "seed": s} for m, s in failed]
    result["jobs"] = jobs
    return report(result, out, plot)


def _seed_pairs(runs: list[dict], method: str, other_runs: list[dict], other: str
                ) -> list[tuple[dict, dict]]:
    """``method``'s runs in ``runs`` with ``other``'s run of the same seed in
    ``other_runs``, in the order of ``runs``; seeds only one side ran are left out."""
    return [(x, y) for x in runs if x["method"] == method
            for y in other_runs if y["method"] == other and y["seed"] == x["seed"]]


def summarise_runs(result: dict) -> dict:
    """Fill ``summary`` (per method, over seeds) and ``paired_final_lambda`` (per pair of
    methods, over the seeds both ran) from ``result["runs"]``; returns ``result``."""
    runs, methods = result["runs"], result["methods"]
    summary = {}
    for method in methods:
        rs = [r for r in runs if r["method"] == method]
        s = {f"{which}_{m}": _interval_dict([r[which][m] for r in rs])
             for which in ("final", "best") for m in (*METRICS, "normalised_score")}
        s["auc"] = _interval_dict([r["auc"] for r in rs])
        s["running_at_authors_budget"] = _interval_dict([r["running_at_authors_budget"]
                                                         for r in rs])
        s["wall_s"] = _interval_dict([r["wall_s"] for r in rs])
        for name in rs[0]["swap"]:
            s[f"swap_{name}"] = _interval_dict([r["swap"][name] for r in rs])
        for name in rs[0].get("transfer", {}):
            for k in ("efficiency", "normalised_score"):
                s[f"transfer_{name}_{k}"] = _interval_dict([r["transfer"][name][k] for r in rs])
        for key in ("world_steps_to_random", "world_steps_to_greedy"):
            hit = [r[key] for r in rs if r[key] is not None]
            s[key] = {"median": float(np.median(hit)) if hit else None, "reached": len(hit),
                      "of": len(rs)}
        summary[method] = s
    paired = {}
    for i, a in enumerate(methods):
        for b in methods[i + 1:]:
            paired[f"{a} - {b}"] = _interval_dict(
                [x["final"]["efficiency"] - y["final"]["efficiency"]
                 for x, y in _seed_pairs(runs, a, runs, b)])
    result["summary"], result["paired_final_lambda"] = summary, paired
    return result


# What a result written before these keys existed was run with.
_DEFAULTS = {"tuned": False, "transfer_maps": []}


def check_same_benchmark(paths: list[str], parts: list[dict], extra: tuple[str, ...] = ()
                         ) -> None:
    """``ValueError`` naming the file unless every result of ``parts`` (read from
    ``paths``) has the first's map, worlds, budget, overrides, device and ``extra`` keys and
    its held-out episodes (the same greedy λ)."""
    first = parts[0]
    for p, other in zip(paths[1:], parts[1:], strict=True):
        for key in ("map", "worlds", "world_steps", "overrides", "env_overrides", "device",
                    *extra):
            # Results written before a key existed were made with its default.
            a, b = (x.get(key, _DEFAULTS.get(key)) for x in (other, first))
            if a != b:
                raise ValueError(f"{p}: {key} {a!r} differs from {paths[0]}'s {b!r}")
        # Same episodes, same greedy λ; on CUDA float atomics may move the last digits.
        a, b = (x["eval"]["greedy"]["efficiency"]["mean"] for x in (other, first))
        if not math.isclose(a, b, rel_tol=1e-5):
            raise ValueError(f"{p}: its held-out greedy λ {a} differs from {paths[0]}'s {b}")


def combine(paths: list[str]) -> dict:
    """One result from several runs of the same benchmark (same map, worlds, budget,
    overrides and held-out episodes) over different seeds or methods."""
    import json

    parts = [json.loads(Path(p).read_text()) for p in paths]
    first = parts[0]
    check_same_benchmark(paths, parts, ("tuned", "transfer_maps"))
    out = {k: v for k, v in first.items() if k not in ("summary", "paired_final_lambda")}
    out["runs"] = [r for p in parts for r in p["runs"]]
    keys = [(r["method"], r["seed"]) for r in out["runs"]]
    if len(set(keys)) != len(keys):
        raise ValueError(f"{paths}: a (method, seed) run appears more than once")
    out["seeds"] = sorted({r["seed"] for r in out["runs"]})
    out["methods"] = list(dict.fromkeys(r["method"] for r in out["runs"]))
    out["machine"] = [p["machine"] for p in parts] if len(parts) > 1 else first["machine"]
    return summarise_runs(out)


def format_summary(result: dict) -> str:
    """A markdown table: one row per method, mean ± 95 % interval over seeds."""
    cols = (("final_efficiency", "λ final"), ("best_efficiency", "λ best"),
            ("final_normalised_score", "score final"), ("best_normalised_score", "score best"),
            *((f"final_{m.key}", m.symbol) for m in PAPER_METRICS if m.key != "efficiency"),
            ("auc", "AUC"))
    lines = ["| method | " + " | ".join(c for _, c in cols) + " | to random | to greedy | "
             "learned UGV × greedy UAV | greedy UGV × learned UAV | train λ at 2e6 | wall s |",
             "|---" * (len(cols) + 7) + "|"]
    for method, s in result["summary"].items():
        row = [f"{s[k]['mean']:.3f} ± {s[k]['ci95']:.3f}" if s[k]["n"] else "–" for k, _ in cols]
        for key in ("world_steps_to_random", "world_steps_to_greedy"):
            r = s[key]
            row.append(f"{r['median']:.3g} ({r['reached']}/{r['of']})" if r["median"] is not None
                       else f"– (0/{r['of']})")
        for key in ("swap_learned_ugv+greedy_uav", "swap_greedy_ugv+learned_uav"):
            row.append(f"{s[key]['mean']:.3f} ± {s[key]['ci95']:.3f}")
        b = s["running_at_authors_budget"]
        row.append(f"{b['mean']:.3f} ± {b['ci95']:.3f}" if b["n"] else "not reached")
        row.append(f"{s['wall_s']['mean']:.0f}")
        lines.append(f"| {method} | " + " | ".join(row) + " |")
    ev = result["eval"]
    lines.append(f"\nrandom λ {ev['random']['efficiency']['mean']:.4f}, greedy λ "
                 f"{ev['greedy']['efficiency']['mean']:.4f} on {ev['episodes']} held-out "
                 f"episodes; {len(result['seeds'])} seeds, {result['world_steps']:.3g} "
                 f"world-steps per run ({result['iterations']} iterations x "
                 f"{result['worlds']} worlds).")
    for method, s in result["summary"].items():
        for name in result.get("transfer_maps", []):
            e, n = s[f"transfer_{name}_efficiency"], s[f"transfer_{name}_normalised_score"]
            lines.append(f"{method} best.pt on {name}: λ {e['mean']:.3f} ± {e['ci95']:.3f}, "
                         f"score {n['mean']:.3f} ± {n['ci95']:.3f}")
    for pair, d in result["paired_final_lambda"].items():
        if d["n"]:
            lines.append(f"paired by seed, final λ {pair}: {d['mean']:+.4f} ± {d['ci95']:.4f} "
                         f"({d['n']} seeds)")
    return "\n".join(lines)


def transfer_table(source: dict, others: list[dict]) -> dict:
    """Policies trained on ``source``'s campus and evaluated on its ``transfer_maps``, beside
    policies of the same method trained on that campus (a result among ``others``, on the
    same held-out episodes): per (method, campus) the λ of each, the transfer score
    (λ transferred / λ trained there, of the means, and paired by seed where both ran it)
    and the normalised scores. ``best.pt`` of every run on both sides."""
    rows = []
    for target in source.get("transfer_maps", []):
        there = [o for o in others if o["map"] == target]
        if not there:
            continue
        (o,) = there[:1]
        a = source["transfer"][target]["greedy"]["efficiency"]["mean"]
        b = o["eval"]["greedy"]["efficiency"]["mean"]
        if not math.isclose(a, b, rel_tol=1e-5) or \
                source["eval"]["episodes"] != o["eval"]["episodes"]:
            raise ValueError(f"{target}: the transfer and the result trained there were "
                             f"evaluated on other held-out episodes (greedy λ {a} vs {b})")
        for method in source["methods"]:
            src = [r for r in source["runs"] if r["method"] == method]
            dst = [r for r in o["runs"] if r["method"] == method]
            if not src or not dst:
                continue
            lt = [r["transfer"][target]["efficiency"] for r in src]
            lh = [r["best"]["efficiency"] for r in dst]
            by_seed = {r["seed"]: r["best"]["efficiency"] for r in dst}
            paired = [r["transfer"][target]["efficiency"] / by_seed[r["seed"]] for r in src
                      if by_seed.get(r["seed"])]
            row = {"method": method, "trained_on": source["map"], "evaluated_on": target,
                   "lambda_transferred": _interval_dict(lt), "lambda_trained_there":
                   _interval_dict(lh),
                   "score_transferred": _interval_dict([r["transfer"][target]["normalised_score"]
                                                        for r in src]),
                   "score_trained_there": _interval_dict([r["best"]["normalised_score"]
                                                          for r in dst]),
                   "transfer_score": float(np.mean(lt) / np.mean(lh)) if np.mean(lh) else None,
                   "transfer_score_paired": _interval_dict(paired)}
            rows.append(row)
    # The budget, and what the runs trained of it (less where max_minutes stopped them).
    trained = float(np.mean([r["world_steps"] for r in source["runs"]]))
    return {"source": {"map": source["map"], "world_steps": source["world_steps"],
                       "world_steps_trained": trained, "seeds": source["seeds"]},
            "trained_there": {o["map"]: {"world_steps": o["world_steps"], "seeds": o["seeds"]}
                              for o in others}, "rows": rows}


def _e(x: float) -> str:
    """1.9e5 rather than 1.9e+05."""
    m, _, e = f"{x:.2g}".partition("e")
    return f"{m}e{int(e)}" if e else m


def format_brief(result: dict, method: str) -> str:
    """One line of ``method``'s runs in ``result``: held-out λ (final, best.pt) and
    normalised score, the swap test, training λ of the first and last 10 iterations
    (mean over seeds), beside random and greedy on the same episodes."""
    s, ev = result["summary"][method], result["eval"]
    runs = [r for r in result["runs"] if r["method"] == method]
    first = float(np.mean([np.mean(r["curve"]["efficiency"][:10]) for r in runs]))
    last = float(np.mean([np.mean(r["curve"]["efficiency"][-10:]) for r in runs]))

    def m(key: str) -> str:
        return f"{s[key]['mean']:.3f}"

    done = float(np.mean([r["world_steps"] for r in runs]))
    return (f"{method}, {len(runs)} seed(s), {done:.3g} of {result['world_steps']:.3g} "
            f"world-steps trained: held-out "
            f"λ {m('final_efficiency')} final / {m('best_efficiency')} best.pt (score "
            f"{m('final_normalised_score')} / {m('best_normalised_score')}); learned UGV × "
            f"greedy UAV {m('swap_learned_ugv+greedy_uav')}, greedy UGV × learned UAV "
            f"{m('swap_greedy_ugv+learned_uav')}; training λ first 10 iterations {first:.3f}, "
            f"last 10 {last:.3f}; random {ev['random']['efficiency']['mean']:.3f}, greedy "
            f"{ev['greedy']['efficiency']['mean']:.3f}")


def format_paper_table(result: dict, campus: str, method: str = "garl") -> str:
    """A markdown table of ``method`` in ``result`` (its ``best.pt`` and last checkpoint
    over seeds, with random and greedy on the same held-out episodes) beside the paper's
    Table III row and the authors' released model in their own simulator on ``campus``
    (``kaist`` / ``ucla``), each with its sample budget."""
    from ..paper import AUTHORS_BUDGET, AUTHORS_MODEL, TABLE3

    keys = ("efficiency", "collection_ratio", "fairness", "cooperation", "energy_ratio")
    s, ev = result["summary"][method], result["eval"]
    n = len([r for r in result["runs"] if r["method"] == method])

    def ours(which):
        cells = [f"{s[f'{which}_{k}']['mean']:.3f}" for k in keys]
        cells[0] = f"{s[f'{which}_efficiency']['mean']:.3f} ± {s[f'{which}_efficiency']['ci95']:.3f}"
        return cells

    lines = ["| | world-steps per run | reward | λ | ψ | ξ | ζ | β |", "|---" * 8 + "|"]
    for which, label in (("best", "best.pt"), ("final", "last checkpoint")):
        lines.append(f"| ours: `{method}` on `{result['map']}`, {label}, {n} seeds, "
                     f"{ev['episodes']} held-out episodes | {_e(result['world_steps'])} | "
                     "the world's (release and energy costs, ours) | " +
                     " | ".join(ours(which)) + " |")
    for name in ("greedy", "random"):
        e = ev[name]
        lines.append(f"| ours: {name} on the same episodes | – | – | " +
                     " | ".join(f"{e[k]['mean']:.3f}" for k in keys) + " |")
    paper = TABLE3.get(campus, {}).get(method)
    if paper:
        lines.append(f"| paper Table III, `{method}`, {campus.upper()} | {_e(AUTHORS_BUDGET)} | "
                     "the authors' | " + " | ".join(f"{v:.3f}" for v in paper) + " |")
    model = AUTHORS_MODEL.get(campus, {}).get(method)
    if model:
        lines.append(f"| the authors' released model in their simulator, {model[2]} episodes "
                     f"| {_e(AUTHORS_BUDGET)} | the authors' | {model[0]:.2f} ± {model[1]:.2f} "
                     "| | | | |")
    return "\n".join(lines)


def paired_differences(first: dict, second: dict, against: str | None = None) -> list[dict]:
    """Per method that both bench learn results ran, ``first`` − ``second`` seed by seed
    (the seeds both ran): final and ``best.pt`` held-out λ and the final normalised score,
    each a mean with its 95 % interval. E.g. ``--tuned`` rows against the default rows.
    With ``against``, every method of ``first`` is paired with ``second``'s runs of that
    method instead (e.g. each tuned baseline against GARL).

    Raises:
        ValueError: the two were evaluated on other held-out episodes, or share no method
            and seed.
    """
    if first["eval"] != second["eval"]:
        raise ValueError("the two results were evaluated on other held-out episodes "
                         f"(greedy λ {first['eval']['greedy']['efficiency']['mean']} vs "
                         f"{second['eval']['greedy']['efficiency']['mean']})")
    rows = []
    for method in first["methods"]:
        pairs = _seed_pairs(first["runs"], method, second["runs"], against or method)
        if not pairs:
            continue
        rows.append({"method": method, "against": against or method,
                     "seeds": [a["seed"] for a, _ in pairs], **{
            key: _interval_dict([a[which][metric] - b[which][metric] for a, b in pairs])
            for key, which, metric in (("final_lambda", "final", "efficiency"),
                                       ("best_lambda", "best", "efficiency"),
                                       ("final_score", "final", "normalised_score"))}})
    if not rows:
        raise ValueError("the two results share no method and seed")
    return rows


def format_paired(rows: list[dict]) -> str:
    """A markdown table of :func:`paired_differences`'s rows."""
    def cell(d):
        return f"{d['mean']:+.2f} ± {d['ci95']:.2f}" if d["n"] > 1 else f"{d['mean']:+.2f}"

    lines = ["| method | paired with | seeds | final λ, first − second | `best.pt` λ, "
             "first − second | final score, first − second |", "|---" * 6 + "|"]
    lines += [f"| {r['method']} | {r['against']} | {len(r['seeds'])} | {cell(r['final_lambda'])} | "
              f"{cell(r['best_lambda'])} | {cell(r['final_score'])} |" for r in rows]
    return "\n".join(lines)


def format_transfer(table: dict) -> str:
    """A markdown table of :func:`transfer_table`'s rows."""
    def cell(d):
        return f"{d['mean']:.3f} ± {d['ci95']:.3f}" if d["n"] else "–"

    lines = ["| method | trained on | evaluated on | λ transferred | λ trained there | "
             "transfer score | paired by seed | score transferred | score trained there |",
             "|---" * 9 + "|"]
    for r in table["rows"]:
        ts = "–" if r["transfer_score"] is None else f"{r['transfer_score']:.3f}"
        lines.append(f"| {r['method']} | {r['trained_on']} | {r['evaluated_on']} | "
                     f"{cell(r['lambda_transferred'])} | {cell(r['lambda_trained_there'])} | "
                     f"{ts} | {cell(r['transfer_score_paired'])} | "
                     f"{cell(r['score_transferred'])} | {cell(r['score_trained_there'])} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """``python -m garl_warp.bench.learn_bench OUT.json IN.json [IN.json ...] [--plot P]``:
    combine runs of one benchmark made in pieces. With ``--transfer``: OUT.json SOURCE.json
    THERE.json ...: the transfer table (:func:`transfer_table`) of a result trained with
    ``--transfer-maps`` beside results trained on those campuses. ``--paper-table CAMPUS
    RESULT.json``: :func:`format_paper_table` of a result. ``--brief METHOD RESULT.json``:
    :func:`format_brief`. ``--add-transfer MAP OUT.json RESULT.json CKPT ...``:
    :func:`add_transfer`. ``--paired FIRST.json SECOND.json [SECOND.json ...]``: the
    seed-paired differences of FIRST's runs from the same methods' runs in the SECONDs
    (:func:`paired_differences`; with ``--against METHOD``, from METHOD's runs)."""
    import argparse
    import json

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("out")
    ap.add_argument("inputs", nargs="*")
    ap.add_argument("--plot")
    ap.add_argument("--transfer", action="store_true")
    ap.add_argument("--brief", metavar="METHOD",
                    help="print one line of METHOD's runs in the one file given")
    ap.add_argument("--add-transfer", metavar="MAP",
                    help="evaluate the runs of the one result given (IN: its runs' best.pt, "
                         "one per run in its order) on MAP's held-out episodes and write the "
                         "result with MAP among its transfer maps to OUT")
    ap.add_argument("--device", default="cpu", help="--add-transfer: evaluation device")
    ap.add_argument("--paper-table", metavar="CAMPUS",
                    help="print the garl runs of the one file given (a bench learn result) "
                         "beside the paper's Table III on CAMPUS (kaist or ucla) and the "
                         "authors' released model")
    ap.add_argument("--paired", action="store_true",
                    help="print the seed-paired differences of the first file's runs from the "
                         "same methods' runs in the other files (e.g. --tuned rows against "
                         "the default rows), evaluated on the same held-out episodes")
    ap.add_argument("--against", metavar="METHOD",
                    help="--paired: pair every method of the first file with METHOD's runs")
    a = ap.parse_args(argv)
    if a.paired:
        try:
            first, *others = (json.loads(Path(p).read_text()) for p in [a.out, *a.inputs])
        except (OSError, ValueError) as e:
            ap.error(f"--paired: {e}")
        if not others:
            ap.error("--paired: give the first result and at least one to pair it with")
        # Each method is paired with the first of the other files that ran it.
        rows, seen = [], set()
        for path, o in zip(a.inputs, others, strict=True):
            methods = [m for m in first["methods"] if m not in seen
                       and (a.against or m) in o["methods"]]
            if methods:
                try:
                    rows += paired_differences({**first, "methods": methods}, o, a.against)
                except ValueError as e:
                    ap.error(f"{path}: {e}")
                seen.update(methods)
        if not rows:
            ap.error(f"--paired: no file of {a.inputs} ran a method of {a.out}")
        print(format_paired(rows))
        return
    if a.brief:
        print(format_brief(json.loads(Path(a.out).read_text()), a.brief))
        return
    if a.paper_table:
        if a.inputs:
            ap.error("--paper-table takes one bench learn result")
        print(format_paper_table(json.loads(Path(a.out).read_text()), a.paper_table))
        return
    if not a.inputs:
        ap.error("give the output file and at least one input")
    if a.add_transfer:
        src, *ckpts = a.inputs
        if not ckpts:
            ap.error("--add-transfer: give OUT.json RESULT.json and one checkpoint per run")
        try:
            res = add_transfer(json.loads(Path(src).read_text()), a.add_transfer, ckpts,
                               a.device)
        except (ValueError, OSError) as e:
            ap.error(str(e))
        print(format_summary(res))
        print(f"wrote {write_json(a.out, res)}")
        return
    if a.transfer:
        src, *others = (json.loads(Path(p).read_text()) for p in a.inputs)
        table = transfer_table(src, others)
        print(format_transfer(table))
        print(f"wrote {write_json(a.out, table)}")
        return
    report(combine(a.inputs), a.out, a.plot)



def plot_curves(result: dict, path: str) -> Path:
    """Running training λ against world-steps: mean and 95 % band over seeds per method,
    with the held-out random and greedy levels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.stats import t as student_t

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for method in result["methods"]:
        rs = [r for r in result["runs"] if r["method"] == method]
        n = min(len(r["curve"]["running"]) for r in rs)
        x = np.asarray(rs[0]["curve"]["world_steps"][:n])
        y = np.asarray([r["curve"]["running"][:n] for r in rs])
        m = y.mean(0)
        line, = ax.plot(x, m, label=f"{method} ({len(rs)} seeds)")
        if len(rs) > 1:
            h = student_t.ppf(0.975, len(rs) - 1) * y.std(0, ddof=1) / math.sqrt(len(rs))
            ax.fill_between(x, m - h, m + h, color=line.get_color(), alpha=0.2)
    ev = result["eval"]
    for name, style in (("random", ":"), ("greedy", "--")):
        ax.axhline(ev[name]["efficiency"]["mean"], color="k", ls=style, lw=1,
                   label=f"{name} (held-out)")
    ax.set_xlabel("world-steps")
    ax.set_ylabel("λ, running mean of the training episodes")
    ax.set_title(f"{result['map']}: {result['worlds']} worlds, {result['device']}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p


if __name__ == "__main__":
    main()
