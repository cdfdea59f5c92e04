"""Warp kernels of the batched world, one module per stage of the slot.

ugv -> uav_motion -> collection -> rewards -> uav_return -> metrics -> observations -> reset;
``pipeline.step`` launches them in that order. Installed as ``garl_warp.kernels``.
"""
