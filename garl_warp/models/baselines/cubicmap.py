"""CubicMap (Wang et al., ICDE 2022, FD-MAPPO "Cubic Map"): a CNN of an ego raster of the
stop map and a per-UGV 3-D memory with cubic writing and spatially contextual reading,
in place of the UGV encoder and the communication."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from ..ugv_base import Encoding, UGVActorCritic
from ..ugv_policy import UGVGraph
from .common import StopInputs, time_left


class ConvGRUCell(nn.Module):
    """GRU whose gates are 3x3 convolutions: r = s(W_ir x + W_hr m), z = s(W_iz x + W_hz m),
    n = tanh(W_in x + r * W_hn m), m' = (1 - z) n + z m.

    Shapes: x, m (M, C, G, G) -> (M, C, G, G).
    """

    def __init__(self, channels: int):
        super().__init__()
        self.wx = nn.Conv2d(channels, 3 * channels, 3, padding=1)
        self.wh = nn.Conv2d(channels, 3 * channels, 3, padding=1)

    def forward(self, x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        xr, xz, xn = self.wx(x).chunk(3, dim=1)
        hr, hz, hn = self.wh(m).chunk(3, dim=1)
        r, z = torch.sigmoid(xr + hr), torch.sigmoid(xz + hz)
        n = torch.tanh(xn + r * hn)
        return (1 - z) * n + z * m


def _window(centre_y: torch.Tensor, centre_x: torch.Tensor, size: int
            ) -> tuple[torch.Tensor, torch.Tensor]:
    """Row and column indices (M, size) of a size x size window centred on each cell,
    in the coordinates of a map padded by size // 2 on every side."""
    r = torch.arange(size, device=centre_y.device)
    return centre_y[:, None] + r, centre_x[:, None] + r


