"""Networks of the MADDPG baseline (Lowe et al. 2017): decentralised actors for the UGVs
and UAVs, and a centralised critic on the joint state and the joint actions.

The UGV's discrete action is factorised as the IPPO policy's (eq. 14): a release decision
(masked where the UGV may not release) and, when it drives, a target stop (masked to the
stops within one slot's drive). Both are drawn by straight-through Gumbel-softmax and
combined into one choice over B + 1 entries: index b < B = drive to stop b, index B =
release; as a vector, [one-hot target * (1 - release), release].
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .gcn import GCN, normalized_laplacian
from .uav_encoder import UAVEncoder
from .ugv_policy import MemoryFeature, UGVGraph

NEG = -1e9  # logit of a masked choice: finite, so gradients stay finite


def _mlp(i: int, h: int, o: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, h), nn.ReLU(), nn.Linear(h, o))


def gumbel_softmax_hard(logits: torch.Tensor, tau: float) -> torch.Tensor:
    """A one-hot sample of softmax(logits) whose gradient is that of the relaxed sample
    softmax((logits + g) / tau), g ~ Gumbel(0, 1) (straight-through estimator).

    Shapes: (M, K) -> (M, K).
    """
    u = torch.rand_like(logits).clamp(1e-10, 1.0 - 1e-7)
    y = torch.softmax((logits - torch.log(-torch.log(u))) / tau, dim=-1)
    hard = F.one_hot(y.argmax(-1), logits.shape[-1]).to(y.dtype)
    return hard - y.detach() + y


def ugv_choice(logits: torch.Tensor, tau: float, deterministic: bool = False) -> torch.Tensor:
    """The UGV's combined choice as a one-hot (M, B + 1) from its actor's logits (M, B + 1)
    (targets, then release). Sampled: a hard Gumbel-softmax draw of release (over the
    logits [0, l_release]) and of the target, differentiable straight-through.
    Deterministic: release where l_release > 0, else the best target."""
    target_logits, rel_logit = logits[:, :-1], logits[:, -1:]
    if deterministic:
        rel = (rel_logit > 0).to(logits.dtype)
        tgt = F.one_hot(target_logits.argmax(-1), target_logits.shape[-1]).to(logits.dtype)
    else:
        rel = gumbel_softmax_hard(torch.cat([torch.zeros_like(rel_logit), rel_logit], -1), tau)[:, 1:]
        tgt = gumbel_softmax_hard(target_logits, tau)
    return torch.cat([tgt * (1 - rel), rel], dim=-1)


class MADDPGUGVActor(nn.Module):
    """UGV actor on its own observation (no communication): a plain GCN over the stop
    graph with per-stop features [x_b, y_b, d-hat_b] (eq. 9), a readout at the UGV's
    stop plus the graph mean, and B + 1 masked logits: one per target stop, then the
    release logit (see :func:`ugv_choice`).

    Args:
        graph: the static stop graph. hidden: feature size. layers: GCN layers.
        max_travel: one slot's longest drive, metres (targets farther are masked).

    Shapes (M UGV samples):
        memory (M, B), stop (M,), can_release (M,) bool -> logits (M, B + 1), mask
        (M, B + 1) bool (True = allowed).
    """

    def __init__(self, graph: UGVGraph, hidden: int = 64, layers: int = 3,
                 max_travel: float = 400.0):
        super().__init__()
        self.register_buffer("stop_pos", graph.stop_pos / graph.scale)
        self.register_buffer("laplacian", normalized_laplacian(graph.adjacency))
        self.register_buffer("reach", graph.sp_dist <= max_travel)
        self.memory = MemoryFeature(graph)
        self.encoder = GCN(3, hidden, layers)
        self.readout = nn.Linear(2 * hidden, hidden)
        self.release_head = _mlp(hidden, hidden, 1)
        self.target_head = _mlp(2 * hidden, hidden, 1)

    @property
    def num_actions(self) -> int:
        return self.stop_pos.shape[0] + 1

    def mask(self, stop: torch.Tensor, can_release: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.reach[stop.long()], can_release.bool().unsqueeze(-1)], dim=-1)

    def forward(self, memory: torch.Tensor, stop: torch.Tensor, can_release: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        mem = memory.float()
        M, B = mem.shape
        x = torch.cat([self.stop_pos.expand(M, B, 2), self.memory(mem).unsqueeze(-1)], -1)
        H = self.encoder(x, self.laplacian)  # (M, B, D)
        D = H.shape[-1]
        at_own = H.gather(1, stop.long().view(M, 1, 1).expand(M, 1, D)).squeeze(1)
        h = torch.relu(self.readout(torch.cat([at_own, H.mean(dim=1)], -1)))
        drive = self.target_head(torch.cat([H, h.unsqueeze(1).expand(M, B, D)], -1)).squeeze(-1)
        logits = torch.cat([drive, self.release_head(h)], dim=-1)
        mask = self.mask(stop, can_release)
        return logits.masked_fill(~mask, NEG), mask


class MADDPGUAVActor(nn.Module):
    """Deterministic UAV actor: :class:`UAVEncoder` and a 2-D output that the learner
    bounds into a move (``MADDPGConfig.uav_bound``: tanh per axis, or the unit disc).

    Args: as :class:`UAVEncoder`.

    Shapes (M UAV samples): crop (M, 3, S, S), vec (M, vec_dim) -> pre-tanh move (M, 2).
    """

    def __init__(self, crop_cells: int = 16, vec_dim: int = 6, data_norm: float = 1.5,
                 hidden: int = 64):
        super().__init__()
        self.encoder = UAVEncoder(crop_cells, vec_dim, data_norm, hidden)
        self.head = nn.Linear(hidden, 2)

    def forward(self, crop: torch.Tensor, vec: torch.Tensor) -> torch.Tensor:
        return self.head(self.encoder(crop, vec))


class MADDPGCritic(nn.Module):
    """Centralised critic Q(s, a_1..a_n, o_i, id) shared by the agents of one type: an MLP
    on the joint state, the joint action of every UGV and UAV, features of the own
    observation o_i of the agent whose value it is (so that it sees what that agent's
    actor sees, e.g. the obstacles around a UAV) and that agent's one-hot index.

    Args:
        in_dim: size of [state, joint action, one-hot]. hidden: feature size.
        obs_encoder: module mapping the own observation to ``obs_dim`` features.

    Shapes: x (M, in_dim), *obs (the encoder's inputs, M rows) -> (M,).
    """

    def __init__(self, in_dim: int, hidden: int, obs_encoder: nn.Module, obs_dim: int):
        super().__init__()
        self.obs_encoder = obs_encoder
        self.net = nn.Sequential(nn.Linear(in_dim + obs_dim, hidden), nn.ReLU(),
                                 nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, x: torch.Tensor, *obs: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([x, self.obs_encoder(*obs)], dim=-1)).squeeze(-1)
