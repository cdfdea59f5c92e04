"""What a checkpoint's agents do, beside random, greedy and the UGV/UAV swaps, on the
held-out episodes of the evaluation protocol: how often the UGVs release, how long they
drive, how many slots the UAVs fly, how far they move and how often they hover.

lambda is data per energy over the episode (times fairness and cooperation), so a policy
can collect more than greedy and still score lower by flying more; these counts say
where the energy went. ``python -m garl_warp.bench.behaviour CKPT [--episodes N]
[--json OUT]`` prints one row per policy.
"""

from __future__ import annotations

import argparse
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
    ``flying_slots_per_uav``, ``move_m`` (mean commanded move of a flying UAV, m) and
    ``hover_fraction`` (flying slots with a move under :data:`HOVER_M`).
    """
    torch.manual_seed(sample_seed)
    obs, info = env.reset(episode=0), None
    policy = make(env)
    W, U, N, T = env.num_worlds, env.num_ugvs, env.num_uavs, env.cfg.episode_slots
    releases = drives = flying = hovers = 0
    metres = 0.0
    metrics: dict[str, list[np.ndarray]] = {k: [] for k in BEHAVIOUR_METRICS}
    for _ in range(episodes_per_world * T):
        a = policy(obs, info)
        # The env's masks are views it rewrites in step(): read them first.
        can_release = (info or env.info)["ugv_can_release"].clone()
        out = env.state["uav_released"].bool().clone()
        stop = obs["ugv_stop"].clone()
        move = a["uav_move"].float().norm(dim=-1) * env.cfg.uav_max_travel
        obs, _, term, _, info = env.step(a)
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
               hover_fraction=hovers / max(flying, 1))
    return res


def behaviour_table(checkpoint: str, episodes: int = EVAL_EPISODES, device: str = "cpu") -> dict:
    """:func:`behaviour` of a checkpoint's policy, random, greedy and both swaps."""
    from garl_warp.policies.heuristics import GreedyPolicy, RandomPolicy
    from garl_warp.training.checkpoint import load_checkpoint
    from garl_warp.training.evaluation import EVAL_SEED, checkpoint_policy, eval_env, mixed_policy

    c = load_checkpoint(checkpoint, device)["config"]
    env, per_world = eval_env(c["map"], c["env"], episodes, None, device, EVAL_SEED)
    learned, tc = checkpoint_policy(checkpoint, env)
    makers = {tc.method: learned, "random": RandomPolicy, "greedy": GreedyPolicy,
              f"{tc.method}_ugv+greedy_uav": lambda e: mixed_policy(learned(e), GreedyPolicy(e)),
              f"greedy_ugv+{tc.method}_uav": lambda e: mixed_policy(GreedyPolicy(e), learned(e))}
    rows = {name: behaviour(env, make, per_world) for name, make in makers.items()}
    return {"checkpoint": str(checkpoint), "map": c["map"], "episodes": per_world * env.num_worlds,
            "policies": rows}


def format_behaviour(result: dict) -> str:
    cols = (*((k, BY_KEY[k].symbol, ".3f") for k in BEHAVIOUR_METRICS),
            ("releases_per_ugv", "releases/UGV", ".2f"),
            ("drive_slots_per_ugv", "drive slots/UGV", ".1f"),
            ("flying_slots_per_uav", "flying slots/UAV", ".1f"), ("move_m", "move m", ".1f"),
            ("hover_fraction", "hover", ".2f"))
    lines = ["| policy | " + " | ".join(c for _, c, _ in cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for name, r in result["policies"].items():
        lines.append(f"| {name} | " + " | ".join(format(r[k], f) for k, _, f in cols) + " |")
    lines.append(f"\n{result['episodes']} held-out episodes on {result['map']}.")
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--episodes", type=int, default=EVAL_EPISODES)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json")
    a = ap.parse_args()
    result = behaviour_table(a.checkpoint, a.episodes, a.device)
    print(format_behaviour(result))
    if a.json:
        print(f"wrote {write_json(a.json, result)}")
