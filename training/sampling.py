"""Counter-based randomness for IPPO: every draw of a run is a hash of (run key, slot,
purpose, element), so R runs trained in one batch draw, without a loop over runs, exactly
what each draws alone (a lone run is a population of one, the same code path).

Keys follow (seed, iteration, rank) as the loop's RNG seeds do, so a resumed run repeats
what it would have drawn. The hash is the env's (``garl_warp.env.torch_env.uniform01``'s
mix), on int64 tensors holding 32-bit values.
"""

from __future__ import annotations

import math

import torch

from garl_warp.env.torch_env import MASK32, mix32

ROLLOUT, UPDATE = 1, 2
"""Phases of an iteration, each with its own stream."""
RELEASE, TARGET, GATE, UAV_MOVE, UGV_ROWS, UAV_ROWS = range(1, 7)
"""Purposes of the draws within a slot (or, in the update, within an epoch)."""
GAMMA_TRIES = 8
"""Candidates per gamma draw (Marsaglia-Tsang accepts each with probability >= 0.95 for
shape >= 1, so all eight fail with probability < 4e-11; the draw then takes the shape
minus 1/3, the mode of the proposal)."""


def stream_keys(seeds: torch.Tensor, iteration: int, rank: int, phase: int) -> torch.Tensor:
    """One 32-bit key per run. Shapes: seeds (R,) int64 -> (R,) int64."""
    h = mix32((seeds & MASK32) ^ 0x2545F491)
    h = mix32(h ^ ((iteration * 0x9E3779B9) & MASK32))
    h = mix32(h ^ ((rank * 0x85EBCA6B + phase * 0xC2B2AE35) & MASK32))
    return h


def uniform(keys: torch.Tensor, counter: int | torch.Tensor, purpose: int,
            shape: tuple[int, ...]) -> torch.Tensor:
    """Uniform draws in (0, 1), the same for run r whatever the other runs are; the
    counter (a slot or an epoch) may be a 0-dim int64 tensor on the keys' device (the same
    draws: the arithmetic is int64 either way).

    Shapes: keys (R,) int64 -> (R, *shape) float32."""
    n = math.prod(shape)
    h = mix32(keys ^ (((counter + 1) * 0x27D4EB2F + purpose * 0x165667B1) & MASK32))
    idx = torch.arange(n, device=keys.device, dtype=torch.int64)
    h = mix32(h[:, None] ^ ((idx * 0xC2B2AE35 + 0x61C88647) & MASK32))
    # (k + 0.5) / 2^24 keeps the draw away from 0 and 1 (logs stay finite).
    u = ((h >> 8).to(torch.float32) + 0.5) * (1.0 / 16777216.0)
    return u.view(keys.shape[0], *shape)


def bernoulli(logits: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """1 with probability sigmoid(logits), as float. Shapes: logits, u (...) -> (...)."""
    return (u < torch.sigmoid(logits.float())).float()


def categorical(logits: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Gumbel-max draws over the last dim (a masked -1e9 logit is never drawn).

    Shapes: logits, u (..., K) -> (...) long."""
    return (logits.float() - torch.log(-torch.log(u))).argmax(-1)


def normal(u1: torch.Tensor, u2: torch.Tensor) -> torch.Tensor:
    """Standard normal draws (Box-Muller). Shapes: u1, u2 (...) -> (...)."""
    return torch.sqrt(-2.0 * torch.log(u1)) * torch.cos(2.0 * math.pi * u2)


def gamma(shape: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Gamma(shape, 1) draws for shape >= 1 (Marsaglia-Tsang, :data:`GAMMA_TRIES`
    candidates, the first accepted one).

    Shapes: shape (...); u (..., GAMMA_TRIES, 3) -> (...)."""
    d = (shape - 1.0 / 3.0).unsqueeze(-1)
    c = 1.0 / torch.sqrt(9.0 * d)
    x = normal(u[..., 0], u[..., 1])
    v = (1.0 + c * x) ** 3
    ok = (v > 0) & (torch.log(u[..., 2]) < 0.5 * x * x + d - d * v
                    + d * torch.log(v.clamp(min=1e-30)))
    first = ok.to(torch.int8).argmax(-1, keepdim=True)
    draw = (d * v).gather(-1, first).squeeze(-1)
    return torch.where(ok.any(-1), draw, d.squeeze(-1))


def beta(a: torch.Tensor, b: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Beta(a, b) draws for a, b >= 1 as X / (X + Y) of two gamma draws.

    Shapes: a, b (...); u (..., 2, GAMMA_TRIES, 3) -> (...)."""
    x, y = gamma(a, u[..., 0, :, :]), gamma(b, u[..., 1, :, :])
    return x / (x + y)
