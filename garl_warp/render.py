"""Matplotlib pictures: the map with its stop graph, and trajectories (paper Fig. 7 style)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .io import atomic_write
from .maps import Map

_COLOURS = {"building": "#8c8c8c", "mountain": "#7a9a5a", "lake": "#6fa8dc", "boundary": "#c9b27c"}


def _draw_map(ax, m: Map, stops: bool = True) -> None:
    from matplotlib.patches import Polygon

    for o in m.obstacles:
        ax.add_patch(Polygon(o.ring, closed=True, fc=_COLOURS[o.kind], ec="none", alpha=0.8))
    for r in m.roads:
        ax.plot(r[:, 0], r[:, 1], color="#d9d9d9", lw=2.0, zorder=1)
    if stops:
        e = m.stops.edges
        for a, b in e:
            pa, pb = m.stops.pos[a], m.stops.pos[b]
            ax.plot([pa[0], pb[0]], [pa[1], pb[1]], color="#555555", lw=0.6, zorder=2)
        ax.scatter(*m.stops.pos.T, s=6, c="#222222", zorder=3, label="UGV stops")
        ax.scatter(*m.stops.pos[m.start_stop], s=60, marker="*", c="gold", ec="k", zorder=5,
                   label="start")
    ax.scatter(*m.sensors.T, s=8, c="#e06666", zorder=4, label="sensors")
    ax.set_xlim(0, m.width)
    ax.set_ylim(0, m.height)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def _save(fig, path: str | Path) -> Path:
    import matplotlib.pyplot as plt

    suffix = Path(path).suffix.lstrip(".") or "png"
    out = atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=130, bbox_inches="tight",
                                                     format=suffix))
    plt.close(fig)
    return out


def plot_map(m: Map, path: str | Path) -> Path:
    """Draw obstacles, roads, stops and sensors of ``m`` to an image file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 8 * m.height / m.width))
    _draw_map(ax, m)
    s = m.summary()
    ax.set_title(f"{m.name}: {s['stops']} stops, {s['sensors']} sensors, "
                 f"{s['obstacles']} obstacles")
    ax.legend(loc="upper right", fontsize=7)
    return _save(fig, path)


def plot_rollout(m: Map, out: dict, path: str | Path, label: str) -> Path:
    """Draw world 0's trajectories from a ``rollout(..., record_world=0)`` result."""
    tr = out["trajectory"]
    lam = float(out["metrics"]["efficiency"][0])
    return plot_trajectories(m, tr["ugv_xy"], tr["uav_xy"], tr["uav_out"], tr["sensor_left"],
                             path, title=f"{label}: world 0, λ={lam:.3f}")


def plot_trajectories(
    m: Map, ugv_xy: np.ndarray, uav_xy: np.ndarray, uav_out: np.ndarray,
    sensor_left: np.ndarray, path: str | Path, title: str = "",
) -> Path:
    """Trajectories of one world.

    Shapes:
        ugv_xy: (T, U, 2); uav_xy: (T, N, 2) with N = U*V'; uav_out: (T, N) bool
        (segments are drawn where the UAV is airborne); sensor_left: (P,) remaining
        fraction of each sensor's data at the end (marker shade).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 8 * m.height / m.width))
    draw_trajectories(ax, m, ugv_xy, uav_xy, uav_out, sensor_left)
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(title)
    return _save(fig, path)


AT_STOP_M = 1.0
"""How far (metres) a recorded UGV position may lie from a stop of the drawn map and still
count as standing there (positions are float32 copies of stop coordinates)."""


def road_route(m: Map, xy: np.ndarray) -> np.ndarray | None:
    """The stops a UGV passed, in order, from its position at every slot: a UGV can drive
    past several stops in one slot (up to ``ugv_max_travel``), so consecutive positions are
    joined along a shortest path of the stop graph (``next_hop``; the world drives one too,
    towards its target), not by a straight line across what lies between.

    Shapes: xy (T, 2) metres -> (K,) stop indices (empty for T = 0), or None where a
    position is not at a stop of ``m`` (a trajectory of another map: draw it as it is)."""
    pos = m.stops.pos
    if len(xy) == 0:
        return np.zeros(0, dtype=np.int64)
    d2 = ((xy[:, None, :] - pos[None, :, :]) ** 2).sum(-1)
    at = np.argmin(d2, axis=1)
    if not (d2[np.arange(len(xy)), at] <= AT_STOP_M ** 2).all():
        return None
    route = [int(at[0])]
    for tar in at[1:]:
        cur = route[-1]
        while cur != tar:
            cur = int(m.stops.next_hop[cur, tar])
            route.append(cur)
    return np.asarray(route, dtype=np.int64)


def draw_trajectories(ax, m: Map, ugv_xy: np.ndarray, uav_xy: np.ndarray, uav_out: np.ndarray,
                      sensor_left: np.ndarray) -> None:
    """Draw one world's trajectories on ``ax`` (shapes as in :func:`plot_trajectories`)."""
    import matplotlib.pyplot as plt

    _draw_map(ax, m, stops=False)
    ax.scatter(*m.sensors.T, s=14, c=sensor_left, cmap="Reds", vmin=0, vmax=1, ec="k",
               lw=0.3, zorder=4)
    cmap = plt.get_cmap("tab10")
    num_ugvs = ugv_xy.shape[1]
    per = uav_xy.shape[1] // num_ugvs
    for u in range(num_ugvs):
        stops = road_route(m, ugv_xy[:, u])
        route = ugv_xy[:, u] if stops is None else m.stops.pos[stops]
        ax.plot(route[:, 0], route[:, 1], color=cmap(u), lw=2.5, zorder=6, label=f"UGV {u}")
        for k in range(per):
            v = u * per + k
            xy = uav_xy[:, v].copy()
            xy[~uav_out[:, v]] = np.nan
            ax.plot(xy[:, 0], xy[:, 1], color=cmap(u), lw=0.8, ls="--", zorder=7)


def save_figure(fig, path: str | Path) -> Path:
    """Write a matplotlib figure atomically (format from the suffix) and close it."""
    return _save(fig, path)
