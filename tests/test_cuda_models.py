"""Every method's UGV policy built and run on a card (a module that makes a buffer on the
host while the stop graph lives on the device fails here, not in a user's run)."""

import pytest
import torch

from garl_warp.env import make_env
from garl_warp.models import UGVGraph
from garl_warp.models.registry import build_ugv_policy, method_names
from garl_warp.training.config import TrainConfig

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


@pytest.mark.parametrize("method", method_names("ippo"))
def test_ugv_policy_acts_on_cuda(method):
    env = make_env("kaist-like", num_worlds=4, device="cuda", validate=False)
    obs = env.reset()
    cfg = TrainConfig(method=method, hidden=16, device="cuda")
    ugv = build_ugv_policy(method, UGVGraph.from_env(env), env.num_ugvs, cfg).to(env.device)
    state = ugv.initial_state(env.num_worlds, env.num_ugvs)
    a, logp, value, _ = ugv.act(obs, env.info["ugv_can_release"], state,
                                target_mask=env.info["ugv_target_mask"])
    assert a["target"].device.type == "cuda" and torch.isfinite(logp).all()
    assert value.shape == (env.num_worlds, env.num_ugvs)
