"""Maps: projection, resampling, graph building, next hops, sensors, importers, errors."""

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.sparse.csgraph import shortest_path

import garl_warp
from garl_warp.cli import main
from garl_warp.maps import MapError, build_stop_graph, load_map, project_lonlat
from garl_warp.maps.export import write_geojson
from garl_warp.maps.geometry import (
    clip_polyline,
    point_in_polygon,
    polyline_length,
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
    assert s[0] == 0.0 and s[-1] == 250.0 and len(s) == 4  # 2.5 pieces round up to 3
    np.testing.assert_allclose(np.diff(s), 250.0 / 3)
    assert len(resample_arclengths(100.0, 100.0)) == 2
    assert len(resample_arclengths(140.0, 100.0)) == 2  # one 140 m gap beats two of 70 m
    np.testing.assert_allclose(resample_arclengths(160.0, 100.0), [0.0, 80.0, 160.0])
    assert len(resample_arclengths(20.0, 100.0)) == 2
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


def _walk_paths(g, pairs) -> None:
    """Next hops follow edges and add up to the shortest road distance, which matches scipy."""
    n = g.num_stops
    w = np.zeros((n, n))
    w[g.edges[:, 0], g.edges[:, 1]] = g.edge_length
    ref = shortest_path(w, directed=False)
    assert np.isfinite(ref).all()  # connected
    np.testing.assert_allclose(g.dist, ref)
    for i, j in pairs:
        cur, travelled = i, 0.0
        for _ in range(n):
            if cur == j:
                break
            nxt = g.next_hop[cur, j]
            assert g.adjacency[cur, nxt]
            travelled += ref[cur, nxt]
            cur = nxt
        assert cur == j and abs(travelled - ref[i, j]) < 1e-6


def test_close_junctions_share_one_stop():
    # A 600 m east-west road crossed by two north-south roads 30 m apart, plus a 20 m stub
    # (crossings are shared vertices, as in OSM data).
    roads = [np.array([[0, 0], [100, 0], [285, 0], [315, 0], [600, 0]], float),
             np.array([[285, -300], [285, 0], [285, 300]], float),
             np.array([[315, -300], [315, 0], [315, 300]], float),
             np.array([[100, 0], [100, 20]], float)]
    g = build_stop_graph(roads, 100.0)
    assert g.edge_length.min() > 50.0  # no short link between the two crossings or to the stub
    near = np.linalg.norm(g.pos - [300.0, 0.0], axis=1) < 20.0
    assert near.sum() == 1 and g.adjacency[near].sum() == 6  # one stop, every road leaves it
    assert not (np.linalg.norm(g.pos - [100.0, 20.0], axis=1) < 1.0).any()  # stub absorbed
    _walk_paths(g, [(i, j) for i in range(g.num_stops) for j in range(g.num_stops)])
    every = build_stop_graph(roads, 100.0, junction_merge=0.0)
    assert np.isclose(every.edge_length.min(), 20.0) and every.num_stops > g.num_stops
    # Junctions 45 m apart in a long row are not all merged into one stop (groups <= 100 m).
    xs = np.arange(300.0, 600.0, 45.0)
    row = [np.array([[0, 0], *[[x, 0] for x in xs], [900, 0]], float)] + [
        np.array([[x, 0], [x, 200]], float) for x in xs]
    r = build_stop_graph(row, 100.0)
    assert (r.adjacency.sum(axis=1) >= 3).sum() >= 2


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


# The authors' stop graphs: KAIST 79 stops / 84 edges, UCLA 108 / 117, stops ~100 m apart.
@pytest.mark.parametrize("name,buildings,sensors,stops,edges,extent", [
    ("kaist-like", 85, 138, 79, 84, (1433.0, 1540.0)),
    ("ucla-like", 163, 236, 108, 117, (1737.0, 1675.0)),
])
def test_builtin_campuses(name, buildings, sensors, stops, edges, extent):
    m = load_map(name)
    s = m.summary()
    assert s["buildings"] == buildings and s["sensors"] == sensors
    assert (m.width, m.height) == extent
    assert abs(s["stops"] - stops) <= 0.2 * stops and abs(s["edges"] - edges) <= 0.2 * edges
    assert abs(np.median(m.stops.edge_length) - 100.0) <= 15.0
    assert s["edge_median_m"] == round(float(np.median(m.stops.edge_length)), 1)
    assert s["edge_p10_m"] > 50.0  # no cluster of short links at junctions
    assert m.stop_free[m.start_stop] and not m.inside_obstacle(m.stops.pos[m.start_stop])[0]
    assert not m.inside_obstacle(m.sensors).any()
    # every sensor is within a UAV flight of a stop it can take off from
    near = np.linalg.norm(m.sensors[:, None] - m.stops.pos[m.stop_free][None], axis=-1).min(1)
    assert near.max() < 200.0
    rng = np.random.default_rng(0)
    _walk_paths(m.stops, rng.integers(0, m.num_stops, size=(200, 2)))
    again = load_map(name)
    assert again.sensors.tobytes() == m.sensors.tobytes()  # seeded
    assert again.stops.pos.tobytes() == m.stops.pos.tobytes()


@pytest.mark.parametrize("name", ["kaist-like", "kaist-ring"])
def test_banded_campus_is_its_base_with_stops_inside_boundary_bands(name):
    # Same seed, same layout; only the bands are new, and they make some stops (on the
    # border roads) ones UAVs cannot take off from, as the real KAIST ring road's.
    inside = []
    for seed in range(4):
        base, banded = load_map(name, seed=seed), load_map(f"{name}-bands", seed=seed)
        assert banded.stops.pos.tobytes() == base.stops.pos.tobytes()
        assert banded.sensors.tobytes() == base.sensors.tobytes()
        bands = [o for o in banded.obstacles if o.kind == "boundary"]
        assert len(bands) == 3 and len(banded.obstacles) == len(base.obstacles) + 3
        assert base.stop_free.all() and banded.stop_free[banded.start_stop]
        assert not banded.inside_obstacle(banded.sensors).any()
        blocked = ~banded.stop_free
        assert (banded.inside_obstacle(banded.stops.pos) == blocked).all()
        inside.append(int(blocked.sum()))
    assert min(inside) >= 5 and len(set(inside)) > 1  # the choice of edges is seeded


def test_kaist_ring_layouts_are_shaped_like_the_real_campus():
    # A ring road along the campus edge, spokes from a hub near the centre, three hills and
    # a lake clear of every road, buildings set back from the roads; seeded per layout.
    from garl_warp.maps.ring import RING, _road_points

    spec = RING["kaist-ring"]
    layouts = [load_map("kaist-ring", seed=seed) for seed in range(4)]
    assert len({m.stops.pos.tobytes() for m in layouts}) == 4
    for m in layouts:
        s = m.summary()
        assert (m.width, m.height) == (1433.0, 1540.0)
        assert (s["buildings"], s["sensors"], s["mountains"], s["lakes"]) == (85, 138, 3, 1)
        assert 55 <= s["stops"] <= 95 and 6.5 <= s["road_km"] <= 9.5
        assert abs(np.median(m.stops.edge_length) - 100.0) <= 15.0
        assert m.stop_free.all() and not m.inside_obstacle(m.sensors).any()
        assert np.linalg.norm(m.stops.pos[m.start_stop] - [716.5, 770.0]) < 150.0
        road = _road_points(m.roads)
        for o in m.obstacles:
            d = np.linalg.norm(road[:, None] - o.ring[None], axis=-1).min()
            assert d >= spec.setback - 1e-6, (o.name, d)
        # The ring (the first roads, one per side): a closed loop holding every other road
        # and more than half the road length, as the real campus's ring road (5 of 9 km).
        ring = m.roads[:spec.corners]
        assert all(np.allclose(r[-1], ring[(k + 1) % spec.corners][0]) for k, r in enumerate(ring))
        lengths = [polyline_length(r) for r in m.roads]
        assert sum(lengths[:spec.corners]) > 0.5 * sum(lengths)
        outline = np.concatenate([r[:-1] for r in ring])
        inner = np.concatenate([r[1:-1] for r in m.roads[spec.corners:]])
        assert point_in_polygon(inner, outline).all()
        _walk_paths(m.stops, np.random.default_rng(0).integers(0, m.num_stops, size=(100, 2)))
    again = load_map("kaist-ring", seed=3)
    assert again.sensors.tobytes() == layouts[3].sensors.tobytes()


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
    # The campus's UGV reward factor travels with the map file.
    assert kaist_like.ugv_reward_factor == m2.ugv_reward_factor == 3.0
    ucla = write_geojson(load_map("ucla-like"), tmp_path / "u.geojson")
    assert json.loads(ucla.read_text())["ugv_reward_factor"] == 0.75
    assert load_map(ucla).ugv_reward_factor == 0.75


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
    assert 150 < s["stops"] < 250
    assert 1300 < m.width < 1600 and 1700 < m.height < 1900
    fewer = load_map(shared_map("kaist"), num_sensors=138, drop_highways=("service",))
    f = fewer.summary()
    assert 50 <= f["stops"] <= 80 and f["stops"] <= f["edges"] <= f["stops"] + 10
    assert 6.5 < f["road_km"] < 7.5
    for g in (m.stops, fewer.stops):
        assert abs(np.median(g.edge_length) - 100.0) <= 15.0 and g.edge_length.min() > 40.0
        _walk_paths(g, np.random.default_rng(1).integers(0, g.num_stops, size=(100, 2)))
    assert fewer.stop_free[fewer.start_stop]


def test_real_ucla_osm():
    src = shared_map("ucla/core.osm")
    with pytest.raises(MapError, match="disconnected"):
        load_map(src)
    m = load_map(src, num_sensors=236, connect_gaps=250.0)
    assert m.ugv_reward_factor is None  # OSM data has none: UCLA's 0.75 is set by the caller
    s = m.summary()
    assert s["buildings"] >= 130 and s["sensors"] == 236
    assert 900 < m.width < 950 and 950 < m.height < 1020
    assert 90 < s["stops"] < 150  # about 12 km of road, a stop every ~100 m
    assert abs(s["edge_median_m"] - 100.0) <= 15.0


def test_real_kaist_campus():
    """``kaist``: the real data in the authors' frame, workzone and road spine."""
    shared_map("kaist")
    m = load_map("kaist")
    s = m.summary()
    assert abs(m.width - 1433.37) < 0.2 and abs(m.height - 1539.63) < 0.2
    assert abs(s["stops"] - 79) <= 0.15 * 79 and abs(s["edges"] - 84) <= 0.15 * 84
    assert abs(s["road_km"] - 9.0) <= 0.15 * 9.0 and s["road_km"] <= 9.0
    assert s["sensors"] == 138 and s["buildings"] == 79 and m.ugv_reward_factor == 3.0
    assert np.linalg.norm(m.stops.pos[m.start_stop] - [579.0, 722.0]) < 15.0
    assert m.stops.adjacency.sum(axis=1).min() >= 2  # a spine of loops: no dead end
    assert abs(np.median(m.stops.edge_length) - 100.0) <= 15.0
    _walk_paths(m.stops, np.random.default_rng(2).integers(0, m.num_stops, size=(100, 2)))
    assert m.meta["authors"]["stops"] == 79
    # Options override the campus's own: all of its roads, as the folder has them.
    wide = load_map("kaist", road_km=None, drop_dead_ends=False, num_sensors=131)
    assert wide.summary()["road_km"] > 15 and wide.num_sensors == 131


def test_real_campus_without_its_data(tmp_path, monkeypatch):
    import garl_warp.maps.real as real
    from garl_warp.console import check_maps

    monkeypatch.setattr(real, "REAL_DATA", tmp_path / "nowhere")
    with pytest.raises(MapError, match=r"map 'kaist' is built from the real KAIST data") as e:
        load_map("kaist")
    assert "\n" not in str(e.value) and str(tmp_path / "nowhere" / "kaist") in str(e.value)
    with pytest.raises(ValueError, match="--map map 'kaist'"):
        check_maps(["kaist"], "--map")


def test_road_reductions_on_a_small_campus():
    from garl_warp.maps.roads import campus_roads, join_edge_cuts, reduce_road_net

    # A campus outline (a 20 m band around [100, 900]^2); a ring road on the band that
    # bulges out above y = 800; a street beyond the outline; inside, a cross, a stub and a
    # short loop.
    def strip(x0, y0, x1, y1):
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)

    band = [strip(90, 90, 910, 110), strip(890, 90, 910, 910), strip(90, 890, 910, 910),
            strip(90, 90, 110, 910)]
    ring = np.array([[100, 100], [900, 100], [900, 900], [100, 900], [100, 100]], float)
    beyond = np.array([[950, 0], [950, 1000]], float)
    cross = [np.array([[100, 500], [900, 500]], float), np.array([[500, 100], [500, 900]], float)]
    stub = np.array([[500, 500], [560, 560]], float)
    loop = np.array([[300, 500], [300, 540], [340, 540], [340, 500]], float)
    roads = [ring, beyond, *cross, stub, loop]
    # Roads join at shared vertices, as in OSM data.
    roads[0] = np.array([[100, 100], [500, 100], [900, 100], [900, 500], [900, 900],
                         [500, 900], [100, 900], [100, 500], [100, 100]], float)
    roads[2] = np.array([[100, 500], [300, 500], [340, 500], [500, 500], [900, 500]], float)
    kept = campus_roads(roads, band)
    assert not any((r[:, 0] > 920).any() for r in kept)  # the street beyond is dropped
    assert sum(np.linalg.norm(np.diff(r, axis=0), axis=1).sum() for r in kept) > 5000
    with pytest.raises(ValueError, match="enclose no area"):
        campus_roads(roads, band[:3])  # an outline open on one side
    # The workzone ends at y = 800: the ring and the cross's north arm leave it at x = 100,
    # 500 and 900 and meet outside; the cuts are joined in order along the edge.
    links = join_edge_cuts(kept, 1000.0, 800.0)
    np.testing.assert_allclose(sorted(sorted(ln[:, 0]) for ln in links), [[100, 500], [500, 900]])
    assert all((ln[:, 1] == 800.0).all() for ln in links)
    assert join_edge_cuts(kept, 1000.0, 1000.0) == []  # nothing leaves a workzone that holds it
    clipped = [p for r in kept + links for p in clip_polyline(r, 1000.0, 800.0)]
    spine = reduce_road_net(clipped, drop_dead_ends=True)
    length = sum(np.linalg.norm(np.diff(r, axis=0), axis=1).sum() for r in spine)
    total = sum(np.linalg.norm(np.diff(r, axis=0), axis=1).sum() for r in clipped)
    stub_len = np.hypot(60, 60)  # the one dead end: the rest lies on loops
    assert abs(length - (total - stub_len)) < 1.0  # no dead end is left, every loop is
    thin = reduce_road_net(clipped, drop_dead_ends=True, road_budget=2800.0,
                           targets=np.array([[200.0, 300.0], [700.0, 300.0]]))
    def length_of(net):
        return sum(np.linalg.norm(np.diff(r, axis=0), axis=1).sum() for r in net)

    assert 2000.0 < length_of(thin) <= 2800.0
    # Still one piece without dead ends: another pass drops nothing.
    assert abs(length_of(reduce_road_net(thin, drop_dead_ends=True)) - length_of(thin)) < 1e-6
    assert np.isfinite(build_stop_graph(thin, 100.0).dist).all()


