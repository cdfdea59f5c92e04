"""AE-Comm (Lin et al., NeurIPS 2021): each UGV's message is the code of an autoencoder
of its own features, trained by reconstructing its observation; receivers encode the
others' messages. In place of E-Comm, on the plain GCN encoder of ``garl-no-mc``."""

from __future__ import annotations

import torch
from torch import nn

from ..ugv_base import Encoding, UGVActorCritic
from ..ugv_policy import UGVGraph
from .common import GCNReadout


def _mlp(dims: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(dims[:-1], dims[1:], strict=True):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers[:-1])


class AECommPolicy(UGVActorCritic):
    """m_u = enc(h~_u) (the message, ``msg_dim`` numbers); o^_u = dec(m_u) reconstructs
    the UGV's observation o_u = [d^_b over all stops; own position]; the loss
    ``recon_coef`` * mean |o^ - o|^2 is the auxiliary loss. Receiver u embeds every other
    UGV's message (one shared embedding), concatenates them in UGV order (itself left
    out) and maps them to a feature f_u; h_u = relu(phi([h~_u; f_u])).

    Messages are detached at the receivers: the speaker learns only from the
    reconstruction, as AE-Comm grounds its messages in observations.

    Args:
        graph: the static stop graph. num_ugvs: U (the receiver's input size).
        hidden: feature size. gcn_layers: GCN depth. msg_dim: message length (10, as
        AE-Comm). embed_dim: per-message embedding (32, as AE-Comm). recon_coef: weight
        of the reconstruction loss (ours: 1).
    """

    has_aux = True

    def __init__(self, graph: UGVGraph, num_ugvs: int, hidden: int = 64, gcn_layers: int = 3,
                 msg_dim: int = 10, embed_dim: int = 32, recon_coef: float = 1.0):
        super().__init__()
        B = graph.stop_pos.shape[0]
        self.num_ugvs, self.recon_coef = num_ugvs, recon_coef
        self.encoder = GCNReadout(graph, hidden, gcn_layers)
        self.ae_enc = _mlp([hidden, hidden, msg_dim])
        self.ae_dec = _mlp([msg_dim, hidden, B + 2])
        self.msg_embed = nn.Linear(msg_dim, embed_dim)
        self.listener = _mlp([max(num_ugvs - 1, 1) * embed_dim, hidden, hidden])
        self.combine = nn.Linear(2 * hidden, hidden)
        self.build_heads(hidden)

    def messages(self, obs: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """h~ (W, U, D), per-stop features, messages (W, U, msg_dim) and the
        reconstruction loss (scalar, unweighted)."""
        h, nodes = self.encoder(obs)
        msg = self.ae_enc(h)
        _, known = self.encoder.inputs(obs)
        target = torch.cat([known, obs["ugv_pos"].float() / self.encoder.inputs.scale], -1)
        recon = ((self.ae_dec(msg).float() - target) ** 2).mean()
        return h, nodes, msg, recon

    def encode(self, obs: dict, state: dict[str, torch.Tensor]) -> Encoding:
        h, nodes, msg, recon = self.messages(obs)
        W, U, D = h.shape
        if U != self.num_ugvs:
            raise ValueError(f"AECommPolicy: built for {self.num_ugvs} UGVs, got {U}")
        if U > 1:
            emb = self.msg_embed(msg.detach())  # (W, U, E)
            # others[u] = the other UGVs in order (k, or k + 1 from u on): a gather, not a
            # boolean mask, whose count would be read on the host (a sync on a card, and
            # no CUDA graph).
            k = torch.arange(U - 1, device=h.device)
            others = k[None, :] + (k[None, :] >= torch.arange(U, device=h.device)[:, None])
            heard = emb[:, others].reshape(W, U, -1)
            f = torch.relu(self.listener(heard))
        else:
            f = torch.zeros_like(h)
        h = torch.relu(self.combine(torch.cat([h, f], -1)))
        return Encoding(h, nodes, aux=self.recon_coef * recon)
