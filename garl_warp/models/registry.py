"""Every method ``garl-warp train --method`` knows: name -> how to build it, what it
replaces in GARL and where it comes from. Train, eval, the tests and the benchmarks
all read this table.

An entry is either ``kind="ippo"``: a UGV-policy factory ``build(graph, num_ugvs, cfg)``
(the UAV keeps its CNN policy and both learn by the shared IPPO learner,
:class:`garl_warp.training.ippo.IPPO`), or ``kind="learner"``: a method with a learner
of its own (MADDPG), named by ``learner = "module:Class"``, a
:class:`garl_warp.training.learner.Learner` that the training loop drives as it drives
IPPO; its ``loader = "module:function"``, called as ``function(env, checkpoint_state,
deterministic)``, gives the ``policy(obs, info)`` that ``eval`` runs; its optional
``ugv_actor = "module:function"``, called as ``function(env, cfg)``, returns ``(module,
step)`` with ``step(obs, can_release)`` computing the UGV actions, which ``bench table4``
times. All are imported only when used.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

from .baselines import (
    AECommPolicy,
    CubicMapPolicy,
    DGNPolicy,
    GAMPolicy,
    GATPolicy,
    IC3NetPolicy,
)
from .ugv_base import UGVActorCritic
from .ugv_policy import UGVGraph, UGVPolicy

# Every method's whole grid on CUDA cards (H100 and H200, commits a2e5c07 to 3aaca03, whose
# training code is the same). MADDPG's entry holds its chosen setting and the maddpg.* fields
# its sweep ran with (its recipe against the collapse), as tuned_setting gives them.
_SWEEP = "benchmarks/results/tune-cuda-trainsh.json"
TUNED: dict[str, tuple[dict, str]] = {
    'ae-comm': ({'lr_ugv': 0.003, 'lr_uav': 0.003, 'ent_coef': 0.01}, _SWEEP),
    'cubicmap': ({'lr_ugv': 0.001, 'lr_uav': 0.001, 'ent_coef': 0.003}, _SWEEP),
    'dgn': ({'lr_ugv': 0.001, 'lr_uav': 0.001, 'ent_coef': 0.003}, _SWEEP),
    'gam': ({'lr_ugv': 0.003, 'lr_uav': 0.003, 'ent_coef': 0.003}, _SWEEP),
    'garl': ({'lr_ugv': 0.001, 'lr_uav': 0.001, 'ent_coef': 0.01}, _SWEEP),
    'gat': ({'lr_ugv': 0.003, 'lr_uav': 0.003, 'ent_coef': 0.003}, _SWEEP),
    'ic3net': ({'lr_ugv': 0.003, 'lr_uav': 0.003, 'ent_coef': 0.01}, _SWEEP),
    'maddpg': ({'maddpg.reward_norm': True, 'maddpg.warmup_iterations': 5,
                'maddpg.uav_noise_final': 0.05, 'maddpg.ugv_epsilon': 0.3,
                'maddpg.ugv_epsilon_final': 0.05, 'maddpg.uav_bound': 'disc',
                'maddpg.critic_warmup': True, 'maddpg.uav_flight_terminal': True,
                'maddpg.critic_own_action': True, 'maddpg.ugv_entropy': 0.5,
                'maddpg.buffer_episodes': 256, 'maddpg.update_every': 25,
                'maddpg.batch_size': 256, 'maddpg.lr_actor': 0.001, 'maddpg.lr_critic': 0.001,
                'maddpg.uav_noise': 0.3}, _SWEEP),
}
"""method -> (the setting ``garl-warp bench tune`` chose: TrainConfig fields,
``maddpg.FIELD`` for MADDPG's own -> value, for MADDPG with the ``maddpg.*`` fields the
sweep ran with, :func:`garl_warp.bench.tune.tuned_setting`; the sweep's JSON under
``benchmarks/results/``). ``bench learn --tuned`` trains each method with its setting
(methods without one keep the defaults); ``tests/test_tune.py`` checks every entry
against its JSON. Printed for a sweep by ``python -m garl_warp.bench.tune --registry
FILE``."""

IPPO_LEARNER = "garl_warp.training.ippo:IPPO"
"""The learner of every ``kind="ippo"`` method."""


@dataclass(frozen=True)
class Method:
    """One registered method.

    Attributes:
        name: the ``--method`` value. kind: ``"ippo"`` or ``"learner"``.
        description: what it computes. replaces: the part of GARL it stands in for.
        source: the original paper (and reference code).
        build: (graph, num_ugvs, cfg) -> UGV policy, for ``kind="ippo"``.
        learner: ``"module:Class"`` of its own learner, for ``kind="learner"``.
        loader: ``"module:function"`` building its evaluation policy, for ``kind="learner"``.
        ugv_actor: ``"module:function"`` building its UGV actor for timing, for
        ``kind="learner"`` (optional).
        population: whether R runs of it (seeds) train together in one process
        (:mod:`garl_warp.training.population`); only ``kind="ippo"`` entries can, and not
        those whose loss couples a whole minibatch across runs' rows.
        tuned, tuned_by: the setting a tuning sweep chose for it and the sweep's JSON
        (:data:`TUNED`).
    """

    name: str
    kind: str
    description: str
    replaces: str
    source: str
    build: Callable[[UGVGraph, int, object], UGVActorCritic] | None = None
    learner: str | None = None
    loader: str | None = None
    ugv_actor: str | None = None
    population: bool = True

    @property
    def tuned(self) -> dict | None:
        """The setting ``bench tune`` chose for it (:data:`TUNED`), or None."""
        return TUNED[self.name][0] if self.name in TUNED else None

    @property
    def tuned_by(self) -> str | None:
        """The sweep's JSON that chose :attr:`tuned`, or None."""
        return TUNED[self.name][1] if self.name in TUNED else None

    @property
    def trains_together(self) -> bool:
        """Whether its seeds train as one population (``kind="ippo"`` and ``population``)."""
        return self.kind == "ippo" and self.population

    def learner_class(self) -> type:
        """The learner class that trains this method (imported on demand): the shared
        IPPO learner for a ``kind="ippo"`` entry, its own for ``kind="learner"``."""
        return self._load(IPPO_LEARNER if self.kind == "ippo" else self.learner, "learner")

    def policy_loader(self) -> Callable:
        """The evaluation-policy builder of a ``kind="learner"`` entry."""
        return self._load(self.loader, "loader")

    def ugv_actor_builder(self) -> Callable:
        """The UGV-actor builder of a ``kind="learner"`` entry (for ``bench table4``)."""
        return self._load(self.ugv_actor, "ugv_actor")

    def _load(self, where: str | None, what: str):
        if where is None:
            raise ValueError(f"method {self.name!r} has no {what} (it trains with the shared "
                             "IPPO learner)")
        module, _, attr = where.partition(":")
        try:
            return getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as e:
            raise ValueError(f"method {self.name!r}: its {what} {where} is not available ({e})"
                             ) from None


