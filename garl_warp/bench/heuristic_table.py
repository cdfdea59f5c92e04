"""The random and greedy policies on the built-in campuses and the real KAIST data, under
both metric sets, beside the paper's Table III: one command makes the README table.

``python -m garl_warp.bench.heuristic_table --out benchmarks/results/heuristics.json``

``--maps kaist --policies random,random-authors,greedy`` measures the real ``kaist``
campus (the authors' frame and road spine) beside the authors' own simulator on their
KAIST data (:data:`AUTHORS_ENV_KAIST`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..env import make_env
from ..io import write_json
from ..maps.real import REAL
from ..metrics import PAPER_METRICS, TABLE_METRICS
from ..paper import TABLE3
from ..policies.heuristics import AUTHORS_AXIS_SCALE, POLICIES, RandomPolicy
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
TABLE_MAPS = ("kaist-like", "ucla-like", "kaist-folder")
"""The maps of the README table (``--maps``): the two built-ins and the real KAIST folder
with all its roads in its own frame."""
TABLE_POLICIES = ("random", "greedy")
"""The policies of the README table (``--policies``)."""
POLICY_MAKERS = {
    "random": POLICIES["random"],
    "random-authors": lambda env: RandomPolicy(env, axis_scale=AUTHORS_AXIS_SCALE),
    "greedy": POLICIES["greedy"],
}
"""``--policies``: random with our move parametrisation (the square clipped to the disc),
random with the authors' (each axis x 1/√2), and the greedy heuristic."""
AUTHORS_ENV_KAIST = {
    "greedy": (3.126, 0.696, 0.696, 0.857, 0.133),
    "random-authors": (0.243, 0.338, 0.369, 0.583, 0.328),
}
"""λ, ψ, ξ, ζ, β of the greedy heuristic (ported) and a uniform random policy (their move
parametrisation) in the authors' own simulator on their KAIST data, measured with their
metric code (the project's notes on the authors' code); set beside the ``kaist`` rows."""


def table_maps(labels: tuple[str, ...], real_kaist: str | Path = DEFAULT_REAL_KAIST
               ) -> list[tuple[str, str, dict]]:
    """(label, source, map options) of the ``--maps`` names: ``kaist-like``, ``ucla-like``,
    ``kaist-folder`` (the real KAIST folder, all roads, 138 sensors) and ``kaist`` (the
    real campus in the authors' frame); the real ones are left out when their data is
    absent."""
    known = {"kaist-like": ("kaist-like", "kaist-like", {}),
             "ucla-like": ("ucla-like", "ucla-like", {}),
             "kaist-folder": ("KAIST (real data)", str(real_kaist), {"num_sensors": 138}),
             "kaist": ("kaist (real, authors' frame)", "kaist", {})}
    bad = [x for x in labels if x not in known]
    if bad:
        raise ValueError(f"--maps: unknown map(s) {bad}; choose from {sorted(known)}")
    present = {"kaist-folder": Path(real_kaist).exists(), "kaist": REAL["kaist"].path.exists()}
    return [known[x] for x in labels if present.get(x, True)]


def run_table(maps: list[tuple[str, str, dict]], worlds: int = TABLE_WORLDS,
              episodes: int = TABLE_EPISODES, seed: int = 0, device: str = "cpu",
              policies: tuple[str, ...] = TABLE_POLICIES) -> list[dict]:
    """Each of ``policies`` on each ``(label, source, map options)``; one row per pair."""
    rows = []
    for label, source, opts in maps:
        env = make_env(source, num_worlds=worlds, seed=seed, device=device, validate=False,
                       **opts)
        for name in policies:
            out = rollout(env, POLICY_MAKERS[name](env), episodes=episodes)
            rows.append({"map": label, "source": source, "policy": name,
                         "stops": env.num_stops, "sensors": env.num_sensors,
                         "metrics": metric_summary(out["metrics"])})
    return rows


def markdown(rows: list[dict]) -> str:
    """The table: our rows (means over worlds x episodes), the authors' simulator beside
    the real ``kaist`` rows, then the paper's."""
    lines = ["| map | policy | " + " | ".join(HEADER) + " |",
             "|---|---|" + "---:|" * len(HEADER)]
    blank = " |" * (len(TABLE_METRICS) - len(PAPER_METRICS))
    for r in rows:
        vals = [r["metrics"][k]["mean"] for k in COLUMNS]
        lines.append(f"| {r['map']} | {r['policy']} | " + " | ".join(f"{v:.3f}" for v in vals)
                     + " |")
    for name, vals in AUTHORS_ENV_KAIST.items():
        if any(r["source"] == "kaist" and r["policy"] == name for r in rows):
            lines.append(f"| KAIST (authors' simulator) | {name} | "
                         + " | ".join(f"{v:.3f}" for v in vals) + " |" + blank)
    for campus, methods in PAPER_TABLE_III.items():
        for method, vals in methods.items():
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
    ap.add_argument("--maps", default=",".join(TABLE_MAPS),
                    help="comma-separated: kaist-like, ucla-like, kaist-folder (the real "
                         "folder, all roads), kaist (the real campus in the authors' frame)")
    ap.add_argument("--policies", default=",".join(TABLE_POLICIES),
                    help=f"comma-separated, of {', '.join(POLICY_MAKERS)}")
    a = ap.parse_args(argv)
    policies = tuple(x for x in a.policies.split(",") if x)
    bad = [x for x in policies if x not in POLICY_MAKERS]
    if bad or not policies:
        ap.error(f"--policies: unknown policy(ies) {bad}; choose from {', '.join(POLICY_MAKERS)}")
    try:
        maps = table_maps(tuple(x for x in a.maps.split(",") if x), a.real_kaist)
    except ValueError as e:
        ap.error(str(e))
    rows = run_table(maps, a.worlds, a.episodes, a.seed, a.device, policies)
    table = markdown(rows)
    print(table)
    if a.out:
        write_json(a.out, {"worlds": a.worlds, "episodes": a.episodes, "seed": a.seed,
                           "authors_simulator_kaist": AUTHORS_ENV_KAIST,
                           "machine": machine_info(), "rows": rows, "table": table})
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
