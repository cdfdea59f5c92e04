"""Time of each stage of a Warp step (the launches of ``kernels.pipeline.step``), measured
by synchronising the device around every stage. Prints a table and writes JSON. The stages
are ``kernels.pipeline.STAGES``, the sequence ``pipeline.step`` runs.

Usage: ``python -m garl_warp.bench.profile --device cuda --worlds 16384 --out prof.json``
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
import warp as wp

from garl_warp.kernels.pipeline import STAGES

from ..env import make_env
from ..io import write_json
from .env_bench import device_name, machine_info

PROFILE_WORLDS = 4096
"""Worlds profiled when no count is asked for."""
PROFILE_STEPS = 50
"""Timed steps per world count (after three warm-up steps)."""


def profile_stages(map_name: str = "kaist-like", worlds: int = PROFILE_WORLDS, device: str = "cpu",
                   steps: int = PROFILE_STEPS, **env_options) -> list[dict]:
    """Mean seconds per step of each stage over ``steps`` random-action steps.

    Returns:
        one dict per stage of ``kernels.pipeline.STAGES``, in its order: ``stage``,
        ``seconds``, ``share`` (of the summed stage time).
    """
    env = make_env(map_name, num_worlds=worlds, device=device, validate=False, use_graph=False,
                   **env_options)
    g = torch.Generator(device=env.device).manual_seed(0)
    pool = [env.random_action(g) for _ in range(4)]
    env.reset()
    m, d = env.model, env.data
    times = {stage.name: [] for stage in STAGES}
    with env.launch_scope():
        for i in range(steps + 3):
            env.load_action(pool[i % len(pool)])
            wp.synchronize_device(env.wp_device)
            for stage in STAGES:
                t0 = time.perf_counter()
                stage.run(m, d)
                wp.synchronize_device(env.wp_device)
                if i >= 3:
                    times[stage.name].append(time.perf_counter() - t0)
    total = sum(statistics.fmean(v) for v in times.values())
    return [{"stage": k, "seconds": statistics.fmean(v), "share": statistics.fmean(v) / total}
            for k, v in times.items()]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default="kaist-like")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--worlds", default=str(PROFILE_WORLDS), help="comma-separated world counts")
    ap.add_argument("--steps", type=int, default=PROFILE_STEPS)
    ap.add_argument("--out", default="profile.json")
    a = ap.parse_args(argv)
    records = []
    for w in (int(x) for x in a.worlds.split(",")):
        rows = profile_stages(a.map, w, a.device, a.steps)
        print(f"\n{a.map}, {w} worlds, {device_name(torch.device(a.device))} (synchronised per stage)")
        print(f"{'stage':<14}{'µs/step':>12}{'share':>8}")
        for r in rows:
            print(f"{r['stage']:<14}{r['seconds'] * 1e6:>12.1f}{r['share']:>8.1%}")
        total = sum(r["seconds"] for r in rows)
        print(f"{'sum':<14}{total * 1e6:>12.1f}   -> {w / total:.3g} world-steps/s unfused")
        records.append({"map": a.map, "worlds": w, "device": a.device, "stages": rows})
    write_json(a.out, {"machine": machine_info(), "profile": records})


if __name__ == "__main__":
    main()
