"""A population of R runs in one process against the same runs trained one by one."""

import pytest
import torch

from garl_warp.maps import load_map
from garl_warp.training import make_trainer
from garl_warp.training.config import TrainConfig
from garl_warp.training.population import PopulationTrainer

SEEDS = (0, 1, 2)
TINY = dict(method="garl", map="kaist-like", num_worlds=2, iterations=2, hidden=8,
            mc_layers=1, e_layers=1, epochs=2, ugv_minibatch_size=16, uav_minibatch_size=64,
            device="cpu", checkpoint_every=1, max_minutes=None, best_window=1,
            env={"episode_slots": 12}, lone_direct=False, minibatch_width="fixed",
            population_calls="vmap")
# TINY batches the runs under vmap, a lone run vmapped too, minibatches of the
# configuration's width; a population called run by run is its runs bit for bit
# (test_loop_population_is_its_lone_direct_runs_bit_for_bit), the defaults trade that for
# speed (test_default_population_matches_to_rounding).


def tiny(tmp_path, **kw) -> TrainConfig:
    from garl_warp.env.config import EnvConfig

    args = {**TINY, **kw}
    args["env"] = EnvConfig(**args["env"]) if isinstance(args["env"], dict) else args["env"]
    return TrainConfig(run_dir=str(tmp_path), **args)


def _params(state: dict) -> dict[str, torch.Tensor]:
    return {f"{net}.{k}": v for net in ("ugv", "uav") for k, v in state[net].items()}


# The rollouts are bit-equal; the update's batched backward (a (3, ...) batch of matrix
# products instead of a (1, ...) one) sums the weight gradients in another order, so the
# parameters agree to float32 rounding: 1.2e-7 after two iterations here.
BOUND = 1e-5


def test_population_equals_runs_one_by_one(tmp_path):
    """Run r of a population of 3 ends with the parameters, Adam moments and return
    statistics of the lone run of seed r (to float32 rounding, :data:`BOUND`), after the
    same first episode bit for bit."""
    pop = PopulationTrainer(tiny(tmp_path / "pop"), SEEDS)
    hist = pop.train(progress=False)
    for r, s in enumerate(SEEDS):
        lone = make_trainer(tiny(tmp_path / f"lone{s}", seed=s))
        lone_hist = lone.train(progress=False)
        got, want = pop.run_state(r), lone.state()
        for k, v in _params(want).items():
            torch.testing.assert_close(_params(got)[k], v, rtol=0, atol=BOUND, msg=k)
        for opt in ("opt_ugv", "opt_uav"):
            for i, st in want[opt]["state"].items():
                torch.testing.assert_close(got[opt]["state"][i]["exp_avg"], st["exp_avg"],
                                           rtol=0, atol=BOUND)
        torch.testing.assert_close(got["ugv_norm"]["mean"], want["ugv_norm"]["mean"],
                                   rtol=1e-5, atol=0)
        assert hist[r][0]["efficiency"] == lone_hist[0]["efficiency"]
        assert hist[r][-1]["efficiency"] == pytest.approx(lone_hist[-1]["efficiency"], 1e-4)
    # The seeds do differ: otherwise the test could not fail.
    assert not torch.equal(_params(pop.run_state(0))["ugv.readout.weight"],
                           _params(pop.run_state(1))["ugv.readout.weight"])


def test_population_resumes_exactly(tmp_path):
    """A population stopped after one iteration and resumed ends bit for bit where an
    uninterrupted one does; each run folder is a lone run's (``best.pt`` too), and
    ``--resume`` of one continues that run alone (to float32 rounding)."""
    whole = PopulationTrainer(tiny(tmp_path / "whole"), SEEDS[:2])
    whole.train(progress=False)
    cut = PopulationTrainer(tiny(tmp_path / "cut", iterations=1), SEEDS[:2])
    cut.train(progress=False)
    assert (cut.run_dirs[1] / "best.pt").is_file()
    again = PopulationTrainer(tiny(tmp_path / "cut", iterations=2, resume=str(cut.pop_dir)))
    assert again.iteration == 1
    again.train(progress=False)
    for r in range(2):
        for k, v in _params(whole.run_state(r)).items():
            torch.testing.assert_close(_params(again.run_state(r))[k], v, rtol=0, atol=0)
    alone = PopulationTrainer(tiny(tmp_path / "alone", iterations=1), SEEDS[:2])
    alone.train(progress=False)
    lone = make_trainer(tiny(tmp_path / "alone", iterations=2, resume=str(alone.run_dirs[1])))
    lone.train(progress=False)
    for k, v in _params(whole.run_state(1)).items():
        torch.testing.assert_close(_params(lone.state())[k], v, rtol=0, atol=BOUND, msg=k)


