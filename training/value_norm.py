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
from .ppo import row_sum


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


class RunNormalisers:
    """One :class:`ReturnNormaliser` per run of a population, updated together.

    Args:
        runs: R. decay: as :class:`ReturnNormaliser`'s. device: of the statistics.

    Attributes:
        mean, var (R,) float32; updates (R,) long.
    """

    def __init__(self, runs: int, decay: float, device):
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"RunNormalisers.decay must be in [0, 1), got {decay!r}")
        self.decay = decay
        self.mean = torch.zeros(runs, device=device)
        self.var = torch.ones(runs, device=device)
        self.updates = torch.zeros(runs, dtype=torch.long, device=device)

    @torch.no_grad()
    def update(self, x: torch.Tensor, mask: torch.Tensor) -> None:
        """Fold in each run's returns where ``mask`` is set (pooled over ranks when
        distributed); a run with none keeps its statistics.

        Shapes: x, mask (R, n)."""
        w = mask.float()
        xf = torch.where(mask, x.float(), torch.zeros_like(x, dtype=torch.float32))
        s = ddp.sum_tensor(torch.stack([row_sum(xf), row_sum(xf ** 2), row_sum(w)]))
        n = s[2]
        seen = n > 0
        mean = s[0] / n.clamp(min=1.0)
        var = (s[1] / n.clamp(min=1.0) - mean ** 2).clamp(min=0.0)
        d = torch.where(self.updates > 0, self.decay, 0.0)
        self.mean.copy_(torch.where(seen, d * self.mean + (1 - d) * mean, self.mean))
        self.var.copy_(torch.where(seen, d * self.var + (1 - d) * var, self.var))
        self.updates += seen.long()

    @property
    def std(self) -> torch.Tensor:
        """(R,)"""
        return self.var.sqrt().clamp(min=1e-4)

    def normalise(self, x: torch.Tensor) -> torch.Tensor:
        """Shapes: x (R, ...) -> (R, ...)."""
        shape = (-1, *([1] * (x.dim() - 1)))
        return (x - self.mean.view(shape)) / self.std.view(shape)

    def denormalise(self, x: torch.Tensor) -> torch.Tensor:
        """Shapes: x (R, ...) -> (R, ...)."""
        shape = (-1, *([1] * (x.dim() - 1)))
        return x * self.std.view(shape) + self.mean.view(shape)

    def run_state_dict(self, r: int) -> dict[str, torch.Tensor]:
        """Run r's statistics in :class:`ReturnNormaliser`'s ``state_dict`` format."""
        return {"mean": self.mean[r].clone(), "var": self.var[r].clone(),
                "updates": self.updates[r].clone()}

    def load_run_state_dict(self, r: int, state: dict[str, torch.Tensor]) -> None:
        self.mean[r] = state["mean"]
        self.var[r] = state["var"]
        self.updates[r] = state["updates"]
