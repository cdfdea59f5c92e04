"""Means and 95 % intervals over seeds (Student t, as runs per cell are few)."""

from __future__ import annotations

import math
from collections import defaultdict

from scipy import stats

GROUP = ("experiment", "map", "method", "U", "V", "mc_layers", "e_layers", "checkpoint",
         "metric")


def interval(values: list[float], level: float = 0.95) -> tuple[float, float]:
    """(mean, half-width of the ``level`` t-interval); half-width is NaN for one value."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, math.nan
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    return mean, float(stats.t.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n)


def summarise(rows: list[dict]) -> list[dict]:
    """One record per cell (every field of ``GROUP``): n seeds, mean, 95 % half-width."""
    cells: dict[tuple, list[float]] = defaultdict(list)
    for r in rows:
        cells[tuple(r[k] for k in GROUP)].append(float(r["value"]))
    out = []
    for key, vals in cells.items():
        mean, half = interval(vals)
        out.append({**dict(zip(GROUP, key, strict=True)), "n": len(vals), "mean": mean,
                    "ci95": None if math.isnan(half) else half})
    return out
