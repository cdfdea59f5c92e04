"""Stage 1: UGV actions. An idle UGV releases its UAVs or drives toward its target stop,
learning the data left near every stop it passes (the authors' per-sensor memory)."""

import warp as wp

from .types import Data, Model, Params

wp.set_module_options({"enable_backward": False})


@wp.func
def remember_near(
    b: int, worldid: int, ugvid: int, reach_start: wp.array(dtype=wp.int32),
    reach_sensor: wp.array(dtype=wp.int32), d: wp.array2d(dtype=wp.float32),
    sensor_memory: wp.array3d(dtype=wp.float32),
):
    """UGV ``ugvid`` learns the data left in the sensors within reach of stop b."""
    for i in range(reach_start[b], reach_start[b + 1]):
        p = reach_sensor[i]
        sensor_memory[worldid, ugvid, p] = d[worldid, p]


@wp.kernel
def _ugv_act(
    # Model:
    params: Params,
    stop_pos: wp.array(dtype=wp.vec2),
    next_hop: wp.array2d(dtype=wp.int32),
    sp_dist: wp.array2d(dtype=wp.float32),
    stop_free: wp.array(dtype=wp.int32),
    reach_start: wp.array(dtype=wp.int32),
    reach_sensor: wp.array(dtype=wp.int32),
    # Data in:
    act_release_in: wp.array2d(dtype=wp.int32),
    act_target_in: wp.array2d(dtype=wp.int32),
    d_in: wp.array2d(dtype=wp.float32),
    # Data in/out:
    ugv_stop: wp.array2d(dtype=wp.int32),
    ugv_pos: wp.array2d(dtype=wp.vec2),
    ugv_waiting: wp.array2d(dtype=wp.int32),
    ugv_acc: wp.array2d(dtype=wp.float32),
    ugv_spent: wp.array2d(dtype=wp.float32),
    ugv_hits: wp.array2d(dtype=wp.int32),
    sensor_memory: wp.array3d(dtype=wp.float32),
    uav_pos: wp.array2d(dtype=wp.vec2),
    uav_released: wp.array2d(dtype=wp.int32),
    uav_window: wp.array2d(dtype=wp.int32),
    uav_hit: wp.array2d(dtype=wp.int32),
    # Data out:
    memory_dirty_out: wp.array2d(dtype=wp.int32),
    ugv_acted_out: wp.array2d(dtype=wp.int32),
    ugv_released_now_out: wp.array2d(dtype=wp.int32),
    uav_acted_out: wp.array2d(dtype=wp.int32),
    ugv_reward_out: wp.array2d(dtype=wp.float32),
    uav_reward_out: wp.array2d(dtype=wp.float32),
    uav_moved_out: wp.array2d(dtype=wp.float32),
    uav_got_out: wp.array2d(dtype=wp.float32),
    uav_crash_out: wp.array2d(dtype=wp.int32),
    uav_collects_out: wp.array2d(dtype=wp.int32),
):
    worldid, ugvid = wp.tid()
    v0 = ugvid * params.uavs_per_ugv
    ugv_reward_out[worldid, ugvid] = 0.0
    memory_dirty_out[worldid, ugvid] = 0
    ugv_released_now_out[worldid, ugvid] = 0
    for k in range(params.uavs_per_ugv):
        uav_reward_out[worldid, v0 + k] = 0.0
        uav_moved_out[worldid, v0 + k] = 0.0
        uav_got_out[worldid, v0 + k] = 0.0
        uav_crash_out[worldid, v0 + k] = 0
        uav_collects_out[worldid, v0 + k] = 0
    if ugv_waiting[worldid, ugvid] != 0:
        # A waiting UGV's action is ignored. Its UAVs act while in their flying slots: not
        # in the recall slots, nor once back on board early on an empty battery.
        ugv_acted_out[worldid, ugvid] = 0
        for k in range(params.uavs_per_ugv):
            flying = int(0)
            if uav_released[worldid, v0 + k] != 0 and uav_window[worldid, v0 + k] > (
                    params.recall_slots):
                flying = 1
            uav_acted_out[worldid, v0 + k] = flying
        return
    ugv_acted_out[worldid, ugvid] = 1
    b = ugv_stop[worldid, ugvid]
    if act_release_in[worldid, ugvid] != 0:
        released = int(0)
        if stop_free[b] != 0:
            released = 1
            ugv_waiting[worldid, ugvid] = 1
            ugv_acc[worldid, ugvid] = 0.0
            ugv_spent[worldid, ugvid] = 0.0
            ugv_hits[worldid, ugvid] = 0
            for k in range(params.uavs_per_ugv):
                uav_released[worldid, v0 + k] = 1
                uav_window[worldid, v0 + k] = params.release_slots + params.recall_slots
                uav_hit[worldid, v0 + k] = 0
        ugv_released_now_out[worldid, ugvid] = released
        for k in range(params.uavs_per_ugv):
            uav_acted_out[worldid, v0 + k] = released
        return
    cur = b
    tar = act_target_in[worldid, ugvid]
    while cur != tar:
        nxt = next_hop[cur, tar]
        # Distances from the start along the path come from the table, so a target within
        # ugv_max_travel (the target mask) is always reached.
        if sp_dist[b, nxt] > params.ugv_max_travel:
            break
        if cur == b:
            remember_near(b, worldid, ugvid, reach_start, reach_sensor, d_in, sensor_memory)
            memory_dirty_out[worldid, ugvid] = 1
        remember_near(nxt, worldid, ugvid, reach_start, reach_sensor, d_in, sensor_memory)
        cur = nxt
    ugv_stop[worldid, ugvid] = cur
    ugv_pos[worldid, ugvid] = stop_pos[cur]
    for k in range(params.uavs_per_ugv):
        uav_pos[worldid, v0 + k] = stop_pos[cur]
        uav_acted_out[worldid, v0 + k] = 0


def ugv_act(m: Model, d: Data) -> None:
    """Apply the UGV actions in ``d.act_release`` / ``d.act_target`` (W, U) and clear the
    per-step outputs."""
    wp.launch(
        _ugv_act,
        dim=(d.num_worlds, m.params.num_ugvs),
        inputs=[m.params, m.stop_pos, m.next_hop, m.sp_dist, m.stop_free, m.reach_start,
                m.reach_sensor, d.act_release, d.act_target, d.d, d.ugv_stop, d.ugv_pos,
                d.ugv_waiting, d.ugv_acc, d.ugv_spent, d.ugv_hits, d.sensor_memory, d.uav_pos,
                d.uav_released, d.uav_window, d.uav_hit],
        outputs=[d.memory_dirty, d.ugv_acted, d.ugv_released_now, d.uav_acted, d.ugv_reward,
                 d.uav_reward, d.uav_moved, d.uav_got, d.uav_crash, d.uav_collects],
        device=d.ugv_stop.device,
    )
