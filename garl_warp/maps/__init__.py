"""Campus maps and UGV stop graphs."""

from .geometry import project_lonlat
from .graph import StopGraph, build_stop_graph
from .loader import list_builtin, load_map
from .model import Map, MapError, MapOptions, Obstacle

__all__ = [
    "Map", "MapError", "MapOptions", "Obstacle", "StopGraph", "build_stop_graph",
    "list_builtin", "load_map", "project_lonlat",
]
