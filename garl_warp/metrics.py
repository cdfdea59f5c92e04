"""The episode metrics (SPEC §2) and returns as one table.

Every backend reports these keys in ``info["episode"]``; the rollout, the evaluation
protocol, the tensorboard log, the experiment results, the report and the benchmarks all
read their keys, symbols, tags and columns from :data:`EPISODE_METRICS`. Adding a metric is
one row here plus its computation: the Warp kernel (``kernels/metrics.py``, writing the
``Data`` array named in ``field``), the torch backend and the NumPy reference.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EpisodeMetric:
    """One per-world value reported at the end of an episode."""

    key: str
    """Its key in ``info["episode"]``, in training history rows and in results files."""
    symbol: str
    """The paper's symbol (λ₆ and β₆ mark the eq. 6 pair); the returns have a word."""
    name: str
    """Its label in printed tables."""
    tag: str
    """Its tensorboard tag, under ``charts/``."""
    equation: str
    """Where its formula comes from."""
    definition: str
    """How it is computed (per world, over the episode)."""
    kind: str
    """``"metric"`` (the paper's eq. 3-7) or ``"return"`` (mean return per agent)."""
    column: int
    """Its place in printed tables: the paper's column order λ ψ ξ ζ β, then the eq. 6 pair,
    then the returns. The table itself is in the order the episode computes them (λ last
    of each set: it is made of the others)."""
    field: str
    """The ``kernels.types.Data`` array (W,) the Warp kernel writes it to."""
    follows_semantics: bool = False
    """Its formula changes with ``EnvConfig.semantics``: β and λ are the authors' code's,
    eq. 6 under ``"paper-text"``; the returns follow the rewards of the preset."""
    paper: bool = False
    """A column of the paper's Tables II and III (published values in ``garl_warp.paper``)."""
    figure: int | None = None
    """The paper's figure that plots it against U and V' (Figs. 3-6)."""
    bounded: bool = False
    """Always in [0, 1] (a fraction); the soak test checks it."""


EPISODE_METRICS: tuple[EpisodeMetric, ...] = (
    EpisodeMetric("collection_ratio", "ψ", "ψ collection", "psi_collection", "eq. 3",
                  "1 - sum d_T / sum d_0", "metric", 1, "ep_psi", paper=True, figure=4,
                  bounded=True),
    EpisodeMetric("fairness", "ξ", "ξ fairness", "xi_fairness", "eq. 4",
                  "Jain's index over the per-sensor collected fractions", "metric", 2, "ep_xi",
                  paper=True, figure=5, bounded=True),
    EpisodeMetric("cooperation", "ζ", "ζ cooperation", "zeta_cooperation", "eq. 5",
                  "effective flights / flights, counted at recall", "metric", 3, "ep_zeta",
                  paper=True, figure=6, bounded=True),
    EpisodeMetric("energy_ratio", "β", "β energy", "beta_energy", "authors' code; eq. 6",
                  "energy used / (N delta_max T eta) (authors' code); eq. 6 under paper-text",
                  "metric", 4, "ep_beta", follows_semantics=True, paper=True),
    EpisodeMetric("efficiency", "λ", "λ efficiency", "lambda_efficiency", "eq. 7",
                  "psi xi zeta / beta", "metric", 0, "ep_lambda", follows_semantics=True,
                  paper=True, figure=3),
    EpisodeMetric("energy_ratio_eq6", "β₆", "β₆ (eq. 6)", "beta_energy_eq6", "eq. 6",
                  "energy used / (sum e0 + sum recharged)", "metric", 6, "ep_beta6"),
    EpisodeMetric("efficiency_eq6", "λ₆", "λ₆ (eq. 6 β)", "lambda_efficiency_eq6", "eq. 7",
                  "psi xi zeta / beta_eq6", "metric", 5, "ep_lambda6"),
    EpisodeMetric("return_ugv", "UGV return", "UGV return", "episode_return_ugv", "eq. 12",
                  "sum over slots of the mean UGV reward", "return", 7, "ep_ret_ugv",
                  follows_semantics=True),
    EpisodeMetric("return_uav", "UAV return", "UAV return", "episode_return_uav", "eq. 13",
                  "sum over slots of the mean UAV reward", "return", 8, "ep_ret_uav",
                  follows_semantics=True),
)

BY_KEY: dict[str, EpisodeMetric] = {m.key: m for m in EPISODE_METRICS}
"""The rows by key."""
EPISODE_KEYS: tuple[str, ...] = tuple(m.key for m in EPISODE_METRICS)
"""Every key of ``info["episode"]``, in the table's order."""
METRIC_KEYS: tuple[str, ...] = tuple(m.key for m in EPISODE_METRICS if m.kind == "metric")
"""The metrics of SPEC §2 (both betas), in the table's order."""
RETURN_KEYS: tuple[str, ...] = tuple(m.key for m in EPISODE_METRICS if m.kind == "return")
"""The mean episode returns of the UGVs and the UAVs."""
PRINT_ORDER: tuple[EpisodeMetric, ...] = tuple(sorted(EPISODE_METRICS, key=lambda m: m.column))
"""Every row in printed-table order: λ ψ ξ ζ β λ₆ β₆, then the UGV and UAV returns."""
TABLE_METRICS: tuple[EpisodeMetric, ...] = tuple(m for m in PRINT_ORDER if m.kind == "metric")
"""The metrics in printed-table order: λ ψ ξ ζ β λ₆ β₆."""
PAPER_METRICS: tuple[EpisodeMetric, ...] = tuple(m for m in TABLE_METRICS if m.paper)
"""The columns of the paper's Tables II and III: λ ψ ξ ζ β."""
PAPER_KEYS: tuple[str, ...] = tuple(m.key for m in PAPER_METRICS)
"""The keys of :data:`PAPER_METRICS`."""
