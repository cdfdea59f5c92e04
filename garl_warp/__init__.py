"""garl_warp: batched air-ground spatial crowdsourcing worlds in NVIDIA Warp, and GARL.

Entry points: :func:`load_map`, :func:`make_env`, :func:`vector_env` (Gymnasium),
:func:`parallel_env` (PettingZoo).
"""

from pathlib import Path as _Path

# In a source checkout used without installing (PYTHONPATH=.), kernels/ and training/ sit
# beside this package: let them resolve as garl_warp.kernels / garl_warp.training too.
_root = _Path(__file__).resolve().parent.parent
if (_root / "kernels" / "pipeline.py").is_file() and str(_root) not in __path__:
    __path__.append(str(_root))

from .env import EnvConfig, make_env  # noqa: E402
from .maps import Map, MapError, load_map  # noqa: E402

__all__ = ["EnvConfig", "Map", "MapError", "load_map", "make_env", "parallel_env", "vector_env"]
__version__ = "0.1.0"


def __getattr__(name: str):
    # The adapters pull in gymnasium and pettingzoo: import them only when asked for.
    if name in ("vector_env", "parallel_env"):
        from .env import adapters

        return getattr(adapters, name)
    raise AttributeError(f"module 'garl_warp' has no attribute {name!r}")
