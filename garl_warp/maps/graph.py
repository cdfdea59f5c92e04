"""Road centre-lines -> UGV stop graph (stops every ``stop_spacing`` metres along roads).

Steps: merge polyline vertices that coincide into road nodes; cut the road net into chains
between junctions (nodes whose degree is not 2); give junctions joined by a short chain one
common stop; cut each remaining chain by distance along it into equal pieces as close to
``stop_spacing`` as possible (junctions are always stops); keep the largest connected
component; all-pairs shortest paths (road distance) and a next-hop table.
Roads are driven both ways (one-way tags are ignored: UGVs are campus service vehicles).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, shortest_path

from .geometry import interpolate_polyline, polyline_length, resample_arclengths


@dataclass(frozen=True)
class StopGraph:
    """The UGV stop graph; every array is ready to copy to a device.

    Attributes:
        pos: (B, 2) float64 stop positions in metres.
        edges: (E, 2) int32 undirected edges, ``edges[:, 0] < edges[:, 1]``.
        edge_length: (E,) float64 road length of each edge in metres.
        adjacency: (B, B) bool, symmetric, no self loops.
        dist: (B, B) float64 shortest road distance in metres.
        next_hop: (B, B) int32; ``next_hop[i, j]`` is the neighbour of i on a shortest path
            to j (``i`` itself when ``i == j``). Following it from i always reaches j.
        is_junction: (B,) bool, stops that are road junctions or dead ends.
    """

    pos: np.ndarray
    edges: np.ndarray
    edge_length: np.ndarray
    adjacency: np.ndarray
    dist: np.ndarray
    next_hop: np.ndarray
    is_junction: np.ndarray

    @property
    def num_stops(self) -> int:
        return int(self.pos.shape[0])

    @property
    def num_edges(self) -> int:
        return int(self.edges.shape[0])


class RoadGraphError(ValueError):
    """The road net cannot give a usable stop graph."""


def _road_nodes(roads: list[np.ndarray], snap: float) -> tuple[np.ndarray, list[np.ndarray]]:
    """Merge coincident vertices (within ``snap`` metres, by grid rounding) into nodes.

    Returns node positions (N, 2) and, per road, the node index of each vertex.
    """
    key_to_id: dict[tuple[int, int], int] = {}
    pos: list[np.ndarray] = []
    ids: list[np.ndarray] = []
    for line in roads:
        idx = np.empty(len(line), dtype=np.int64)
        for k, p in enumerate(line):
            key = (int(round(p[0] / snap)), int(round(p[1] / snap)))
            if key not in key_to_id:
                key_to_id[key] = len(pos)
                pos.append(np.asarray(p, dtype=np.float64))
            idx[k] = key_to_id[key]
        ids.append(idx)
    return np.array(pos).reshape(-1, 2), ids


def _chains(num_nodes: int, links: set[tuple[int, int]]) -> tuple[np.ndarray, list[list[int]]]:
    """Cut the node graph into chains whose ends are junctions (degree != 2)."""
    nbrs: list[list[int]] = [[] for _ in range(num_nodes)]
    for a, b in links:
        nbrs[a].append(b)
        nbrs[b].append(a)
    degree = np.array([len(n) for n in nbrs])
    junction = (degree != 2) & (degree > 0)
    seen: set[tuple[int, int]] = set()
    chains: list[list[int]] = []

    def walk(start: int, nxt: int) -> list[int]:
        chain = [start, nxt]
        seen.add((min(start, nxt), max(start, nxt)))
        prev, cur = start, nxt
        while not junction[cur]:
            a, b = nbrs[cur]
            step = b if a == prev else a
            e = (min(cur, step), max(cur, step))
            if e in seen:
                break
            seen.add(e)
            chain.append(step)
            prev, cur = cur, step
        return chain

    for j in np.flatnonzero(junction):
        for n in nbrs[j]:
            if (min(j, n), max(j, n)) not in seen:
                chains.append(walk(int(j), n))
    # Closed loops without any junction: make their first node a junction.
    for a, b in sorted(links):
        if (a, b) not in seen:
            junction[a] = True
            chains.append(walk(a, b))
    return junction, chains


def _connect_gaps(node_pos: np.ndarray, links: set[tuple[int, int]], gap: float) -> None:
    """Add straight links joining parts of the road net to the largest part, nearest first,
    while the nearest pair of nodes is at most ``gap`` metres apart (edits ``links``)."""
    from scipy.spatial import cKDTree

    n = len(node_pos)
    while True:
        k = np.array(sorted(links), dtype=np.int64).reshape(-1, 2)
        w = coo_matrix((np.ones(len(k)), (k[:, 0], k[:, 1])), shape=(n, n))
        count, labels = connected_components(w, directed=False)
        used = np.zeros(n, dtype=bool)
        used[k.ravel()] = True
        sizes = np.bincount(labels[used], minlength=count)
        if (sizes > 0).sum() <= 1:
            return
        main = int(np.argmax(sizes))
        in_main = np.flatnonzero(used & (labels == main))
        others = np.flatnonzero(used & (labels != main))
        d, j = cKDTree(node_pos[in_main]).query(node_pos[others])
        best = int(np.argmin(d))
        if d[best] > gap:
            return
        a, b = int(others[best]), int(in_main[j[best]])
        links.add((min(a, b), max(a, b)))


def _merge_junctions(
    node_pos: np.ndarray, degree: np.ndarray, chains: list[list[int]], lengths: np.ndarray,
    merge: float, diameter: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Group junctions joined by chains shorter than ``merge`` into one stop each.

    Short chains are taken shortest first; two groups join only while every member of the
    union stays within ``diameter`` of every other (a long run of close junctions becomes
    several stops, not one). Each group's stop is its member of highest degree, ties broken
    by the distance to the group's centroid.

    Returns, per node, its group's representative node (-1 for nodes not at a chain end),
    and per chain whether it was contracted (True: it lies inside a group and gets no stop).
    """
    rep = -np.ones(len(node_pos), dtype=np.int64)
    for c in chains:
        rep[c[0]] = c[0]
        rep[c[-1]] = c[-1]
    members: dict[int, list[int]] = {int(n): [int(n)] for n in np.flatnonzero(rep >= 0)}
    contracted = np.zeros(len(chains), dtype=bool)
    for k in np.argsort(lengths, kind="stable"):
        if lengths[k] >= merge:
            break
        a, b = rep[chains[k][0]], rep[chains[k][-1]]
        if a == b:
            contracted[k] = True
            continue
        union = members[a] + members[b]
        pts = node_pos[union]
        if np.linalg.norm(pts[:, None] - pts[None], axis=-1).max() > diameter:
            continue
        centroid = pts.mean(axis=0)
        best = min(union, key=lambda n: (-degree[n], float(np.linalg.norm(node_pos[n] - centroid)),
                                          n))
        del members[a], members[b]
        members[best] = union
        rep[union] = best
        contracted[k] = True
    return rep, contracted


