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

__all__ = ["EnvConfig", "Map", "MapError", "load_map", "make_env", "parallel_env", "vector_env"]
__version__ = "0.1.0"

# Where each entry point lives. They are imported on first use, not with the package: the
# env pulls in torch and Warp (a second or more), and the command line must have its
# Ctrl-C handling in place before that; the adapters pull in gymnasium and pettingzoo.
_LAZY = {"EnvConfig": "env", "make_env": "env", "Map": "maps", "MapError": "maps",
         "load_map": "maps", "vector_env": "env.adapters", "parallel_env": "env.adapters"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'garl_warp' has no attribute {name!r}")
