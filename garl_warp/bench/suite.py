"""The whole benchmark in one process: env throughput per backend, scaling with the work,
env + policy inference, per-UGV inference time and memory per method (paper Table IV
layout) and full training iterations. One JSON file, one printed table per part."""

from __future__ import annotations

import statistics
import time

import torch

from ..env import make_env
from ..io import write_json
from ..maps.real import REAL_DATA
from ..models import METHODS, UAVPolicy, UGVGraph
from ..models.registry import build_ugv_policy, get_method, method_names
from ..models.ugv_base import UGVActorCritic
from .env_bench import (
    DEFAULT_WORLDS,
    _sync,
    device_name,
    env_record,
    machine_info,
    run_env_bench,
    steps_for,
    time_env,
)

PARTS = ("backends", "scaling", "policy", "table4", "train")
TABLE4_WORLDS = {"cpu": 16, "cuda": 1024}
"""Worlds of the batched Table IV timing, by device type."""
SHARED = REAL_DATA
"""The real campus data beside the repository (``garl_warp.maps.real``)."""


def _maps(quick: bool) -> list[tuple[str, str, dict]]:
    """(label, source, options) of the maps to scale over: built-ins and, when present,
    the real campuses beside the project."""
    out = [("kaist-like", "kaist-like", {}), ("ucla-like", "ucla-like", {})]
    if quick:
        return out[:1]
    if (SHARED / "kaist").is_dir():
        out.append(("kaist (real)", str(SHARED / "kaist"), {"num_sensors": 138}))
    if (SHARED / "ucla" / "core.osm").is_file():
        # OSM data carries no UGV reward factor: the authors' UCLA one is given here.
        out.append(("ucla core (real)", str(SHARED / "ucla" / "core.osm"),
                    {"num_sensors": 236, "connect_gaps": 250.0, "ugv_reward_factor": 0.75}))
    return out


def bench_scaling(device: str, worlds: int, quick: bool, budget_s: float) -> list[dict]:
    """Warp env throughput while U, V', the sensor count and the map change."""
    recs = []
    graph = device.startswith("cuda")
    # One of U, V' varies; the other stays at its EnvConfig default.
    sweeps = [("U", {"num_ugvs": u}) for u in (2, 4, 8, 16, 30)]
    sweeps += [("V'", {"uavs_per_ugv": v}) for v in (1, 2, 5)]
    sweeps += [("sensors", {"num_sensors": 138 * k}) for k in (1, 4, 16)]
    if quick:
        sweeps = sweeps[:2]
    for name, kw in sweeps:
        env = make_env("kaist-like", num_worlds=worlds, device=device, validate=False,
                       use_graph=graph, **kw)
        sec = time_env(env, steps_for(env, budget_s), 3)
        rec = env_record("env", env, sec, {"sweep": name})
        recs.append(rec)
        print(f"scaling {name:<8} U={env.num_ugvs:<3} V'={env.cfg.uavs_per_ugv} "
              f"P={env.num_sensors:<5} {rec['world_steps_per_s']:12.4g} world-steps/s", flush=True)
        del env
    for label, src, kw in _maps(quick):
        env = make_env(src, num_worlds=worlds, device=device, validate=False, use_graph=graph,
                       **kw)
        sec = time_env(env, steps_for(env, budget_s), 3)
        rec = env_record("env", env, sec, {"sweep": "map", "map_label": label,
                                            "stops": env.num_stops})
        recs.append(rec)
        print(f"scaling map {label:<18} B={env.num_stops:<4} P={env.num_sensors:<4} "
              f"{rec['world_steps_per_s']:12.4g} world-steps/s", flush=True)
        del env
    return recs


def _policies(env, method: str) -> tuple[UGVActorCritic, UAVPolicy]:
    from garl_warp.training.config import TrainConfig
    from garl_warp.training.ippo import make_policies

    ugv, uav = make_policies(env, TrainConfig(method=method))
    return ugv.eval(), uav.eval()