def build_stop_graph(
    roads: list[np.ndarray],
    stop_spacing: float,
    snap: float = 0.5,
    min_component_fraction: float = 0.0,
    connect_gaps: float = 0.0,
    junction_merge: float = 0.5,
) -> StopGraph:
    """Build the stop graph of a road net.

    Args:
        roads: road centre-lines in metres, each (N_i, 2) with N_i >= 2.
        stop_spacing: the road distance wanted between neighbouring stops (metres). Each
            road between two junctions is cut into ``round(length / stop_spacing)`` equal
            pieces (at least one), so neighbouring stops are 2/3 to 3/2 of it apart.
        snap: vertices closer than this are merged (metres).
        min_component_fraction: reject the net as disconnected when its largest connected
            part holds a smaller share of the stops.
        connect_gaps: join a separate part of the road net to the main part with a straight
            link when their nearest nodes are at most this far apart (metres; 0: never).
        junction_merge: junctions and dead ends joined by a road shorter than this fraction
            of ``stop_spacing`` share one stop (groups at most ``stop_spacing`` across), so a
            cluster of crossings gives one stop instead of many short links (0: never).

    Raises:
        RoadGraphError: when there are no roads, or the net is too disconnected.
    """
    roads = [np.asarray(r, dtype=np.float64) for r in roads if len(r) >= 2]
    if not roads or sum(polyline_length(r) for r in roads) <= 0.0:
        raise RoadGraphError("the map has no roads")
    node_pos, node_ids = _road_nodes(roads, snap)
    links: set[tuple[int, int]] = set()
    for idx in node_ids:
        for a, b in zip(idx[:-1], idx[1:], strict=True):
            if a != b:
                links.add((min(a, b), max(a, b)))
    if connect_gaps > 0:
        _connect_gaps(node_pos, links, connect_gaps)
    _, chains = _chains(len(node_pos), links)
    degree = np.bincount(np.array(sorted(links), dtype=np.int64).ravel(), minlength=len(node_pos))
    lengths = np.array([polyline_length(node_pos[c]) for c in chains])
    rep, contracted = _merge_junctions(node_pos, degree, chains, lengths,
                                       junction_merge * stop_spacing, stop_spacing)

    stop_pos: list[np.ndarray] = []
    stop_junction: list[bool] = []
    node_stop: dict[int, int] = {}

    def stop_of_node(n: int) -> int:
        if n not in node_stop:
            node_stop[n] = len(stop_pos)
            stop_pos.append(node_pos[n])
            stop_junction.append(True)
        return node_stop[n]

    edge_len: dict[tuple[int, int], float] = {}

    def add_edge(a: int, b: int, length: float) -> None:
        if a == b:
            return
        key = (min(a, b), max(a, b))
        edge_len[key] = min(length, edge_len.get(key, np.inf))

    for chain, short in zip(chains, contracted, strict=True):
        if short:
            continue
        ra, rb = int(rep[chain[0]]), int(rep[chain[-1]])
        # A chain ending at a merged junction is extended straight to the group's stop.
        line = node_pos[[ra] * int(ra != chain[0]) + chain + [rb] * int(rb != chain[-1])]
        length = polyline_length(line)
        s = resample_arclengths(length, stop_spacing)
        if ra == rb and len(s) < 3:
            continue  # a loop too short for a stop of its own (a roundabout) adds no place
        first, last = stop_of_node(ra), stop_of_node(rb)
        ids = [first]
        for p in interpolate_polyline(line, s[1:-1]):
            ids.append(len(stop_pos))
            stop_pos.append(p)
            stop_junction.append(False)
        ids.append(last)
        gaps = np.diff(s)
        for a, b, g in zip(ids[:-1], ids[1:], gaps, strict=True):
            add_edge(a, b, float(g))
    if not edge_len:
        raise RoadGraphError("the road net is shorter than one stop spacing")

    pos = np.array(stop_pos)
    is_junction = np.array(stop_junction)
    keys = np.array(sorted(edge_len), dtype=np.int64).reshape(-1, 2)
    lens = np.array([edge_len[tuple(k)] for k in keys])
    n = len(pos)
    w = coo_matrix((lens, (keys[:, 0], keys[:, 1])), shape=(n, n)).tocsr()
    w = w + w.T
    _, labels = connected_components(w, directed=False)
    sizes = np.bincount(labels)
    biggest = int(np.argmax(sizes))
    if sizes[biggest] < min_component_fraction * n:
        raise RoadGraphError(
            f"the road net is disconnected: its largest part holds {sizes[biggest]} of {n} "
            f"stops ({len(sizes)} parts)"
        )
    keep = np.flatnonzero(labels == biggest)
    remap = -np.ones(n, dtype=np.int64)
    remap[keep] = np.arange(len(keep))
    ek = remap[keys]
    ok = (ek >= 0).all(axis=1)
    ek, lens = ek[ok], lens[ok]
    return finish_graph(pos[keep], ek, lens, is_junction[keep])


