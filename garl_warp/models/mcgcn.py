"""MC-GCN: multi-centre attention GCN over the stop graph (paper eq. 18-22)."""

from __future__ import annotations

import torch
from torch import nn

from .gcn import LayerStack


def structure_features(sp_dist: torch.Tensor, stops: torch.Tensor, own: torch.Tensor,
                       threshold: float, unit: float) -> torch.Tensor:
    """Multi-centre structure feature S (eq. 18-20).

    s(b_u, b) = 1 / (d_sp^q(b_u, b) / unit + 1), zero beyond the threshold q (eq. 19-20);
    S_b = s(b_u, b) - mean over the other UGVs u' of s(b_u', b) (eq. 18).

    Args:
        sp_dist: (B, B) shortest road distances, metres.
        stops: (M, U) current stop of every UGV of the sample's world.
        own: (M,) index in 0..U-1 of the UGV the sample belongs to.
        threshold: q, metres. unit: metres per distance unit in eq. 20 (ours).

    Shapes: -> (M, B).
    """
    d = sp_dist[stops]  # (M, U, B)
    s = torch.where(d <= threshold, 1.0 / (d / unit + 1.0), torch.zeros_like(d))
    M, U, _ = s.shape
    mine = s[torch.arange(M, device=s.device), own]  # (M, B)
    if U == 1:
        return mine
    others = (s.sum(dim=1) - mine) / (U - 1)
    return mine - others


class MCGCNLayer(nn.Module):
    """One MC-GCN layer (eq. 21-22).

    F^{uu'} = H W1 H[b_u']^T (scores of every node against UGV u''s node),
    N = F^{uu} - mean_{u' != u} F^{uu'}, C = softmax_b(S * N),
    H' = relu(C * (L H W2)). The softmax weights are multiplied by B (ours) so that
    uniform attention leaves the GCN's scale unchanged.

    Shapes:
        h: (M, B, in_dim); laplacian (B, B); structure (M, B); stops (M, U); own (M,)
        -> (M, B, out_dim).
    """

    def __init__(self, in_dim: int, out_dim: int):
        super().__init__()
        self.w1 = nn.Linear(in_dim, in_dim, bias=False)
        self.w2 = nn.Linear(in_dim, out_dim, bias=False)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        nn.init.xavier_uniform_(self.w1.weight, gain=0.5)
        nn.init.xavier_uniform_(self.w2.weight)

    def forward(self, h: torch.Tensor, laplacian: torch.Tensor, structure: torch.Tensor,
                stops: torch.Tensor, own: torch.Tensor) -> torch.Tensor:
        M, B, Fdim = h.shape
        U = stops.shape[1]
        centres = h.gather(1, stops.long().unsqueeze(-1).expand(M, U, Fdim))  # (M, U, F)
        scores = torch.einsum("mbf,muf->mbu", self.w1(h), centres) / Fdim**0.5  # F^{uu'}
        mine = scores.gather(2, own.view(M, 1, 1).expand(M, B, 1)).squeeze(-1)
        if U > 1:
            nodes = mine - (scores.sum(dim=2) - mine) / (U - 1)  # N (eq. 21b)
        else:
            nodes = mine
        att = torch.softmax(structure * nodes, dim=1) * B  # C (eq. 21c)
        return torch.relu(att.unsqueeze(-1) * torch.matmul(laplacian, self.w2(h)))


class MCGCN(LayerStack):
    """L^MC stacked :class:`MCGCNLayer` (default 3).

    Shapes: x (M, B, F), laplacian (B, B), structure (M, B), stops (M, U), own (M,)
    -> (M, B, hidden).
    """

    def __init__(self, in_dim: int, hidden: int, layers: int = 3):
        super().__init__(MCGCNLayer, in_dim, hidden, layers)
