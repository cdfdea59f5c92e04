"""Models: shapes, masks, E-Comm equivariance, PPO loss sanity."""

import math

import pytest
import torch

from garl_warp.env import make_env
from garl_warp.models import METHODS, EComm, MemoryFeature, UAVPolicy, UGVGraph, UGVPolicy, structure_features
from garl_warp.models.ugv_base import Encoding
from garl_warp.training.config import TrainConfig
from garl_warp.training.ppo import masked_gae, ppo_loss


@pytest.fixture(scope="module")
def env():
    e = make_env("kaist-like", num_worlds=3, seed=0)
    e.reset()
    g = torch.Generator().manual_seed(0)
    for _ in range(4):
        e.step(e.random_action(g))
    return e


@pytest.mark.parametrize("method", METHODS)
def test_ugv_policy_shapes_and_masks(env, method):
    torch.manual_seed(0)
    p = UGVPolicy(UGVGraph.from_env(env), method, hidden=16)
    obs = {k: v.clone() for k, v in env.obs.items()}
    can = torch.ones(3, 4, dtype=torch.bool)
    can[0, 1] = False
    a, logp, value, state = p.act(obs, can, p.initial_state(3, 4))
    assert state == {}
    assert a["release"].shape == (3, 4) and a["target"].shape == (3, 4)
    assert logp.shape == value.shape == (3, 4)
    assert a["release"][0, 1] == 0  # masked release is never sampled
    assert ((a["target"] >= 0) & (a["target"] < env.num_stops)).all()
    lp2, ent, v2, aux = p.evaluate(obs, can, a, state)
    torch.testing.assert_close(lp2, logp)
    assert (ent >= 0).all() and float(aux) == 0.0


@pytest.mark.parametrize("positions", [True, False])
def test_stop_coordinates_reach_the_policy_only_when_asked(env, positions):
    # garl-no-e: the stop coordinates enter only through the node features (eq. 9b), so
    # with ugv_stop_positions off, moving every stop leaves the encoding unchanged.
    graph = UGVGraph.from_env(env)
    moved = UGVGraph(graph.stop_pos.flip(0), graph.sp_dist, graph.adjacency, graph.scale,
                     graph.data_norm)
    outs = []
    for g in (graph, moved):
        torch.manual_seed(0)
        p = UGVPolicy(g, "garl-no-e", hidden=16, stop_positions=positions)
        outs.append(p.features({k: v.clone() for k, v in env.obs.items()})[0])
    assert torch.equal(outs[0], outs[1]) != positions
    cfg = TrainConfig(method="garl", hidden=16, ugv_stop_positions=positions)
    from garl_warp.models.registry import build_ugv_policy

    built = build_ugv_policy("garl", graph, env.num_ugvs, cfg)
    assert built.stop_positions is positions


@pytest.mark.parametrize("on", [True, False])
def test_stop_free_input_reaches_the_policy_only_when_asked(env, on):
    # Marking some stops as inside an obstacle changes the encoding iff the input is on;
    # the flag is the campus's (a non-persistent buffer), so the state_dict keys stay.
    from dataclasses import replace

    from garl_warp.models.registry import build_ugv_policy

    graph = UGVGraph.from_env(env)
    assert graph.stop_free.all()  # kaist-like: every stop free
    blocked = graph.stop_free.clone()
    blocked[::3] = False
    outs, keys = [], []
    for g in (graph, replace(graph, stop_free=blocked)):
        torch.manual_seed(0)
        p = UGVPolicy(g, "garl", hidden=16, stop_free_input=on)
        outs.append(p.features({k: v.clone() for k, v in env.obs.items()})[0])
        keys.append(sorted(p.state_dict()))
    assert torch.equal(outs[0], outs[1]) != on
    torch.manual_seed(0)
    assert keys[0] == sorted(UGVPolicy(graph, "garl", hidden=16).state_dict())
    built = build_ugv_policy("garl", graph, env.num_ugvs,
                             TrainConfig(method="garl", hidden=16, ugv_stop_free_input=on))
    assert built.stop_free_input is on
    with pytest.raises(ValueError, match="ugv_stop_free_input: method 'dgn'"):
        TrainConfig(method="dgn", ugv_stop_free_input=True).resolved()


