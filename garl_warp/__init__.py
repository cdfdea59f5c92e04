"""garl_warp: batched air-ground spatial crowdsourcing worlds in NVIDIA Warp, and GARL."""

from .maps import Map, MapError, load_map

__all__ = ["Map", "MapError", "load_map"]
__version__ = "0.1.0"
