"""The UAV encoder of eq. 17: a CNN over the local crop plus the vector, shared by the
UAV actor-critic (:class:`~garl_warp.models.uav_policy.UAVPolicy`) and MADDPG's UAV
actor and critic."""

from __future__ import annotations

import torch
from torch import nn


class UAVEncoder(nn.Module):
    """The CNN over a UAV's local crop (data channel scaled by ``data_norm``) joined with
    its vector.

    Args:
        crop_cells: S, cells a side of the crop. vec_dim: size of the vector.
        data_norm: GB per unit of the data channel. hidden: feature size.

    Shapes: crop (M, 3, S, S), vec (M, vec_dim) -> (M, hidden).
    """

    def __init__(self, crop_cells: int = 16, vec_dim: int = 6, data_norm: float = 1.5,
                 hidden: int = 64):
        super().__init__()
        self.data_norm = data_norm
        self.cnn = nn.Sequential(
            nn.Conv2d(3, 16, 3, padding=1), nn.ReLU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(32, 32, 3, stride=2, padding=1), nn.ReLU(), nn.Flatten())
        with torch.no_grad():
            n = self.cnn(torch.zeros(1, 3, crop_cells, crop_cells)).shape[1]
        self.body = nn.Sequential(nn.Linear(n + vec_dim, hidden), nn.ReLU())  # phi_v
        # Convolve in channels-last memory on CUDA (the trainer sets it; the same maths):
        # cuDNN's bfloat16 kernels are NHWC ones, so NCHW activations are transposed there
        # and back around every convolution, forward and backward.
        self.channels_last = False

    def forward(self, crop: torch.Tensor, vec: torch.Tensor) -> torch.Tensor:
        c = crop.float()
        c = torch.cat([c[:, :1], c[:, 1:2] / self.data_norm, c[:, 2:]], dim=1)
        if self.channels_last and c.is_cuda:
            c = c.contiguous(memory_format=torch.channels_last)
        return self.body(torch.cat([self.cnn(c), vec.float()], dim=-1))
