"""DGN (Jiang et al., ICLR 2020): graph convolution with relation kernels among the
UGVs, in place of E-Comm, on the plain GCN encoder of ``garl-no-mc``."""

from __future__ import annotations

import torch
from torch import nn

from ..ugv_base import Encoding, UGVActorCritic
from ..ugv_policy import UGVGraph
from .common import GCNReadout


def nearest_ugvs(pos: torch.Tensor, k: int) -> torch.Tensor:
    """Each UGV itself and its k nearest other UGVs by straight-line distance.

    Shapes: pos (W, U, 2) -> index (W, U, k + 1) long, column 0 the UGV itself
    (k is capped at U - 1).
    """
    W, U, _ = pos.shape
    k = min(k, U - 1)
    d = torch.cdist(pos, pos)
    # Self first whatever the ties: it gets distance -1.
    d = d.masked_fill(torch.eye(U, dtype=torch.bool, device=pos.device), -1.0)
    return d.topk(k + 1, dim=-1, largest=False).indices


class RelationKernel(nn.Module):
    """One DGN convolutional layer: multi-head dot-product attention of each UGV over
    itself and its neighbours, h'_i = relu(W_o concat_m sum_j alpha^m_ij W^m_V h_j),
    alpha^m_ij = softmax_j(W^m_Q h_i . W^m_K h_j / sqrt(d)).

    Shapes: h (W, U, dim), index (W, U, K) -> (W, U, dim) and alpha (W, U, K, heads).
    """

    def __init__(self, dim: int, heads: int = 4):
        super().__init__()
        if dim % heads:
            raise ValueError(f"RelationKernel: dim {dim} is not a multiple of heads {heads}")
        self.heads, self.head_dim = heads, dim // heads
        self.q = nn.Linear(dim, dim, bias=False)
        self.k = nn.Linear(dim, dim, bias=False)
        self.v = nn.Linear(dim, dim, bias=False)
        self.out = nn.Linear(dim, dim)

    def forward(self, h: torch.Tensor, index: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        W, U, D = h.shape
        shape = (W, U, self.heads, self.head_dim)
        q, k, v = self.q(h).view(shape), self.k(h).view(shape), self.v(h).view(shape)
        rows = torch.arange(W, device=h.device).view(W, 1, 1)
        kn, vn = k[rows, index], v[rows, index]  # (W, U, K, heads, hd)
        alpha = torch.softmax((q.unsqueeze(2) * kn).sum(-1) / self.head_dim**0.5, dim=2)
        mixed = (alpha.unsqueeze(-1) * vn).sum(2).reshape(W, U, D)
        return torch.relu(self.out(mixed)), alpha


class DGNPolicy(UGVActorCritic):
    """GCN encoder of ``garl-no-mc``, ``layers`` relation kernels over each UGV and its
    ``k`` nearest UGVs, and the heads on phi([h_enc; h_1; h_2]) (DGN feeds the
    concatenation of all layers to its Q head; ours: projected to the head size).

    Args:
        graph: the static stop graph. hidden: feature size. gcn_layers: GCN depth.
        layers: relation-kernel layers (2). k: neighbours (3). heads: attention heads (4).
    """

    def __init__(self, graph: UGVGraph, hidden: int = 64, gcn_layers: int = 3, layers: int = 2,
                 k: int = 3, heads: int = 4):
        super().__init__()
        self.k, self.scale = k, graph.scale
        self.encoder = GCNReadout(graph, hidden, gcn_layers)
        self.kernels = nn.ModuleList(RelationKernel(hidden, heads) for _ in range(layers))
        self.combine = nn.Linear((layers + 1) * hidden, hidden)
        self.build_heads(hidden)

    def encode(self, obs: dict, state: dict[str, torch.Tensor]) -> Encoding:
        h, nodes = self.encoder(obs)
        index = nearest_ugvs(obs["ugv_pos"].float() / self.scale, self.k)
        outs = [h]
        for kernel in self.kernels:
            outs.append(kernel(outs[-1], index)[0])
        return Encoding(torch.relu(self.combine(torch.cat(outs, -1))), nodes)