@torch.no_grad()
def _policy_step(env, ugv: UGVActorCritic, uav: UAVPolicy) -> None:
    """One step of env + GARL inference (actions sampled from both policies; GARL has no
    recurrent state)."""
    obs, W, N = env.obs, env.num_worlds, env.num_uavs
    with torch.autocast("cuda", dtype=torch.bfloat16, enabled=env.device.type == "cuda"):
        a, _, _, _ = ugv.act(obs, env.info["ugv_can_release"], {})
        m, _, _ = uav.act(obs["uav_crop"].flatten(0, 1), obs["uav_vec"].flatten(0, 1))
    env.step({"ugv_release": a["release"], "ugv_target": a["target"],
              "uav_move": m.float().view(W, N, 2)})


def bench_policy(device: str, worlds_list, budget_s: float) -> list[dict]:
    """Env + GARL inference per step."""
    recs = []
    for w in worlds_list:
        env = make_env("kaist-like", num_worlds=w, device=device, validate=False)
        ugv, uav = _policies(env, "garl")
        env.reset()
        for _ in range(3):
            _policy_step(env, ugv, uav)
        _sync(env.device)
        t0 = time.perf_counter()
        _policy_step(env, ugv, uav)
        _sync(env.device)
        steps = max(2, min(100, int(budget_s / 3 / max(time.perf_counter() - t0, 1e-6))))
        runs = []
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(steps):
                _policy_step(env, ugv, uav)
            _sync(env.device)
            runs.append((time.perf_counter() - t0) / steps)
        rec = env_record("env+policy", env, statistics.median(runs), {"method": "garl"})
        recs.append(rec)
        print(f"env+policy garl {rec['device'][:30]:<30} W={w:>6} "
              f"{rec['world_steps_per_s']:12.4g} world-steps/s", flush=True)
    return recs


def _ugv_step(name: str, env, cfg):
    """(module, step(obs, can_release)) of method ``name``'s UGV policy on ``env``: the
    computation from a UGV observation to its action, recurrent state carried along."""
    m = get_method(name)
    if m.kind == "learner":
        return m.ugv_actor_builder()(env, cfg)
    graph = UGVGraph.from_env(env, cfg.ugv_memory_scale)
    ugv = build_ugv_policy(name, graph, env.num_ugvs, cfg).to(env.device).eval()
    state = ugv.initial_state(env.num_worlds, env.num_ugvs)

    def step(obs, can):
        nonlocal state
        a, _, _, state = ugv.act(obs, can, state)
        return a

    return ugv, step


def ugv_parameter_count(name: str, env, cfg=None) -> int:
    """Parameters of method ``name``'s UGV policy on ``env`` (Table IV's "params"; the
    default ``TrainConfig`` when ``cfg`` is None)."""
    from garl_warp.training.config import TrainConfig

    module, _ = _ugv_step(name, env, TrainConfig() if cfg is None else cfg)
    return sum(p.numel() for p in module.parameters())


def _time(step, obs, can, dev, repeats: int) -> float:
    """Median seconds of one ``step`` call (after 3 warm-up calls)."""
    with torch.no_grad(), torch.autocast("cuda", dtype=torch.bfloat16,
                                         enabled=dev.type == "cuda"):
        for _ in range(3):
            step(obs, can)
        _sync(dev)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            step(obs, can)
            _sync(dev)
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def table4_worlds(device: str) -> int:
    """:data:`TABLE4_WORLDS` for a device string (``cpu``, ``cuda``, ``cuda:N``)."""
    return TABLE4_WORLDS["cuda" if device.startswith("cuda") else "cpu"]


