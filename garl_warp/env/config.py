"""World configuration: the fields of SPEC §1.

Where the paper's printed text and the authors' published code differ, or where the paper
is silent, the default follows the authors' code (their tables were made with it); each
such field names its source in its docstring ("authors' code", "paper", "ours"), and
``semantics="paper-text"`` restores the printed equations in one switch. Fields left at
``None`` take their value from ``semantics`` (and, for the UGV reward factor, from the map)
when the env is built: :meth:`EnvConfig.resolved`.

Two costs of ours sit on top of the authors' rewards, on by default (``release_cost`` 1,
``uav_energy_cost`` 2): ``semantics="authors"`` with ``release_cost=0`` and
``uav_energy_cost=0`` is exactly the authors' reward; under ``"paper-text"`` both are 0.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

# Re-exported: the backends read the observation layout from here.
from ..layout import CROP_CHANNELS, UAV_VEC  # noqa: F401

SEMANTICS = ("authors", "paper-text")

# Values of the fields left at None, per preset (SPEC §1, OFFICIAL.md for the authors' code).
# release_cost and uav_energy_cost are ours, added to the authors' reward under their
# preset (0 and 0 are their reward exactly); the printed equations have neither.
_PRESETS = {
    "authors": {"recall_slots": 1, "uav_tether": 250.0, "reward_data_unit": 8.0,
                "uav_reward_factor": 3.0, "uav_reward_clip": 10.0, "reward_eps": 1e-5,
                "crash_penalty": 0.1, "ugv_reward_clip": 10.0, "ugv_crash_penalty": 0.1,
                "release_cost": 1.0, "uav_energy_cost": 2.0},
    "paper-text": {"recall_slots": 0, "uav_tether": 0.0, "reward_data_unit": 1.0,
                   "uav_reward_factor": 1.0, "uav_reward_clip": 5.0, "reward_eps": 0.01,
                   "crash_penalty": 1.0, "ugv_reward_clip": 10.0, "ugv_crash_penalty": 0.1,
                   "release_cost": 0.0, "uav_energy_cost": 0.0},
}
DEFAULT_UGV_REWARD_FACTOR = 3.0
"""f of the UGV reward on a map that gives none (``Map.ugv_reward_factor`` is None) unless
``EnvConfig.ugv_reward_factor`` sets it: the authors' KAIST value (theirs for UCLA: 0.75)."""


