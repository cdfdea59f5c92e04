"""Turn benchmark JSON files into a log-log plot and markdown tables.

``python -m garl_warp.bench.report OUT.png RESULTS.json [RESULTS.json ...]``
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..io import atomic_write, check_output_path


def settings(overrides: dict | None) -> str:
    """A training record's TrainConfig overrides as ``key=value, ...`` (``default`` where
    it has none), the column that tells apart rows of one table."""
    return ", ".join(f"{k}={v}" for k, v in sorted((overrides or {}).items())) or "default"


def load(paths: list[str]) -> list[dict]:
    """The records of benchmark JSON files (``ValueError`` naming a file that is not one)."""
    recs = []
    for p in paths:
        try:
            data = json.loads(Path(p).read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"{p}: malformed JSON ({e})") from None
        if not isinstance(data, dict) or not isinstance(data.get("records"), list):
            raise ValueError(f"{p}: not a benchmark result (no 'records' list)")
        for r in data["records"]:
            r["_machine"] = data.get("machine", {})
            recs.append(r)
    return recs


def plot(recs: list[dict], out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series: dict[str, list[tuple[int, float]]] = {}
    for r in recs:
        if r.get("kind") != "env" or r.get("sweep"):
            continue
        key = f"{r['backend']} / {r['device']}"
        series.setdefault(key, []).append((r["worlds"], r["world_steps_per_s"]))
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for key, pts in sorted(series.items()):
        pts.sort()
        ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=key)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("worlds")
    ax.set_ylabel("world-steps/s")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("kaist-like, U=4, V'=2, observations every step")
    atomic_write(out, lambda tmp: fig.savefig(tmp, dpi=120, bbox_inches="tight", format="png"))


def table(recs: list[dict]) -> str:
    rows = ["| kind | backend | device | worlds | world-steps/s | agent-steps/s | note |",
            "|---|---|---|---:|---:|---:|---|"]
    for r in recs:
        if r.get("kind") not in ("env", "env+policy", "train"):
            continue
        note = r.get("sweep", "") or r.get("method", "")
        if r.get("sweep") == "map":
            note = f"map {r.get('map_label')}"
        elif r.get("sweep"):
            note = f"{r['sweep']}: U={r['num_ugvs']} V'={r['uavs_per_ugv']} P={r['sensors']}"
        if "bandwidth_floor_sec_per_step" in r:
            note += f" floor {r['bandwidth_floor_sec_per_step'] * 1e6:.1f} us vs " \
                    f"{r['sec_per_step'] * 1e6:.1f} us"
        rows.append(f"| {r['kind']} | {r['backend']} | {r['device']} | {r['worlds']} | "
                    f"{r['world_steps_per_s']:.3g} | {r['agent_steps_per_s']:.3g} | {note} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m garl_warp.bench.report",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("plot", help="image to write (.png)")
    ap.add_argument("results", nargs="+", help="benchmark JSON files (bench --out ...)")
    a = ap.parse_args(argv)
    try:
        check_output_path(a.plot, "plot", (".png",))
        recs = load(a.results)
    except (ValueError, OSError) as e:
        print(f"{ap.prog}: error: {e}", file=sys.stderr)
        return 2
    plot(recs, a.plot)
    print(table(recs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
