"""The Warp kernels and the torch backend against the NumPy reference: same seeds, same
actions, same worlds, under both semantics presets."""

import numpy as np
import pytest
import torch

from garl_warp.env import make_env

from .conftest import DEVICES, shared_map

OBS_KEYS = ("ugv_memory", "ugv_stop", "ugv_pos", "uav_crop", "uav_vec", "time_left")
STATE_KEYS = ("ugv_pos", "ugv_stop", "ugv_waiting", "uav_pos", "uav_energy", "uav_released",
              "uav_window", "sensor_data", "sensor_data0", "memory", "sensor_memory", "t",
              "episode")
FLAG_KEYS = ("ugv_acted", "uav_acted", "ugv_can_act", "ugv_can_release", "ugv_target_mask")
# float32 on both sides in the same order of operations: CPU agrees bit for bit; CUDA may
# fuse multiply-adds, so positions and data agree to a few ulps there.
ATOL = {"cpu": 0.0, "cuda": 1e-3}


def _biased_actions(env, g, release_p=0.35):
    a = env.random_action(g)
    a["ugv_release"] = (torch.rand(a["ugv_release"].shape, generator=g) < release_p).long()
    return {k: v.to(env.device) for k, v in a.items()}


def run_parity(map_src, device, steps, worlds=3, **cfg):
    we = make_env(map_src, num_worlds=worlds, seed=7, backend="warp", device=device,
                  validate=True, **cfg)
    ne = make_env(we.map, num_worlds=worlds, seed=7, backend="numpy", **cfg)
    tol = ATOL[torch.device(device).type]
    o1, o2 = we.reset(), ne.reset()
    for k in OBS_KEYS:
        np.testing.assert_allclose(o1[k].cpu().float(), o2[k].float(), atol=tol, err_msg=k)
    g = torch.Generator().manual_seed(3)
    episodes = 0
    idle_uavs_of_waiting_ugvs = 0
    Vp = we.cfg.uavs_per_ugv
    for step in range(steps):
        a = _biased_actions(we, g)
        r1, r2 = we.step(a), ne.step({k: v.cpu() for k, v in a.items()})
        for k in OBS_KEYS:
            np.testing.assert_allclose(r1[0][k].cpu().float(), r2[0][k].float(), atol=tol,
                                       err_msg=f"obs {k} at step {step}")
        for k in ("ugv", "uav"):
            np.testing.assert_allclose(r1[1][k].cpu(), r2[1][k], atol=max(tol, 1e-6),
                                       err_msg=f"reward {k} at step {step}")
        assert torch.equal(r1[2].cpu(), r2[2]), step
        for k in FLAG_KEYS:
            assert torch.equal(r1[4][k].cpu(), r2[4][k]), (k, step)
        waiting = ~r2[4]["ugv_acted"].repeat_interleave(Vp, dim=1)
        idle_uavs_of_waiting_ugvs += int((waiting & ~r2[4]["uav_acted"]).sum())
        s1, s2 = we.state, ne.state
        for k in STATE_KEYS:
            np.testing.assert_allclose(s1[k].cpu().float(), s2[k].float(), atol=tol,
                                       err_msg=f"state {k} at step {step}")
        if bool(r1[2].any()):
            episodes += 1
            for k, v in r1[4]["episode"].items():
                np.testing.assert_allclose(v.cpu(), r2[4]["episode"][k], rtol=1e-4, atol=1e-5,
                                           err_msg=f"metric {k}")
            for k in OBS_KEYS[:2] + OBS_KEYS[3:]:
                np.testing.assert_allclose(r1[4]["final_obs"][k].cpu().float(),
                                           r2[4]["final_obs"][k].float(), atol=tol,
                                           err_msg=f"final obs {k}")
    return {"episodes": episodes, "idle_uavs_of_waiting_ugvs": idle_uavs_of_waiting_ugvs}


@pytest.mark.parametrize("device", DEVICES)
def test_parity_builtin(device):
    out = run_parity("kaist-like", device, steps=200, episode_slots=40)
    assert out["episodes"] == 5


