"""The learner interface: what the training loop (:class:`.loop.Trainer`) needs of a learning
algorithm, and what a learner must do so that a stopped run resumes exactly.

The loop owns everything around learning: the run folder and its lock, resume, signals,
checkpoints, tensorboard, the progress bar, ``best.pt`` and the iteration count. Before
each iteration it seeds torch's global RNG and a CPU ``torch.Generator`` from (seed,
iteration, rank), then calls :meth:`Learner.rollout` and :meth:`Learner.update`. A
checkpoint is :meth:`Learner.state_dict` with the loop's own keys (:data:`LOOP_KEYS`)
added. A resumed run builds the learner afresh and loads that state, so a learner resumes
exactly when (1) everything that carries over from one iteration to the next is in its
state dict and (2) every random draw comes from the RNGs the loop seeds.

A learner is registered per ``--method`` in :mod:`garl_warp.models.registry` (the IPPO
methods share :class:`.ippo.IPPO`) and built as ``cls(cfg, rank, world_size)``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import torch
from torch import nn

from garl_warp.env.base import BatchedEnvBase

from .config import TrainConfig

LOOP_KEYS = ("iteration", "config", "history", "best_lambda", "world_size")
"""Checkpoint keys the loop writes beside a learner's state; a learner uses none of them."""


class Learner(ABC):
    """A learning algorithm driven by the training loop (module docstring).

    Subclasses build, in ``__init__`` and after calling this one, their env as
    :attr:`env` (worlds ``[rank W, (rank + 1) W)`` of the run, env seed ``cfg.seed``),
    networks, optimisers and buffers; nothing is allocated later. The loop has seeded
    torch's RNG with ``cfg.seed`` just before, so the initial weights follow the seed. A
    configuration the learner cannot train (several processes for a one-process method,
    say) is a ``ValueError``.

    Args:
        cfg: the resolved run configuration (:meth:`TrainConfig.resolved`: device,
            worlds and iterations filled in).
        rank, world_size: this process and the number of processes (torchrun), 0 and 1
            in a single process.
    """

    env: BatchedEnvBase
    """The training worlds: ``cfg.num_worlds`` of them, reset by episode number."""

    def __init__(self, cfg: TrainConfig, rank: int = 0, world_size: int = 1):
        self.cfg = cfg
        self.rank, self.world_size = rank, world_size
        self.device = torch.device(cfg.device)

    @abstractmethod
    def rollout(self, iteration: int) -> dict[str, torch.Tensor]:
        """One T-slot episode in every world from ``env.reset(episode=iteration)``, kept
        for :meth:`update` (a rollout buffer, a replay ring ...).

        For exact resume the sampling draws only from torch's global RNG, which the loop
        has seeded for this iteration.

        Returns:
            the episode's metrics, ``info["episode"]`` of the last step (each key (W,)).
        """

    @abstractmethod
    def update(self, iteration: int, gen: torch.Generator) -> dict[str, torch.Tensor]:
        """Learn from the data of :meth:`rollout` (and, off-policy, earlier ones).

        For exact resume the draws (minibatch order, replay samples, noise) come from
        ``gen`` (a CPU generator seeded for this iteration) or torch's global RNG.

        Returns:
            scalar tensors, logged as ``loss_<key>`` in the history and ``losses/<key>``
            in tensorboard.
        """

    @abstractmethod
    def state_dict(self) -> dict:
        """Everything that carries over from one iteration to the next: weights (target
        networks too), optimiser states (Adam moments and step counts), normalisers'
        running statistics, replay buffers with their positions and priorities (or as
        much of them as the method chooses to keep; a part left out makes a resumed run
        differ from an uninterrupted one). No RNG state: the loop reseeds every
        iteration.

        The values may alias live tensors (the loop copies them where it keeps a
        snapshot); the keys are the learner's own, none of :data:`LOOP_KEYS`.
        """

    @abstractmethod
    def load_state_dict(self, state: dict) -> None:
        """Put back a :meth:`state_dict` (from a checkpoint read onto the CPU, or a
        snapshot the loop took), after which :meth:`rollout` and :meth:`update` continue
        exactly as the learner that saved it would have. ``state`` also holds the loop's
        keys, which a learner ignores."""

    @abstractmethod
    def networks(self) -> list[nn.Module]:
        """The trained networks, whose parameters every rank keeps equal (the loop
        reports their spread across ranks under torchrun)."""
