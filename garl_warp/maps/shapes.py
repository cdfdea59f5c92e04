"""Shapes the procedural campuses are drawn from: bent roads, hill and lake blobs, building
footprints and their placement. All seeded through the generator passed in."""

from __future__ import annotations

import numpy as np

from .model import MapError

BAND_HALF_WIDTH = 14.0  # m: a boundary band over a road covers the road's +-6 m bend and
# stays off the buildings, which stand 18 m or more from a road
BEND = 6.0  # m: sideways bend of each road piece


def overlaps(lo: np.ndarray, hi: np.ndarray, lows: np.ndarray, highs: np.ndarray, gap: float) -> bool:
    """Whether the box [lo, hi] comes within ``gap`` of any of the boxes [lows[i], highs[i]].
    Shapes: lo, hi (2,); lows, highs (N, 2)."""
    return bool((((lo - gap) < highs) & ((hi + gap) > lows)).all(axis=1).any())


def bent_road(rng: np.random.Generator, nodes: np.ndarray, amp: float) -> np.ndarray:
    """A road through ``nodes`` (its crossings) with a gentle sideways bend between each."""
    pts = [nodes[0]]
    for p, q in zip(nodes[:-1], nodes[1:], strict=True):
        d = (q - p) / max(np.linalg.norm(q - p), 1e-9)
        mid = (p + q) / 2 + rng.uniform(-amp, amp) * np.array([-d[1], d[0]])
        pts.extend([mid, q])
    return np.array(pts)


def blob(rng: np.random.Generator, cx: float, cy: float, r: float, n: int = 14) -> np.ndarray:
    """An irregular outline (a hill, a lake) of ``n`` vertices, 0.7 r to r from (cx, cy)."""
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    rad = r * rng.uniform(0.7, 1.0, n)
    return np.stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)], axis=1)


def building_footprint(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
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


def place_buildings(
    rng: np.random.Generator, blocks: list[tuple[np.ndarray, np.ndarray]], count: int,
    taken: list[tuple[np.ndarray, np.ndarray]],
) -> list[np.ndarray]:
    """``count`` footprints, one per block in turn (a failed try moves on to the next
    block), at least 12 m clear of every box in ``taken`` (which grows with them)."""
    gap = 12.0
    lows = np.array([lo for lo, _ in taken]).reshape(-1, 2)
    highs = np.array([hi for _, hi in taken]).reshape(-1, 2)
    rings: list[np.ndarray] = []
    tries = 0
    while len(rings) < count:
        if tries > 200 * count:
            raise MapError(f"could not place {count} buildings in the built-in campus")
        lo, hi = blocks[tries % len(blocks)]
        tries += 1
        ring = building_footprint(rng, lo, hi)
        if ring is None:
            continue
        box = (ring.min(axis=0), ring.max(axis=0))
        if overlaps(*box, lows, highs, gap):
            continue
        taken.append(box)
        lows, highs = np.vstack([lows, box[0]]), np.vstack([highs, box[1]])
        rings.append(ring)
    return rings