@pytest.mark.parametrize("device", DEVICES)
def test_parity_paper_text(device):
    out = run_parity("kaist-like", device, steps=90, episode_slots=30, semantics="paper-text",
                     data_redraw=True)
    assert out["episodes"] == 3


@pytest.mark.parametrize("device", DEVICES)
def test_parity_ucla_like_more_agents(device):
    run_parity("ucla-like", device, steps=60, worlds=2, num_ugvs=3, uavs_per_ugv=3,
               episode_slots=25, release_slots=4)


@pytest.mark.parametrize("device", DEVICES)
def test_parity_early_battery_return(device):
    """A 3 kJ battery empties within a 15-slot window: a UAV back on board early while
    its UGV still waits must not count as acting."""
    out = run_parity("kaist-like", device, steps=60, worlds=3, episode_slots=30,
                     release_slots=15, uav_battery=3.0)
    assert out["idle_uavs_of_waiting_ugvs"] > 0


@pytest.mark.parametrize("device", DEVICES)
def test_parity_real_kaist(device):
    src = shared_map("kaist")
    run_parity(str(src), device, steps=60, worlds=2, episode_slots=30, num_sensors=138)


TORCH_TOL = 2e-3  # torch sums in its own order: float32 rounding, not bit-exact


@pytest.mark.parametrize("semantics", ["authors", "paper-text"])
def test_torch_backend_matches_reference(semantics):
    """The pure-torch backend against the NumPy reference (same seeds and actions)."""
    te = make_env("kaist-like", num_worlds=3, seed=7, backend="torch", episode_slots=30,
                  semantics=semantics)
    ne = make_env(te.map, num_worlds=3, seed=7, backend="numpy", episode_slots=30,
                  semantics=semantics)
    o1, o2 = te.reset(), ne.reset()
    for k in OBS_KEYS:
        np.testing.assert_allclose(o1[k].float(), o2[k].float(), atol=TORCH_TOL, err_msg=k)
    g = torch.Generator().manual_seed(3)
    done_seen = False
    for step in range(70):
        a = _biased_actions(te, g)
        r1, r2 = te.step(a), ne.step(a)
        for k in OBS_KEYS:
            np.testing.assert_allclose(r1[0][k].float(), r2[0][k].float(), atol=TORCH_TOL,
                                       err_msg=f"obs {k} at step {step}")
        for k in ("ugv", "uav"):
            np.testing.assert_allclose(r1[1][k], r2[1][k], atol=TORCH_TOL, err_msg=k)
        s1, s2 = te.state, ne.state
        for k in STATE_KEYS:
            np.testing.assert_allclose(s1[k].float(), s2[k].float(), atol=TORCH_TOL,
                                       err_msg=f"state {k} at step {step}")
        for k in FLAG_KEYS:
            assert torch.equal(r1[4][k], r2[4][k]), (k, step)
        if bool(r1[2].any()):
            done_seen = True
            for k, v in r1[4]["episode"].items():
                np.testing.assert_allclose(v, r2[4]["episode"][k], rtol=1e-3, atol=1e-4,
                                           err_msg=f"metric {k}")
    assert done_seen


@pytest.mark.parametrize("costs", [(0.0, 0.0), (0.7, 3.5)])
def test_reward_costs_bit_exact(costs):
    """Our reward costs (both 0: the authors' reward) on Warp-cpu against the reference bit
    for bit, the torch backend to rounding; a 3 kJ battery brings UAVs back early, so slots
    that end recharged are among them, and two episodes end."""
    kw = dict(num_worlds=3, seed=7, episode_slots=25, release_slots=15, uav_battery=3.0,
              release_cost=costs[0], uav_energy_cost=costs[1])
    we = make_env("kaist-like", backend="warp", **kw)
    te = make_env(we.map, backend="torch", **kw)
    ne = make_env(we.map, backend="numpy", **kw)
    for e in (we, te, ne):
        e.reset()
    g = torch.Generator().manual_seed(3)
    charged = ends = 0  # releases that cost their UGV f x release_cost in that slot
    for step in range(60):
        a = _biased_actions(we, g)
        (_, r1, t1, *_), (_, r2, *_), (_, r3, *_) = (e.step(a) for e in (we, te, ne))
        for k in ("ugv", "uav"):
            np.testing.assert_array_equal(r1[k].numpy(), r3[k].numpy(), err_msg=f"{k} {step}")
            np.testing.assert_allclose(r2[k], r3[k], atol=TORCH_TOL, err_msg=f"{k} {step}")
        charged += int((r3["ugv"] == -np.float32(costs[0] * we.cfg.ugv_reward_factor)).sum())
        ends += int(t1.any())
    assert ends == 2 and (charged > 0 or costs[0] == 0)


