"""Built-in procedural campuses that work offline, shaped by the paper's figures (§V-A).

``kaist-like``: 1433 m (x) x 1540 m (y) as the authors' data, 85 buildings, 138 sensors,
a sparse road grid with dead ends, hills along two edges and a lake. ``ucla-like``:
1737 m x 1675 m, 163 buildings, 236 sensors, a dense west part and an east part joined by
a thin middle strip with two roads and almost no buildings (so little data there).

Road nets are simplified like the authors' ones (about 9 and 12.7 km of road, 79 and 108
stops): each district starts as a jittered street grid whose segments are dropped in
seeded random order, keeping the net connected with a few loops, until the road length
reaches the campus budget. Buildings stand in bands along the remaining streets.
Both are seeded: the same name and seed give the same map on every machine. Each carries
the authors' UGV reward factor of the campus it imitates (3 KAIST, 0.75 UCLA).

``kaist-like-bands`` (ours, for transfer): each ``kaist-like`` layout of the same seed with
thin boundary bands laid over the roads of some of its outer edges, as the real KAIST ring
road runs inside the campus's boundary bands (30 of the real ``kaist`` map's 85 stops lie
inside obstacles, none of a ``kaist-like`` one's). UAVs cannot take off from a stop inside a
band, so a policy trained on these layouts meets such stops.

``kaist-ring`` and ``kaist-ring-bands`` (ours, for transfer) are campuses of another kind,
a ring road around hills (garl_warp/maps/ring.py); :data:`BUILTIN` lists them beside these.

``kaist-mix`` (ours, for transfer): layout N is layout N // 2 of ``kaist-like`` (N even)
or of ``kaist-ring`` (N odd), so training with ``map_seeds`` meets both kinds in turn and
its layout 0, where it is evaluated at home, is ``kaist-like``'s. ``campus-mix`` (ours, for
transfer) likewise takes ``kaist-like`` (N even) and ``ucla-like`` (N odd) layouts in turn,
every one with KAIST's reward factor 3.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .geometry import interpolate_polyline, point_in_polygon, polyline_length
from .model import Map, MapError, MapOptions, Obstacle, assemble_map
from .ring import RING, RingSpec, ring_map
from .shapes import BAND_HALF_WIDTH, BEND, bent_road, blob, place_buildings


@dataclass(frozen=True)
class _Part:
    """A rectangular district: a street grid (thinned later) with buildings along it."""

    x0: float
    y0: float
    x1: float
    y1: float
    nx: int  # road lines across x (vertical roads), borders included
    ny: int
    buildings: int


@dataclass(frozen=True)
class CampusSpec:
    name: str
    width: float
    height: float
    parts: tuple[_Part, ...]
    links: tuple[float, ...]  # y of straight roads joining part 0's east edge to part 1's west
    road_km: float  # street segments are dropped until the road net is this short
    loops: int  # ... keeping at least this many independent road cycles
    num_sensors: int
    hills: tuple[tuple[float, float, float], ...]  # (cx, cy, radius)
    lakes: tuple[tuple[float, float, float], ...]
    ugv_reward_factor: float  # f of the authors' UGV reward on the campus this one imitates
    extra_buildings: tuple[tuple[float, float, float, float], ...] = ()  # x0, y0, x1, y1 areas
    edge_bands: int = 0  # this many of district 0's four outer edges get a boundary band
    layout_of: str | None = None  # draw the layout of this campus (same seed, same layout)


@dataclass(frozen=True)
class MixSpec:
    """A campus whose layout ``seed`` is layout ``seed // len(kinds)`` of the built-in
    campus ``kinds[seed % len(kinds)]`` (campuses with the same agents)."""

    name: str
    kinds: tuple[str, ...]
    ugv_reward_factor: float | None = None
    """f of the UGV reward on every layout; None: each kind's own. One f for all kinds keeps
    the UGVs' return on one scale where the kinds imitate campuses of different f."""


