"""Training configuration (algorithm defaults live here; world defaults beside the env)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

from garl_warp.env.config import EnvConfig

UAV_BOUNDS = ("square", "disc")  # MADDPGConfig.uav_bound


@dataclass
class MADDPGConfig:
    """The MADDPG baseline (Lowe et al. 2017) with proportional prioritised replay
    (Schaul et al. 2016); used when ``TrainConfig.method`` is ``maddpg``."""

    buffer_episodes: int | None = None
    """Replay capacity in world-episodes (T slots of one world each, a ring); default by
    device: 8192 on CUDA, 64 on the CPU (ours)."""
    batch_size: int | None = None
    """Transitions per gradient step and agent type; default 1024 on CUDA (the MADDPG
    reference code), 256 on the CPU (ours)."""
    update_every: int = 100
    """World-steps of experience per gradient step (the MADDPG reference code: one update
    every 100 steps); an iteration takes ceil(W * T / update_every) steps."""
    gamma: float = 0.95
    """Discount per slot (the MADDPG reference code); a decision spanning k slots
    bootstraps with gamma^k."""
    tau: float = 0.01
    """Polyak rate of the target networks (the MADDPG reference code)."""
    lr_actor: float = 1e-3
    """Adam step size of both actors (ours)."""
    lr_critic: float = 1e-3
    """Adam step size of both critics (ours)."""
    reg: float = 1e-3
    """Weight of the squared actor pre-activations (logits, pre-tanh moves) in the actor
    loss (the MADDPG reference code)."""
    gumbel_tau: float = 1.0
    """Gumbel-softmax temperature of the UGV actor (ours)."""
    uav_noise: float = 0.1
    """Std of the Gaussian exploration noise on the UAV move, in units of the move's
    [-1, 1] range (ours)."""
    uav_noise_final: float | None = None
    """Where set, the UAV noise falls linearly from ``uav_noise`` (the first iteration)
    to this (the last); None = constant (ours; the MADDPG reference code keeps it
    constant)."""
    gumbel_tau_final: float | None = None
    """Where set, the Gumbel-softmax temperature falls linearly from ``gumbel_tau`` to
    this over the run, likewise; None = constant."""
    ugv_epsilon: float = 0.0
    """Probability that a UGV's decision in the rollout ignores its actor and is drawn
    as in the warm-up (release with probability 1/2 where allowed, a reachable target
    uniformly): exploration of the discrete decision that does not fade as the logits
    grow, so UGVs keep releasing while the UAV actors are still poor (ours; 0 = none,
    the reference code explores through the Gumbel draw only)."""
    ugv_epsilon_final: float | None = None
    """Where set, ``ugv_epsilon`` falls linearly to this at the last iteration; None =
    constant."""
    ugv_entropy: float = 0.0
    """Weight of the UGV actor's entropy (of its release draw where a release is allowed,
    plus of its target draw) subtracted from its actor loss: a release whose critic value
    is below a drive's keeps a probability that falls with the gap instead of saturating
    to none, so the actor can turn back once the UAVs and stop choices make releases pay
    (ours; 0 = none, the reference code's actor loss)."""
    ugv_entropy_final: float | None = None
    """Where set, the entropy weight falls linearly from ``ugv_entropy`` (the first
    iteration) to this (the last), as the exploration schedules do: a strong bonus early
    keeps releases alive while the UAV actors are poor, a weak one late lets the stop
    choices sharpen (ours; None = constant)."""
    reward_norm: bool = False
    """Critics learn returns in running standard units: each agent type's rewards are
    divided by the running standard deviation of its stored semi-MDP returns (updated
    with every episode, decay ``TrainConfig.value_norm_decay``), as the IPPO critics'
    targets are; False = raw rewards (the MADDPG reference code)."""
    warmup_iterations: int = 0
    """Iterations at the start whose actions are uniform (a UGV's over its allowed
    choices, a UAV's move over the disc) and that take no gradient step (the critics'
    only, with ``critic_warmup``), so the replay holds varied experience before the
    first update (0 = none, the reference code learns from its first batch)."""
    critic_warmup: bool = False
    """Warm-up iterations take the critics' gradient steps (not the actors'), so the
    actors' first steps follow critics fitted to the uniform experience rather than
    untrained ones (ours; False = no step at all during the warm-up)."""
    critic_own_action: bool = False
    """The critics also get the agent's own action at a fixed place beside the joint
    action (ours; False = the joint action only, where the agent is told by its one-hot,
    as the reference code's critic)."""
    uav_bound: str = "square"
    """How the UAV actor's output becomes a move: ``square`` (the MADDPG reference code)
    tanh per axis, noise added and each axis clipped to [-1, 1], so a saturated actor
    picks a corner, which the env then scales back onto the unit disc; ``disc`` (ours)
    the radial squash p tanh(|p|) / |p|, noise added and the move scaled back onto the
    disc where it leaves it, so the critic sees the move the env executes and the
    actor's direction keeps its gradient when the length saturates."""
    uav_flight_terminal: bool = False
    """A UAV flight's last move is terminal (its target is the flight's own rewards), so a
    flight is not credited with the next flight's, as IPPO's ``uav_flight_segments``
    cuts them (ours; False = the next decision is the next flight's first move). A flight
    ends where the UAV flies in a slot and not in the next, as IPPO's ``flight_ends``:
    with ``recall_slots=0`` a UAV back on board and released again in the next slot is
    not cut."""
    alpha: float = 0.6
    """Priority exponent of proportional prioritised replay (Schaul et al.)."""
    beta0: float = 0.4
    """Importance-weight exponent at the first iteration, annealed linearly to 1
    (Schaul et al.)."""
    beta_iterations: int | None = None
    """Iterations over which beta reaches 1; default: the run's ``iterations``."""
    priority_eps: float = 1e-5
    """Added to |TD error| so that no stored transition becomes unreachable (ours)."""
    checkpoint_replay: bool = False
    """Also store the replay buffer in the checkpoint (exact resume; large on CUDA)."""

    def validate(self) -> MADDPGConfig:
        for name in ("buffer_episodes", "batch_size", "update_every", "beta_iterations"):
            v = getattr(self, name)
            if v is not None and (not isinstance(v, int) or isinstance(v, bool) or v < 1):
                raise ValueError(f"MADDPGConfig.{name} must be an integer >= 1, got {v!r}")
        unit = {"gamma": (0.0, 1.0), "tau": (0.0, 1.0), "alpha": (0.0, 1.0), "beta0": (0.0, 1.0)}
        for name, (lo, hi) in unit.items():
            v = getattr(self, name)
            if not lo <= v <= hi:
                raise ValueError(f"MADDPGConfig.{name} must lie in [{lo}, {hi}], got {v!r}")
        for name in ("lr_actor", "lr_critic", "gumbel_tau", "priority_eps"):
            if not getattr(self, name) > 0:
                raise ValueError(f"MADDPGConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if not isinstance(self.warmup_iterations, int) or self.warmup_iterations < 0:
            raise ValueError(f"MADDPGConfig.warmup_iterations must be an integer >= 0, got "
                             f"{self.warmup_iterations!r}")
        for name in ("ugv_epsilon", "ugv_epsilon_final"):
            v = getattr(self, name)
            if v is not None and not 0.0 <= v <= 1.0:
                raise ValueError(f"MADDPGConfig.{name} must lie in [0, 1], got {v!r}")
        if self.gumbel_tau_final is not None and not self.gumbel_tau_final > 0:
            raise ValueError(f"MADDPGConfig.gumbel_tau_final must be > 0, got "
                             f"{self.gumbel_tau_final!r}")
        if self.uav_noise_final is not None and not self.uav_noise_final >= 0:
            raise ValueError(f"MADDPGConfig.uav_noise_final must be >= 0, got "
                             f"{self.uav_noise_final!r}")
        if self.uav_bound not in UAV_BOUNDS:
            raise ValueError(f"MADDPGConfig.uav_bound must be one of {UAV_BOUNDS}, got "
                             f"{self.uav_bound!r}")
        for name in ("reg", "uav_noise", "ugv_entropy"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"MADDPGConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.ugv_entropy_final is not None and not self.ugv_entropy_final >= 0:
            raise ValueError(f"MADDPGConfig.ugv_entropy_final must be >= 0, got "
                             f"{self.ugv_entropy_final!r}")
        return self


@dataclass
class TrainConfig:
    """IPPO training of GARL or one of its ablations (paper Algorithm 1), or the MADDPG
    baseline (``method="maddpg"``, see :class:`MADDPGConfig`)."""

    method: str = "garl"
    """garl | garl-no-mc | garl-no-e | garl-no-mc-e (paper Table III) | cubicmap | gam |
    gat | ae-comm | dgn | ic3net | maddpg (the baselines of §V-D; ``garl-warp methods``
    lists them)."""
    map: str = "kaist-like"
    """Built-in map name, map file or folder (see ``garl-warp maps``)."""
    map_seeds: int = 1
    """Layouts of a built-in (procedural) map to train on: iteration i trains every world
    on the layout drawn with map seed i mod ``map_seeds`` (0 is the map's usual layout,
    which evaluation, ``best.pt`` and the checkpoints' stop graph keep); 1 = that layout
    only. For policies meant to run on campuses they never saw (ours; IPPO methods)."""
    num_worlds: int | None = None
    """Worlds stepped together; default by device: 4096 on CUDA, 32 on the CPU."""
    iterations: int | None = None
    """Training iterations (one T-slot episode per world each); default by device:
    300 on CUDA, 150 on the CPU."""
    max_minutes: float | None = None
    """Stop (with a checkpoint) once this much wall time has passed, the evaluation of the
    kept model after training (``eval_episodes``) included: training stops early enough
    for its estimated time. Default 14 on the CPU so that ``scripts/train.sh`` ends within
    15 minutes, none on CUDA."""
    seed: int = 0
    """Run seed: the env draws, the initial weights and the sampling all follow it."""
    device: str = "auto"
    """cpu | cuda | cuda:N | auto (CUDA when available)."""
    run_dir: str = "runs"
    """Runs go to {run_dir}/{map}__{method}__{seed}__{time}/."""
    resume: str | None = None
    """A run folder (or its checkpoint.pt) to continue from its last checkpoint."""
    checkpoint_every: int = 10
    """Iterations between checkpoints (one is always written at the end)."""
    lr_ugv: float = 1e-3
    """Adam step size of the UGV policy (ours: the authors' 2.5e-4 was for 1e4 iterations;
    at 1e-3 lambda rises about twice as fast, docs/learning.md)."""
    lr_uav: float = 1e-3
    """Adam step size of the UAV policy (ours, likewise)."""
    weight_decay: float = 1e-6
    """Adam weight decay (the authors')."""
    gamma: float = 0.8
    """Discount per decision: per UGV decision and per UAV flying slot (the authors' KAIST
    value; theirs for UCLA is 0.7)."""
    ugv_gamma: float | None = None
    """Discount per UGV decision where it should differ from ``gamma`` (None = ``gamma``,
    the authors' one value for both agent types)."""
    gae_lambda: float = 0.95
    """GAE lambda (the authors')."""
    bootstrap_end: bool = True
    """Bootstrap the episode's end with V(s_T) rather than treating it as terminal (the
    authors')."""
    uav_flight_segments: bool = True
    """Each UAV flight is its own segment, bootstrapped with the value at its recall, so a
    flight's moves are not credited with the next flight's data (the authors')."""
    clip: float = 0.1
    """epsilon_1, the ratio clip of eq. 15 (the authors')."""
    value_clip: float = 0.1
    """epsilon_2, the value clip of eq. 16, in normalised return units (the authors' 0.1;
    theirs applies to raw returns); 0 = no value clip."""
    value_norm_decay: float = 0.9
    """Weight of the old return statistics per iteration; the critics predict returns in
    those standard units (ours: raw returns are far beyond any value clip)."""
    vf_coef: float = 0.5
    """c_1 of eq. 2, on normalised returns (ours: the authors' 0.05 was for raw returns)."""
    ent_coef: float = 0.01
    """c_2 of eq. 2 (the authors')."""
    epochs: int = 2
    """J, passes over each batch (the authors')."""
    ugv_minibatch_size: int = 100
    """UGV decisions per minibatch (ours: 4x more UGV steps than the authors' 400 lift
    lambda, docs/learning.md); the minibatch count follows the batch: ceil(decisions /
    size), at most ``max_minibatches``."""
    uav_minibatch_size: int = 400
    """UAV decisions per minibatch (the authors' 400), likewise."""
    max_minibatches: int = 32
    """Cap on minibatches per pass, so thousands of worlds make larger minibatches rather
    than thousands of optimiser steps (ours)."""
    target_kl: float = 0.01
    """Stop an agent type's epochs once a minibatch's approximate KL to the rollout policy
    exceeds 1.5 x this (ours); 0 = never stop early."""
    max_grad_norm: float = 0.5
    """Gradient norm clip (the authors')."""
    hidden: int = 64
    """Feature size of the UGV networks (ours)."""
    mc_layers: int = 3
    """L^MC (paper Table II best: 3)."""
    e_layers: int = 3
    """L^E (paper Table II best: 3)."""
    threshold: float = 500.0
    """q of eq. 19, metres (ours)."""
    ugv_memory_scale: str = "mean"
    """Scale of the UGVs' per-stop memory feature (every method's UGV networks): ``data_max``
    x the campus's mean (ours) or largest (``max``, the authors') sensor count within reach
    of a stop, or ``relative`` (ours, for transfer): each observation's largest remembered
    amount; see ``garl_warp.models.ugv_policy.MEMORY_SCALES``."""
    ugv_stay_needs_release: bool = False
    """An idle UGV that cannot release where it stands (a stop inside an obstacle) must
    drive: its own stop is masked as a target there (ours; False = the env's mask, where
    staying is allowed and does nothing for a slot). Every IPPO method's UGV policy; it
    changes nothing on a campus whose stops all let UAVs take off (the procedural ones),
    so it matters for transfer to a real campus such as ``kaist``."""
    ugv_targets_need_release: bool = False
    """An idle UGV's targets are only stops where UAVs can take off, where it has any in
    reach (ours; False = the env's mask, which allows every stop within
    ``ugv_max_travel``): a UGV earns only by releasing, so a stop inside an obstacle looks
    like a drive to nowhere (measured at evaluation on ``kaist`` it lowers λ: README).
    Every IPPO method's UGV policy; like ``ugv_stay_needs_release`` it changes nothing on
    a campus whose stops all let UAVs take off, so a policy trained there may be evaluated
    with it (``garl-warp eval --set``)."""
    ugv_stop_positions: bool = True
    """The GARL family's stop features hold each stop's coordinates (eq. 9b; the paper's
    and the authors'); False keeps only the remembered data (ours, for transfer between
    campuses: coordinates tie the policy to its training layout)."""
    ugv_stop_free_input: bool = False
    """The GARL family's stop features also say whether UAVs can take off from each stop
    (1) or it lies inside an obstacle (0) (ours, for transfer to a campus with such stops,
    as the real ``kaist``; the paper's features do not)."""
    uav_dist: str = "beta"
    """UAV move distribution: beta (ours) | normal (the authors': tanh mean, std in
    [1/e, e]); see ``garl_warp.models.uav_policy``."""
    best_window: int = 10
    """Iterations in the running mean of lambda that picks ``best.pt`` (the authors keep
    the best running mean over 50 of their 1e4 iterations; ours are fewer)."""
    eval_episodes: int = 0
    """After training, evaluate the kept model on this many held-out episodes with random
    and greedy on the same ones (``garl-warp eval``), into ``eval.json``; 0 = skip."""
    amp: bool = True
    """bfloat16 autocast for the forward passes on CUDA (ignored on the CPU)."""
    lone_direct: bool = True
    """A lone run calls its networks directly instead of under vmap (ours): cheaper where
    calls are small (the rollout's per-slot calls; on one H200 at 2,048 worlds the rollout
    took 1.54 s instead of 2.34 s, docs/benchmarks.md). Off, a lone run is vmapped as the
    runs of a ``population_calls="vmap"`` population are, whose runs then match it to
    about 1e-7 with ``minibatch_width="fixed"``. Ignored in a population."""
    minibatch_width: str = "tight"
    """How wide a minibatch's padded tensors are (ours): ``tight`` = the widest run's
    minibatch of this update, which skips the rows no agent decided in (half the UGV rows at
    the default settings); ``fixed`` = a width from the configuration alone
    (``ceil(rows / max_minibatches)``, at least the minibatch size), so a run's sums see the
    same shapes alone and in any population: its parameters match bit for bit
    (``tests/test_population.py``; ``tight`` matches them to float32 rounding amplified by
    Adam, within 1e-4 after two iterations). The loss is the same either way (padding has
    weight 0)."""
    population_calls: str = "loop"
    """How a population calls its runs' networks (ours): ``loop`` = once per run on its
    slice, as a lone run calls them (R launches of each kernel; the env, the buffers, the
    losses and Adam stay batched over the runs), so that with ``minibatch_width="fixed"``
    run r ends bit for bit where its lone run ends; ``vmap`` = once for all runs, their
    weights batched by ``torch.func.vmap``. Measured (docs/benchmarks.md): 2 runs of 4,096
    worlds take 1.60x one run's wall time by loop on an H100 and 5.70x under vmap on an
    H200 (vmap's batched weights reach slow GEMM and convolution kernels); 8 runs of 1,024
    4.90x and 4.71x; 3 CPU runs of 16 worlds 3.19x either way. A lone run ignores it."""
    cuda_graphs: bool = True
    """On CUDA, replay each minibatch step of the update (forward, loss, backward, clip,
    Adam) as a CUDA graph, one per minibatch width, and each rollout slot's policy calls
    and action draws as another (ours; ``training.graphs``): a step is ~1,000 small
    kernels the host otherwise launches one by one. With
    ``minibatch_width="tight"`` the width is then rounded up to one of 16 per octave (at
    most 1/16 more padding rows, weight 0: the same loss). Ignored on the CPU, across
    ranks and with ``map_seeds`` > 1."""
    channels_last: bool = True
    """On CUDA, the UAV CNN convolves channels-last (NHWC) activations (ours; the same
    maths, other kernels): cuDNN's bfloat16 convolutions are NHWC kernels, and NCHW
    activations are transposed around each of them, forward and backward. Applied where
    the networks are called run by run (a lone run with ``lone_direct``, or
    ``population_calls="loop"``), not under vmap."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """World parameters (SPEC §1 defaults), the rewards' costs of ours included
    (``env.release_cost``, ``env.uav_energy_cost``; both 0 = the authors' reward)."""
    maddpg: MADDPGConfig = field(default_factory=MADDPGConfig)
    """Parameters of the MADDPG baseline (used only by ``method="maddpg"``)."""

    def resolved(self) -> TrainConfig:
        """Fill the device-dependent defaults."""
        import torch

        from garl_warp.models.registry import get_method

        get_method(self.method)  # an unknown name is a ValueError listing the methods
        dev = check_device(self.device, "TrainConfig.device")
        if dev == "auto":
            dev = "cuda" if torch.cuda.is_available() else "cpu"
        if dev.startswith("cuda") and not torch.cuda.is_available():
            raise ValueError(f"TrainConfig.device {dev!r}: CUDA is not available")
        if dev.startswith("cuda:") and int(dev[5:]) >= torch.cuda.device_count():
            raise ValueError(f"TrainConfig.device {dev!r}: only {torch.cuda.device_count()} "
                             "CUDA device(s)")
        cuda = dev.startswith("cuda")
        out = TrainConfig(**{**self.__dict__, "device": dev})
        if out.num_worlds is None:
            out.num_worlds = 4096 if cuda else 32
        if out.iterations is None:
            out.iterations = 300 if cuda else 150
        if out.max_minutes is None and not cuda:
            out.max_minutes = 14.0
        from garl_warp.models.uav_policy import UAV_DISTS

        if self.uav_dist not in UAV_DISTS:
            raise ValueError(f"TrainConfig.uav_dist {self.uav_dist!r} is not one of {UAV_DISTS}")
        from garl_warp.models.ugv_policy import MEMORY_SCALES, METHODS

        if self.ugv_memory_scale not in MEMORY_SCALES:
            raise ValueError(f"TrainConfig.ugv_memory_scale {self.ugv_memory_scale!r} is not "
                             f"one of {MEMORY_SCALES}")
        if self.population_calls not in POPULATION_CALLS:
            raise ValueError(f"TrainConfig.population_calls {self.population_calls!r} is not "
                             f"one of {POPULATION_CALLS}")
        if self.minibatch_width not in MINIBATCH_WIDTHS:
            raise ValueError(f"TrainConfig.minibatch_width {self.minibatch_width!r} is not "
                             f"one of {MINIBATCH_WIDTHS}")
        if not self.ugv_stop_positions and self.method not in METHODS:
            raise ValueError(f"TrainConfig.ugv_stop_positions False: method {self.method!r} "
                             f"has its own stop features; only {', '.join(METHODS)} drop them")
        if self.ugv_stop_free_input and self.method not in METHODS:
            raise ValueError(f"TrainConfig.ugv_stop_free_input: method {self.method!r} has "
                             f"its own stop features; only {', '.join(METHODS)} take this field")
        for name in ("ugv_stay_needs_release", "ugv_targets_need_release"):
            if getattr(self, name) and self.method == "maddpg":
                raise ValueError(f"TrainConfig.{name}: method 'maddpg' has its own UGV actor "
                                 "and masks; only the IPPO methods take this field")
        for name in ("num_worlds", "iterations", "epochs", "ugv_minibatch_size",
                     "uav_minibatch_size", "max_minibatches",
                     "checkpoint_every", "best_window"):
            v = getattr(out, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"TrainConfig.{name} must be an integer >= 1, got {v!r}")
        check_ranges(out)
        if out.map_seeds > 1:
            from garl_warp.maps.builtin import BUILTIN

            if out.map not in BUILTIN:
                raise ValueError(f"TrainConfig.map_seeds {out.map_seeds}: only a built-in map "
                                 f"({', '.join(sorted(BUILTIN))}) has other layouts, not "
                                 f"{out.map!r}")
            if get_method(out.method).kind != "ippo":
                raise ValueError(f"TrainConfig.map_seeds: method {out.method!r} trains on one "
                                 "layout (its learner keeps one env); use an IPPO method")
        self.env.validate()
        if out.method == "maddpg":
            m = self.maddpg.validate()
            out.maddpg = MADDPGConfig(**{
                **m.__dict__,
                "buffer_episodes": m.buffer_episodes or (8192 if cuda else 64),
                "batch_size": m.batch_size or (1024 if cuda else 256)})
        return out


MOVED_TO_ENV = {"release_threshold": "release_cost", "uav_energy_cost": "uav_energy_cost"}
"""Fields that left ``TrainConfig`` for ``EnvConfig`` (old name -> new name, same meaning
and value): the trainer used to take these costs from the env's rewards; the world does."""


def upgrade_config(saved: dict) -> dict:
    """A saved ``TrainConfig`` dict (a checkpoint's) in today's layout: the fields of
    :data:`MOVED_TO_ENV` move into its ``env`` (where that does not set them already), so a
    run saved before the move resumes and evaluates on the reward it trained on."""
    old = {k: v for k, v in saved.items() if k in MOVED_TO_ENV}
    if not old:
        return saved
    env = dict(saved.get("env") or {})
    for k, v in old.items():
        if env.get(MOVED_TO_ENV[k]) is None:
            env[MOVED_TO_ENV[k]] = v
    return {**{k: v for k, v in saved.items() if k not in MOVED_TO_ENV}, "env": env}


MINIBATCH_WIDTHS = ("fixed", "tight")
"""The values of ``TrainConfig.minibatch_width``."""
POPULATION_CALLS = ("vmap", "loop")
"""The values of ``TrainConfig.population_calls``."""


# Allowed ranges of the numeric fields: name -> (low, high, low_open, high_open); a field
# that a config does not have is skipped.
RANGES = {
    "hidden": (1, None, False, False), "mc_layers": (1, None, False, False),
    "e_layers": (1, None, False, False), "lr_ugv": (0.0, None, True, False),
    "lr_uav": (0.0, None, True, False), "gamma": (0.0, 1.0, True, False),
    "ugv_gamma": (0.0, 1.0, True, False),
    "gae_lambda": (0.0, 1.0, False, False), "clip": (0.0, None, True, False),
    "value_clip": (0.0, None, True, False), "vf_coef": (0.0, None, False, False),
    "ent_coef": (0.0, None, False, False), "max_grad_norm": (0.0, None, True, False),
    "threshold": (0.0, None, True, False), "max_minutes": (0.0, None, False, False),
    "target_kl": (0.0, None, False, False), "weight_decay": (0.0, None, False, False),
    "eval_episodes": (0, None, False, False), "value_norm_decay": (0.0, 1.0, False, True),
    "map_seeds": (1, None, False, False),
}


def check_ranges(cfg) -> None:
    """Raise ``ValueError`` naming the first numeric field of ``cfg`` outside its range
    (``None`` is allowed where the field is optional)."""
    import math

    for name, (lo, hi, lo_open, hi_open) in RANGES.items():
        if not hasattr(cfg, name):
            continue
        v = getattr(cfg, name)
        if v is None and name in ("max_minutes", "ugv_gamma"):
            continue
        integer = type(lo) is int
        ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        ok = ok and (not integer or isinstance(v, int))
        ok = ok and (lo is None or (v > lo if lo_open else v >= lo))
        ok = ok and (hi is None or (v < hi if hi_open else v <= hi))
        if not ok:
            want = ("an integer" if integer else "a finite number") + \
                (f" {'>' if lo_open else '>='} {lo}" if lo is not None else "") + \
                (f" and {'<' if hi_open else '<='} {hi}" if hi is not None else "")
            raise ValueError(f"TrainConfig.{name} must be {want}, got {v!r}")


def check_device(device: str, what: str = "device") -> str:
    """``device`` if it is cpu, cuda, cuda:N or auto, else ``ValueError`` naming it."""
    import re

    if not isinstance(device, str) or not re.fullmatch(r"cpu|auto|cuda(:\d+)?", device):
        raise ValueError(f"{what} {device!r} is not one of cpu, cuda, cuda:N, auto")
    return device


def jsonable(cfg: TrainConfig) -> dict:
    """A run configuration (nested ones included) as plain JSON values: what ``config.json``
    and a checkpoint's ``config`` hold (tuples become lists, anything else not JSON its
    ``str``)."""
    return json.loads(json.dumps(asdict(cfg), default=str))
