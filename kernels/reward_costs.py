"""Stage 5b: our costs on the rewards (``EnvConfig.release_cost``, ``uav_energy_cost``),
once the authors' rewards of the slot are known (stages 4 and 5) and before the returns
add them up (stage 6). At 0 and 0 the authors' rewards pass unchanged."""

import warp as wp

from .types import Data, Model, Params

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _reward_costs(
    # Model:
    params: Params,
    # Data in:
    t_in: wp.array(dtype=wp.int32),
    ugv_released_now_in: wp.array2d(dtype=wp.int32),
    uav_energy_start_in: wp.array2d(dtype=wp.float32),
    uav_energy_in: wp.array2d(dtype=wp.float32),
    # Data in/out:
    ugv_reward: wp.array2d(dtype=wp.float32),
    uav_reward: wp.array2d(dtype=wp.float32),
):
    worldid, ugvid = wp.tid()
    if ugv_released_now_in[worldid, ugvid] != 0:
        # Charged in the slot of the decision; the release's own reward comes at its end.
        ugv_reward[worldid, ugvid] = ugv_reward[worldid, ugvid] - params.release_cost
    if t_in[worldid] + 1 >= params.episode_slots:
        # The world resets after this slot, its batteries full: the slot ends with no fall.
        return
    v0 = ugvid * params.uavs_per_ugv
    for k in range(params.uavs_per_ugv):
        v = v0 + k
        # The battery's fall over the slot: a recharge (a recall, a return on an empty
        # battery) ends the slot full, so it costs nothing.
        spent = wp.max(uav_energy_start_in[worldid, v] - uav_energy_in[worldid, v], 0.0)
        uav_reward[worldid, v] = uav_reward[worldid, v] - params.uav_energy_cost * spent


def reward_costs(m: Model, d: Data) -> None:
    """Take the release cost from ``d.ugv_reward`` (W, U) and the energy cost from
    ``d.uav_reward`` (W, N)."""
    wp.launch(_reward_costs, dim=(d.num_worlds, m.params.num_ugvs),
              inputs=[m.params, d.t, d.ugv_released_now, d.uav_energy_start, d.uav_energy],
              outputs=[d.ugv_reward, d.uav_reward], device=d.d.device)
