"""Every IPPO method of the registry: shapes, masks, log-prob consistency, gradients,
recurrent state; and what each baseline claims (IC3Net's gate, AE-Comm's
reconstruction, GAT's attention, DGN's neighbours)."""

import pytest
import torch

from garl_warp.env import make_env
from garl_warp.models import UGVGraph
from garl_warp.models.baselines import AECommPolicy, GATLayer, IC3NetPolicy
from garl_warp.models.baselines.common import neighbour_table
from garl_warp.models.baselines.dgn import nearest_ugvs
from garl_warp.models.baselines.ic3net import gated_mean
from garl_warp.models.registry import Method, build_ugv_policy, get_method, method_names, register
from garl_warp.training.config import TrainConfig
from garl_warp.training.ppo import ppo_loss

IPPO = method_names("ippo")
RECURRENT = ("cubicmap", "ic3net")
W, U = 3, 4


@pytest.fixture(scope="module")
def env():
    e = make_env("kaist-like", num_worlds=W, seed=0)
    e.reset()
    g = torch.Generator().manual_seed(0)
    for _ in range(4):
        e.step(e.random_action(g))
    return e


@pytest.fixture(scope="module")
def graph(env):
    return UGVGraph.from_env(env)


def _policy(graph, method):
    torch.manual_seed(0)
    return build_ugv_policy(method, graph, U, TrainConfig(hidden=16))


def _warm_state(p, obs, steps=3):
    """The state after a few slots, with every IC3Net gate open (so that every
    parameter is on the gradient path)."""
    can = torch.ones(W, U, dtype=torch.bool)
    state = p.initial_state(W, U)
    with torch.no_grad():
        for _ in range(steps):
            _, _, _, state = p.act(obs, can, state)
    if "gate" in state:
        state["gate"] = torch.ones_like(state["gate"])
    return state


def test_registry_lists_every_method():
    assert set(IPPO) >= {"garl", "garl-no-mc", "garl-no-e", "garl-no-mc-e", "cubicmap", "gam",
                         "gat", "ae-comm", "dgn", "ic3net"}
    for name in IPPO:
        m = get_method(name)
        assert m.description and m.replaces and m.source
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        get_method("nope")
    with pytest.raises(ValueError, match="needs learner"):
        register(Method("x", "learner", "d", "r", "s"))
    m = get_method("maddpg")
    assert m.kind == "learner" and "maddpg" not in IPPO
    with pytest.raises(ValueError, match="has its own learner"):
        build_ugv_policy("maddpg", None, U, TrainConfig())


@pytest.mark.parametrize("method", IPPO)
def test_shapes_masks_and_logp(env, graph, method):
    p = _policy(graph, method)
    obs = {k: v.clone() for k, v in env.obs.items()}
    B = env.num_stops
    can = torch.ones(W, U, dtype=torch.bool)
    can[0, 1] = can[2, 3] = False
    allowed = torch.zeros(W, U, B, dtype=torch.bool)
    allowed[..., :3] = True
    allowed[1, 2] = False
    allowed[1, 2, B - 1] = True
    state0 = p.initial_state(W, U)
    assert bool(p.state_shapes()) == (method in RECURRENT)
    for k, shape in p.state_shapes().items():
        assert state0[k].shape == (W, U, *shape) and not state0[k].any()
    for _ in range(5):
        a, logp, value, state = p.act(obs, can, state0, target_mask=allowed)
        assert set(a) == set(p.action_keys())
        assert all(v.shape == (W, U) for v in a.values())
        assert logp.shape == value.shape == (W, U)
        assert a["release"][0, 1] == 0 and a["release"][2, 3] == 0  # masked release
        assert allowed.gather(2, a["target"].unsqueeze(-1)).all()  # masked target
        assert a["target"][1, 2] == B - 1
        assert {k: v.shape for k, v in state.items()} == {k: v.shape for k, v in state0.items()}
        lp2, ent, v2, aux = p.evaluate(obs, can, a, state0, target_mask=allowed)
        torch.testing.assert_close(lp2, logp)
        torch.testing.assert_close(v2, value)
        assert (ent >= -1e-6).all() and aux.dim() == 0
    det, _, _, _ = p.act(obs, can, state0, deterministic=True, target_mask=allowed)
    assert allowed.gather(2, det["target"].unsqueeze(-1)).all()


