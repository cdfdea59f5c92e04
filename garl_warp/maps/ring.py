"""Procedural campuses shaped like the real KAIST one: a ring road along the campus edge,
a few curved roads from a central hub out to it, large hills between them (ours, for
transfer to the real campus).

The street-grid ``kaist-like`` campus has its roads spread evenly over the campus and
small hills in its corners. The real ``kaist`` map (``garl-warp maps show kaist``) is
different in kind: more than half of its road runs along the campus boundary, the inside
is crossed by a handful of curved roads meeting near the centre, and three hills cover a
large share of the inside, between those roads. ``kaist-ring`` draws layouts of that kind:

- the ring: a polygon of ``corners`` vertices at jittered angles around the centre, each
  between ``ring_scale`` of the way from the centre to the workzone's inset edge;
- ``spokes`` roads (a seeded choice of 3 or 4) from a hub near the centre to ring corners
  no two of which are neighbours, each bent twice sideways; ``chords`` short roads join
  neighbouring spokes part of the way out (the inner loops);
- ``hills`` large hills and a lake where they clear every road, then the buildings, each
  within ``building_reach`` of a road and ``setback`` off every road;
- ``kaist-ring-bands``: the same layout of the same seed with boundary bands laid over
  ``band_sides`` of the ring's sides, drawn after the layout (the real campus has 30 of
  its 85 stops inside such bands).

The road length is not budgeted as ``kaist-like``'s is; it comes out near the authors'
9 km (``tests/test_maps.py`` checks the range over seeds).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import interpolate_polyline, point_in_polygon, polyline_length
from .model import Map, MapError, MapOptions, Obstacle, assemble_map
from .shapes import BAND_HALF_WIDTH, BEND, bent_road, blob, building_footprint, overlaps


@dataclass(frozen=True)
class RingSpec:
    """A campus of the ring kind (see the module docstring); metres unless said."""

    name: str
    width: float
    height: float
    margin: float  # the ring's corners stay this far inside the workzone
    corners: int
    ring_scale: tuple[float, float]  # corner distance from the centre, share of the way out
    spokes: tuple[int, ...]  # the number of spokes is drawn from these
    chords: int
    hills: int
    hill_radius: tuple[float, float]
    lake_radius: tuple[float, float]
    buildings: int
    num_sensors: int
    ugv_reward_factor: float
    band_sides: int = 0  # ring sides under a boundary band (drawn after the layout)
    layout_of: str | None = None  # draw the layout of this campus (same seed, same layout)
    setback: float = 18.0  # buildings and hills stand this far off every road
    building_reach: float = 160.0  # buildings stand at most this far from a road


RING: dict[str, RingSpec] = {
    "kaist-ring": RingSpec(
        name="kaist-ring", width=1433.0, height=1540.0, margin=40.0, corners=8,
        ring_scale=(0.82, 1.0), spokes=(3, 4), chords=2, hills=3, hill_radius=(150.0, 210.0),
        lake_radius=(45.0, 65.0), buildings=85, num_sensors=138, ugv_reward_factor=3.0,
    ),
}
RING["kaist-ring-bands"] = RingSpec(
    **{**RING["kaist-ring"].__dict__, "name": "kaist-ring-bands", "band_sides": 3,
       "layout_of": "kaist-ring"})


def _rect_point(centre: np.ndarray, angle: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Where the ray from ``centre`` at ``angle`` leaves the box [lo, hi]."""
    d = np.array([np.cos(angle), np.sin(angle)])
    with np.errstate(divide="ignore"):
        t = np.min(np.where(d > 0, (hi - centre) / d, np.where(d < 0, (lo - centre) / d, np.inf)))
    return centre + t * d


def _spoke_corners(rng: np.random.Generator, n: int, k: int) -> np.ndarray:
    """``k`` of the ``n`` ring corners, no two neighbours on the ring, in ring order."""
    for _ in range(1000):
        pick = np.sort(rng.choice(n, size=k, replace=False))
        gaps = np.diff(np.concatenate([pick, [pick[0] + n]]))
        if (gaps >= 2).all():
            return pick
    raise MapError(f"cannot pick {k} spokes among {n} ring corners without neighbours")


