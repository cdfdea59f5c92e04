"""Stage 3: sensor collection with the order-free split of SPEC §1.3.

Two passes, no atomics: per sensor, count the k airborne UAVs in range and give
min(k * dd, d_p) shared equally; per UAV, add up the shares of the sensors it covers.
The result does not depend on thread order.
"""

import warp as wp

from .types import Data, Model, Params

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _collect_sensors(
    # Model:
    params: Params,
    sensor_pos: wp.array(dtype=wp.vec2),
    # Data in:
    uav_pos_in: wp.array2d(dtype=wp.vec2),
    uav_collects_in: wp.array2d(dtype=wp.int32),
    # Data in/out:
    d: wp.array2d(dtype=wp.float32),
    # Data out:
    share_out: wp.array2d(dtype=wp.float32),
):
    worldid, sensorid = wp.tid()
    s = sensor_pos[sensorid]
    k = int(0)
    for v in range(params.num_uavs):
        if uav_collects_in[worldid, v] != 0:
            x = uav_pos_in[worldid, v]
            dx = s[0] - x[0]
            dy = s[1] - x[1]
            if dx * dx + dy * dy <= params.sensing_range2:
                k += 1
    share = float(0.0)
    if k > 0:
        left = d[worldid, sensorid]
        given = wp.min(float(k) * params.collect_per_slot, left)
        share = given / float(k)
        d[worldid, sensorid] = left - given
    share_out[worldid, sensorid] = share


@wp.kernel
def _collect_uavs(
    # Model:
    params: Params,
    sensor_pos: wp.array(dtype=wp.vec2),
    # Data in:
    uav_pos_in: wp.array2d(dtype=wp.vec2),
    uav_collects_in: wp.array2d(dtype=wp.int32),
    share_in: wp.array2d(dtype=wp.float32),
    # Data in/out:
    uav_hit: wp.array2d(dtype=wp.int32),
    # Data out:
    uav_got_out: wp.array2d(dtype=wp.float32),
):
    worldid, uavid = wp.tid()
    if uav_collects_in[worldid, uavid] == 0:
        return
    x = uav_pos_in[worldid, uavid]
    got = float(0.0)
    for p in range(params.num_sensors):
        s = sensor_pos[p]
        dx = s[0] - x[0]
        dy = s[1] - x[1]
        if dx * dx + dy * dy <= params.sensing_range2:
            got = got + share_in[worldid, p]
    uav_got_out[worldid, uavid] = got
    if got > 0.0:
        # Any data in a flight makes it effective (eq. 5; counted when it comes back).
        uav_hit[worldid, uavid] = 1


def collect(m: Model, d: Data) -> None:
    """UAVs that flew or hovered this slot (not blocked, not rejected) collect from the
    sensors in range; fills ``d.uav_got`` (W, N)."""
    dev = d.d.device
    wp.launch(_collect_sensors, dim=(d.num_worlds, m.params.num_sensors),
              inputs=[m.params, m.sensor_pos, d.uav_pos, d.uav_collects, d.d],
              outputs=[d.share], device=dev)
    wp.launch(_collect_uavs, dim=(d.num_worlds, m.params.num_uavs),
              inputs=[m.params, m.sensor_pos, d.uav_pos, d.uav_collects, d.share, d.uav_hit],
              outputs=[d.uav_got], device=dev)