@pytest.mark.parametrize("method", IPPO)
def test_runs_under_bfloat16_autocast(env, graph, method):
    """The mixed-precision path the trainer takes on CUDA (checked here with the CPU's
    bfloat16 autocast): acting and evaluating work and stay finite."""
    p = _policy(graph, method)
    obs = {k: v.clone() for k, v in env.obs.items()}
    can = torch.ones(W, U, dtype=torch.bool)
    state = p.initial_state(W, U)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        for _ in range(2):
            a, logp, value, nxt = p.act(obs, can, state)
            lp2, ent, v2, aux = p.evaluate(obs, can, a, state)
            state = nxt
    assert all(torch.isfinite(t.float()).all() for t in (logp, value, lp2, ent, v2, aux))
    assert all(v.dtype == torch.float32 for v in state.values())


@pytest.mark.parametrize("method", IPPO)
def test_one_update_changes_every_parameter(env, graph, method):
    p = _policy(graph, method)
    obs = {k: v.clone() for k, v in env.obs.items()}
    can = torch.ones(W, U, dtype=torch.bool)
    state = _warm_state(p, obs)
    with torch.no_grad():
        a, old_logp, old_v, _ = p.act(obs, can, state)
    before = {n: q.detach().clone() for n, q in p.named_parameters()}
    opt = torch.optim.Adam(p.parameters(), lr=1e-3)
    logp, ent, value, aux = p.evaluate(obs, can, a, state)
    g = torch.Generator().manual_seed(1)
    adv, ret = torch.randn(W, U, generator=g), torch.randn(W, U, generator=g)
    d = ppo_loss(logp, old_logp, adv, value, old_v, ret, ent, torch.ones(W, U),
                 TrainConfig(ent_coef=0.01))
    opt.zero_grad()
    (d["loss"] + aux).backward()
    opt.step()
    unchanged = [n for n, q in p.named_parameters() if torch.equal(q, before[n])]
    assert not unchanged, unchanged


@pytest.mark.parametrize("method", RECURRENT)
def test_recurrent_state_resets_with_the_world(env, graph, method):
    p = _policy(graph, method)
    state = _warm_state(p, {k: v.clone() for k, v in env.obs.items()})
    assert all(v.abs().sum() > 0 for v in state.values())
    done = torch.tensor([False, True, False])
    out = p.reset_state(state, done)
    for k, v in out.items():
        assert not v[1].any(), k
        torch.testing.assert_close(v[[0, 2]], state[k][[0, 2]])


def test_ic3net_gate_decides_what_neighbours_receive(env, graph):
    p = _policy(graph, "ic3net")
    assert isinstance(p, IC3NetPolicy)
    obs = {k: v.clone() for k, v in env.obs.items()}
    state = _warm_state(p, obs)
    h = torch.randn(W, U, 16)
    gate = torch.ones(W, U)
    closed = gate.clone()
    closed[:, 1] = 0.0
    recv_open, recv_closed = gated_mean(h, gate), gated_mean(h, closed)
    torch.testing.assert_close(recv_closed[:, 0], (h[:, 2] + h[:, 3]) / 3)
    torch.testing.assert_close(recv_open[:, 1], recv_closed[:, 1])  # its own gate: no effect
    # Through the policy: UGV 1 closing its gate changes the others' features, not its own.
    open_h = p.encode(obs, {**state, "gate": gate}).h
    closed_h = p.encode(obs, {**state, "gate": closed}).h
    assert not torch.allclose(open_h[:, [0, 2, 3]], closed_h[:, [0, 2, 3]])
    torch.testing.assert_close(open_h[:, 1], closed_h[:, 1])
    # The gate chosen now is what the next slot's state carries.
    a, _, _, nxt = p.act(obs, torch.ones(W, U, dtype=torch.bool), state)
    torch.testing.assert_close(nxt["gate"], a["gate"].float())


def test_ae_comm_reconstruction_falls(env, graph):
    p = _policy(graph, "ae-comm")
    assert isinstance(p, AECommPolicy)
    obs = {k: v.clone() for k, v in env.obs.items()}
    opt = torch.optim.Adam(p.parameters(), lr=3e-3)
    losses = []
    for _ in range(60):
        loss = p.messages(obs)[3]
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0], losses[::10]
    # The speaker learns from the reconstruction alone: the policy's gradient stops at the
    # messages.
    p.zero_grad()
    a, _, value, _ = p.act(obs, torch.ones(W, U, dtype=torch.bool), {})
    value.sum().backward()
    assert all(q.grad is None or not q.grad.any() for q in p.ae_enc.parameters())


