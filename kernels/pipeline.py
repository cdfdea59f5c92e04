"""The whole slot as a fixed sequence of stage launches (capturable in a CUDA graph).

:data:`STAGES` is that sequence; :func:`step` runs it and the per-stage profile
(``garl_warp.bench.profile``) times it, so the two cannot disagree about what a slot is.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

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


class Stage(NamedTuple):
    """One host function of the slot and the name the profile reports it under."""

    name: str
    run: Callable[[Model, Data], None]


def _observe_done(m: Model, d: Data) -> None:
    # The worlds just reset need their first observation; the others keep this slot's.
    observe(m, d, only_done=True)


STAGES: tuple[Stage, ...] = (
    Stage("ugv_act", ugv_act),
    Stage("uav_move", uav_move),
    Stage("collect", collect),
    Stage("uav_rewards", uav_rewards),
    Stage("uav_return", uav_return),
    Stage("reward_costs", reward_costs),
    Stage("episode_step", episode_step),
    Stage("observe", observe),
    Stage("keep_final", keep_final),
    Stage("reset_worlds", reset_worlds),
    Stage("observe_done", _observe_done),
)
"""The stages of one slot in SPEC §1 order; the last three only touch worlds whose episode
ended (the final observation kept, the auto-reset, the reset worlds' first observation)."""


def step(m: Model, d: Data) -> None:
    """One slot for every world (SPEC §1 order), auto-reset of finished worlds included.

    Reads the actions in ``d.act_*``; writes rewards, flags, metrics and observations.
    No host synchronisation and no allocation.
    """
    for stage in STAGES:
        stage.run(m, d)


def reset(m: Model, d: Data) -> None:
    """Reset every world and build the first observations."""
    reset_worlds(m, d, force=True)
    observe(m, d)
