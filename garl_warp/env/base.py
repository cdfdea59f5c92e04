"""What every batched backend shares: construction from a map, action checks, the API.

API (all tensors batched over worlds, never per-agent dicts)::

    obs = env.reset()
    obs, reward, terminated, truncated, info = env.step(action)

``action``: ``ugv_release`` (W, U) int, ``ugv_target`` (W, U) int, ``uav_move`` (W, N, 2)
float. ``obs``: ``ugv_memory`` (W, U, B), ``ugv_stop`` (W, U), ``ugv_pos`` (W, U, 2),
``uav_crop`` (W, N, 3, S, S), ``uav_vec`` (W, N, 6), ``time_left`` (W,) float32, the
fraction of the episode left to the agents deciding at this step, (T - t) / T.
``reward``: ``ugv`` (W, U), ``uav`` (W, N). ``terminated`` (W,) bool is set at the end of
the T-slot task (the task is finite-horizon, so its end is terminal); ``truncated`` (W,) is always False.
``info``: ``ugv_acted`` (W, U) / ``uav_acted`` (W, N) bool (whose action this step used),
``ugv_can_act`` / ``ugv_can_release`` (W, U) bool and ``ugv_target_mask`` (W, U, B) bool
(masks for the next action: the targets reachable within ``ugv_max_travel``),
``done`` (W,) bool, ``episode`` (dict of (W,) metrics, valid where done) and
``final_obs`` (the observation a finished world ended in).
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import torch

from ..maps import Map, load_map
from ..maps.model import MapOptions

# The episode keys are defined by the metric table; re-exported where they always were.
from ..metrics import EPISODE_KEYS, METRIC_KEYS, RETURN_KEYS  # noqa: F401
from .config import EnvConfig
from .static import StaticWorld, build_static

DEFAULT_NUM_WORLDS = 1
"""W of an env built without ``num_worlds`` (every backend's constructor and ``make_env``)."""


def split_options(options: dict) -> tuple[dict, dict]:
    """Split keyword options into map options and ``EnvConfig`` fields."""
    map_keys = {f.name for f in fields(MapOptions)} | {"seed_map"}
    env_keys = {f.name for f in fields(EnvConfig)}
    bad = sorted(set(options) - map_keys - env_keys)
    if bad:
        raise ValueError(
            f"unknown option(s) {bad}; env fields: {sorted(env_keys)}; map options: "
            f"{sorted(map_keys)}"
        )
    return ({k: v for k, v in options.items() if k in map_keys},
            {k: v for k, v in options.items() if k in env_keys})


class BatchedEnvBase:
    """Common part of the Warp, torch and NumPy backends.

    Args:
        map: a :class:`Map` or anything :func:`load_map` accepts.
        num_worlds: W, worlds stepped together.
        device: torch/warp device string (``"cpu"``, ``"cuda"``, ``"cuda:1"``).
        seed: run seed (d0 draws depend on seed, world index and episode number), or a
            sequence of R seeds for a population of R runs in one batch: ``num_worlds``
            must then be a multiple of R, and slice r (worlds ``[r W/R, (r + 1) W/R)``)
            draws exactly what a batch of W/R worlds with seed ``seed[r]`` draws.
        validate: check every action (costs a host sync per step); default on for CPU.
        world_offset: index of this batch's first world in a larger run (the d0 draws follow
            the global world index, so ranks of a distributed run hold disjoint worlds).
        **options: ``EnvConfig`` fields and map options (``stop_spacing``, ``num_sensors``...).
    """

    backend = "base"

    def __init__(self, map: Map | str, num_worlds: int = DEFAULT_NUM_WORLDS, device: str = "cpu",
                 seed: int = 0, validate: bool | None = None, world_offset: int = 0, **options):
        if not isinstance(num_worlds, int) or isinstance(num_worlds, bool) or num_worlds < 1:
            raise ValueError(f"num_worlds must be an integer >= 1, got {num_worlds!r}")
        map_opts, env_opts = split_options(options)
        if "seed_map" in map_opts:
            map_opts["seed"] = map_opts.pop("seed_map")
        self.map: Map = load_map(map, **map_opts) if not isinstance(map, Map) else map
        # Fields left at None follow cfg.semantics; the UGV reward factor the map's data.
        self.cfg: EnvConfig = EnvConfig.from_kwargs(**env_opts).resolved(
            self.map.ugv_reward_factor)
        self.static: StaticWorld = build_static(self.map, self.cfg)
        self.num_worlds = num_worlds
        self.device = torch.device(device)
        if self.device.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"device {device!r} asked for, but CUDA is not available")
        if not isinstance(world_offset, int) or world_offset < 0:
            raise ValueError(f"world_offset must be an integer >= 0, got {world_offset!r}")
        self.world_offset = world_offset
        self.seeds = world_seeds_of(seed, num_worlds)
        self.seed = self.seeds[0]
        per = num_worlds // len(self.seeds)
        self.world_seed = np.repeat(np.array(self.seeds, dtype=np.int64), per)
        """(W,) the seed of each world's draws."""
        self.world_index = world_offset + np.tile(np.arange(per, dtype=np.int64), len(self.seeds))
        """(W,) each world's index within its own run (the draws' world counter)."""
        self.validate = (self.device.type == "cpu") if validate is None else bool(validate)
        self.num_ugvs, self.num_uavs = self.cfg.num_ugvs, self.cfg.num_uavs
        self.num_stops, self.num_sensors = self.static.num_stops, self.static.num_sensors
        self.stop_pos = torch.as_tensor(self.static.stop_pos, device=self.device)
        self.stop_free = torch.as_tensor(self.static.stop_free.astype(bool), device=self.device)
        self.sp_dist = torch.as_tensor(self.static.sp_dist, device=self.device)
        self.adjacency = torch.as_tensor(self.map.stops.adjacency, device=self.device)
        self.stop_reach_counts = self.static.reach_start[1:] - self.static.reach_start[:-1]
        """(B,) numpy ints: the number of sensors within ``reach_radius`` of each stop."""
        self.memory_norm = float(self.cfg.data_max
                                 * max(1, int(self.stop_reach_counts.max(initial=0))))
        """The authors' scale of the per-stop memory feature: ``data_max`` x the largest
        number of sensors within ``reach_radius`` of one stop, GB."""

    # ------------------------------------------------------------- checks
    def check_action(self, action: dict) -> None:
        """Raise ``ValueError`` naming the bad field and value of an action dict."""
        W, U, N, B = self.num_worlds, self.num_ugvs, self.num_uavs, self.num_stops
        if not isinstance(action, dict):
            raise ValueError(f"action must be a dict of tensors, got {type(action).__name__}")
        want = {"ugv_release": (W, U), "ugv_target": (W, U), "uav_move": (W, N, 2)}
        missing = sorted(set(want) - set(action))
        if missing:
            raise ValueError(f"action lacks {missing}")
        for key, shape in want.items():
            x = action[key]
            if not isinstance(x, torch.Tensor):
                raise ValueError(f"action[{key!r}] must be a torch.Tensor, got {type(x).__name__}")
            if tuple(x.shape) != shape:
                raise ValueError(f"action[{key!r}] has shape {tuple(x.shape)}, expected {shape}")
            if not same_device(x.device, self.device):
                raise ValueError(
                    f"action[{key!r}] is on {x.device}, the env is on {self.device}"
                )
        move = action["uav_move"]
        if not move.is_floating_point():
            raise ValueError(f"action['uav_move'] must be floating point, got {move.dtype}")
        if not bool(torch.isfinite(move).all()):
            bad = move[~torch.isfinite(move)][0].item()
            raise ValueError(f"action['uav_move'] holds a non-finite value ({bad})")
        for key in ("ugv_release", "ugv_target"):
            if action[key].is_floating_point() or action[key].is_complex():
                raise ValueError(f"action[{key!r}] must be an integer tensor, got "
                                 f"{action[key].dtype}")
        tgt = action["ugv_target"]
        if bool(((tgt < 0) | (tgt >= B)).any()):
            bad = int(tgt[(tgt < 0) | (tgt >= B)][0])
            raise ValueError(f"action['ugv_target'] holds stop {bad}, out of range [0, {B})")
        rel = action["ugv_release"]
        if bool(((rel != 0) & (rel != 1)).any()):
            bad = int(rel[(rel != 0) & (rel != 1)][0])
            raise ValueError(f"action['ugv_release'] must be 0 or 1, got {bad}")

    # ------------------------------------------------------------ helpers
    def ugv_node_features(self, obs: dict) -> torch.Tensor:
        """Per-stop UGV features [x_b, y_b, d-hat_b^u] of eq. 9.

        Shapes: -> (W, U, B, 3); positions in metres, d-hat in GB (what the UGV remembers
        of the sensors within ``reach_radius``, ``data_max`` for those it has not seen).
        """
        mem = obs["ugv_memory"]
        pos = self.stop_pos.expand(mem.shape[0], mem.shape[1], -1, -1)
        return torch.cat([pos, mem.unsqueeze(-1)], dim=-1)

    def random_action(self, generator: torch.Generator | None = None) -> dict:
        """Uniform random actions (release with probability 1/2, any stop, any move).

        A ``generator`` of another device (a CPU one for a CUDA env, the usual way to get
        the same draws on every device) draws there; the actions are then moved to the env.
        Shapes: ugv_release, ugv_target (W, U) long; uav_move (W, N, 2) float in [-1, 1).
        """
        W, U, N, B = self.num_worlds, self.num_ugvs, self.num_uavs, self.num_stops
        dev = self.device if generator is None else generator.device
        a = {
            "ugv_release": torch.randint(0, 2, (W, U), device=dev, generator=generator),
            "ugv_target": torch.randint(0, B, (W, U), device=dev, generator=generator),
            "uav_move": torch.rand((W, N, 2), device=dev, generator=generator) * 2 - 1,
        }
        return {k: v.to(self.device) for k, v in a.items()}

    def describe(self) -> dict:
        return {"backend": self.backend, "device": str(self.device), "worlds": self.num_worlds,
                "map": self.map.name, "stops": self.num_stops, "sensors": self.num_sensors,
                **self.cfg.to_dict()}


def same_device(a: torch.device, b: torch.device) -> bool:
    """Whether two torch devices are one: ``cuda`` (no index) is the current CUDA device,
    so a tensor on ``cuda:0`` belongs to an env made on ``cuda`` when 0 is current."""
    if a.type != b.type:
        return False
    if a.type != "cuda" or a.index == b.index:
        return True
    current = torch.cuda.current_device()
    return (current if a.index is None else a.index) == (current if b.index is None else b.index)


def as_numpy(x) -> np.ndarray:
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)


def world_seeds_of(seed, num_worlds: int) -> tuple[int, ...]:
    """The env's seeds as a tuple (one for a lone run), checked against ``num_worlds``."""
    seeds = (seed,) if isinstance(seed, int | np.integer) else tuple(seed)
    if not seeds or not all(isinstance(s, int | np.integer) and not isinstance(s, bool)
                            for s in seeds):
        raise ValueError(f"seed must be an integer or a non-empty sequence of integers, "
                         f"got {seed!r}")
    if num_worlds % len(seeds):
        raise ValueError(f"num_worlds {num_worlds} is not a multiple of the {len(seeds)} seeds")
    return tuple(int(s) for s in seeds)