def test_stay_needs_release_masks_the_own_stop_only_where_release_is_impossible(env):
    from garl_warp.models.registry import build_ugv_policy

    graph, U, B = UGVGraph.from_env(env), env.num_ugvs, env.num_stops
    policies = {}
    for on in (False, True):
        torch.manual_seed(0)
        cfg = TrainConfig(method="garl", hidden=16, ugv_stay_needs_release=on)
        policies[on] = build_ugv_policy("garl", graph, U, cfg)
    assert [p.stay_needs_release for p in policies.values()] == [False, True]
    obs = {k: v.clone() for k, v in env.obs.items()}
    can, tm = env.info["ugv_can_release"].clone(), env.info["ugv_target_mask"].clone()
    # Every stop of a procedural campus lets UAVs take off: the option changes nothing.
    assert bool(env.stop_free.all())
    off, on = (policies[k].heads(obs, can, {}, tm) for k in (False, True))
    assert all(torch.equal(off[k], on[k]) for k in off)
    # An idle UGV at a stop where it cannot release, with a neighbour in reach: its own
    # stop is masked; one with no other target keeps it; the rest of the mask is the env's.
    own = int(obs["ugv_stop"][0, 0])
    nbr = int(torch.nonzero(graph.adjacency[own] & (torch.arange(B) != own))[0, 0])
    stuck, alone = torch.zeros_like(tm), torch.zeros_like(tm)
    stuck[0, 0, [own, nbr]] = True
    alone[0, 0, own] = True
    blocked = can.clone()
    blocked[0, 0] = False
    m = policies[True].target_mask(obs, blocked, stuck)
    assert not m[0, 0, own] and m[0, 0, nbr] and int(m.sum()) == 1
    assert torch.equal(policies[True].target_mask(obs, blocked, alone), alone)
    assert torch.equal(policies[True].target_mask(obs, can | True, stuck), stuck)
    assert policies[False].target_mask(obs, blocked, stuck) is stuck
    logits = policies[True].heads(obs, blocked, {}, stuck)["target"].detach()
    assert float(logits[0, 0, own]) < -1e8 and float(logits[0, 0, nbr]) > -1e8
    with pytest.raises(ValueError, match="ugv_stay_needs_release: method 'maddpg'"):
        TrainConfig(method="maddpg", ugv_stay_needs_release=True).resolved()


@pytest.mark.parametrize("method", ["garl", "dgn"])
def test_targets_need_release_masks_stops_inside_obstacles_where_others_are_in_reach(env, method):
    from garl_warp.models.registry import build_ugv_policy

    graph, U, B = UGVGraph.from_env(env), env.num_ugvs, env.num_stops
    policies = {}
    for on in (False, True):
        torch.manual_seed(0)
        cfg = TrainConfig(method=method, hidden=16, ugv_targets_need_release=on)
        policies[on] = build_ugv_policy(method, graph, U, cfg)
    assert [p.targets_need_release for p in policies.values()] == [False, True]
    # The campus's stops, not the run's: no new key in a checkpoint.
    assert "release_stops" not in policies[True].state_dict()
    obs = {k: v.clone() for k, v in env.obs.items()}
    can, tm = env.info["ugv_can_release"].clone(), env.info["ugv_target_mask"].clone()
    # Every stop of a procedural campus lets UAVs take off: the option changes nothing.
    assert bool(env.stop_free.all()) and bool(policies[True].release_stops.all())
    off, on = (policies[k].heads(obs, can, {}, tm) for k in (False, True))
    assert all(torch.equal(off[k], on[k]) for k in off)
    # Stops 0-2 inside an obstacle: masked where the UGV has another target; a UGV whose
    # every target is such a stop keeps the env's mask.
    pol = policies[True]
    pol.release_stops = torch.ones(B, dtype=torch.bool)
    pol.release_stops[:3] = False
    m = pol.target_mask(obs, can, tm)
    has_free = (tm & pol.release_stops).any(-1)
    assert torch.equal(m[has_free], (tm & pol.release_stops)[has_free])
    assert torch.equal(m[~has_free], tm[~has_free])
    only_blocked = torch.zeros_like(tm)
    only_blocked[..., :3] = True
    assert torch.equal(pol.target_mask(obs, can, only_blocked), only_blocked)
    logits = pol.heads(obs, can, {}, tm)["target"].detach()
    assert bool((logits[has_free][:, :3] < -1e8).all())
    with pytest.raises(ValueError, match="ugv_targets_need_release: method 'maddpg'"):
        TrainConfig(method="maddpg", ugv_targets_need_release=True).resolved()


def test_memory_scale_is_the_authors_largest_count_or_our_mean(env):
    mean, top = UGVGraph.from_env(env), UGVGraph.from_env(env, "max")
    counts = torch.as_tensor(env.static.reach_start).diff().float()
    assert top.data_norm == env.memory_norm == env.cfg.data_max * float(counts.max())
    assert mean.data_norm == pytest.approx(env.cfg.data_max * float(counts.mean()))
    # At the start (memory at its optimistic maximum) "max" features lie in [0, 1] and
    # reach 1 at the richest stop; "mean" ones average 1.
    mem = env.cfg.data_max * counts
    assert float((mem / top.data_norm).max()) == pytest.approx(1.0)
    assert float((mem / mean.data_norm).mean()) == pytest.approx(1.0)
    # "relative": each observation over its own largest known entry, floored at one full
    # sensor; unknown entries keep the (negative) masking constant.
    rel = MemoryFeature(UGVGraph.from_env(env, "relative"))
    unknown = -1.0
    obs = torch.stack([mem, mem / 10, torch.where(counts > 0, unknown, mem)])
    out = rel(obs)
    torch.testing.assert_close(out[0], mem / mem.max())
    torch.testing.assert_close(out[1], mem / 10 / max(float(mem.max()) / 10, env.cfg.data_max))
    assert bool((out[2][counts > 0] == unknown).all())
    torch.testing.assert_close(MemoryFeature(top)(obs[:1])[0], mem / top.data_norm)
    with pytest.raises(ValueError, match="memory_scale 'median'"):
        UGVGraph.from_env(env, "median")
    with pytest.raises(ValueError, match="TrainConfig.ugv_memory_scale 'median'"):
        TrainConfig(ugv_memory_scale="median").resolved()
    with pytest.raises(ValueError, match="ugv_stop_positions False: method 'dgn'"):
        TrainConfig(method="dgn", ugv_stop_positions=False).resolved()