def _road_points(roads: list[np.ndarray], step: float = 4.0) -> np.ndarray:
    """Points every ``step`` m along every road. Shapes: -> (K, 2)."""
    pts = []
    for r in roads:
        length = polyline_length(r)
        pts.append(interpolate_polyline(r, np.linspace(0.0, length, max(2, int(length / step)))))
    return np.concatenate(pts)


def _box_distance(pts: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance of each point to the box [lo, hi] (0 inside). Shapes: (K, 2) -> (K,)."""
    return np.linalg.norm(np.maximum(np.maximum(lo - pts, pts - hi), 0.0), axis=1)


def _reach(outline: np.ndarray) -> float:
    """The farthest vertex of ``outline`` from its mean, metres."""
    return float(np.linalg.norm(outline - outline.mean(axis=0), axis=1).max())


def _place_hill(rng: np.random.Generator, ring: np.ndarray, road_pts: np.ndarray,
                others: list[np.ndarray], radius: tuple[float, float], clear: float,
                lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """A blob inside the ring, ``clear`` off every road and other blob, or None; a failed
    try shrinks the radius a little, so tight layouts get smaller hills, not none."""
    r = rng.uniform(*radius)
    for _ in range(300):
        c = rng.uniform(lo, hi)
        outline = blob(rng, c[0], c[1], r)
        near = np.linalg.norm(road_pts - c, axis=1).min() > r + clear
        inside = point_in_polygon(outline, ring).all()
        apart = all(np.linalg.norm(o.mean(axis=0) - c) > r + _reach(o) + clear for o in others)
        if near and inside and apart:
            return outline
        r = max(radius[0] * 0.4, r * 0.98)
    return None


def ring_map(spec: RingSpec, options: MapOptions, seed: int = 0) -> Map:
    """Generate a campus of the ring kind (see :data:`RING`) with map seed ``seed``."""
    layout = spec.layout_of or spec.name
    rng = np.random.default_rng([seed, sum(map(ord, layout))])
    size = np.array([spec.width, spec.height])
    lo, hi = np.full(2, spec.margin), size - spec.margin
    centre = size / 2
    n = spec.corners
    angles = (np.arange(n) + rng.uniform(-0.3, 0.3, n)) * 2 * np.pi / n + rng.uniform(0, 2 * np.pi)
    corners = np.array([centre + rng.uniform(*spec.ring_scale) * (_rect_point(centre, a, lo, hi)
                                                                 - centre) for a in angles])
    ring = corners  # the campus outline: everything else lies inside it
    roads = [bent_road(rng, corners[[k, (k + 1) % n]], BEND) for k in range(n)]
    hub = centre + rng.uniform(-80.0, 80.0, 2)
    picks = _spoke_corners(rng, n, int(rng.choice(spec.spokes)))
    # Each spoke: hub -> two bends -> its corner, one road per piece so the pieces (and the
    # chords that leave from the bends) meet at shared vertices.
    bends = []
    for k in picks:
        p, q = hub, corners[k]
        d = (q - p) / np.linalg.norm(q - p)
        normal = np.array([-d[1], d[0]])
        mid = [p + f * (q - p) + rng.uniform(-60.0, 60.0) * normal for f in (1 / 3, 2 / 3)]
        nodes = [p, *mid, q]
        roads.extend(bent_road(rng, np.array([a, b]), BEND) for a, b in zip(nodes[:-1], nodes[1:],
                                                                            strict=True))
        bends.append(mid)
    for c in rng.choice(len(picks), size=min(spec.chords, len(picks)), replace=False):
        a, b = bends[c][int(rng.integers(2))], bends[(c + 1) % len(picks)][int(rng.integers(2))]
        roads.append(bent_road(rng, np.array([a, b]), BEND))
    road_pts = _road_points(roads)
    obstacles: list[Obstacle] = []
    blobs: list[np.ndarray] = []
    for _ in range(spec.hills):
        outline = _place_hill(rng, ring, road_pts, blobs, spec.hill_radius, spec.setback + 12.0,
                              lo, hi)
        if outline is not None:
            blobs.append(outline)
            obstacles.append(Obstacle("mountain", outline, f"M{len(obstacles)}"))
    lake = _place_hill(rng, ring, road_pts, blobs, spec.lake_radius, spec.setback, lo, hi)
    if lake is not None:
        blobs.append(lake)
        obstacles.append(Obstacle("lake", lake, "L0"))
    for foot in _buildings(rng, spec, roads, road_pts, ring, blobs):
        obstacles.append(Obstacle("building", foot, f"b{len(obstacles)}"))
    if spec.band_sides:
        # Drawn after the whole layout, so a banded campus has the layout of its base.
        for side in sorted(rng.choice(n, size=spec.band_sides, replace=False)):
            obstacles.append(Obstacle("boundary", _band(corners[side], corners[(side + 1) % n]),
                                      f"B{len(obstacles)}"))
    opts = options
    if opts.num_sensors is None:
        opts = MapOptions(**{**options.__dict__, "num_sensors": spec.num_sensors})
    return assemble_map(spec.name, obstacles, roads, None, opts,
                        bounds=(0.0, 0.0, spec.width, spec.height),
                        ugv_reward_factor=spec.ugv_reward_factor)


def _band(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A strip 2 x ``BAND_HALF_WIDTH`` wide over the straight ring side a -> b, 30 m longer
    at both ends so that it also covers the corners' stops."""
    d = (b - a) / np.linalg.norm(b - a)
    normal = np.array([-d[1], d[0]]) * BAND_HALF_WIDTH
    a, b = a - 30.0 * d, b + 30.0 * d
    return np.array([a - normal, b - normal, b + normal, a + normal])


def _buildings(rng: np.random.Generator, spec: RingSpec, roads: list[np.ndarray],
               road_pts: np.ndarray, ring: np.ndarray, blobs: list[np.ndarray]
               ) -> list[np.ndarray]:
    """``spec.buildings`` footprints inside the ring, each within ``building_reach`` of a
    road (a seeded road point, then a box beside it), ``setback`` off every road, clear of
    the hills and the lake, and 12 m from each other."""
    gap, out = 12.0, []
    lows, highs = np.zeros((0, 2)), np.zeros((0, 2))  # the placed footprints' boxes
    lengths = np.array([polyline_length(r) for r in roads])
    for _ in range(400 * spec.buildings):
        if len(out) == spec.buildings:
            return out
        k = int(rng.choice(len(roads), p=lengths / lengths.sum()))
        p = interpolate_polyline(roads[k], rng.uniform(0.0, lengths[k], 1))[0]
        ang, dist = rng.uniform(0.0, 2 * np.pi), rng.uniform(spec.setback + 20.0, spec.building_reach)
        c = p + dist * np.array([np.cos(ang), np.sin(ang)])  # the footprint's box centre
        foot = building_footprint(rng, c - 45.0, c + 45.0)
        if foot is None:
            continue
        blo, bhi = foot.min(axis=0), foot.max(axis=0)
        if _box_distance(road_pts, blo, bhi).min() < spec.setback:
            continue
        if not point_in_polygon(foot, ring).all():
            continue
        if any(point_in_polygon(foot, o).any() or ((o >= blo) & (o <= bhi)).all(axis=1).any()
               for o in blobs):
            continue
        if overlaps(blo, bhi, lows, highs, gap):
            continue
        lows, highs = np.vstack([lows, blo]), np.vstack([highs, bhi])
        out.append(foot)
    raise MapError(f"could not place {spec.buildings} buildings in the campus {spec.name!r}")
