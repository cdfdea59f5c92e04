"""The static part of a world, flattened into NumPy arrays shared by both backends.

Built once per (map, config); the Warp backend copies these to the device, the NumPy
reference reads them directly, so both see exactly the same float32 numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..maps import Map
from .config import EnvConfig


@dataclass(frozen=True)
class StaticWorld:
    """Arrays of the map in float32/int32 (B stops, E obstacle edges, K polygons, P sensors).

    Attributes:
        width, height: workzone extent (m).
        stop_pos: (B, 2) f32.  next_hop: (B, B) i32.  sp_dist: (B, B) f32 road metres.
        stop_free: (B,) i32, 1 where UAVs can take off (stop outside obstacles).
        start_stop: the stop every UGV starts at.
        edge_a, edge_b: (E, 2) f32 end points of every obstacle edge.
        poly_start: (K + 1,) i32; polygon k owns edges poly_start[k]:poly_start[k+1].
        poly_lo, poly_hi: (K, 2) f32 polygon bounding boxes.
        grid_nx, grid_ny, grid_cell: the collision grid (cells of grid_cell metres).
        cell_start: (grid_nx * grid_ny + 1,) i32; cell c lists cell_edges[cell_start[c]:...].
        cell_edges: (L,) i32 edge ids whose bounding box touches the cell.
        sensor_pos: (P, 2) f32.
        reach_start: (B + 1,) i32; stop b reaches sensors reach_sensor[reach_start[b]:...].
        reach_sensor: (R,) i32.
        raster: (RY, RX) f32, 1 where the centre of an obs_cell cell is inside an obstacle.
    """

    width: float
    height: float
    stop_pos: np.ndarray
    next_hop: np.ndarray
    sp_dist: np.ndarray
    stop_free: np.ndarray
    start_stop: int
    edge_a: np.ndarray
    edge_b: np.ndarray
    poly_start: np.ndarray
    poly_lo: np.ndarray
    poly_hi: np.ndarray
    grid_nx: int
    grid_ny: int
    grid_cell: float
    cell_start: np.ndarray
    cell_edges: np.ndarray
    sensor_pos: np.ndarray
    reach_start: np.ndarray
    reach_sensor: np.ndarray
    raster: np.ndarray

    @property
    def num_stops(self) -> int:
        return int(self.stop_pos.shape[0])

    @property
    def num_sensors(self) -> int:
        return int(self.sensor_pos.shape[0])


def _csr(lists: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    start = np.zeros(len(lists) + 1, dtype=np.int32)
    start[1:] = np.cumsum([len(x) for x in lists])
    flat = np.array([i for x in lists for i in x], dtype=np.int32)
    return start, flat


def build_static(m: Map, cfg: EnvConfig) -> StaticWorld:
    """Flatten ``m`` for the kernels under ``cfg`` (reach radius, crop cell, grid cell)."""
    rings = [o.ring for o in m.obstacles]
    edge_a = np.concatenate([r for r in rings]).astype(np.float32)
    edge_b = np.concatenate([np.roll(r, -1, axis=0) for r in rings]).astype(np.float32)
    poly_start = np.zeros(len(rings) + 1, dtype=np.int32)
    poly_start[1:] = np.cumsum([len(r) for r in rings])
    poly_lo = np.array([r.min(axis=0) for r in rings], dtype=np.float32)
    poly_hi = np.array([r.max(axis=0) for r in rings], dtype=np.float32)

    cell = float(cfg.collision_cell)
    nx = max(1, int(np.ceil(m.width / cell)))
    ny = max(1, int(np.ceil(m.height / cell)))
    cells: list[list[int]] = [[] for _ in range(nx * ny)]
    lo = np.minimum(edge_a, edge_b)
    hi = np.maximum(edge_a, edge_b)
    for e in range(len(edge_a)):
        i0, j0 = np.clip(np.floor(lo[e] / cell).astype(int), 0, [nx - 1, ny - 1])
        i1, j1 = np.clip(np.floor(hi[e] / cell).astype(int), 0, [nx - 1, ny - 1])
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                cells[j * nx + i].append(e)
    cell_start, cell_edges = _csr(cells)

    stop_pos = m.stops.pos.astype(np.float32)
    sensor_pos = m.sensors.astype(np.float32)
    d = np.linalg.norm(stop_pos[:, None, :] - sensor_pos[None, :, :], axis=2)
    reach_start, reach_sensor = _csr([list(np.flatnonzero(row <= cfg.reach_radius)) for row in d])

    rc = float(cfg.obs_cell)
    rx, ry = int(np.ceil(m.width / rc)), int(np.ceil(m.height / rc))
    cx, cy = np.meshgrid((np.arange(rx) + 0.5) * rc, (np.arange(ry) + 0.5) * rc)
    raster = m.inside_obstacle(np.stack([cx.ravel(), cy.ravel()], axis=1)).reshape(ry, rx)

    return StaticWorld(
        width=float(m.width), height=float(m.height), stop_pos=stop_pos,
        next_hop=m.stops.next_hop.astype(np.int32), sp_dist=m.stops.dist.astype(np.float32),
        stop_free=m.stop_free.astype(np.int32), start_stop=int(m.start_stop),
        edge_a=edge_a, edge_b=edge_b, poly_start=poly_start, poly_lo=poly_lo, poly_hi=poly_hi,
        grid_nx=nx, grid_ny=ny, grid_cell=cell, cell_start=cell_start, cell_edges=cell_edges,
        sensor_pos=sensor_pos, reach_start=reach_start, reach_sensor=reach_sensor,
        raster=raster.astype(np.float32),
    )