def test_sweep_population_equals_runs_one_by_one(tmp_path):
    """A hyperparameter sweep in one population (one seed at two step sizes and entropy
    weights, another seed at the first): each run ends where a lone run with its settings
    ends (to float32 rounding), its folder says its variant, its config has it (so its
    ``--resume`` and ``eval`` are a lone run's), and a resume of the sweep keeps them."""
    # Smaller steps than the default: Adam's rounding differences scale with the step size
    # (at 3e-3 they reach 1.6e-5 after one iteration).
    sweep = {"lr_ugv": 3e-4, "lr_uav": 5e-4, "ent_coef": 0.0}
    variants = [sweep, {}, sweep]
    seeds = (0, 0, 1)
    pop = PopulationTrainer(tiny(tmp_path / "pop", iterations=1), seeds, variants=variants)
    pop.train(progress=False)
    name = "ent_coef-0__lr_uav-0.0005__lr_ugv-0.0003__seed-"
    assert [d.name for d in pop.run_dirs] == [name + "0", "seed-0", name + "1"]
    assert pop.run_config(0).lr_ugv == 3e-4 and pop.run_config(1).lr_ugv == TINY.get(
        "lr_ugv", TrainConfig.lr_ugv)
    resumed = PopulationTrainer(tiny(tmp_path / "pop", iterations=2, resume=str(pop.pop_dir)))
    assert resumed.variants == variants
    resumed.train(progress=False)
    for r, (s, v) in enumerate(zip(seeds, variants, strict=True)):
        lone = make_trainer(tiny(tmp_path / f"lone{r}", seed=s, **v))
        lone.train(progress=False)
        for k, want in _params(lone.state()).items():
            torch.testing.assert_close(_params(resumed.run_state(r))[k], want, rtol=0,
                                       atol=BOUND, msg=f"run {r} {k}")
        assert resumed.run_state(r)["opt_ugv"]["param_groups"][0]["lr"] == \
            lone.state()["opt_ugv"]["param_groups"][0]["lr"]
    # The settings do change the update: otherwise the test could not fail.
    gap = (_params(resumed.run_state(0))["ugv.readout.weight"] -
           _params(resumed.run_state(1))["ugv.readout.weight"]).abs().max()
    assert gap > 100 * BOUND
    with pytest.raises(ValueError, match="distinct"):
        PopulationTrainer(tiny(tmp_path / "dup"), (0, 0), variants=[{"ent_coef": 0.1}] * 2)
    with pytest.raises(ValueError, match="not 'gamma'"):
        PopulationTrainer(tiny(tmp_path / "bad"), (0,), variants=[{"gamma": 0.5}])
    with pytest.raises(ValueError, match="lr_ugv"):
        PopulationTrainer(tiny(tmp_path / "neg"), (0,), variants=[{"lr_ugv": -1.0}])


def test_population_refuses_other_learners(tmp_path):
    with pytest.raises(ValueError, match="own learner"):
        PopulationTrainer(tiny(tmp_path, method="maddpg"), SEEDS)


@pytest.mark.parametrize("method", ["gat", "dgn", "cubicmap", "gam", "ic3net"])
def test_baselines_train_as_populations(tmp_path, method):
    """Every IPPO baseline that trains together gives each run of a population of 2 what
    the lone run of its seed gets (to :data:`BOUND`); cubicmap, gam and ic3net write out
    what vmap cannot batch (in-place index writes, the fused LSTM cell)."""
    from garl_warp.models.registry import get_method

    assert get_method(method).trains_together
    pop = PopulationTrainer(tiny(tmp_path / "pop", method=method, iterations=1), SEEDS[:2])
    pop.train(progress=False)
    lone = make_trainer(tiny(tmp_path / "lone", method=method, iterations=1, seed=SEEDS[1]))
    lone.train(progress=False)
    for k, v in _params(lone.state()).items():
        torch.testing.assert_close(_params(pop.run_state(1))[k], v, rtol=0, atol=BOUND, msg=k)


