"""Stage 6: slot counter, running returns and, at T, the episode metrics (eq. 3-7, with
both betas: the authors' code's and eq. 6)."""

import warp as wp

from .rewards import jain, ugv_release_reward
from .types import Data, Model, Params

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _episode_step(
    # Model:
    params: Params,
    # Data in:
    d0_in: wp.array2d(dtype=wp.float32),
    d_in: wp.array2d(dtype=wp.float32),
    xi_in: wp.array(dtype=wp.float32),
    ugv_waiting_in: wp.array2d(dtype=wp.int32),
    ugv_acc_in: wp.array2d(dtype=wp.float32),
    ugv_spent_in: wp.array2d(dtype=wp.float32),
    ugv_hits_in: wp.array2d(dtype=wp.int32),
    uav_rls_in: wp.array2d(dtype=wp.int32),
    uav_eff_in: wp.array2d(dtype=wp.int32),
    uav_used_in: wp.array2d(dtype=wp.float32),
    uav_recharged_in: wp.array2d(dtype=wp.float32),
    uav_reward_in: wp.array2d(dtype=wp.float32),
    # Data in/out:
    t: wp.array(dtype=wp.int32),
    ugv_reward: wp.array2d(dtype=wp.float32),
    ret_ugv: wp.array(dtype=wp.float32),
    ret_uav: wp.array(dtype=wp.float32),
    # Data out:
    done_out: wp.array(dtype=wp.int32),
    ep_psi_out: wp.array(dtype=wp.float32),
    ep_xi_out: wp.array(dtype=wp.float32),
    ep_zeta_out: wp.array(dtype=wp.float32),
    ep_beta_out: wp.array(dtype=wp.float32),
    ep_lambda_out: wp.array(dtype=wp.float32),
    ep_beta6_out: wp.array(dtype=wp.float32),
    ep_lambda6_out: wp.array(dtype=wp.float32),
    ep_ret_ugv_out: wp.array(dtype=wp.float32),
    ep_ret_uav_out: wp.array(dtype=wp.float32),
):
    worldid = wp.tid()
    slot = t[worldid] + 1
    t[worldid] = slot
    last = slot >= params.episode_slots
    su = float(0.0)
    for u in range(params.num_ugvs):
        if last and ugv_waiting_in[worldid, u] != 0:
            # The task ends with a release under way: it earns what it collected so far,
            # added to the release cost when the release began in this very slot.
            ugv_reward[worldid, u] = ugv_reward[worldid, u] + ugv_release_reward(
                params, xi_in[worldid], ugv_acc_in[worldid, u], ugv_spent_in[worldid, u],
                ugv_hits_in[worldid, u])
        su = su + ugv_reward[worldid, u]
    sv = float(0.0)
    for v in range(params.num_uavs):
        sv = sv + uav_reward_in[worldid, v]
    r_ugv = ret_ugv[worldid] + su / float(params.num_ugvs)
    r_uav = ret_uav[worldid] + sv / float(params.num_uavs)
    ret_ugv[worldid] = r_ugv
    ret_uav[worldid] = r_uav
    if not last:
        done_out[worldid] = 0
        return
    done_out[worldid] = 1
    left = float(0.0)
    total = float(0.0)
    for p in range(params.num_sensors):
        left = left + d_in[worldid, p]
        total = total + d0_in[worldid, p]
    psi = 1.0 - left / total
    xi = jain(params, d0_in, d_in, worldid)
    rls = int(0)
    eff = int(0)
    used = float(0.0)
    charged = float(0.0)
    for v in range(params.num_uavs):
        rls += uav_rls_in[worldid, v]
        eff += uav_eff_in[worldid, v]
        used = used + uav_used_in[worldid, v]
        charged = charged + uav_recharged_in[worldid, v]
    zeta = float(0.0)
    if rls > 0:
        zeta = float(eff) / float(rls)
    beta = used / params.energy_cap
    beta6 = used / (float(params.num_uavs) * params.uav_battery + charged)
    lam = psi * xi * zeta / (beta + params.metric_eps)
    lam6 = psi * xi * zeta / (beta6 + params.metric_eps)
    if params.paper_text != 0:
        beta = beta6
        lam = lam6
    ep_psi_out[worldid] = psi
    ep_xi_out[worldid] = xi
    ep_zeta_out[worldid] = zeta
    ep_beta_out[worldid] = beta
    ep_lambda_out[worldid] = lam
    ep_beta6_out[worldid] = beta6
    ep_lambda6_out[worldid] = lam6
    ep_ret_ugv_out[worldid] = r_ugv
    ep_ret_uav_out[worldid] = r_uav


def episode_step(m: Model, d: Data) -> None:
    """Advance the slot counter; where the episode ends, set ``d.done`` and the metrics."""
    wp.launch(_episode_step, dim=d.num_worlds,
              inputs=[m.params, d.d0, d.d, d.xi, d.ugv_waiting, d.ugv_acc, d.ugv_spent,
                      d.ugv_hits, d.uav_rls, d.uav_eff, d.uav_used, d.uav_recharged,
                      d.uav_reward, d.t, d.ugv_reward, d.ret_ugv, d.ret_uav],
              outputs=[d.done, d.ep_psi, d.ep_xi, d.ep_zeta, d.ep_beta, d.ep_lambda,
                       d.ep_beta6, d.ep_lambda6, d.ep_ret_ugv, d.ep_ret_uav],
              device=d.d.device)
