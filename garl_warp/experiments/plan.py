"""The paper's experiments as lists of training runs.

A :class:`RunSpec` is one training run (map, method, U, V', layer counts, seed, budget);
an experiment is the runs it needs plus what it evaluates. Runs that several experiments
need (GARL at U = 4, V' = 2 is in Table II, Table III, Figs. 3-6 and Fig. 7) are trained
once: a run's key does not name the experiment.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

from ..env.config import EnvConfig
from ..models import METHODS
from ..paper import AUTHORS_BUDGET
from ..training.config import TrainConfig

EXPERIMENTS = ("table2", "table3", "table4", "fig3-6", "fig7")
ABLATIONS = METHODS
"""GARL and its ablations (Table III)."""
FIG7_METHODS = ("garl", "ae-comm", "dgn", "gam", "gat")
UNTRAINED = ("random", "greedy")
"""Methods evaluated without training (greedy is ours: a reference, not in the paper)."""


@dataclass(frozen=True)
class Preset:
    """Sizes of one experiment preset."""

    budget: int
    """World-steps per training run."""
    num_worlds: int
    """Worlds stepped together in each training run."""
    seeds: tuple[int, ...]
    """Training seeds (one run per seed; intervals are over seeds)."""
    maps: tuple[str, ...]
    """Maps (built-in names, files or folders)."""
    eval_episodes: int
    """Held-out evaluation episodes per checkpoint (SPEC §5: at least 50 in the full preset)."""
    ugv_counts: tuple[int, ...]
    """U values of the Figs. 3-6 sweep (at V' = 2)."""
    uav_counts: tuple[int, ...]
    """V' values of the Figs. 3-6 sweep (at U = 4)."""
    layers: tuple[int, ...]
    """L^MC and L^E values of Table II."""
    hidden: int | None = None
    """UGV feature size override (None: the training default)."""


PRESETS = {
    # The authors' budget: 1e4 iterations x 2 envs x 100 slots = 2e6 world-steps per run.
    "full": Preset(budget=AUTHORS_BUDGET, num_worlds=1024, seeds=(0, 1, 2, 3, 4),
                   maps=("kaist-like", "ucla-like"), eval_episodes=64,
                   ugv_counts=(2, 4, 6, 8, 10, 15, 20, 25, 30), uav_counts=(1, 2, 3, 4, 5),
                   layers=(1, 2, 3, 4, 5)),
    # Every experiment at a tiny budget on the CPU in a few minutes (drivers, not results).
    "smoke": Preset(budget=800, num_worlds=4, seeds=(0, 1), maps=("kaist-like",),
                    eval_episodes=4, ugv_counts=(2, 4), uav_counts=(1, 2), layers=(1, 3),
                    hidden=16),
}


@dataclass(frozen=True)
class RunSpec:
    """One training run (or, for ``random`` / ``greedy``, one evaluation without training).

    Fields named like an ``EnvConfig`` or ``TrainConfig`` field are that field (defaults
    included); :meth:`env_config` and :meth:`train_config` hand them over.
    """

    map: str
    method: str
    num_ugvs: int = EnvConfig.num_ugvs
    uavs_per_ugv: int = EnvConfig.uavs_per_ugv
    mc_layers: int = TrainConfig.mc_layers
    e_layers: int = TrainConfig.e_layers
    seed: int = TrainConfig.seed
    budget: int = PRESETS["full"].budget
    """World-steps of training."""
    num_worlds: int = PRESETS["full"].num_worlds
    hidden: int | None = None
    """UGV feature size; None: the training default."""

    @property
    def trained(self) -> bool:
        return self.method not in UNTRAINED

    def env_overrides(self) -> dict:
        """The ``EnvConfig`` fields this run sets (``make_env`` keyword arguments)."""
        return {name: getattr(self, name) for name in _ENV_FIELDS}

    def env_config(self) -> EnvConfig:
        """The world of this run."""
        return EnvConfig(**self.env_overrides())

    def train_config(self, **settings: object) -> TrainConfig:
        """The ``TrainConfig`` of this run, with ``settings`` (device, run folder ...) added."""
        own = {name: getattr(self, name) for name in _TRAIN_FIELDS
               if getattr(self, name) is not None}
        return TrainConfig(**own, iterations=self.iterations, env=self.env_config(), **settings)

    @property
    def world_steps_per_iteration(self) -> int:
        """One T-slot episode per world."""
        return self.num_worlds * self.env_config().episode_slots

    @property
    def iterations(self) -> int:
        """Training iterations that cover the budget (the last one may overshoot)."""
        return max(1, math.ceil(self.budget / self.world_steps_per_iteration))

    @property
    def world_steps(self) -> int:
        """World-steps the run trains for: whole iterations, at least the budget."""
        return self.iterations * self.world_steps_per_iteration

    @property
    def key(self) -> str:
        """Folder name of the run: everything that identifies it, nothing else."""
        mapname = self.map.rstrip("/").replace("/", "_").replace("\\", "_").lstrip("._")
        h = f"__h{self.hidden}" if self.hidden else ""
        return (f"{mapname}__{self.method}__U{self.num_ugvs}V{self.uavs_per_ugv}"
                f"__L{self.mc_layers}-{self.e_layers}__s{self.seed}__b{self.budget}"
                f"__w{self.num_worlds}{h}")

    def to_dict(self) -> dict:
        return asdict(self)


# RunSpec fields that are EnvConfig / TrainConfig fields: matched by name, so a field added
# to RunSpec under a config's name is handed over without another line.
_ENV_FIELDS = tuple(f.name for f in fields(RunSpec) if f.name in {g.name for g in fields(EnvConfig)})
_TRAIN_FIELDS = tuple(f.name for f in fields(RunSpec)
                      if f.name in {g.name for g in fields(TrainConfig)})


@dataclass
class Plan:
    """The runs of one or more experiments: ``members[experiment]`` lists run keys."""

    runs: dict[str, RunSpec] = field(default_factory=dict)
    members: dict[str, list[str]] = field(default_factory=dict)
    preset: str = "full"
    eval_episodes: int = 64
    maps: tuple[str, ...] = ()
    methods: tuple[str, ...] = ()

    def add(self, experiment: str, spec: RunSpec) -> None:
        self.runs.setdefault(spec.key, spec)
        keys = self.members.setdefault(experiment, [])
        if spec.key not in keys:
            keys.append(spec.key)

    @property
    def trained_runs(self) -> list[RunSpec]:
        return [s for s in self.runs.values() if s.trained]

    @property
    def world_steps(self) -> int:
        return sum(s.world_steps for s in self.trained_runs)


def build_plan(names: list[str], preset: str = "full", budget: int | None = None,
               seeds: tuple[int, ...] | None = None, maps: tuple[str, ...] | None = None,
               methods: tuple[str, ...] | None = None, num_worlds: int | None = None,
               available: tuple[str, ...] = ()) -> Plan:
    """The runs of the experiments ``names`` (``all`` = every experiment).

    Args:
        available: the trainable methods this install has (the method registry); methods
            of Figs. 3-7 that are not available are an error, so a plan never silently
            shrinks.
    """
    if preset not in PRESETS:
        raise ValueError(f"experiment preset {preset!r} is not one of {tuple(PRESETS)}")
    names = list(EXPERIMENTS) if "all" in names else names
    for n in names:
        if n not in EXPERIMENTS:
            raise ValueError(f"experiment {n!r} is not one of {EXPERIMENTS + ('all',)}")
    p = PRESETS[preset]
    budget = p.budget if budget is None else budget
    if budget < 1:
        raise ValueError(f"--budget must be >= 1 world-step, got {budget}")
    seeds = p.seeds if seeds is None else seeds
    if not seeds:
        raise ValueError("--seeds needs at least one seed")
    maps = p.maps if maps is None else maps
    worlds = p.num_worlds if num_worlds is None else num_worlds
    if worlds < 1:
        raise ValueError(f"--num-worlds must be >= 1, got {worlds}")
    sweep_methods = tuple(methods) if methods else tuple(available) + ("random",)
    unknown = [m for m in sweep_methods if m not in available and m not in UNTRAINED]
    if unknown:
        raise ValueError(f"--methods: {', '.join(unknown)} not available; choose from "
                         f"{', '.join(available + UNTRAINED)}")
    plan = Plan(preset=preset, eval_episodes=p.eval_episodes, maps=tuple(maps),
                methods=sweep_methods)

    def spec(m, method, seed, **kw):
        return RunSpec(map=m, method=method, seed=seed, budget=budget, num_worlds=worlds,
                       hidden=p.hidden, **kw)

    for m in maps:
        for seed in seeds:
            if "table2" in names:  # one layer count varies, the other stays at the default
                for n in p.layers:
                    plan.add("table2", spec(m, "garl", seed, mc_layers=n))
                    plan.add("table2", spec(m, "garl", seed, e_layers=n))
            if "table3" in names:
                for method in (x for x in ABLATIONS if not methods or x in methods):
                    plan.add("table3", spec(m, method, seed))
                for method in UNTRAINED:
                    plan.add("table3", spec(m, method, seed))
            if "fig3-6" in names:  # U or V' varies, the other stays at the default
                for method in sweep_methods + ("greedy",):
                    for u in p.ugv_counts:
                        plan.add("fig3-6", spec(m, method, seed, num_ugvs=u))
                    for v in p.uav_counts:
                        plan.add("fig3-6", spec(m, method, seed, uavs_per_ugv=v))
        if "fig7" in names:
            for method in FIG7_METHODS:
                if method not in available:
                    raise ValueError(f"fig7 needs method {method!r}, which is not available")
                plan.add("fig7", spec(m, method, seeds[0]))
    if "table4" in names:
        plan.members["table4"] = []
    return plan
