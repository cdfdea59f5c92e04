"""Property-based fuzzing (hypothesis) of the map loaders and of ``env.step``'s action checks.

Map sources (native GeoJSON, OSM XML, OSMnx GraphML folders), random and mutated from a
small valid campus, must load as a usable map or fail with ``MapError``; no other
exception. Actions of wrong shape, dtype or range, or holding NaN/inf, must give
``ValueError`` on every backend, and accepted ones a finite state.

CI runs a few examples per test (derandomised, so the run is reproducible); set
``GARL_FUZZ=nightly`` for 2,000 examples per map test and 500 per backend of the step
test (random seeds); ``--hypothesis-show-statistics`` shows how many loaded or failed.
"""

import json
import math
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from garl_warp.maps import MapError, load_map

NIGHTLY = os.environ.get("GARL_FUZZ") == "nightly"
MAP_EXAMPLES = 2000 if NIGHTLY else 100
STEP_EXAMPLES = 500 if NIGHTLY else 40
FUZZ = settings(max_examples=MAP_EXAMPLES, deadline=None, derandomize=not NIGHTLY, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# ----------------------------------------------------------------- value strategies
numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-2000, 2000), st.integers(-10**6, 10**6),
    st.sampled_from([0, 1, -1, 1e308, -1e308, 180.0, 90.0, 180.0001]),
)
json_leaf = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=8))
json_any = st.recursive(json_leaf, lambda c: st.one_of(st.lists(c, max_size=4),
                                                       st.dictionaries(st.text(max_size=6), c,
                                                                       max_size=4)),
                        max_leaves=20)
point = st.lists(st.floats(-50, 450), min_size=2, max_size=3)
coord_like = st.one_of(point, st.lists(json_leaf, max_size=3), json_leaf)


def _base_native() -> dict:
    """A small valid campus in metres: two buildings, a road grid, three sensors."""
    def poly(x, y, w, h):
        return {"type": "Polygon", "coordinates": [[[x, y], [x + w, y], [x + w, y + h],
                                                    [x, y + h], [x, y]]]}
    feats = [
        {"type": "Feature", "properties": {"kind": "building", "name": "A"},
         "geometry": poly(40, 40, 60, 40)},
        {"type": "Feature", "properties": {"kind": "building", "name": "B"},
         "geometry": poly(220, 200, 50, 60)},
    ]
    # A grid whose lines share their crossing vertices (roads join only at shared vertices).
    for line in ([[0, 150], [150, 150], [300, 150], [400, 150]],
                 [[0, 300], [150, 300], [300, 300], [400, 300]],
                 [[150, 0], [150, 150], [150, 300], [150, 400]],
                 [[300, 0], [300, 150], [300, 300], [300, 400]]):
        feats.append({"type": "Feature", "properties": {"kind": "road", "highway": "service"},
                      "geometry": {"type": "LineString", "coordinates": line}})
    for p in ([110, 60], [210, 230], [30, 30]):
        feats.append({"type": "Feature", "properties": {"kind": "sensor"},
                      "geometry": {"type": "Point", "coordinates": p}})
    return {"type": "FeatureCollection", "units": "metres", "name": "fuzz",
            "bounds": [0, 0, 400, 400], "features": feats}


@st.composite
def mutated_native(draw) -> dict:
    data = _base_native()
    feats = data["features"]
    for _ in range(draw(st.integers(0, 4))):
        op = draw(st.sampled_from(["coords", "kind", "type", "drop", "add", "top", "props"]))
        if op == "top":
            key = draw(st.sampled_from(["units", "bounds", "type", "features", "name"]))
            data[key] = draw(st.one_of(json_any, st.sampled_from(["lonlat", "metres", "meters"]),
                                       st.lists(numbers, min_size=4, max_size=4)))
            if not isinstance(data.get("features"), list):
                break
            continue
        if not feats:
            break
        i = draw(st.integers(0, len(feats) - 1))
        f = feats[i]
        if op == "drop":
            feats.pop(i)
        elif op == "add":
            feats.append({"type": "Feature", "properties": draw(json_any),
                          "geometry": {"type": draw(st.sampled_from(
                              ["Point", "LineString", "Polygon", "MultiPolygon",
                               "MultiLineString", "MultiPoint", "Bogus"])),
                              "coordinates": draw(st.one_of(
                                  point, st.lists(point, max_size=5),
                                  st.lists(st.lists(point, max_size=6), max_size=2), json_any))}})
        elif op == "coords" and isinstance(f.get("geometry"), dict):
            geom = f["geometry"]
            c = geom.get("coordinates")
            if draw(st.booleans()) or not isinstance(c, list) or not c:
                geom["coordinates"] = draw(st.one_of(coord_like, st.lists(coord_like, max_size=5),
                                                     json_any))
            else:
                j = draw(st.integers(0, len(c) - 1))
                c[j] = draw(st.one_of(coord_like, st.lists(coord_like, max_size=4)))
        elif op == "kind":
            f.setdefault("properties", {})
            if isinstance(f["properties"], dict):
                f["properties"]["kind"] = draw(st.one_of(
                    st.sampled_from(["building", "mountain", "lake", "boundary", "road",
                                     "sensor", "tree"]), json_leaf))
        elif op == "type" and isinstance(f.get("geometry"), dict):
            f["geometry"]["type"] = draw(st.one_of(st.sampled_from(
                ["Point", "LineString", "Polygon", "MultiPolygon", "MultiLineString"]), json_leaf))
        elif op == "props":
            f["properties"] = draw(json_any)
    return data


