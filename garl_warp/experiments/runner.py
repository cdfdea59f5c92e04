"""Run a :class:`~garl_warp.experiments.plan.Plan`: train each run (an ordinary ``train``
run folder), evaluate its final and best checkpoints on held-out episodes, and keep one
tidy results file. A killed sweep continues with ``resume=True``: finished runs are kept,
a run with a checkpoint continues from it, the rest start afresh.

SIGINT / SIGTERM stop a sweep the way they stop ``train``: the training run in progress
ends after its iteration with its checkpoint saved and no ``result.json`` (so ``resume``
continues it), and :func:`run_plan` raises :class:`SweepInterrupted`."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from ..io import write_json
from ..metrics import METRIC_KEYS
from ..training.run import Interrupts, Rollback
from .plan import Plan, RunSpec

EVAL_SEED_OFFSET = 1_000_003
"""Held-out evaluation: the env seed of training seed s is s + this (training uses s)."""
RESULTS = "results.jsonl"


class SweepInterrupted(Exception):
    """SIGINT / SIGTERM stopped a sweep; ``signum`` is the signal, ``key`` the run it cut
    short (None when it came between runs or during an evaluation, which finishes)."""

    def __init__(self, signum: int, key: str | None):
        super().__init__(signum, key)
        self.signum, self.key = signum, key


def _device(device: str) -> str:
    """``device`` checked (``check_device``) with ``auto`` resolved; CUDA must exist."""
    from garl_warp.training.config import check_device

    if check_device(device, "--device") == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {device!r}: CUDA is not available on this machine")
    return device


def _commit() -> str:
    from ..bench.env_bench import machine_info

    return machine_info()["git_commit"][:7]


def _summarise(metrics: dict[str, np.ndarray]) -> dict[str, float]:
    return {k: float(np.mean(v)) for k, v in metrics.items() if k in METRIC_KEYS and len(v)}



def evaluate_untrained(spec: RunSpec, episodes: int, device: str) -> dict[str, float]:
    """Random or greedy on the held-out episodes of ``spec.seed`` (the same episodes the
    trained runs of that seed are evaluated on)."""
    from ..policies.heuristics import POLICIES
    from ..training.evaluation import eval_env, run_policy

    env, per_world = eval_env(spec.map, spec.env_overrides(), episodes, None, device,
                              spec.seed + EVAL_SEED_OFFSET)
    return _summarise(run_policy(env, POLICIES[spec.method], per_world, 0))


def evaluate_checkpoint(path: Path, spec: RunSpec, episodes: int, device: str,
                        trajectory: bool = False) -> tuple[dict[str, float], dict | None]:
    """A checkpoint's stochastic policy on the held-out episodes of ``spec.seed``; with
    ``trajectory``, one more episode's world-0 trajectory (arrays, for Fig. 7)."""
    from ..rollout import rollout
    from ..training.evaluation import checkpoint_policy, eval_env, run_policy

    seed = spec.seed + EVAL_SEED_OFFSET
    env, per_world = eval_env(spec.map, spec.env_overrides(), episodes, None, device, seed)
    make, _ = checkpoint_policy(path, env)
    metrics = _summarise(run_policy(env, make, per_world, 0))
    traj = None
    if trajectory:
        one, _ = eval_env(spec.map, spec.env_overrides(), 1, 1, device, seed)
        traj = rollout(one, checkpoint_policy(path, one)[0](one), record_world=0)["trajectory"]
    return metrics, traj


