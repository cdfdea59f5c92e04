"""Learning pieces: GAE bootstraps and segments, return normalisation, the UAV move
distributions, the time-left input, minibatch sizing with the KL stop, the evaluation
protocol and the learning benchmark."""

import json
import math
from pathlib import Path

import pytest
import torch

from garl_warp.env import make_env
from garl_warp.env.config import EnvConfig
from garl_warp.models import UAVPolicy, UGVGraph, UGVPolicy
from garl_warp.training import make_trainer
from garl_warp.training.config import TrainConfig
from garl_warp.training.evaluation import interval, normalised_score
from garl_warp.training.ippo import IPPO
from garl_warp.training.ppo import flight_ends, masked_gae
from garl_warp.training.value_norm import ReturnNormaliser


def test_gae_bootstraps_the_end_and_cuts_flights():
    # Decisions at t=0, 1 (a flight) and t=3 (the next flight); rewards 1 each slot.
    r = torch.ones(5, 1)
    v = torch.tensor([0.0, 0.0, 7.0, 0.0, 0.0])[:, None]  # 7: the value at the recall slot
    acted = torch.tensor([True, True, False, True, True])[:, None]
    last = torch.tensor([10.0])
    adv, ret = masked_gae(r, v, acted, last, gamma=0.5, lam=1.0)
    # One chain: t=4 bootstraps with V(s_T) = 10; the flight at t=0..1 sees t=3's return.
    assert ret[4, 0].item() == pytest.approx(1 + 0.5 * 10)
    assert ret[3, 0].item() == pytest.approx(1 + 0.5 * 6)
    assert ret[1, 0].item() == pytest.approx(2 + 0.5 * 4)
    ends = flight_ends(acted)
    assert ends[:, 0].tolist() == [False, True, False, False, True]
    adv, ret = masked_gae(r, v, acted, last, gamma=0.5, lam=1.0, segment_end=ends)
    # Segments: t=1 bootstraps from the recall slot's value (7), not from t=3.
    assert ret[1, 0].item() == pytest.approx(2 + 0.5 * 7)
    assert ret[0, 0].item() == pytest.approx(1 + 0.5 * ret[1, 0].item())
    assert ret[2, 0].item() == 0.0 and adv[2, 0].item() == 0.0


def test_return_normaliser():
    n = ReturnNormaliser(decay=0.5)
    n.update(torch.tensor([1.0, 3.0]))
    assert n.mean.item() == 2.0 and n.std.item() == pytest.approx(1.0)
    n.update(torch.tensor([6.0, 6.0]))
    assert n.mean.item() == pytest.approx(4.0)
    x = torch.tensor([0.5, 9.0])
    torch.testing.assert_close(n.denormalise(n.normalise(x)), x)
    n.update(torch.zeros(0))  # an empty batch changes nothing
    assert n.mean.item() == pytest.approx(4.0)


@pytest.mark.parametrize("dist", ["beta", "normal"])
def test_uav_dist_reaches_hover(dist):
    torch.manual_seed(0)
    p = UAVPolicy(16, dist=dist)
    crop, vec = torch.zeros(64, 3, 16, 16), torch.zeros(64, 6)
    move, logp, _ = p.act(crop, vec)
    lp2, ent, _ = p.evaluate(crop, vec, move)
    torch.testing.assert_close(lp2, logp)
    assert torch.isfinite(ent).all()
    det, _, _ = p.act(crop, vec, deterministic=True)
    assert det.abs().max() < 0.05  # the initial mean is (almost) a hover
    if dist == "beta":
        assert move.abs().max() <= 1
        # A sharper head puts the moves near 0: hovering is reachable, not only on average.
        with torch.no_grad():
            p.head.bias.fill_(200.0)
        m, _, _ = p.act(crop, vec)
        assert m.abs().mean() < 0.1


def test_ugv_policy_reads_time_left():
    env = make_env("kaist-like", num_worlds=2, seed=0)
    obs = {k: v.clone() for k, v in env.reset().items()}
    torch.manual_seed(0)
    p = UGVPolicy(UGVGraph.from_env(env), "garl", hidden=16)
    can = torch.ones(2, env.num_ugvs, dtype=torch.bool)
    _, _, v1, _ = p.act(obs, can, {})
    obs["time_left"] = torch.zeros_like(obs["time_left"])
    _, _, v0, _ = p.act(obs, can, {})
    assert not torch.allclose(v0, v1)


