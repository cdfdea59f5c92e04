"""The random and greedy policies on the built-in campuses and the real KAIST data, under
both metric sets, beside the paper's Table III: one command makes the README table.

``python -m garl_warp.bench.heuristic_table --out benchmarks/results/heuristics.json``
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..env import make_env
from ..io import write_json
from ..metrics import PAPER_METRICS, TABLE_METRICS
from ..paper import TABLE3
from ..policies.heuristics import POLICIES
from ..rollout import metric_summary, rollout
from .env_bench import machine_info
from .suite import SHARED

COLUMNS = tuple(m.key for m in TABLE_METRICS)
HEADER = tuple(m.symbol for m in TABLE_METRICS)
PAPER_TABLE_III = {
    campus.upper(): {"GARL": TABLE3[campus]["garl"], "GARL w/o MC, E": TABLE3[campus]["garl-no-mc-e"]}
    for campus in ("kaist", "ucla")
}
"""Paper Table III (U = 4, V' = 2): lambda, psi, xi, zeta, beta; made with the authors'
code, so its beta is the authors' (``energy_ratio``), not eq. 6."""
DEFAULT_REAL_KAIST = SHARED / "kaist"
TABLE_WORLDS = 64
"""Worlds per map and policy when none are asked for."""
TABLE_EPISODES = 4
"""Episodes per world when none are asked for."""


def run_table(maps: list[tuple[str, str, dict]], worlds: int = TABLE_WORLDS,
              episodes: int = TABLE_EPISODES,
              seed: int = 0, device: str = "cpu") -> list[dict]:
    """Random and greedy on each ``(label, source, map options)``; one row per pair."""
    rows = []
    for label, source, opts in maps:
        env = make_env(source, num_worlds=worlds, seed=seed, device=device, validate=False,
                       **opts)
        for name in ("random", "greedy"):
            out = rollout(env, POLICIES[name](env), episodes=episodes)
            rows.append({"map": label, "policy": name, "stops": env.num_stops,
                         "sensors": env.num_sensors, "metrics": metric_summary(out["metrics"])})
    return rows


def markdown(rows: list[dict]) -> str:
    """The table: our rows (means over worlds x episodes), then the paper's."""
    lines = ["| map | policy | " + " | ".join(HEADER) + " |",
             "|---|---|" + "---:|" * len(HEADER)]
    for r in rows:
        vals = [r["metrics"][k]["mean"] for k in COLUMNS]
        lines.append(f"| {r['map']} | {r['policy']} | " + " | ".join(f"{v:.3f}" for v in vals)
                     + " |")
    for campus, methods in PAPER_TABLE_III.items():
        for method, vals in methods.items():
            blank = " |" * (len(TABLE_METRICS) - len(PAPER_METRICS))
            lines.append(f"| {campus} (paper) | {method} | "
                         + " | ".join(f"{v:.3f}" for v in vals) + " |" + blank)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m garl_warp.bench.heuristic_table",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", help="write rows, table and machine info to this JSON file")
    ap.add_argument("--worlds", type=int, default=TABLE_WORLDS)
    ap.add_argument("--episodes", type=int, default=TABLE_EPISODES)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--real-kaist", default=str(DEFAULT_REAL_KAIST),
                    help="folder of the real KAIST data (skipped when absent)")
    a = ap.parse_args(argv)
    maps = [("kaist-like", "kaist-like", {}), ("ucla-like", "ucla-like", {})]
    if Path(a.real_kaist).exists():
        maps.append(("KAIST (real data)", a.real_kaist, {"num_sensors": 138}))
    rows = run_table(maps, a.worlds, a.episodes, a.seed, a.device)
    table = markdown(rows)
    print(table)
    if a.out:
        write_json(a.out, {"worlds": a.worlds, "episodes": a.episodes, "seed": a.seed,
                           "machine": machine_info(), "rows": rows, "table": table})
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
