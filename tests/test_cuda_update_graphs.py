"""The update's minibatch steps replayed as CUDA graphs (``TrainConfig.cuda_graphs``)
against the same steps launched one by one, on a card.

With ``minibatch_width="fixed"`` both run the same kernels on the same shapes in the same
order, so a run ends at the same parameters; ``tight`` rounds the graphed width up
(``training.graphs.bucket``), so the padded sums differ in rounding only."""

import pytest
import torch

from garl_warp.training import make_trainer
from garl_warp.training.config import TrainConfig
from garl_warp.training.population import PopulationTrainer

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


def _cfg(tmp_path, **kw) -> TrainConfig:
    from garl_warp.env.config import EnvConfig

    base = dict(method="garl", map="kaist-like", num_worlds=64, iterations=3, hidden=16,
                epochs=2, device="cuda", max_minutes=None, checkpoint_every=10,
                env=EnvConfig(episode_slots=24), run_dir=str(tmp_path))
    return TrainConfig(**{**base, **kw})


def _params(state: dict) -> dict[str, torch.Tensor]:
    return {f"{net}.{k}": v for net in ("ugv", "uav") for k, v in state[net].items()}


def _gap(a: dict, b: dict) -> float:
    return max(float((a[k] - b[k]).abs().max()) for k in a)


@pytest.mark.parametrize("width", ["fixed", "tight"])
def test_graphed_update_is_the_eager_update(tmp_path, width):
    runs = {}
    for graphs in (True, False):
        tr = make_trainer(_cfg(tmp_path / str(graphs), cuda_graphs=graphs,
                               minibatch_width=width))
        hist = tr.train(progress=False)
        runs[graphs] = (tr, hist)
    (g, g_hist), (e, e_hist) = runs[True], runs[False]
    assert g.learner.graphed and not e.learner.graphed
    captured = {k: s.captured for k, s in g.learner._graphs.items()}
    assert set(captured) == {("ugv", 0), ("uav", 0)} and all(n >= 1 for n in captured.values())
    # The first episode comes before any update: bit for bit.
    assert g_hist[0]["efficiency"] == e_hist[0]["efficiency"]
    gap = _gap(_params(g.state()), _params(e.state()))
    # fixed: the same kernels on the same shapes; tight: padding rows change the sums'
    # rounding, which Adam's first steps amplify (as in test_population's BOUND).
    assert gap <= (1e-6 if width == "fixed" else 1e-3), gap
    for k in ("loss_ugv_steps", "loss_uav_steps"):
        assert g_hist[-1][k] == e_hist[-1][k], k


def test_graphed_population_is_its_eager_population(tmp_path):
    """A population of 2 (called run by run, the default) replays its steps too."""
    cfg = dict(minibatch_width="fixed")
    g = PopulationTrainer(_cfg(tmp_path / "g", cuda_graphs=True, **cfg), (0, 1))
    g.train(progress=False)
    e = PopulationTrainer(_cfg(tmp_path / "e", cuda_graphs=False, **cfg), (0, 1))
    e.train(progress=False)
    assert g.learner._graphs and all(s.captured for s in g.learner._graphs.values())
    for r in range(2):
        assert _gap(_params(g.run_state(r)), _params(e.run_state(r))) <= 1e-6

