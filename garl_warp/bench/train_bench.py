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

TRAIN_WORLDS = 2048
"""Worlds of a timed training run on CUDA when none is asked for."""
TRAIN_WORLDS_CPU = 16
"""Worlds of the training part of ``bench all`` on the CPU."""
TRAIN_ITERATIONS = 10
"""Timed training iterations when none are asked for."""


def run_train_bench(methods: tuple[str, ...] = METHODS, map_name: str = "kaist-like",
                    num_worlds: int = TRAIN_WORLDS, iterations: int = TRAIN_ITERATIONS,
                    device: str = "auto", seed: int = 0, out: str | None = None) -> list[dict]:
    from garl_warp.training import make_trainer
    from garl_warp.training.config import TrainConfig

    records = []
    for method in methods:
        with tempfile.TemporaryDirectory() as tmp:
            cfg = TrainConfig(method=method, map=map_name, num_worlds=num_worlds,
                              iterations=iterations, device=device, seed=seed, run_dir=tmp,
                              checkpoint_every=iterations, max_minutes=None)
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
               "seed": seed}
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


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--map", default="kaist-like")
    ap.add_argument("--worlds", type=int, default=TRAIN_WORLDS)
    ap.add_argument("--iterations", type=int, default=TRAIN_ITERATIONS)
    ap.add_argument("--device", default="auto")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="bench_train.json")
    a = ap.parse_args()
    run_train_bench(tuple(a.methods.split(",")), a.map, a.worlds, a.iterations, a.device,
                    seed=a.seed, out=a.out)
