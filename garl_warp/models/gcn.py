"""Plain graph convolution (eq. 1): X' = sigma(L X W) with L = D^-1/2 (A + I) D^-1/2."""

from __future__ import annotations

import torch
from torch import nn


def normalized_laplacian(adjacency: torch.Tensor) -> torch.Tensor:
    """Eq. 1b. Shapes: adjacency (B, B) bool/float -> (B, B) float."""
    a = adjacency.float() + torch.eye(adjacency.shape[0], device=adjacency.device)
    d = a.sum(dim=1).rsqrt()
    return d[:, None] * a * d[None, :]


class GCNLayer(nn.Module):
    """One layer of eq. 1a on a fixed graph.

    Args:
        in_dim, out_dim: feature sizes.

    Shapes:
        h: (M, B, in_dim), laplacian: (B, B) -> (M, B, out_dim).
    """

    def __init__(self, in_dim: int, out_dim: int):
        super().__init__()
        self.w = nn.Linear(in_dim, out_dim, bias=False)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        nn.init.xavier_uniform_(self.w.weight)

    def forward(self, h: torch.Tensor, laplacian: torch.Tensor, *unused) -> torch.Tensor:
        return torch.relu(torch.matmul(laplacian, self.w(h)))


class LayerStack(nn.Module):
    """``layers`` layers of one kind applied in turn (in_dim -> hidden -> ... -> hidden);
    the extra inputs of ``forward`` go to every layer.

    Shapes: x (M, B, in_dim) -> (M, B, hidden).
    """

    def __init__(self, layer: type[nn.Module], in_dim: int, hidden: int, layers: int):
        super().__init__()
        dims = [in_dim] + [hidden] * layers
        self.layers = nn.ModuleList(layer(a, b) for a, b in zip(dims[:-1], dims[1:], strict=True))

    def forward(self, x: torch.Tensor, *inputs) -> torch.Tensor:
        for layer in self.layers:
            x = layer(x, *inputs)
        return x


class GCN(LayerStack):
    """Stacked :class:`GCNLayer` (GARL w/o MC); called like :class:`MCGCN`, ignoring the
    multi-centre inputs."""

    def __init__(self, in_dim: int, hidden: int, layers: int):
        super().__init__(GCNLayer, in_dim, hidden, layers)