def test_minibatches_follow_the_batch_and_kl_stops(tmp_path):
    def trainer(**kw):
        torch.manual_seed(0)
        return make_trainer(TrainConfig(num_worlds=2, hidden=8, epochs=2, iterations=1,
                                        run_dir=str(tmp_path), env=EnvConfig(episode_slots=12),
                                        **kw)).learner

    tr = trainer(uav_minibatch_size=50, target_kl=0.0)
    tr.rollout(0)
    logs = tr.update(0, torch.Generator().manual_seed(0))
    want = min(32, math.ceil(float(logs["uav_samples"]) / 50))
    assert logs["uav_minibatches"].item() == want
    assert logs["uav_steps"].item() == 2 * want and logs["uav_early_stop"].item() == 0
    # A tiny KL target ends the epochs early (once the policy has moved at all).
    tr = trainer(uav_minibatch_size=50, target_kl=1e-9, lr_uav=1e-2)
    tr.rollout(0)
    logs = tr.update(0, torch.Generator().manual_seed(0))
    assert logs["uav_early_stop"].item() == 1 and logs["uav_steps"].item() < 2 * want


def test_reward_costs_and_ugv_gamma(tmp_path, monkeypatch):
    def trainer(costs=(1.0, 2.0), **kw):
        torch.manual_seed(0)
        env = EnvConfig(episode_slots=30, release_cost=costs[0], uav_energy_cost=costs[1])
        return make_trainer(TrainConfig(num_worlds=2, hidden=8, iterations=1, run_dir=str(tmp_path),
                                        env=env, **kw)).learner

    # The world's costs reach the trainer's batch as the env gives them.
    plain = trainer((0.0, 0.0))
    plain.rollout(0)
    costly = trainer((2.5, 0.0))  # x KAIST's UGV factor 3
    costly.rollout(0)
    b0, b1 = plain.buf, costly.buf
    assert torch.equal(b0["ugv_release"], b1["ugv_release"])  # same seeds, same actions
    released = (b0["ugv_release"].bool() & b0["ugv_can_release"] & b0["ugv_acted"]).float()
    assert released.sum() > 0
    assert costly.env.cfg.ugv_release_cost == 7.5
    assert torch.allclose(b1["ugv_reward"], b0["ugv_reward"] - 7.5 * released)
    # A UAV's energy cost: kappa per kJ spent in the slot, at most one full move's 1 kJ.
    energetic = trainer((0.0, 2.0))
    energetic.rollout(0)
    assert torch.equal(energetic.buf["uav_move"], b0["uav_move"])
    diff = energetic.buf["uav_reward"] - b0["uav_reward"]
    cfg = energetic.env.cfg
    assert (diff <= 1e-6).all() and (diff < -1e-3).any()
    assert diff.min() >= -2.0 * cfg.uav_max_travel * cfg.uav_energy_per_m - 1e-5
    # The UGV's GAE runs with ugv_gamma, the UAVs' with gamma.
    seen = []
    real = IPPO.__init__.__globals__["masked_gae"]

    def spy(rewards, values, acted, last, gamma, lam, *rest):
        seen.append(gamma)
        return real(rewards, values, acted, last, gamma, lam, *rest)

    monkeypatch.setitem(IPPO.__init__.__globals__, "masked_gae", spy)
    tr = trainer(gamma=0.8, ugv_gamma=0.95)
    tr.rollout(0)
    tr.update(0, torch.Generator().manual_seed(0))
    assert seen == [0.95, 0.8]
    with pytest.raises(ValueError, match="ugv_gamma"):
        trainer(ugv_gamma=1.5)


def test_interval_and_score():
    m, h = interval([1.0, 2.0, 3.0])
    assert m == 2.0 and h == pytest.approx(4.302653 * 1.0 / math.sqrt(3), rel=1e-5)
    assert normalised_score(0.5, 0.2, 0.8) == pytest.approx(0.5)
    assert math.isnan(normalised_score(0.0, 0.0, 0.0))


