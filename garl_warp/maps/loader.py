"""``load_map``: one entry point for every map source."""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import fields, replace
from pathlib import Path

import numpy as np

from .builtin import BUILTIN, builtin_map
from .geometry import clip_polyline, polyline_length
from .importers import RawMap, read_folder, read_native, read_osm
from .model import Map, MapError, MapOptions, assemble_map
from .real import REAL, real_source

# A metres map smaller than this on every side is taken for mislabelled lon/lat.
MIN_SPAN_M = 10.0
# Stops at most (the all-pairs tables grow with the square of the count).
MAX_STOPS = 20_000
# Warn when the kept stop graph covers less of the road length than this.
KEPT_ROAD_WARNING = 0.9


def _options(options: dict) -> MapOptions:
    known = {f.name for f in fields(MapOptions)}
    bad = sorted(set(options) - known - {"seed"})
    if bad:
        raise MapError(f"unknown map option(s) {bad}; known: {sorted(known)}")
    opts = MapOptions(**{k: v for k, v in options.items() if k in known})
    if isinstance(opts.drop_highways, str):
        opts = replace(opts, drop_highways=(opts.drop_highways,))
    if not _finite(opts.stop_spacing) or opts.stop_spacing <= 0:
        raise MapError(f"stop_spacing must be a finite number > 0, got {opts.stop_spacing}")
    if opts.num_sensors is not None and (not isinstance(opts.num_sensors, int)
                                         or opts.num_sensors < 1):
        raise MapError(f"num_sensors must be an integer >= 1, got {opts.num_sensors}")
    for name in ("connect_gaps", "margin", "sensor_offset"):
        v = getattr(opts, name)
        if not _finite(v) or v < 0:
            raise MapError(f"{name} must be a finite number >= 0, got {v}")
    if not _finite(opts.min_component_fraction) or not 0 <= opts.min_component_fraction <= 1:
        raise MapError(f"min_component_fraction must be in [0, 1], got {opts.min_component_fraction}")
    for name in ("campus_only", "join_edge_cuts", "drop_dead_ends"):
        if not isinstance(getattr(opts, name), bool):
            raise MapError(f"{name} must be True or False, got {getattr(opts, name)!r}")
    if opts.road_km is not None and (not _finite(opts.road_km) or opts.road_km <= 0):
        raise MapError(f"road_km must be a finite number > 0 or None, got {opts.road_km}")
    if opts.start is not None:
        ok = isinstance(opts.start, tuple | list) and len(opts.start) == 2 and all(
            _finite(v) for v in opts.start)
        if not ok:
            raise MapError(f"start must be a point (x, y) in metres or None, got {opts.start!r}")
        opts = replace(opts, start=(float(opts.start[0]), float(opts.start[1])))
    return opts