def test_population_refuses_coupled_losses(tmp_path):
    """ae-comm's reconstruction loss is one mean over a whole minibatch: refused before
    any folder is made."""
    with pytest.raises(ValueError, match="cannot train as a population"):
        PopulationTrainer(tiny(tmp_path / "x", method="ae-comm"), SEEDS)
    assert not (tmp_path / "x").exists()


def test_population_evaluates_each_kept_model(tmp_path):
    """With ``eval_episodes`` every run's kept model gets a lone run's ``eval.json``."""
    import json

    pop = PopulationTrainer(tiny(tmp_path, iterations=1, eval_episodes=2), SEEDS[:2])
    pop.train(progress=False)
    outs = pop.evaluate_kept()
    for d, out in zip(pop.run_dirs, outs, strict=True):
        saved = json.loads((d / "eval.json").read_text())
        assert saved["episodes"] == out["episodes"] >= 2
        assert {"garl", "random", "greedy"} <= set(saved["policies"])
    assert outs[0]["policies"]["greedy"] == outs[1]["policies"]["greedy"]  # same episodes


# Several layouts of a procedural campus (TrainConfig.map_seeds).
def test_iterations_cycle_the_layouts_and_return_to_layout_0(tmp_path):
    """Iteration i rolls out on layout i mod map_seeds (another stop count than layout 0);
    the learner is back on layout 0 after each update, so checkpoints keep its graph; the
    first iteration is the one-layout run's bit for bit and the second is not."""
    b0, b1 = load_map("kaist-like", seed=0).num_stops, load_map("kaist-like", seed=1).num_stops
    assert b0 != b1
    many = make_trainer(tiny(tmp_path / "many", map_seeds=2))
    learner = many.learner
    base0, rollout, seen = learner.ugv, learner.rollout, []

    def spy(iteration):
        out = rollout(iteration)
        seen.append((learner.env.num_stops, learner.buf["ugv_memory"].shape[-1]))
        return out

    learner.rollout = spy
    assert len(many.train(progress=False)) == 2
    assert seen == [(b0, b0), (b1, b1)]
    assert learner.env.num_stops == b0 and learner.ugv is base0 and learner.ugv_net.base is base0
    # The checkpoint's stop graph (the UGV network's buffers) is layout 0's.
    params = dict(base0.named_parameters())
    saved = {k: v.shape for k, v in many.state()["ugv"].items() if k not in params}
    assert saved and saved == {k: v.shape for k, v in base0.state_dict().items()
                               if k not in params}
    one = make_trainer(tiny(tmp_path / "one", iterations=1))
    one.train(progress=False)
    cut = make_trainer(tiny(tmp_path / "cut", map_seeds=2, iterations=1))
    cut.train(progress=False)
    for k, v in _params(one.state()).items():
        torch.testing.assert_close(_params(cut.state())[k], v, rtol=0, atol=0, msg=k)
    two = make_trainer(tiny(tmp_path / "two"))
    two.train(progress=False)
    assert any(not torch.equal(v, _params(two.state())[k])
               for k, v in _params(many.state()).items())


def test_population_on_several_layouts_resumes_exactly(tmp_path):
    """A population on 2 layouts stopped after iteration 0 and resumed (iteration 1 on the
    other layout, rebuilt by the new process) ends bit for bit where an uninterrupted one
    does."""
    whole = PopulationTrainer(tiny(tmp_path / "whole", map_seeds=2), SEEDS[:2])
    whole.train(progress=False)
    cut = PopulationTrainer(tiny(tmp_path / "cut", map_seeds=2, iterations=1), SEEDS[:2])
    cut.train(progress=False)
    again = PopulationTrainer(tiny(tmp_path / "cut", map_seeds=2, iterations=2,
                                   resume=str(cut.pop_dir)))
    again.train(progress=False)
    for r in range(2):
        for k, v in _params(whole.run_state(r)).items():
            torch.testing.assert_close(_params(again.run_state(r))[k], v, rtol=0, atol=0)