BUILTIN: dict[str, CampusSpec | RingSpec | MixSpec] = {
    "kaist-like": CampusSpec(
        name="kaist-like",
        width=1433.0,
        height=1540.0,
        parts=(_Part(60, 60, 1373, 1480, 6, 6, 85),),
        links=(),
        road_km=8.5,
        loops=6,
        num_sensors=138,
        hills=((1300.0, 1400.0, 110.0), (1320.0, 140.0, 90.0), (130.0, 1420.0, 80.0)),
        lakes=((455.0, 490.0, 55.0),),
        ugv_reward_factor=3.0,
    ),
    "ucla-like": CampusSpec(
        name="ucla-like",
        width=1737.0,
        height=1675.0,
        parts=(
            _Part(50, 50, 730, 1625, 4, 7, 100),
            _Part(1030, 50, 1687, 1625, 4, 6, 60),
        ),
        links=(560.0, 1180.0),
        road_km=12.0,
        loops=10,
        num_sensors=236,
        hills=((880.0, 870.0, 120.0),),
        lakes=(),
        ugv_reward_factor=0.75,
        extra_buildings=((760.0, 1220.0, 1000.0, 1500.0),),
    ),
}
BUILTIN["kaist-like-bands"] = CampusSpec(
    **{**BUILTIN["kaist-like"].__dict__, "name": "kaist-like-bands", "edge_bands": 3,
       "layout_of": "kaist-like"})
BUILTIN.update(RING)  # the ring-road campuses (garl_warp/maps/ring.py)
BUILTIN["kaist-mix"] = MixSpec("kaist-mix", ("kaist-like", "kaist-ring"))
# Both procedural campuses in turn, with KAIST's f on every layout (the transfer target's).
BUILTIN["campus-mix"] = MixSpec("campus-mix", ("kaist-like", "ucla-like"),
                                ugv_reward_factor=BUILTIN["kaist-like"].ugv_reward_factor)
_EXTRA_COUNT = {"kaist-like": 0, "ucla-like": 3}  # per layout (``layout_of or name``)


def _connected(segments: list[tuple[int, int]]) -> bool:
    """Whether the segments (pairs of node ids) form one connected net."""
    nbrs: dict[int, list[int]] = {}
    for a, b in segments:
        nbrs.setdefault(a, []).append(b)
        nbrs.setdefault(b, []).append(a)
    first = next(iter(nbrs))
    seen, todo = {first}, [first]
    while todo:
        for n in nbrs[todo.pop()]:
            if n not in seen:
                seen.add(n)
                todo.append(n)
    return len(seen) == len(nbrs)


def _prune(
    rng: np.random.Generator, segments: list[tuple[int, int]], lengths: list[float],
    start: set[int], fixed: int, budget: float, loops: int, cells: list[tuple[int, ...]],
) -> list[int]:
    """Drop segments of ``start`` in seeded random order, until the kept length is at most
    ``budget``, while the net stays connected, keeps at least ``loops`` independent cycles
    (once it has only that many, just dead-end segments go), every grid cell (the indices
    of its sides in ``cells``) keeps a street on one side, so no large area is left without
    roads, and the ends of the first ``fixed`` segments (never dropped) keep a street
    beside them, so these stay through roads.

    Returns the indices of the kept segments, in their original order.
    """
    kept = set(start)
    total = float(sum(lengths[i] for i in kept))
    cells_of: dict[int, list[tuple[int, ...]]] = {}
    for c in cells:
        for i in c:
            cells_of.setdefault(i, []).append(c)
    anchors = {n for i in range(fixed) for n in segments[i]}
    changed = True
    while changed and total > budget:
        changed = False
        for k in rng.permutation(sorted(kept - set(range(fixed)))):
            if total <= budget:
                break
            trial = kept - {int(k)}
            if not all(trial.intersection(c) for c in cells_of.get(int(k), [])):
                continue
            ends = [n for i in trial for n in segments[i]]
            if any(ends.count(n) < 2 for n in anchors.intersection(segments[k])):
                continue
            cycles = len(trial) - len(set(ends)) + 1
            if cycles >= loops and _connected([segments[i] for i in sorted(trial)]):
                kept, total, changed = trial, total - lengths[k], True
    return sorted(kept)


