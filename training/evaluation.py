"""The evaluation protocol (SPEC §5): held-out env seeds, the stochastic policy, >= 50
episodes, 95 % intervals; random, greedy and the UGV/UAV swaps on the same episodes.

Every policy is run on a fresh reset of one env (same seed, same world indices, episode
numbers from 0), so all of them meet the same d0 draws. Training runs use the env seed
of their run (small integers); :data:`EVAL_SEED` is far from those.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import torch

from garl_warp.env import make_env
from garl_warp.env.base import BatchedEnvBase
from garl_warp.metrics import EPISODE_KEYS, PAPER_METRICS
from garl_warp.models.registry import get_method
from garl_warp.policies.heuristics import GreedyPolicy, RandomPolicy
from garl_warp.rollout import rollout

from .checkpoint import load_checkpoint, load_weights, weights_fit
from .config import TrainConfig

EVAL_SEED = 1_000_000
"""Env seed of the held-out evaluation episodes."""
EVAL_EPISODES = 50
"""Held-out episodes per policy when none is asked for (SPEC §5: at least 50)."""
EVAL_WORLDS = 64
"""Most worlds stepped together for the held-out episodes when none is asked for."""

Policy = Callable[[dict, dict | None], dict]


def interval(x) -> tuple[float, float]:
    """Mean and the half-width of its 95 % t-interval (0 for fewer than two values)."""
    from scipy.stats import t as student_t

    x = np.asarray(x, dtype=np.float64)
    if x.size == 0:
        return math.nan, math.nan
    if x.size < 2:
        return float(x.mean()), 0.0
    half = student_t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
    return float(x.mean()), float(half)


def summarise(metrics: dict[str, np.ndarray]) -> dict:
    """{key: {"mean", "ci95", "n"}} over the episodes of one policy."""
    out = {}
    for k in EPISODE_KEYS:
        v = metrics.get(k)
        if v is None:
            continue
        m, h = interval(v)
        out[k] = {"mean": m, "ci95": h, "n": int(len(v))}
    return out


def normalised_score(lam: float, lam_random: float, lam_greedy: float) -> float:
    """(lambda - lambda_random) / (lambda_greedy - lambda_random): 0 = random, 1 = greedy;
    NaN where greedy and random tie (too short an episode for any flight to end, say)."""
    if lam_greedy == lam_random:
        return math.nan
    return (lam - lam_random) / (lam_greedy - lam_random)


def train_config_of(state: dict) -> TrainConfig:
    """The TrainConfig a checkpoint was trained with (world fields left at the defaults:
    they travel separately as ``state["config"]["env"]``)."""
    c = state["config"]
    known = {f.name for f in fields(TrainConfig)}
    return TrainConfig(**{k: v for k, v in c.items() if k in known and k != "env"})


def learned_policy(ugv, uav, env: BatchedEnvBase, deterministic: bool = False) -> Policy:
    """The trained UGV and UAV policies as one ``policy(obs, info)``. The UGV policy's
    recurrent state (if any) starts afresh on the first call and in every world whose
    episode ended (``info["done"]``)."""
    W, N = env.num_worlds, env.num_uavs
    state = ugv.initial_state(W, env.num_ugvs)

    @torch.no_grad()
    def policy(obs: dict, info: dict | None) -> dict:
        nonlocal state
        if info is None:
            state = ugv.initial_state(W, env.num_ugvs)
        else:
            state = ugv.reset_state(state, info["done"])
        masks = info or env.info
        a, _, _, state = ugv.act(obs, masks["ugv_can_release"], state, deterministic,
                                 masks["ugv_target_mask"])
        move, _, _ = uav.act(obs["uav_crop"].flatten(0, 1), obs["uav_vec"].flatten(0, 1),
                             deterministic)
        return {"ugv_release": a["release"], "ugv_target": a["target"],
                "uav_move": move.float().view(W, N, 2)}

    return policy


def mixed_policy(ugv_from: Policy, uav_from: Policy) -> Policy:
    """UGV actions of one policy, UAV moves of another (both are called every slot, so
    stateful ones such as the greedy heuristic keep their state)."""

    def policy(obs: dict, info: dict | None) -> dict:
        a, b = ugv_from(obs, info), uav_from(obs, info)
        return {"ugv_release": a["ugv_release"], "ugv_target": a["ugv_target"],
                "uav_move": b["uav_move"]}

    return policy


def run_policy(env: BatchedEnvBase, make: Callable[[BatchedEnvBase], Policy], episodes_per_world: int,
               sample_seed: int, progress: bool = False, desc: str = "rollout"
               ) -> dict[str, np.ndarray]:
    """Per-episode metrics of ``make(env)`` from a fresh reset to episode 0; ``progress``
    shows a bar of the slots (labelled ``desc``) on a terminal."""
    torch.manual_seed(sample_seed)
    env.reset(episode=0)
    return rollout(env, make(env), episodes=episodes_per_world, progress=progress,
                   desc=desc)["metrics"]


def eval_env(map_name: str, env_cfg: dict, episodes: int, worlds: int | None, device: str,
             seed: int) -> tuple[BatchedEnvBase, int]:
    """The env of the held-out episodes and the episodes each of its worlds runs."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    w = min(episodes, worlds or EVAL_WORLDS)
    env = make_env(map_name, num_worlds=w, device=device, seed=seed, validate=False, **env_cfg)
    return env, math.ceil(episodes / w)


