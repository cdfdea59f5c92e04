"""The paper's published numbers, read off its text (Tables II-IV and the trends it states
for Figs. 3-6). Metric columns are λ, ψ, ξ, ζ, β (the authors' metrics, SPEC §2), the rows
of ``garl_warp.metrics.PAPER_METRICS``.

Table II's UCLA λ and ψ rows did not survive the paper's text extraction; they are absent
here rather than guessed.
"""

from __future__ import annotations

from .metrics import PAPER_KEYS

METRICS = PAPER_KEYS
"""The metric keys in the order of the tuples below."""
AUTHORS_BUDGET = 2_000_000
"""World-steps of one of the authors' training runs (1e4 iterations x 2 envs x 100 slots)."""

AUTHORS_MODEL = {"kaist": {"garl": (0.71, 0.08, 50)}}
"""The authors' released GARL model run in their own simulator on their KAIST data with
their metric code: (λ mean, 95 % half-width, episodes). Measured once beside this
project's world (0.7-0.9 depending on the obstacle raster rebuilt for their simulator);
the paper prints 0.997 for the same method and campus (:data:`TABLE3`)."""

# Table III (U = 4, V' = 2): method -> (λ, ψ, ξ, ζ, β).
TABLE3 = {
    "kaist": {
        "garl": (0.9970, 0.6198, 0.6391, 0.6760, 0.2786),
        "garl-no-mc": (0.7036, 0.4952, 0.5205, 0.6575, 0.2530),
        "garl-no-e": (0.8119, 0.5303, 0.5548, 0.6760, 0.2573),
        "garl-no-mc-e": (0.5810, 0.4478, 0.4742, 0.6269, 0.2470),
    },
    "ucla": {
        "garl": (0.6137, 0.4511, 0.4667, 0.7244, 0.2613),
        "garl-no-mc": (0.4114, 0.3553, 0.3799, 0.7039, 0.2426),
        "garl-no-e": (0.5080, 0.3721, 0.3898, 0.7163, 0.2123),
        "garl-no-mc-e": (0.3396, 0.3200, 0.3343, 0.7033, 0.2356),
    },
}

# Table II (U = 4, V' = 2): which layer count varies -> metric -> values at 1..5 layers
# (the other count stays 3). KAIST complete; UCLA ξ, ζ, β only.
TABLE2 = {
    "kaist": {
        "mc_layers": {
            "efficiency": (0.8280, 0.9211, 0.9970, 0.9760, 0.8665),
            "collection_ratio": (0.5023, 0.4221, 0.6198, 0.5234, 0.5236),
            "fairness": (0.5282, 0.4439, 0.6391, 0.5513, 0.5475),
            "cooperation": (0.7025, 0.7676, 0.6760, 0.7277, 0.6588),
            "energy_ratio": (0.2361, 0.1663, 0.2786, 0.2228, 0.2255),
        },
        "e_layers": {
            "efficiency": (0.7215, 0.9064, 0.9970, 0.9852, 0.9487),
            "collection_ratio": (0.5394, 0.5552, 0.6198, 0.6156, 0.5937),
            "fairness": (0.5558, 0.5716, 0.6391, 0.6323, 0.6209),
            "cooperation": (0.5445, 0.5174, 0.6760, 0.5783, 0.6270),
            "energy_ratio": (0.2533, 0.1913, 0.2786, 0.2493, 0.2539),
        },
    },
    "ucla": {
        "mc_layers": {
            "fairness": (0.3812, 0.3818, 0.4667, 0.4121, 0.4155),
            "cooperation": (0.7230, 0.7346, 0.7244, 0.7215, 0.7435),
            "energy_ratio": (0.1985, 0.1882, 0.2613, 0.2024, 0.2193),
        },
        "e_layers": {
            "fairness": (0.3723, 0.3885, 0.4667, 0.3981, 0.3951),
            "cooperation": (0.7005, 0.6913, 0.7244, 0.7703, 0.7422),
            "energy_ratio": (0.1939, 0.2000, 0.2613, 0.2109, 0.2059),
        },
    },
}

# Table IV: method -> (ms per UGV KAIST, ms UCLA, GPU MB KAIST, MB UCLA), RTX A6000.
TABLE4 = {
    "garl": (0.553, 1.121, 935, 937),
    "gam": (0.66, 1.167, 939, 945),
    "gat": (0.493, 0.552, 813, 841),
    "cubicmap": (1.023, 2.417, 1348, 1506),
    "ae-comm": (0.552, 0.786, 907, 943),
    "dgn": (0.379, 0.523, 935, 937),
    "ic3net": (0.688, 0.892, 975, 997),
    "maddpg": (2.108, 3.892, 805, 836),
}

# Figs. 3-6 carry no numbers in the text; these are the trends it states (§V-D).
FIGURE_CLAIMS = (
    "GARL has the highest λ of all methods on both campuses at every U and V'.",
    "λ rises with U up to U = 15 (KAIST) / U = 20 (UCLA), then falls toward U = 30.",
    "ζ falls as U grows and as V' grows, for every method.",
    "KAIST: λ first rises then falls with V'; UCLA: λ rises from V' = 1 to 4, falls at V' = 5.",
    "Random changes little with V'.",
    "With few UGVs UCLA's λ is below KAIST's; with many UGVs it is above.",
)


def campus(map_name: str) -> str | None:
    """'kaist' or 'ucla' for a map whose name says which campus it is; else None."""
    name = map_name.lower()
    for c in ("kaist", "ucla"):
        if c in name:
            return c
    return None
