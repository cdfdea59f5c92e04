"""Stage 4: UAV rewards (eq. 13) with the fairness of this slot (eq. 13b)."""

import warp as wp

from .types import Data, Model, Params

wp.set_module_options({"enable_backward": False})


@wp.func
def jain(params: Params, d0: wp.array2d(dtype=wp.float32), d: wp.array2d(dtype=wp.float32),
         worldid: int) -> float:
    """Jain's index over per-sensor collected fractions (eq. 4), summed in sensor order."""
    s1 = float(0.0)
    s2 = float(0.0)
    for p in range(params.num_sensors):
        f = (d0[worldid, p] - d[worldid, p]) / d0[worldid, p]
        s1 = s1 + f
        s2 = s2 + f * f
    return s1 * s1 / (float(params.num_sensors) * s2 + params.metric_eps)


@wp.kernel
def _uav_rewards(
    # Model:
    params: Params,
    # Data in:
    d0_in: wp.array2d(dtype=wp.float32),
    d_in: wp.array2d(dtype=wp.float32),
    uav_acted_in: wp.array2d(dtype=wp.int32),
    uav_got_in: wp.array2d(dtype=wp.float32),
    uav_moved_in: wp.array2d(dtype=wp.float32),
    uav_crash_in: wp.array2d(dtype=wp.int32),
    # Data out:
    uav_reward_out: wp.array2d(dtype=wp.float32),
):
    worldid = wp.tid()
    xi = jain(params, d0_in, d_in, worldid)
    for v in range(params.num_uavs):
        if uav_acted_in[worldid, v] != 0:
            r = xi * uav_got_in[worldid, v] / (params.eta * uav_moved_in[worldid, v]
                                              + params.reward_eps)
            r = wp.min(wp.max(r, 0.0), params.uav_reward_clip)
            if uav_crash_in[worldid, v] != 0:
                r = r - params.crash_penalty
            uav_reward_out[worldid, v] = r * params.uav_reward_scale


def uav_rewards(m: Model, d: Data) -> None:
    """Fill ``d.uav_reward`` (W, N) for the UAVs that flew this slot."""
    wp.launch(_uav_rewards, dim=d.num_worlds,
              inputs=[m.params, d.d0, d.d, d.uav_acted, d.uav_got, d.uav_moved, d.uav_crash],
              outputs=[d.uav_reward], device=d.d.device)