def test_bench_learn_smoke_and_combine(tmp_path):
    from garl_warp.bench.learn_bench import combine
    from garl_warp.cli import main

    outs = []
    for start in (0, 1):
        out, png = tmp_path / f"learn{start}.json", tmp_path / "learn.png"
        rc = main(["bench", "learn", "--methods", "garl-no-mc-e", "--seeds", "1",
                   "--seed-start", str(start), "--world-steps", "96", "--learn-worlds", "2",
                   "--eval-episodes", "2", "--device", "cpu", "--set", "hidden=8",
                   "--set", "best_window=1", "--env", "episode_slots=24",
                   "--out", str(out), "--plot", str(png)])
        assert rc == 0
        outs.append(str(out))
    res = json.loads(open(outs[0]).read())
    assert res["iterations"] == 2 and len(res["runs"]) == 1  # ceil(96 / (2 worlds x 24 slots))
    s = res["summary"]["garl-no-mc-e"]
    for key in ("final_efficiency", "best_efficiency", "final_normalised_score", "auc",
                "swap_learned_ugv+greedy_uav", "world_steps_to_greedy"):
        assert key in s
    assert res["machine"]["git_commit"] and png.stat().st_size > 5_000
    both = combine(outs)
    assert both["seeds"] == [0, 1] and both["summary"]["garl-no-mc-e"]["final_efficiency"]["n"] == 2
    with pytest.raises(ValueError, match="more than once"):
        combine([outs[0], outs[0]])
    # A result written before "tuned" / "transfer_maps" existed was run with their
    # defaults and combines with a new one; a tuned one does not.
    old, tuned = (json.loads(Path(outs[1]).read_text()) for _ in range(2))
    del old["tuned"], old["transfer_maps"]
    tuned["tuned"] = True
    for name, r in (("old", old), ("tuned", tuned)):
        (tmp_path / f"{name}.json").write_text(json.dumps(r))
    assert combine([outs[0], str(tmp_path / "old.json")])["seeds"] == [0, 1]
    with pytest.raises(ValueError, match="tuned True differs"):
        combine([outs[0], str(tmp_path / "tuned.json")])
    assert main(["bench", "learn", "--seeds", "1", "--set", "nope=1"]) == 2
    # The same two runs, two processes at once: the same results as one after the other.
    par = tmp_path / "par.json"
    assert main(["bench", "learn", "--methods", "garl-no-mc-e", "--seeds", "2", "--jobs", "2",
                 "--world-steps", "96", "--learn-worlds", "2", "--eval-episodes", "2",
                 "--device", "cpu", "--set", "hidden=8", "--set", "best_window=1",
                 "--env", "episode_slots=24", "--out", str(par)]) == 0
    got = json.loads(par.read_text())
    assert got["jobs"] == 2 and not got["failed_runs"]
    assert ([r["final"]["efficiency"] for r in got["runs"]]
            == [r["final"]["efficiency"] for r in both["runs"]])


def test_deterministic_ugv_takes_the_joint_mode():
    env = make_env("kaist-like", num_worlds=2, seed=0)
    obs = {k: v.clone() for k, v in env.reset().items()}
    p = UGVPolicy(UGVGraph.from_env(env), "garl-no-mc-e", hidden=8)
    with torch.no_grad():
        for head, bias in ((p.release_head, math.log(0.4 / 0.6)), (p.target_head, 0.0)):
            head[-1].weight.zero_()
            head[-1].bias.fill_(bias)
    can = torch.ones(2, env.num_ugvs, dtype=torch.bool)
    can[1] = False
    a, _, _, _ = p.act(obs, can, {}, deterministic=True)
    # P(release) = 0.4 beats any single drive (0.6 / B each); a masked release never wins.
    assert a["release"][0].tolist() == [1] * env.num_ugvs and a["release"][1].sum() == 0


@pytest.mark.parametrize("population", [True, False])
def test_bench_learn_stops_when_a_training_is_interrupted(tmp_path, monkeypatch, population):
    """A training stopped by SIGTERM (it saves and returns) ends the benchmark with
    SIGTERM's status: no evaluation of a run cut short, no result file."""
    import signal

    from garl_warp.cli import main
    from garl_warp.training.loop import Trainer
    from garl_warp.training.population import PopulationTrainer

    cls = PopulationTrainer if population else Trainer
    orig = cls.train

    def train(self, progress=True):
        hist = orig(self, progress)
        self.interrupted = signal.SIGTERM
        return hist

    monkeypatch.setattr(cls, "train", train)
    out = tmp_path / "learn.json"
    rc = main(["bench", "learn", "--methods", "garl-no-mc-e", "--seeds", "2" if population else "1",
               "--world-steps", "48", "--learn-worlds", "2", "--eval-episodes", "2",
               "--device", "cpu", "--set", "hidden=8", "--env", "episode_slots=24",
               "--out", str(out)] + ([] if population else ["--no-population"]))
    assert rc == 128 + signal.SIGTERM and not out.exists()
