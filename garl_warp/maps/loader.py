"""``load_map``: one entry point for every map source."""

from __future__ import annotations

import time
from dataclasses import fields, replace
from pathlib import Path

from .builtin import BUILTIN, builtin_map
from .importers import RawMap, read_folder, read_native, read_osm
from .model import Map, MapError, MapOptions, assemble_map


def _options(options: dict) -> MapOptions:
    known = {f.name for f in fields(MapOptions)}
    bad = sorted(set(options) - known - {"seed"})
    if bad:
        raise MapError(f"unknown map option(s) {bad}; known: {sorted(known)}")
    opts = MapOptions(**{k: v for k, v in options.items() if k in known})
    if isinstance(opts.drop_highways, str):
        opts = replace(opts, drop_highways=(opts.drop_highways,))
    if opts.stop_spacing <= 0:
        raise MapError(f"stop_spacing must be > 0, got {opts.stop_spacing}")
    if opts.num_sensors is not None and opts.num_sensors < 1:
        raise MapError(f"num_sensors must be >= 1, got {opts.num_sensors}")
    return opts


def _from_raw(raw: RawMap, source: Path, opts: MapOptions) -> Map:
    obstacles, roads, sensors, bounds, origin = raw.project()
    kept = [r for r, hw in roads if hw not in opts.drop_highways]
    try:
        return assemble_map(raw.name or source.stem, obstacles, kept, sensors, opts,
                            bounds=bounds, lonlat_origin=origin)
    except MapError as e:
        raise MapError(f"{source}: {e}") from None


def load_map(source: str | Path | Map, **options) -> Map:
    """Load a campus map.

    Args:
        source: a built-in name (``kaist-like``, ``ucla-like``), a native ``.geojson`` /
            ``.json`` map file, an OpenStreetMap ``.osm`` file, a folder holding
            ``roads.graphml`` + ``obstacles.geojson`` (+ ``pois.geojson``), or a ``Map``
            (returned as is).
        **options: fields of :class:`MapOptions` (``stop_spacing``, ``num_sensors``,
            ``sensor_seed``, ``drop_highways``, ...), plus ``seed`` for built-in maps.

    Raises:
        MapError: naming the source and what is wrong with it.
    """
    if isinstance(source, Map):
        return source
    opts = _options(options)
    t0 = time.perf_counter()
    name = str(source)
    if name in BUILTIN:
        m = builtin_map(name, opts, seed=int(options.get("seed", 0)))
    else:
        path = Path(source)
        if not path.exists():
            raise MapError(
                f"{path}: no such file or folder (and not a built-in map: {sorted(BUILTIN)})"
            )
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
