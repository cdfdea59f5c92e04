"""Write a :class:`Map` as the native GeoJSON map file (metres)."""

from __future__ import annotations

from pathlib import Path

from ..io import write_json
from .model import Map


def to_geojson(m: Map) -> dict:
    """The native FeatureCollection of ``m`` in local metres (see ``importers``)."""
    feats = []
    for o in m.obstacles:
        ring = o.ring.tolist() + [o.ring[0].tolist()]
        feats.append({"type": "Feature", "properties": {"kind": o.kind, "name": o.name},
                      "geometry": {"type": "Polygon", "coordinates": [ring]}})
    for r in m.roads:
        feats.append({"type": "Feature", "properties": {"kind": "road"},
                      "geometry": {"type": "LineString", "coordinates": r.tolist()}})
    for p in m.sensors:
        feats.append({"type": "Feature", "properties": {"kind": "sensor"},
                      "geometry": {"type": "Point", "coordinates": p.tolist()}})
    out = {"type": "FeatureCollection", "name": m.name, "units": "metres",
           "bounds": [0.0, 0.0, m.width, m.height]}
    if m.ugv_reward_factor is not None:
        out["ugv_reward_factor"] = m.ugv_reward_factor
    return {**out, "features": feats}


def write_geojson(m: Map, path: str | Path) -> Path:
    """Write ``m`` to ``path`` atomically; loading it back gives the same map."""
    return write_json(path, to_geojson(m))
