"""The batched air-ground world: config, NumPy reference, Warp backend, adapters."""

from __future__ import annotations

from ..metrics import METRIC_KEYS
from .base import DEFAULT_NUM_WORLDS, BatchedEnvBase
from .config import EnvConfig

BACKENDS = ("warp", "torch", "numpy")


def make_env(map="kaist-like", num_worlds: int = DEFAULT_NUM_WORLDS,
             num_ugvs: int = EnvConfig.num_ugvs, uavs_per_ugv: int = EnvConfig.uavs_per_ugv,
             device: str = "cpu", seed: int = 0, backend: str = "warp", **config) -> BatchedEnvBase:
    """Build a batched env.

    Args:
        map: a ``Map`` or anything ``load_map`` accepts (built-in name, file, folder).
        num_worlds: W, worlds stepped together.
        num_ugvs, uavs_per_ugv: U and V'.
        device: ``"cpu"`` or ``"cuda"`` (``"cuda:N"``).
        seed: run seed.
        backend: ``"warp"`` (default), ``"torch"`` (pure tensor ops) or ``"numpy"`` (the
            reference); all share this interface.
        **config: ``EnvConfig`` fields; map options (``stop_spacing``, ``num_sensors``,
            ``drop_highways``, ``connect_gaps``, ..., and ``seed_map`` for the built-in
            campus generator); ``validate``; ``world_offset``; ``use_graph`` (warp).
    """
    config = dict(config, num_ugvs=num_ugvs, uavs_per_ugv=uavs_per_ugv)
    if backend == "warp":
        from .warp_env import WarpEnv

        return WarpEnv(map, num_worlds=num_worlds, device=device, seed=seed, **config)
    if backend == "torch":
        from .torch_env import TorchEnv

        config.pop("use_graph", None)
        return TorchEnv(map, num_worlds=num_worlds, device=device, seed=seed, **config)
    if backend == "numpy":
        from .numpy_env import NumpyEnv

        config.pop("use_graph", None)
        return NumpyEnv(map, num_worlds=num_worlds, device=device, seed=seed, **config)
    raise ValueError(f"unknown backend {backend!r}; choose from {BACKENDS}")


__all__ = ["BACKENDS", "METRIC_KEYS", "EnvConfig", "make_env"]