def test_uav_policy_shapes(env):
    p = UAVPolicy(env.cfg.crop_cells)
    crop, vec = env.obs["uav_crop"].flatten(0, 1), env.obs["uav_vec"].flatten(0, 1)
    move, logp, value = p.act(crop, vec)
    assert move.shape == (24, 2) and logp.shape == value.shape == (24,)
    lp2, ent, _ = p.evaluate(crop, vec, move)
    torch.testing.assert_close(lp2, logp)


def test_structure_features_multi_centre():
    d = torch.tensor([[0.0, 100.0, 900.0], [100.0, 0.0, 800.0], [900.0, 800.0, 0.0]])
    s = structure_features(d, torch.tensor([[0, 2]]), torch.tensor([0]), 500.0, 100.0)
    # own centre: 1/(0+1), 1/(1+1), 0 (beyond q); minus the other UGV's (at stop 2): 0, 0, 1.
    torch.testing.assert_close(s, torch.tensor([[1.0, 0.5, -1.0]]))


def _rotation(theta):
    c, s = math.cos(theta), math.sin(theta)
    return torch.tensor([[c, -s], [s, c]])


def test_ecomm_equivariance():
    torch.manual_seed(0)
    m = EComm(8, layers=3, g_max=0.05)
    h = torch.randn(2, 4, 8)
    g = torch.rand(2, 4, 2)
    stops = torch.rand(30, 2)
    R, t = _rotation(0.7), torch.tensor([0.3, -1.2])
    h1, z1, g1 = m(h, g, stops)
    h2, z2, g2 = m(h, g @ R.T + t, stops @ R.T + t)
    torch.testing.assert_close(h2, h1, atol=1e-5, rtol=1e-5)  # invariant features
    torch.testing.assert_close(z2, z1, atol=1e-5, rtol=1e-5)  # invariant stop preference
    torch.testing.assert_close(g2, g1 @ R.T + t, atol=1e-5, rtol=1e-5)  # equivariant target


def test_ugv_action_distribution_invariant_given_encoder_features(env):
    """The communication and heads leave the action distribution unchanged when every UGV
    and stop position is rotated and translated together (MC-GCN features held fixed)."""
    torch.manual_seed(1)
    p = UGVPolicy(UGVGraph.from_env(env), "garl", hidden=16)
    W, U, B = 3, 4, env.num_stops
    h = torch.randn(W, U, 16)
    nodes = torch.randn(W, U, B, 16)
    g = torch.rand(W, U, 2)
    R, t = _rotation(-1.1), torch.tensor([2.0, 0.5])
    can = torch.ones(W, U, dtype=torch.bool)
    ha, za, _ = p.ecomm(h, g, p.stop_pos)
    hb, zb, _ = p.ecomm(h, g @ R.T + t, p.stop_pos @ R.T + t)
    ra, ta, _, va = p.distributions(Encoding(ha, nodes, za), can, None)
    rb, tb, _, vb = p.distributions(Encoding(hb, nodes, zb), can, None)
    torch.testing.assert_close(ra.probs, rb.probs, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(ta.probs, tb.probs, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(va, vb, atol=1e-5, rtol=1e-5)


def test_zero_advantage_gives_zero_policy_gradient():
    torch.manual_seed(0)
    logits = torch.randn(16, 5, requires_grad=True)
    a = torch.randint(0, 5, (16,))
    logp = torch.log_softmax(logits, -1).gather(1, a[:, None]).squeeze(1)
    d = ppo_loss(logp, logp.detach() + 0.1, torch.zeros(16), torch.zeros(16), torch.zeros(16),
                 torch.zeros(16), torch.zeros(16), torch.ones(16), TrainConfig())
    d["policy"].backward()
    assert torch.count_nonzero(logits.grad) == 0


def test_masked_gae_credits_delayed_reward_to_the_decision():
    # One agent decides at t=0 (release) and t=3; its release reward arrives at t=2.
    r = torch.tensor([0.0, 0.0, 5.0, 0.0, 1.0])[:, None]
    v = torch.zeros(5, 1)
    acted = torch.tensor([True, False, False, True, False])[:, None]
    end = torch.zeros(1)
    adv, ret = masked_gae(r, v, acted, end, gamma=1.0, lam=1.0)
    assert adv[:, 0].tolist() == [6.0, 0.0, 0.0, 1.0, 0.0]
    adv, _ = masked_gae(r, v, acted, end, gamma=0.5, lam=1.0)
    assert adv[0, 0].item() == pytest.approx(5.0 + 0.5 * 1.0)
