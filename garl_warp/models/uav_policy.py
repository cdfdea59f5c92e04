"""The UAV actor-critic (eq. 17): a CNN over the local crop plus the vector, a 2-D
Gaussian move and a value."""

from __future__ import annotations

import torch
from torch import nn
from torch.distributions import Normal


class UAVPolicy(nn.Module):
    """Actor-critic shared by all UAVs.

    Args:
        crop_cells: S, cells a side of the crop. vec_dim: size of the vector.
        data_norm: GB per unit of the data channel. hidden: feature size.

    Shapes (M UAV samples):
        crop (M, 3, S, S), vec (M, vec_dim) -> move (M, 2), logp (M,), value (M,).
    """

    def __init__(self, crop_cells: int = 16, vec_dim: int = 6, data_norm: float = 1.5,
                 hidden: int = 128):
        super().__init__()
        self.data_norm = data_norm
        self.cnn = nn.Sequential(
            nn.Conv2d(3, 16, 3, padding=1), nn.ReLU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(32, 32, 3, stride=2, padding=1), nn.ReLU(), nn.Flatten())
        with torch.no_grad():
            n = self.cnn(torch.zeros(1, 3, crop_cells, crop_cells)).shape[1]
        self.body = nn.Sequential(nn.Linear(n + vec_dim, hidden), nn.ReLU())  # phi_v
        self.mean = nn.Linear(hidden, 2)
        self.log_std = nn.Parameter(torch.full((2,), -0.5))
        self.value = nn.Linear(hidden, 1)
        nn.init.zeros_(self.mean.bias)
        nn.init.orthogonal_(self.mean.weight, gain=0.01)

    def features(self, crop: torch.Tensor, vec: torch.Tensor) -> torch.Tensor:
        c = crop.float()
        c = torch.cat([c[:, :1], c[:, 1:2] / self.data_norm, c[:, 2:]], dim=1)
        return self.body(torch.cat([self.cnn(c), vec.float()], dim=-1))

    def dist(self, crop: torch.Tensor, vec: torch.Tensor) -> tuple[Normal, torch.Tensor]:
        h = self.features(crop, vec)
        return Normal(self.mean(h), self.log_std.exp()), self.value(h).squeeze(-1)

    def act(self, crop: torch.Tensor, vec: torch.Tensor, deterministic: bool = False):
        d, value = self.dist(crop, vec)
        move = d.mean if deterministic else d.sample()
        return move, d.log_prob(move).sum(-1), value

    def evaluate(self, crop: torch.Tensor, vec: torch.Tensor, move: torch.Tensor):
        d, value = self.dist(crop, vec)
        return d.log_prob(move).sum(-1), d.entropy().sum(-1), value
