"""Stage 5: UAVs return after t_rls slots or on an empty battery and recharge; a UGV
whose UAVs are all back is idle again and earns its release's data (eq. 12); it
remembers the data left around its stop (d-hat, eq. 9)."""

import warp as wp

from .types import Data, Model, Params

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
    uav_got_in: wp.array2d(dtype=wp.float32),
    ugv_stop_in: wp.array2d(dtype=wp.int32),
    # Data in/out:
    ugv_waiting: wp.array2d(dtype=wp.int32),
    ugv_acc: wp.array2d(dtype=wp.float32),
    uav_pos: wp.array2d(dtype=wp.vec2),
    uav_energy: wp.array2d(dtype=wp.float32),
    uav_released: wp.array2d(dtype=wp.int32),
    uav_window: wp.array2d(dtype=wp.int32),
    uav_recharged: wp.array2d(dtype=wp.float32),
    memory: wp.array3d(dtype=wp.float32),
    # Data out:
    ugv_reward_out: wp.array2d(dtype=wp.float32),
):
    worldid, ugvid = wp.tid()
    if ugv_waiting[worldid, ugvid] == 0:
        return
    v0 = ugvid * params.uavs_per_ugv
    b = ugv_stop_in[worldid, ugvid]
    acc = ugv_acc[worldid, ugvid]
    out = int(0)
    for k in range(params.uavs_per_ugv):
        v = v0 + k
        if uav_released[worldid, v] != 0:
            acc = acc + uav_got_in[worldid, v]
            window = uav_window[worldid, v] - 1
            energy = uav_energy[worldid, v]
            if window <= 0 or energy <= params.battery_empty:
                uav_released[worldid, v] = 0
                uav_window[worldid, v] = 0
                uav_recharged[worldid, v] = uav_recharged[worldid, v] + (params.uav_battery
                                                                         - energy)
                uav_energy[worldid, v] = params.uav_battery
                uav_pos[worldid, v] = stop_pos[b]
            else:
                uav_window[worldid, v] = window
                out += 1
    left = float(0.0)
    for i in range(reach_start[b], reach_start[b + 1]):
        left = left + d_in[worldid, reach_sensor[i]]
    memory[worldid, ugvid, b] = left
    if out == 0:
        ugv_waiting[worldid, ugvid] = 0
        ugv_reward_out[worldid, ugvid] = acc * params.ugv_reward_scale
        acc = 0.0
    ugv_acc[worldid, ugvid] = acc


def uav_return(m: Model, d: Data) -> None:
    """Returns, recharges, UGV memory and the UGV reward of finished releases."""
    wp.launch(_uav_return, dim=(d.num_worlds, m.params.num_ugvs),
              inputs=[m.params, m.stop_pos, m.reach_start, m.reach_sensor, d.d, d.uav_got,
                      d.ugv_stop, d.ugv_waiting, d.ugv_acc, d.uav_pos, d.uav_energy,
                      d.uav_released, d.uav_window, d.uav_recharged, d.memory],
              outputs=[d.ugv_reward], device=d.d.device)
