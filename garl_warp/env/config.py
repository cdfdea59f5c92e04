"""World configuration: the fields of SPEC §1, with the paper's defaults where it gives one.

Every field the paper leaves open is marked "ours" in its docstring (and in the README).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields


@dataclass(frozen=True)
class EnvConfig:
    """Parameters of one air-ground crowdsourcing world (units: m, slots, GB, kJ)."""

    num_ugvs: int = 4
    """U, the number of UGVs (paper §V-C: 4)."""
    uavs_per_ugv: int = 2
    """V', UAVs carried by each UGV (paper §V-C: 2)."""
    slot_seconds: float = 30.0
    """Length of one slot in seconds (paper §V-A); the travel limits below are per slot."""
    episode_slots: int = 100
    """T, slots per episode (Fig. 7 runs 100 slots)."""
    ugv_max_travel: float = 400.0
    """Longest road distance a UGV drives in one slot, m (48 km/h, paper §V-A)."""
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
    """Lower bound of the initial sensor data d0, GB, drawn per episode (paper §V-A)."""
    data_max: float = 1.5
    """Upper bound of the initial sensor data d0, GB (paper §V-A)."""
    release_slots: int = 10
    """t_rls, slots a released UAV stays out (ours: the paper gives no value; a full
    battery lasts 10 slots at top speed)."""
    reach_radius: float = 250.0
    """Sensors within this distance of a stop make up its data d_b (eq. 8), m (ours)."""
    memory_unknown: float = -1.0
    """The constant that masks d_b for stops a UGV's UAVs have not approached (eq. 9, ours)."""
    obs_half_width: float = 80.0
    """l, half-width of a UAV's local observation crop, m (eq. 11, ours)."""
    obs_cell: float = 10.0
    """Cell size of the UAV crop, m (ours: 16 x 16 cells at the defaults)."""
    crash_penalty: float = 1.0
    """Size of r^- for a UAV move that is blocked (eq. 13 text, ours)."""
    uav_reward_clip: float = 5.0
    """epsilon_3, the upper clip of the UAV reward r^+ (eq. 13a, ours)."""
    reward_eps: float = 0.01
    """epsilon in the denominator of r^+, kJ (eq. 13a, ours)."""
    metric_eps: float = 1e-6
    """epsilon in Jain's index (eq. 4, 13b) and in lambda's denominator (eq. 7, ours)."""
    ugv_reward_scale: float = 1.0
    """Multiplier on the UGV reward of eq. 12 (ours)."""
    uav_reward_scale: float = 1.0
    """Multiplier on the UAV reward of eq. 13 (ours)."""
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

    def validate(self) -> EnvConfig:
        """Raise ``ValueError`` naming the first impossible field; return self."""
        positive_int = ("num_ugvs", "uavs_per_ugv", "episode_slots", "release_slots")
        for name in positive_int:
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"EnvConfig.{name} must be an integer >= 1, got {v!r}")
        positive = ("slot_seconds", "ugv_max_travel", "uav_max_travel", "uav_battery",
                    "uav_energy_per_m", "collect_per_slot", "data_min", "obs_half_width",
                    "obs_cell", "reward_eps", "metric_eps", "collision_cell")
        for name in positive:
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"EnvConfig.{name} must be a finite number > 0, got {v!r}")
        non_negative = ("sensing_range", "reach_radius", "crash_penalty", "uav_reward_clip",
                        "ugv_reward_scale", "uav_reward_scale")
        for name in non_negative:
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise ValueError(f"EnvConfig.{name} must be a finite number >= 0, got {v!r}")
        if self.data_max < self.data_min:
            raise ValueError(
                f"EnvConfig.data_max ({self.data_max}) must be >= data_min ({self.data_min})"
            )
        if not math.isfinite(self.memory_unknown):
            raise ValueError(f"EnvConfig.memory_unknown must be finite, got {self.memory_unknown}")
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


CROP_CHANNELS = 3
"""UAV crop channels: 0 obstacles (1 inside or outside the workzone), 1 remaining sensor
data in the cell (GB), 2 other airborne UAVs in the cell (count)."""
UAV_VEC = 6
"""UAV vector: battery / e0, window slots left / t_rls, offset to its UGV / l (x, y),
airborne flag, episode slots left / T."""
