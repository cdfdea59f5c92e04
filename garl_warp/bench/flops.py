"""The networks' work per world-step of training: the matrix-multiply and convolution
floating-point operations of one iteration's rollout (policy calls) and update (forward,
backward), counted by ``torch.utils.flop_counter.FlopCounterMode`` on one lone run.

A card's training rate is bounded by this work over the rate its kernels reach, so the
count says what a target such as 1e6 world-steps/s asks of a card (the TFLOP/s column),
and which network the work is in. Elementwise operations, gathers and the env's kernels
are not counted (the env is measured apart: ``bench env``). The count does not depend on
the device: it is taken on the CPU, in float32, with the CPU's minibatch widths (on CUDA
graphed widths round up by at most 1/16 of padding rows), so it is the work of the same
configuration on a card.

Usage: ``garl-warp bench flops --methods garl --train-worlds 64 --out flops.json``
"""

from __future__ import annotations

import tempfile

from torch.utils.flop_counter import FlopCounterMode

from ..io import write_json
from .env_bench import machine_info

FLOPS_WORLDS = 64
"""Worlds of the counted run when none are asked for (the per-world-step work hardly
depends on it: the batch, and so the minibatches, grow with the worlds)."""
FLOPS_ITERATIONS = 2
"""Iterations run; the last one is counted (the first one's value normaliser is fresh)."""
TARGET_WORLD_STEPS_PER_S = 1e6
"""The training rate the ``TFLOP/s`` column is worked out for."""


def _ops(mode: FlopCounterMode) -> dict[str, int]:
    """The counted operations' FLOPs by ATen operation name (e.g. ``convolution``)."""
    counts = mode.get_flop_counts().get("Global", {})
    return {getattr(op, "__name__", str(op)).split(".")[0]: int(n) for op, n in counts.items()}


def count_flops(method: str = "garl", map_name: str = "kaist-like",
                num_worlds: int = FLOPS_WORLDS, iterations: int = FLOPS_ITERATIONS,
                seed: int = 0, env_overrides: dict | None = None, **overrides) -> dict:
    """FLOPs of the last of ``iterations`` training iterations of one lone run on the CPU.

    Args:
        env_overrides: EnvConfig fields, e.g. ``num_ugvs=8``.
        overrides: TrainConfig fields (``maddpg.FIELD`` keys nest), e.g. ``hidden=32``.

    Returns:
        a record: ``rollout_flops`` and ``update_flops`` (the iteration's totals), their
        ``*_per_world_step`` (over ``num_worlds`` x episode slots), ``*_by_op`` (FLOPs per
        ATen operation), ``update_steps`` (the minibatch steps the update took per agent
        type), and ``tflops_at_target`` (TFLOP/s the counted work needs at
        :data:`TARGET_WORLD_STEPS_PER_S`).
    """
    if iterations < 1:
        raise ValueError(f"--train-iterations must be >= 1, got {iterations}")
    from garl_warp.training import make_trainer
    from garl_warp.training.config import TrainConfig

    from ..env import EnvConfig
    from .learn_bench import train_kwargs

    with tempfile.TemporaryDirectory() as tmp:
        cfg = TrainConfig(method=method, map=map_name, num_worlds=num_worlds,
                          iterations=iterations, device="cpu", seed=seed, run_dir=tmp,
                          max_minutes=None, env=EnvConfig.from_kwargs(**(env_overrides or {})),
                          **train_kwargs(overrides))
        tr = make_trainer(cfg)
        learner = tr.learner
        for it in range(iterations):
            gen = tr.seed_iteration(it)  # the loop's seeds for this iteration
            if it < iterations - 1:
                learner.rollout(it)
                learner.update(it, gen)
                continue
            with FlopCounterMode(display=False) as roll:
                learner.rollout(it)
            with FlopCounterMode(display=False) as upd:
                logs = learner.update(it, gen)
        steps = num_worlds * tr.env.cfg.episode_slots
    rollout, update = roll.get_total_flops(), upd.get_total_flops()
    per_step = (rollout + update) / steps
    return {"kind": "flops", "method": method, "map": map_name, "worlds": num_worlds,
            "iteration": iterations, "world_steps": steps,
            "rollout_flops": int(rollout), "update_flops": int(update),
            "rollout_flops_per_world_step": rollout / steps,
            "update_flops_per_world_step": update / steps,
            "flops_per_world_step": per_step,
            "rollout_by_op": _ops(roll), "update_by_op": _ops(upd),
            "update_steps": {k: float(v.float().mean()) for k, v in logs.items()
                             if k.endswith("_steps")},
            "target_world_steps_per_s": TARGET_WORLD_STEPS_PER_S,
            "tflops_at_target": per_step * TARGET_WORLD_STEPS_PER_S / 1e12,
            "overrides": {k: str(v) for k, v in overrides.items()},
            "env_overrides": {k: str(v) for k, v in (env_overrides or {}).items()}}


def flops_table(records: list[dict]) -> str:
    """The records as the markdown table docs/benchmarks.md shows (``python -m
    garl_warp.bench.flops --table FILE`` prints it): MFLOP per world-step of the rollout
    and the update, the update's share in convolutions, and the TFLOP/s the target rate
    needs."""
    from .report import settings

    target = f"{TARGET_WORLD_STEPS_PER_S:.0e}".replace("e+0", "e")
    lines = ["| method | settings | worlds | rollout MFLOP / world-step | update MFLOP / "
             "world-step | update in convolutions | update steps (UGV, UAV) | "
             f"TFLOP/s at {target} world-steps/s |",
             "|---|---|---|---|---|---|---|---|"]
    for r in records:
        conv = sum(v for k, v in r["update_by_op"].items() if k.startswith("convolution"))
        share = conv / r["update_flops"] if r["update_flops"] else 0.0
        st = r["update_steps"]
        lines.append(f"| {r['method']} | {settings(r.get('overrides'))} | {r['worlds']} | "
                     f"{r['rollout_flops_per_world_step'] / 1e6:.2f} | "
                     f"{r['update_flops_per_world_step'] / 1e6:.2f} | {share:.0%} | "
                     f"{st.get('ugv_steps', 0):g}, {st.get('uav_steps', 0):g} | "
                     f"{r['tflops_at_target']:.1f} |")
    return "\n".join(lines) + "\n"


def run_flops_bench(methods: tuple[str, ...] = ("garl",), map_name: str = "kaist-like",
                    num_worlds: int = FLOPS_WORLDS, iterations: int = FLOPS_ITERATIONS,
                    out: str | None = None, env_overrides: dict | None = None,
                    **overrides) -> list[dict]:
    """:func:`count_flops` for each method; prints :func:`flops_table`, writes JSON."""
    records = []
    for m in methods:
        records.append(count_flops(m, map_name, num_worlds, iterations,
                                   env_overrides=env_overrides, **overrides))
        if out:  # after every method: a run cut short keeps what it counted
            write_json(out, {"machine": machine_info(), "records": records})
    print(flops_table(records), end="", flush=True)
    return records


if __name__ == "__main__":
    import argparse
    import json
    from pathlib import Path

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", metavar="FILE", required=True,
                    help="print the table of a bench flops JSON")
    a = ap.parse_args()
    print(flops_table(json.loads(Path(a.table).read_text())["records"]), end="")
