"""Map sources: the native GeoJSON file, OSMnx GraphML + GeoJSON folders, OSM XML.

Each reader returns raw parts in the source frame (metres after projection); the
workzone shift, stop graph and sensors are done by :func:`assemble_map`.

Native map file (one GeoJSON FeatureCollection)::

    {"type": "FeatureCollection",
     "units": "lonlat" | "metres",            # coordinate units of every feature
     "name": "my-campus",                     # optional
     "bounds": [xmin, ymin, xmax, ymax],      # optional workzone, in "units"
     "ugv_reward_factor": 3.0,                # optional: f of the UGV reward on this campus
     "features": [
        {"geometry": {"type": "Polygon", ...},    "properties": {"kind": "building", "name": "N1"}},
        {"geometry": {"type": "LineString", ...}, "properties": {"kind": "road", "highway": "service"}},
        {"geometry": {"type": "Point", ...},      "properties": {"kind": "sensor"}}]}

Polygon kinds: building, mountain, lake, boundary (MultiPolygon too; holes are ignored).
``ugv_reward_factor`` is the authors' per-campus f (3 KAIST, 0.75 UCLA); a file without it
leaves it to ``EnvConfig.ugv_reward_factor`` or its default, 3. OSM XML and map folders
carry none.
"""

from __future__ import annotations

import ast
import json
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .geometry import open_ring, project_lonlat
from .model import OBSTACLE_KINDS, MapError, Obstacle

# OSM highway values a car may drive on (service roads included: campuses are full of them).
DRIVABLE_HIGHWAYS = frozenset({
    "motorway", "trunk", "primary", "secondary", "tertiary", "unclassified", "residential",
    "living_street", "service", "road", "motorway_link", "trunk_link", "primary_link",
    "secondary_link", "tertiary_link",
})


