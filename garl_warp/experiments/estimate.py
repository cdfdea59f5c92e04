"""Estimated wall time of a plan from measured training throughput (the ``train`` records
of ``garl-warp bench`` JSON files under benchmarks/results/)."""

from __future__ import annotations

import json
from pathlib import Path

from .plan import Plan

RESULTS_DIR = Path(__file__).resolve().parents[2] / "benchmarks" / "results"


def measured_throughput(device: str, results_dir: Path = RESULTS_DIR) -> list[dict]:
    """Train records (world-steps/s at a world count) measured on this kind of device."""
    kind = "cuda" if device.startswith("cuda") else "cpu"
    recs = []
    for f in sorted(results_dir.glob("*.json")) if results_dir.is_dir() else []:
        try:
            data = json.loads(f.read_text())
        except (OSError, ValueError):
            continue
        for r in data.get("records", []):
            if r.get("kind") == "train" and str(r.get("device", "")).startswith(kind):
                recs.append({**r, "file": f.name})
    return recs


def estimate_seconds(plan: Plan, device: str) -> tuple[float | None, str]:
    """(seconds, how it was estimated); seconds is None when nothing was measured on this
    kind of device. Per run: its world-steps over the throughput measured for its method
    (else GARL's) at the nearest world count; evaluation is not counted."""
    recs = measured_throughput(device)
    if not recs:
        return None, (f"no training throughput measured on {device} yet "
                      f"(`garl-warp bench train` writes one)")
    total = 0.0
    for s in plan.trained_runs:
        pool = [r for r in recs if r["method"] == s.method] or [
            r for r in recs if r["method"] == "garl"] or recs
        best = min(pool, key=lambda r: abs(r["worlds"] - s.num_worlds))
        # Per-world throughput scales with the world count until the device is full; an
        # estimate from another count is scaled by the ratio, capped at the measured rate.
        rate = best["world_steps_per_s"] * min(1.0, s.num_worlds / best["worlds"])
        total += s.world_steps / rate
    src = ", ".join(sorted({r["file"] for r in recs}))
    return total, f"from measured training throughput in {src}"