def _street_bands(
    p: np.ndarray, q: np.ndarray, part: _Part, setback: float, depth: float,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Boxes on both sides of the straight street p -> q (axis-aligned within the jitter) in
    which buildings may stand: ``setback`` off the street and its ends, ``depth`` deep,
    inside the district."""
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    axis = 0 if hi[0] - lo[0] > hi[1] - lo[1] else 1  # the street runs along this axis
    other = 1 - axis
    bands = []
    for side in (-1.0, 1.0):
        a, b = lo.copy(), hi.copy()
        a[axis] += setback
        b[axis] -= setback
        edge = (hi[other] + setback) if side > 0 else (lo[other] - setback - depth)
        a[other], b[other] = edge, edge + depth
        a = np.maximum(a, [part.x0, part.y0])
        b = np.minimum(b, [part.x1, part.y1])
        if (b - a >= 25.0).all():
            bands.append((a, b))
    return bands


def _edge_bands(rng: np.random.Generator, part: _Part, count: int, first: int
                ) -> list[Obstacle]:
    """``count`` boundary bands, each a strip 2 x ``BAND_HALF_WIDTH`` wide along one of the
    district's outer edges (seeded choice), over the border road that may run there."""
    h, pad = BAND_HALF_WIDTH, 30.0
    edges = {  # x0, y0, x1, y1 of the strip
        "west": (part.x0 - h, part.y0 - pad, part.x0 + h, part.y1 + pad),
        "east": (part.x1 - h, part.y0 - pad, part.x1 + h, part.y1 + pad),
        "south": (part.x0 - pad, part.y0 - h, part.x1 + pad, part.y0 + h),
        "north": (part.x0 - pad, part.y1 - h, part.x1 + pad, part.y1 + h),
    }
    names = sorted(rng.choice(list(edges), size=count, replace=False))
    return [Obstacle("boundary", np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]),
                     f"B{first + k}") for k, (x0, y0, x1, y1) in enumerate(edges[n] for n in names)]


