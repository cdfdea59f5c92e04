"""Plane geometry used by the map builders: projection, polylines, polygons.

Everything here is NumPy on the host; it runs once per map. Coordinates are metres in a
local frame whose origin is the workzone's lower-left corner.
"""

from __future__ import annotations

import numpy as np

EARTH_RADIUS_M = 6_371_008.8  # mean Earth radius (IUGG)


def project_lonlat(lonlat: np.ndarray, origin: tuple[float, float]) -> np.ndarray:
    """Project lon/lat degrees to local metres around ``origin`` (equirectangular).

    Over a campus (a few km) the error of this projection is far below a metre.

    Shapes:
        lonlat: (N, 2) as (lon, lat) in degrees -> (N, 2) as (x east, y north) in metres.
    """
    lonlat = np.asarray(lonlat, dtype=np.float64).reshape(-1, 2)
    lon0, lat0 = origin
    k = np.pi / 180.0 * EARTH_RADIUS_M
    x = (lonlat[:, 0] - lon0) * k * np.cos(np.radians(lat0))
    y = (lonlat[:, 1] - lat0) * k
    return np.stack([x, y], axis=1)


def polyline_length(line: np.ndarray) -> float:
    """Length of a polyline. Shapes: line (N, 2)."""
    return float(np.linalg.norm(np.diff(line, axis=0), axis=1).sum())


def interpolate_polyline(line: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points at arc lengths ``s`` along ``line``. Shapes: line (N, 2), s (K,) -> (K, 2)."""
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.clip(np.asarray(s, dtype=np.float64), 0.0, cum[-1])
    x = np.interp(s, cum, line[:, 0])
    y = np.interp(s, cum, line[:, 1])
    return np.stack([x, y], axis=1)


def resample_arclengths(length: float, spacing: float) -> np.ndarray:
    """Arc lengths of evenly spaced points from 0 to ``length``, both ends included, with
    gaps as close to ``spacing`` as an even split allows: ``round(length / spacing)``
    gaps, at least one. Shapes: -> (K,) with K >= 2."""
    if spacing <= 0:
        raise ValueError(f"stop_spacing must be > 0, got {spacing}")
    n = max(1, int(np.floor(length / spacing + 0.5)))
    return np.linspace(0.0, length, n + 1)


def point_in_polygon(points: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Even-odd test of points against one polygon ring.

    Shapes:
        points: (N, 2); ring: (M, 2), closed or open -> (N,) bool.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    a = ring
    b = np.roll(ring, -1, axis=0)
    px, py = pts[:, 0:1], pts[:, 1:2]
    ay, by = a[None, :, 1], b[None, :, 1]
    ax, bx = a[None, :, 0], b[None, :, 0]
    straddle = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xcross = ax + (py - ay) * (bx - ax) / (by - ay)
    hits = straddle & (px < xcross)
    return (hits.sum(axis=1) % 2) == 1


def segments_intersect(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether segment p->q touches or crosses segment a->b (orientation test).

    Shapes: all (..., 2), broadcast together -> (...,) bool.
    """

    def cross(o, u, v):
        return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (
            v[..., 0] - o[..., 0]
        )

    d1 = cross(a, b, p)
    d2 = cross(a, b, q)
    d3 = cross(p, q, a)
    d4 = cross(p, q, b)
    return (d1 * d2 <= 0) & (d3 * d4 <= 0)


def ring_area(ring: np.ndarray) -> float:
    """Signed shoelace area of a ring (positive when counter-clockwise). Shapes: (M, 2)."""
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def open_ring(ring: np.ndarray) -> np.ndarray:
    """Drop the repeated closing vertex of a ring when present. Shapes: (M, 2) -> (M', 2)."""
    ring = np.asarray(ring, dtype=np.float64)
    if len(ring) > 1 and np.allclose(ring[0], ring[-1]):
        ring = ring[:-1]
    return ring


def clip_polyline(line: np.ndarray, width: float, height: float) -> list[np.ndarray]:
    """Clip a polyline to the box [0, width] x [0, height] (Liang-Barsky per segment).

    Returns the pieces that lie inside, each with at least two points.
    Shapes: line (N, 2) -> list of (K, 2).
    """
    pieces: list[list[np.ndarray]] = []
    current: list[np.ndarray] = []
    for p, q in zip(line[:-1], line[1:], strict=True):
        d = q - p
        t0, t1 = 0.0, 1.0
        inside = True
        for pk, qk in ((-d[0], p[0]), (d[0], width - p[0]), (-d[1], p[1]), (d[1], height - p[1])):
            if pk == 0.0:
                if qk < 0.0:
                    inside = False
                    break
                continue
            t = qk / pk
            if pk < 0.0:
                t0 = max(t0, t)
            else:
                t1 = min(t1, t)
            if t0 > t1:
                inside = False
                break
        if not inside:
            if len(current) >= 2:
                pieces.append(current)
            current = []
            continue
        a, b = p + t0 * d, p + t1 * d
        if current and np.allclose(current[-1], a):
            current.append(b)
        else:
            if len(current) >= 2:
                pieces.append(current)
            current = [a, b]
        if t1 < 1.0:
            pieces.append(current)
            current = []
    if len(current) >= 2:
        pieces.append(current)
    return [np.array(pc) for pc in pieces if polyline_length(np.array(pc)) > 1e-6]