def test_gat_attention_sums_to_one_over_real_neighbours():
    adj = torch.zeros(5, 5, dtype=torch.bool)
    for a, b in ((0, 1), (1, 2), (1, 3), (3, 4)):
        adj[a, b] = adj[b, a] = True
    index, valid = neighbour_table(adj)
    assert index.shape == (5, 4)  # self + the largest degree (3)
    assert valid.sum(1).tolist() == [2, 4, 2, 3, 2]
    assert (index[:, 0] == torch.arange(5)).all()
    torch.manual_seed(0)
    layer = GATLayer(3, 8, heads=2)
    out, alpha = layer(torch.randn(2, 5, 3), index, valid, return_attention=True)
    assert out.shape == (2, 5, 8) and alpha.shape == (2, 5, 4, 2)
    torch.testing.assert_close(alpha.sum(2), torch.ones(2, 5, 2))
    assert (alpha[:, ~valid] == 0).all() and (alpha[:, valid] > 0).all()
    for i in range(5):  # the real neighbours are exactly the graph's
        assert set(index[i, valid[i]].tolist()) == {i} | set(adj[i].nonzero().flatten().tolist())


def test_dgn_neighbours_are_self_then_nearest():
    pos = torch.tensor([[[0.0, 0.0], [5.0, 0.0], [1.0, 0.0], [0.0, 2.0]]])
    idx = nearest_ugvs(pos, 2)
    assert idx[0].tolist() == [[0, 2, 3], [1, 2, 0], [2, 0, 3], [3, 0, 2]]
    assert nearest_ugvs(pos, 10).shape == (1, 4, 4)


def _trainer(tmp_path, method):
    from garl_warp.env.config import EnvConfig
    from garl_warp.training import make_trainer

    return make_trainer(TrainConfig(method=method, num_worlds=2, hidden=16, epochs=1,
                                    iterations=2, run_dir=str(tmp_path), device="cpu",
                                    env=EnvConfig(episode_slots=8)))


@pytest.mark.parametrize("method", IPPO)
def test_trainer_replays_the_rollout_exactly(tmp_path, method):
    """The stored state and actions give back the rollout's log-probs and values in the
    update; the state enters every episode at zero; a short training run works."""
    tr = _trainer(tmp_path, method)
    learner = tr.learner
    learner.rollout(0)
    b, ugv = learner.buf, learner.ugv
    T, Wb, Ub = b["ugv_logp"].shape
    keys = [k for k in b if k.startswith("ugv_state_")]
    assert len(keys) == len(ugv.state_shapes())
    for k in keys:
        assert not b[k][0].any(), k  # reset at the episode start
        if method in RECURRENT and k != "ugv_state_gate":
            assert b[k][1:].abs().sum() > 0, k  # and carried afterwards
    flat = lambda x: x.flatten(0, 1)  # noqa: E731
    obs = {k: flat(b[k]) for k in ("time_left", "ugv_memory", "ugv_stop", "ugv_pos")}
    actions = {k: flat(b[f"ugv_{k}"]) for k in ugv.action_keys()}
    state = {k[len("ugv_state_"):]: flat(b[k]) for k in keys}
    mask = flat(b["ugv_target_mask"])
    with torch.no_grad():
        logp, _, value, aux = ugv.evaluate(obs, flat(b["ugv_can_release"]), actions, state, mask)
    acted = flat(b["ugv_acted"])
    drove = acted & (flat(b["ugv_release"]) == 0)
    assert mask.gather(2, actions["target"].unsqueeze(-1)).squeeze(-1)[drove].all()
    torch.testing.assert_close(logp[acted], flat(b["ugv_logp"])[acted], atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(learner.ugv_norm.denormalise(value), flat(b["ugv_value"]),
                               atol=1e-4, rtol=1e-4)
    assert (float(aux) > 0) == (method == "ae-comm")
    hist = tr.train(progress=False)
    assert [r["iteration"] for r in hist] == [1, 2]
    assert all(torch.isfinite(torch.tensor(r["loss_ugv_policy"])) for r in hist)
    assert (hist[-1]["loss_ugv_aux"] > 0) == (method == "ae-comm")


def test_train_and_eval_a_baseline_from_the_cli(tmp_path):
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "garl_warp", "train", "--method", "ic3net", "--run-dir",
           str(tmp_path), "--num-worlds", "2", "--hidden", "8", "--epochs", "1",
           "--iterations", "1", "--env.episode-slots", "8", "--device", "cpu"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    (run,) = tmp_path.iterdir()
    assert "__ic3net__" in run.name
    r = subprocess.run([sys.executable, "-m", "garl_warp", "eval", str(run), "--episodes", "2",
                        "--no-swaps", "--device", "cpu"], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "ic3net" in r.stdout and "greedy" in r.stdout
    r = subprocess.run(cmd[:4] + ["--method", "nope"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "unknown method 'nope'" in r.stderr
    r = subprocess.run(cmd[:3] + ["methods"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and all(name in r.stdout for name in method_names())
