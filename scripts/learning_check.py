"""A small learning check of the IPPO methods: train each method for a fixed budget from
a few seeds, then evaluate it on held-out episodes beside random and greedy (the same
episodes). One JSON line per (method, seed) is appended to ``--out``.

    python scripts/learning_check.py --methods gat,dgn --seeds 0,1 --iterations 20 \
        --out learning.jsonl
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

from garl_warp.training.config import TrainConfig
from garl_warp.training.evaluation import evaluate_checkpoint
from garl_warp.training.ippo import Trainer


def check(method: str, seed: int, a: argparse.Namespace) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cfg = TrainConfig(method=method, map=a.map, num_worlds=a.worlds, iterations=a.iterations,
                          hidden=a.hidden, seed=seed, device="cpu", run_dir=tmp,
                          checkpoint_every=a.iterations, max_minutes=None)
        t0 = time.perf_counter()
        tr = Trainer(cfg)
        hist = tr.train(progress=False)
        train_s = time.perf_counter() - t0
        res = evaluate_checkpoint(str(tr.run_dir), episodes=a.episodes, device="cpu", swaps=False)
    pol = res["policies"]
    lam = {k: v["efficiency"]["mean"] for k, v in pol.items()}
    return {"method": method, "seed": seed, "map": a.map, "worlds": a.worlds,
            "iterations": len(hist), "hidden": a.hidden,
            "world_steps": len(hist) * a.worlds * tr.env.cfg.episode_slots,
            "train_s": train_s, "train_lambda_first": hist[0]["efficiency"],
            "train_lambda_last": hist[-1]["efficiency"], "eval_episodes": res["episodes"],
            "eval_lambda": lam[method], "eval_lambda_ci95": pol[method]["efficiency"]["ci95"],
            "random_lambda": lam["random"], "greedy_lambda": lam["greedy"],
            "normalised_score": res["normalised_score"][method]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--methods", required=True, help="comma-separated method names")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--map", default="kaist-like")
    ap.add_argument("--worlds", type=int, default=16)
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--hidden", type=int, default=32)
    ap.add_argument("--episodes", type=int, default=32, help="held-out evaluation episodes")
    ap.add_argument("--out", required=True, help="JSON-lines file to append to")
    a = ap.parse_args()
    for method in a.methods.split(","):
        for seed in (int(s) for s in a.seeds.split(",")):
            row = check(method, seed, a)
            with open(a.out, "a") as f:
                f.write(json.dumps(row) + "\n")
            print(f"{method:<13} seed {seed}: train λ {row['train_lambda_first']:.3f} -> "
                  f"{row['train_lambda_last']:.3f}; held-out λ {row['eval_lambda']:.3f} "
                  f"± {row['eval_lambda_ci95']:.3f} (random {row['random_lambda']:.3f}, greedy "
                  f"{row['greedy_lambda']:.3f}, score {row['normalised_score']:.2f}); "
                  f"{row['train_s']:.0f} s", flush=True)


if __name__ == "__main__":
    main()
