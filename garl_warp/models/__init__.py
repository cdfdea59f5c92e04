"""Policies of GARL and its ablations: one model per file."""

from .ecomm import EComm, ECommLayer
from .gcn import GCN, GCNLayer, normalized_laplacian
from .mcgcn import MCGCN, MCGCNLayer, structure_features
from .uav_encoder import UAVEncoder
from .uav_policy import UAVPolicy
from .ugv_policy import METHODS, MemoryFeature, UGVGraph, UGVPolicy

__all__ = ["METHODS", "EComm", "ECommLayer", "GCN", "GCNLayer", "MCGCN", "MCGCNLayer",
           "MemoryFeature", "UAVEncoder", "UAVPolicy", "UGVGraph", "UGVPolicy",
           "normalized_laplacian", "structure_features"]
