"""Road-net reductions applied before the stop graph is built (``MapOptions``, all off by
default).

Real OSM extracts hold every drivable way: campus service roads, parking aisles, the
streets beyond the campus. The authors' road nets are a simplified spine (KAIST: 9 km,
no dead end, six loops: the ring road and a few through roads). These steps reduce a real
net the same way, in this order:

1. :func:`campus_roads`: keep the roads inside the outline that the map's ``boundary``
   obstacles enclose (and on them).
2. :func:`join_edge_cuts`: where a road leaves the workzone and the same part of the net
   outside comes back in on the same side, join the two points along the edge.
3. (the roads are clipped to the workzone by the caller)
4. :func:`reduce_road_net`: keep the largest connected part, optionally drop dead ends
   and thin the net to a length budget, dropping first the roads that the trips between
   the sensors need least and never the ring road along the boundary obstacles.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .geometry import clip_polyline, point_in_polygon, polyline_length
from .graph import _chains, _connect_gaps, _road_nodes

CAMPUS_CELL = 5.0
"""Raster cell of :func:`campus_roads`, metres: fine enough for roads 10 m apart."""
CAMPUS_GAP_CELLS = 1
"""Cells by which the boundary raster is grown before its inside is found, so that two
boundary polygons drawn a few metres apart (as data sets join them) still close the
outline (gaps up to about twice this many cells)."""
RING_DISTANCE = 10.0
"""A road within this many metres of a boundary obstacle runs along it (the ring road
beside a campus's outline), metres."""


def campus_mask(boundaries: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, float]:
    """Raster of the campus: the boundary polygons and the area they enclose.

    Returns the mask (nx, ny) bool, the lower-left corner (2,) of cell (0, 0) and the cell
    size. Raises ``ValueError`` when the boundaries enclose no area.
    """
    pts = np.concatenate(boundaries)
    cell = CAMPUS_CELL
    lo = pts.min(axis=0) - 3 * cell
    n = np.ceil((pts.max(axis=0) + 3 * cell - lo) / cell).astype(int)
    xs = lo[0] + (np.arange(n[0]) + 0.5) * cell
    ys = lo[1] + (np.arange(n[1]) + 0.5) * cell
    centres = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
    band = np.zeros(len(centres), dtype=bool)
    for ring in boundaries:
        box = ((centres >= ring.min(axis=0)) & (centres <= ring.max(axis=0))).all(axis=1)
        band[box] |= point_in_polygon(centres[box], ring)
    band = band.reshape(n)
    closed = ndimage.binary_dilation(band, iterations=CAMPUS_GAP_CELLS)
    labels, _ = ndimage.label(~closed)
    # The raster's rim lies outside every boundary: what its parts reach is off campus.
    rim = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    enclosed = (labels > 0) & ~np.isin(labels, rim)
    if not enclosed.any():
        raise ValueError("the boundary obstacles enclose no area (their outline is open)")
    # A ring road runs beside the outline, on either side of it.
    beside = ndimage.binary_dilation(band, iterations=int(np.ceil(RING_DISTANCE / cell)))
    return closed | beside | enclosed, lo, cell


def campus_roads(roads: list[np.ndarray], boundaries: list[np.ndarray]) -> list[np.ndarray]:
    """The parts of ``roads`` on campus: inside the outline the ``boundaries`` enclose, on
    it, or within :data:`RING_DISTANCE` of it (the ring road beside the outline).

    A road is cut where it leaves that area (to within a raster cell, 5 m).
    Shapes: roads, boundaries lists of (N_i, 2) metres -> list of (K_j, 2).
    """
    mask, lo, cell = campus_mask(boundaries)
    out: list[np.ndarray] = []
    for line in roads:
        dense = _densify(np.asarray(line, dtype=np.float64), cell / 2)
        ij = np.floor((dense - lo) / cell).astype(int)
        ok = ((ij >= 0) & (ij < mask.shape)).all(axis=1)
        keep = np.zeros(len(dense), dtype=bool)
        keep[ok] = mask[ij[ok, 0], ij[ok, 1]]
        if keep.all():
            out.append(np.asarray(line, dtype=np.float64))
            continue
        for run in np.split(np.arange(len(dense)), np.flatnonzero(np.diff(keep.astype(int))) + 1):
            if keep[run[0]] and len(run) >= 2:
                out.append(dense[run])
    return out


def _densify(line: np.ndarray, step: float) -> np.ndarray:
    """``line`` with points added so that no segment is longer than ``step``."""
    pts = [line[:1]]
    for p, q in zip(line[:-1], line[1:], strict=True):
        k = max(1, int(np.ceil(np.linalg.norm(q - p) / step)))
        pts.append(p + (q - p) * (np.arange(1, k + 1) / k)[:, None])
    return np.concatenate(pts)


def join_edge_cuts(roads: list[np.ndarray], width: float, height: float,
                   snap: float = 0.5) -> list[np.ndarray]:
    """Straight roads along the workzone edge that stand in for the parts of the net outside.

    Every point where a road crosses the edge of [0, width] x [0, height] is a cut; cuts on
    one side whose outside road parts are connected (outside the workzone) are joined in
    order along that side, so a ring road that bulges out of the workzone stays a ring.

    Returns the joining segments (the roads themselves are not changed).
    Shapes: roads list of (N_i, 2) -> list of (2, 2).
    """
    parent: dict[tuple[int, int], tuple[int, int]] = {}

    def find(k: tuple[int, int]) -> tuple[int, int]:
        parent.setdefault(k, k)
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    def key(p: np.ndarray) -> tuple[int, int]:
        return int(round(p[0] / snap)), int(round(p[1] / snap))

    def inside(p: np.ndarray) -> bool:
        return bool(0.0 <= p[0] <= width and 0.0 <= p[1] <= height)

    cuts: list[tuple[np.ndarray, tuple[int, int]]] = []  # (point on the edge, outside end)
    for line in roads:
        line = np.asarray(line, dtype=np.float64)
        for p, q in zip(line[:-1], line[1:], strict=True):
            pin, qin = inside(p), inside(q)
            if not pin and not qin:
                parent[find(key(p))] = find(key(q))
            if pin and qin:
                continue
            piece = clip_polyline(np.stack([p, q]), width, height)
            if not piece:
                continue
            a, b = piece[0][0], piece[0][-1]
            if not pin:
                cuts.append((a, key(p)))
            if not qin:
                cuts.append((b, key(q)))
    groups: dict[tuple, list[np.ndarray]] = {}
    for point, outside in cuts:
        side = _side(point, width, height)
        groups.setdefault((find(outside), side), []).append(_on_side(point, side, width, height))
    links: list[np.ndarray] = []
    for (_, side), points in groups.items():
        along = 1 if side in ("W", "E") else 0
        points.sort(key=lambda p: p[along])
        for a, b in zip(points[:-1], points[1:], strict=True):
            if abs(b[along] - a[along]) > snap:
                links.append(np.stack([a, b]))
    return links


def _side(p: np.ndarray, width: float, height: float) -> str:
    """The side of the workzone a point on its edge lies on (the nearest one)."""
    d = {"W": abs(p[0]), "E": abs(width - p[0]), "S": abs(p[1]), "N": abs(height - p[1])}
    return min(d, key=d.get)


def _on_side(p: np.ndarray, side: str, width: float, height: float) -> np.ndarray:
    """``p`` moved exactly onto ``side`` (clipping leaves it a rounding error off, which
    would make a road along the edge fall outside the workzone)."""
    p = p.copy()
    if side in ("W", "E"):
        p[0] = 0.0 if side == "W" else width
    else:
        p[1] = 0.0 if side == "S" else height
    return p


def reduce_road_net(roads: list[np.ndarray], drop_dead_ends: bool = False,
                    road_budget: float | None = None, connect_gaps: float = 0.0,
                    targets: np.ndarray | None = None, keep_on: list[np.ndarray] = (),
                    snap: float = 0.5) -> list[np.ndarray]:
    """The largest connected part of a road net, optionally without dead ends and thinned.

    Args:
        roads: road centre-lines in metres, each (N_i, 2).
        drop_dead_ends: drop dead-end roads, repeatedly, until every road lies on a loop.
        road_budget: thin the net to at most this many metres: drop, one at a time, the
            road between two junctions whose loss lengthens the trips between the
            ``targets`` least (:func:`_trips`), never one whose loss would disconnect the
            net nor one running along ``keep_on``.
        connect_gaps: join separate parts first, as :func:`~.graph.build_stop_graph` does.
        targets: (T, 2) the places whose trips count (the map's sensors); None or empty:
            the junctions.
        keep_on: polygons (the boundary obstacles) along which a road is never dropped:
            the ring road of a campus.
        snap: vertices closer than this are one road node (metres).

    Returns the kept net as polylines, one per road between two junctions.
    Shapes: -> list of (K_j, 2).
    """
    node_pos, node_ids = _road_nodes(roads, snap)
    links: set[tuple[int, int]] = set()
    for idx in node_ids:
        for a, b in zip(idx[:-1], idx[1:], strict=True):
            if a != b:
                links.add((min(a, b), max(a, b)))
    if not links:
        return []
    if connect_gaps > 0:
        _connect_gaps(node_pos, links, connect_gaps)
    n = len(node_pos)
    links = _largest_part(n, links)
    if drop_dead_ends:
        links = _without_dead_ends(n, links)
    if road_budget is not None:
        links = _thin(node_pos, links, road_budget, drop_dead_ends, targets, keep_on)
    if not links:
        return []
    _, chains = _chains(n, links)
    return [node_pos[c] for c in chains]


def _largest_part(n: int, links: set[tuple[int, int]]) -> set[tuple[int, int]]:
    k = np.array(sorted(links), dtype=np.int64)
    _, labels = connected_components(coo_matrix((np.ones(len(k)), (k[:, 0], k[:, 1])),
                                                shape=(n, n)), directed=False)
    biggest = np.argmax(np.bincount(labels[k[:, 0]]))
    return {(int(a), int(b)) for a, b in k if labels[a] == biggest}


def _without_dead_ends(n: int, links: set[tuple[int, int]]) -> set[tuple[int, int]]:
    """Drop every road chain that ends in a dead end, until none is left."""
    links = set(links)
    while links:
        degree = np.bincount(np.array(sorted(links)).ravel(), minlength=n)
        _, chains = _chains(n, links)
        dead = [c for c in chains if c[0] != c[-1] and min(degree[c[0]], degree[c[-1]]) == 1]
        if not dead:
            break
        for c in dead:
            links.difference_update((min(a, b), max(a, b)) for a, b in zip(c[:-1], c[1:],
                                                                             strict=True))
    return links


def _near(node_pos: np.ndarray, chains: list[list[int]], targets: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each target to each chain and the arc position (from the chain's first
    node) of the nearest point. Shapes: targets (T, 2) -> (T, K), (T, K)."""
    d = np.empty((len(targets), len(chains)))
    s = np.empty_like(d)
    for k, c in enumerate(chains):
        pts = _densify(node_pos[c], 10.0)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        dist = np.linalg.norm(targets[:, None] - pts[None], axis=-1)
        i = dist.argmin(axis=1)
        d[:, k], s[:, k] = dist[np.arange(len(targets)), i], arc[i]
    return d, s


def _trips(e: np.ndarray, lengths: np.ndarray, active: np.ndarray, J: int, d: np.ndarray,
           s: np.ndarray) -> float:
    """The summed length of the trips between every pair of places over the ``active``
    chains (``inf`` when the junctions they join are not all connected).

    A trip walks straight from a place to its nearest chain, drives along it to one of its
    ends, on along the shortest road path, and in from the other place's chain the same way
    (or only along the chain when both share it). Shapes: e (K, 2) junction ids, lengths,
    active (K,); d, s (T, K) from :func:`_near`.
    """
    k = np.flatnonzero(active)
    loop = e[k, 0] == e[k, 1]
    # Dense junction graph (inf: no road); of parallel chains the shortest counts.
    w = np.full((J, J), np.inf)
    np.minimum.at(w, (e[k[~loop], 0], e[k[~loop], 1]), lengths[k[~loop]])
    D = np.minimum(w, w.T)
    np.fill_diagonal(D, 0.0)
    for m in range(J):  # Floyd-Warshall: a few dozen junctions, cheaper than scipy's checks
        np.minimum(D, D[:, m, None] + D[None, m, :], out=D)
    live = np.unique(e[k])
    if not np.isfinite(D[np.ix_(live, live)]).all():
        return np.inf
    T = len(d)
    c = k[d[:, k].argmin(axis=1)]  # each place's nearest active chain
    rows = np.arange(T)
    j = e[c]  # (T, 2) the ends of that chain
    cost = np.stack([d[rows, c] + s[rows, c], d[rows, c] + lengths[c] - s[rows, c]], axis=1)
    trip = np.full((T, T), np.inf)
    for x in range(2):
        for y in range(2):
            trip = np.minimum(trip, cost[:, x, None] + D[j[:, x, None], j[None, :, y]]
                              + cost[None, :, y])
    same = c[:, None] == c[None, :]
    along = d[rows, c][:, None] + np.abs(s[rows, c][:, None] - s[rows, c][None, :]) + \
        d[rows, c][None, :]
    trip = np.where(same, np.minimum(trip, along), trip)
    return float(np.triu(trip, 1).sum())


def _near_polygons(points: np.ndarray, polygons: list[np.ndarray]) -> np.ndarray:
    """Whether each point lies inside the ``polygons`` or within :data:`RING_DISTANCE` of
    their outlines. Shapes: points (N, 2) -> (N,) bool."""
    near = np.zeros(len(points), dtype=bool)
    for ring in polygons:
        a, b = ring, np.roll(ring, -1, axis=0)
        ab = b - a
        t = np.clip(((points[:, None] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12),
                    0, 1)
        gap = np.linalg.norm(points[:, None] - (a + t[..., None] * ab), axis=-1).min(axis=1)
        near |= (gap <= RING_DISTANCE) | point_in_polygon(points, ring)
    return near


def _share(node_pos: np.ndarray, chain: list[int], link_value: dict) -> float:
    """The length-weighted mean of a per-link value along a chain."""
    a, b = np.array(chain[:-1]), np.array(chain[1:])
    w = np.linalg.norm(node_pos[b] - node_pos[a], axis=1)
    v = np.array([link_value[(min(x, y), max(x, y))] for x, y in zip(a, b, strict=True)])
    return float((w * v).sum() / max(w.sum(), 1e-12))


def _cascade(e: np.ndarray, active: np.ndarray) -> np.ndarray:
    """``active`` without the chains that end in a dead end, repeatedly (what
    :func:`_without_dead_ends` drops). Shapes: e (K, 2) junction ids, active (K,) bool."""
    active = active.copy()
    while True:
        degree = np.bincount(e[active].ravel(), minlength=int(e.max()) + 1)
        dead = active & (e[:, 0] != e[:, 1]) & (degree[e].min(axis=1) == 1)
        if not dead.any():
            return active
        active &= ~dead


def _thin(node_pos: np.ndarray, links: set[tuple[int, int]], budget: float,
          drop_dead_ends: bool, targets: np.ndarray | None = None,
          keep_on: list[np.ndarray] = ()) -> set[tuple[int, int]]:
    """Drop chains until the net is at most ``budget`` metres long, each time the one whose
    loss lengthens the trips between places (:func:`_trips`) least (with
    ``drop_dead_ends``, a chain goes together with the dead ends its loss leaves). Chains
    that run along ``keep_on`` for at least half their length stay."""
    n = len(node_pos)
    links = set(links)
    # Each road link's share of length along the boundary (links are short: their ends
    # and middle tell).
    lk = np.array(sorted(links), dtype=np.int64)
    p, q = node_pos[lk[:, 0]], node_pos[lk[:, 1]]
    on = np.zeros(len(lk)) if not len(keep_on) else np.mean(
        [_near_polygons(x, keep_on) for x in (p, (p + q) / 2, q)], axis=0)
    link_on = {(int(a), int(b)): float(v) for (a, b), v in zip(lk, on, strict=True)}
    while links:
        _, chains = _chains(n, links)
        lengths = np.array([polyline_length(node_pos[c]) for c in chains])
        if lengths.sum() <= budget or len(chains) < 2:
            break
        ends = np.array([(c[0], c[-1]) for c in chains], dtype=np.int64)
        ids, inv = np.unique(ends, return_inverse=True)
        e = inv.reshape(-1, 2)
        places = targets if targets is not None and len(targets) else node_pos[ids]
        d, s = _near(node_pos, chains, places)
        everything = np.ones(len(chains), dtype=bool)
        now = _trips(e, lengths, everything, len(ids), d, s)
        kept = np.array([_share(node_pos, c, link_on) >= 0.5 for c in chains])
        best, best_score = None, np.inf
        for k in np.flatnonzero(~kept):
            active = everything.copy()
            active[k] = False
            if drop_dead_ends:
                active = _cascade(e, active)
            if not active.any() or (kept & ~active).any():
                continue
            score = _trips(e, lengths, active, len(ids), d, s) - now
            if score < best_score:
                best, best_score = active, score
        if best is None:
            break  # every chain left is needed to keep the net in one piece
        for k in np.flatnonzero(~best):
            c = chains[k]
            links.difference_update((min(a, b), max(a, b)) for a, b in zip(c[:-1], c[1:],
                                                                             strict=True))
    return links