@dataclass(frozen=True)
class EnvConfig:
    """Parameters of one air-ground crowdsourcing world (units: m, slots, GB, kJ)."""

    semantics: str = "authors"
    """"authors" (default): the authors' published code, whose numbers the paper's tables
    report; "paper-text": the printed equations (eq. 6 beta in ``energy_ratio`` /
    ``efficiency``, eq. 12 raw UGV reward, eq. 13 with our constants, no tether, no recall
    slot, none of our reward costs). It sets every field below that is left at None."""
    num_ugvs: int = 4
    """U, the number of UGVs (paper §V-C: 4)."""
    uavs_per_ugv: int = 2
    """V', UAVs carried by each UGV (paper §V-C: 2)."""
    slot_seconds: float = 30.0
    """Length of one slot in seconds (paper §V-A); the travel limits below are per slot."""
    episode_slots: int = 100
    """T, slots per episode (Fig. 7 runs 100 slots)."""
    ugv_max_travel: float = 400.0
    """Longest road distance a UGV drives in one slot, m (48 km/h, paper §V-A). Targets
    within it are reachable in the slot (``info["ugv_target_mask"]``)."""
    uav_max_travel: float = 100.0
    """delta_max, longest UAV flight in one slot, m (12 km/h, paper §V-A)."""
    uav_battery: float = 10.0
    """e0, a full UAV battery, kJ (paper §V-A)."""
    uav_energy_per_m: float = 0.01
    """eta, UAV energy per metre flown, kJ/m (paper §V-A)."""
    sensing_range: float = 60.0
    """A UAV collects from sensors within this distance, m (paper §V-A)."""
    collect_per_slot: float = 0.625
    """Delta d^V, most data one UAV takes from one sensor in a slot, GB
    (166.7 Mbps x 30 s, paper §V-A)."""
    data_min: float = 1.0
    """Lower bound of the initial sensor data d0, GB (paper §V-A)."""
    data_max: float = 1.5
    """Upper bound of the initial sensor data d0, GB (paper §V-A); also what a UGV assumes
    of a sensor it has not seen (authors' code)."""
    data_redraw: bool = False
    """False: d0 is drawn once per map and seed, the same in every world and episode
    (authors' code: one fixed draw); True: redrawn per world and episode (ours)."""
    release_slots: int = 10
    """t_rls, flying slots of a release (authors' code: 10; the paper gives no value)."""
    recall_slots: int | None = None
    """Slots after the flying ones in which nothing of the release acts and the UAVs are
    brought back (authors' code: 1; paper-text: 0)."""
    uav_tether: float | None = None
    """A UAV move ending farther than this from its UGV is rejected: the UAV stays, no
    penalty, m (authors' code: 250; paper-text: 0 = no tether)."""
    reach_radius: float = 250.0
    """Sensors within this distance of a stop make up its data d_b (eq. 8), m (authors'
    code)."""
    obs_half_width: float = 80.0
    """l, half-width of a UAV's local observation crop, m (eq. 11, ours)."""
    obs_cell: float = 10.0
    """Cell size of the UAV crop, m (ours: 16 x 16 cells at the defaults)."""
    reward_data_unit: float | None = None
    """Reward data units per GB (authors' code: 8, rewards count Gbit; paper-text: 1)."""
    uav_reward_factor: float | None = None
    """Factor on xi * Delta d in the UAV reward r^+ (eq. 13a; authors' code: 3;
    paper-text: 1)."""
    uav_reward_clip: float | None = None
    """epsilon_3, the upper clip of the UAV reward r^+ (eq. 13a; authors' code: 10;
    paper-text: 5, ours, the paper prints none)."""
    reward_eps: float | None = None
    """epsilon in the energy denominator of the rewards, kJ (authors' code: 1e-5;
    paper-text: 0.01, ours)."""
    crash_penalty: float | None = None
    """r^-, the penalty of a blocked UAV move (eq. 13 text; authors' code: 0.1;
    paper-text: 1, ours)."""
    ugv_reward_factor: float | None = None
    """f of the shaped UGV reward clip(f xi D / (E + eps), 0, clip) (authors' code: 3 on
    KAIST, 0.75 on UCLA). None: the map's own (``Map.ugv_reward_factor``, e.g. the GeoJSON
    member ``"ugv_reward_factor"``; 3 on kaist-like, 0.75 on ucla-like), else
    ``DEFAULT_UGV_REWARD_FACTOR`` (3). A map read from OSM data carries none: set it here
    for UCLA."""
    ugv_reward_clip: float | None = None
    """Upper clip of the shaped UGV reward (authors' code: 10)."""
    ugv_crash_penalty: float | None = None
    """Penalty per blocked move of its UAVs over a release, divided by V' (authors' code:
    0.1)."""
    release_cost: float | None = None
    """What each release costs its UGV, in units of f (``ugv_reward_factor``): the UGV's
    reward drops by f x release_cost in the slot it decides a release that is made (it was
    idle at a free stop), after ``ugv_reward_scale`` (ours: 1; 0 = the authors' reward;
    paper-text: 0). It is the data per energy (reward data unit per kJ, xi-weighted) a
    release must reach to be worth making: the authors' clip(f xi D / (E + eps), 0, clip)
    is positive wherever the UAVs find any data, so more releases always earn more, while
    lambda falls with every release less efficient than the fleet's average
    (docs/learning.md)."""
    uav_energy_cost: float | None = None
    """Cost per kJ of battery a UAV spends in a slot, taken from its reward of that slot
    after ``uav_reward_scale`` (ours: 2; 0 = the authors' reward; paper-text: 0). Spent is
    the battery's fall over the slot, before minus after the step, at least 0: a slot that
    ends with the UAV recharged (its recall, a return on an empty battery, the episode's
    last slot, after which the world resets) costs nothing. The authors' clip makes a
    collecting slot worth the same moving or hovering, and an empty one worth nothing
    however far the UAV flies (docs/learning.md)."""
    metric_eps: float = 1e-6
    """epsilon in Jain's index (eq. 4, 13b) and in lambda's denominator (eq. 7, ours)."""
    ugv_reward_scale: float = 1.0
    """Multiplier on the UGV reward (ours)."""
    uav_reward_scale: float = 1.0
    """Multiplier on the UAV reward (ours)."""
    collision_cell: float = 50.0
    """Cell size of the grid that lists obstacle edges for the collision test, m. Changes
    speed only, never results."""

    @property
    def num_uavs(self) -> int:
        """U * V', UAVs per world."""
        return self.num_ugvs * self.uavs_per_ugv

    @property
    def crop_cells(self) -> int:
        """Cells along one side of the UAV crop (16 at the defaults)."""
        return int(round(2 * self.obs_half_width / self.obs_cell))

    @property
    def energy_cap(self) -> float:
        """N * delta_max * T * eta, kJ: the most the fleet can spend in an episode, the
        denominator of the authors' beta (float32 product, as every backend computes it)."""
        f = np.float32
        return float(f(self.num_uavs) * f(self.uav_max_travel) * f(self.episode_slots)
                     * f(self.uav_energy_per_m))

    @property
    def ugv_release_cost(self) -> float:
        """f x ``release_cost``: what one release takes from its UGV's reward (resolved
        configs only)."""
        return float(self.ugv_reward_factor * self.release_cost)

    def resolved(self, map_factor: float | None = None) -> EnvConfig:
        """A copy with every None field set from ``semantics``, and ``ugv_reward_factor``
        from ``map_factor`` (the map's ``ugv_reward_factor``) or else
        ``DEFAULT_UGV_REWARD_FACTOR``; validated."""
        self.validate()
        fill = {k: v for k, v in _PRESETS[self.semantics].items() if getattr(self, k) is None}
        if self.ugv_reward_factor is None:
            fill["ugv_reward_factor"] = (DEFAULT_UGV_REWARD_FACTOR if map_factor is None
                                         else float(map_factor))
        return replace(self, **fill).validate(complete=True)

    def validate(self, complete: bool = False) -> EnvConfig:
        """Raise ``ValueError`` naming the first impossible field; return self. With
        ``complete``, None fields are refused too (the env needs them resolved)."""
        if self.semantics not in SEMANTICS:
            raise ValueError(f"EnvConfig.semantics must be one of {SEMANTICS}, got "
                             f"{self.semantics!r}")
        if not isinstance(self.data_redraw, bool):
            raise ValueError(f"EnvConfig.data_redraw must be True or False, got "
                             f"{self.data_redraw!r}")
        for name in ("num_ugvs", "uavs_per_ugv", "episode_slots", "release_slots",
                     "recall_slots"):
            v = getattr(self, name)
            if v is None and name in _PRESETS["authors"] and not complete:
                continue
            least = 0 if name == "recall_slots" else 1
            if not isinstance(v, int) or isinstance(v, bool) or v < least:
                raise ValueError(f"EnvConfig.{name} must be an integer >= {least}, got {v!r}")
        positive = ("slot_seconds", "ugv_max_travel", "uav_max_travel", "uav_battery",
                    "uav_energy_per_m", "collect_per_slot", "data_min", "obs_half_width",
                    "obs_cell", "reward_eps", "metric_eps", "collision_cell",
                    "reward_data_unit")
        non_negative = ("sensing_range", "reach_radius", "crash_penalty", "uav_reward_clip",
                        "ugv_reward_scale", "uav_reward_scale", "uav_tether",
                        "uav_reward_factor", "ugv_reward_factor", "ugv_reward_clip",
                        "ugv_crash_penalty", "release_cost", "uav_energy_cost")
        for names, least, word in ((positive, None, "> 0"), (non_negative, 0.0, ">= 0")):
            for name in names:
                v = getattr(self, name)
                if v is None and not complete and (name in _PRESETS["authors"]
                                                   or name == "ugv_reward_factor"):
                    continue
                bad = (not isinstance(v, int | float) or isinstance(v, bool)
                       or not math.isfinite(v) or (v <= 0 if least is None else v < least))
                if bad:
                    raise ValueError(f"EnvConfig.{name} must be a finite number {word}, "
                                     f"got {v!r}")
        if self.data_max < self.data_min:
            raise ValueError(
                f"EnvConfig.data_max ({self.data_max}) must be >= data_min ({self.data_min})"
            )
        if self.crop_cells < 1 or abs(self.crop_cells * self.obs_cell - 2 * self.obs_half_width) > 1e-6:
            raise ValueError(
                f"EnvConfig.obs_half_width ({self.obs_half_width}) must be a multiple of "
                f"obs_cell / 2 ({self.obs_cell / 2})"
            )
        return self

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_kwargs(cls, **kwargs) -> EnvConfig:
        """Build from keyword arguments, rejecting unknown names with a clear message."""
        known = {f.name for f in fields(cls)}
        bad = sorted(set(kwargs) - known)
        if bad:
            raise ValueError(f"unknown EnvConfig field(s) {bad}; known: {sorted(known)}")
        return cls(**kwargs).validate()
