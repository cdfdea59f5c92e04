"""The metric table (``garl_warp.metrics``) against what every backend reports, the Warp
arrays that hold it, and the paper's published columns."""

import pytest
import torch

from garl_warp.env import BACKENDS, make_env
from garl_warp.metrics import (
    EPISODE_KEYS,
    EPISODE_METRICS,
    METRIC_KEYS,
    PAPER_KEYS,
    PRINT_ORDER,
    RETURN_KEYS,
)
from garl_warp.paper import METRICS, TABLE2, TABLE3


def test_rows_are_distinct_and_complete():
    for attr in ("key", "symbol", "name", "tag", "column", "field"):
        values = [getattr(m, attr) for m in EPISODE_METRICS]
        assert len(set(values)) == len(values), f"two rows share a {attr}"
    figures = [m.figure for m in EPISODE_METRICS if m.figure is not None]
    assert len(set(figures)) == len(figures)
    assert [m.column for m in PRINT_ORDER] == list(range(len(EPISODE_METRICS)))
    assert {m.kind for m in EPISODE_METRICS} == {"metric", "return"}
    assert EPISODE_KEYS == METRIC_KEYS + RETURN_KEYS


def test_paper_values_have_the_paper_columns():
    assert METRICS == PAPER_KEYS == ("efficiency", "collection_ratio", "fairness", "cooperation",
                                     "energy_ratio")
    for methods in TABLE3.values():
        assert all(len(v) == len(PAPER_KEYS) for v in methods.values())
    for sweeps in TABLE2.values():
        assert all(set(cols) <= set(PAPER_KEYS) for cols in sweeps.values())


@pytest.mark.parametrize("backend", BACKENDS)
def test_every_backend_reports_the_table(backend):
    env = make_env("kaist-like", num_worlds=2, backend=backend, episode_slots=4, seed=1)
    env.reset()
    g = torch.Generator().manual_seed(0)
    for _ in range(4):
        _, _, term, _, info = env.step(env.random_action(g))
    assert bool(term.all())
    assert tuple(info["episode"]) == EPISODE_KEYS
    for m in EPISODE_METRICS:
        v = info["episode"][m.key]
        assert v.shape == (2,) and bool(torch.isfinite(v).all()), m.key
        if m.kind == "metric":
            assert bool((v >= 0).all()), m.key
        if m.bounded:
            assert bool((v <= 1).all()), m.key


def test_warp_data_holds_every_row():
    from garl_warp.env.warp_env import WarpEnv

    env = make_env("kaist-like", num_worlds=3)
    assert isinstance(env, WarpEnv)
    for m in EPISODE_METRICS:
        arr = getattr(env.data, m.field)
        assert arr.shape == (3,), m.field
        # The info dict views that very array (zero-copy), not a copy of it.
        assert env.info["episode"][m.key].data_ptr() == arr.ptr