class CubicMapPolicy(UGVActorCritic):
    """Per UGV and slot:

    1. ego raster: the map as a G x G grid with 4 channels (stops in the cell, mean
       remembered data d^ of those stops, other UGVs, this UGV), cropped to ``ego`` x
       ``ego`` cells around the UGV; x = CNN(crop), a (2C, 3, 3) feature;
    2. read: r = CNN(M), (2C, 3, 3), of the memory M (C, G, G);
    3. contextual read: q = conv([x; r]) (C, 3, 3) is correlated with M (a 3x3 filter
       slid over the memory), the score map weights M and c = CNN(score * M);
    4. cubic write: conv(x) is placed at the 3 x 3 memory cells around the UGV and a
       ConvGRU updates those cells of M (the rest is kept);
    5. h = phi([conv([x; r; c]) (3x3 -> 1x1); time left]); the target head scores per stop
       phi([x_b, y_b, d^_b; M'[cell of b]]).

    Sizes follow the reference code (memory 16 x 16 cells, a 3 x 3 agent window) except
    the memory depth C (ours: 8, not 16, so the rollout buffer holding M per slot stays
    at half the size); ``ego`` = 9 cells (ours).

    State: ``memory`` (W, U, C, G, G), zero at an episode's start.

    Args:
        graph: the static stop graph. hidden: feature size. grid: G. channels: C.
        ego: ego-raster width in cells (odd, a multiple of 3).
    """

    def __init__(self, graph: UGVGraph, hidden: int = 64, grid: int = 16, channels: int = 8,
                 ego: int = 9):
        super().__init__()
        if ego % 2 == 0 or ego % 3:
            raise ValueError(f"CubicMapPolicy: ego {ego} must be odd and a multiple of 3")
        if grid < 8:
            raise ValueError(f"CubicMapPolicy: grid {grid} must be at least 8")
        self.grid, self.channels, self.ego = grid, channels, ego
        self.inputs = StopInputs(graph)
        G, C = grid, channels
        cell = (self.inputs.stop_pos * G).floor().long().clamp(0, G - 1)
        self.register_buffer("stop_cell", cell[:, 1] * G + cell[:, 0])  # (B,) flat y * G + x
        # On the stop graph's device (a CUDA graph gives CUDA stop positions).
        self.register_buffer("stops_per_cell", torch.zeros(G * G, device=cell.device).index_add_(
            0, self.stop_cell, torch.ones(len(cell), device=cell.device)))
        self.ego_cnn = nn.Sequential(nn.Conv2d(4, 2 * C, 3, padding=1), nn.ReLU(),
                                     nn.Conv2d(2 * C, 2 * C, ego // 3, stride=ego // 3), nn.ReLU())
        self.read_cnn = self._reader(C)
        self.context_cnn = self._reader(C)
        self.query = nn.Sequential(nn.Conv2d(4 * C, C, 3, padding=1), nn.ReLU())
        self.write_in = nn.Sequential(nn.Conv2d(2 * C, C, 3, padding=1), nn.ReLU())
        self.gru = ConvGRUCell(C)
        self.output = nn.Sequential(nn.Conv2d(6 * C, hidden, 3), nn.ReLU(), nn.Flatten())
        self.fuse = nn.Linear(hidden + 1, hidden)
        self.node = nn.Linear(3 + C, hidden)
        self.build_heads(hidden)

    def _reader(self, C: int) -> nn.Sequential:
        """(C, G, G) -> (2C, 3, 3) by two strided 4x4 convolutions and a pooling."""
        return nn.Sequential(nn.Conv2d(C, 2 * C, 4, stride=2), nn.ReLU(),
                             nn.Conv2d(2 * C, 2 * C, 4, stride=2, padding=1), nn.ReLU(),
                             nn.AdaptiveAvgPool2d(3))

    def state_shapes(self) -> dict[str, tuple[int, ...]]:
        return {"memory": (self.channels, self.grid, self.grid)}

    def raster(self, known: torch.Tensor, stops: torch.Tensor) -> torch.Tensor:
        """Shapes: known (W, U, B) normalised memory, stops (W, U) -> (W*U, 4, G, G)."""
        W, U, B = known.shape
        G = self.grid
        M = W * U
        count = self.stops_per_cell.to(known.dtype)
        data = known.new_zeros(M, G * G).index_add_(1, self.stop_cell, known.reshape(M, B))
        data = data / count.clamp(min=1.0)
        cells = self.stop_cell[stops]  # (W, U)
        ugvs = known.new_zeros(W, G * G).scatter_add_(1, cells, known.new_ones(W, U))
        own = F.one_hot(cells.reshape(M), G * G).to(known.dtype)
        others = ugvs.repeat_interleave(U, 0) - own
        return torch.stack([count.expand(M, -1), data, others, own], 1).view(M, 4, G, G)

    def encode(self, obs: dict, state: dict[str, torch.Tensor]) -> Encoding:
        x_in, known = self.inputs(obs)
        stops = obs["ugv_stop"].long()
        W, U, B = known.shape
        G, C, E = self.grid, self.channels, self.ego
        M = W * U
        mem = state["memory"].reshape(M, C, G, G).to(x_in.dtype)
        rows = torch.arange(M, device=mem.device)
        cell = self.stop_cell[stops.reshape(M)]
        cy, cx = cell // G, cell % G
        # 1. Ego raster and its CNN.
        ry, rx = _window(cy, cx, E)
        padded = F.pad(self.raster(known, stops), (E // 2,) * 4)
        crop = padded[rows[:, None, None], :, ry[:, :, None], rx[:, None, :]]  # (M, E, E, 4)
        x = self.ego_cnn(crop.permute(0, 3, 1, 2))  # (M, 2C, 3, 3)
        # 2-3. Read and contextual read.
        r = self.read_cnn(mem)
        q = self.query(torch.cat([x, r], 1))  # (M, C, 3, 3)
        # The correlation of each sample's own 3x3 query with its memory, as a product with
        # the memory's 3x3 patches (a grouped convolution with one group per sample).
        patches = F.unfold(mem, 3, padding=1)  # (M, C * 9, G * G)
        score = torch.einsum("mk,mkp->mp", q.reshape(M, C * 9), patches)
        c = self.context_cnn(score.view(M, 1, G, G) * mem)
        # 4. Cubic write at the 3 x 3 window around the UGV.
        wy, wx = _window(cy, cx, 3)
        # Out-of-place writes: under a population's vmap the values and indices are
        # batched and a tensor made here is not, which an in-place write cannot combine.
        window = (rows[:, None, None], wy[:, :, None], wx[:, None, :])
        canvas = mem.new_zeros(M, G + 2, G + 2, C).index_put(
            window, self.write_in(x).permute(0, 2, 3, 1).to(mem.dtype))
        inside = torch.zeros(M, G + 2, G + 2, dtype=torch.bool, device=mem.device).index_put(
            window, torch.ones((), dtype=torch.bool, device=mem.device))
        canvas, inside = canvas[:, 1:-1, 1:-1].permute(0, 3, 1, 2), inside[:, None, 1:-1, 1:-1]
        new_mem = torch.where(inside, self.gru(canvas, mem).to(mem.dtype), mem)
        # 5. Output and per-stop features.
        h = self.output(torch.cat([x, r, c], 1))
        h = torch.relu(self.fuse(torch.cat([h, time_left(obs, U)], -1))).view(W, U, -1)
        at_stop = new_mem.flatten(2)[:, :, self.stop_cell].transpose(1, 2)  # (M, B, C)
        nodes = torch.relu(self.node(torch.cat([x_in, at_stop], -1))).view(W, U, B, -1)
        return Encoding(h, nodes, state={"memory": new_mem.view(W, U, C, G, G).float()})
