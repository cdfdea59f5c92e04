"""MADDPG baseline: masks, Polyak targets, prioritised replay, one update, a smoke run."""

import json
import subprocess
import sys
from dataclasses import asdict

import pytest
import torch

from garl_warp.env import make_env
from garl_warp.env.config import EnvConfig
from garl_warp.models.maddpg import ugv_choice
from garl_warp.training import make_trainer
from garl_warp.training.config import MADDPGConfig, TrainConfig
from garl_warp.training.maddpg import make_actors, polyak
from garl_warp.training.replay import PrioritizedSampler, SumTree, semi_mdp_targets

TINY = dict(num_worlds=2, hidden=8, mc_layers=1, iterations=2, env=EnvConfig(episode_slots=8),
            maddpg=MADDPGConfig(buffer_episodes=4, batch_size=16))


@pytest.fixture(scope="module")
def trainer(tmp_path_factory):
    tr = make_trainer(TrainConfig(method="maddpg", run_dir=str(tmp_path_factory.mktemp("r")),
                                  **TINY)).learner
    torch.manual_seed(0)
    tr.rollout(0)
    return tr


def test_actor_shapes_and_masks():
    env = make_env("kaist-like", num_worlds=2, validate=False)
    ugv, uav = make_actors(env, TrainConfig(method="maddpg", hidden=8, mc_layers=1))
    B, M = env.num_stops, 600
    torch.manual_seed(1)
    stop = torch.randint(0, B, (M,))
    can = torch.rand(M) < 0.5
    mem = torch.rand(M, B) * 3 - 1
    logits, mask = ugv(mem, stop, can)
    assert logits.shape == (M, B + 1) and mask.shape == (M, B + 1)
    assert torch.equal(mask[:, :B], env.sp_dist[stop] <= env.cfg.ugv_max_travel)
    assert torch.equal(mask[:, B], can)
    seen = torch.zeros(M, B + 1, dtype=torch.bool)
    for _ in range(20):
        c = ugv_choice(logits, 1.0)
        assert torch.equal(c.sum(-1), torch.ones(M))  # one choice each
        seen |= c > 0
    assert not (seen & ~mask).any()  # a masked target or release is never drawn
    assert seen[:, B].any() and seen[:, :B].any()
    det = ugv_choice(logits, 1.0, deterministic=True)
    assert not ((det > 0) & ~mask).any()
    obs = env.reset()
    pre = uav(obs["uav_crop"].flatten(0, 1), obs["uav_vec"].flatten(0, 1))
    assert pre.shape == (2 * env.num_uavs, 2)


def test_polyak_exact():
    torch.manual_seed(0)
    a, b = torch.nn.Linear(3, 2), torch.nn.Linear(3, 2)
    before = [p.detach().clone() for p in a.parameters()]
    polyak(a, b, 0.25)
    for p, p0, q in zip(a.parameters(), before, b.parameters(), strict=True):
        assert torch.equal(p, p0 + 0.25 * (q - p0))


def test_sum_tree_and_priority_sampling():
    tree = SumTree(5)
    tree.update(torch.tensor([0, 1, 2, 3, 4]), torch.tensor([1.0, 0.0, 2.0, 0.0, 1.0]))
    assert float(tree.total()) == 4.0 and tree.cap == 8
    u = torch.tensor([0.0, 0.999, 1.0, 2.5, 2.999, 3.0, 3.999])
    assert tree.find(u).tolist() == [0, 0, 2, 2, 2, 4, 4]
    s = PrioritizedSampler(1000, alpha=1.0, eps=0.0)
    idx = torch.arange(1000)
    s.insert(idx, idx % 2 == 0)  # odd items are not transitions
    assert float(s.count) == 500
    s.update(torch.tensor([10]), torch.tensor([500.0]))  # one item at 500x the others' 1
    torch.manual_seed(0)
    draws = torch.cat([s.sample(256, 0.5)[0] for _ in range(100)])
    assert (draws % 2 == 0).all()
    share = float((draws == 10).float().mean())
    assert abs(share - 500 / 999) < 0.01  # stratified: close to proportional
    counts = torch.bincount(draws, minlength=1000)
    others = torch.cat([counts[0:10:2], counts[12::2]])
    assert others.min() > 0  # every other transition is still drawn


