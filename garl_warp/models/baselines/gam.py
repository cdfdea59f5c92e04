"""GAM (Lee, Rossi, Kong, KDD 2018, Graph Attention Model): an attention-guided walk
over the stop graph with an LSTM core, in place of MC-GCN; no communication."""

from __future__ import annotations

import torch
from torch import nn

from ..ugv_base import Encoding, UGVActorCritic
from ..ugv_policy import UGVGraph
from .common import StopInputs, lstm_cell, neighbour_table, time_left


class GAMPolicy(UGVActorCritic):
    """Structural attention walk of ``steps`` steps from the UGV's own stop.

    Each stop's observation is o_b = relu(phi([e_b; mean of e over b's neighbours])) with
    e_b = MLP([x_b, y_b, d^_b]) (GAM's step observes a node and its neighbourhood). At
    step t the core (h_t, s_t) = LSTMCell([o_cur; sum_j alpha_j o_j], ...) reads the
    current node and the attention-weighted neighbours, alpha = softmax over the real
    neighbours j of cur of (W_q h_{t-1}) . (W_k o_j) / sqrt(D); the walk then moves to the
    neighbour of highest attention not yet visited (a visited one only when all are):
    stops are taken in order of importance. The UGV's feature joins the long-term memory
    h_T and the short-term input of the last step; the target head scores o_b.

    Ours: GAM samples its walk and trains it by REINFORCE on the class label; here the
    walk is the deterministic argmax (so the policy's log-prob stays exact) and the
    attention learns through the soft neighbour read.

    Args:
        graph: the static stop graph. hidden: feature size. steps: walk length (8).
    """

    def __init__(self, graph: UGVGraph, hidden: int = 64, steps: int = 8):
        super().__init__()
        self.steps = steps
        self.inputs = StopInputs(graph)
        index, valid = neighbour_table(graph.adjacency, self_loops=False)
        self.register_buffer("nbr_index", index)
        self.register_buffer("nbr_valid", valid)
        self.embed = nn.Sequential(nn.Linear(3, hidden), nn.ReLU(), nn.Linear(hidden, hidden))
        self.observe = nn.Linear(2 * hidden, hidden)
        self.q = nn.Linear(hidden, hidden, bias=False)
        self.k = nn.Linear(hidden, hidden, bias=False)
        self.core = nn.LSTMCell(2 * hidden, hidden)
        self.out = nn.Linear(2 * hidden + 1, hidden)
        self.build_heads(hidden)

    def node_observations(self, x: torch.Tensor) -> torch.Tensor:
        """Shapes: x (M, B, 3) -> o (M, B, D)."""
        e = torch.relu(self.embed(x))
        valid = self.nbr_valid.to(e.dtype)
        nbr_mean = (e[:, self.nbr_index] * valid[..., None]).sum(2) / valid.sum(1).clamp(
            min=1.0)[:, None]
        return torch.relu(self.observe(torch.cat([e, nbr_mean], -1)))

    def walk(self, o: torch.Tensor, start: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Shapes: o (M, B, D), start (M,) -> h (M, D), last input (M, 2D), path (M, steps)."""
        M, B, D = o.shape
        rows = torch.arange(M, device=o.device)
        h = o.new_zeros(M, D)
        c = o.new_zeros(M, D)
        keys = self.k(o)
        cur = start
        # Out-of-place writes: under a population's vmap the indices are batched and a
        # tensor made here is not, which an in-place write cannot combine.
        mark = torch.ones((), dtype=torch.bool, device=o.device)
        visited = torch.zeros(M, B, dtype=torch.bool, device=o.device).index_put(
            (rows, cur), mark)
        path = []
        inp = o.new_zeros(M, 2 * D)
        for _ in range(self.steps):
            path.append(cur)
            nbr, valid = self.nbr_index[cur], self.nbr_valid[cur]  # (M, K)
            score = (keys[rows[:, None], nbr] * self.q(h).unsqueeze(1)).sum(-1) / D**0.5
            score = score.masked_fill(~valid, float("-inf"))
            alpha = torch.softmax(score, -1).nan_to_num(0.0)  # an isolated stop reads nothing
            read = (alpha.unsqueeze(-1) * o[rows[:, None], nbr]).sum(1)
            inp = torch.cat([o[rows, cur], read], -1)
            h, c = lstm_cell(self.core, inp, (h, c))
            # Next stop: the most important unvisited neighbour, else the most important.
            seen = visited[rows[:, None], nbr]
            rank = score.detach().masked_fill(seen & valid, -1e30)
            rank = torch.where((~seen & valid).any(-1, keepdim=True), rank, score.detach())
            nxt = nbr.gather(1, rank.argmax(-1, keepdim=True)).squeeze(1)
            cur = torch.where(valid.any(-1), nxt, cur)
            visited = visited.index_put((rows, cur), mark)
        return h, inp, torch.stack(path, 1)

    def encode(self, obs: dict, state: dict[str, torch.Tensor]) -> Encoding:
        x, _ = self.inputs(obs)
        stops = obs["ugv_stop"].long()
        W, U = stops.shape
        o = self.node_observations(x)
        h, last, _ = self.walk(o, stops.reshape(-1))
        h = torch.relu(self.out(torch.cat([h, last[:, :h.shape[1]], time_left(obs, U)], -1)))
        h = h.view(W, U, -1)
        return Encoding(h, o.view(W, U, *o.shape[1:]))
