"""Stage 5: UAVs come back after their flying and recall slots (earlier on an empty
battery) and recharge; each flight counts for zeta here. A UGV whose UAVs are all back
is idle again, learns the data left near its stop and earns its release's reward
(eq. 12)."""

import warp as wp

from .rewards import ugv_release_reward
from .types import Data, Model, Params
from .ugv import remember_near

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _uav_return(
    # Model:
    params: Params,
    stop_pos: wp.array(dtype=wp.vec2),
    reach_start: wp.array(dtype=wp.int32),
    reach_sensor: wp.array(dtype=wp.int32),
    # Data in:
    d_in: wp.array2d(dtype=wp.float32),
    xi_in: wp.array(dtype=wp.float32),
    uav_got_in: wp.array2d(dtype=wp.float32),
    uav_moved_in: wp.array2d(dtype=wp.float32),
    uav_crash_in: wp.array2d(dtype=wp.int32),
    uav_hit_in: wp.array2d(dtype=wp.int32),
    ugv_stop_in: wp.array2d(dtype=wp.int32),
    # Data in/out:
    ugv_waiting: wp.array2d(dtype=wp.int32),
    ugv_acc: wp.array2d(dtype=wp.float32),
    ugv_spent: wp.array2d(dtype=wp.float32),
    ugv_hits: wp.array2d(dtype=wp.int32),
    uav_pos: wp.array2d(dtype=wp.vec2),
    uav_energy: wp.array2d(dtype=wp.float32),
    uav_released: wp.array2d(dtype=wp.int32),
    uav_window: wp.array2d(dtype=wp.int32),
    uav_recharged: wp.array2d(dtype=wp.float32),
    uav_rls: wp.array2d(dtype=wp.int32),
    uav_eff: wp.array2d(dtype=wp.int32),
    sensor_memory: wp.array3d(dtype=wp.float32),
    memory_dirty: wp.array2d(dtype=wp.int32),
    # Data out:
    ugv_reward_out: wp.array2d(dtype=wp.float32),
):
    worldid, ugvid = wp.tid()
    if ugv_waiting[worldid, ugvid] == 0:
        return
    v0 = ugvid * params.uavs_per_ugv
    b = ugv_stop_in[worldid, ugvid]
    acc = ugv_acc[worldid, ugvid]
    spent = ugv_spent[worldid, ugvid]
    hits = ugv_hits[worldid, ugvid]
    out = int(0)
    for k in range(params.uavs_per_ugv):
        v = v0 + k
        if uav_released[worldid, v] != 0:
            acc = acc + uav_got_in[worldid, v]
            spent = spent + params.eta * uav_moved_in[worldid, v]
            hits = hits + uav_crash_in[worldid, v]
            window = uav_window[worldid, v] - 1
            energy = uav_energy[worldid, v]
            # An empty battery ends the flying slots early; the recall slots always run out.
            if window <= 0 or (energy <= params.battery_empty and window > params.recall_slots):
                uav_released[worldid, v] = 0
                uav_window[worldid, v] = 0
                uav_recharged[worldid, v] = uav_recharged[worldid, v] + (params.uav_battery
                                                                         - energy)
                uav_energy[worldid, v] = params.uav_battery
                uav_pos[worldid, v] = stop_pos[b]
                uav_rls[worldid, v] = uav_rls[worldid, v] + 1
                uav_eff[worldid, v] = uav_eff[worldid, v] + uav_hit_in[worldid, v]
            else:
                uav_window[worldid, v] = window
                out += 1
    if out == 0:
        remember_near(b, worldid, ugvid, reach_start, reach_sensor, d_in, sensor_memory)
        memory_dirty[worldid, ugvid] = 1
        ugv_waiting[worldid, ugvid] = 0
        ugv_reward_out[worldid, ugvid] = ugv_release_reward(params, xi_in[worldid], acc, spent,
                                                            hits)
        acc = 0.0
        spent = 0.0
        hits = 0
    ugv_acc[worldid, ugvid] = acc
    ugv_spent[worldid, ugvid] = spent
    ugv_hits[worldid, ugvid] = hits


def uav_return(m: Model, d: Data) -> None:
    """Returns, recharges, flight counts, UGV memory and the reward of finished releases."""
    wp.launch(_uav_return, dim=(d.num_worlds, m.params.num_ugvs),
              inputs=[m.params, m.stop_pos, m.reach_start, m.reach_sensor, d.d, d.xi,
                      d.uav_got, d.uav_moved, d.uav_crash, d.uav_hit, d.ugv_stop,
                      d.ugv_waiting, d.ugv_acc, d.ugv_spent, d.ugv_hits, d.uav_pos,
                      d.uav_energy, d.uav_released, d.uav_window, d.uav_recharged, d.uav_rls,
                      d.uav_eff, d.sensor_memory, d.memory_dirty],
              outputs=[d.ugv_reward], device=d.d.device)
