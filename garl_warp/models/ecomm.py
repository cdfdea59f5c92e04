"""E-Comm: equivariant communication among the UGVs of a world (paper eq. 24-30)."""

from __future__ import annotations

import torch
from torch import nn


class ECommLayer(nn.Module):
    """One E-Comm layer.

    r_{uu'} = g_u - g_u' (eq. 25); alpha = softmax_{u' != u} 1/|r_{uu'}| (eq. 26);
    m_{uu'} = phi_m(h_u'), m_u = sum alpha m_{uu'}, h_u <- relu(phi_h([h_u; m_u])) (eq. 27);
    g~_u = sum alpha phi_g(m_{uu'}) r^_{uu'} (eq. 28); g_u <- g_u + clip(g~_u, g_max)
    (eq. 29, clipping the vector's length). h is invariant and g equivariant under
    rotations and translations of all g together.

    Args:
        dim: feature size of h. g_max: the clip length (ours: 0.1 map units).
        min_dist: distances are floored here so co-located UGVs stay finite (ours).

    Shapes:
        h: (W, U, dim), g: (W, U, 2) -> (W, U, dim), (W, U, 2).
    """

    def __init__(self, dim: int, g_max: float = 0.1, min_dist: float = 1e-2):
        super().__init__()
        self.phi_m = nn.Linear(dim, dim)
        self.phi_h = nn.Linear(2 * dim, dim)
        self.phi_g = nn.Linear(dim, 1)
        self.g_max, self.min_dist = g_max, min_dist
        self.reset_parameters()

    def reset_parameters(self) -> None:
        for lin in (self.phi_m, self.phi_h, self.phi_g):
            nn.init.xavier_uniform_(lin.weight)
            nn.init.zeros_(lin.bias)

    def forward(self, h: torch.Tensor, g: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        W, U, _ = h.shape
        if U == 1:
            return h, g
        r = g.unsqueeze(2) - g.unsqueeze(1)  # (W, U, U', 2): g_u - g_u'
        dist = r.norm(dim=-1).clamp(min=self.min_dist)
        logits = (1.0 / dist).masked_fill(torch.eye(U, dtype=torch.bool, device=h.device),
                                          float("-inf"))
        alpha = torch.softmax(logits, dim=-1)  # (W, U, U')
        m_pair = self.phi_m(h)  # m_{uu'} depends on u' only: (W, U', dim)
        m = torch.einsum("wuv,wvd->wud", alpha, m_pair)
        h_new = torch.relu(self.phi_h(torch.cat([h, m], dim=-1)))
        unit = r / dist.unsqueeze(-1)
        coef = self.phi_g(m_pair).squeeze(-1)  # (W, U')
        g_tilde = torch.einsum("wuv,wv,wuvc->wuc", alpha, coef, unit)
        length = g_tilde.norm(dim=-1, keepdim=True)
        scale = torch.clamp(self.g_max / length.clamp(min=1e-12), max=1.0)
        return h_new, g + g_tilde * scale


class EComm(nn.Module):
    """L^E stacked :class:`ECommLayer` (default 3) and the readout of eq. 30.

    z_b = (x_b - x_u)^T W3 (g_u^(L) - x_u), with W3 = a I + b J (J the 90-degree
    rotation) so that z is invariant under rotations and translations (ours: the paper's
    free W3 on absolute positions would not be); h = phi_u([h^(L); mean z, max z]).

    Shapes:
        h: (W, U, dim), g: (W, U, 2) UGV positions, stops: (B, 2) stop positions
        -> h (W, U, dim), z (W, U, B), g (W, U, 2).
    """

    def __init__(self, dim: int, layers: int = 3, g_max: float = 0.1):
        super().__init__()
        self.layers = nn.ModuleList(ECommLayer(dim, g_max) for _ in range(layers))
        self.w3 = nn.Parameter(torch.tensor([1.0, 0.0]))
        self.phi_u = nn.Linear(dim + 2, dim)

    def forward(self, h: torch.Tensor, g: torch.Tensor, stops: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x_u = g
        for layer in self.layers:
            h, g = layer(h, g)
        rel_stops = stops.view(1, 1, -1, 2) - x_u.unsqueeze(2)  # (W, U, B, 2)
        rel_g = (g - x_u).unsqueeze(2)  # (W, U, 1, 2)
        a, b = self.w3[0], self.w3[1]
        dot = (rel_stops * rel_g).sum(-1)
        crs = rel_stops[..., 0] * rel_g[..., 1] - rel_stops[..., 1] * rel_g[..., 0]
        z = a * dot + b * crs
        summary = torch.stack([z.mean(-1), z.amax(-1)], dim=-1)
        return torch.relu(self.phi_u(torch.cat([h, summary], dim=-1))), z, g