def _finite(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _check_units(raw: RawMap, source: Path) -> None:
    """Lon/lat must lie in range, and a metres map must not be degree-sized: a file with the
    wrong ``units`` would otherwise build a map of the wrong size (or exhaust memory)."""
    pts = [r for _, r, _ in raw.obstacles] + [r for r, _ in raw.roads] + [raw.sensors]
    if raw.bounds is not None:
        pts.append(np.array(raw.bounds, float).reshape(2, 2))
    pts = np.concatenate([p.reshape(-1, 2) for p in pts])
    if not len(pts):
        return
    in_degrees = bool((np.abs(pts[:, 0]) <= 180).all() and (np.abs(pts[:, 1]) <= 90).all())
    if raw.lonlat and not in_degrees:
        x, y = pts[np.argmax(np.abs(pts).max(axis=1))]
        raise MapError(f"{source}: coordinate ({x:g}, {y:g}) is not a lon/lat pair; if the file "
                       "is in metres, set \"units\": \"metres\"")
    span = float((pts.max(axis=0) - pts.min(axis=0)).max())
    if not raw.lonlat and in_degrees and span < MIN_SPAN_M:
        raise MapError(f"{source}: the map spans only {span:.3g} m; if its coordinates are "
                       "lon/lat degrees, set \"units\": \"lonlat\"")


def _check_size(roads: list[tuple[np.ndarray, str]], bounds, obstacles, opts: MapOptions,
                source: Path) -> None:
    """Refuse a road net whose stop graph would be too large to build: the all-pairs tables
    take 12 bytes per pair of stops."""
    if bounds is not None:
        lo, hi = np.array(bounds[:2], float), np.array(bounds[2:], float)
    elif obstacles:
        ring = np.concatenate([o.ring for o in obstacles])
        lo, hi = ring.min(axis=0) - opts.margin, ring.max(axis=0) + opts.margin
    else:
        return
    w, h = (hi - lo).tolist()
    if w <= 0 or h <= 0:
        return
    length = sum(polyline_length(p) for r, _ in roads for p in clip_polyline(r - lo, w, h))
    stops = length / opts.stop_spacing
    if stops > MAX_STOPS:
        raise MapError(f"{source}: {length / 1000:.0f} km of road in a {w / 1000:.1f} x "
                       f"{h / 1000:.1f} km workzone would give about {stops:.0f} stops "
                       f"(shortest-path tables of {12 * stops**2 / 2**30:.0f} GiB; at most "
                       f"{MAX_STOPS}); crop it with 'bounds' or raise stop_spacing")


def _from_raw(raw: RawMap, source: Path, opts: MapOptions) -> Map:
    _check_units(raw, source)
    obstacles, roads, sensors, bounds, origin = raw.project()
    kept = [(r, hw) for r, hw in roads if hw not in opts.drop_highways]
    _check_size(kept, bounds, obstacles, opts, source)
    if bounds is not None and len(sensors):
        lo, hi = np.array(bounds[:2]), np.array(bounds[2:])
        out = int((~((sensors >= lo) & (sensors <= hi)).all(axis=1)).sum())
        if out:
            raise MapError(f"{source}: {out} of {len(sensors)} sensors lie outside 'bounds'")
    try:
        m = assemble_map(raw.name or source.stem, obstacles, [r for r, _ in kept], sensors, opts,
                         bounds=bounds, lonlat_origin=origin,
                         ugv_reward_factor=raw.ugv_reward_factor)
    except MapError as e:
        raise MapError(f"{source}: {e}") from None
    except (ValueError, IndexError) as e:
        # Geometry so degenerate that no stop graph can be built from it.
        raise MapError(f"{source}: unusable geometry ({e})") from None
    if m.num_sensors == 0:
        raise MapError(f"{source}: the map has no sensors; add Point features with kind "
                       "'sensor' (a pois.geojson in a map folder) or pass num_sensors=N")
    road = sum(polyline_length(r) for r in m.roads)
    share = float(m.stops.edge_length.sum()) / road if road > 0 else 1.0
    if share < KEPT_ROAD_WARNING:
        warnings.warn(f"{source}: the stop graph keeps only {share:.0%} of the road length; the "
                      "rest is not connected to its largest part (connect_gaps=METRES joins "
                      "near parts)", MapWarning, stacklevel=3)
    return m


class MapWarning(UserWarning):
    """A map loaded, but part of its source was left out."""


def load_map(source: str | Path | Map, **options) -> Map:
    """Load a campus map.

    Args:
        source: a built-in name (``kaist-like``, ``ucla-like``), a real campus name
            (``kaist``: the real data in the authors' frame, see ``maps.real``), a native
            ``.geojson`` / ``.json`` map file, an OpenStreetMap ``.osm`` file, a folder
            holding ``roads.graphml`` + ``obstacles.geojson`` (+ ``pois.geojson``), or a
            ``Map`` (returned as is).
        **options: fields of :class:`MapOptions` (``stop_spacing``, ``num_sensors``,
            ``sensor_seed``, ``drop_highways``, ...), plus ``seed`` for built-in maps; for
            a real campus they override its own.

    Raises:
        MapError: naming the source and what is wrong with it.
    """
    if isinstance(source, Map):
        return source
    name = str(source)
    t0 = time.perf_counter()
    if name in REAL:
        campus = REAL[name]
        path = real_source(name)
        opts = _options({**campus.options, **options})
        raw = read_folder(path) if path.is_dir() else read_osm(path)
        raw.bounds, raw.name, raw.ugv_reward_factor = campus.bounds, name, campus.ugv_reward_factor
        m = _from_raw(raw, path, opts)
        m.meta["authors"] = dict(campus.authors)
    elif name in BUILTIN:
        m = builtin_map(name, _options(options), seed=int(options.get("seed", 0)))
    else:
        opts = _options(options)
        path = Path(source)
        if not path.exists():
            raise MapError(f"{path}: no such file or folder (and not a map name: "
                           f"{sorted(BUILTIN) + sorted(REAL)})")
        if path.is_dir():
            m = _from_raw(read_folder(path), path, opts)
        elif path.suffix.lower() == ".osm":
            m = _from_raw(read_osm(path), path, opts)
        elif path.suffix.lower() in (".geojson", ".json"):
            m = _from_raw(read_native(path), path, opts)
        else:
            raise MapError(f"{path}: unknown map format (expected .geojson, .json, .osm or a folder)")
    m.meta["load_seconds"] = time.perf_counter() - t0
    m.meta["source"] = name
    return m


def list_builtin() -> list[str]:
    """Names of the built-in campuses."""
    return sorted(BUILTIN)


def is_map_name(source: str) -> bool:
    """Whether ``source`` names a map (built-in or real campus) rather than a path."""
    return str(source) in BUILTIN or str(source) in REAL
