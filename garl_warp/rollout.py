"""Run a policy for whole episodes over a batch of worlds; metrics and throughput."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import torch

from .env.base import BatchedEnvBase
from .metrics import EPISODE_KEYS, PRINT_ORDER


def rollout(env: BatchedEnvBase, policy: Callable[[dict, dict | None], dict],
            episodes: int = 1, record_world: int | None = None, progress: bool = False,
            desc: str = "rollout") -> dict:
    """Step ``env`` with ``policy(obs, info)`` until every world finished ``episodes``.

    ``progress`` shows a bar of the slots (labelled ``desc``) on a terminal.

    Returns ``metrics`` (dict of (episodes * W,) arrays), ``world_steps_per_s`` and, with
    ``record_world``, the trajectory of that world's first episode (``ugv_xy`` (T, U, 2),
    ``uav_xy`` (T, N, 2), ``uav_out`` (T, N), ``sensor_left`` (P,)).
    """
    from tqdm import tqdm

    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    obs = env.reset()
    info: dict | None = None
    T = env.cfg.episode_slots
    found: dict[str, list[np.ndarray]] = {k: [] for k in EPISODE_KEYS}
    traj: dict[str, list] = {"ugv_xy": [], "uav_xy": [], "uav_out": []}

    def record():
        s = env.state
        traj["ugv_xy"].append(s["ugv_pos"][record_world].float().cpu().numpy().copy())
        traj["uav_xy"].append(s["uav_pos"][record_world].float().cpu().numpy().copy())
        traj["uav_out"].append(s["uav_released"][record_world].bool().cpu().numpy().copy())

    if record_world is not None:
        record()
    steps = 0
    t0 = time.perf_counter()
    for t in tqdm(range(episodes * T), desc=desc, unit="slot", leave=False,
                  disable=None if progress else True):
        action = policy(obs, info)
        if record_world is not None and t == T - 1:
            d = env.state["sensor_data"][record_world].float().cpu().numpy()
            d0 = env.state["sensor_data0"][record_world].float().cpu().numpy()
        obs, _, term, _, info = env.step(action)
        steps += 1
        if record_world is not None and t < T - 1:
            record()
        if bool(term.any()):
            for k in found:
                found[k].append(info["episode"][k][term].float().cpu().numpy().copy())
    if env.device.type == "cuda":
        torch.cuda.synchronize(env.device)
    elapsed = time.perf_counter() - t0
    out = {"metrics": {k: np.concatenate(v) if v else np.zeros(0) for k, v in found.items()},
           "world_steps_per_s": steps * env.num_worlds / elapsed, "seconds": elapsed}
    if record_world is not None:
        # Positions entering each of the T slots: the one after the last slot is replaced by
        # the automatic reset inside that step.
        out["trajectory"] = {k: np.stack(v) for k, v in traj.items()}
        out["trajectory"]["sensor_left"] = d / d0
    return out


def metric_summary(metrics: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Mean, standard deviation and count of each metric, for JSON."""
    return {k: {"mean": float(v.mean()), "std": float(v.std()), "n": int(len(v))}
            for k, v in metrics.items() if len(v)}


def metric_table(metrics: dict[str, np.ndarray]) -> str:
    """'name  mean ± std' lines for the paper's metrics (both betas) and the returns."""
    lines = []
    for m in PRINT_ORDER:
        v = metrics.get(m.key)
        if v is not None and len(v):
            lines.append(f"{m.name:<16} {v.mean():8.4f} ± {v.std():.4f}")
    return "\n".join(lines)
