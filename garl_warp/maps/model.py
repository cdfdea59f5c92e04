"""The map model: workzone, obstacles, roads, sensors and the UGV stop graph."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .geometry import clip_polyline, point_in_polygon, ring_area
from .graph import RoadGraphError, StopGraph, build_stop_graph

OBSTACLE_KINDS = ("building", "mountain", "lake", "boundary")


class MapError(ValueError):
    """A map source is missing, malformed or unusable. The message names the source."""


@dataclass(frozen=True)
class Obstacle:
    """One obstacle polygon (no holes). ``ring`` is (M, 2) metres, open (first != last)."""

    kind: str
    ring: np.ndarray
    name: str = ""


@dataclass(frozen=True)
class MapOptions:
    """How a map source becomes a :class:`Map`.

    Attributes:
        stop_spacing: road distance between neighbouring UGV stops, metres (paper: 100);
            each road between junctions is cut into equal pieces as close to it as possible.
        num_sensors: sensors wanted; when the source has fewer, the rest are placed on
            building outlines (seeded). ``None`` keeps the source's own count.
        sensor_seed: seed of the sensor placement.
        sensor_offset: placed sensors sit this far outside the outline, metres (ours).
        drop_highways: OSM ``highway`` values to leave out (ours: none by default).
        margin: metres added around the obstacles' bounding box to form the workzone.
        min_component_fraction: the largest connected part of the road net must hold at
            least this share of all stops, else the map is rejected as disconnected.
        connect_gaps: join separate parts of the road net to the main part by straight
            links up to this long, metres (0: never; campus OSM data often needs ~250).
        junction_merge: junctions and dead ends joined by a road shorter than this fraction
            of ``stop_spacing`` share one stop (ours: 0.5; 0 keeps one stop per junction).
        start: the UGVs' start is the obstacle-free stop nearest this point (metres, the
            workzone frame); None: nearest the workzone centre (paper §V-A).
        campus_only: keep only the roads inside the outline the map's ``boundary``
            obstacles enclose, and on them: the streets beyond a campus are not its own
            (ours; the authors' road nets stay on campus).
        join_edge_cuts: where a road leaves the workzone and the same part of the net
            outside comes back in on the same side, join the two points by a straight road
            along the edge, so a ring road that bulges out stays a ring (ours; the authors'
            KAIST net closes its ring so).
        drop_dead_ends: drop dead-end roads, repeatedly, until every road lies on a loop
            (the authors' road nets have none).
        road_km: thin the road net to at most this many km: drop, one at a time, the road
            between two junctions whose loss lengthens the trips between the sensors (or,
            without any, the buildings' centres) least, never one that would disconnect
            the net nor one along the ``boundary`` obstacles (the ring road); None keeps
            all (ours; the authors' nets: KAIST 9.0 km, UCLA 12.7 km).
    """

    stop_spacing: float = 100.0
    num_sensors: int | None = None
    sensor_seed: int = 0
    sensor_offset: float = 2.0
    drop_highways: tuple[str, ...] = ()
    margin: float = 20.0
    min_component_fraction: float = 0.5
    connect_gaps: float = 0.0
    junction_merge: float = 0.5
    start: tuple[float, float] | None = None
    campus_only: bool = False
    join_edge_cuts: bool = False
    drop_dead_ends: bool = False
    road_km: float | None = None


@dataclass(frozen=True)
class Map:
    """A campus: workzone [0, width] x [0, height] metres and what lies in it.

    Attributes:
        name: display name.
        width, height: workzone extent in metres (origin at the lower-left corner).
        obstacles: obstacle polygons.
        roads: road centre-lines clipped to the workzone, each (N_i, 2).
        sensors: (P, 2) sensor positions.
        stops: the UGV stop graph.
        start_stop: index of the stop nearest the workzone centre (or
            ``MapOptions.start``) that is not inside an obstacle (all UGVs start there,
            paper §V-A).
        stop_free: (B,) bool, stops not inside any obstacle (UAVs can take off there).
        lonlat_origin: (lon, lat) of the projection centre, when the source was lon/lat.
        ugv_reward_factor: f of the authors' UGV reward on this campus (3 KAIST, 0.75 UCLA),
            from the map's data (a native file's top-level ``"ugv_reward_factor"``, a
            built-in's definition); None when the source gives none (OSM data, folders): the
            env then takes ``EnvConfig.ugv_reward_factor`` or its documented default, 3.
    """

    name: str
    width: float
    height: float
    obstacles: list[Obstacle]
    roads: list[np.ndarray]
    sensors: np.ndarray
    stops: StopGraph
    start_stop: int
    stop_free: np.ndarray
    lonlat_origin: tuple[float, float] | None = None
    ugv_reward_factor: float | None = None
    meta: dict = field(default_factory=dict)

    @property
    def num_sensors(self) -> int:
        return int(self.sensors.shape[0])

    @property
    def num_stops(self) -> int:
        return self.stops.num_stops

    def inside_obstacle(self, points: np.ndarray) -> np.ndarray:
        """Whether each point lies inside any obstacle. Shapes: (N, 2) -> (N,) bool."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        out = np.zeros(len(pts), dtype=bool)
        for ob in self.obstacles:
            lo, hi = ob.ring.min(axis=0), ob.ring.max(axis=0)
            near = np.flatnonzero(((pts >= lo) & (pts <= hi)).all(axis=1))
            if near.size:
                out[near] |= point_in_polygon(pts[near], ob.ring)
        return out

    def summary(self) -> dict:
        """Counts, stop spacing (edge road lengths) and extent, for tables and logs."""
        kinds = {k: sum(o.kind == k for o in self.obstacles) for k in OBSTACLE_KINDS}
        p10, median, p90 = np.percentile(self.stops.edge_length, [10, 50, 90])
        return {
            "name": self.name,
            "width_m": round(self.width, 1),
            "height_m": round(self.height, 1),
            "stops": self.num_stops,
            "edges": self.stops.num_edges,
            "edge_median_m": round(float(median), 1),
            "edge_p10_m": round(float(p10), 1),
            "edge_p90_m": round(float(p90), 1),
            "sensors": self.num_sensors,
            "obstacles": len(self.obstacles),
            **{f"{k}s": v for k, v in kinds.items()},
            "road_km": round(sum(float(np.linalg.norm(np.diff(r, axis=0), axis=1).sum())
                                 for r in self.roads) / 1000.0, 2),
        }

    def sensor_reach(self, radius: float = 60.0) -> dict:
        """How far the sensors lie from the stops (straight lines, in metres): the mean and
        the 90th percentile of each sensor's distance to its nearest stop, and the shares
        of sensors within ``radius`` (default the env's sensing range) and beyond twice it.
        A UAV released at a stop collects a sensor within ``radius`` without flying; one
        beyond twice it costs a longer flight from any stop."""
        d = np.linalg.norm(self.sensors[:, None, :] - self.stops.pos[None, :, :], axis=-1).min(1)
        return {"mean_m": round(float(d.mean()), 1),
                "p90_m": round(float(np.percentile(d, 90)), 1),
                "within": round(float(np.mean(d <= radius)), 3),
                "beyond_twice": round(float(np.mean(d > 2 * radius)), 3),
                "radius_m": float(radius)}


def _outline_point(rng: np.random.Generator, ring: np.ndarray, offset: float, inside):
    """A point drawn uniformly by length on ``ring``, pushed ``offset`` outward; None when
    64 draws all land inside obstacles."""
    a, b = ring, np.roll(ring, -1, axis=0)
    seg = np.linalg.norm(b - a, axis=1)
    ccw = ring_area(ring) > 0
    for _attempt in range(64):
        k = rng.choice(len(seg), p=seg / seg.sum())
        t = rng.uniform(0.0, 1.0)
        d = (b[k] - a[k]) / max(seg[k], 1e-12)
        normal = np.array([d[1], -d[0]]) if ccw else np.array([-d[1], d[0]])
        p = a[k] + t * (b[k] - a[k]) + offset * normal
        if not inside(p[None])[0]:
            return p
    return None


def place_sensors(
    obstacles: list[Obstacle], count: int, seed: int, offset: float, inside
) -> np.ndarray:
    """Seeded sensor positions on building outlines, just outside them.

    Buildings are visited in a shuffled round-robin (so every building gets one before any
    gets two); on each, a point is drawn uniformly by perimeter length and pushed ``offset``
    metres outward along the edge normal. Points that land inside any obstacle are redrawn.

    Args:
        inside: callable (N, 2) -> (N,) bool telling whether points are inside an obstacle.

    Shapes: -> (count, 2).
    """
    buildings = [o for o in obstacles if o.kind == "building"]
    if count > 0 and not buildings:
        raise MapError("cannot place sensors: the map has no buildings")
    rng = np.random.default_rng(seed)
    order = list(rng.permutation(len(buildings)))
    out = np.zeros((count, 2))
    i = k_next = 0
    while i < count:
        if not order:
            raise MapError("cannot place sensors: no building outline has free space around it")
        pick = k_next % len(order)
        ring = buildings[order[pick]].ring
        p = _outline_point(rng, ring, offset, inside)
        if p is None:
            # An outline enclosed by other obstacles (a courtyard building): never use it.
            order.pop(pick)
            continue
        out[i] = p
        i += 1
        k_next = pick + 1
    return out


def _campus_roads(roads: list[np.ndarray], obstacles: list[Obstacle]) -> list[np.ndarray]:
    """``MapOptions.campus_only``: the roads inside the boundary obstacles' outline."""
    from .roads import campus_roads

    boundaries = [o.ring for o in obstacles if o.kind == "boundary"]
    if not boundaries:
        raise MapError("campus_only needs 'boundary' obstacles (the campus outline); the "
                       "map has none")
    try:
        kept = campus_roads(roads, boundaries)
    except ValueError as e:
        raise MapError(f"campus_only: {e}") from None
    if not kept:
        raise MapError("campus_only: no road lies inside the boundary obstacles' outline")
    return kept


def assemble_map(
    name: str,
    obstacles: list[Obstacle],
    roads: list[np.ndarray],
    sensors: np.ndarray | None,
    options: MapOptions,
    bounds: tuple[float, float, float, float] | None = None,
    lonlat_origin: tuple[float, float] | None = None,
    ugv_reward_factor: float | None = None,
) -> Map:
    """Shift everything into the workzone frame, build the stop graph, place sensors.

    Args:
        bounds: (xmin, ymin, xmax, ymax) of the workzone in the source frame; defaults to
            the bounding box of the obstacles (and sensors) grown by ``options.margin``.
        ugv_reward_factor: the campus's UGV reward factor, kept in the map as given.

    Raises:
        MapError: no obstacles, no roads, a disconnected road net, or no free start stop.
    """
    if not obstacles:
        raise MapError("the map has no obstacles")
    sensors = np.zeros((0, 2)) if sensors is None else np.asarray(sensors, float).reshape(-1, 2)
    if bounds is None:
        pts = np.concatenate([o.ring for o in obstacles] + [sensors])
        lo, hi = pts.min(axis=0) - options.margin, pts.max(axis=0) + options.margin
    else:
        lo, hi = np.array(bounds[:2], float), np.array(bounds[2:], float)
    width, height = (hi - lo).tolist()
    if width <= 0 or height <= 0:
        raise MapError(f"the workzone is empty ({width:.1f} x {height:.1f} m)")
    obstacles = [Obstacle(o.kind, o.ring - lo, o.name) for o in obstacles]
    roads = [np.asarray(r, float) - lo for r in roads]
    if options.campus_only:
        roads = _campus_roads(roads, obstacles)
    if options.join_edge_cuts:
        from .roads import join_edge_cuts

        roads = roads + join_edge_cuts(roads, width, height)
    clipped: list[np.ndarray] = []
    for r in roads:
        clipped.extend(clip_polyline(r, width, height))
    if not clipped:
        raise MapError("the map has no roads inside the workzone")
    sensors = sensors - lo
    sensors = sensors[((sensors >= 0) & (sensors <= [width, height])).all(axis=1)]
    connect_gaps = options.connect_gaps
    if options.drop_dead_ends or options.road_km is not None:
        from .roads import reduce_road_net

        clipped = reduce_road_net(
            clipped, options.drop_dead_ends,
            None if options.road_km is None else 1000.0 * options.road_km, connect_gaps,
            targets=sensors if len(sensors) else np.array(
                [o.ring.mean(axis=0) for o in obstacles if o.kind == "building"]).reshape(-1, 2),
            keep_on=[o.ring for o in obstacles if o.kind == "boundary"])
        connect_gaps = 0.0  # joined by the reduction already
        if not clipped:
            raise MapError("no road is left after drop_dead_ends / road_km")
    try:
        stops = build_stop_graph(
            clipped, options.stop_spacing, min_component_fraction=options.min_component_fraction,
            connect_gaps=connect_gaps, junction_merge=options.junction_merge,
        )
    except RoadGraphError as e:
        hint = "" if options.connect_gaps else " (connect_gaps=METRES joins near parts)"
        raise MapError(f"{e}{hint}") from None
    tmp = Map(name, width, height, obstacles, clipped, sensors, stops, 0, np.ones(1, bool))
    wanted = options.num_sensors if options.num_sensors is not None else len(sensors)
    if wanted < len(sensors):
        keep = np.random.default_rng(options.sensor_seed).permutation(len(sensors))[:wanted]
        sensors = sensors[np.sort(keep)]
    elif wanted > len(sensors):
        extra = place_sensors(
            obstacles, wanted - len(sensors), options.sensor_seed, options.sensor_offset,
            tmp.inside_obstacle,
        )
        sensors = np.concatenate([sensors, extra])
    free = ~tmp.inside_obstacle(stops.pos)
    if not free.any():
        raise MapError("every UGV stop lies inside an obstacle: no obstacle-free start")
    centre = np.array([width / 2, height / 2] if options.start is None else options.start, float)
    d = np.linalg.norm(stops.pos - centre, axis=1)
    d[~free] = np.inf
    start = int(np.argmin(d))
    return Map(
        name=name, width=width, height=height, obstacles=obstacles, roads=clipped,
        sensors=sensors, stops=stops, start_stop=start, stop_free=free,
        lonlat_origin=lonlat_origin, ugv_reward_factor=ugv_reward_factor,
    )
