"""Training (installed as ``garl_warp.training``): one loop (:mod:`.loop`) drives every
learner (:mod:`.learner`; :mod:`.ippo` for GARL and the IPPO baselines, :mod:`.maddpg`).
:func:`make_trainer` is how every command, benchmark and experiment gets a run.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .config import TrainConfig
    from .loop import Trainer


def make_trainer(cfg: TrainConfig, explicit: set[str] | None = None) -> Trainer:
    """The training run of ``cfg``: a new run folder, or with ``cfg.resume`` the run there
    with its own settings and method (only ``iterations`` and ``max_minutes`` may change).
    The learner is the one the method registry names for the method.

    Args:
        explicit: with ``cfg.resume``, the fields the command line set
            (:func:`.run.explicit_fields`); ``None`` counts those that differ from the
            defaults.

    Raises:
        ValueError: a setting out of range, a resume that changes the run's settings, a
            ``num_worlds`` that cannot fit.
    """
    # Imported here: the package is imported for its configuration alone (the command
    # line's parsing), which should not pull in the env, the models and the loop.
    from .loop import Trainer

    return Trainer(cfg, explicit)
