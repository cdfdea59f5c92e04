"""Time of each stage of a Warp step (the launches of ``kernels.pipeline.step``), measured
by synchronising the device around every stage. Prints a table and writes JSON.

Usage: ``python -m garl_warp.bench.profile --device cuda --worlds 16384 --out prof.json``
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
import warp as wp

from garl_warp.kernels.collection import collect
from garl_warp.kernels.metrics import episode_step
from garl_warp.kernels.observations import keep_final, observe
from garl_warp.kernels.reset import reset_worlds
from garl_warp.kernels.reward_costs import reward_costs
from garl_warp.kernels.rewards import uav_rewards
from garl_warp.kernels.uav_motion import uav_move
from garl_warp.kernels.uav_return import uav_return
from garl_warp.kernels.ugv import ugv_act

from ..env import make_env
from ..io import write_json
from .env_bench import device_name, machine_info

# The stages in pipeline order (the final two only touch worlds whose episode ended).
STAGES = (
    ("ugv_act", ugv_act), ("uav_move", uav_move), ("collect", collect),
    ("uav_rewards", uav_rewards), ("uav_return", uav_return), ("reward_costs", reward_costs),
    ("episode_step", episode_step),
    ("observe", observe), ("keep_final", keep_final), ("reset_worlds", reset_worlds),
    ("observe_done", lambda m, d: observe(m, d, only_done=True)),
)


def profile_stages(map_name: str = "kaist-like", worlds: int = 4096, device: str = "cpu",
                   steps: int = 50, **env_options) -> list[dict]:
    """Mean seconds per step of each stage over ``steps`` random-action steps.

    Returns:
        one dict per stage: ``stage``, ``seconds``, ``share`` (of the summed stage time).
    """
    env = make_env(map_name, num_worlds=worlds, device=device, validate=False, use_graph=False,
                   **env_options)
    g = torch.Generator(device=env.device).manual_seed(0)
    pool = [env.random_action(g) for _ in range(4)]
    env.reset()
    m, d = env.model, env.data
    times = {name: [] for name, _ in STAGES}
    with wp.ScopedDevice(env.wp_device), wp.ScopedStream(env._stream):
        for i in range(steps + 3):
            a = pool[i % len(pool)]
            env._act_release.copy_(a["ugv_release"])
            env._act_target.copy_(a["ugv_target"])
            env._act_move.copy_(a["uav_move"])
            wp.synchronize_device(env.wp_device)
            for name, fn in STAGES:
                t0 = time.perf_counter()
                fn(m, d)
                wp.synchronize_device(env.wp_device)
                if i >= 3:
                    times[name].append(time.perf_counter() - t0)
    total = sum(statistics.fmean(v) for v in times.values())
    return [{"stage": k, "seconds": statistics.fmean(v), "share": statistics.fmean(v) / total}
            for k, v in times.items()]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default="kaist-like")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--worlds", default="4096", help="comma-separated world counts")
    ap.add_argument("--steps", type=int, default=50)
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
