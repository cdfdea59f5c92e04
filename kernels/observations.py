"""Stage 7: observations. UGVs read their stops and positions straight from the state
(eq. 9-10); this stage sums each UGV's per-sensor memory into its per-stop d-hat, builds
each UAV's local raster crop and vector (eq. 11), the fraction of the episode left and
the action masks, and keeps the final observation of worlds whose episode just ended."""

from typing import Any

import warp as wp

from .types import Data, Model, Params

wp.set_module_options({"enable_backward": False})

KEEP_LANES = 32
"""Threads per world that copy a final observation (one warp: coalesced, few idle threads)."""


@wp.kernel
def _crop_obstacles(
    # Model:
    params: Params,
    raster: wp.array2d(dtype=wp.float32),
    # Data in:
    only_done: int,
    cells_per_thread: int,
    done_in: wp.array(dtype=wp.int32),
    uav_pos_in: wp.array2d(dtype=wp.vec2),
    # Data out:
    uav_crop_out: wp.array4d(dtype=wp.float32),
):
    # A full build runs one thread per cell; the after-reset build (only_done) runs one
    # per crop row, so the steps where no world ended cost W*N*S idle threads, not W*N*S*S.
    worldid, uavid, chunk = wp.tid()
    if only_done != 0 and done_in[worldid] == 0:
        return
    S = params.crop_cells
    x = uav_pos_in[worldid, uavid]
    for cellid in range(chunk * cells_per_thread, (chunk + 1) * cells_per_thread):
        i = cellid % S
        j = cellid / S
        cx = (x[0] - params.half_width) + (float(i) + 0.5) * params.obs_cell
        cy = (x[1] - params.half_width) + (float(j) + 0.5) * params.obs_cell
        occ = float(1.0)  # outside the workzone counts as an obstacle
        if cx >= 0.0 and cy >= 0.0 and cx < params.width and cy < params.height:
            gi = wp.min(int(wp.floor(cx / params.obs_cell)), params.raster_nx - 1)
            gj = wp.min(int(wp.floor(cy / params.obs_cell)), params.raster_ny - 1)
            occ = raster[gj, gi]
        uav_crop_out[worldid, uavid, 0, cellid] = occ
        uav_crop_out[worldid, uavid, 1, cellid] = 0.0
        uav_crop_out[worldid, uavid, 2, cellid] = 0.0


@wp.kernel
def _crop_scatter(
    # Model:
    params: Params,
    sensor_pos: wp.array(dtype=wp.vec2),
    stop_pos: wp.array(dtype=wp.vec2),
    # Data in:
    only_done: int,
    done_in: wp.array(dtype=wp.int32),
    t_in: wp.array(dtype=wp.int32),
    d_in: wp.array2d(dtype=wp.float32),
    ugv_stop_in: wp.array2d(dtype=wp.int32),
    uav_pos_in: wp.array2d(dtype=wp.vec2),
    uav_energy_in: wp.array2d(dtype=wp.float32),
    uav_released_in: wp.array2d(dtype=wp.int32),
    uav_window_in: wp.array2d(dtype=wp.int32),
    # Data out:
    uav_crop_out: wp.array4d(dtype=wp.float32),
    uav_vec_out: wp.array3d(dtype=wp.float32),
):
    # One thread owns one UAV's crop, so the sums need no atomics and keep sensor order.
    worldid, uavid = wp.tid()
    if only_done != 0 and done_in[worldid] == 0:
        return
    S = params.crop_cells
    x = uav_pos_in[worldid, uavid]
    ox = x[0] - params.half_width
    oy = x[1] - params.half_width
    for p in range(params.num_sensors):
        s = sensor_pos[p]
        i = int(wp.floor((s[0] - ox) / params.obs_cell))
        j = int(wp.floor((s[1] - oy) / params.obs_cell))
        if i >= 0 and i < S and j >= 0 and j < S:
            c = j * S + i
            uav_crop_out[worldid, uavid, 1, c] = uav_crop_out[worldid, uavid, 1, c] + d_in[
                worldid, p]
    for w in range(params.num_uavs):
        if w != uavid and uav_released_in[worldid, w] != 0:
            y = uav_pos_in[worldid, w]
            i = int(wp.floor((y[0] - ox) / params.obs_cell))
            j = int(wp.floor((y[1] - oy) / params.obs_cell))
            if i >= 0 and i < S and j >= 0 and j < S:
                c = j * S + i
                uav_crop_out[worldid, uavid, 2, c] = uav_crop_out[worldid, uavid, 2, c] + 1.0
    home = stop_pos[ugv_stop_in[worldid, uavid / params.uavs_per_ugv]]
    uav_vec_out[worldid, uavid, 0] = uav_energy_in[worldid, uavid] / params.uav_battery
    uav_vec_out[worldid, uavid, 1] = float(wp.max(uav_window_in[worldid, uavid]
                                                  - params.recall_slots, 0)) / float(
        params.release_slots)
    uav_vec_out[worldid, uavid, 2] = (home[0] - x[0]) / params.half_width
    uav_vec_out[worldid, uavid, 3] = (home[1] - x[1]) / params.half_width
    uav_vec_out[worldid, uavid, 4] = float(uav_released_in[worldid, uavid])
    uav_vec_out[worldid, uavid, 5] = float(params.episode_slots - t_in[worldid]) / float(
        params.episode_slots)