def builtin_map(name: str, options: MapOptions, seed: int = 0) -> Map:
    """Generate the built-in campus ``name`` (see :data:`BUILTIN`)."""
    if name not in BUILTIN:
        raise MapError(f"unknown built-in map {name!r}; choose from {sorted(BUILTIN)}")
    spec = BUILTIN[name]
    if isinstance(spec, MixSpec):
        n = len(spec.kinds)
        layout = builtin_map(spec.kinds[seed % n], options, seed // n)
        return dataclasses.replace(layout, name=name, ugv_reward_factor=(
            layout.ugv_reward_factor if spec.ugv_reward_factor is None
            else spec.ugv_reward_factor))
    if isinstance(spec, RingSpec):
        return ring_map(spec, options, seed)
    layout = spec.layout_of or name
    rng = np.random.default_rng([seed, sum(map(ord, layout))])
    obstacles: list[Obstacle] = []
    taken: list[tuple[np.ndarray, np.ndarray]] = []
    setback, amp = 18.0, BEND
    for hx, hy, hr in spec.hills:
        ring = blob(rng, hx, hy, hr)
        obstacles.append(Obstacle("mountain", ring, f"M{len(obstacles)}"))
        taken.append((ring.min(axis=0), ring.max(axis=0)))
    for lx, ly, lr in spec.lakes:
        ring = blob(rng, lx, ly, lr)
        obstacles.append(Obstacle("lake", ring, "L0"))
        taken.append((ring.min(axis=0), ring.max(axis=0)))
    # Street crossings of every district, as one node list; segments join neighbours.
    nodes: list[np.ndarray] = []
    grids: list[np.ndarray] = []  # per part, (nx, ny) node ids
    streets: list[tuple[int, int]] = []
    street_part: list[int] = []
    street_id: dict[tuple[int, int], int] = {}
    for k, part in enumerate(spec.parts):
        xs = np.linspace(part.x0, part.x1, part.nx)
        ys = np.linspace(part.y0, part.y1, part.ny)
        xs[1:-1] += rng.uniform(-25, 25, part.nx - 2)
        ys[1:-1] += rng.uniform(-25, 25, part.ny - 2)
        grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)
        grid[1:-1, 1:-1] += rng.uniform(-amp, amp, size=(part.nx - 2, part.ny - 2, 2))
        ids = len(nodes) + np.arange(part.nx * part.ny).reshape(part.nx, part.ny)
        nodes.extend(grid.reshape(-1, 2))
        grids.append(ids)
        for i in range(part.nx):
            for j in range(part.ny):
                for a, b in ((i + 1, j), (i, j + 1)):
                    if a < part.nx and b < part.ny:
                        street_id[int(ids[i, j]), int(ids[a, b])] = len(streets)
                        streets.append((int(ids[i, j]), int(ids[a, b])))
                        street_part.append(k)
    node_xy = np.array(nodes)
    links = []
    for y in spec.links:
        west, east = grids[0][-1], grids[1][0]
        links.append((int(west[np.argmin(np.abs(node_xy[west, 1] - y))]),
                      int(east[np.argmin(np.abs(node_xy[east, 1] - y))])))
    segments = links + streets
    cells = [
        tuple(len(links) + street_id[int(g[a]), int(g[b])] for a, b in (
            ((i, j), (i + 1, j)), ((i, j + 1), (i + 1, j + 1)), ((i, j), (i, j + 1)),
            ((i + 1, j), (i + 1, j + 1))))
        for g in grids for i in range(g.shape[0] - 1) for j in range(g.shape[1] - 1)
    ]
    # Each segment is its own road with a gentle bend; crossings are shared vertices of the
    # segments meeting there, so the stop graph is connected wherever the segments are.
    polylines = [bent_road(rng, node_xy[[a, b]], amp) for a, b in segments]
    lengths = [polyline_length(r) for r in polylines]
    # No street runs through a hill or a lake.
    open_ground = {k for k, r in enumerate(polylines) if k < len(links) or not any(
        point_in_polygon(interpolate_polyline(r, np.linspace(0, lengths[k], 64)), o.ring).any()
        for o in obstacles)}
    kept = _prune(rng, segments, lengths, open_ground, len(links), spec.road_km * 1000.0,
                  spec.loops, cells)
    roads = [polylines[k] for k in kept]
    for k, part in enumerate(spec.parts):
        cell = min((part.x1 - part.x0) / (part.nx - 1), (part.y1 - part.y0) / (part.ny - 1))
        depth = min(110.0, cell / 2 - 1.5 * setback)
        blocks = [band for i in kept if i >= len(links) and street_part[i - len(links)] == k
                  for band in _street_bands(*node_xy[list(segments[i])], part, setback, depth)]
        order = rng.permutation(len(blocks))
        blocks = [blocks[j] for j in order]
        for ring in place_buildings(rng, blocks, part.buildings, taken):
            obstacles.append(Obstacle("building", ring, f"b{len(obstacles)}"))
    for area in spec.extra_buildings:
        blocks = [(np.array(area[:2]), np.array(area[2:]))]
        for ring in place_buildings(rng, blocks, _EXTRA_COUNT[layout], taken):
            obstacles.append(Obstacle("building", ring, f"b{len(obstacles)}"))
    if spec.edge_bands:
        # Drawn after the whole layout, so a banded campus has the layout of its base.
        obstacles.extend(_edge_bands(rng, spec.parts[0], spec.edge_bands, len(obstacles)))
    opts = options
    if opts.num_sensors is None:
        opts = MapOptions(**{**options.__dict__, "num_sensors": spec.num_sensors})
    return assemble_map(
        name, obstacles, roads, None, opts, bounds=(0.0, 0.0, spec.width, spec.height),
        ugv_reward_factor=spec.ugv_reward_factor,
    )
