"""Stage 4: UAV rewards (eq. 13) with the fairness of this slot (eq. 13b); the UGV reward
of a finished release (eq. 12) is shaped alike."""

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


@wp.func
def ugv_release_reward(params: Params, xi: float, data: float, spent: float, hits: int) -> float:
    """Eq. 12: the raw data of the release (paper-text), or the authors' shaping
    clip(f xi D / (E + eps), 0, clip) - penalty * hits / V'."""
    if params.paper_text != 0:
        return data * params.ugv_reward_scale
    r = params.ugv_reward_factor * xi * (params.reward_data_unit * data) / (
        spent + params.reward_eps)
    r = wp.min(wp.max(r, 0.0), params.ugv_reward_clip)
    r = r - params.ugv_crash_penalty * float(hits) / float(params.uavs_per_ugv)
    return r * params.ugv_reward_scale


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
    xi_out: wp.array(dtype=wp.float32),
):
    worldid = wp.tid()
    xi = jain(params, d0_in, d_in, worldid)
    xi_out[worldid] = xi
    for v in range(params.num_uavs):
        if uav_acted_in[worldid, v] != 0:
            r = params.uav_reward_factor * xi * (params.reward_data_unit * uav_got_in[
                worldid, v]) / (params.eta * uav_moved_in[worldid, v] + params.reward_eps)
            r = wp.min(wp.max(r, 0.0), params.uav_reward_clip)
            if uav_crash_in[worldid, v] != 0:
                r = r - params.crash_penalty
            uav_reward_out[worldid, v] = r * params.uav_reward_scale


def uav_rewards(m: Model, d: Data) -> None:
    """Fill ``d.uav_reward`` (W, N) for the UAVs that flew this slot and ``d.xi`` (W,)."""
    wp.launch(_uav_rewards, dim=d.num_worlds,
              inputs=[m.params, d.d0, d.d, d.uav_acted, d.uav_got, d.uav_moved, d.uav_crash],
              outputs=[d.uav_reward, d.xi], device=d.d.device)