def finish_graph(
    pos: np.ndarray, edges: np.ndarray, edge_length: np.ndarray, is_junction: np.ndarray
) -> StopGraph:
    """Shortest paths and next hops of a connected stop graph.

    Shapes: pos (B, 2); edges (E, 2) int; edge_length (E,); is_junction (B,).
    """
    n = len(pos)
    edges = np.sort(np.asarray(edges, dtype=np.int64), axis=1)
    w = coo_matrix((edge_length, (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()
    w = w + w.T
    dist, pred = shortest_path(w, method="D", directed=False, return_predecessors=True)
    if not np.isfinite(dist).all():
        raise RoadGraphError("the stop graph is not connected")
    # pred[j, i] is the node before i on the shortest path j -> i; walking that path
    # backwards from i is a shortest path i -> j, so pred[j, i] is i's next hop toward j.
    next_hop = pred.T.astype(np.int32)
    np.fill_diagonal(next_hop, np.arange(n, dtype=np.int32))
    adjacency = np.zeros((n, n), dtype=bool)
    adjacency[edges[:, 0], edges[:, 1]] = True
    adjacency[edges[:, 1], edges[:, 0]] = True
    return StopGraph(
        pos=np.asarray(pos, dtype=np.float64),
        edges=edges.astype(np.int32),
        edge_length=np.asarray(edge_length, dtype=np.float64),
        adjacency=adjacency,
        dist=dist,
        next_hop=next_hop,
        is_junction=np.asarray(is_junction, dtype=bool),
    )
