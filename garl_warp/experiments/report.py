"""``garl-warp report DIR``: an experiment folder's results in the paper's layout —
Markdown tables beside the published values, one PNG per figure (error bars over seeds),
Fig. 7 as trajectory panels."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import paper
from ..metrics import BY_KEY, EPISODE_METRICS, PAPER_KEYS
from .plan import ABLATIONS, FIG7_METHODS, RunSpec

COLS = PAPER_KEYS


def _setting() -> str:
    """U and V' of the runs that do not sweep them."""
    return f"U = {RunSpec.num_ugvs}, V' = {RunSpec.uavs_per_ugv}"


def _fmt(cell: dict | None) -> str:
    if cell is None:
        return "–"
    half = cell.get("ci95")
    return f"{cell['mean']:.3f} ± {half:.3f}" if half is not None else f"{cell['mean']:.3f}"


class _Cells:
    """Summary records indexed by their fields."""

    def __init__(self, summary: list[dict]):
        self.rows = summary

    def get(self, checkpoint: str = "final", **kw) -> dict | None:
        for r in self.rows:
            if r["checkpoint"] == checkpoint and all(r[k] == v for k, v in kw.items()):
                return r
        return None

    def maps(self, experiment: str) -> list[str]:
        return sorted({r["map"] for r in self.rows if r["experiment"] == experiment})


def _table3(c: _Cells, checkpoint: str) -> list[str]:
    lines = []
    for m in c.maps("table3"):
        camp = paper.campus(m)
        pub = paper.TABLE3.get(camp, {}) if camp else {}
        head = [f"### Table III — {m} ({_setting()}; {checkpoint} checkpoints)", "",
                  "| method | " + " | ".join(f"{BY_KEY[k].symbol} ours | {BY_KEY[k].symbol} paper"
                                            for k in COLS) + " | λ eq. 6 ours |",
                  "|---|" + "---:|" * (2 * len(COLS) + 1)]
        body = []
        for method in ABLATIONS + (("random", "greedy") if checkpoint == "final" else ()):
            cells = [c.get(checkpoint if method in ABLATIONS else "final", experiment="table3",
                           map=m, method=method, metric=k) for k in COLS]
            if all(x is None for x in cells):
                continue
            p = pub.get(method)
            row = []
            for i, x in enumerate(cells):
                row += [_fmt(x), f"{p[i]:.4f}" if p else "–"]
            eq6 = c.get(checkpoint if method in ABLATIONS else "final", experiment="table3",
                        map=m, method=method, metric="efficiency_eq6")
            body.append(f"| {method} | " + " | ".join(row) + f" | {_fmt(eq6)} |")
        if body:
            lines += head + body + [""]
    return lines


def _table2(c: _Cells) -> list[str]:
    lines = []
    for m in c.maps("table2"):
        camp = paper.campus(m)
        for which, label in (("mc_layers", f"L^MC (L^E = {RunSpec.e_layers})"),
                             ("e_layers", f"L^E (L^MC = {RunSpec.mc_layers})")):
            pub = paper.TABLE2.get(camp, {}).get(which, {}) if camp else {}
            lines += [f"### Table II — {m}, varying {label}", "",
                      "| layers | " + " | ".join(f"{BY_KEY[k].symbol} ours | {BY_KEY[k].symbol} paper"
                                                for k in COLS) + " |",
                      "|---|" + "---:|" * (2 * len(COLS))]
            for n in range(1, 6):
                kw = {"mc_layers": RunSpec.mc_layers, "e_layers": RunSpec.e_layers, which: n}
                cells = [c.get(experiment="table2", map=m, method="garl", metric=k, **kw)
                         for k in COLS]
                if all(x is None for x in cells):
                    continue
                row = []
                for k, x in zip(COLS, cells, strict=True):
                    p = pub.get(k)
                    row += [_fmt(x), f"{p[n - 1]:.4f}" if p else "–"]
                lines.append(f"| {n} | " + " | ".join(row) + " |")
            lines.append("")
    return lines


