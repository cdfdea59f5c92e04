"""The PPO maths of the IPPO learner (:mod:`.ippo`): GAE over each agent's own decisions,
the clipped surrogate and value losses (paper eq. 2, 15, 16) and batch-normalised
advantages."""

from __future__ import annotations

import torch

from . import distributed as ddp
from .config import TrainConfig


def masked_gae(rewards: torch.Tensor, values: torch.Tensor, acted: torch.Tensor,
               last_value: torch.Tensor, gamma: float, lam: float,
               segment_end: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """GAE over each agent's own decisions, for one whole episode.

    The reward an agent receives at slot t belongs to its latest decision at or before t,
    so rewards are accumulated backwards until a decision is met. The last decision
    bootstraps from ``last_value`` (the value of the observation after slot T; zeros make
    the end terminal). A decision with ``segment_end`` set ends its segment: it bootstraps
    from the value of the next slot's observation (``values[t + 1]``, or ``last_value``
    after the last slot) instead of the agent's next decision, and no advantage flows back
    across it.

    Shapes: rewards, values, acted, segment_end (T, ...); last_value (...) -> advantages,
    returns (T, ...), zero where the agent did not act.
    """
    adv = torch.zeros_like(values)
    acc = torch.zeros_like(values[0])
    next_v = last_value.to(values.dtype)
    next_adv = torch.zeros_like(values[0])
    zero = torch.zeros_like(values[0])
    T = rewards.shape[0]
    for t in range(T - 1, -1, -1):
        acc = acc + rewards[t]
        m = acted[t]
        nv, na = next_v, next_adv
        if segment_end is not None:
            after = values[t + 1] if t + 1 < T else last_value.to(values.dtype)
            nv = torch.where(segment_end[t], after, nv)
            na = torch.where(segment_end[t], zero, na)
        delta = acc + gamma * nv - values[t]
        a = delta + gamma * lam * na
        adv[t] = torch.where(m, a, zero)
        next_v = torch.where(m, values[t], next_v)
        next_adv = torch.where(m, a, next_adv)
        acc = torch.where(m, zero, acc)
    return adv, torch.where(acted, adv + values, torch.zeros_like(values))


def flight_ends(acted: torch.Tensor) -> torch.Tensor:
    """Slots where a UAV flew and does not fly in the next one (the last slot counts when
    it flew). Shapes: acted (T, W, N) bool -> (T, W, N) bool."""
    nxt = torch.cat([acted[1:], torch.zeros_like(acted[:1])])
    return acted & ~nxt


def ppo_loss(logp: torch.Tensor, old_logp: torch.Tensor, adv: torch.Tensor,
             value: torch.Tensor, old_value: torch.Tensor, ret: torch.Tensor,
             entropy: torch.Tensor, weight: torch.Tensor, cfg: TrainConfig,
             per_run: bool = False, ent_coef: torch.Tensor | None = None) -> dict:
    """Eq. 2 with the clipped ratio (eq. 15) and clipped value loss (eq. 16), averaged over
    the entries where ``weight`` is 1. ``value``, ``old_value`` and ``ret`` are in the
    same (normalised) units; ``adv`` is already normalised.

    Shapes: every tensor (M, ...) alike -> {"loss", "policy", "value", "entropy", "kl",
    "clipfrac", "explained_var"}, each a scalar tensor; with ``per_run`` dim 0 is the run
    and each is (R,), every run averaged over its own entries; ``ent_coef`` (R,) float32
    is then each run's c_2 (default ``cfg.ent_coef`` for all)."""
    dims = tuple(range(1, weight.dim())) if per_run else tuple(range(weight.dim()))

    def total(x):
        return row_sum(x) if per_run else x.sum(dim=dims)

    n = total(weight).clamp(min=1.0)
    ratio = (logp - old_logp).exp()
    pg = -torch.min(ratio * adv, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * adv)
    vf = (value - ret) ** 2
    if cfg.value_clip > 0:
        v_clip = old_value + (value - old_value).clamp(-cfg.value_clip, cfg.value_clip)
        vf = torch.max(vf, (v_clip - ret) ** 2)
    pol = total(pg * weight) / n
    val = total(vf * weight) / n
    ent = total(entropy * weight) / n
    with torch.no_grad():
        kl = total(((ratio - 1) - (logp - old_logp)) * weight) / n
        clipfrac = total(((ratio - 1).abs() > cfg.clip).float() * weight) / n
        mean_ret = total(ret * weight) / n
        centred = ret - mean_ret.view(*mean_ret.shape, *([1] * len(dims))) if per_run \
            else ret - mean_ret
        var = total(centred ** 2 * weight) / n
        explained = 1 - total((ret - value) ** 2 * weight) / n / var.clamp(min=1e-8)
    c2 = cfg.ent_coef if ent_coef is None else ent_coef
    return {"loss": pol + cfg.vf_coef * val - c2 * ent, "policy": pol, "value": val,
            "entropy": ent, "kl": kl, "clipfrac": clipfrac, "explained_var": explained}


def normalise_advantages(adv: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Advantages in standard units over the entries where ``weight`` is 1 (pooled over
    ranks when distributed); the others are left as zeros.

    Shapes: adv, weight (...) -> (...)."""
    s = ddp.sum_tensor(torch.stack([(adv * weight).sum(), (adv ** 2 * weight).sum(),
                                    weight.sum()]))
    n = s[2].clamp(min=1.0)
    mean = s[0] / n
    std = (s[1] / n - mean ** 2).clamp(min=0.0).sqrt()
    return torch.where(weight > 0, (adv - mean) / (std + 1e-8), torch.zeros_like(adv))


def normalise_advantages_per_run(adv: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """:func:`normalise_advantages` of each run over its own entries (pooled over ranks).

    Shapes: adv, weight (R, n) -> (R, n)."""
    s = ddp.sum_tensor(torch.stack([row_sum(adv * weight), row_sum(adv ** 2 * weight),
                                    row_sum(weight)]))
    n = s[2].clamp(min=1.0)
    mean = s[0] / n
    std = (s[1] / n - mean ** 2).clamp(min=0.0).sqrt()
    return torch.where(weight > 0, (adv - mean[:, None]) / (std[:, None] + 1e-8),
                       torch.zeros_like(adv))


def row_sum(x: torch.Tensor) -> torch.Tensor:
    """The sum over all dims but the first, in index order (a running sum on the CPU), so
    that a run's sum has the same bits whatever the other rows (runs) are and however many
    zeros pad it at the end. Shapes: x (R, ...) -> (R,)."""
    return x.flatten(1).cumsum(1)[:, -1] if x[0].numel() else x.new_zeros(x.shape[0])
