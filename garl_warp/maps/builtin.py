"""Built-in procedural campuses that work offline, shaped by the paper's figures (§V-A).

``kaist-like``: 1540 m (E-W) x 1433 m (N-S), 85 buildings, 138 sensors, a ring road with
an inner grid, hills along two edges and a lake. ``ucla-like``: 1737 m x 1675 m, 163
buildings, 236 sensors, a dense west part and an east part joined by a thin middle strip
with two roads and almost no buildings (so little data there).

Both are seeded: the same name and seed give the same map on every machine.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import Map, MapError, MapOptions, Obstacle, assemble_map


@dataclass(frozen=True)
class _Part:
    """A rectangular district with a road grid and buildings in its blocks."""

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
    num_sensors: int
    hills: tuple[tuple[float, float, float], ...]  # (cx, cy, radius)
    lakes: tuple[tuple[float, float, float], ...]
    extra_buildings: tuple[tuple[float, float, float, float], ...] = ()  # x0, y0, x1, y1 areas


BUILTIN: dict[str, CampusSpec] = {
    "kaist-like": CampusSpec(
        name="kaist-like",
        width=1540.0,
        height=1433.0,
        parts=(_Part(60, 60, 1480, 1373, 6, 6, 85),),
        links=(),
        num_sensors=138,
        hills=((1400.0, 1300.0, 110.0), (140.0, 1320.0, 90.0), (1420.0, 130.0, 80.0)),
        lakes=((420.0, 330.0, 55.0),),
    ),
    "ucla-like": CampusSpec(
        name="ucla-like",
        width=1737.0,
        height=1675.0,
        parts=(
            _Part(50, 50, 730, 1625, 5, 8, 100),
            _Part(1030, 50, 1687, 1625, 5, 7, 60),
        ),
        links=(560.0, 1180.0),
        num_sensors=236,
        hills=((880.0, 870.0, 120.0),),
        lakes=(),
        extra_buildings=((760.0, 1220.0, 1000.0, 1500.0),),
    ),
}
_EXTRA_COUNT = {"kaist-like": 0, "ucla-like": 3}


def _bent_road(rng: np.random.Generator, nodes: np.ndarray, amp: float) -> np.ndarray:
    """A road through ``nodes`` (its crossings) with a gentle sideways bend between each."""
    pts = [nodes[0]]
    for p, q in zip(nodes[:-1], nodes[1:], strict=True):
        d = (q - p) / max(np.linalg.norm(q - p), 1e-9)
        mid = (p + q) / 2 + rng.uniform(-amp, amp) * np.array([-d[1], d[0]])
        pts.extend([mid, q])
    return np.array(pts)


def _blob(rng: np.random.Generator, cx: float, cy: float, r: float, n: int = 14) -> np.ndarray:
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    rad = r * rng.uniform(0.7, 1.0, n)
    return np.stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)], axis=1)


def _building(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """A rectangle or L-shaped footprint inside the box [lo, hi], or None if it cannot fit."""
    size = hi - lo
    if (size < 25).any():
        return None
    w = rng.uniform(20, min(80, size[0]))
    h = rng.uniform(20, min(70, size[1]))
    x = rng.uniform(lo[0], hi[0] - w)
    y = rng.uniform(lo[1], hi[1] - h)
    if rng.random() < 0.35 and w > 35 and h > 35:
        cw, ch = w * rng.uniform(0.3, 0.5), h * rng.uniform(0.3, 0.5)
        return np.array(
            [[x, y], [x + w, y], [x + w, y + h - ch], [x + w - cw, y + h - ch],
             [x + w - cw, y + h], [x, y + h]]
        )
    return np.array([[x, y], [x + w, y], [x + w, y + h], [x, y + h]])


def _overlaps(box: tuple[np.ndarray, np.ndarray], boxes: list[tuple[np.ndarray, np.ndarray]],
              gap: float) -> bool:
    lo, hi = box
    return any(((lo - gap) < h).all() and ((hi + gap) > l).all() for l, h in boxes)


def _place_buildings(
    rng: np.random.Generator, blocks: list[tuple[np.ndarray, np.ndarray]], count: int,
    taken: list[tuple[np.ndarray, np.ndarray]],
) -> list[np.ndarray]:
    rings: list[np.ndarray] = []
    tries = 0
    while len(rings) < count:
        tries += 1
        if tries > 200 * count:
            raise MapError(f"could not place {count} buildings in the built-in campus")
        lo, hi = blocks[len(rings) % len(blocks)] if tries < 50 * count else blocks[
            rng.integers(len(blocks))]
        ring = _building(rng, lo, hi)
        if ring is None:
            continue
        box = (ring.min(axis=0), ring.max(axis=0))
        if _overlaps(box, taken, 12.0):
            continue
        taken.append(box)
        rings.append(ring)
    return rings


def builtin_map(name: str, options: MapOptions, seed: int = 0) -> Map:
    """Generate the built-in campus ``name`` (see :data:`BUILTIN`)."""
    if name not in BUILTIN:
        raise MapError(f"unknown built-in map {name!r}; choose from {sorted(BUILTIN)}")
    spec = BUILTIN[name]
    rng = np.random.default_rng([seed, sum(map(ord, name))])
    roads: list[np.ndarray] = []
    obstacles: list[Obstacle] = []
    taken: list[tuple[np.ndarray, np.ndarray]] = []
    setback, amp = 18.0, 6.0
    for hx, hy, hr in spec.hills:
        ring = _blob(rng, hx, hy, hr)
        obstacles.append(Obstacle("mountain", ring, f"M{len(obstacles)}"))
        taken.append((ring.min(axis=0), ring.max(axis=0)))
    for lx, ly, lr in spec.lakes:
        ring = _blob(rng, lx, ly, lr)
        obstacles.append(Obstacle("lake", ring, "L0"))
        taken.append((ring.min(axis=0), ring.max(axis=0)))
    grids: list[np.ndarray] = []
    for part in spec.parts:
        xs = np.linspace(part.x0, part.x1, part.nx)
        ys = np.linspace(part.y0, part.y1, part.ny)
        xs[1:-1] += rng.uniform(-25, 25, part.nx - 2)
        ys[1:-1] += rng.uniform(-25, 25, part.ny - 2)
        # Crossings are shared vertices of both roads, so the net is connected by construction.
        grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)
        grid[1:-1, 1:-1] += rng.uniform(-amp, amp, size=(part.nx - 2, part.ny - 2, 2))
        grids.append(grid)
        for i in range(part.nx):
            roads.append(_bent_road(rng, grid[i, :], amp))
        for j in range(part.ny):
            roads.append(_bent_road(rng, grid[:, j], amp))
        blocks = [
            (np.array([xs[i] + setback, ys[j] + setback]),
             np.array([xs[i + 1] - setback, ys[j + 1] - setback]))
            for i in range(part.nx - 1) for j in range(part.ny - 1)
        ]
        order = rng.permutation(len(blocks))
        blocks = [blocks[k] for k in order]
        for ring in _place_buildings(rng, blocks, part.buildings, taken):
            obstacles.append(Obstacle("building", ring, f"b{len(obstacles)}"))
    for y in spec.links:
        west, east = grids[0][-1], grids[1][0]
        p = west[np.argmin(np.abs(west[:, 1] - y))]
        q = east[np.argmin(np.abs(east[:, 1] - y))]
        roads.append(np.stack([p, q]))
    for area in spec.extra_buildings:
        blocks = [(np.array(area[:2]), np.array(area[2:]))]
        for ring in _place_buildings(rng, blocks, _EXTRA_COUNT[name], taken):
            obstacles.append(Obstacle("building", ring, f"b{len(obstacles)}"))
    opts = options
    if opts.num_sensors is None:
        opts = MapOptions(**{**options.__dict__, "num_sensors": spec.num_sensors})
    return assemble_map(
        name, obstacles, roads, None, opts, bounds=(0.0, 0.0, spec.width, spec.height)
    )
