"""Maps: projection, resampling, graph building, next hops, sensors, importers, errors."""

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.sparse.csgraph import shortest_path

import garl_warp
from garl_warp.maps import MapError, build_stop_graph, load_map, project_lonlat
from garl_warp.maps.export import write_geojson
from garl_warp.maps.geometry import (
    clip_polyline,
    point_in_polygon,
    resample_arclengths,
    segments_intersect,
)
from garl_warp.maps.graph import finish_graph

from .conftest import shared_map


def test_projection_one_degree_of_latitude():
    xy = project_lonlat(np.array([[127.0, 36.0], [127.0, 37.0], [128.0, 36.5]]), (127.0, 36.5))
    assert abs((xy[1, 1] - xy[0, 1]) - 111_195.0) < 5.0  # one degree of latitude, metres
    assert abs(xy[2, 0] - 111_195.0 * np.cos(np.radians(36.5))) < 5.0
    assert abs(xy[0, 0]) < 1e-6


def test_resampling_spacing_and_ends():
    s = resample_arclengths(250.0, 100.0)
    assert s[0] == 0.0 and s[-1] == 250.0 and len(s) == 4
    assert np.diff(s).max() <= 100.0
    assert len(resample_arclengths(100.0, 100.0)) == 2
    with pytest.raises(ValueError, match="stop_spacing"):
        resample_arclengths(10.0, 0.0)


def test_point_in_polygon_and_segments():
    sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    assert point_in_polygon(np.array([[5, 5], [15, 5], [-1, 2]]), sq).tolist() == [
        True, False, False]
    p, q = np.array([-5.0, 5.0]), np.array([5.0, 5.0])
    assert segments_intersect(p, q, sq[3], sq[0])  # crosses the left edge
    assert not segments_intersect(p, np.array([-1.0, 5.0]), sq[3], sq[0])


def test_clip_polyline_to_box():
    pieces = clip_polyline(np.array([[-10.0, 5.0], [20.0, 5.0]]), 10.0, 10.0)
    assert len(pieces) == 1
    np.testing.assert_allclose(pieces[0], [[0, 5], [10, 5]])


def test_stop_graph_of_a_cross_and_next_hops():
    # A plus-shaped road net: two 400 m roads crossing at their middles.
    roads = [np.array([[0, 200], [200, 200], [400, 200]], float),
             np.array([[200, 0], [200, 200], [200, 400]], float)]
    g = build_stop_graph(roads, 100.0)
    assert g.num_stops == 9  # centre + 4 arms x 2 stops
    assert g.num_edges == 8
    assert g.is_junction.sum() == 5  # the crossing and four dead ends
    lengths = g.edge_length
    assert np.allclose(lengths, 100.0)
    # next hops reach the target along shortest paths, matching scipy's distances.
    n = g.num_stops
    w = np.zeros((n, n))
    w[g.edges[:, 0], g.edges[:, 1]] = g.edge_length
    ref = shortest_path(w, directed=False)
    np.testing.assert_allclose(g.dist, ref)
    for i in range(n):
        for j in range(n):
            cur, travelled = i, 0.0
            while cur != j:
                nxt = g.next_hop[cur, j]
                assert g.adjacency[cur, nxt]
                travelled += g.dist[cur, nxt]
                cur = nxt
            assert abs(travelled - ref[i, j]) < 1e-9


def test_hand_made_graph_next_hop():
    # 0 - 1 - 2 with a long shortcut 0 - 2: the path 0 -> 2 goes through 1.
    g = finish_graph(np.zeros((3, 2)), np.array([[0, 1], [1, 2], [0, 2]]),
                     np.array([1.0, 1.0, 5.0]), np.zeros(3, bool))
    assert g.next_hop[0, 2] == 1 and g.next_hop[2, 0] == 1 and g.dist[0, 2] == 2.0


def test_largest_component_kept_and_disconnected_rejected():
    roads = [np.array([[0, 0], [1000, 0]], float), np.array([[0, 500], [100, 500]], float)]
    g = build_stop_graph(roads, 100.0)
    assert g.num_stops == 11  # the 1 km road; the 100 m stub is dropped
    with pytest.raises(ValueError, match="disconnected"):
        build_stop_graph([np.array([[0, 0], [100, 0]], float),
                          np.array([[0, 500], [100, 500]], float)], 100.0,
                         min_component_fraction=0.6)


@pytest.mark.parametrize("name,buildings,sensors", [("kaist-like", 85, 138), ("ucla-like", 163, 236)])
def test_builtin_campuses(name, buildings, sensors):
    m = load_map(name)
    s = m.summary()
    assert s["buildings"] == buildings and s["sensors"] == sensors
    assert m.stops.num_stops > 50 and np.isfinite(m.stops.dist).all()
    assert m.stop_free[m.start_stop]
    assert load_map(name).sensors.tobytes() == m.sensors.tobytes()  # seeded


def test_ucla_like_has_a_thin_middle():
    m = load_map("ucla-like")
    x = m.sensors[:, 0]
    middle = ((x > 760) & (x < 1000)).mean()
    assert middle < 0.05  # little data between the west and east parts


