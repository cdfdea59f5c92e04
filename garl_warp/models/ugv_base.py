"""The one interface every UGV policy has (GARL, its ablations and the baselines).

The trainer, ``eval`` and the benchmarks call only these methods, so they never branch
on the method:

- ``initial_state(W, U)``: the recurrent state at an episode's start (``{}`` for a
  feed-forward policy), a dict of tensors whose first two dims are (W, U);
- ``reset_state(state, done)``: that state, reset in the worlds where ``done``;
- ``act(obs, can_release, state)`` -> actions, log-prob, value, next state;
- ``evaluate(obs, can_release, actions, state)`` -> log-prob, entropy, value and the
  auxiliary loss (zero unless the method adds one, e.g. AE-Comm's reconstruction).

Subclasses implement ``encode`` (observation and state -> per-UGV and per-stop features)
and call ``build_heads`` last in ``__init__``; a subclass that sets ``gated = True`` and
builds ``gate_head`` gets one more binary action, ``gate`` (IC3Net), whose value is
handed to the next slot through the state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import nn
from torch.distributions import Bernoulli, Categorical


@dataclass
class Encoding:
    """What ``encode`` returns.

    Attributes:
        h: (W, U, D) per-UGV features. nodes: (W, U, B, D) per-stop features the target
        head scores. z: (W, U, B) an extra per-stop score input (E-Comm's eq. 30) or None.
        state: the next recurrent state (without the gate). aux: scalar auxiliary loss.
    """

    h: torch.Tensor
    nodes: torch.Tensor
    z: torch.Tensor | None = None
    state: dict[str, torch.Tensor] = field(default_factory=dict)
    aux: torch.Tensor | None = None


def mlp(i: int, h: int, o: int) -> nn.Sequential:
    """Two-layer perceptron i -> h -> o with a ReLU between."""
    return nn.Sequential(nn.Linear(i, h), nn.ReLU(), nn.Linear(h, o))


class UGVActorCritic(nn.Module):
    """Base of every UGV actor-critic: the release / target / value heads of eq. 14 and
    the sampling, log-prob and entropy of the composite action.

    Actions: ``release`` (W, U) long; ``target`` (W, U) long, which only matters (and
    only enters log-prob and entropy) when the UGV drives; ``gate`` (W, U) long for a
    gated policy. ``can_release`` (W, U) bool masks the release; ``target_mask``
    (W, U, B) bool, when given, masks the targets.
    """

    gated: bool = False
    has_aux: bool = False
    """Whether ``encode`` returns an auxiliary loss (over the whole batch it sees)."""
    stay_needs_release: bool = False
    """Mask the UGV's own stop as a target where it is idle but cannot release (a stop
    inside an obstacle): staying there is a slot in which nothing happens
    (``TrainConfig.ugv_stay_needs_release``; ours, off by default)."""
    targets_need_release: bool = False
    """Mask every target stop where UAVs cannot take off (:attr:`release_stops` false),
    where the UGV has another target in reach: it only earns by releasing, so a drive to
    such a stop looks like slots spent on nothing, though on ``kaist`` the mask lowers λ
    (README) (``TrainConfig.ugv_targets_need_release``; ours, off by default). Needs the
    ``release_stops`` (B,) bool buffer that
    :func:`~garl_warp.models.registry.build_ugv_policy` gives every UGV policy."""

    def build_heads(self, hidden: int) -> None:
        self.release_head = mlp(hidden, hidden, 1)
        self.target_head = mlp(2 * hidden + 1, hidden, 1)
        self.value_head = mlp(hidden, hidden, 1)

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    # ------------------------------------------------------------------ state
    def initial_state(self, num_worlds: int, num_ugvs: int) -> dict[str, torch.Tensor]:
        """The state at an episode's start: zeros of :meth:`state_shapes`."""
        return {k: torch.zeros(num_worlds, num_ugvs, *shape, device=self.device)
                for k, shape in self.state_shapes().items()}

    def state_shapes(self) -> dict[str, tuple[int, ...]]:
        """Per-UGV shape of each state tensor (none for a feed-forward policy)."""
        return {"gate": ()} if self.gated else {}

    @staticmethod
    def reset_state(state: dict[str, torch.Tensor], done: torch.Tensor
                    ) -> dict[str, torch.Tensor]:
        """Zero the state of the worlds where ``done`` (W,) is set (they just reset)."""
        out = {}
        for k, v in state.items():
            keep = (~done).view(-1, *([1] * (v.dim() - 1)))
            out[k] = v * keep.to(v.dtype)
        return out

    # ---------------------------------------------------------------- forward
    def encode(self, obs: dict, state: dict[str, torch.Tensor]) -> Encoding:
        raise NotImplementedError(f"{type(self).__name__} must implement encode()")

    def heads(self, obs: dict, can_release: torch.Tensor, state: dict[str, torch.Tensor],
              target_mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """The raw outputs, tensors only (so that a population of parameter sets can
        ``vmap`` over it): ``release`` (W, U) and, for a gated policy, ``gate`` (W, U)
        logits; ``target`` (W, U, B) logits; ``value`` (W, U); ``aux`` (); and
        ``state_<k>`` the next recurrent state (without the gate)."""
        enc = self.encode(obs, state)
        out = self._logits(enc, can_release, self.target_mask(obs, can_release, target_mask))
        out["aux"] = enc.aux if enc.aux is not None else out["value"].new_zeros(())
        out.update({f"state_{k}": v for k, v in enc.state.items()})
        return out

    def target_mask(self, obs: dict, can_release: torch.Tensor,
                    target_mask: torch.Tensor | None) -> torch.Tensor | None:
        """The env's target mask (W, U, B), less the stops where UAVs cannot take off
        where some other target is allowed, when :attr:`targets_need_release`, and less
        the own stop where the UGV is idle (some target allowed), cannot release and has
        another target, when :attr:`stay_needs_release`. Where every stop lets UAVs take
        off, an idle UGV can always release, so neither changes anything: a policy trained
        on such campuses is the same with them on or off, and only differs where it is
        evaluated elsewhere."""
        if target_mask is None:
            return None
        if self.targets_need_release:
            free = target_mask & self.release_stops
            target_mask = torch.where(free.any(-1, keepdim=True), free, target_mask)
        if not self.stay_needs_release:
            return target_mask
        B = target_mask.shape[-1]
        own = obs["ugv_stop"].long().unsqueeze(-1) == torch.arange(B, device=target_mask.device)
        stuck = ~can_release.bool() & (target_mask.sum(-1) > 1)
        return target_mask & ~(own & stuck.unsqueeze(-1))

    def _logits(self, enc: Encoding, can_release: torch.Tensor,
                target_mask: torch.Tensor | None) -> dict[str, torch.Tensor]:
        h, nodes = enc.h, enc.nodes
        W, U, B, D = nodes.shape
        out = {"release": self.release_head(h).squeeze(-1).masked_fill(~can_release, -1e9)}
        z = enc.z if enc.z is not None else torch.zeros(W, U, B, dtype=h.dtype, device=h.device)
        per_stop = torch.cat([nodes, h.unsqueeze(2).expand(W, U, B, D), z.unsqueeze(-1)], -1)
        target_logits = self.target_head(per_stop).squeeze(-1)
        if target_mask is not None:
            target_logits = target_logits.masked_fill(~target_mask, -1e9)
        out["target"] = target_logits
        if self.gated:
            out["gate"] = self.gate_head(h).squeeze(-1)
        out["value"] = self.value_head(h).squeeze(-1)
        return out

    def distributions(self, enc: Encoding, can_release: torch.Tensor,
                      target_mask: torch.Tensor | None):
        """(release, target, gate or None) distributions and the value."""
        return distributions_of(self._logits(enc, can_release, target_mask))

    def act(self, obs: dict, can_release: torch.Tensor, state: dict[str, torch.Tensor],
            deterministic: bool = False, target_mask: torch.Tensor | None = None):
        """Sample actions (or, ``deterministic``, take the most likely joint action).
        Returns (actions, logp (W, U), value (W, U), next state)."""
        enc = self.encode(obs, state)
        target_mask = self.target_mask(obs, can_release, target_mask)
        rel_d, tgt_d, gate_d, value = self.distributions(enc, can_release, target_mask)
        if deterministic:
            # The mode of the joint action {release} U {drive to b}: release when
            # p > (1 - p) * max_b q_b (p > 1/2 alone never releases while p stays below one
            # half, however spread the drive over targets is).
            p = rel_d.probs
            q, target = tgt_d.probs.max(-1)
            release = (p > (1 - p) * q).to(p.dtype)
        else:
            release, target = rel_d.sample(), tgt_d.sample()
        logp = rel_d.log_prob(release) + (1 - release) * tgt_d.log_prob(target)
        actions = {"release": release.long(), "target": target}
        new_state = dict(enc.state)
        if gate_d is not None:
            gate = (gate_d.probs > 0.5).to(gate_d.probs.dtype) if deterministic else gate_d.sample()
            logp = logp + gate_d.log_prob(gate)
            actions["gate"] = gate.long()
            new_state["gate"] = gate.float()
        return actions, logp, value, new_state

    def evaluate(self, obs: dict, can_release: torch.Tensor, actions: dict,
                 state: dict[str, torch.Tensor], target_mask: torch.Tensor | None = None):
        """Log-prob, entropy, value (each (W, U)) of given actions in the given state, and
        the auxiliary loss (a scalar; zero for most methods)."""
        enc = self.encode(obs, state)
        target_mask = self.target_mask(obs, can_release, target_mask)
        logp, entropy = log_prob_entropy(self._logits(enc, can_release, target_mask), actions)
        value = self.value_head(enc.h).squeeze(-1)
        aux = enc.aux if enc.aux is not None else value.new_zeros(())
        return logp, entropy, value, aux

    def action_keys(self) -> tuple[str, ...]:
        """Names of the actions ``act`` returns (all long, (W, U))."""
        return ("release", "target", "gate") if self.gated else ("release", "target")


def distributions_of(raw: dict[str, torch.Tensor]):
    """The release and target (and gate, else None) distributions and the value of the
    raw outputs of :meth:`UGVActorCritic.heads` (any leading dims)."""
    # No argument checks: each is a host sync (a launch stall on a card) and would break
    # the update's CUDA graph; the logits are finite by construction (masks use -1e9).
    gate = Bernoulli(logits=raw["gate"], validate_args=False) if "gate" in raw else None
    return (Bernoulli(logits=raw["release"], validate_args=False),
            Categorical(logits=raw["target"], validate_args=False), gate, raw["value"])


def log_prob_entropy(raw: dict[str, torch.Tensor], actions: dict[str, torch.Tensor]
                     ) -> tuple[torch.Tensor, torch.Tensor]:
    """Log-prob and entropy of the composite action (the target counts only where the UGV
    drives). Shapes: raw as :meth:`UGVActorCritic.heads` with any leading dims (...),
    actions (...) long -> (...), (...)."""
    rel_d, tgt_d, gate_d, _ = distributions_of(raw)
    r = actions["release"].to(rel_d.probs.dtype)
    logp = rel_d.log_prob(r) + (1 - r) * tgt_d.log_prob(actions["target"])
    entropy = rel_d.entropy() + (1 - rel_d.probs) * tgt_d.entropy()
    if gate_d is not None:
        logp = logp + gate_d.log_prob(actions["gate"].to(gate_d.probs.dtype))
        entropy = entropy + gate_d.entropy()
    return logp, entropy