@dataclass
class RawMap:
    """Parts of a map in source coordinates (lon/lat degrees or metres)."""

    obstacles: list[tuple[str, np.ndarray, str]]
    roads: list[tuple[np.ndarray, str]]  # (polyline, highway value)
    sensors: np.ndarray
    lonlat: bool
    bounds: tuple[float, float, float, float] | None = None
    name: str = ""
    ugv_reward_factor: float | None = None

    def project(self) -> tuple[list[Obstacle], list[tuple[np.ndarray, str]], np.ndarray,
                               tuple | None, tuple | None]:
        """To local metres. Returns obstacles, roads, sensors, bounds, lon/lat origin."""
        if not self.lonlat:
            obs = [Obstacle(k, open_ring(r), n) for k, r, n in self.obstacles]
            return obs, self.roads, self.sensors, self.bounds, None
        if self.bounds is not None:
            xmin, ymin, xmax, ymax = self.bounds
            origin = ((xmin + xmax) / 2, (ymin + ymax) / 2)
        else:
            parts = [r for _, r, _ in self.obstacles] + [r for r, _ in self.roads]
            # Nothing to centre on: assemble_map then reports the missing obstacles or roads.
            pts = np.concatenate(parts) if parts else np.zeros((1, 2))
            origin = tuple(((pts.min(axis=0) + pts.max(axis=0)) / 2).tolist())
        obs = [Obstacle(k, open_ring(project_lonlat(r, origin)), n) for k, r, n in self.obstacles]
        roads = [(project_lonlat(r, origin), h) for r, h in self.roads]
        sensors = project_lonlat(self.sensors, origin) if len(self.sensors) else self.sensors
        bounds = None
        if self.bounds is not None:
            lo = project_lonlat(np.array([self.bounds[:2]]), origin)[0]
            hi = project_lonlat(np.array([self.bounds[2:]]), origin)[0]
            bounds = (lo[0], lo[1], hi[0], hi[1])
        return obs, roads, sensors, bounds, origin


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MapError(f"{path}: no such file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise MapError(f"{path}: malformed JSON ({e})") from None
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise MapError(f"{path}: not a GeoJSON FeatureCollection")
    if not isinstance(data.get("features"), list):
        raise MapError(f"{path}: 'features' is not a list")
    return data


def _coords(path: Path, geom: dict, i: int) -> np.ndarray:
    try:
        arr = np.asarray(geom["coordinates"], dtype=np.float64)
    except (KeyError, TypeError, ValueError, OverflowError):
        raise MapError(f"{path}: feature {i} has malformed coordinates") from None
    if not np.isfinite(arr).all():
        raise MapError(f"{path}: feature {i} has non-finite coordinates")
    return arr


def _polygons(path: Path, geom: dict, i: int) -> list[np.ndarray]:
    t = geom.get("type")
    try:
        if t == "Polygon":
            rings = [np.asarray(geom["coordinates"][0], dtype=np.float64)]
        elif t == "MultiPolygon":
            rings = [np.asarray(p[0], dtype=np.float64) for p in geom["coordinates"]]
        else:
            return []
    except (KeyError, TypeError, ValueError, IndexError, OverflowError):
        raise MapError(f"{path}: feature {i} has a malformed polygon") from None
    for r in rings:
        if r.ndim != 2 or r.shape[1] < 2 or len(r) < 3 or not np.isfinite(r).all():
            raise MapError(f"{path}: feature {i} has a malformed polygon ring")
    return [r[:, :2] for r in rings]


def _lines(path: Path, geom: dict, i: int) -> list[np.ndarray]:
    t = geom.get("type")
    if t == "LineString":
        lines = [_coords(path, geom, i)]
    elif t == "MultiLineString":
        parts = geom.get("coordinates")
        if not isinstance(parts, list):
            raise MapError(f"{path}: feature {i} has malformed coordinates")
        lines = [_coords(path, {"coordinates": x}, i) for x in parts]
    else:
        return []
    for ln in lines:
        if ln.ndim != 2 or len(ln) < 2 or ln.shape[1] < 2:
            raise MapError(f"{path}: feature {i} has a malformed line")
    return [ln[:, :2] for ln in lines]


def _features(path: Path, data: dict, default_kind: str | None) -> RawMap:
    """Parse the features of a FeatureCollection into a RawMap (units decided by caller).
    Without ``default_kind`` (the native file) every feature must be of a known kind and
    geometry type; OSMnx files may hold others, which are skipped."""
    strict = default_kind is None
    obstacles, roads, sensors = [], [], []
    for i, f in enumerate(data["features"]):
        if not isinstance(f, dict) or not isinstance(f.get("geometry"), dict):
            raise MapError(f"{path}: feature {i} has no geometry")
        props = f.get("properties") or {}
        if not isinstance(props, dict):
            raise MapError(f"{path}: feature {i} has properties that are not an object")
        geom = f["geometry"]
        kind = props.get("kind", default_kind)
        t = geom.get("type")
        if t in ("Polygon", "MultiPolygon"):
            if kind is None:
                raise MapError(f"{path}: polygon feature {i} has no properties.kind")
            if kind not in OBSTACLE_KINDS:
                raise MapError(
                    f"{path}: feature {i} has kind {kind!r}; polygons need one of {OBSTACLE_KINDS}"
                )
            name = str(props.get("name", ""))
            obstacles.extend((kind, r, name) for r in _polygons(path, geom, i))
        elif t in ("LineString", "MultiLineString"):
            line_kind = props.get("kind", "road")
            if line_kind != "road":
                if strict:
                    raise MapError(f"{path}: line feature {i} has kind {line_kind!r}; lines "
                                   "must be kind 'road'")
                continue
            hw = str(props.get("highway", ""))
            roads.extend((ln, hw) for ln in _lines(path, geom, i))
        elif t == "Point":
            point_kind = props.get("kind", "sensor")
            if point_kind == "sensor":
                c = _coords(path, geom, i)
                if c.ndim != 1 or c.shape[0] < 2:
                    raise MapError(f"{path}: point feature {i} is malformed")
                sensors.append(c[:2])
            elif strict:
                raise MapError(f"{path}: point feature {i} has kind {point_kind!r}; points "
                               "must be kind 'sensor'")
        elif t is None:
            raise MapError(f"{path}: feature {i} has no geometry type")
        elif strict:
            raise MapError(f"{path}: feature {i} has geometry type {t!r}; use Polygon, "
                           "MultiPolygon, LineString, MultiLineString or Point")
    return RawMap(obstacles, roads, np.array(sensors).reshape(-1, 2), lonlat=True)


def read_native(path: Path) -> RawMap:
    """The project's own map file (module docstring)."""
    data = _read_json(path)
    units = data.get("units")
    if units not in ("lonlat", "metres", "meters"):
        raise MapError(f"{path}: top-level 'units' must be 'lonlat' or 'metres', got {units!r}")
    raw = _features(path, data, default_kind=None)
    raw.lonlat = units == "lonlat"
    raw.name = str(data.get("name", path.stem))
    if "bounds" in data:
        b = data["bounds"]
        numbers = isinstance(b, list) and len(b) == 4 and all(
            isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v) for v in b)
        if not (numbers and b[0] < b[2] and b[1] < b[3]):
            raise MapError(f"{path}: 'bounds' must be [xmin, ymin, xmax, ymax], got {b!r}")
        raw.bounds = tuple(float(v) for v in b)
    if "ugv_reward_factor" in data:
        f = data["ugv_reward_factor"]
        if not (isinstance(f, int | float) and not isinstance(f, bool) and np.isfinite(f)
                and f >= 0):
            raise MapError(f"{path}: 'ugv_reward_factor' must be a finite number >= 0, got {f!r}")
        raw.ugv_reward_factor = float(f)
    return raw