def compare(env: BatchedEnvBase, per_world: int, learned: dict[str, Callable],
            sample_seed: int = 0, baselines: bool = True, swaps: bool = True,
            progress: bool = False) -> dict:
    """Run every policy of ``learned`` ({name: make(env) -> policy}) and, with
    ``baselines``, random and greedy, on the same episodes; with ``swaps``, each learned
    policy's UGVs with greedy UAVs and greedy UGVs with its UAVs. Returns
    {name: summary} plus ``normalised_score`` {name: value} when baselines run."""
    makers: dict[str, Callable] = dict(learned)
    if baselines:
        makers["random"] = lambda e: RandomPolicy(e, seed=sample_seed)
        makers["greedy"] = GreedyPolicy
    if swaps:
        for name, make in learned.items():
            makers[f"{name}_ugv+greedy_uav"] = (
                lambda e, m=make: mixed_policy(m(e), GreedyPolicy(e)))
            makers[f"greedy_ugv+{name}_uav"] = (
                lambda e, m=make: mixed_policy(GreedyPolicy(e), m(e)))
    out: dict = {"policies": {}}
    for i, (name, make) in enumerate(makers.items(), 1):
        out["policies"][name] = summarise(run_policy(
            env, make, per_world, sample_seed, progress, f"eval {i}/{len(makers)} {name}"))
    if baselines:
        pol = out["policies"]
        lr, lg = pol["random"]["efficiency"]["mean"], pol["greedy"]["efficiency"]["mean"]
        out["normalised_score"] = {n: normalised_score(p["efficiency"]["mean"], lr, lg)
                                   for n, p in pol.items()}
    out["episodes"] = per_world * env.num_worlds
    return out


ACTING_FIELDS = ("ugv_stay_needs_release", "ugv_targets_need_release")
"""TrainConfig fields that change how a trained policy acts but none of its weights, so an
evaluation may set them (``garl-warp eval --set``): e.g. a policy trained where every stop
lets UAVs take off (the field changes nothing there) evaluated on ``kaist`` with it on."""


def acting_config(tc: TrainConfig, acting: dict | None) -> TrainConfig:
    """``tc`` with the :data:`ACTING_FIELDS` of ``acting`` set; any other field is a
    one-line ``ValueError`` naming ``--set`` (it would need other weights or training)."""
    if not acting:
        return tc
    bad = sorted(set(acting) - set(ACTING_FIELDS))
    if bad:
        raise ValueError(f"--set {bad[0]}: an evaluation can set only fields that leave the "
                         f"weights as trained ({', '.join(ACTING_FIELDS)})")
    out = replace(tc, **acting)
    out.resolved()  # the same checks as a training run's (e.g. no such field for maddpg)
    return out


def load_learned(checkpoint: str, env: BatchedEnvBase, target: str | None = None,
                 acting: dict | None = None, state: dict | None = None):
    """(ugv, uav, TrainConfig) of a checkpoint, built for ``env`` (its map may be another
    than the training one: :func:`~.checkpoint.load_weights`), on its device, in eval
    mode; ``target`` names that world in the error when the weights cannot fit it;
    ``acting`` sets :data:`ACTING_FIELDS` instead of the run's; ``state``: the checkpoint
    already loaded (on ``env``'s device), so it is not read again."""
    from .ippo import make_policies

    if state is None:
        state = load_checkpoint(checkpoint, str(env.device))
    tc = acting_config(train_config_of(state), acting)
    with weights_fit(checkpoint, tc.method, target):
        ugv, uav = make_policies(env, tc)
        load_weights(ugv, state["ugv"])
        load_weights(uav, state["uav"])
    return ugv.eval(), uav.eval(), tc


