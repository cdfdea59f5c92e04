"""The paper's learned UGV baselines (§V-D), one model per file; each is a
:class:`~garl_warp.models.ugv_base.UGVActorCritic` and trains with the shared IPPO."""

from .ae_comm import AECommPolicy
from .cubicmap import CubicMapPolicy
from .dgn import DGNPolicy
from .gam import GAMPolicy
from .gat import GATLayer, GATPolicy
from .ic3net import IC3NetPolicy

__all__ = ["AECommPolicy", "CubicMapPolicy", "DGNPolicy", "GAMPolicy", "GATLayer", "GATPolicy",
           "IC3NetPolicy"]