_WKT_LINE = re.compile(r"^\s*LINESTRING\s*\((.*)\)\s*$", re.IGNORECASE)


def _first_highway(value: str) -> str:
    """OSMnx writes merged tags as a Python list literal: "['residential', 'service']"."""
    value = value.strip()
    if value.startswith("["):
        try:
            items = ast.literal_eval(value)
            return str(items[0]) if items else ""
        except (ValueError, SyntaxError, TypeError, IndexError, KeyError, RecursionError,
                MemoryError):
            return value
    return value


def _parse_xml(path: Path, what: str) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except FileNotFoundError:
        raise MapError(f"{path}: no such file") from None
    except ET.ParseError as e:
        raise MapError(f"{path}: malformed {what} ({e})") from None


def read_graphml(path: Path) -> list[tuple[np.ndarray, str]]:
    """Road polylines (lon, lat) with their highway value from an OSMnx GraphML file."""
    root = _parse_xml(path, "GraphML")
    ns = {"g": "http://graphml.graphdrawing.org/xmlns"}
    keys = {k.get("id"): k.get("attr.name") for k in root.findall("g:key", ns)}
    graph = root.find("g:graph", ns)
    if graph is None:
        raise MapError(f"{path}: no <graph> element")

    def attrs(el) -> dict[str, str]:
        return {keys.get(d.get("key"), d.get("key")): (d.text or "") for d in el.findall("g:data", ns)}

    nodes: dict[str, np.ndarray] = {}
    for n in graph.findall("g:node", ns):
        a = attrs(n)
        try:
            nodes[n.get("id")] = np.array([float(a["x"]), float(a["y"])])
        except (KeyError, ValueError):
            raise MapError(f"{path}: node {n.get('id')} has no numeric x/y") from None
        if not np.isfinite(nodes[n.get("id")]).all():
            raise MapError(f"{path}: node {n.get('id')} has non-finite x/y")
    roads: list[tuple[np.ndarray, str]] = []
    seen: set[tuple] = set()
    for e in graph.findall("g:edge", ns):
        s, t = e.get("source"), e.get("target")
        if s not in nodes or t not in nodes:
            raise MapError(f"{path}: edge {s}->{t} names a missing node")
        key = (min(s, t), max(s, t))
        a = attrs(e)
        geom = a.get("geometry")
        if geom:
            m = _WKT_LINE.match(geom)
            if not m:
                raise MapError(f"{path}: edge {s}->{t} has malformed geometry")
            try:
                line = np.array([[float(v) for v in p.split()[:2]] for p in m.group(1).split(",")])
            except ValueError:
                raise MapError(f"{path}: edge {s}->{t} has malformed geometry") from None
            if line.ndim != 2 or line.shape[1] != 2 or len(line) < 2 or not np.isfinite(line).all():
                raise MapError(f"{path}: edge {s}->{t} has malformed geometry")
        else:
            line = np.stack([nodes[s], nodes[t]])
        # OSMnx stores both directions of a two-way street: keep one copy per geometry.
        canonical = line if s <= t else line[::-1]
        sig = (key, np.round(canonical, 7).tobytes())
        if sig in seen:
            continue
        seen.add(sig)
        roads.append((line, _first_highway(a.get("highway", ""))))
    return roads


