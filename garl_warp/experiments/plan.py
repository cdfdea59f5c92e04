"""The paper's experiments as lists of training runs.

A :class:`RunSpec` is one training run (map, method, U, V', layer counts, seed, budget);
an experiment is the runs it needs plus what it evaluates. Runs that several experiments
need (GARL at U = 4, V' = 2 is in Table II, Table III, Figs. 3-6 and Fig. 7) are trained
once: a run's key does not name the experiment.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

EXPERIMENTS = ("table2", "table3", "table4", "fig3-6", "fig7")
ABLATIONS = ("garl", "garl-no-mc", "garl-no-e", "garl-no-mc-e")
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
    "full": Preset(budget=2_000_000, num_worlds=1024, seeds=(0, 1, 2, 3, 4),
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
    """One training run (or, for ``random`` / ``greedy``, one evaluation without training)."""

    map: str
    method: str
    num_ugvs: int = 4
    uavs_per_ugv: int = 2
    mc_layers: int = 3
    e_layers: int = 3
    seed: int = 0
    budget: int = 2_000_000
    num_worlds: int = 1024
    hidden: int | None = None

    @property
    def trained(self) -> bool:
        return self.method not in UNTRAINED

    @property
    def iterations(self) -> int:
        """Training iterations that cover the budget (one T = 100-slot episode per world
        each; the last iteration may overshoot)."""
        return max(1, math.ceil(self.budget / (self.num_worlds * 100)))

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
        return sum(s.iterations * s.num_worlds * 100 for s in self.trained_runs)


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
            if "table2" in names:
                for n in p.layers:
                    plan.add("table2", spec(m, "garl", seed, mc_layers=n, e_layers=3))
                    plan.add("table2", spec(m, "garl", seed, mc_layers=3, e_layers=n))
            if "table3" in names:
                for method in (x for x in ABLATIONS if not methods or x in methods):
                    plan.add("table3", spec(m, method, seed))
                for method in UNTRAINED:
                    plan.add("table3", spec(m, method, seed))
            if "fig3-6" in names:
                for method in sweep_methods + ("greedy",):
                    for u in p.ugv_counts:
                        plan.add("fig3-6", spec(m, method, seed, num_ugvs=u, uavs_per_ugv=2))
                    for v in p.uav_counts:
                        plan.add("fig3-6", spec(m, method, seed, num_ugvs=4, uavs_per_ugv=v))
        if "fig7" in names:
            for method in FIG7_METHODS:
                if method not in available:
                    raise ValueError(f"fig7 needs method {method!r}, which is not available")
                plan.add("fig7", spec(m, method, seeds[0]))
    if "table4" in names:
        plan.members["table4"] = []
    return plan