def _table4(out: Path) -> list[str]:
    f = out / "table4.json"
    if not f.is_file():
        return []
    t = json.loads(f.read_text())
    lines = [f"### Table IV — per-UGV inference ({t['device']})", "",
             "| map | method | ms per UGV ours | ms paper | ms per UGV, batched | params | "
             "GPU MiB ours | MB paper |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in t["records"]:
        camp = paper.campus(r["map"])
        p = paper.TABLE4.get(r["method"])
        ms_p = f"{p[0 if camp == 'kaist' else 1]}" if p and camp else "–"
        mb_p = f"{p[2 if camp == 'kaist' else 3]}" if p and camp else "–"
        mem = f"{r['peak_mem_bytes'] / 2**20:.1f}" if "peak_mem_bytes" in r else "–"
        lines.append(f"| {r['map']} | {r['method']} | {r['latency_ms']:.4f} | {ms_p} | "
                     f"{r['per_ugv_ms']:.5f} | {r['params']} | {mem} | {mb_p} |")
    return lines + [""]


def _figures(c: _Cells, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..render import save_figure

    maps = c.maps("fig3-6")
    if not maps:
        return []
    rows = [r for r in c.rows if r["experiment"] == "fig3-6" and r["checkpoint"] == "final"]
    methods = sorted({r["method"] for r in rows})
    lines = ["### Figs. 3–6", ""]
    plotted = sorted((m for m in EPISODE_METRICS if m.figure is not None), key=lambda m: m.figure)
    for num, metric in ((m.figure, m.key) for m in plotted):
        # Constrained layout keeps the lower panels' titles clear of the upper x labels.
        fig, axes = plt.subplots(2, len(maps), figsize=(5 * len(maps), 8), squeeze=False,
                                 layout="constrained")
        for j, m in enumerate(maps):
            U, V = RunSpec.num_ugvs, RunSpec.uavs_per_ugv
            for i, (var, fixed, label) in enumerate((("U", ("V", V), f"No. of UGVs (U), V' = {V}"),
                                                     ("V", ("U", U), f"No. of UAVs (V'), U = {U}"))):
                ax = axes[i][j]
                for method in methods:
                    pts = sorted((r[var], r["mean"], r["ci95"] or 0.0) for r in rows
                                 if r["map"] == m and r["method"] == method
                                 and r["metric"] == metric and r[fixed[0]] == fixed[1])
                    if pts:
                        x, y, e = zip(*pts, strict=True)
                        ax.errorbar(x, y, yerr=e, marker="o", ms=3, capsize=2, label=method)
                ax.set_xlabel(label)
                ax.set_ylabel(f"{BY_KEY[metric].symbol} ({metric})")
                ax.set_title(m)
        axes[0][0].legend(fontsize=7)
        path = save_figure(fig, out / f"fig{num}.png")
        lines.append(f"![Fig. {num}: {metric}]({path.name})")
    lines += ["", "The paper gives no numbers for Figs. 3–6; the trends it states:", ""]
    lines += [f"- {claim}" for claim in paper.FIGURE_CLAIMS]
    lines += ["", _garl_best(rows), ""]
    return lines


def _garl_best(rows: list[dict]) -> str:
    """Checks the first stated trend on our numbers: is GARL's λ highest at every point?"""
    points: dict[tuple, dict[str, float]] = {}
    for r in rows:
        if r["metric"] == "efficiency":
            points.setdefault((r["map"], r["U"], r["V"]), {})[r["method"]] = r["mean"]
    checked = [(k, v) for k, v in points.items() if "garl" in v and len(v) > 1]
    if not checked:
        return "GARL-highest check: no points with GARL and another method."
    won = sum(1 for _, v in checked if v["garl"] >= max(v.values()))
    return (f"On our runs GARL has the highest λ at {won} of {len(checked)} (map, U, V') points "
            f"(the paper: at all of them).")


def _fig7(out: Path) -> list[str]:
    d = out / "fig7"
    files = sorted(d.glob("*.npz")) if d.is_dir() else []
    if not files:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..maps import load_map
    from ..render import draw_trajectories, save_figure

    plan = json.loads((out / "plan.json").read_text())
    by_map: dict[str, list[tuple[str, Path]]] = {}
    for f in files:
        spec = plan["runs"].get(f.stem)
        if spec:
            by_map.setdefault(spec["map"], []).append((spec["method"], f))
    slots = RunSpec("", "").env_config().episode_slots
    lines = [f"### Fig. 7 — trajectories after {slots} slots ({_setting()}, world 0)", ""]
    for k, (m, items) in enumerate(sorted(by_map.items())):
        items.sort(key=lambda x: FIG7_METHODS.index(x[0]) if x[0] in FIG7_METHODS else 99)
        mp = load_map(m)
        fig, axes = plt.subplots(1, len(items), figsize=(4.5 * len(items), 4.8), squeeze=False)
        for ax, (method, f) in zip(axes[0], items, strict=True):
            tr = np.load(f)
            draw_trajectories(ax, mp, tr["ugv_xy"], tr["uav_xy"], tr["uav_out"], tr["sensor_left"])
            ax.set_title(method)
        path = save_figure(fig, out / f"fig7_{k}.png")
        lines.append(f"![Fig. 7 on {m}]({path.name})")
    return lines + [""]


def write_report(out: str | Path) -> Path:
    """Write ``DIR/report.md`` (and the figure PNGs) from ``DIR/summary.json``."""
    out = Path(out)
    f = out / "summary.json"
    if not f.is_file():
        raise ValueError(f"{out}: no summary.json (not an experiment folder, or no run "
                         f"finished yet)")
    c = _Cells(json.loads(f.read_text()))
    plan = json.loads((out / "plan.json").read_text())
    runs = [s for s in plan["runs"].values() if s["method"] not in ("random", "greedy")]
    budgets = sorted({s["budget"] for s in runs})
    seeds = sorted({s["seed"] for s in plan["runs"].values()})
    devices = sorted({r.get("device", "") for r in _results(out)})
    lines = ["# Experiment report", "",
             f"Preset `{plan['preset']}`; {len(runs)} training runs; budget "
             f"{', '.join(f'{b:.3g}' for b in budgets) or '–'} world-steps per run; seeds "
             f"{seeds}; {plan['eval_episodes']} held-out stochastic episodes per checkpoint; "
             f"device {', '.join(devices) or '–'}. Cells: mean ± 95 % t-interval over seeds "
             f"(no interval with one seed). β is the authors' energy ratio; λ eq. 6 uses "
             f"the printed eq. 6.", ""]
    lines += _table3(c, "final") + _table3(c, "best")
    lines += _table2(c) + _table4(out) + _figures(c, out) + _fig7(out)
    path = out / "report.md"
    from ..io import atomic_write

    def _write(tmp: str) -> None:
        Path(tmp).write_text("\n".join(lines) + "\n", encoding="utf-8")

    atomic_write(path, _write)
    return path


def _results(out: Path) -> list[dict]:
    f = out / "results.jsonl"
    if not f.is_file():
        return []
    return [json.loads(x) for x in f.read_text().splitlines() if x.strip()]