@pytest.mark.parametrize("kw, match", [
    ({"map": "kaist", "map_seeds": 2}, "only a built-in map"),
    ({"method": "maddpg", "map_seeds": 2}, "IPPO method"),
    ({"map_seeds": 0}, "map_seeds"),
])
def test_map_seeds_refuses_what_has_one_layout(kw, match):
    with pytest.raises(ValueError, match=match):
        TrainConfig(**kw).resolved()


def test_lone_direct_calls_the_networks_without_vmap(tmp_path):
    """``lone_direct``: a lone run calls its networks directly (a population ignores it);
    its first episode is the vmapped run's bit for bit, and its parameters stay within
    float32 rounding amplified by Adam of the vmapped run's (and of its seed in a
    population), the bound its docstring states."""
    direct = make_trainer(tiny(tmp_path / "direct", lone_direct=True))
    assert direct.learner.ugv_net._direct and direct.learner.uav_net._direct
    hist = direct.train(progress=False)
    vm = make_trainer(tiny(tmp_path / "vmap"))
    assert not vm.learner.ugv_net._direct
    vm_hist = vm.train(progress=False)
    assert hist[0]["efficiency"] == vm_hist[0]["efficiency"]
    got, want = _params(direct.state()), _params(vm.state())
    diff = max((got[k] - v).abs().max().item() for k, v in want.items())
    assert 0 < diff < 1e-4
    pop = PopulationTrainer(tiny(tmp_path / "pop", lone_direct=True), SEEDS)
    assert not pop.learner.ugv_net._direct


def test_default_population_matches_to_rounding(tmp_path):
    """With the default (fast) settings, ``lone_direct``, ``minibatch_width="tight"`` and
    ``population_calls="loop"``, run r of a population still ends with its lone run's
    parameters to float32 rounding amplified by Adam: within 1e-4 after two iterations, the
    same first episode bit for bit; and the tight width does change the bits (else this
    test would test nothing new)."""
    fast = dict(lone_direct=True, minibatch_width="tight", population_calls="loop")
    assert all(getattr(TrainConfig(), k) == v for k, v in fast.items())
    pop = PopulationTrainer(tiny(tmp_path / "pop", **fast), SEEDS)
    hist = pop.train(progress=False)
    lone = make_trainer(tiny(tmp_path / "lone", seed=SEEDS[1], **fast))
    lone_hist = lone.train(progress=False)
    got, want = _params(pop.run_state(1)), _params(lone.state())
    diff = max((got[k] - v).abs().max().item() for k, v in want.items())
    assert 0 < diff < 1e-4
    assert hist[1][0]["efficiency"] == lone_hist[0]["efficiency"]
    exact = PopulationTrainer(tiny(tmp_path / "exact"), SEEDS)
    exact.train(progress=False)
    assert any(not torch.equal(v, _params(exact.run_state(1))[k]) for k, v in got.items())


def test_loop_population_is_its_lone_direct_runs_bit_for_bit(tmp_path):
    """``population_calls="loop"``: a population calls each run's networks on that run's
    slice as its lone run called directly does, so with the configuration's fixed width run
    r ends bit for bit where the lone run of seed r ends (parameters and Adam moments)."""
    pop = PopulationTrainer(tiny(tmp_path / "pop", population_calls="loop"), SEEDS)
    assert pop.learner.ugv_net._loop and pop.learner.uav_net._loop
    pop.train(progress=False)
    for r, s in list(enumerate(SEEDS))[:2]:
        lone = make_trainer(tiny(tmp_path / f"lone{s}", seed=s, lone_direct=True))
        assert not lone.learner.ugv_net._loop
        lone.train(progress=False)
        got, want = pop.run_state(r), lone.state()
        for k, v in _params(want).items():
            assert torch.equal(_params(got)[k], v), k
        for opt in ("opt_ugv", "opt_uav"):
            for i, st in want[opt]["state"].items():
                assert torch.equal(got[opt]["state"][i]["exp_avg_sq"], st["exp_avg_sq"])
