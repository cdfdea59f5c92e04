"""The update's minibatch steps replayed as CUDA graphs (``TrainConfig.cuda_graphs``)
against the same steps launched one by one, on a card.

With ``minibatch_width="fixed"`` both run the same kernels on the same shapes in the same
order, so a run ends at the same parameters; ``tight`` rounds the graphed width up
(``training.graphs.bucket``), so the padded sums differ in rounding only. Adam steps a
weight by about its step size whatever the gradient, so where a rounding difference
flips a near-zero gradient the weights part by up to twice the step size per step: the
comparisons over iterations use small step sizes."""

import warnings

import pytest
import torch
from torch.utils._pytree import tree_unflatten

from garl_warp.models.registry import method_names
from garl_warp.training import make_trainer
from garl_warp.training.config import TrainConfig
from garl_warp.training.population import PopulationTrainer
from tests.test_population import _params

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


def _cfg(tmp_path, **kw) -> TrainConfig:
    from garl_warp.env.config import EnvConfig

    base = dict(method="garl", map="kaist-like", num_worlds=64, iterations=3, hidden=16,
                epochs=2, device="cuda", max_minutes=None, checkpoint_every=10,
                env=EnvConfig(episode_slots=24), run_dir=str(tmp_path))
    return TrainConfig(**{**base, **kw})


def _gap(a: dict, b: dict) -> float:
    return max(float((a[k] - b[k]).abs().max()) for k in a)


def _state(learner, prefix: str) -> list[torch.Tensor]:
    net, opt = ((learner.ugv_net, learner.opt_ugv) if prefix == "ugv" else
                (learner.uav_net, learner.opt_uav))
    return [net.flat, opt.exp_avg, opt.exp_avg_sq, opt.steps]


@pytest.mark.parametrize("amp", [True, False])
def test_a_replayed_step_is_the_eager_step(tmp_path, amp):
    """The captured step of each agent type, replayed on the inputs of its last replay
    from the same state, against the same step launched one by one: the same losses,
    gradient norms and new parameters and Adam moments."""
    tr = make_trainer(_cfg(tmp_path, cuda_graphs=True, minibatch_width="fixed", amp=amp,
                           iterations=2))
    tr.train(progress=False)
    learner = tr.learner
    for prefix in ("ugv", "uav"):
        step = learner._graphs[prefix]
        assert step.captured >= 1
        _, static, _ = next(iter(step._graphs.values()))
        spec = next(iter(step._graphs))[0]
        args = tree_unflatten([t.clone() for t in static], spec)
        before = [t.clone() for t in _state(learner, prefix)]
        d, gn, _, active = learner._minibatch(prefix, *args)
        eager = ({k: v.clone() for k, v in d.items()}, gn.clone(), active.clone(),
                 [t.clone() for t in _state(learner, prefix)])
        with torch.no_grad():
            for t, b in zip(_state(learner, prefix), before, strict=True):
                t.copy_(b)
        d, gn, _, active = step(*args)
        assert torch.equal(active, eager[2]) and bool(active.any())
        for k, v in d.items():
            torch.testing.assert_close(v, eager[0][k], rtol=1e-5, atol=1e-6, msg=k)
        torch.testing.assert_close(gn, eager[1], rtol=1e-5, atol=1e-6)
        # Adam's step is about lr in size whatever the gradient: a rounding difference in
        # a near-zero gradient moves a weight by up to 2 lr.
        lr = getattr(tr.cfg, f"lr_{prefix}")
        for name, t, e in zip(("flat", "exp_avg", "exp_avg_sq", "steps"),
                              _state(learner, prefix), eager[3], strict=True):
            gap = float((t.detach().double() - e.double()).abs().max())
            assert gap <= (2.5 * lr if name == "flat" else 1e-5 * float(e.abs().max())), \
                (prefix, name, gap)
            print(prefix, name, "max |replay - eager|", gap)