def test_road_reduction_options_are_checked():
    for bad, match in (({"road_km": -1.0}, "road_km"), ({"start": (1.0,)}, "start"),
                       ({"campus_only": "yes"}, "campus_only")):
        with pytest.raises(MapError, match=match):
            load_map("kaist-like", **bad)
    with pytest.raises(MapError, match="campus_only needs 'boundary' obstacles"):
        load_map("kaist-like", campus_only=True)
    m = load_map("kaist-like", start=(0.0, 0.0))
    d = np.linalg.norm(m.stops.pos - [0.0, 0.0], axis=1)
    d[~m.stop_free] = np.inf
    assert m.start_stop == int(np.argmin(d))


def test_cli_maps(tmp_path, capsys):
    out = tmp_path / "k.png"
    r = subprocess.run([sys.executable, "-m", "garl_warp", "maps", "show", "kaist-like", "-o",
                        str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 10_000
    head, row = r.stdout.splitlines()[:2]
    assert head.split()[:6] == ["map", "extent", "m", "stops", "edges", "edge"]
    s = load_map("kaist-like").summary()
    assert row.split() == ["kaist-like", "1433", "x", "1540", str(s["stops"]), str(s["edges"]),
                           f"{s['edge_median_m']:.1f}", f"{s['edge_p10_m']:.1f}",
                           f"{s['edge_p90_m']:.1f}", f"{s['road_km']:.2f}", "85", "138"]
    reach = load_map("kaist-like").sensor_reach(60.0)
    assert (f"sensors to their nearest stop (straight line): mean {reach['mean_m']:.0f} m, 90th "
            f"percentile {reach['p90_m']:.0f} m; {100 * reach['within']:.0f} % within the sensing "
            f"range (60 m), {100 * reach['beyond_twice']:.0f} % beyond twice it") in r.stdout
    assert main(["maps", "list"]) == 0
    assert [ln.split()[0] for ln in capsys.readouterr().out.splitlines()] == [
        "map", "campus-mix", "kaist-like", "kaist-like-bands", "kaist-mix", "kaist-ring", "kaist-ring-bands",
        "ucla-like", "real"]  # and a line on kaist
    # --map-seed draws another layout of a built-in campus, and only of one.
    assert main(["maps", "build", "kaist-ring", "--map-seed", "5", "-o", str(tmp_path / "r.geojson")]) == 0
    assert load_map(str(tmp_path / "r.geojson")).stops.num_stops == load_map(
        "kaist-ring", seed=5).stops.num_stops
    r = subprocess.run([sys.executable, "-m", "garl_warp", "maps", "build", str(tmp_path / "r.geojson"),
                        "--map-seed", "1", "-o", str(tmp_path / "y.geojson")], capture_output=True,
                       text=True)
    assert r.returncode != 0 and r.stderr.count("\n") == 1 and "--map-seed 1" in r.stderr
    r = subprocess.run([sys.executable, "-m", "garl_warp", "maps", "build",
                        str(tmp_path / "none.osm"), "-o", str(tmp_path / "x.geojson")],
                       capture_output=True, text=True)
    assert r.returncode != 0
    assert r.stderr.count("\n") == 1 and "no such file" in r.stderr
    assert not (tmp_path / "x.geojson").exists()


def test_load_map_accepts_map_instance(kaist_like):
    assert garl_warp.load_map(kaist_like) is kaist_like


def test_mix_campus_takes_both_kinds_in_turn():
    """``kaist-mix`` layout N is layout N // 2 of kaist-like (N even) or kaist-ring (N odd)."""
    for seed, kind in ((0, "kaist-like"), (1, "kaist-ring"), (4, "kaist-like"), (5, "kaist-ring")):
        mix, same = load_map("kaist-mix", seed=seed), load_map(kind, seed=seed // 2)
        assert mix.name == "kaist-mix"
        assert np.array_equal(mix.sensors, same.sensors)
        assert np.array_equal(mix.stops.pos, same.stops.pos)
        assert mix.start_stop == same.start_stop
        assert mix.ugv_reward_factor == same.ugv_reward_factor
    assert not np.array_equal(load_map("kaist-mix", seed=2).sensors,
                              load_map("kaist-mix", seed=0).sensors)


def test_campus_mix_takes_both_campuses_in_turn_with_kaists_reward_factor():
    """``campus-mix`` layout N is layout N // 2 of kaist-like (N even) or ucla-like (N
    odd), every one with KAIST's f (ucla-like's own is 0.75)."""
    assert load_map("ucla-like").ugv_reward_factor == 0.75
    for seed, kind in ((0, "kaist-like"), (1, "ucla-like"), (6, "kaist-like"), (7, "ucla-like")):
        mix, same = load_map("campus-mix", seed=seed), load_map(kind, seed=seed // 2)
        assert mix.name == "campus-mix"
        assert np.array_equal(mix.sensors, same.sensors)
        assert np.array_equal(mix.stops.pos, same.stops.pos)
        assert (mix.width, mix.height) == (same.width, same.height)
        assert mix.ugv_reward_factor == 3.0


def test_rendered_ugv_route_follows_the_stop_graph():
    """--render draws a UGV's drive along the stop graph (it can pass several stops in one
    slot), not as straight chords: consecutive stops of the route are neighbours, and the
    route passes every stop the UGV stood at, in order."""
    from garl_warp.maps import load_map
    from garl_warp.policies.heuristics import GreedyPolicy
    from garl_warp.render import road_route
    from garl_warp.rollout import rollout

    env = garl_warp.make_env("kaist-like", num_worlds=1, device="cpu", seed=0)
    pol = GreedyPolicy(env)
    tr = rollout(env, lambda obs, info: pol(obs, info), record_world=0)["trajectory"]
    m = load_map("kaist-like")
    nbr = {(int(a), int(b)) for a, b in m.stops.edges} | {(int(b), int(a)) for a, b in m.stops.edges}
    jumps = 0
    for u in range(tr["ugv_xy"].shape[1]):
        xy = np.asarray(tr["ugv_xy"][:, u], dtype=np.float64)
        route = road_route(m, xy)
        assert all((a, b) in nbr for a, b in zip(route[:-1], route[1:], strict=True))
        at = np.argmin(((xy[:, None] - m.stops.pos[None]) ** 2).sum(-1), axis=1)
        assert np.allclose(m.stops.pos[at], xy, atol=1e-3)  # every slot's position is a stop
        stood = [int(s) for k, s in enumerate(at) if k == 0 or s != at[k - 1]]
        it = iter(route.tolist())
        assert all(any(s == r for r in it) for s in stood)  # in order
        jumps += int(sum((a, b) not in nbr and a != b for a, b in zip(at[:-1], at[1:], strict=True)))
    assert jumps > 0  # the drives this draws differently from a straight line do happen
    assert road_route(m, np.zeros((0, 2))).shape == (0,)
    off = m.stops.pos[:2] + np.array([[0.0, 0.0], [5.0, 0.0]])  # the second is 5 m off a stop
    assert road_route(m, off) is None  # drawn as recorded, not snapped to this map's stops


def test_sensor_reach_measures_sensors_to_their_nearest_stop():
    """``Map.sensor_reach``: straight-line distance of each sensor to its nearest stop;
    a sensor on a stop is within any radius, one far off beyond twice it."""
    import dataclasses

    m = load_map("kaist-like")
    stops = m.stops.pos
    on_stops = dataclasses.replace(m, sensors=stops[:4].copy())
    r = on_stops.sensor_reach(60.0)
    assert r["mean_m"] == 0.0 and r["within"] == 1.0 and r["beyond_twice"] == 0.0
    far = stops[0] + np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1e4, 0.0]])
    r = dataclasses.replace(m, sensors=far).sensor_reach(60.0)
    d = np.linalg.norm(stops - far[3], axis=1).min()
    assert r["within"] == 0.75 and r["beyond_twice"] == 0.25
    assert r["mean_m"] == round(d / 4, 1) and r["radius_m"] == 60.0