@wp.kernel
def _keep_where_done(
    done_in: wp.array(dtype=wp.int32),
    lanes: int,
    src: wp.array2d(dtype=Any),
    dst: wp.array2d(dtype=Any),
):
    # Episodes end on one step in T, so most launches find no world done: a few threads
    # per world (striding over its row, neighbours on neighbouring elements) instead of one
    # per element keeps those launches cheap.
    worldid, lane = wp.tid()
    if done_in[worldid] == 0:
        return
    for k in range(lane, src.shape[1], lanes):
        dst[worldid, k] = src[worldid, k]


@wp.kernel
def _stop_memory(
    # Model:
    reach_start: wp.array(dtype=wp.int32),
    reach_sensor: wp.array(dtype=wp.int32),
    # Data in:
    only_done: int,
    done_in: wp.array(dtype=wp.int32),
    memory_dirty_in: wp.array2d(dtype=wp.int32),
    sensor_memory_in: wp.array3d(dtype=wp.float32),
    # Data out:
    memory_out: wp.array3d(dtype=wp.float32),
):
    # Only UGVs whose memory changed this step are summed again (a drive or a recall).
    worldid, ugvid, stopid = wp.tid()
    if only_done != 0 and done_in[worldid] == 0:
        return
    if memory_dirty_in[worldid, ugvid] == 0:
        return
    s = float(0.0)
    for i in range(reach_start[stopid], reach_start[stopid + 1]):
        s = s + sensor_memory_in[worldid, ugvid, reach_sensor[i]]
    memory_out[worldid, ugvid, stopid] = s


@wp.kernel
def _target_mask(
    # Model:
    params: Params,
    sp_dist: wp.array2d(dtype=wp.float32),
    # Data in:
    only_done: int,
    done_in: wp.array(dtype=wp.int32),
    ugv_stop_in: wp.array2d(dtype=wp.int32),
    ugv_waiting_in: wp.array2d(dtype=wp.int32),
    # Data out:
    ugv_target_mask_out: wp.array3d(dtype=wp.int32),
):
    worldid, ugvid, stopid = wp.tid()
    if only_done != 0 and done_in[worldid] == 0:
        return
    ok = int(0)
    if ugv_waiting_in[worldid, ugvid] == 0 and sp_dist[ugv_stop_in[worldid, ugvid], stopid] <= (
            params.ugv_max_travel):
        ok = 1
    ugv_target_mask_out[worldid, ugvid, stopid] = ok