def test_importance_weights():
    s = PrioritizedSampler(4, alpha=0.5, eps=0.0)
    s.insert(torch.arange(4), torch.tensor([True, True, True, False]))
    s.update(torch.tensor([0, 1, 2]), torch.tensor([1.0, 4.0, 9.0]))
    torch.manual_seed(0)
    idx, w = s.sample(64, beta=0.7)
    p = torch.tensor([1.0, 2.0, 3.0, 0.0]) / 6  # p^alpha = sqrt(|delta|)
    want = (3 * p[idx]) ** -0.7
    assert torch.allclose(w, (want / want.max()).float())
    assert set(idx.tolist()) == {0, 1, 2}


def test_semi_mdp_targets():
    r = torch.tensor([[1.0, 2.0, 4.0, 8.0]]).view(1, 4, 1)
    acted = torch.tensor([[True, False, True, False]]).view(1, 4, 1)
    ret, nxt, disc = semi_mdp_targets(r, acted, 0.5)
    assert ret[0, 0, 0] == 1 + 0.5 * 2 and nxt[0, 0, 0] == 2 and disc[0, 0, 0] == 0.25
    assert ret[0, 2, 0] == 4 + 0.5 * 8 and nxt[0, 2, 0] == 4 and disc[0, 2, 0] == 0  # terminal


def test_rollout_fills_replay(trainer):
    f, T = trainer.replay.frames, trainer.env.cfg.episode_slots
    acted = f["ugv_acted"][:2]
    assert float(trainer.samplers["ugv"].count) == float(acted.sum()) > 0
    assert float(trainer.samplers["uav"].count) == float(f["uav_acted"][:2].sum()) > 0
    nxt = f["ugv_next"][:2][acted]
    slots = torch.arange(T).view(1, T, 1).expand_as(acted)[acted]
    assert ((nxt > slots) & (nxt <= T)).all()


def test_one_update_moves_every_parameter_and_targets_follow(trainer):
    before = {k: [p.detach().clone() for p in n.parameters()] for k, n in trainer.nets.items()}
    tgt = {k: [p.detach().clone() for p in n.parameters()] for k, n in trainer.targets.items()}
    torch.manual_seed(3)
    logs = trainer.gradient_step(0.4)
    assert torch.isfinite(torch.stack(list(logs.values()))).all()
    tau = trainer.cfg.maddpg.tau
    for k, net in trainer.nets.items():
        for name_p, old, t0, tp in zip(net.named_parameters(), before[k], tgt[k],
                                       trainer.targets[k].parameters(), strict=True):
            name, p = name_p
            assert not torch.equal(p, old), f"{k}.{name} did not change"
            assert torch.equal(tp, t0 + tau * (p.detach() - t0)), f"target {k}.{name}"