@pytest.mark.parametrize("backend", ["warp", "torch", "numpy"])
def test_reward_costs_are_the_old_trainer_shaping(backend):
    """The costs the trainer used to take from the env's rewards are the world's now, to
    the bit: stepped with the same actions, the default world's rewards are the authors'
    (both costs 0) less f x release_cost for each release decided and made (``release &
    can_release & ugv_acted``) and less uav_energy_cost x the battery's fall over the slot
    (before minus after the step, at least 0) for every UAV."""
    kw = dict(num_worlds=3, seed=7, backend=backend, episode_slots=25, release_slots=15,
              uav_battery=3.0)
    shaped = make_env("kaist-like", **kw)
    plain = make_env(shaped.map, release_cost=0.0, uav_energy_cost=0.0, **kw)
    assert (shaped.cfg.release_cost, shaped.cfg.uav_energy_cost) == (1.0, 2.0)
    cost = shaped.cfg.release_cost * shaped.cfg.ugv_reward_factor
    shaped.reset()
    plain.reset()
    g = torch.Generator().manual_seed(3)
    seen = {"release": 0, "spent": 0, "end": 0}
    for step in range(60):
        a = _biased_actions(shaped, g)
        can = plain.info["ugv_can_release"].clone()
        before = plain.state["uav_energy"].clone()
        r1 = {k: v.clone() for k, v in shaped.step(a)[1].items()}
        _, r0, term, _, info = plain.step(a)
        released = a["ugv_release"].bool() & can & info["ugv_acted"]
        spent = (before - plain.state["uav_energy"]).clamp(min=0.0)
        assert torch.equal(r1["ugv"], r0["ugv"] - cost * released.float()), step
        assert torch.equal(r1["uav"], r0["uav"] - 2.0 * spent), step
        seen["release"] += int(released.sum())
        seen["spent"] += int((spent > 0).sum())
        seen["end"] += int(term.any())
    assert seen["release"] > 0 and seen["spent"] > 0 and seen["end"] == 2


@pytest.mark.parametrize("redraw", [False, True])
@pytest.mark.parametrize("backend", ["warp", "torch", "numpy"])
def test_per_slice_seeds_draw_what_lone_runs_draw(backend, redraw):
    """A batch with seeds (3, 5, 11) holds in slice r exactly the worlds a batch of its own
    with seed r draws (a population of runs in one env), episode after episode."""
    seeds, per = (3, 5, 11), 2
    env = make_env("kaist-like", num_worlds=per * len(seeds), seed=seeds, backend=backend,
                   data_redraw=redraw, world_offset=1)
    alone = [make_env(env.map, num_worlds=per, seed=s, backend=backend, data_redraw=redraw,
                      world_offset=1) for s in seeds]
    for episode in (0, 4):
        env.reset(episode=episode)
        d0 = env.state["sensor_data0"].cpu().clone()
        for r, e in enumerate(alone):
            e.reset(episode=episode)
            torch.testing.assert_close(d0[r * per:(r + 1) * per],
                                       e.state["sensor_data0"].cpu(), rtol=0, atol=0)
    assert not torch.equal(d0[:per], d0[per:2 * per])
    with pytest.raises(ValueError, match="multiple"):
        make_env(env.map, num_worlds=5, seed=seeds, backend=backend)
