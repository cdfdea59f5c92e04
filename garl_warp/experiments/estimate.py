"""Estimated wall time of a plan from measured training throughput: the ``train`` and
``train_population`` records of ``garl-warp bench`` JSON files under benchmarks/results/
(``bench train``, ``bench train --populations``), and those a GPU record keeps
(``python -m garl_warp.bench.gpu_record``: its ``train`` and ``population`` lists)."""

from __future__ import annotations

import json
from pathlib import Path

from ..bench.gpu_record import TRAINING_PARTS
from .plan import Plan, RunSpec

RESULTS_DIR = Path(__file__).resolve().parents[2] / "benchmarks" / "results"


def measured_throughput(device: str, results_dir: Path = RESULTS_DIR) -> list[dict]:
    """Training records measured on this kind of device, each with ``worlds`` (per run),
    ``population`` (runs in the process, 1 alone) and ``iteration_s`` (seconds per
    training iteration of the whole process)."""
    kind = "cuda" if device.startswith("cuda") else "cpu"
    recs = []
    for f in sorted(results_dir.glob("*.json")) if results_dir.is_dir() else []:
        try:
            data = json.loads(f.read_text())
        except (OSError, ValueError):
            continue
        if not isinstance(data, dict):
            continue
        # A bench JSON keeps its records under "records"; a GPU record keeps each part's.
        rows = []
        for key in ("records", *TRAINING_PARTS):
            if isinstance(data.get(key), list):
                rows += [r for r in data[key] if isinstance(r, dict)]
        for r in rows:
            if not str(r.get("device", "")).startswith(kind):
                continue
            speed = r.get("speed") if isinstance(r.get("speed"), dict) else None
            if r.get("kind") == "train":
                recs.append({"method": r["method"], "worlds": r["worlds"], "population": 1,
                             "iteration_s": r["rollout_s"] + r["update_s"], "file": f.name,
                             "speed": speed})
            elif r.get("kind") == "train_population":
                recs.append({"method": r["method"], "worlds": r["worlds_per_run"],
                             "population": r["population"],
                             "iteration_s": r["wall_s_per_iteration"], "file": f.name,
                             "speed": speed})
    return recs


def at_current_speed(recs: list[dict]) -> list[dict]:
    """The records measured at today's speed settings (every field of ``TrainConfig``'s
    speed-only settings the record kept equals today's default: a record made before a
    field existed keeps only the older ones), or all of them where none is: the code got
    faster since the older records, so they overestimate."""
    from ..bench.train_bench import speed_settings
    from ..training.config import TrainConfig

    now = speed_settings(TrainConfig())
    current = [r for r in recs if r.get("speed") and all(now.get(k) == v
                                                         for k, v in r["speed"].items())]
    return current or recs


def _iteration_seconds(recs: list[dict], method: str, worlds: int, runs: int) -> float:
    """Seconds per iteration of ``runs`` runs of ``worlds`` worlds in one process: the
    record of the method (else GARL's, else any) nearest in total worlds, scaled by the
    ratio of total worlds where more are asked than measured (below that an iteration is
    bound by launches and Python, not by the worlds)."""
    pool = [r for r in recs if r["method"] == method] or [
        r for r in recs if r["method"] == "garl"] or recs
    want = worlds * runs
    best = min(pool, key=lambda r: (abs(r["worlds"] * r["population"] - want),
                                    abs(r["population"] - runs)))
    return best["iteration_s"] * max(1.0, want / (best["worlds"] * best["population"]))


def estimate_seconds(plan: Plan, device: str, population: bool = True
                     ) -> tuple[float | None, str]:
    """(seconds, how it was estimated); seconds is None when nothing was measured on this
    kind of device. Runs that train as one population (``population``, as
    :func:`.runner.run_plan` groups them) are timed as one process of all of them; the
    others one by one. Evaluation is not counted."""
    from .runner import population_key

    recs = at_current_speed(measured_throughput(device))
    if not recs:
        return None, (f"no training throughput measured on {device} yet "
                      f"(`garl-warp bench train` writes one)")
    groups: dict[str, list[RunSpec]] = {}
    for s in plan.trained_runs:
        key = (population_key(s) if population else None) or s.key
        groups.setdefault(key, []).append(s)
    total = 0.0
    for specs in groups.values():
        s = specs[0]
        total += s.iterations * _iteration_seconds(recs, s.method, s.num_worlds, len(specs))
    src = ", ".join(sorted({r["file"] for r in recs}))
    return total, f"from measured training throughput in {src}"