def bench_table4(device: str, worlds: int, maps: tuple[str, ...] = ("kaist-like", "ucla-like"),
                 methods: tuple[str, ...] | None = None, repeats: int = 10) -> list[dict]:
    """Paper Table IV for every registered method on each map: per-UGV latency from
    observation to action (one world, its U UGVs decided together, time / U), the
    amortised time per UGV over a batch of ``worlds`` worlds, parameters, and on CUDA
    the peak memory of the batched step above what was allocated before it."""
    from garl_warp.training.config import TrainConfig

    recs = []
    methods = method_names() if methods is None else methods
    cfg = TrainConfig()
    for map_name in maps:
        one = make_env(map_name, num_worlds=1, device=device, validate=False)
        many = make_env(map_name, num_worlds=worlds, device=device, validate=False)
        obs1, obs = one.reset(), many.reset()
        dev, U = many.device, many.num_ugvs
        for method in methods:
            try:
                module, step1 = _ugv_step(method, one, cfg)
            except ValueError as e:  # a method whose actor is not available here
                print(f"table4 {map_name:<10} {method:<13} skipped: {e}", flush=True)
                continue
            latency = _time(step1, obs1, one.info["ugv_can_release"], dev, repeats) / U
            del module, step1
            if dev.type == "cuda":
                torch.cuda.synchronize(dev)
                torch.cuda.empty_cache()
                base = torch.cuda.memory_allocated(dev)
                torch.cuda.reset_peak_memory_stats(dev)
            module, step = _ugv_step(method, many, cfg)
            batch = _time(step, obs, many.info["ugv_can_release"], dev, repeats)
            rec = {"kind": "inference", "method": method, "map": map_name, "backend": "torch",
                   "device": device_name(dev), "worlds": worlds, "num_ugvs": U,
                   "stops": many.num_stops, "latency_ms": latency * 1e3,
                   "per_ugv_ms": batch / (worlds * U) * 1e3, "batch_ms": batch * 1e3,
                   "params": sum(p.numel() for p in module.parameters())}
            if dev.type == "cuda":
                rec["peak_mem_bytes"] = torch.cuda.max_memory_allocated(dev) - base
            recs.append(rec)
            mem = f"{rec['peak_mem_bytes'] / 2**20:8.1f} MiB" if dev.type == "cuda" else ""
            print(f"table4 {map_name:<10} {method:<13} {rec['latency_ms']:8.3f} ms/UGV "
                  f"(1 world)  {rec['per_ugv_ms'] * 1e3:9.3f} us/UGV (batch of {worlds * U}) "
                  f"{rec['params']:>8} params {mem}", flush=True)
            del module, step
    return recs


def run_suite(a, worlds=DEFAULT_WORLDS, devices=None) -> dict:
    """``garl-warp bench all``: every part above plus training, in one run."""
    from .train_bench import TRAIN_WORLDS_CPU, run_train_bench

    quick = a.quick
    if devices is None:
        devices = ("cpu", "cuda") if torch.cuda.is_available() else ("cpu",)
    main = "cuda" if "cuda" in devices else "cpu"
    budget = 1.0 if quick else 4.0
    parts = set(getattr(a, "parts", None) or PARTS)
    out = {"machine": machine_info(), "records": []}
    recs = out["records"]
    if "backends" in parts:
        print("== env throughput per backend ==")
        recs += run_env_bench("kaist-like", worlds=worlds, devices=devices, quick=quick,
                              backends=("warp", "torch", "numpy"), budget_s=budget)
    if "scaling" in parts:
        print("== scaling with the work ==")
        recs += bench_scaling(main, 64 if main == "cpu" else 4096, quick, budget)
    if "policy" in parts:
        print("== env + policy inference ==")
        recs += bench_policy(main, (16, 64) if main == "cpu" else (256, 4096, 16384), budget)
    if "table4" in parts:
        print("== per-UGV inference (Table IV layout) ==")
        recs += bench_table4(main, table4_worlds(main),
                             maps=("kaist-like",) if quick else ("kaist-like", "ucla-like"),
                             repeats=3 if quick else 10)
    if "train" in parts:
        print("== training iterations ==")
        recs += run_train_bench(methods=("garl",) if quick else METHODS,
                                num_worlds=8 if quick else (a.train_worlds if main == "cuda"
                                                            else TRAIN_WORLDS_CPU),
                                iterations=2 if quick else a.train_iterations, device=main)
    write_json(a.out, out)
    print(f"wrote {a.out}")
    return out