def _garl(method: str):
    def build(graph: UGVGraph, num_ugvs: int, cfg) -> UGVActorCritic:
        return UGVPolicy(graph, method, cfg.hidden, cfg.mc_layers, cfg.e_layers, cfg.threshold,
                         stop_positions=cfg.ugv_stop_positions,
                         stop_free_input=cfg.ugv_stop_free_input)
    return build


_REGISTRY: dict[str, Method] = {}


def register(method: Method) -> None:
    """Add (or replace) a method; ``kind`` must be ``"ippo"`` with ``build`` or
    ``"learner"`` with ``learner`` and ``loader``."""
    if method.kind == "ippo" and method.build is None:
        raise ValueError(f"register: ippo method {method.name!r} needs build")
    if method.kind == "learner" and not (method.learner and method.loader):
        raise ValueError(f"register: learner method {method.name!r} needs learner and loader")
    if method.kind not in ("ippo", "learner"):
        raise ValueError(f"register: method {method.name!r} has unknown kind {method.kind!r}")
    _REGISTRY[method.name] = method


def get_method(name: str) -> Method:
    """The registered method called ``name``; a ValueError listing them otherwise."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; choose from {method_names()}") from None


def method_names(kind: str | None = None) -> tuple[str, ...]:
    """Registered names in registration order, optionally only those of one kind."""
    return tuple(n for n, m in _REGISTRY.items() if kind is None or m.kind == kind)


def build_ugv_policy(name: str, graph: UGVGraph, num_ugvs: int, cfg) -> UGVActorCritic:
    """The UGV policy of IPPO method ``name`` (``cfg``: a TrainConfig, for the sizes)."""
    m = get_method(name)
    if m.kind != "ippo":
        raise ValueError(f"method {name!r} has its own learner ({m.learner}); no IPPO UGV policy")
    policy = m.build(graph, num_ugvs, cfg)
    policy.stay_needs_release = cfg.ugv_stay_needs_release
    policy.targets_need_release = cfg.ugv_targets_need_release
    # Not in the state_dict (the campus's, not the run's), so checkpoints keep their keys
    # and a policy evaluated on another campus reads that campus's stops.
    policy.register_buffer("release_stops", graph.free_stops(), persistent=False)
    return policy


_GARL_SRC = "this paper (eq. 14-30)"
for _name, _desc, _repl in (
        ("garl", "MC-GCN (eq. 18-23) + E-Comm (eq. 24-30)", "-"),
        ("garl-no-mc", "plain GCN (eq. 1) + E-Comm", "MC-GCN by a plain GCN"),
        ("garl-no-e", "MC-GCN, no communication", "E-Comm by nothing"),
        ("garl-no-mc-e", "plain GCN, no communication", "MC-GCN and E-Comm")):
    register(Method(_name, "ippo", _desc, _repl, _GARL_SRC, build=_garl(_name)))

register(Method(
    "cubicmap", "ippo",
    "CNN of an ego raster of the stop map + per-UGV 3-D memory, ConvGRU cubic write at "
    "the UGV's window, correlation read",
    "UGV encoder and E-Comm",
    "Wang et al., ICDE 2022 (FD-MAPPO Cubic Map); BIT-MCS/human_drone_SC",
    build=lambda g, u, c: CubicMapPolicy(g, c.hidden)))
register(Method(
    "gam", "ippo",
    "attention-guided walk over the stops in order of importance, LSTM over the walk",
    "MC-GCN; no communication",
    "Lee, Rossi, Kong, KDD 2018 (Graph Attention Model); benedekrozemberczki/GAM",
    build=lambda g, u, c: GAMPolicy(g, c.hidden)))
register(Method(
    "gat", "ippo",
    "3 multi-head GAT layers over the stop graph (padded neighbour table)",
    "MC-GCN; no communication",
    "Velickovic et al., ICLR 2018",
    build=lambda g, u, c: GATPolicy(g, c.hidden, c.mc_layers)))
register(Method(
    "ae-comm", "ippo",
    "plain GCN + messages from an autoencoder of each UGV's features (reconstruction "
    "loss), decoded by the receivers",
    "E-Comm (and MC-GCN by the plain GCN of garl-no-mc)",
    "Lin et al., NeurIPS 2021; ToruOwO/marl-ae-comm",
    build=lambda g, u, c: AECommPolicy(g, u, c.hidden, c.mc_layers),
    # Its reconstruction loss is one mean over the whole minibatch (IPPO refuses R > 1).
    population=False))
register(Method(
    "dgn", "ippo",
    "plain GCN + 2 multi-head relation kernels over self and the K=3 nearest UGVs",
    "E-Comm (and MC-GCN by the plain GCN of garl-no-mc)",
    "Jiang et al., ICLR 2020; PKU-RL/DGN, jiechuanjiang/pytorch_DGN",
    build=lambda g, u, c: DGNPolicy(g, c.hidden, c.mc_layers)))
register(Method(
    "ic3net", "ippo",
    "plain GCN + LSTM cell over features and the mean of gated neighbours' hidden "
    "states; the gate is a learned binary action applied next slot",
    "E-Comm (and MC-GCN by the plain GCN of garl-no-mc)",
    "Singh et al., ICLR 2019; IC3Net/IC3Net",
    build=lambda g, u, c: IC3NetPolicy(g, c.hidden, c.mc_layers)))
register(Method(
    "maddpg", "learner",
    "off-policy: decentralised actors, centralised critics on the joint state and actions, "
    "target networks, prioritised replay",
    "the learner (UGV and UAV policies and IPPO)",
    "Lowe et al., NeurIPS 2017; openai/maddpg",
    learner="garl_warp.training.maddpg:MADDPG",
    loader="garl_warp.training.maddpg:load_policy",
    ugv_actor="garl_warp.training.maddpg:ugv_actor"))
