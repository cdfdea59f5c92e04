"""The UGV actor-critic (eq. 14): stop-graph encoder, optional E-Comm, three heads.

Methods (paper Table III): ``garl`` (MC-GCN + E-Comm), ``garl-no-mc`` (plain GCN +
E-Comm), ``garl-no-e`` (MC-GCN, no communication), ``garl-no-mc-e`` (plain GCN only).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from .ecomm import EComm
from .gcn import GCN, normalized_laplacian
from .mcgcn import MCGCN, structure_features
from .ugv_base import Encoding, UGVActorCritic

METHODS = ("garl", "garl-no-mc", "garl-no-e", "garl-no-mc-e")
MEMORY_SCALES = ("mean", "max", "relative")
"""How :meth:`UGVGraph.from_env` scales the per-stop memory feature: ``data_max`` x the mean
(ours) or the largest (the authors') number of sensors within reach of a stop, or (ours, for
transfer) each observation's largest remembered amount, floored at ``data_max``."""


@dataclass(frozen=True)
class UGVGraph:
    """The static stop graph the UGV policy sees (eq. 9 positions, eq. 1b, eq. 19).

    Attributes:
        stop_pos: (B, 2) metres. sp_dist: (B, B) metres. adjacency: (B, B) bool.
        scale: metres per map unit (positions are divided by it).
        data_norm: GB per unit of the memory feature (:data:`MEMORY_SCALES`); with
            ``relative`` the floor of each observation's own scale.
        relative: scale each observation's memory by its largest known entry.
        stop_free: (B,) bool, stops UAVs can take off from (not inside an obstacle);
            None: every stop.
    """

    stop_pos: torch.Tensor
    sp_dist: torch.Tensor
    adjacency: torch.Tensor
    scale: float
    data_norm: float
    relative: bool = False
    stop_free: torch.Tensor | None = None

    def free_stops(self) -> torch.Tensor:
        """(B,) bool on the graph's device: :attr:`stop_free`, or every stop where None."""
        if self.stop_free is None:
            return torch.ones(self.stop_pos.shape[0], dtype=torch.bool, device=self.stop_pos.device)
        return self.stop_free.bool().to(self.stop_pos.device)

    @classmethod
    def from_env(cls, env, memory_scale: str = "mean") -> UGVGraph:
        """``memory_scale`` "mean" (ours): a stop's feature is its remembered data over
        ``data_max`` x the campus's mean sensor count within reach, so it averages 1 at
        the start on every campus; "max" (the authors', ``env.memory_norm``): over the
        largest count, so it lies in [0, 1]. Either is per campus: a policy evaluated on
        another one reads that campus's scale. "relative" (ours): over the largest amount
        the observation itself remembers (at least ``data_max``, one full sensor), so the
        richest known stop reads 1 on every campus and at every point of an episode; the
        feature then says where data is compared with elsewhere, not how much there is."""
        if memory_scale not in MEMORY_SCALES:
            raise ValueError(f"UGVGraph: memory_scale {memory_scale!r} is not one of "
                             f"{MEMORY_SCALES}")
        if memory_scale == "max":
            norm = env.memory_norm
        elif memory_scale == "relative":
            norm = env.cfg.data_max
        else:
            norm = env.cfg.data_max * max(1.0, float(env.stop_reach_counts.mean()))
        st = env.static
        return cls(env.stop_pos.float(), env.sp_dist.float(), env.adjacency,
                   float(max(st.width, st.height)), norm, memory_scale == "relative",
                   env.stop_free.bool())


class MemoryFeature(nn.Module):
    """A UGV's remembered data per stop as a network input: d-hat over the graph's scale
    where known, the masking constant (negative) where not. Every method's UGV networks
    read memory through it, so the scale is one setting (``TrainConfig.ugv_memory_scale``).

    Shapes: memory (..., B) GB -> (..., B).
    """

    def __init__(self, graph: UGVGraph):
        super().__init__()
        self.data_norm, self.relative = graph.data_norm, graph.relative

    def forward(self, memory: torch.Tensor) -> torch.Tensor:
        mem = memory.float()
        norm = self.data_norm
        if self.relative:
            norm = mem.amax(dim=-1, keepdim=True).clamp(min=self.data_norm)
        return torch.where(mem >= 0, mem / norm, mem)


