"""Layouts of the UAV observation arrays (SPEC §3), shared by every backend and the Warp
kernels. They sit outside ``garl_warp.env`` so that the kernels, which the Warp env is
built on, never import the env package back."""

CROP_CHANNELS = 3
"""UAV crop channels: 0 obstacles (1 inside or outside the workzone), 1 remaining sensor
data in the cell (GB), 2 other airborne UAVs in the cell (count)."""
UAV_VEC = 6
"""UAV vector: battery / e0, flying slots left / t_rls, offset to its UGV / l (x, y),
airborne flag, episode slots left / T."""
