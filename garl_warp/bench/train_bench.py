"""End-to-end training throughput (rollout + inference + update) and λ after a fixed budget,
for GARL and its ablations (or any registered method). Prints a table and writes JSON."""

from __future__ import annotations

import argparse
import statistics
import tempfile

import torch

from ..io import write_json
from ..models import METHODS
from .env_bench import device_name, machine_info
from .report import settings

TRAIN_WORLDS = 2048
"""Worlds of a timed training run on CUDA when none is asked for."""
TRAIN_WORLDS_CPU = 16
"""Worlds of the training part of ``bench all`` on the CPU."""
TRAIN_ITERATIONS = 10
"""Timed training iterations when none are asked for."""


def run_train_bench(methods: tuple[str, ...] = METHODS, map_name: str = "kaist-like",
                    num_worlds: int = TRAIN_WORLDS, iterations: int = TRAIN_ITERATIONS,
                    device: str = "auto", seed: int = 0, out: str | None = None,
                    **overrides) -> list[dict]:
    """World-steps per second of ``iterations`` training iterations of each method, one run
    of ``num_worlds`` worlds alone (median over the iterations after the first).

    Args:
        overrides: TrainConfig fields (``maddpg.FIELD`` keys nest) for every method, e.g.
            ``hidden=32, epochs=4``, the CPU configuration of ``scripts/train.sh``.
    """
    from garl_warp.training import make_trainer
    from garl_warp.training.config import TrainConfig

    from .learn_bench import train_kwargs

    kwargs = train_kwargs(overrides)

    records = []
    for method in methods:
        with tempfile.TemporaryDirectory() as tmp:
            cfg = TrainConfig(method=method, map=map_name, num_worlds=num_worlds,
                              iterations=iterations, device=device, seed=seed, run_dir=tmp,
                              checkpoint_every=iterations, max_minutes=None, **kwargs)
            tr = make_trainer(cfg)
            hist = tr.train(progress=False)
        steady = hist[1:] if len(hist) > 1 else hist
        sps = statistics.median(r["world_steps_per_s"] for r in steady)
        agents = tr.env.num_ugvs + tr.env.num_uavs
        last = hist[-3:]
        rec = {"kind": "train", "method": method, "backend": "warp",
               "device": device_name(tr.device), "map": map_name, "worlds": num_worlds,
               "iterations": len(hist), "world_steps_per_s": sps,
               "agent_steps_per_s": sps * agents,
               "rollout_s": statistics.median(r["rollout_s"] for r in steady),
               "update_s": statistics.median(r["update_s"] for r in steady),
               "efficiency_first": hist[0]["efficiency"],
               "efficiency_last3": sum(r["efficiency"] for r in last) / len(last),
               "collection_ratio_last3": sum(r["collection_ratio"] for r in last) / len(last),
               "seed": seed, "overrides": {k: str(v) for k, v in overrides.items()},
               "speed": speed_settings(tr.cfg)}
        if tr.device.type == "cuda":
            rec["peak_mem_bytes"] = torch.cuda.max_memory_allocated(tr.device)
            torch.cuda.reset_peak_memory_stats(tr.device)
        records.append(rec)
        print(f"{method:<13} {rec['device'][:34]:<34} W={num_worlds:>5} "
              f"{sps:10.4g} world-steps/s  rollout {rec['rollout_s']:.2f}s "
              f"update {rec['update_s']:.2f}s  λ {rec['efficiency_first']:.3f} -> "
              f"{rec['efficiency_last3']:.3f}"
              + (f"  peak {rec['peak_mem_bytes'] / 2**30:.1f} GiB" if "peak_mem_bytes" in rec else ""),
              flush=True)
        del tr
    if out:
        write_json(out, {"machine": machine_info(), "records": records})
    return records


SPEED_FIELDS = ("amp", "lone_direct", "minibatch_width", "population_calls", "cuda_graphs",
                "channels_last")
"""TrainConfig fields that change a training's speed but not what it learns: every train
record keeps their values as the run used them (``speed``), defaults included, so that a
record stays readable after a default moves."""


def speed_settings(cfg) -> dict:
    """``cfg``'s values of :data:`SPEED_FIELDS`."""
    return {k: getattr(cfg, k) for k in SPEED_FIELDS}


POPULATIONS = (1, 5, 20, 40)
"""Population sizes R timed on CUDA when none are asked for."""
POPULATIONS_CPU = (1, 3)
"""Population sizes R timed on the CPU when none are asked for."""