class UGVPolicy(UGVActorCritic):
    """Actor-critic for all UGVs of a batch of worlds (parameters shared by the UGVs).

    Args:
        graph: the static stop graph.
        method: one of :data:`METHODS`.
        hidden: feature size. mc_layers: L^MC. e_layers: L^E.
        threshold: q of eq. 19, metres (ours: 500). dist_unit: metres per unit of the
            distance in eq. 20 (ours: 100, one stop spacing).
        stop_positions: a stop's node features hold its coordinates (eq. 9b, the paper's
            default); False keeps only its remembered data (ours, for transfer: coordinates
            name places of the training layout, which mean nothing on another campus, so
            the policy must read the graph, its memory and the UGVs' relative places).
        stop_free_input: a stop's node features also hold 1 where UAVs can take off there
            and 0 where it lies inside an obstacle (ours, for transfer to a campus with such
            stops; the paper's features do not say it).

    Shapes (W worlds, U UGVs, B stops):
        obs: ``ugv_memory`` (W, U, B), ``ugv_stop`` (W, U), ``ugv_pos`` (W, U, 2),
        ``time_left`` (W,) (fraction of the episode left: the task has a fixed number of
        slots, so what a release is worth depends on it); can_release: (W, U) bool.
        Actions: release (W, U) long, target (W, U) long. Values are in the trainer's
        normalised return units.
    """

    def __init__(self, graph: UGVGraph, method: str = "garl", hidden: int = 64,
                 mc_layers: int = 3, e_layers: int = 3, threshold: float = 500.0,
                 dist_unit: float = 100.0, stop_positions: bool = True,
                 stop_free_input: bool = False):
        super().__init__()
        if method not in METHODS:
            raise ValueError(f"UGVPolicy: unknown method {method!r}; choose from {METHODS}")
        self.method, self.threshold, self.dist_unit = method, threshold, dist_unit
        self.stop_positions, self.stop_free_input = stop_positions, stop_free_input
        self.use_mc = "no-mc" not in method
        self.use_e = not method.endswith("no-e") and not method.endswith("no-mc-e")
        self.register_buffer("stop_pos", graph.stop_pos / graph.scale)
        self.register_buffer("sp_dist", graph.sp_dist)
        self.register_buffer("laplacian", normalized_laplacian(graph.adjacency))
        self.scale = graph.scale
        # Not in the state_dict: like every buffer it is the campus's, not the run's, and
        # checkpoints written before this input existed keep their exact keys.
        self.register_buffer("stop_free", graph.free_stops().float(), persistent=False)
        self.memory = MemoryFeature(graph)
        enc = MCGCN if self.use_mc else GCN
        self.encoder = enc(1 + 2 * stop_positions + stop_free_input, hidden, mc_layers)
        self.readout = nn.Linear(2 * hidden + 1, hidden)  # phi_H (eq. 23), plus time left
        self.ecomm = EComm(hidden, e_layers) if self.use_e else None
        self.build_heads(hidden)

    def features(self, obs: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Encode. Returns h (W, U, D), per-stop features (W, U, B, D), z (W, U, B)."""
        mem, stops = obs["ugv_memory"].float(), obs["ugv_stop"].long()
        W, U, B = mem.shape
        x = self.memory(mem).reshape(W * U, B, 1)
        if self.stop_positions:
            x = torch.cat([self.stop_pos.expand(W * U, B, 2), x], -1)
        if self.stop_free_input:
            x = torch.cat([x, self.stop_free.view(1, B, 1).expand(W * U, B, 1)], -1)
        stops_m = stops.repeat_interleave(U, dim=0)  # (W*U, U): every UGV's stop, per sample
        own = torch.arange(U, device=mem.device).repeat(W)
        structure = structure_features(self.sp_dist, stops_m, own, self.threshold,
                                       self.dist_unit) if self.use_mc else None
        H = self.encoder(x, self.laplacian, structure, stops_m, own)  # (W*U, B, D)
        D = H.shape[-1]
        at_own = H.gather(1, stops.reshape(-1, 1, 1).expand(-1, 1, D)).squeeze(1)
        left = obs["time_left"].float().view(W, 1, 1).expand(W, U, 1).reshape(W * U, 1)
        h = torch.relu(self.readout(torch.cat([at_own, H.mean(dim=1), left], -1))).view(W, U, D)
        if self.ecomm is not None:
            h, z, _ = self.ecomm(h, obs["ugv_pos"].float() / self.scale, self.stop_pos)
        else:
            z = torch.zeros(W, U, B, device=mem.device)
        return h, H.view(W, U, B, D), z

    def encode(self, obs: dict, state: dict[str, torch.Tensor]) -> Encoding:
        h, nodes, z = self.features(obs)
        return Encoding(h, nodes, z if self.ecomm is not None else None)