def _load(path: Path, **options) -> None:
    """Load ``path``: a valid map or MapError, nothing else."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            m = load_map(path, **options)
        except MapError:
            event("MapError")
            return
    event("valid map")
    assert m.num_stops >= 1 and m.num_sensors >= 1
    assert np.isfinite(m.stops.pos).all() and np.isfinite(m.sensors).all()
    assert m.width > 0 and m.height > 0 and 0 <= m.start_stop < m.num_stops


def test_base_campus_is_valid(tmp_path):
    p = tmp_path / "base.geojson"
    p.write_text(json.dumps(_base_native()))
    m = load_map(p)
    assert m.num_sensors == 3 and m.num_stops > 4


@FUZZ
@given(data=st.one_of(mutated_native(), json_any), raw=st.booleans(),
       junk=st.binary(max_size=64))
def test_native_geojson_fuzz(data, raw, junk):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "m.geojson"
        if raw:
            # A mutated file: bytes cut or appended.
            text = json.dumps(data, allow_nan=True).encode()
            p.write_bytes(text[: len(text) - len(junk)] + junk if junk else text)
        else:
            p.write_text(json.dumps(data, allow_nan=True))
        _load(p)


# ------------------------------------------------------------------------------ OSM
OSM_BASE = [
    # (id, lon, lat) around (127.36, 36.37): about 400 x 400 m
    ("n", 1, 127.3600, 36.3700), ("n", 2, 127.3645, 36.3700), ("n", 3, 127.3645, 36.3736),
    ("n", 4, 127.3600, 36.3736), ("n", 5, 127.3610, 36.3710), ("n", 6, 127.3620, 36.3710),
    ("n", 7, 127.3620, 36.3720), ("n", 8, 127.3610, 36.3720),
]


@st.composite
def osm_text(draw) -> str:
    nodes = [(i, str(lon), str(lat)) for _, i, lon, lat in OSM_BASE]
    for _ in range(draw(st.integers(0, 3))):
        nodes.append((draw(st.integers(1, 12)), draw(st.one_of(st.text(max_size=6),
                                                                numbers.map(str))),
                      draw(st.one_of(st.text(max_size=6), numbers.map(str)))))
    if draw(st.booleans()) and nodes:
        nodes.pop(draw(st.integers(0, len(nodes) - 1)))
    ways = [([1, 2, 3, 4, 1], {"highway": "service"}), ([1, 3], {"highway": "residential"}),
            ([5, 6, 7, 8, 5], {"building": "yes", "name": "X"})]
    for _ in range(draw(st.integers(0, 3))):
        ways.append((draw(st.lists(st.integers(0, 12), max_size=6)),
                     draw(st.dictionaries(st.sampled_from(["highway", "building", "area", "name"]),
                                          st.sampled_from(["yes", "service", "footway", "", "x"]),
                                          max_size=3))))
    rels = []
    if draw(st.booleans()):
        rels.append((draw(st.lists(st.tuples(st.sampled_from(["way", "node"]),
                                             st.integers(0, 8), st.sampled_from(["outer", "inner"])),
                                   max_size=3)),
                     draw(st.dictionaries(st.sampled_from(["type", "building"]),
                                          st.sampled_from(["multipolygon", "yes"]), max_size=2))))
    esc = lambda v: str(v).replace("&", "&amp;").replace("<", "&lt;").replace('"', "&quot;")  # noqa: E731
    out = ['<?xml version="1.0"?>', "<osm>"]
    if draw(st.booleans()):
        b = draw(st.lists(st.one_of(numbers.map(str), st.sampled_from(["127.36", "36.37"])),
                          min_size=4, max_size=4))
        out.append(f'<bounds minlon="{esc(b[0])}" minlat="{esc(b[1])}" maxlon="{esc(b[2])}" '
                   f'maxlat="{esc(b[3])}"/>')
    for i, lon, lat in nodes:
        out.append(f'<node id="{i}" lon="{esc(lon)}" lat="{esc(lat)}"/>')
    for k, (refs, tags) in enumerate(ways):
        out.append(f'<way id="{100 + k}">' + "".join(f'<nd ref="{r}"/>' for r in refs)
                   + "".join(f'<tag k="{esc(a)}" v="{esc(v)}"/>' for a, v in tags.items())
                   + "</way>")
    for members, tags in rels:
        out.append("<relation>" + "".join(f'<member type="{t}" ref="{100 + r}" role="{ro}"/>'
                                          for t, r, ro in members)
                   + "".join(f'<tag k="{a}" v="{v}"/>' for a, v in tags.items()) + "</relation>")
    out.append("</osm>")
    text = "\n".join(out)
    if draw(st.booleans()):
        cut = draw(st.integers(0, len(text)))
        text = text[:cut] + draw(st.text(max_size=8)) + text[cut + draw(st.integers(0, 8)):]
    return text


@FUZZ
@given(text=osm_text(), sensors=st.sampled_from([None, 3]))
def test_osm_fuzz(text, sensors):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "m.osm"
        p.write_text(text, encoding="utf-8")
        _load(p, **({"num_sensors": sensors} if sensors else {}))


# -------------------------------------------------------------------------- GraphML
@st.composite
def graphml_text(draw) -> str:
    nodes = {str(i): (str(lon), str(lat)) for _, i, lon, lat in OSM_BASE[:4]}
    for _ in range(draw(st.integers(0, 2))):
        nodes[draw(st.text("0123456789ab", min_size=1, max_size=2))] = (
            draw(st.one_of(numbers.map(str), st.text(max_size=5))),
            draw(st.one_of(numbers.map(str), st.text(max_size=5))))
    edges = [("1", "2", None), ("2", "3", "LINESTRING (127.3645 36.37, 127.3645 36.3736)"),
             ("3", "4", None), ("4", "1", None), ("2", "1", None)]
    for _ in range(draw(st.integers(0, 3))):
        edges.append((draw(st.sampled_from(list(nodes) + ["zz"])),
                      draw(st.sampled_from(list(nodes) + ["zz"])),
                      draw(st.one_of(st.none(), st.text(max_size=12),
                                     st.lists(st.tuples(numbers, numbers), max_size=3).map(
                                         lambda ps: "LINESTRING (" + ", ".join(
                                             f"{a} {b}" for a, b in ps) + ")")))))
    hw = draw(st.sampled_from(["service", "['residential', 'service']", "[", "['x'", ""]))
    esc = lambda v: str(v).replace("&", "&amp;").replace("<", "&lt;")  # noqa: E731
    out = ['<?xml version="1.0"?>', '<graphml xmlns="http://graphml.graphdrawing.org/xmlns">',
           '<key id="d0" for="node" attr.name="x"/>', '<key id="d1" for="node" attr.name="y"/>',
           '<key id="d2" for="edge" attr.name="geometry"/>',
           '<key id="d3" for="edge" attr.name="highway"/>', "<graph>"]
    for i, (x, y) in nodes.items():
        out.append(f'<node id="{esc(i)}"><data key="d0">{esc(x)}</data>'
                   f'<data key="d1">{esc(y)}</data></node>')
    for s, t, g in edges:
        geom = f'<data key="d2">{esc(g)}</data>' if g is not None else ""
        out.append(f'<edge source="{esc(s)}" target="{esc(t)}">{geom}'
                   f'<data key="d3">{esc(hw)}</data></edge>')
    out += ["</graph>", "</graphml>"]
    text = "\n".join(out)
    if draw(st.booleans()):
        cut = draw(st.integers(0, len(text)))
        text = text[:cut] + draw(st.text(max_size=8)) + text[cut + draw(st.integers(0, 8)):]
    return text


OBSTACLES = {"type": "FeatureCollection", "features": [
    {"type": "Feature", "properties": {"name": "X"},
     "geometry": {"type": "Polygon", "coordinates": [[[127.361, 36.371], [127.362, 36.371],
                                                      [127.362, 36.372], [127.361, 36.372],
                                                      [127.361, 36.371]]]}}]}


@FUZZ
@given(roads=graphml_text(), obstacles=st.one_of(st.just(OBSTACLES), mutated_native()),
       pois=st.one_of(st.none(), st.just({"type": "FeatureCollection", "features": [
           {"type": "Feature", "properties": {"building": "X"},
            "geometry": {"type": "Point", "coordinates": [127.3615, 36.3705]}}]}), json_any))
def test_graphml_folder_fuzz(roads, obstacles, pois):
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d) / "campus"
        folder.mkdir()
        (folder / "roads.graphml").write_text(roads, encoding="utf-8")
        (folder / "obstacles.geojson").write_text(json.dumps(obstacles, allow_nan=True))
        if pois is not None:
            (folder / "pois.geojson").write_text(json.dumps(pois, allow_nan=True))
        _load(folder, num_sensors=4)


# ----------------------------------------------------------------------- units checks
def test_wrong_units_are_one_clear_error(tmp_path):
    data = _base_native()
    data["units"] = "lonlat"  # metres values labelled lon/lat
    (tmp_path / "a.geojson").write_text(json.dumps(data))
    with pytest.raises(MapError, match="not a lon/lat pair"):
        load_map(tmp_path / "a.geojson")
    def to_degrees(c):
        if isinstance(c[0], list):
            return [to_degrees(x) for x in c]
        return [127.36 + c[0] * 1e-5, 36.37 + c[1] * 1e-5]

    data["units"] = "metres"  # lon/lat values labelled metres
    for f in data["features"]:
        f["geometry"]["coordinates"] = to_degrees(f["geometry"]["coordinates"])
    data["bounds"] = [127.36, 36.37, 127.364, 36.374]
    (tmp_path / "b.geojson").write_text(json.dumps(data))
    with pytest.raises(MapError, match="lonlat"):
        load_map(tmp_path / "b.geojson")


# ------------------------------------------------------------------------ env.step
BACKENDS = ("warp", "torch", "numpy")
_ENVS: dict = {}


def _env(backend: str):
    if backend not in _ENVS:
        from garl_warp.env import make_env

        _ENVS[backend] = make_env("kaist-like", num_worlds=2, backend=backend, validate=True,
                                  episode_slots=6)
    return _ENVS[backend]


DTYPES = [torch.int64, torch.int32, torch.uint8, torch.bool, torch.float32, torch.float64,
          torch.float16]
SPECIAL = [math.nan, math.inf, -math.inf, 0.0, 1.0, -1.0, 2.0, -5.0, 1e30, 7.0, 3.5]


@st.composite
def actions(draw, W: int, U: int, N: int, B: int):
    good = {"ugv_release": ((W, U), torch.int64, (0, 2)), "ugv_target": ((W, U), torch.int64,
                                                                           (0, B)),
            "uav_move": ((W, N, 2), torch.float32, None)}
    out = {}
    for key, (shape, dtype, rng) in good.items():
        kind = draw(st.sampled_from(["good"] * 4 + ["shape", "dtype", "values", "missing",
                                                    "list"]))
        if kind == "missing":
            continue
        if kind == "shape":
            shape = tuple(draw(st.lists(st.integers(0, 5), min_size=0, max_size=4)))
        if kind == "dtype":
            dtype = draw(st.sampled_from(DTYPES))
        seed = draw(st.integers(0, 2**31 - 1))
        g = torch.Generator().manual_seed(seed)
        if rng is None:
            x = torch.rand(shape, generator=g) * 2 - 1
        else:
            x = torch.randint(rng[0], rng[1], shape, generator=g).double()
        if kind == "values" and x.numel():
            flat = x.reshape(-1)
            for _ in range(draw(st.integers(1, 3))):
                flat[draw(st.integers(0, flat.numel() - 1))] = draw(st.sampled_from(SPECIAL))
        if dtype.is_floating_point:
            x = x.to(dtype)
        else:
            x = torch.nan_to_num(x, nan=0, posinf=0, neginf=0).clamp(-2**30, 2**30).to(dtype) \
                if dtype != torch.uint8 else x.nan_to_num(0).clamp(0, 255).to(dtype)
        out[key] = x.tolist() if kind == "list" else x
    return out


@pytest.mark.parametrize("backend", BACKENDS)
def test_env_step_action_fuzz(backend):
    env = _env(backend)
    env.reset()
    strat = actions(env.num_worlds, env.num_ugvs, env.num_uavs, env.num_stops)

    @settings(max_examples=STEP_EXAMPLES, deadline=None, derandomize=not NIGHTLY, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(action=strat)
    def check(action):
        try:
            obs, rew, *_ = env.step(action)
        except ValueError:
            event("ValueError")
            return
        event("stepped")
        for k, v in obs.items():
            assert torch.isfinite(v.float()).all(), k
        for k, v in rew.items():
            assert torch.isfinite(v).all(), k
        for k in ("uav_pos", "uav_energy", "sensor_data"):
            assert torch.isfinite(torch.as_tensor(env.state[k]).float()).all(), k

    check()
