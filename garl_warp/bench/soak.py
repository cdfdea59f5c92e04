"""Soak benchmark: a long run of random actions that checks the world stays sane.

Every step: no NaN/inf in the state, observations or rewards; UAV energy within [0, e0];
sensor data never negative and never growing within an episode; at each episode's end
every metric of ``garl_warp.metrics`` finite and >= 0, the fractions (ψ, ξ, ζ) <= 1.
The checks are accumulated on the device and read once per episode (no host sync per
step on a GPU). Resident memory (and device memory on CUDA) is sampled once per episode;
its drift after the warm-up episodes is reported. Prints a table and writes JSON.
"""

from __future__ import annotations

import math
import os
import resource
import time

import torch

from ..env import make_env
from ..io import write_json
from ..metrics import EPISODE_METRICS
from .env_bench import device_name, machine_info

CHECKS = ("non_finite_state", "non_finite_obs", "non_finite_reward", "energy_out_of_range",
          "data_negative", "data_grew", "metric_out_of_range")
SOAK_WORLDS = 256
"""Worlds stepped together when none is asked for."""
SOAK_WORLD_STEPS = 1e7
"""World-steps to run when none is asked for."""
WARMUP_EPISODES = 2
# Memory counts as flat when it drifts less than this after the warm-up (bytes, share).
FLAT_BYTES, FLAT_SHARE = 32 * 2**20, 0.05


def resident_bytes() -> int:
    """Current resident set size of this process (peak where /proc is missing)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def device_used_bytes(device: torch.device) -> int | None:
    """Memory in use on a CUDA device by everything (Warp and torch allocations alike)."""
    if device.type != "cuda":
        return None
    free, total = torch.cuda.mem_get_info(device)
    return int(total - free)


def _drift(samples: list[int]) -> dict:
    """Drift of the samples taken after the warm-up: last - first, and the range."""
    after = samples[WARMUP_EPISODES:] or samples[-1:]
    first = after[0]
    drift = after[-1] - first
    return {"after_warmup_bytes": first, "end_bytes": after[-1], "drift_bytes": drift,
            "drift_share": drift / first if first else 0.0, "range_bytes": max(after) - min(after),
            "flat": abs(drift) < max(FLAT_BYTES, FLAT_SHARE * first)}


def run_soak(map_name: str = "kaist-like", backend: str = "warp", device: str = "cpu",
             world_steps: float = SOAK_WORLD_STEPS, num_worlds: int = SOAK_WORLDS, seed: int = 0,
             out: str | None = None, progress: bool = True) -> dict:
    """Step ``num_worlds`` worlds with uniform random actions until ``world_steps``
    world-steps are done (rounded up to whole episodes); returns the record (also written
    to ``out`` as JSON). ``violations`` counts every failed check; all must be 0."""
    from tqdm import tqdm

    if not num_worlds >= 1 or not world_steps >= 1:
        raise ValueError(f"soak needs num_worlds >= 1 and world_steps >= 1, got {num_worlds}, "
                         f"{world_steps}")
    env = make_env(map_name, num_worlds=num_worlds, device=device, seed=seed, backend=backend,
                   validate=False)
    dev, T, e0 = env.device, env.cfg.episode_slots, env.cfg.uav_battery
    episodes = max(WARMUP_EPISODES + 1, math.ceil(world_steps / (num_worlds * T)))
    g = torch.Generator(device=dev).manual_seed(seed)
    bad = {k: torch.zeros((), dtype=torch.int64, device=dev) for k in CHECKS}
    obs = env.reset()
    prev = env.state["sensor_data"].clone()
    rss, dev_mem, finished = [], [], 0
    t0 = time.perf_counter()
    with tqdm(total=episodes, desc=f"soak {backend} {dev}", unit="episode",
              disable=None if progress else True) as bar:
        for _ in range(episodes):
            for _ in range(T):
                obs, rew, term, _, info = env.step(env.random_action(g))
                s = env.state
                bad["non_finite_state"] += sum(
                    (~torch.isfinite(s[k].float())).sum()
                    for k in ("ugv_pos", "uav_pos", "uav_energy", "sensor_data", "memory"))
                bad["non_finite_obs"] += sum((~torch.isfinite(v.float())).sum()
                                             for v in obs.values())
                bad["non_finite_reward"] += sum((~torch.isfinite(v)).sum() for v in rew.values())
                energy = s["uav_energy"]
                bad["energy_out_of_range"] += ((energy < 0) | (energy > e0 * (1 + 1e-6))).sum()
                data = s["sensor_data"]
                bad["data_negative"] += (data < 0).sum()
                # A world that ended this step was reset: its data is drawn anew.
                bad["data_grew"] += ((data > prev) & ~term[:, None]).sum()
                prev.copy_(data)
                # Episode metrics are valid where a world ended (masked, not indexed: no sync).
                ep = info["episode"]
                for m in (m for m in EPISODE_METRICS if m.kind == "metric"):
                    v = ep[m.key]
                    wrong = (v < 0) | ~torch.isfinite(v)
                    if m.bounded:
                        wrong |= v > 1
                    bad["metric_out_of_range"] += (wrong & term).sum()
            finished += int(term.sum())
            if dev.type == "cuda":
                torch.cuda.synchronize(dev)
            rss.append(resident_bytes())
            used = device_used_bytes(dev)
            if used is not None:
                dev_mem.append(used)
            bar.update(1)
    seconds = time.perf_counter() - t0
    violations = {k: int(v) for k, v in bad.items()}
    steps = episodes * T * num_worlds
    rec = {"kind": "soak", "backend": env.backend, "device": device_name(dev), "map": env.map.name,
           "worlds": num_worlds, "episodes": episodes, "world_steps": steps,
           "episodes_finished": finished, "seconds": seconds, "world_steps_per_s": steps / seconds,
           "violations": violations, "ok": not any(violations.values()),
           "resident": _drift(rss), "resident_samples": rss, "seed": seed}
    if dev_mem:
        rec["device_memory"] = _drift(dev_mem)
        rec["device_memory_samples"] = dev_mem
    rec["memory_flat"] = rec["resident"]["flat"] and rec.get("device_memory", {}).get("flat", True)
    print(table(rec))
    if out is not None:
        write_json(out, {"machine": machine_info(), "records": [rec]})
        print(f"wrote {out}")
    return rec


def table(rec: dict) -> str:
    mib = 2**20
    rows = [f"soak: {rec['backend']} on {rec['device']}, {rec['map']}, {rec['worlds']} worlds x "
            f"{rec['episodes']} episodes",
            f"{'world-steps':<24}{rec['world_steps']:>14,}",
            f"{'seconds':<24}{rec['seconds']:>14.1f}",
            f"{'world-steps/s':<24}{rec['world_steps_per_s']:>14.4g}",
            f"{'episodes finished':<24}{rec['episodes_finished']:>14,}"]
    rows += [f"{'violations: ' + k:<40}{v:>6}" for k, v in rec["violations"].items()]
    for key in ("resident", "device_memory"):
        if key in rec:
            m = rec[key]
            rows.append(f"{key + ' after warm-up':<24}{m['after_warmup_bytes'] / mib:>11.1f} MiB")
            rows.append(f"{key + ' drift':<24}{m['drift_bytes'] / mib:>+11.1f} MiB "
                        f"({m['drift_share']:+.2%}, range {m['range_bytes'] / mib:.1f} MiB)")
    rows.append(f"{'result':<24}{'OK' if rec['ok'] and rec['memory_flat'] else 'FAILED':>14}")
    return "\n".join(rows)
