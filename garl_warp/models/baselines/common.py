"""Pieces the baselines share: the per-stop inputs every UGV policy sees, the plain GCN
encoder of ``garl-no-mc`` (the communication baselines differ from it only in their
communication module) and a padded neighbour table of the stop graph."""

from __future__ import annotations

import torch
from torch import nn

from ..gcn import GCN, normalized_laplacian
from ..ugv_policy import MemoryFeature, UGVGraph


def neighbour_table(adjacency: torch.Tensor, self_loops: bool = True
                    ) -> tuple[torch.Tensor, torch.Tensor]:
    """Padded neighbour lists of a graph, so that attention over neighbours is (B, K),
    never (B, B).

    Shapes: adjacency (B, B) bool -> index (B, K) long, valid (B, K) bool, with K the
    largest degree (+1 with ``self_loops``, the node itself in column 0). Padding entries
    point at the node itself and are invalid.
    """
    a = adjacency.bool().clone()
    a.fill_diagonal_(False)
    B = a.shape[0]
    own = torch.arange(B, device=a.device)
    deg = a.sum(1)
    K = int(deg.max()) if B else 0
    # Neighbours first (stable order by index), then padding.
    order = torch.argsort((~a).to(torch.int8), dim=1, stable=True)[:, :K]
    valid = torch.arange(K, device=a.device)[None, :] < deg[:, None]
    index = torch.where(valid, order, own[:, None])
    if self_loops:
        index = torch.cat([own[:, None], index], 1)
        valid = torch.cat([torch.ones(B, 1, dtype=torch.bool, device=a.device), valid], 1)
    return index, valid


class StopInputs(nn.Module):
    """The per-stop input [x_b, y_b, d^_b] of eq. 9 for every UGV sample.

    Shapes: obs ``ugv_memory`` (W, U, B) -> x (W*U, B, 3) and the normalised memory
    (W, U, B) (positions in map units, data as :class:`MemoryFeature` scales it).
    """

    def __init__(self, graph: UGVGraph):
        super().__init__()
        self.register_buffer("stop_pos", graph.stop_pos / graph.scale)
        self.scale = graph.scale
        self.memory = MemoryFeature(graph)

    def forward(self, obs: dict) -> tuple[torch.Tensor, torch.Tensor]:
        mem = obs["ugv_memory"].float()
        W, U, B = mem.shape
        known = self.memory(mem)
        x = torch.cat([self.stop_pos.expand(W * U, B, 2), known.reshape(W * U, B, 1)], -1)
        return x, known


class GCNReadout(nn.Module):
    """The plain-GCN encoder and readout of ``garl-no-mc`` (eq. 1 layers, then
    phi_H([H_own; mean H])), before any communication.

    Shapes: obs -> h (W, U, D), per-stop features (W, U, B, D).
    """

    def __init__(self, graph: UGVGraph, hidden: int, layers: int):
        super().__init__()
        self.inputs = StopInputs(graph)
        self.register_buffer("laplacian", normalized_laplacian(graph.adjacency))
        self.encoder = GCN(3, hidden, layers)
        self.readout = nn.Linear(2 * hidden + 1, hidden)

    def forward(self, obs: dict) -> tuple[torch.Tensor, torch.Tensor]:
        x, _ = self.inputs(obs)
        stops = obs["ugv_stop"].long()
        W, U = stops.shape
        H = self.encoder(x, self.laplacian)
        return readout(self.readout, H, obs), H.view(W, U, H.shape[1], H.shape[2])


def time_left(obs: dict, num_ugvs: int) -> torch.Tensor:
    """The fraction of the episode left, once per UGV sample: (W,) -> (W*U, 1)."""
    return obs["time_left"].float().repeat_interleave(num_ugvs).unsqueeze(-1)


def readout(layer: nn.Linear, H: torch.Tensor, obs: dict) -> torch.Tensor:
    """relu(layer([H at the UGV's own stop; mean of H over stops; time left])) (eq. 23,
    with the time-left input every UGV policy here has).

    Shapes: H (W*U, B, D), obs ``ugv_stop`` (W, U), ``time_left`` (W,) -> (W, U, D).
    """
    stops = obs["ugv_stop"].long()
    W, U = stops.shape
    D = H.shape[-1]
    at_own = H.gather(1, stops.reshape(-1, 1, 1).expand(-1, 1, D)).squeeze(1)
    cat = torch.cat([at_own, H.mean(dim=1), time_left(obs, U)], -1)
    return torch.relu(layer(cat)).view(W, U, -1)


def lstm_cell(cell: nn.LSTMCell, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor]
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """``cell(x, (h, c))`` written out (PyTorch's gate order i, f, g, o), because
    ``torch.func.vmap`` has no batching rule for the fused ``aten::lstm_cell`` and a
    population of runs calls every network under it. Same parameters, same state_dict.

    Shapes: x (M, in), h, c (M, D) -> h', c' (M, D)."""
    h, c = state
    gates = nn.functional.linear(x, cell.weight_ih, cell.bias_ih) + \
        nn.functional.linear(h, cell.weight_hh, cell.bias_hh)
    i, f, g, o = gates.chunk(4, -1)
    c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
    return torch.sigmoid(o) * torch.tanh(c), c
