"""``garl-warp train`` (tyro over :class:`TrainConfig`) and ``garl-warp eval``."""

from __future__ import annotations

import argparse


def train_main(argv: list[str]) -> int:
    """``garl-warp train``; returns the exit status (130 / 143 after SIGINT / SIGTERM)."""
    import shlex

    import tyro

    from garl_warp.cli import announce_map
    from garl_warp.training import run
    from garl_warp.training.config import TrainConfig
    from garl_warp.training.ippo import Trainer

    cfg = tyro.cli(TrainConfig, args=argv, prog="garl-warp train")
    if not cfg.resume:
        announce_map(cfg.map)
    trainer = Trainer(cfg, explicit=run.explicit_fields(argv))
    print(f"run folder: {trainer.run_dir}")
    if trainer.iteration:
        print(f"resuming after iteration {trainer.iteration} of {trainer.cfg.iterations}")
    hist = trainer.train()
    if hist:
        last = hist[-1]
        print(f"iteration {last['iteration']}: λ={last['efficiency']:.4f} "
              f"ψ={last['collection_ratio']:.4f} ξ={last['fairness']:.4f} "
              f"ζ={last['cooperation']:.4f} β={last['energy_ratio']:.4f} "
              f"world-steps/s={last['world_steps_per_s']:.4g}")
    print(f"checkpoint: {trainer.run_dir / 'checkpoint.pt'}")
    if trainer.interrupted is not None:
        import signal

        name = signal.Signals(trainer.interrupted).name
        print(f"{name}: stopped after iteration {trainer.iteration}, checkpoint saved; continue "
              f"with: garl-warp train --resume {shlex.quote(str(trainer.run_dir))}")
        return run.exit_code(trainer.interrupted)
    return 0


def evaluate(checkpoint: str, worlds: int = 64, device: str = "auto", seed: int = 1,
             deterministic: bool = False, render: str | None = None,
             progress: bool = False) -> dict:
    """Run a trained policy for one episode in ``worlds`` worlds; metrics per world."""
    import torch

    from garl_warp.env import make_env
    from garl_warp.io import IMAGE_SUFFIXES, check_output_path
    from garl_warp.rollout import rollout
    from garl_warp.training.checkpoint import load_checkpoint
    from garl_warp.training.config import TrainConfig, check_device
    from garl_warp.training.ippo import make_policies

    if not isinstance(worlds, int) or worlds < 1:
        raise ValueError(f"--worlds must be an integer >= 1, got {worlds!r}")
    if check_device(device, "--device") == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {device!r}: CUDA is not available on this machine")
    if render:
        check_output_path(render, "--render", IMAGE_SUFFIXES)
    state = load_checkpoint(checkpoint, device)
    c = state["config"]
    env_cfg = c["env"]
    env = make_env(c["map"], num_worlds=worlds, device=device, seed=seed, validate=False,
                   **env_cfg)
    tc = TrainConfig(**{k: v for k, v in c.items() if k in TrainConfig.__dataclass_fields__
                        and k != "env"})
    ugv, uav = make_policies(env, tc)
    ugv.load_state_dict(state["ugv"])
    uav.load_state_dict(state["uav"])
    W, N = env.num_worlds, env.num_uavs

    @torch.no_grad()
    def policy(obs, info):
        can = (info or env.info)["ugv_can_release"]
        a, _, _ = ugv.act(obs, can, deterministic)
        move, _, _ = uav.act(obs["uav_crop"].flatten(0, 1), obs["uav_vec"].flatten(0, 1),
                             deterministic)
        return {"ugv_release": a["release"], "ugv_target": a["target"],
                "uav_move": move.view(W, N, 2)}

    out = rollout(env, policy, episodes=1, record_world=0 if render else None,
                  progress=progress)
    out["method"], out["map"] = tc.method, env.map.name
    if render:
        from garl_warp.render import plot_rollout

        plot_rollout(env.map, out, render, tc.method)
    return out


def eval_main(argv: list[str]) -> None:
    from garl_warp.rollout import metric_table

    ap = argparse.ArgumentParser(prog="garl-warp eval", description="evaluate a checkpoint: one "
                                 "episode in every world, metrics as mean ± std over the worlds",
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("checkpoint", help="a run folder or its checkpoint.pt")
    ap.add_argument("--worlds", type=int, default=64, help="worlds evaluated together")
    ap.add_argument("--device", default="auto", help="cpu | cuda | cuda:N | auto")
    ap.add_argument("--seed", type=int, default=1,
                    help="env seed (the d0 draws; training used the run's own seed)")
    ap.add_argument("--deterministic", action="store_true",
                    help="take the most likely action instead of sampling")
    ap.add_argument("--render", help="write world 0's trajectories to this image "
                                     "(.png, .pdf, .svg, .jpg)")
    a = ap.parse_args(argv)
    out = evaluate(a.checkpoint, a.worlds, a.device, a.seed, a.deterministic, a.render,
                   progress=True)
    print(f"{out['method']} on {out['map']}: {a.worlds} worlds")
    print(metric_table(out["metrics"]))
    if a.render:
        print(f"wrote {a.render}")