@pytest.mark.parametrize("width", ["fixed", "tight"])
def test_graphed_training_follows_the_eager_one(tmp_path, width):
    """Three iterations with graphs and without, at step sizes small enough that rounding
    differences stay small: the same episodes, the same losses, and graphs replayed.
    ``fixed``: bit for bit (measured on an H200). ``tight``: the graphed width is rounded
    up, so the sums' rounding differs and a few actions of the later rollouts flip (0.26 %
    of the efficiency in iteration 1 on an H200); losses within 5 % (a graph reading stale
    data would be off by far more)."""
    small = dict(lr_ugv=1e-5, lr_uav=1e-5, minibatch_width=width)
    runs = {}
    for graphs in (True, False):
        tr = make_trainer(_cfg(tmp_path / str(graphs), cuda_graphs=graphs, **small))
        runs[graphs] = (tr, tr.train(progress=False))
    (g, g_hist), (e, e_hist) = runs[True], runs[False]
    assert g.learner.graphed and not e.learner.graphed
    captured = {k: s.captured for k, s in g.learner._graphs.items()}
    assert set(captured) == {"act", "ugv", "uav"} and all(captured.values())
    assert g_hist[0]["efficiency"] == e_hist[0]["efficiency"]
    rel = 0.0 if width == "fixed" else 5e-2
    for it, (a, b) in enumerate(zip(g_hist, e_hist, strict=True)):
        assert a["efficiency"] == pytest.approx(b["efficiency"], rel=rel / 5), it
        for k in ("loss_ugv_value", "loss_uav_value", "loss_ugv_entropy", "loss_uav_entropy"):
            assert a[k] == pytest.approx(b[k], rel=rel), (it, k)
        for k in ("loss_ugv_steps", "loss_uav_steps"):
            assert a[k] == b[k], (it, k)
    gap = _gap(_params(g.state()), _params(e.state()))
    steps = max(sum(h[k] for h in e_hist) for k in ("loss_ugv_steps", "loss_uav_steps"))
    assert gap == 0.0 if width == "fixed" else gap <= 2 * 1e-5 * steps, gap


def test_graphed_population_is_its_eager_population(tmp_path):
    """A population of 2 (called run by run, the default) replays its steps too and
    follows its eager self as a lone run does (test above)."""
    cfg = dict(minibatch_width="fixed", lr_ugv=1e-5, lr_uav=1e-5)
    g = PopulationTrainer(_cfg(tmp_path / "g", cuda_graphs=True, **cfg), (0, 1))
    g_hist = g.train(progress=False)
    e = PopulationTrainer(_cfg(tmp_path / "e", cuda_graphs=False, **cfg), (0, 1))
    e_hist = e.train(progress=False)
    assert g.learner._graphs and all(s.captured for s in g.learner._graphs.values())
    for r in range(2):
        for a, b in zip(g_hist[r], e_hist[r], strict=True):
            assert a["efficiency"] == pytest.approx(b["efficiency"], rel=1e-3)
            assert a["loss_ugv_value"] == pytest.approx(b["loss_ugv_value"], rel=1e-2)
            assert a["loss_uav_value"] == pytest.approx(b["loss_uav_value"], rel=1e-2)


@pytest.mark.parametrize("method", method_names("ippo"))
def test_every_method_trains_on_graphs(tmp_path, method):
    """Every IPPO method's networks capture (no host sync in them: a failed capture would
    fall back to launches with a warning) and train as they do without graphs."""
    runs = {}
    for graphs in (True, False):
        tr = make_trainer(_cfg(tmp_path / str(graphs), method=method, cuda_graphs=graphs,
                               iterations=2, minibatch_width="fixed", lr_ugv=1e-5,
                               lr_uav=1e-5))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            runs[graphs] = (tr, tr.train(progress=False))
        assert not [w for w in caught if "graph capture failed" in str(w.message)]
    g = runs[True][0].learner
    assert all(s.captured and not s.failed for s in g._graphs.values()), \
        {k: (s.captured, s.failed) for k, s in g._graphs.items()}
    for a, b in zip(runs[True][1], runs[False][1], strict=True):
        assert a["efficiency"] == pytest.approx(b["efficiency"], rel=1e-2)
        assert a["loss_ugv_value"] == pytest.approx(b["loss_ugv_value"], rel=5e-2)
