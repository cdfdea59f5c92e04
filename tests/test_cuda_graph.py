"""The CUDA-graph step against plain launches of the same kernels, on a card.

The graph replays the launches `pipeline.step` records at construction, so every array it
touches must be the one the env reads afterwards and the stream ordering must hold across
episode resets. Same seed, same actions: observations, rewards, flags, state and metrics
agree bit for bit (the same kernels run in the same order; only the launch path differs).
"""

import pytest
import torch

from garl_warp.env import make_env

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


def _actions(env, g: torch.Generator) -> dict:
    """Random actions drawn on the host (a CPU generator) and moved to the card."""
    W, U, N, B = env.num_worlds, env.num_ugvs, env.num_uavs, env.num_stops
    return {"ugv_release": torch.randint(0, 2, (W, U), generator=g).cuda(),
            "ugv_target": torch.randint(0, B, (W, U), generator=g).cuda(),
            "uav_move": (torch.rand((W, N, 2), generator=g) * 2 - 1).cuda()}


@pytest.mark.parametrize("semantics", ["authors", "paper-text"])
def test_graph_step_equals_plain_launches(semantics):
    kw = dict(num_worlds=64, seed=11, backend="warp", device="cuda", episode_slots=25,
              semantics=semantics)
    ge = make_env("kaist-like", use_graph=True, **kw)
    pe = make_env("kaist-like", use_graph=False, **kw)
    assert ge.use_graph and not pe.use_graph
    og, op = ge.reset(), pe.reset()
    for k in og:
        assert torch.equal(og[k], op[k]), k
    g = torch.Generator().manual_seed(5)
    ends = 0
    for step in range(60):
        a = _actions(ge, g)
        rg, rp = ge.step(a), pe.step(a)
        for k in rg[0]:
            assert torch.equal(rg[0][k], rp[0][k]), (k, step)
        for k in ("ugv", "uav"):
            assert torch.equal(rg[1][k], rp[1][k]), (k, step)
        assert torch.equal(rg[2], rp[2]), step
        for k in ("ugv_acted", "uav_acted", "ugv_can_release", "ugv_target_mask"):
            assert torch.equal(rg[4][k], rp[4][k]), (k, step)
        for k in ("ugv_pos", "uav_pos", "uav_energy", "sensor_data", "t"):
            assert torch.equal(ge.state[k], pe.state[k]), (k, step)
        if bool(rg[2].any()):
            ends += 1
            for k, v in rg[4]["episode"].items():
                assert torch.equal(v, rp[4]["episode"][k]), (k, step)
    assert ends == 2  # episodes of 25 slots end at steps 24 and 49


def test_graph_env_on_a_side_stream():
    """A caller working on a stream of its own: the env captures on it and the results
    equal those on the default stream."""
    kw = dict(num_worlds=32, seed=3, backend="warp", device="cuda", episode_slots=10)
    ref = make_env("kaist-like", **kw)
    s = torch.cuda.Stream()
    with torch.cuda.stream(s):
        side = make_env("kaist-like", **kw)
        side.reset()
    ref.reset()
    g = torch.Generator().manual_seed(1)
    for _ in range(15):
        a = _actions(ref, g)
        r = ref.step(a)
        with torch.cuda.stream(s):
            q = side.step(a)
        s.synchronize()
        assert torch.equal(r[1]["uav"], q[1]["uav"])
        assert torch.equal(r[0]["uav_crop"], q[0]["uav_crop"])
