"""The UAV actor-critic (eq. 17): a CNN over the local crop plus the vector, a bounded 2-D
move distribution and a value.

Two move distributions (``dist``), both with every move of length 0 to delta_max reachable
(a hover included):

- ``beta`` (ours, the default): per axis ``(move + 1) / 2 ~ Beta(a, b)`` with
  ``a, b = 1 + softplus(head)``, so moves stay in [-1, 1] and the density can concentrate
  anywhere in it, on 0 as well as at the edge.
- ``normal`` (the authors'): per axis ``N(tanh(mu), exp(tanh(s)))`` with ``s`` a learned
  vector, so the std stays within [1/e, e]; the env clips the move's norm to 1.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.distributions import Beta, Normal

from .uav_encoder import UAVEncoder

UAV_DISTS = ("beta", "normal")
_EDGE = 1e-5  # Beta samples are kept this far inside (0, 1), so log-probs stay finite


class UAVPolicy(UAVEncoder):
    """Actor-critic shared by all UAVs: the :class:`UAVEncoder` with a move head and a value.

    Args:
        crop_cells: S, cells a side of the crop. vec_dim: size of the vector.
        data_norm: GB per unit of the data channel. hidden: feature size.
        dist: the move distribution, one of :data:`UAV_DISTS` (module docstring).

    Shapes (M UAV samples):
        crop (M, 3, S, S), vec (M, vec_dim) -> move (M, 2) in [-1, 1] per axis for
        ``beta``, logp (M,), value (M,) (in the trainer's normalised return units).
    """

    def __init__(self, crop_cells: int = 16, vec_dim: int = 6, data_norm: float = 1.5,
                 hidden: int = 128, dist: str = "beta"):
        if dist not in UAV_DISTS:
            raise ValueError(f"UAVPolicy: unknown dist {dist!r}; choose from {UAV_DISTS}")
        super().__init__(crop_cells, vec_dim, data_norm, hidden)
        self.dist_kind = dist
        # beta: 4 outputs (a and b per axis); normal: 2 (the mean per axis).
        self.head = nn.Linear(hidden, 4 if dist == "beta" else 2)
        # normal: exp(tanh(-0.55)) = 0.61, a start as broad as the beta head's (std 0.48).
        self.std_param = nn.Parameter(torch.full((2,), -0.55)) if dist == "normal" else None
        self.value = nn.Linear(hidden, 1)
        nn.init.zeros_(self.head.bias)
        nn.init.orthogonal_(self.head.weight, gain=0.01)

    def features(self, crop: torch.Tensor, vec: torch.Tensor) -> torch.Tensor:
        """The encoder's features (M, hidden)."""
        return UAVEncoder.forward(self, crop, vec)

    def heads(self, crop: torch.Tensor, vec: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The raw outputs, tensors only (a population ``vmap``s over it): the
        distribution's parameters (M, 4) (beta: a and b per axis, each >= 1) or (M, 4)
        (normal: mean and std per axis), and the value (M,)."""
        h = self.features(crop, vec)
        out = self.head(h).float()
        if self.dist_kind == "beta":
            par = 1.0 + nn.functional.softplus(out)
        else:
            par = torch.cat([torch.tanh(out),
                             torch.tanh(self.std_param).exp().expand_as(out)], -1)
        return par, self.value(h).squeeze(-1)

    def dist_of(self, par: torch.Tensor):
        """The move distribution (over x in (0, 1)^2 for beta, over the move for normal)
        of :meth:`heads`' parameters (..., 4)."""
        # No argument checks (host syncs; see ugv_base.distributions_of): heads() makes
        # a, b >= 1 and std > 0.
        if self.dist_kind == "beta":
            return Beta(par[..., :2], par[..., 2:], validate_args=False)
        return Normal(par[..., :2], par[..., 2:], validate_args=False)

    def dist(self, crop: torch.Tensor, vec: torch.Tensor):
        """The move distribution and the value."""
        par, value = self.heads(crop, vec)
        return self.dist_of(par), value

    def move_of(self, x: torch.Tensor) -> torch.Tensor:
        """The move of a draw ``x`` of the distribution (beta: x in (0, 1) per axis)."""
        return 2 * x.clamp(_EDGE, 1 - _EDGE) - 1 if self.dist_kind == "beta" else x

    def log_prob_entropy(self, par: torch.Tensor, move: torch.Tensor
                         ) -> tuple[torch.Tensor, torch.Tensor]:
        """Log-prob and entropy of ``move`` (..., 2) under :meth:`heads`' parameters
        (..., 4); each (...)."""
        d = self.dist_of(par)
        return self._logp(d, move), self._entropy(d)

    def _logp(self, d, move: torch.Tensor) -> torch.Tensor:
        if self.dist_kind == "beta":
            x = ((move.float() + 1) / 2).clamp(_EDGE, 1 - _EDGE)
            return (d.log_prob(x) - math.log(2.0)).sum(-1)  # density of move = 2x - 1
        return d.log_prob(move.float()).sum(-1)

    def _entropy(self, d) -> torch.Tensor:
        ent = d.entropy()
        return (ent + math.log(2.0) if self.dist_kind == "beta" else ent).sum(-1)

    def act(self, crop: torch.Tensor, vec: torch.Tensor, deterministic: bool = False):
        """Moves, their log-probs and the values, each per sample."""
        d, value = self.dist(crop, vec)
        if self.dist_kind == "beta":
            x = d.mean if deterministic else d.sample()
            move = 2 * x.clamp(_EDGE, 1 - _EDGE) - 1
        else:
            move = d.mean if deterministic else d.sample()
        return move, self._logp(d, move), value

    def evaluate(self, crop: torch.Tensor, vec: torch.Tensor, move: torch.Tensor):
        """Log-prob, entropy and value of given moves, each (M,)."""
        d, value = self.dist(crop, vec)
        return self._logp(d, move), self._entropy(d), value
