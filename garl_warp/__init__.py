"""garl_warp: batched air-ground spatial crowdsourcing worlds in NVIDIA Warp, and GARL.

Entry points: :func:`load_map`, :func:`make_env`, :func:`vector_env` (Gymnasium),
:func:`parallel_env` (PettingZoo).
"""

from .env import EnvConfig, make_env
from .maps import Map, MapError, load_map

__all__ = ["EnvConfig", "Map", "MapError", "load_map", "make_env", "parallel_env", "vector_env"]
__version__ = "0.1.0"


def __getattr__(name: str):
    # The adapters pull in gymnasium and pettingzoo: import them only when asked for.
    if name in ("vector_env", "parallel_env"):
        from .env import adapters

        return getattr(adapters, name)
    raise AttributeError(f"module 'garl_warp' has no attribute {name!r}")