@wp.kernel
def _time_left(
    # Model:
    params: Params,
    # Data in:
    only_done: int,
    done_in: wp.array(dtype=wp.int32),
    t_in: wp.array(dtype=wp.int32),
    # Data out:
    time_left_out: wp.array(dtype=wp.float32),
):
    worldid = wp.tid()
    if only_done != 0 and done_in[worldid] == 0:
        return
    time_left_out[worldid] = float(params.episode_slots - t_in[worldid]) / float(
        params.episode_slots)


@wp.kernel
def _ugv_masks(
    # Model:
    stop_free: wp.array(dtype=wp.int32),
    # Data in:
    only_done: int,
    done_in: wp.array(dtype=wp.int32),
    ugv_stop_in: wp.array2d(dtype=wp.int32),
    ugv_waiting_in: wp.array2d(dtype=wp.int32),
    # Data out:
    ugv_can_act_out: wp.array2d(dtype=wp.int32),
    ugv_can_release_out: wp.array2d(dtype=wp.int32),
):
    worldid, ugvid = wp.tid()
    if only_done != 0 and done_in[worldid] == 0:
        return
    idle = int(0)
    if ugv_waiting_in[worldid, ugvid] == 0:
        idle = 1
    ugv_can_act_out[worldid, ugvid] = idle
    ugv_can_release_out[worldid, ugvid] = idle * stop_free[ugv_stop_in[worldid, ugvid]]


# Concrete overloads up front: a CUDA graph capture cannot build new ones mid-capture.
for _dt in (wp.float32, wp.int32, wp.vec2):
    wp.overload(_keep_where_done, {"done_in": wp.array(dtype=wp.int32), "lanes": int,
                                   "src": wp.array2d(dtype=_dt), "dst": wp.array2d(dtype=_dt)})


def observe(m: Model, d: Data, only_done: bool = False) -> None:
    """Build ``d.memory`` (W, U, B) where it changed, ``d.uav_crop`` (W, N, 3, S*S),
    ``d.uav_vec`` (W, N, 6), ``d.time_left`` (W,) and the UGV masks; with ``only_done`` the
    same just for the worlds whose ``d.done`` is set (after their reset; the other worlds'
    observations of this step are already built)."""
    dev = d.d.device
    W, N, U, B = d.num_worlds, m.params.num_uavs, m.params.num_ugvs, m.params.num_stops
    flag = 1 if only_done else 0
    wp.launch(_stop_memory, dim=(W, U, B),
              inputs=[m.reach_start, m.reach_sensor, flag, d.done, d.memory_dirty,
                      d.sensor_memory],
              outputs=[d.memory], device=dev)
    S = m.params.crop_cells
    per = S if only_done else 1
    wp.launch(_crop_obstacles, dim=(W, N, S * S // per),
              inputs=[m.params, m.raster, flag, per, d.done, d.uav_pos], outputs=[d.uav_crop],
              device=dev)
    wp.launch(_crop_scatter, dim=(W, N),
              inputs=[m.params, m.sensor_pos, m.stop_pos, flag, d.done, d.t, d.d, d.ugv_stop,
                      d.uav_pos, d.uav_energy, d.uav_released, d.uav_window],
              outputs=[d.uav_crop, d.uav_vec], device=dev)
    wp.launch(_time_left, dim=W, inputs=[m.params, flag, d.done, d.t], outputs=[d.time_left],
              device=dev)
    wp.launch(_ugv_masks, dim=(W, U),
              inputs=[m.stop_free, flag, d.done, d.ugv_stop, d.ugv_waiting],
              outputs=[d.ugv_can_act, d.ugv_can_release], device=dev)
    wp.launch(_target_mask, dim=(W, U, B),
              inputs=[m.params, m.sp_dist, flag, d.done, d.ugv_stop, d.ugv_waiting],
              outputs=[d.ugv_target_mask], device=dev)


def keep_final(m: Model, d: Data) -> None:
    """Copy the observations of worlds whose episode just ended into ``d.final_*``."""
    for src, dst in d.final_pairs:
        lanes = min(KEEP_LANES, src.shape[1])
        wp.launch(_keep_where_done, dim=(src.shape[0], lanes), inputs=[d.done, lanes, src],
                  outputs=[dst], device=d.d.device)
