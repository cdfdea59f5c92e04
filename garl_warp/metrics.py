"""The episode metrics (SPEC §2) and returns as one table.

Every backend reports these keys in ``info["episode"]``; the rollout, the evaluation
protocol, the tensorboard log, the experiment results, the report and the benchmarks all
read their keys, symbols, tags and columns from :data:`EPISODE_METRICS`. Adding a metric is
one row here plus its computation: the Warp kernel (``kernels/metrics.py``, writing the
(W,) array of ``kernels.types.Data`` named in ``field``), the torch backend and the NumPy
reference.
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
    then the returns."""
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
    EpisodeMetric(key="collection_ratio", symbol="ψ", name="ψ collection", tag="psi_collection",
                  equation="eq. 3", definition="1 - sum d_T / sum d_0", kind="metric",
                  column=1, field="ep_psi", paper=True, figure=4, bounded=True),
    EpisodeMetric(key="fairness", symbol="ξ", name="ξ fairness", tag="xi_fairness",
                  equation="eq. 4", definition="Jain's index of the per-sensor collected fractions",
                  kind="metric", column=2, field="ep_xi", paper=True, figure=5, bounded=True),
    EpisodeMetric(key="cooperation", symbol="ζ", name="ζ cooperation", tag="zeta_cooperation",
                  equation="eq. 5", definition="effective flights / flights, counted at recall",
                  kind="metric", column=3, field="ep_zeta", paper=True, figure=6, bounded=True),
    EpisodeMetric(key="energy_ratio", symbol="β", name="β energy", tag="beta_energy",
                  equation="authors' code (eq. 6 under paper-text)",
                  definition="energy used / (N delta_max T eta)", kind="metric", column=4,
                  field="ep_beta", follows_semantics=True, paper=True),
    EpisodeMetric(key="efficiency", symbol="λ", name="λ efficiency", tag="lambda_efficiency",
                  equation="eq. 7", definition="psi xi zeta / beta", kind="metric", column=0,
                  field="ep_lambda", follows_semantics=True, paper=True, figure=3),
    EpisodeMetric(key="energy_ratio_eq6", symbol="β₆", name="β₆ (eq. 6)", tag="beta_energy_eq6",
                  equation="eq. 6", definition="energy used / (sum e0 + sum recharged)",
                  kind="metric", column=6, field="ep_beta6"),
    EpisodeMetric(key="efficiency_eq6", symbol="λ₆", name="λ₆ (eq. 6 β)",
                  tag="lambda_efficiency_eq6", equation="eq. 7 with eq. 6",
                  definition="psi xi zeta / beta_eq6", kind="metric", column=5, field="ep_lambda6"),
    EpisodeMetric(key="return_ugv", symbol="UGV return", name="UGV return",
                  tag="episode_return_ugv", equation="eq. 12",
                  definition="sum over slots of the mean UGV reward", kind="return", column=7,
                  field="ep_ret_ugv", follows_semantics=True),
    EpisodeMetric(key="return_uav", symbol="UAV return", name="UAV return",
                  tag="episode_return_uav", equation="eq. 13",
                  definition="sum over slots of the mean UAV reward", kind="return", column=8,
                  field="ep_ret_uav", follows_semantics=True),
)
"""The rows, in the order the episode computes them (β and λ after the fractions)."""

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
