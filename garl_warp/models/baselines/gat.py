"""GAT (Velickovic et al., ICLR 2018) over the stop graph, in place of MC-GCN; no
communication (the paper: GAT is "built on the view of single UGV")."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from ..ugv_base import Encoding, UGVActorCritic
from ..ugv_policy import UGVGraph
from .common import StopInputs, neighbour_table, readout


class GATLayer(nn.Module):
    """One multi-head graph attention layer over a padded neighbour table.

    e_ij = LeakyReLU_0.2(a_src . W h_i + a_dst . W h_j), alpha_ij = softmax over the real
    neighbours j of i and i itself; h'_i = ELU(concat_heads sum_j alpha_ij W h_j).

    Args:
        in_dim: input size. out_dim: output size (heads * out_dim / heads). heads: K.

    Shapes:
        h (M, B, in_dim), index (B, K), valid (B, K) -> (M, B, out_dim) and, with
        ``return_attention``, alpha (M, B, K, heads) (zero on padding).
    """

    def __init__(self, in_dim: int, out_dim: int, heads: int = 4):
        super().__init__()
        if out_dim % heads:
            raise ValueError(f"GATLayer: out_dim {out_dim} is not a multiple of heads {heads}")
        self.heads, self.head_dim = heads, out_dim // heads
        self.w = nn.Linear(in_dim, out_dim, bias=False)
        self.a_src = nn.Parameter(torch.empty(heads, self.head_dim))
        self.a_dst = nn.Parameter(torch.empty(heads, self.head_dim))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        nn.init.xavier_uniform_(self.w.weight)
        nn.init.xavier_uniform_(self.a_src)
        nn.init.xavier_uniform_(self.a_dst)

    def forward(self, h: torch.Tensor, index: torch.Tensor, valid: torch.Tensor,
                return_attention: bool = False):
        M, B, _ = h.shape
        K = index.shape[1]
        wh = self.w(h).view(M, B, self.heads, self.head_dim)
        src = (wh * self.a_src).sum(-1)  # (M, B, heads)
        dst = (wh * self.a_dst).sum(-1)
        nbr = wh[:, index]  # (M, B, K, heads, hd)
        e = F.leaky_relu(src.unsqueeze(2) + dst[:, index], 0.2)  # (M, B, K, heads)
        e = e.masked_fill(~valid.view(1, B, K, 1), float("-inf"))
        alpha = torch.softmax(e, dim=2)
        out = F.elu((alpha.unsqueeze(-1) * nbr).sum(2).reshape(M, B, -1))
        return (out, alpha) if return_attention else out


class GATPolicy(UGVActorCritic):
    """``layers`` GAT layers over the stop graph, the readout of eq. 23 and the heads of
    eq. 14. Same inputs and heads as ``garl-no-e``; only the encoder differs.

    Args:
        graph: the static stop graph. hidden: feature size (a multiple of ``heads``).
        layers: GAT layers (3). heads: attention heads per layer (4, concatenated).
    """

    def __init__(self, graph: UGVGraph, hidden: int = 64, layers: int = 3, heads: int = 4):
        super().__init__()
        self.inputs = StopInputs(graph)
        index, valid = neighbour_table(graph.adjacency)
        self.register_buffer("nbr_index", index)
        self.register_buffer("nbr_valid", valid)
        dims = [3] + [hidden] * layers
        self.layers = nn.ModuleList(GATLayer(a, b, heads) for a, b in zip(dims[:-1], dims[1:],
                                                                          strict=True))
        self.readout = nn.Linear(2 * hidden + 1, hidden)
        self.build_heads(hidden)

    def encode(self, obs: dict, state: dict[str, torch.Tensor]) -> Encoding:
        x, _ = self.inputs(obs)
        stops = obs["ugv_stop"].long()
        W, U = stops.shape
        H = x
        for layer in self.layers:
            H = layer(H, self.nbr_index, self.nbr_valid)
        return Encoding(readout(self.readout, H, obs), H.view(W, U, *H.shape[1:]))
