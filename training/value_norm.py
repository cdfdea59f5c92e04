"""Running return statistics: the critics learn returns in standard units.

The raw returns of this task are tens to hundreds of reward units and grow as the policy
improves; a critic regressed on them (with a value clip of 0.1-0.2 in those units, as
eq. 16 is usually written) never fits. The critic's output is read as a normalised value
``(G - mean) / std`` instead, with ``mean`` and ``std`` exponential moving statistics of
the returns of the recent batches (the first batch sets them).
"""

from __future__ import annotations

import torch
from torch import nn

from . import distributed as ddp


class ReturnNormaliser(nn.Module):
    """Moving mean and variance of returns; state travels in ``state_dict``.

    Args:
        decay: weight of the old statistics at each update (0 = the last batch only).
    """

    def __init__(self, decay: float = 0.9):
        super().__init__()
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"ReturnNormaliser.decay must be in [0, 1), got {decay!r}")
        self.decay = decay
        self.register_buffer("mean", torch.zeros(()))
        self.register_buffer("var", torch.ones(()))
        self.register_buffer("updates", torch.zeros((), dtype=torch.long))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Fold in a batch of returns (1-D, any length; pooled over ranks when
        distributed). An empty batch leaves the statistics as they are."""
        s = torch.stack([x.float().sum(), (x.float() ** 2).sum(),
                         torch.tensor(float(x.numel()), device=x.device)])
        s = ddp.sum_tensor(s)
        n = float(s[2])
        if n == 0:
            return
        mean = s[0] / n
        var = (s[1] / n - mean ** 2).clamp(min=0.0)
        d = self.decay if int(self.updates) > 0 else 0.0
        self.mean.copy_(d * self.mean + (1 - d) * mean)
        self.var.copy_(d * self.var + (1 - d) * var)
        self.updates += 1

    @property
    def std(self) -> torch.Tensor:
        return self.var.sqrt().clamp(min=1e-4)

    def normalise(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def denormalise(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std + self.mean