def _train(spec: RunSpec, folder: Path, device: str, resume: bool) -> tuple[Path, int | None]:
    """Train ``spec`` inside ``folder`` (continuing a checkpointed run there when
    ``resume``); returns the run folder and the signal that cut the run short (None when
    it finished)."""
    from garl_warp.training import make_trainer
    from garl_warp.training.config import TrainConfig

    existing = sorted(p.parent for p in folder.glob("*/checkpoint.pt"))
    if resume and existing:
        cfg = TrainConfig(resume=str(existing[-1]), device=device)
    else:
        cfg = spec.train_config(device=device, run_dir=str(folder), max_minutes=0.0,
                                checkpoint_every=max(1, spec.iterations // 10))
    trainer = make_trainer(cfg)
    trainer.train(progress=False)
    return Path(trainer.run_dir), trainer.interrupted


def population_key(spec: RunSpec) -> str | None:
    """The key shared by the runs of ``spec`` that differ only in their seed, where its
    method trains as a population (:attr:`~garl_warp.models.registry.Method.trains_together`);
    None for a method that trains alone."""
    from dataclasses import replace

    from ..models.registry import get_method

    if not spec.trained or not get_method(spec.method).trains_together:
        return None
    return replace(spec, seed=0).key.replace("__s0__", "__pop__")


def _train_population(specs: list[RunSpec], folder: Path, device: str, resume: bool
                      ) -> tuple[dict[int, Path], int | None]:
    """Train the runs ``specs`` (one key but the seed) as one population inside
    ``folder`` (continuing one there when ``resume``); returns each seed's run folder and
    the signal that cut the population short (None when it finished)."""
    from garl_warp.training.config import TrainConfig
    from garl_warp.training.population import POPULATION_FILE, PopulationTrainer

    existing = sorted(p.parent for p in folder.glob(f"*/{POPULATION_FILE}"))
    if resume and existing:
        trainer = PopulationTrainer(TrainConfig(resume=str(existing[-1]), device=device))
    else:
        first = specs[0]
        cfg = first.train_config(device=device, run_dir=str(folder), max_minutes=0.0,
                                 checkpoint_every=max(1, first.iterations // 10))
        trainer = PopulationTrainer(cfg, tuple(s.seed for s in specs))
    trainer.train(progress=False)
    return dict(zip(trainer.seeds, map(Path, trainer.run_dirs), strict=True)), \
        trainer.interrupted


def run_plan(plan: Plan, out: str | Path, device: str = "auto", resume: bool = False,
             log: Callable[[str], None] = print, population: bool = True) -> Path:
    """Execute ``plan`` under ``out`` (runs/, populations/, fig7/, results.jsonl,
    summary.json). With ``population`` the runs that differ only in their seed train as
    one population (:func:`population_key`; each run learns what it would alone, to
    float32 rounding) when the first of them comes up; each is then evaluated as a lone
    run is.

    Returns:
        the path of the results file.

    Raises:
        SweepInterrupted: SIGINT / SIGTERM stopped the sweep (see the module docstring).
    """
    device = _device(device)
    out = Path(out)
    if out.exists() and not resume and any(out.iterdir()):
        raise ValueError(f"{out}: folder exists and is not empty (use --resume to continue "
                         f"that sweep, or another --out)")
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "plan.json", {"preset": plan.preset, "eval_episodes": plan.eval_episodes,
                                   "members": plan.members,
                                   "runs": {k: s.to_dict() for k, s in plan.runs.items()}})
    commit, dev_name = _commit(), _device_label(device)
    fig7 = set(plan.members.get("fig7", []))
    todo = list(plan.runs.values())
    groups: dict[str, list[RunSpec]] = {}
    for spec in todo:
        key = population_key(spec) if population else None
        if key is not None:
            groups.setdefault(key, []).append(spec)
    groups = {k: v for k, v in groups.items() if len(v) > 1}
    trained: dict[str, dict[int, Path]] = {}  # population key -> seed -> run folder
    t_start = time.perf_counter()
    for i, spec in enumerate(todo, 1):
        folder = out / "runs" / spec.key
        done_file = folder / "result.json"
        if resume and done_file.is_file():
            log(f"[{i}/{len(todo)}] {spec.key}: done earlier, kept")
            continue
        folder.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        result = {"spec": spec.to_dict(), "commit": commit, "device": dev_name,
                  "eval_episodes": plan.eval_episodes, "checkpoints": {}}
        group = population_key(spec) if population else None
        if group in groups:
            if group not in trained:
                pending = [s for s in groups[group]
                           if not (resume and (out / "runs" / s.key / "result.json").is_file())]
                log(f"[{i}/{len(todo)}] {group}: training seeds "
                    f"{','.join(str(s.seed) for s in pending)} as one population")
                # The whole group trains (a finished population resumes to its end at once).
                trained[group], cut = _train_population(groups[group], out / "populations" /
                                                        group, device, resume)
                if cut is not None:
                    raise SweepInterrupted(cut, spec.key)
            run_dir = trained[group][spec.seed]
        elif spec.trained:
            run_dir, cut = _train(spec, folder, device, resume)
            if cut is not None:
                # Checkpointed, not finished: no result, so a resumed sweep continues it.
                raise SweepInterrupted(cut, spec.key)
        # A signal during the evaluation lets it finish (the run is complete) and stops
        # the sweep after its result is written; a second one abandons the evaluation.
        try:
            with Interrupts("finishing this run's evaluation, then stopping the "
                            "sweep (again to abandon the evaluation)") as stop:
                if spec.trained:
                    result["run_dir"] = str(run_dir.relative_to(out))
                    for which, name in (("final", "checkpoint.pt"), ("best", "best.pt")):
                        ck = run_dir / name
                        if not ck.is_file():
                            continue
                        want = spec.key in fig7 and which == "final"
                        metrics, traj = evaluate_checkpoint(ck, spec, plan.eval_episodes, device,
                                                            want)
                        result["checkpoints"][which] = metrics
                        if traj is not None:
                            (out / "fig7").mkdir(exist_ok=True)
                            np.savez_compressed(out / "fig7" / f"{spec.key}.npz", **traj)
                else:
                    result["checkpoints"]["final"] = evaluate_untrained(spec, plan.eval_episodes,
                                                                        device)
                result["seconds"] = time.perf_counter() - t0
                write_json(done_file, result)
        except Rollback as e:
            raise SweepInterrupted(e.args[0], spec.key) from None
        lam = result["checkpoints"].get("final", {}).get("efficiency", float("nan"))
        log(f"[{i}/{len(todo)}] {spec.key}: λ={lam:.4f} ({result['seconds']:.1f} s, "
            f"{time.perf_counter() - t_start:.0f} s so far)")
        if stop.signum is not None:
            raise SweepInterrupted(stop.signum, None)
    if "table4" in plan.members:
        _table4(plan, out, device, log)
    return collect_results(out)


def _device_label(device: str) -> str:
    from ..bench.env_bench import device_name

    return device_name(torch.device(device))


def _table4(plan: Plan, out: Path, device: str, log: Callable[[str], None]) -> None:
    """Per-UGV inference latency, parameters and memory of every method on each map."""
    from ..bench.suite import bench_table4, table4_worlds

    recs = bench_table4(device, table4_worlds(device), maps=plan.maps)
    write_json(out / "table4.json", {"records": recs, "commit": _commit(),
                                     "device": _device_label(device)})
    log(f"table4: {len(recs)} records")


def collect_results(out: str | Path) -> Path:
    """Rebuild ``results.jsonl`` (one row per experiment, run, checkpoint and metric) from
    the finished runs' ``result.json`` files; also ``summary.json`` (mean and 95 % interval
    over seeds). Returns the results path."""
    from .stats import summarise

    out = Path(out)
    plan = json.loads((out / "plan.json").read_text())
    results = {}
    for key in plan["runs"]:
        f = out / "runs" / key / "result.json"
        if f.is_file():
            results[key] = json.loads(f.read_text())
    rows = []
    for experiment, keys in plan["members"].items():
        for key in keys:
            r = results.get(key)
            if r is None:
                continue
            s = r["spec"]
            for which, metrics in r["checkpoints"].items():
                for metric, value in metrics.items():
                    rows.append({"experiment": experiment, "map": s["map"], "method": s["method"],
                                 "U": s["num_ugvs"], "V": s["uavs_per_ugv"],
                                 "mc_layers": s["mc_layers"], "e_layers": s["e_layers"],
                                 "seed": s["seed"], "checkpoint": which, "metric": metric,
                                 "value": value, "budget": s["budget"], "commit": r["commit"],
                                 "device": r["device"]})
    t4 = out / "table4.json"
    if t4.is_file():
        t = json.loads(t4.read_text())
        for rec in t["records"]:
            for metric in ("latency_ms", "per_ugv_ms", "params", "peak_mem_bytes"):
                if metric in rec:
                    rows.append({"experiment": "table4", "map": rec["map"],
                                 "method": rec["method"], "U": rec["num_ugvs"], "V": None,
                                 "mc_layers": None, "e_layers": None, "seed": None,
                                 "checkpoint": None, "metric": metric, "value": rec[metric],
                                 "budget": None, "commit": t["commit"], "device": t["device"]})
    path = out / RESULTS

    from ..io import atomic_write

    def _write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as f:
            for row in rows:
                f.write(json.dumps(row) + "\n")

    atomic_write(path, _write)
    write_json(out / "summary.json", summarise(rows))
    return path