def test_smoke_train_resume_eval(tmp_path):
    small = ["--method", "maddpg", "--num-worlds", "2", "--hidden", "8", "--mc-layers", "1",
             "--env.episode-slots", "8", "--checkpoint-every", "1", "--seed", "3",
             "--maddpg.buffer-episodes", "4", "--maddpg.batch-size", "16",
             "--maddpg.beta-iterations", "3", "--maddpg.checkpoint-replay"]

    def train(run_dir, *extra):
        cmd = [sys.executable, "-m", "garl_warp", "train", "--run-dir", str(run_dir), *small, *extra]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]

    train(tmp_path / "full", "--iterations", "3")
    (run,) = (tmp_path / "full").iterdir()
    assert (run / "config.json").exists() and (run / "checkpoint.pt").exists()
    assert any(p.name.startswith("events.out.tfevents") for p in run.iterdir())
    hist = json.loads((run / "history.json").read_text())
    assert [h["iteration"] for h in hist] == [1, 2, 3]
    assert {"efficiency", "collection_ratio", "fairness", "cooperation", "energy_ratio",
            "loss_ugv_critic", "loss_uav_actor", "loss_beta"} <= set(hist[-1])
    train(tmp_path / "part", "--iterations", "2")
    (part,) = (tmp_path / "part").iterdir()
    train(tmp_path / "part", "--iterations", "3", "--resume", str(part))
    h2 = json.loads((part / "history.json").read_text())
    for key in ("efficiency", "return_uav", "loss_ugv_critic", "loss_uav_actor"):
        assert h2[2][key] == hist[2][key], key  # the resumed run repeats the full one
    r = subprocess.run([sys.executable, "-m", "garl_warp", "eval", str(run), "--worlds", "2"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "maddpg on kaist-like" in r.stdout and "held-out episodes" in r.stdout


def test_ippo_and_maddpg_train_on_the_world_reward(tmp_path):
    """The reward costs are the world's: the IPPO batch and the MADDPG replay hold what
    env.step returned, unmodified, and the same actions on the same seed give the same
    rewards whichever learner chose them (the default costs included)."""
    cfg = dict(TINY, run_dir=str(tmp_path))
    ippo = make_trainer(TrainConfig(**cfg)).learner
    maddpg = make_trainer(TrainConfig(method="maddpg", **cfg)).learner
    logs = {}
    for name, tr in (("ippo", ippo), ("maddpg", maddpg)):
        step, log = tr.env.step, []

        def spy(action, step=step, log=log):
            out = step(action)
            log.append(({k: v.clone() for k, v in action.items()},
                        {k: v.clone() for k, v in out[1].items()}))
            return out

        tr.env.step = spy
        torch.manual_seed(0)
        tr.rollout(0)
        tr.env.step = step
        logs[name] = log
    rows = torch.arange(maddpg.cfg.num_worlds)  # the first episodes claim the first rows
    for t, ((_, r_ippo), (_, r_maddpg)) in enumerate(zip(logs["ippo"], logs["maddpg"], strict=True)):
        for k in ("ugv", "uav"):
            assert torch.equal(ippo.buf[f"{k}_reward"][t], r_ippo[k]), (k, t)
            assert torch.equal(maddpg.replay.frames[f"{k}_reward"][rows, t], r_maddpg[k]), (k, t)
    # MADDPG's actions through IPPO's env: MADDPG's rewards; the authors' reward differs.
    env = ippo.env
    plain = make_env(env.map, num_worlds=env.num_worlds, seed=ippo.cfg.seed, validate=False,
                     **{**asdict(ippo.cfg.env), "release_cost": 0.0, "uav_energy_cost": 0.0})
    env.reset(episode=0)
    plain.reset(episode=0)
    differ = 0
    for a, rew in logs["maddpg"]:
        r = {k: v.clone() for k, v in env.step(a)[1].items()}
        r0 = plain.step(a)[1]
        for k in ("ugv", "uav"):
            assert torch.equal(r[k], rew[k])
            differ += int((r[k] != r0[k]).sum())
    assert differ > 0


@pytest.mark.parametrize("mode", ["actor", "epsilon", "warmup"])
def test_release_exploration_does_not_fade_with_the_logits(tmp_path, mode):
    """An actor that all but never releases (release logit -50): its own Gumbel draws never
    release; ε = 1 or a warm-up iteration still release where allowed (about half)."""
    m = MADDPGConfig(buffer_episodes=4, batch_size=16, ugv_epsilon=1.0 if mode == "epsilon" else 0.0,
                     warmup_iterations=1 if mode == "warmup" else 0)
    tr = make_trainer(TrainConfig(method="maddpg", run_dir=str(tmp_path), **{
        **TINY, "maddpg": m, "env": EnvConfig(episode_slots=40)})).learner
    actor = tr.ugv_actor
    forward = actor.forward

    def never_release(*args):
        logits, mask = forward(*args)
        logits = logits.clone()
        logits[:, -1] = torch.where(mask[:, -1], -50.0, logits[:, -1])
        return logits, mask

    actor.forward = never_release
    torch.manual_seed(0)
    tr.rollout(0)
    f, B = tr.replay.frames, tr.env.num_stops
    decided = f["ugv_acted"][:2] & f["ugv_can_release"][:2]
    released = (f["ugv_action"][:2] == B) & decided
    assert int(decided.sum()) >= 4
    if mode == "actor":
        assert int(released.sum()) == 0
    else:
        assert 0 < int(released.sum()) < int(decided.sum())


def test_exploration_schedules_fall_linearly(tmp_path):
    m = MADDPGConfig(buffer_episodes=4, batch_size=16, ugv_epsilon=0.5, ugv_epsilon_final=0.1,
                     uav_noise=0.3, uav_noise_final=0.1)
    tr = make_trainer(TrainConfig(method="maddpg", run_dir=str(tmp_path),
                                  **{**TINY, "iterations": 5, "maddpg": m})).learner
    assert tr.schedule(0) == (1.0, 0.3, 0.5)
    tau, noise, eps = tr.schedule(4)
    assert tau == 1.0 and noise == pytest.approx(0.1) and eps == pytest.approx(0.1)
    assert tr.schedule(2)[2] == pytest.approx(0.3)
    with pytest.raises(ValueError, match="ugv_epsilon"):
        MADDPGConfig(ugv_epsilon=1.5).validate()
    assert [tr.entropy_weight(i) for i in (0, 4)] == [0.0, 0.0]  # no bonus, no schedule


def test_ugv_entropy_schedule_falls_linearly_and_reaches_the_loss(tmp_path):
    """ugv_entropy_final: the weight falls linearly, and the update's actor loss uses the
    iteration's weight: at the last iteration a 0.5 -> 0 schedule's loss is the loss
    without a bonus, at the first it is not."""
    def learner(sub, **kw):
        m = MADDPGConfig(buffer_episodes=4, batch_size=16, **kw)
        return make_trainer(TrainConfig(method="maddpg", run_dir=str(tmp_path / sub),
                                        **{**TINY, "iterations": 5, "maddpg": m})).learner

    sched, none = learner("s", ugv_entropy=0.5, ugv_entropy_final=0.0), learner("n")
    assert [sched.entropy_weight(i) for i in (0, 2, 4)] == pytest.approx([0.5, 0.25, 0.0])
    losses = {}
    for name, tr in (("sched", sched), ("none", none)):
        for it in (4, 0):
            torch.manual_seed(0)
            tr.rollout(0)
            torch.manual_seed(1)
            out = tr.update(it, torch.Generator())
            losses[name, it] = float(out["ugv_actor"])
            assert float(out["ugv_entropy_weight"]) == pytest.approx(tr.entropy_weight(it))
    assert losses["sched", 4] == losses["none", 4] and losses["sched", 0] != losses["none", 0]
    with pytest.raises(ValueError, match="ugv_entropy_final"):
        MADDPGConfig(ugv_entropy_final=-0.1).validate()


def test_uav_bounds():
    """square: tanh and per-axis clip (the reference code); disc: every move inside the
    unit disc, the direction's gradient alive where the length saturates, and exploring
    moves scaled back onto the disc rather than clipped to a corner."""
    from garl_warp.training.maddpg import uav_explore, uav_squash

    torch.manual_seed(0)
    pre = torch.randn(500, 2) * 4
    assert torch.equal(uav_squash(pre, "square"), torch.tanh(pre))
    disc = uav_squash(pre, "disc")
    assert (disc.norm(dim=-1) <= 1 + 1e-6).all()
    assert torch.allclose(disc / disc.norm(dim=-1, keepdim=True),
                          pre / pre.norm(dim=-1, keepdim=True), atol=1e-6)
    for bound, alive in (("square", False), ("disc", True)):
        far = torch.tensor([[30.0, 30.0]], requires_grad=True)
        move = uav_squash(far, bound)
        # A turn of a saturated diagonal move: its gradient vanishes per axis under tanh.
        (move[0, 1] - move[0, 0]).backward()
        assert (far.grad[0, 1] > 0.01) == alive, bound
    torch.manual_seed(1)
    sq = uav_explore(torch.tanh(pre), 0.5, "square")
    torch.manual_seed(1)
    assert torch.equal(sq, (torch.tanh(pre) + 0.5 * torch.randn_like(pre)).clamp(-1, 1))
    ex = uav_explore(disc, 0.5, "disc")
    assert (ex.norm(dim=-1) <= 1 + 1e-6).all() and not torch.equal(ex, disc)
    with pytest.raises(ValueError, match="uav_bound"):
        MADDPGConfig(uav_bound="box").validate()


def test_disc_bound_rollout_stores_moves_in_the_disc(tmp_path):
    m = MADDPGConfig(buffer_episodes=4, batch_size=16, uav_bound="disc", uav_noise=0.5)
    tr = make_trainer(TrainConfig(method="maddpg", run_dir=str(tmp_path),
                                  **{**TINY, "maddpg": m})).learner
    torch.manual_seed(0)
    tr.rollout(0)
    f = tr.replay.frames
    moves = f["uav_move"][:2][f["uav_acted"][:2]]
    assert moves.numel() and (moves.norm(dim=-1) <= 1 + 1e-6).all()
    assert torch.isfinite(torch.stack(list(tr.gradient_step(0.4).values()))).all()


def test_critic_warmup_moves_critics_not_actors(tmp_path):
    m = MADDPGConfig(buffer_episodes=4, batch_size=16, warmup_iterations=1, critic_warmup=True)
    tr = make_trainer(TrainConfig(method="maddpg", run_dir=str(tmp_path),
                                  **{**TINY, "maddpg": m})).learner
    torch.manual_seed(0)
    tr.rollout(0)
    before = {k: [p.detach().clone() for p in n.parameters()] for k, n in tr.nets.items()}
    logs = tr.update(0, torch.Generator())
    assert "uav_critic" in logs and "uav_actor" not in logs
    for k, net in tr.nets.items():
        same = all(torch.equal(p, b) for p, b in zip(net.parameters(), before[k], strict=True))
        assert same == k.endswith("actor"), k
    # Without it the warm-up takes no step at all.
    m0 = MADDPGConfig(buffer_episodes=4, batch_size=16, warmup_iterations=1)
    tr0 = make_trainer(TrainConfig(method="maddpg", run_dir=str(tmp_path / "b"),
                                   **{**TINY, "maddpg": m0})).learner
    tr0.rollout(0)
    assert "uav_critic" not in tr0.update(0, torch.Generator())


def test_flight_terminal_cuts_a_flight_from_the_next(tmp_path):
    m = MADDPGConfig(buffer_episodes=4, batch_size=16, uav_flight_terminal=True)
    env = EnvConfig(episode_slots=40)
    cut = make_trainer(TrainConfig(method="maddpg", run_dir=str(tmp_path / "a"),
                                   **{**TINY, "maddpg": m, "env": env})).learner
    plain = make_trainer(TrainConfig(method="maddpg", run_dir=str(tmp_path / "b"), **{
        **TINY, "maddpg": MADDPGConfig(buffer_episodes=4, batch_size=16), "env": env})).learner
    for tr in (cut, plain):
        torch.manual_seed(0)
        tr.rollout(0)
    fc, fp, T = cut.replay.frames, plain.replay.frames, 40
    acted = fc["uav_acted"][:2]
    assert torch.equal(acted, fp["uav_acted"][:2])  # the same episode
    end = acted & ~torch.cat([acted[:, 1:], torch.zeros_like(acted[:, :1])], 1)
    inner = acted & ~end
    assert int(end.sum()) > 0 and int(inner.sum()) > 0
    assert (fc["uav_next"][:2][end] == T).all() and (fc["uav_disc"][:2][end] == 0).all()
    # A flight that ends before the episode's last slot bootstrapped into the next flight.
    assert (fp["uav_disc"][:2][end] > 0).any()
    for k in ("uav_next", "uav_disc", "uav_ret"):
        assert torch.equal(fc[k][:2][inner], fp[k][:2][inner]), k


def test_critic_own_action_input(tmp_path):
    """With critic_own_action the critic's input ends with the agent's own action (UGV:
    its choice one-hot, UAV: [move, acted]) and a gradient step still moves every actor
    and critic parameter."""
    m = MADDPGConfig(buffer_episodes=4, batch_size=16, critic_own_action=True)
    tr = make_trainer(TrainConfig(method="maddpg", run_dir=str(tmp_path),
                                  **{**TINY, "maddpg": m})).learner
    torch.manual_seed(0)
    tr.rollout(0)
    rows, t = torch.tensor([0, 1]), torch.tensor([3, 5])
    ja_ugv, ja_uav = tr._joint(rows, t)
    s = tr.replay.frames["state"][rows, t]
    for kind, joint, a in (("ugv", ja_ugv, 1), ("uav", ja_uav, 2)):
        onehot = torch.nn.functional.one_hot(torch.tensor([a, a]), joint.shape[1]).float()
        x = tr._critic_input(kind, s, ja_ugv, ja_uav, onehot)
        assert torch.equal(x[:, -joint.shape[-1]:], joint[:, a])
        obs_dim = tr.env.num_stops if kind == "ugv" else tr.cfg.hidden
        assert x.shape[1] + obs_dim == tr.nets[f"{kind}_critic"].net[0].in_features
    before = {k: [p.detach().clone() for p in n.parameters()] for k, n in tr.nets.items()}
    tr.gradient_step(0.4)
    for k, net in tr.nets.items():
        for p, b in zip(net.parameters(), before[k], strict=True):
            assert not torch.equal(p, b), k


def test_ugv_entropy_of_both_draws():
    """ugv_entropy is the release Bernoulli's entropy where a release is allowed plus the
    entropy of the softmax over the allowed targets, checked against torch.distributions."""
    from garl_warp.training.maddpg import ugv_entropy

    torch.manual_seed(0)
    logits = torch.randn(5, 7) * 3
    mask = torch.rand(5, 7) > 0.3
    mask[:, 0] = True  # a target is always reachable (the UGV's own stop)
    mask[0, -1], mask[1, -1] = True, False
    h = ugv_entropy(logits, mask)
    for i in range(5):
        tgt = torch.distributions.Categorical(logits=logits[i, :-1][mask[i, :-1]]).entropy()
        rel = torch.distributions.Bernoulli(logits=logits[i, -1]).entropy() * mask[i, -1]
        assert float(h[i]) == pytest.approx(float(tgt + rel), abs=1e-5)
    # A saturated release logit has (almost) none; one that is not allowed has none.
    sat = torch.tensor([[0.0, 0.0, -30.0]])
    assert float(ugv_entropy(sat, torch.ones(1, 3, dtype=torch.bool))) == pytest.approx(
        float(torch.log(torch.tensor(2.0))), abs=1e-6)


def test_ugv_entropy_enters_the_actor_loss(tmp_path):
    """With ugv_entropy = w the UGV actor's loss is the default's minus w times the mean
    entropy of its draws (same batch, same critic step: the term changes nothing before
    the actor's loss), and its gradient moves a saturated release logit back up."""
    import math

    def step(weight: float) -> tuple[dict, torch.Tensor]:
        m = MADDPGConfig(buffer_episodes=4, batch_size=16, ugv_entropy=weight)
        tr = make_trainer(TrainConfig(method="maddpg", run_dir=str(tmp_path / str(weight)),
                                      **{**TINY, "maddpg": m})).learner
        torch.manual_seed(0)
        tr.rollout(0)
        head = tr.ugv_actor.release_head[-1]
        with torch.no_grad():
            head.bias.fill_(-8.0)  # a release probability of ~3e-4 wherever allowed
        torch.manual_seed(1)
        return tr.gradient_step(0.4, kinds=("ugv",)), head.bias.grad.clone()

    (plain, g0), (soft, g1) = step(0.0), step(0.5)
    assert torch.equal(plain["ugv_critic"], soft["ugv_critic"])  # the same batch and critic
    drop = float(plain["ugv_actor"] - soft["ugv_actor"])  # = 0.5 * mean entropy
    B = make_env("kaist-like", num_worlds=1).num_stops
    assert 0.0 < drop <= 0.5 * (math.log(2) + math.log(B))
    assert float(g1) < float(g0)  # descent raises the saturated release logit more
    again, _ = step(0.0)
    assert torch.equal(again["ugv_actor"], plain["ugv_actor"])  # the default is unchanged