def read_folder(path: Path) -> RawMap:
    """``roads.graphml`` + ``obstacles.geojson`` (+ optional ``pois.geojson``), lon/lat."""
    roads_file, obs_file, pois_file = path / "roads.graphml", path / "obstacles.geojson", \
        path / "pois.geojson"
    for f in (roads_file, obs_file):
        if not f.exists():
            raise MapError(f"{path}: map folder lacks {f.name}")
    roads = read_graphml(roads_file)
    raw = _features(obs_file, _read_json(obs_file), default_kind="building")
    sensors = np.zeros((0, 2))
    if pois_file.exists():
        sensors = _features(pois_file, _read_json(pois_file), default_kind="building").sensors
    return RawMap(raw.obstacles, roads, sensors, lonlat=True, name=path.name)


def read_osm(path: Path) -> RawMap:
    """OpenStreetMap XML: ``building=*`` ways and multipolygon relations, drivable
    ``highway=*`` ways, and the file's ``<bounds>`` as the workzone."""
    root = _parse_xml(path, "OSM XML")
    if root.tag != "osm":
        raise MapError(f"{path}: not an OSM XML file (root <{root.tag}>)")
    nodes: dict[str, tuple[float, float]] = {}
    for n in root.iter("node"):
        try:
            nodes[n.get("id")] = (float(n.get("lon")), float(n.get("lat")))
        except (TypeError, ValueError):
            raise MapError(f"{path}: node {n.get('id')} has no lon/lat") from None
        if not np.isfinite(nodes[n.get("id")]).all():
            raise MapError(f"{path}: node {n.get('id')} has non-finite lon/lat")
    ways: dict[str, tuple[list[str], dict[str, str]]] = {}
    for w in root.iter("way"):
        refs = [nd.get("ref") for nd in w.findall("nd")]
        tags = {t.get("k"): t.get("v") for t in w.findall("tag")}
        ways[w.get("id")] = (refs, tags)

    def coords(refs: list[str]) -> np.ndarray | None:
        pts = [nodes[r] for r in refs if r in nodes]
        return np.array(pts) if len(pts) >= 2 else None

    obstacles, roads = [], []
    for refs, tags in ways.values():
        if "building" in tags and len(refs) >= 4 and refs[0] == refs[-1]:
            c = coords(refs)
            if c is not None and len(c) >= 4:
                obstacles.append(("building", c, tags.get("name", "")))
        hw = tags.get("highway")
        if hw in DRIVABLE_HIGHWAYS and tags.get("area") != "yes":
            c = coords(refs)
            if c is not None:
                roads.append((c, hw))
    for rel in root.iter("relation"):
        tags = {t.get("k"): t.get("v") for t in rel.findall("tag")}
        if tags.get("type") != "multipolygon" or "building" not in tags:
            continue
        for m in rel.findall("member"):
            if m.get("type") == "way" and m.get("role") == "outer" and m.get("ref") in ways:
                refs = ways[m.get("ref")][0]
                c = coords(refs)
                if c is not None and len(c) >= 4 and refs[0] == refs[-1]:
                    obstacles.append(("building", c, tags.get("name", "")))
    b = root.find("bounds")
    bounds = None
    if b is not None:
        try:
            bounds = (float(b.get("minlon")), float(b.get("minlat")), float(b.get("maxlon")),
                      float(b.get("maxlat")))
        except (TypeError, ValueError):
            raise MapError(f"{path}: malformed <bounds>") from None
    return RawMap(obstacles, roads, np.zeros((0, 2)), lonlat=True, bounds=bounds, name=path.stem)
