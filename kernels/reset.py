"""Stage 8: per-world reset inside the step: d0 (redrawn with ``data_redraw``), every agent
back at start, every UGV assuming ``data_max`` of every sensor."""

import warp as wp

from .geometry import uniform01
from .types import Data, Model, Params

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _reset_world(
    # Model:
    params: Params,
    stop_pos: wp.array(dtype=wp.vec2),
    # Data in:
    force: int,
    done_in: wp.array(dtype=wp.int32),
    # Data out:
    t_out: wp.array(dtype=wp.int32),
    episode_out: wp.array(dtype=wp.int32),
    ret_ugv_out: wp.array(dtype=wp.float32),
    ret_uav_out: wp.array(dtype=wp.float32),
    ugv_stop_out: wp.array2d(dtype=wp.int32),
    ugv_pos_out: wp.array2d(dtype=wp.vec2),
    ugv_waiting_out: wp.array2d(dtype=wp.int32),
    ugv_acc_out: wp.array2d(dtype=wp.float32),
    ugv_spent_out: wp.array2d(dtype=wp.float32),
    ugv_hits_out: wp.array2d(dtype=wp.int32),
    memory_dirty_out: wp.array2d(dtype=wp.int32),
    uav_pos_out: wp.array2d(dtype=wp.vec2),
    uav_energy_out: wp.array2d(dtype=wp.float32),
    uav_released_out: wp.array2d(dtype=wp.int32),
    uav_window_out: wp.array2d(dtype=wp.int32),
    uav_hit_out: wp.array2d(dtype=wp.int32),
    uav_rls_out: wp.array2d(dtype=wp.int32),
    uav_eff_out: wp.array2d(dtype=wp.int32),
    uav_used_out: wp.array2d(dtype=wp.float32),
    uav_recharged_out: wp.array2d(dtype=wp.float32),
):
    worldid = wp.tid()
    if force == 0 and done_in[worldid] == 0:
        return
    t_out[worldid] = 0
    if force == 0:
        episode_out[worldid] = episode_out[worldid] + 1
    ret_ugv_out[worldid] = 0.0
    ret_uav_out[worldid] = 0.0
    start = stop_pos[params.start_stop]
    for u in range(params.num_ugvs):
        ugv_stop_out[worldid, u] = params.start_stop
        ugv_pos_out[worldid, u] = start
        ugv_waiting_out[worldid, u] = 0
        ugv_acc_out[worldid, u] = 0.0
        ugv_spent_out[worldid, u] = 0.0
        ugv_hits_out[worldid, u] = 0
        memory_dirty_out[worldid, u] = 1
    for v in range(params.num_uavs):
        uav_pos_out[worldid, v] = start
        uav_energy_out[worldid, v] = params.uav_battery
        uav_released_out[worldid, v] = 0
        uav_window_out[worldid, v] = 0
        uav_hit_out[worldid, v] = 0
        uav_rls_out[worldid, v] = 0
        uav_eff_out[worldid, v] = 0
        uav_used_out[worldid, v] = 0.0
        uav_recharged_out[worldid, v] = 0.0


@wp.kernel
def _reset_sensors(
    # Model:
    params: Params,
    world_seed: wp.array(dtype=wp.uint32),
    world_index: wp.array(dtype=wp.int32),
    # Data in:
    force: int,
    done_in: wp.array(dtype=wp.int32),
    episode_in: wp.array(dtype=wp.int32),
    # Data out:
    d0_out: wp.array2d(dtype=wp.float32),
    d_out: wp.array2d(dtype=wp.float32),
):
    worldid, sensorid = wp.tid()
    if force == 0 and done_in[worldid] == 0:
        return
    world = int(0)
    episode = int(0)
    if params.data_redraw != 0:
        world = world_index[worldid]
        episode = episode_in[worldid]
    x = params.data_min + params.data_span * uniform01(world_seed[worldid], world, episode,
                                                       sensorid)
    d0_out[worldid, sensorid] = x
    d_out[worldid, sensorid] = x


@wp.kernel
def _reset_memory(
    # Model:
    params: Params,
    # Data in:
    force: int,
    done_in: wp.array(dtype=wp.int32),
    # Data out:
    sensor_memory_out: wp.array3d(dtype=wp.float32),
):
    worldid, ugvid, sensorid = wp.tid()
    if force == 0 and done_in[worldid] == 0:
        return
    sensor_memory_out[worldid, ugvid, sensorid] = params.data_max


def reset_worlds(m: Model, d: Data, force: bool = False) -> None:
    """Reset the worlds whose ``d.done`` is set (every world with ``force``)."""
    dev = d.d.device
    W, p = d.num_worlds, m.params
    flag = 1 if force else 0
    wp.launch(_reset_world, dim=W, inputs=[p, m.stop_pos, flag, d.done],
              outputs=[d.t, d.episode, d.ret_ugv, d.ret_uav, d.ugv_stop, d.ugv_pos,
                       d.ugv_waiting, d.ugv_acc, d.ugv_spent, d.ugv_hits, d.memory_dirty,
                       d.uav_pos, d.uav_energy, d.uav_released, d.uav_window, d.uav_hit,
                       d.uav_rls, d.uav_eff, d.uav_used, d.uav_recharged], device=dev)
    wp.launch(_reset_sensors, dim=(W, p.num_sensors),
              inputs=[p, m.world_seed, m.world_index, flag, d.done, d.episode],
              outputs=[d.d0, d.d], device=dev)
    wp.launch(_reset_memory, dim=(W, p.num_ugvs, p.num_sensors), inputs=[p, flag, d.done],
              outputs=[d.sensor_memory], device=dev)
