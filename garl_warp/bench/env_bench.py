"""Env throughput: world-steps/s of each backend and device over a range of world counts.

Random actions (a pool drawn before timing), observations built every step, warm-up
excluded, the median of repeats. Also prints the bandwidth floor of a Warp step: the
bytes its arrays must move per world over the device's measured copy bandwidth.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import time
from pathlib import Path

import torch

from ..env import make_env
from ..io import write_json

DEFAULT_WORLDS = (1, 16, 256, 4096, 16384)
"""World counts of the env benchmark when none are asked for."""
QUICK_WORLDS = (1, 16, 256)
"""The same with ``--quick``."""


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def copy_bandwidth(device: torch.device, nbytes: int = 1 << 28) -> float:
    """Measured device-to-device copy bandwidth in bytes/s (read + write counted)."""
    src = torch.empty(nbytes // 4, dtype=torch.float32, device=device)
    dst = torch.empty_like(src)
    for _ in range(3):
        dst.copy_(src)
    _sync(device)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        dst.copy_(src)
        _sync(device)
        times.append(time.perf_counter() - t0)
    return 2 * nbytes / min(times)


def step_bytes_per_world(env) -> int:
    """Bytes a Warp step reads and writes per world: every per-world array once each way
    (an upper-bound count of traffic; static map arrays are cached and not counted)."""
    import warp as wp

    d = env.data
    arrays = {k: v for k, v in vars(d).items() if isinstance(v, wp.array)}
    total = sum(v.capacity for v in arrays.values() if v.shape and v.shape[0] == d.num_worlds)
    # The final-observation copies are touched only when an episode ends.
    finals = sum(v.capacity for k, v in arrays.items() if k.startswith("final_"))
    return int(2 * (total - finals) // d.num_worlds)


def time_env(env, steps: int, repeats: int, warmup: int = 3) -> float:
    """Median seconds per step over ``repeats`` runs of ``steps`` steps."""
    g = torch.Generator(device=env.device).manual_seed(0)
    pool = [env.random_action(g) for _ in range(4)]
    env.reset()
    for i in range(warmup):
        env.step(pool[i % len(pool)])
    _sync(env.device)
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for i in range(steps):
            env.step(pool[i % len(pool)])
        _sync(env.device)
        runs.append((time.perf_counter() - t0) / steps)
    return statistics.median(runs)


def machine_info() -> dict:
    info = {"python": platform.python_version(), "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(), "torch": torch.__version__}
    try:
        import warp as wp

        info["warp"] = wp.__version__
    except ImportError:
        pass
    if torch.cuda.is_available():
        info["gpu"] = torch.cuda.get_device_name(0)
    # A copy of the source shipped without its .git (or with a stale one, e.g. to a GPU
    # host) names its commit through the environment, which then wins.
    info["git_commit"] = os.environ.get("GARL_WARP_COMMIT", "")
    if not info["git_commit"]:
        try:
            # The project's own commit, wherever the command was started from.
            info["git_commit"] = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True,
                                                text=True, check=True,
                                                cwd=Path(__file__).parent).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            info["git_commit"] = "unknown"
    return info


def device_name(device: torch.device) -> str:
    if device.type == "cuda":
        return f"cuda ({torch.cuda.get_device_name(device)})"
    return f"cpu ({platform.processor() or platform.machine()}, {torch.get_num_threads()} threads)"


def env_record(kind: str, env, sec: float, extra: dict) -> dict:
    """One benchmark record of ``env`` at ``sec`` seconds per step."""
    agents = env.num_ugvs + env.num_uavs
    rec = {"kind": kind, "backend": env.backend + ("+graph" if getattr(env, "use_graph", False)
                                                  else ""),
           "device": device_name(env.device), "map": env.map.name, "worlds": env.num_worlds,
           "num_ugvs": env.num_ugvs, "uavs_per_ugv": env.cfg.uavs_per_ugv,
           "sensors": env.num_sensors, "sec_per_step": sec,
           "world_steps_per_s": env.num_worlds / sec,
           "agent_steps_per_s": env.num_worlds * agents / sec, **extra}
    if env.device.type == "cuda":
        rec["peak_mem_bytes_per_world"] = torch.cuda.max_memory_allocated(env.device) / max(
            1, env.num_worlds)
        torch.cuda.reset_peak_memory_stats(env.device)
    if env.backend == "warp":
        rec["bytes_per_world_step"] = step_bytes_per_world(env)
    return rec


def steps_for(env, budget_s: float) -> int:
    """Steps per repeat that fit ``budget_s`` over 3 repeats, from a one-step probe."""
    probe = time_env(env, 1, 1, warmup=1)
    return max(2, min(200, int(budget_s / 3 / max(probe, 1e-6))))


def run_env_bench(map_name: str = "kaist-like", worlds: tuple[int, ...] = DEFAULT_WORLDS,
                  devices: tuple[str, ...] | None = None, quick: bool = False,
                  backends: tuple[str, ...] = ("warp", "numpy"), max_numpy_worlds: int = 16,
                  out: str | Path | None = None, budget_s: float = 5.0) -> list[dict]:
    """Env only, random actions: each backend (warp plain and CUDA graph, torch, numpy)
    on each device at each world count. Prints a row per record; returns the records
    (and writes them as JSON to ``out``)."""
    if devices is None:
        devices = ("cpu", "cuda") if torch.cuda.is_available() else ("cpu",)
    plans: list[tuple[str, str, bool]] = []
    for dev in devices:
        if "warp" in backends:
            plans.append(("warp", dev, False))
            if dev.startswith("cuda"):
                plans.append(("warp", dev, True))
        if "torch" in backends:
            plans.append(("torch", dev, False))
    if "numpy" in backends:
        plans.append(("numpy", "cpu", False))
    cpu_worlds_cap = 256 if quick else 4096
    records: list[dict] = []
    for backend, dev, graph in plans:
        bw = copy_bandwidth(torch.device(dev)) if backend == "warp" else None
        for w in worlds:
            if backend == "numpy" and w > max_numpy_worlds:
                continue
            if backend != "numpy" and dev == "cpu" and w > cpu_worlds_cap:
                continue
            kw = {"use_graph": graph} if backend == "warp" else {}
            try:
                env = make_env(map_name, num_worlds=w, device=dev, backend=backend,
                               validate=False, **kw)
                steps = steps_for(env, budget_s)
                sec = time_env(env, min(steps, 20) if quick else steps, 3)
            except torch.cuda.OutOfMemoryError:
                torch.cuda.empty_cache()
                print(f"{backend} {dev} W={w}: out of device memory, stopping this series")
                break
            extra = {}
            if bw:
                extra = {"copy_bandwidth_Bps": bw,
                         "bandwidth_floor_sec_per_step": step_bytes_per_world(env) * w / bw}
            rec = env_record("env", env, sec, extra)
            records.append(rec)
            print(_row(rec), flush=True)
            del env
    if out is not None:
        write_json(out, {"machine": machine_info(), "records": records})
    return records


def _row(r: dict) -> str:
    floor = r.get("bandwidth_floor_sec_per_step")
    extra = f"  floor {floor * 1e6:9.1f} us" if floor else ""
    return (f"{r['backend']:<11} {r['device'][:38]:<38} W={r['worlds']:>6}  "
            f"{r['sec_per_step'] * 1e6:11.1f} us/step  {r['world_steps_per_s']:12.4g} world-steps/s"
            f"  {r['agent_steps_per_s']:12.4g} agent-steps/s{extra}")


def print_table(records: list[dict]) -> None:
    print(f"{'backend':<11} {'device':<38} {'worlds':>8} {'us/step':>13} "
          f"{'world-steps/s':>14} {'agent-steps/s':>14}")
    for r in records:
        print(_row(r))


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--map", default="kaist-like")
    ap.add_argument("--out", default="bench_env.json")
    a = ap.parse_args()
    recs = run_env_bench(a.map, quick=a.quick, out=a.out)
    print(json.dumps(recs[-1], indent=1))