def test_placed_sensors_lie_on_outlines_outside_buildings():
    m = load_map("kaist-like")
    assert not m.inside_obstacle(m.sensors).any()
    rings = [o.ring for o in m.obstacles if o.kind == "building"]

    def dist_to_outline(p):
        best = np.inf
        for r in rings:
            a, b = r, np.roll(r, -1, axis=0)
            ab = b - a
            t = np.clip(((p - a) * ab).sum(1) / (ab * ab).sum(1), 0, 1)
            best = min(best, np.linalg.norm(a + t[:, None] * ab - p, axis=1).min())
        return best

    assert max(dist_to_outline(p) for p in m.sensors) < 2.5


def test_native_round_trip(tmp_path, kaist_like):
    path = write_geojson(kaist_like, tmp_path / "k.geojson")
    m2 = load_map(path)
    assert m2.num_stops == kaist_like.num_stops
    assert m2.num_sensors == kaist_like.num_sensors
    np.testing.assert_allclose(m2.stops.pos, kaist_like.stops.pos, atol=1e-6)


def _native(tmp_path, features, units="metres", **extra):
    p = tmp_path / "m.geojson"
    p.write_text(json.dumps({"type": "FeatureCollection", "units": units, "features": features,
                             **extra}))
    return p


def _square(x, y, s, kind="building"):
    ring = [[x, y], [x + s, y], [x + s, y + s], [x, y + s], [x, y]]
    return {"type": "Feature", "properties": {"kind": kind},
            "geometry": {"type": "Polygon", "coordinates": [ring]}}


def _road(points):
    return {"type": "Feature", "properties": {"kind": "road"},
            "geometry": {"type": "LineString", "coordinates": points}}


def test_native_lonlat_and_sensor_fill(tmp_path):
    lon0, lat0 = 127.36, 36.37
    d = 0.001  # ~100 m
    # A road 11 m south of the building, inside the workzone (building box + 20 m margin).
    feats = [_square(lon0, lat0, d), _road([[lon0 - d, lat0 - 0.0001], [lon0 + 2 * d, lat0 - 0.0001]])]
    m = load_map(_native(tmp_path, feats, units="lonlat"), num_sensors=5)
    assert m.num_sensors == 5 and m.lonlat_origin is not None
    assert 80 < np.ptp(m.obstacles[0].ring[:, 1]) < 120


@pytest.mark.parametrize("content,match", [
    ("{not json", "malformed JSON"),
    (json.dumps({"type": "Feature"}), "FeatureCollection"),
    (json.dumps({"type": "FeatureCollection", "features": []}), "units"),
])
def test_bad_native_files(tmp_path, content, match):
    p = tmp_path / "bad.geojson"
    p.write_text(content)
    with pytest.raises(MapError, match=match) as e:
        load_map(p)
    assert str(p) in str(e.value)


def test_bad_maps_semantics(tmp_path):
    with pytest.raises(MapError, match="no roads"):
        load_map(_native(tmp_path, [_square(0, 0, 50)]))
    with pytest.raises(MapError, match="no obstacles"):
        load_map(_native(tmp_path, [_road([[0, 0], [100, 0]])]))
    # Every stop inside a building: no obstacle-free start.
    with pytest.raises(MapError, match="obstacle-free start"):
        load_map(_native(tmp_path, [_square(-10, -10, 300), _road([[0, 50], [200, 50]])],
                         bounds=[-20, -20, 300, 300]))
    bad_kind = _square(0, 0, 10, kind="castle")
    with pytest.raises(MapError, match="castle"):
        load_map(_native(tmp_path, [bad_kind, _road([[0, 0], [100, 0]])]))
    with pytest.raises(MapError, match="no such file"):
        load_map(tmp_path / "missing.osm")
    with pytest.raises(MapError, match="unknown map option"):
        load_map("kaist-like", stop_spcing=50)


def test_bad_osm(tmp_path):
    p = tmp_path / "x.osm"
    p.write_text("<osm><node id='1' lon='1' lat='2'></osm>")
    with pytest.raises(MapError, match="malformed OSM XML"):
        load_map(p)


def test_real_kaist_folder():
    m = load_map(shared_map("kaist"), num_sensors=138)
    s = m.summary()
    assert s["obstacles"] == 85 and s["buildings"] == 79 and s["mountains"] == 3
    assert s["sensors"] == 138  # 131 PoIs + 7 placed on outlines
    assert 200 < s["stops"] < 400
    assert 1300 < m.width < 1600 and 1700 < m.height < 1900
    fewer = load_map(shared_map("kaist"), num_sensors=138, drop_highways=("service",))
    assert fewer.num_stops < m.num_stops


def test_real_ucla_osm():
    src = shared_map("ucla/core.osm")
    with pytest.raises(MapError, match="disconnected"):
        load_map(src)
    m = load_map(src, num_sensors=236, connect_gaps=250.0)
    s = m.summary()
    assert s["buildings"] >= 130 and s["sensors"] == 236
    assert 900 < m.width < 950 and 950 < m.height < 1020
    assert s["stops"] > 150


def test_cli_maps(tmp_path):
    out = tmp_path / "k.png"
    r = subprocess.run([sys.executable, "-m", "garl_warp", "maps", "show", "kaist-like", "-o",
                        str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 10_000
    r = subprocess.run([sys.executable, "-m", "garl_warp", "maps", "build",
                        str(tmp_path / "none.osm"), "-o", str(tmp_path / "x.geojson")],
                       capture_output=True, text=True)
    assert r.returncode != 0
    assert r.stderr.count("\n") == 1 and "no such file" in r.stderr
    assert not (tmp_path / "x.geojson").exists()


def test_load_map_accepts_map_instance(kaist_like):
    assert garl_warp.load_map(kaist_like) is kaist_like