def checkpoint_policy(checkpoint: str | Path, env: BatchedEnvBase, deterministic: bool = False,
                      target: str | None = None, acting: dict | None = None,
                      state: dict | None = None
                      ) -> tuple[Callable[[BatchedEnvBase], Policy], TrainConfig]:
    """``make(env) -> policy`` of a checkpoint of any method, and its TrainConfig: the
    learned UGV and UAV policies of an IPPO method (:func:`learned_policy`), the registered
    loader's policy of a method with its own learner; ``target``, ``acting`` (IPPO methods
    only) and ``state`` as for :func:`load_learned`."""
    if state is None:
        state = load_checkpoint(checkpoint, str(env.device))
    tc = train_config_of(state)
    method = get_method(tc.method)
    if method.kind == "learner":
        if acting:
            raise ValueError(f"--set {sorted(acting)[0]}: method {tc.method!r} has its own "
                             "learner and policy; only IPPO methods take acting fields")
        loader = method.policy_loader()

        def make(e: BatchedEnvBase) -> Policy:
            with weights_fit(checkpoint, tc.method, target):
                return loader(e, state, deterministic)

        return make, tc
    ugv, uav, tc = load_learned(str(checkpoint), env, target, acting, state)
    return (lambda e: learned_policy(ugv, uav, e, deterministic)), tc


def transfer_target(trained_map: str, trained_env: dict, map_name: str | None,
                    env_overrides: dict | None) -> tuple[str, dict, str | None]:
    """The map and world fields of an evaluation, and how it differs from the training
    world (None when it does not): a checkpoint evaluated on ``map_name`` and/or with
    ``env_overrides`` (EnvConfig fields) instead of its own."""
    from .run import map_source

    env_cfg = {**trained_env, **(env_overrides or {})}
    the_map = trained_map if map_name is None else map_source(map_name)
    changed = [f"{k}={v}" for k, v in sorted((env_overrides or {}).items())
               if trained_env.get(k) != v]
    if the_map == map_source(trained_map) and not changed:
        return the_map, env_cfg, None
    return the_map, env_cfg, f"map {the_map}" + (f" with {', '.join(changed)}" if changed else "")


def evaluate_checkpoint(checkpoint: str, episodes: int = EVAL_EPISODES, worlds: int | None = None,
                        device: str = "cpu", seed: int = EVAL_SEED, deterministic: bool = False,
                        baselines: bool = True, swaps: bool = True, progress: bool = False,
                        map_name: str | None = None, env_overrides: dict | None = None,
                        acting: dict | None = None) -> dict:
    """The protocol for one checkpoint (module docstring). Returns :func:`compare`'s dict
    with ``map``, ``method``, ``seed`` and ``deterministic`` added; ``progress`` shows a
    bar per policy on a terminal.

    ``map_name`` evaluates the policy on another map than the one it was trained on (the
    UGV networks read any stop graph, the UAV CNN any crop), ``env_overrides`` with other
    world fields; ``trained_map`` in the result is the training one. Where the weights
    cannot fit (another number of UGVs for a method whose layers depend on it, another
    crop size), a one-line ``ValueError`` says so. ``acting`` sets :data:`ACTING_FIELDS`
    (recorded as ``acting`` in the result).
    """
    state = load_checkpoint(checkpoint, device)
    c = state["config"]
    the_map, env_cfg, target = transfer_target(c["map"], c["env"], map_name, env_overrides)
    env, per_world = eval_env(the_map, env_cfg, episodes, worlds, device, seed)
    make, tc = checkpoint_policy(checkpoint, env, deterministic, target, acting, state)
    out = compare(env, per_world, {tc.method: make}, baselines=baselines, swaps=swaps,
                  progress=progress)
    out.update({"map": env.map.name, "trained_map": c["map"], "method": tc.method,
                "seed": seed, "deterministic": deterministic, "checkpoint": str(checkpoint)})
    if acting:
        out["acting"] = dict(acting)
    if target is not None:
        out["transfer"] = target
    return out


def format_table(result: dict) -> str:
    """One line per policy: λ ψ ξ ζ β as mean ± 95 % half-width, and the normalised score."""
    names = [(m.key, m.symbol) for m in PAPER_METRICS]
    width = max(len(n) for n in result["policies"]) + 2
    head = f"{'policy':<{width}}" + "".join(f"{s:>17}" for _, s in names) + "     score"
    lines = [head]
    for name, summ in result["policies"].items():
        row = f"{name:<{width}}"
        for k, _ in names:
            row += f"{summ[k]['mean']:>9.4f} ± {summ[k]['ci95']:.4f}"
        score = result.get("normalised_score", {}).get(name)
        row += f"  {score:8.3f}" if score is not None else ""
        lines.append(row)
    return "\n".join(lines)
