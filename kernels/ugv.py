"""Stage 1: UGV actions. An idle UGV releases its UAVs or drives toward its target stop."""

import warp as wp

from .types import Data, Model, Params

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _ugv_act(
    # Model:
    params: Params,
    stop_pos: wp.array(dtype=wp.vec2),
    next_hop: wp.array2d(dtype=wp.int32),
    sp_dist: wp.array2d(dtype=wp.float32),
    stop_free: wp.array(dtype=wp.int32),
    # Data in:
    act_release_in: wp.array2d(dtype=wp.int32),
    act_target_in: wp.array2d(dtype=wp.int32),
    # Data in/out:
    ugv_stop: wp.array2d(dtype=wp.int32),
    ugv_pos: wp.array2d(dtype=wp.vec2),
    ugv_waiting: wp.array2d(dtype=wp.int32),
    ugv_acc: wp.array2d(dtype=wp.float32),
    uav_pos: wp.array2d(dtype=wp.vec2),
    uav_released: wp.array2d(dtype=wp.int32),
    uav_window: wp.array2d(dtype=wp.int32),
    uav_hit: wp.array2d(dtype=wp.int32),
    uav_rls: wp.array2d(dtype=wp.int32),
    # Data out:
    ugv_acted_out: wp.array2d(dtype=wp.int32),
    uav_acted_out: wp.array2d(dtype=wp.int32),
    ugv_reward_out: wp.array2d(dtype=wp.float32),
    uav_reward_out: wp.array2d(dtype=wp.float32),
    uav_moved_out: wp.array2d(dtype=wp.float32),
    uav_got_out: wp.array2d(dtype=wp.float32),
    uav_crash_out: wp.array2d(dtype=wp.int32),
):
    worldid, ugvid = wp.tid()
    v0 = ugvid * params.uavs_per_ugv
    ugv_reward_out[worldid, ugvid] = 0.0
    for k in range(params.uavs_per_ugv):
        uav_reward_out[worldid, v0 + k] = 0.0
        uav_moved_out[worldid, v0 + k] = 0.0
        uav_got_out[worldid, v0 + k] = 0.0
        uav_crash_out[worldid, v0 + k] = 0
    if ugv_waiting[worldid, ugvid] != 0:
        # A waiting UGV's action is ignored; those of its UAVs still airborne act (one back
        # early on an empty battery is on board and does not).
        ugv_acted_out[worldid, ugvid] = 0
        for k in range(params.uavs_per_ugv):
            uav_acted_out[worldid, v0 + k] = uav_released[worldid, v0 + k]
        return
    ugv_acted_out[worldid, ugvid] = 1
    b = ugv_stop[worldid, ugvid]
    if act_release_in[worldid, ugvid] != 0:
        released = int(0)
        if stop_free[b] != 0:
            released = 1
            ugv_waiting[worldid, ugvid] = 1
            ugv_acc[worldid, ugvid] = 0.0
            for k in range(params.uavs_per_ugv):
                uav_released[worldid, v0 + k] = 1
                uav_window[worldid, v0 + k] = params.release_slots
                uav_hit[worldid, v0 + k] = 0
                uav_rls[worldid, v0 + k] = uav_rls[worldid, v0 + k] + 1
        for k in range(params.uavs_per_ugv):
            uav_acted_out[worldid, v0 + k] = released
        return
    cur = b
    tar = act_target_in[worldid, ugvid]
    travelled = float(0.0)
    while cur != tar:
        nxt = next_hop[cur, tar]
        leg = sp_dist[cur, nxt]
        if travelled + leg > params.ugv_max_travel:
            break
        travelled = travelled + leg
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
        inputs=[m.params, m.stop_pos, m.next_hop, m.sp_dist, m.stop_free,
                d.act_release, d.act_target, d.ugv_stop, d.ugv_pos, d.ugv_waiting, d.ugv_acc,
                d.uav_pos, d.uav_released, d.uav_window, d.uav_hit, d.uav_rls],
        outputs=[d.ugv_acted, d.uav_acted, d.ugv_reward, d.uav_reward, d.uav_moved, d.uav_got,
                 d.uav_crash],
        device=d.ugv_stop.device,
    )
