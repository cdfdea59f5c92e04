"""Stage 2: UAV motion with segment-vs-obstacle collision, the tether, and energy."""

import warp as wp

from .geometry import inside_polygon, segments_touch
from .types import Data, Model, Params

wp.set_module_options({"enable_backward": False})


@wp.func
def _blocked(
    params: Params, p: wp.vec2, q: wp.vec2,
    edge_a: wp.array(dtype=wp.vec2), edge_b: wp.array(dtype=wp.vec2),
    poly_start: wp.array(dtype=wp.int32), poly_lo: wp.array(dtype=wp.vec2),
    poly_hi: wp.array(dtype=wp.vec2), cell_start: wp.array(dtype=wp.int32),
    cell_edges: wp.array(dtype=wp.int32),
) -> bool:
    if q[0] < 0.0 or q[0] > params.width or q[1] < 0.0 or q[1] > params.height:
        return True
    # Only edges listed in the grid cells under the move's bounding box can touch it.
    i0 = wp.clamp(int(wp.floor(wp.min(p[0], q[0]) / params.grid_cell)), 0, params.grid_nx - 1)
    i1 = wp.clamp(int(wp.floor(wp.max(p[0], q[0]) / params.grid_cell)), 0, params.grid_nx - 1)
    j0 = wp.clamp(int(wp.floor(wp.min(p[1], q[1]) / params.grid_cell)), 0, params.grid_ny - 1)
    j1 = wp.clamp(int(wp.floor(wp.max(p[1], q[1]) / params.grid_cell)), 0, params.grid_ny - 1)
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            c = j * params.grid_nx + i
            for k in range(cell_start[c], cell_start[c + 1]):
                e = cell_edges[k]
                if segments_touch(p, q, edge_a[e], edge_b[e]):
                    return True
    for k in range(params.num_polys):
        lo = poly_lo[k]
        hi = poly_hi[k]
        if q[0] >= lo[0] and q[0] <= hi[0] and q[1] >= lo[1] and q[1] <= hi[1]:
            if inside_polygon(q, poly_start[k], poly_start[k + 1], edge_a, edge_b):
                return True
    return False


@wp.kernel
def _uav_move(
    # Model:
    params: Params,
    edge_a: wp.array(dtype=wp.vec2),
    edge_b: wp.array(dtype=wp.vec2),
    poly_start: wp.array(dtype=wp.int32),
    poly_lo: wp.array(dtype=wp.vec2),
    poly_hi: wp.array(dtype=wp.vec2),
    cell_start: wp.array(dtype=wp.int32),
    cell_edges: wp.array(dtype=wp.int32),
    stop_pos: wp.array(dtype=wp.vec2),
    # Data in:
    act_move_in: wp.array2d(dtype=wp.vec2),
    uav_acted_in: wp.array2d(dtype=wp.int32),
    ugv_stop_in: wp.array2d(dtype=wp.int32),
    # Data in/out:
    uav_pos: wp.array2d(dtype=wp.vec2),
    uav_energy: wp.array2d(dtype=wp.float32),
    uav_used: wp.array2d(dtype=wp.float32),
    # Data out:
    uav_energy_start_out: wp.array2d(dtype=wp.float32),
    uav_moved_out: wp.array2d(dtype=wp.float32),
    uav_crash_out: wp.array2d(dtype=wp.int32),
    uav_collects_out: wp.array2d(dtype=wp.int32),
):
    worldid, uavid = wp.tid()
    # Before anything of the slot changes it: the energy cost counts the fall from here.
    uav_energy_start_out[worldid, uavid] = uav_energy[worldid, uavid]
    if uav_acted_in[worldid, uavid] == 0:
        return
    a = act_move_in[worldid, uavid]
    ax = a[0]
    ay = a[1]
    n2 = ax * ax + ay * ay
    if n2 > 1.0:
        n = wp.sqrt(n2)
        ax = ax / n
        ay = ay / n
    dx = ax * params.uav_max_travel
    dy = ay * params.uav_max_travel
    length = wp.sqrt(dx * dx + dy * dy)
    energy = uav_energy[worldid, uavid]
    reach = energy / params.eta
    if length > reach:
        # The battery runs out part-way: the move is cut where it does.
        s = reach / length
        dx = dx * s
        dy = dy * s
        length = reach
    p = uav_pos[worldid, uavid]
    q = wp.vec2(p[0] + dx, p[1] + dy)
    if _blocked(params, p, q, edge_a, edge_b, poly_start, poly_lo, poly_hi, cell_start,
                cell_edges):
        # A blocked UAV stays put, spends nothing (eq. 6) and collects nothing.
        uav_crash_out[worldid, uavid] = 1
        return
    home = stop_pos[ugv_stop_in[worldid, uavid / params.uavs_per_ugv]]
    hx = q[0] - home[0]
    hy = q[1] - home[1]
    if params.uav_tether > 0.0 and hx * hx + hy * hy > params.uav_tether2:
        # Beyond the tether: rejected like a blocked move, but not penalised.
        return
    uav_collects_out[worldid, uavid] = 1
    uav_pos[worldid, uavid] = q
    uav_moved_out[worldid, uavid] = length
    uav_energy[worldid, uavid] = energy - params.eta * length
    uav_used[worldid, uavid] = uav_used[worldid, uavid] + params.eta * length


def uav_move(m: Model, d: Data) -> None:
    """Move every UAV in a flying slot by its action in ``d.act_move`` (W, N)."""
    wp.launch(
        _uav_move,
        dim=(d.num_worlds, m.params.num_uavs),
        inputs=[m.params, m.edge_a, m.edge_b, m.poly_start, m.poly_lo, m.poly_hi,
                m.cell_start, m.cell_edges, m.stop_pos, d.act_move, d.uav_acted, d.ugv_stop,
                d.uav_pos, d.uav_energy, d.uav_used],
        outputs=[d.uav_energy_start, d.uav_moved, d.uav_crash, d.uav_collects],
        device=d.uav_pos.device,
    )
