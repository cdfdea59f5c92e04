"""The whole slot as a fixed sequence of stage launches (capturable in a CUDA graph)."""

from .collection import collect
from .metrics import episode_step
from .observations import keep_final, observe
from .reset import reset_worlds
from .reward_costs import reward_costs
from .rewards import uav_rewards
from .types import Data, Model
from .uav_motion import uav_move
from .uav_return import uav_return
from .ugv import ugv_act


def step(m: Model, d: Data) -> None:
    """One slot for every world (SPEC §1 order), auto-reset of finished worlds included.

    Reads the actions in ``d.act_*``; writes rewards, flags, metrics and observations.
    No host synchronisation and no allocation.
    """
    ugv_act(m, d)
    uav_move(m, d)
    collect(m, d)
    uav_rewards(m, d)
    uav_return(m, d)
    reward_costs(m, d)
    episode_step(m, d)
    observe(m, d)
    keep_final(m, d)
    reset_worlds(m, d)
    observe(m, d, only_done=True)


def reset(m: Model, d: Data) -> None:
    """Reset every world and build the first observations."""
    reset_worlds(m, d, force=True)
    observe(m, d)
