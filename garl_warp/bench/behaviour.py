"""What a checkpoint's agents do, beside random, greedy and the UGV/UAV swaps, on the
held-out episodes of the evaluation protocol: how often the UGVs release, how long they
drive, how many slots the UAVs fly, how far they move and how often they hover, and
what a release earns its UGV (a UGV is paid only for releases: the release cost when it
decides one, the shaped reward when its UAVs are back).

lambda is data per energy over the episode (times fairness and cooperation), so a policy
can collect more than greedy and still score lower by flying more; these counts say
where the energy went. ``python -m garl_warp.bench.behaviour CKPT [--episodes N]
[--json OUT] [--map MAP]`` prints one row per policy (``--map``: on another campus than
the training one); ``--map MAP`` without a checkpoint prints the heuristics and their
crossings (random and greedy UGVs with random and greedy UAVs), the reward a release earns
under UAVs and stop choices of each quality.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

import numpy as np
import torch

from garl_warp.training.evaluation import EVAL_EPISODES

from ..env.base import BatchedEnvBase
from ..io import write_json
from ..metrics import BY_KEY

HOVER_M = 5.0
"""A UAV move shorter than this (m) counts as a hover."""
BEHAVIOUR_METRICS = ("efficiency", "collection_ratio", "energy_ratio")
"""The episode metrics shown beside the counts: λ and the two it trades off, ψ and β."""


@torch.no_grad()
def behaviour(env: BatchedEnvBase, make: Callable, episodes_per_world: int,
              sample_seed: int = 0) -> dict[str, float]:
    """Per-episode means of ``make(env)``'s behaviour from a fresh reset to episode 0.

    Returns ``efficiency``, ``collection_ratio``, ``energy_ratio`` (the episode metrics),
    ``releases_per_ugv``, ``drive_slots_per_ugv`` (slots in which a UGV changed stop),
    ``flying_slots_per_uav``, ``move_m`` (mean commanded move of a flying UAV, m),
    ``hover_fraction`` (flying slots with a move under :data:`HOVER_M`) and
    ``ugv_reward_per_release`` (all UGV reward over the releases: a UGV earns nothing in a
    slot without a release decided or ended, so this is what a release nets it after its
    cost; NaN without releases).
    """
    torch.manual_seed(sample_seed)
    obs, info = env.reset(episode=0), None
    policy = make(env)
    W, U, N, T = env.num_worlds, env.num_ugvs, env.num_uavs, env.cfg.episode_slots
    releases = drives = flying = hovers = 0
    metres = ugv_reward = 0.0
    metrics: dict[str, list[np.ndarray]] = {k: [] for k in BEHAVIOUR_METRICS}
    for _ in range(episodes_per_world * T):
        a = policy(obs, info)
        # The env's masks are views it rewrites in step(): read them first.
        can_release = (info or env.info)["ugv_can_release"].clone()
        out = env.state["uav_released"].bool().clone()
        stop = obs["ugv_stop"].clone()
        move = a["uav_move"].float().norm(dim=-1) * env.cfg.uav_max_travel
        obs, rew, term, _, info = env.step(a)
        ugv_reward += float(rew["ugv"].sum())
        releases += int((a["ugv_release"].bool() & can_release & info["ugv_acted"]).sum())
        drives += int((obs["ugv_stop"] != stop)[~info["done"]].sum())
        flying += int(out.sum())
        hovers += int((move[out] < HOVER_M).sum())
        metres += float(move[out].sum())
        if bool(term.any()):
            for k in metrics:
                metrics[k].append(info["episode"][k][term].float().cpu().numpy())
    episodes = episodes_per_world * W
    res = {k: float(np.concatenate(v).mean()) for k, v in metrics.items()}
    res.update(releases_per_ugv=releases / (episodes * U), drive_slots_per_ugv=drives / (episodes * U),
               flying_slots_per_uav=flying / (episodes * N), move_m=metres / max(flying, 1),
               hover_fraction=hovers / max(flying, 1),
               ugv_reward_per_release=ugv_reward / releases if releases else float("nan"))
    return res


def behaviour_table(checkpoint: str, episodes: int = EVAL_EPISODES, device: str = "cpu",
                    map_name: str | None = None, acting: dict | None = None) -> dict:
    """:func:`behaviour` of a checkpoint's policy, random, greedy and both swaps, on its
    training map or on ``map_name`` (a transferred policy: which of its agent types keeps
    what it learned); ``acting`` as for ``garl-warp eval --set``."""
    from garl_warp.policies.heuristics import GreedyPolicy, RandomPolicy
    from garl_warp.training.checkpoint import load_checkpoint
    from garl_warp.training.evaluation import (
        EVAL_SEED,
        checkpoint_policy,
        eval_env,
        mixed_policy,
        transfer_target,
    )

    c = load_checkpoint(checkpoint, device)["config"]
    the_map, env_cfg, target = transfer_target(c["map"], c["env"], map_name, None)
    env, per_world = eval_env(the_map, env_cfg, episodes, None, device, EVAL_SEED)
    learned, tc = checkpoint_policy(checkpoint, env, target=target, acting=acting)
    makers = {tc.method: learned, "random": RandomPolicy, "greedy": GreedyPolicy,
              f"{tc.method}_ugv+greedy_uav": lambda e: mixed_policy(learned(e), GreedyPolicy(e)),
              f"greedy_ugv+{tc.method}_uav": lambda e: mixed_policy(GreedyPolicy(e), learned(e))}
    rows = {name: behaviour(env, make, per_world) for name, make in makers.items()}
    out = {"checkpoint": str(checkpoint), "map": env.map.name, "trained_map": c["map"],
           "episodes": per_world * env.num_worlds, "policies": rows}
    if acting:
        out["acting"] = dict(acting)
    if target is not None:
        out["transfer"] = target
    return out


def heuristics_table(map_name: str, episodes: int = EVAL_EPISODES, device: str = "cpu",
                     env_cfg: dict | None = None) -> dict:
    """:func:`behaviour` of random, greedy and their crossings on ``map_name``'s held-out
    episodes: what a release nets a UGV under UAVs and stop choices of each quality."""
    from garl_warp.policies.heuristics import GreedyPolicy, RandomPolicy
    from garl_warp.training.evaluation import EVAL_SEED, eval_env, mixed_policy

    env, per_world = eval_env(map_name, env_cfg or {}, episodes, None, device, EVAL_SEED)
    makers = {"random": RandomPolicy, "greedy": GreedyPolicy,
              "greedy_ugv+random_uav": lambda e: mixed_policy(GreedyPolicy(e), RandomPolicy(e)),
              "random_ugv+greedy_uav": lambda e: mixed_policy(RandomPolicy(e), GreedyPolicy(e))}
    rows = {name: behaviour(env, make, per_world) for name, make in makers.items()}
    return {"checkpoint": None, "map": map_name, "episodes": per_world * env.num_worlds,
            "env": {k: v for k, v in vars(env.cfg).items() if k.endswith("_cost")},
            "policies": rows}


def format_behaviour(result: dict) -> str:
    cols = (*((k, BY_KEY[k].symbol, ".3f") for k in BEHAVIOUR_METRICS),
            ("releases_per_ugv", "releases/UGV", ".2f"),
            ("drive_slots_per_ugv", "drive slots/UGV", ".1f"),
            ("flying_slots_per_uav", "flying slots/UAV", ".1f"), ("move_m", "move m", ".1f"),
            ("hover_fraction", "hover", ".2f"),
            ("ugv_reward_per_release", "UGV reward/release", ".2f"))
    lines = ["| policy | " + " | ".join(c for _, c, _ in cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for name, r in result["policies"].items():
        # "-" for a value that is NaN (no release) or missing (a result written before
        # its column existed).
        cells = ("-" if r.get(k) is None or math.isnan(r[k]) else format(r[k], f)
                 for k, _, f in cols)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    trained = result.get("trained_map")
    on = (f" (trained on {trained})" if trained and result.get("transfer") else "")
    lines.append(f"\n{result['episodes']} held-out episodes on {result['map']}{on}.")
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint", nargs="?", help="a run's checkpoint (or --map alone)")
    ap.add_argument("--map", help="with a checkpoint: evaluate it on this map instead of its "
                    "training one; alone: the heuristics and their crossings here")
    ap.add_argument("--episodes", type=int, default=EVAL_EPISODES)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json")
    ap.add_argument("--set", action="append", metavar="FIELD=VALUE",
                    help="an acting field instead of the run's, as for garl-warp eval --set")
    a = ap.parse_args()
    if a.checkpoint is None and a.map is None:
        ap.error("give a checkpoint, --map MAP, or both")
    from garl_warp.bench.learn_bench import parse_overrides

    result = (behaviour_table(a.checkpoint, a.episodes, a.device, a.map, parse_overrides(a.set))
              if a.checkpoint
              else heuristics_table(a.map, a.episodes, a.device))
    print(format_behaviour(result))
    if a.json:
        print(f"wrote {write_json(a.json, result)}")