def run_population_bench(method: str = "garl", map_name: str = "kaist-like",
                         num_worlds: int = TRAIN_WORLDS_CPU, iterations: int = 3,
                         populations: tuple[int, ...] | None = None, device: str = "auto",
                         out: str | None = None, **overrides) -> list[dict]:
    """World-steps per second of one run alone (the lone trainer) and of populations of R
    runs of ``num_worlds`` worlds each (:mod:`garl_warp.training.population`), measured in
    one invocation: aggregate and per run, the wall time of an iteration over one run's,
    the share of the rollout and the update, peak GPU memory on CUDA.

    Args:
        overrides: TrainConfig fields for every run (``hidden=32, epochs=4`` is the CPU
            configuration of ``scripts/train.sh``).
    """
    from garl_warp.training import make_trainer
    from garl_warp.training.config import TrainConfig
    from garl_warp.training.population import PopulationTrainer

    from .learn_bench import train_kwargs

    overrides = train_kwargs(overrides)
    cuda = torch.cuda.is_available() and device != "cpu"
    populations = populations or (POPULATIONS if cuda else POPULATIONS_CPU)
    records: list[dict] = []

    def timed(make) -> tuple[list[dict], object]:
        with tempfile.TemporaryDirectory() as tmp:
            cfg = TrainConfig(method=method, map=map_name, num_worlds=num_worlds,
                              iterations=iterations, device=device, run_dir=tmp,
                              checkpoint_every=iterations, max_minutes=None, **overrides)
            tr = make(cfg)
            if tr.device.type == "cuda":
                torch.cuda.reset_peak_memory_stats(tr.device)
            hist = tr.train(progress=False)
        return hist, tr

    def steady(rows: list[dict], key: str) -> float:
        return statistics.median(r[key] for r in (rows[1:] if len(rows) > 1 else rows))

    hist, tr = timed(make_trainer)
    one_wall = steady(hist, "rollout_s") + steady(hist, "update_s")

    def record(kind: str, R: int, h: list[dict], t) -> None:
        rollout, update = steady(h, "rollout_s"), steady(h, "update_s")
        wall = rollout + update
        steps = num_worlds * t.env.cfg.episode_slots * R
        rec = {"kind": "train_population", "runner": kind, "method": method,
               "device": device_name(t.device), "map": map_name, "worlds_per_run": num_worlds,
               "population": R, "iterations": len(h), "wall_s_per_iteration": wall,
               "aggregate_world_steps_per_s": steps / wall,
               "per_run_world_steps_per_s": steps / wall / R,
               "wall_ratio_vs_one": wall / one_wall,
               "rollout_share": rollout / wall, "update_share": update / wall,
               "threads": torch.get_num_threads(), "overrides": overrides,
               "speed": speed_settings(t.cfg)}
        if t.device.type == "cuda":
            rec["peak_mem_bytes"] = torch.cuda.max_memory_allocated(t.device)
        records.append(rec)
        print(f"{kind:<10} R={R:>3} W={num_worlds:>5}/run  {rec['aggregate_world_steps_per_s']:9.4g} "
              f"world-steps/s in all, {rec['per_run_world_steps_per_s']:9.4g} per run, wall x"
              f"{rec['wall_ratio_vs_one']:.2f} of one run; rollout {rec['rollout_share']:.0%} "
              f"update {rec['update_share']:.0%}"
              + (f"  peak {rec['peak_mem_bytes'] / 2**30:.1f} GiB" if "peak_mem_bytes" in rec
                 else ""), flush=True)
        if out:  # after every row: a run cut short keeps what it measured
            write_json(out, {"machine": machine_info(), "records": records})

    record("alone", 1, hist, tr)
    for R in populations:
        hists, ptr = timed(lambda cfg, R=R: PopulationTrainer(cfg, tuple(range(R))))
        record("population", R, hists[0], ptr)
    return records


def population_table(records: list[dict]) -> str:
    """The ``train_population`` records as the markdown table docs/benchmarks.md shows
    (``python -m garl_warp.bench.train_bench --population-table FILE`` prints it)."""
    lines = ["| runner | settings | R | worlds per run | wall s / iteration | "
             "world-steps/s in all | per run | wall / one run alone | rollout share | threads |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        if r.get("kind") != "train_population":
            continue
        lines.append(f"| {r['runner']} | {settings(r.get('overrides'))} | {r['population']} | "
                     f"{r['worlds_per_run']} | "
                     f"{r['wall_s_per_iteration']:.2f} | {r['aggregate_world_steps_per_s']:.4g} | "
                     f"{r['per_run_world_steps_per_s']:.4g} | {r['wall_ratio_vs_one']:.2f} | "
                     f"{r['rollout_share']:.0%} | {r.get('threads', '–')} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--map", default="kaist-like")
    ap.add_argument("--worlds", type=int, default=TRAIN_WORLDS)
    ap.add_argument("--iterations", type=int, default=TRAIN_ITERATIONS)
    ap.add_argument("--device", default="auto")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="bench_train.json")
    ap.add_argument("--population-table", metavar="FILE",
                    help="print the population table of a bench train --populations JSON")
    a = ap.parse_args()
    if a.population_table:
        import json
        from pathlib import Path

        print(population_table(json.loads(Path(a.population_table).read_text())["records"]),
              end="")
        raise SystemExit(0)
    run_train_bench(tuple(a.methods.split(",")), a.map, a.worlds, a.iterations, a.device,
                    seed=a.seed, out=a.out)
