"""IC3Net (Singh et al., ICLR 2019): an LSTM cell per UGV over its features plus the
mean of its gated neighbours' hidden states, in place of E-Comm, on the plain GCN
encoder of ``garl-no-mc``. The gate is an extra learned binary action; a UGV's gate of
slot t decides whether its hidden state reaches the others at slot t + 1."""

from __future__ import annotations

import torch
from torch import nn

from ..ugv_base import Encoding, UGVActorCritic
from ..ugv_policy import UGVGraph
from .common import GCNReadout, lstm_cell


def gated_mean(h: torch.Tensor, gate: torch.Tensor) -> torch.Tensor:
    """What each UGV receives: sum over the other UGVs j of gate_j h_j, divided by U - 1
    (IC3Net averages over the other agents, silent ones counting as zero).

    Shapes: h (W, U, D), gate (W, U) -> (W, U, D).
    """
    U = h.shape[1]
    if U == 1:
        return torch.zeros_like(h)
    sent = h * gate.unsqueeze(-1)
    return (sent.sum(1, keepdim=True) - sent) / (U - 1)


class IC3NetPolicy(UGVActorCritic):
    """x = GCN readout; c = C(gated mean of the others' h_{t-1}); (h_t, s_t) =
    LSTMCell(x + c, (h_{t-1}, s_{t-1})); heads, value and gate read h_t.

    State: ``h``, ``c`` (W, U, D) the LSTM's; ``gate`` (W, U) the gate chosen last slot
    (zero at the episode start: nobody has spoken yet).

    Args:
        graph: the static stop graph. hidden: feature size. gcn_layers: GCN depth.
    """

    gated = True

    def __init__(self, graph: UGVGraph, hidden: int = 64, gcn_layers: int = 3):
        super().__init__()
        self.hidden = hidden
        self.encoder = GCNReadout(graph, hidden, gcn_layers)
        self.comm = nn.Linear(hidden, hidden)  # IC3Net's communication matrix C
        self.cell = nn.LSTMCell(hidden, hidden)
        self.gate_head = nn.Linear(hidden, 1)
        self.build_heads(hidden)

    def state_shapes(self) -> dict[str, tuple[int, ...]]:
        return {"h": (self.hidden,), "c": (self.hidden,), **super().state_shapes()}

    def encode(self, obs: dict, state: dict[str, torch.Tensor]) -> Encoding:
        x, nodes = self.encoder(obs)
        W, U, D = x.shape
        h0, c0 = state["h"].to(x.dtype), state["c"].to(x.dtype)
        received = self.comm(gated_mean(h0, state["gate"].to(x.dtype)))
        h, c = lstm_cell(self.cell, (x + received).reshape(W * U, D),
                         (h0.reshape(W * U, D), c0.reshape(W * U, D)))
        h, c = h.view(W, U, D), c.view(W, U, D)
        return Encoding(h, nodes, state={"h": h.float(), "c": c.float()})
