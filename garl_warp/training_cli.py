"""``garl-warp train`` (tyro over :class:`TrainConfig`) and ``garl-warp eval``."""

from __future__ import annotations

import sys

from garl_warp.training.evaluation import ACTING_FIELDS, EVAL_EPISODES, EVAL_WORLDS


def _population_seeds(argv: list[str]) -> tuple[tuple[int, ...] | None, list[str]]:
    """``--seeds 0,1,2`` (or ``--seeds=0,1,2``) out of ``argv``: the seeds and the rest."""
    rest, seeds = [], None
    it = iter(argv)
    for a in it:
        if a == "--seeds" or a.startswith("--seeds="):
            text = a.split("=", 1)[1] if "=" in a else next(it, "")
            try:
                seeds = tuple(int(x) for x in text.split(",") if x.strip())
            except ValueError:
                raise ValueError(f"--seeds {text!r}: comma-separated integers, e.g. 0,1,2") \
                    from None
        else:
            rest.append(a)
    return seeds, rest


def _train_population(cfg, seeds: tuple[int, ...], explicit: set[str]) -> int:
    """``garl-warp train --seeds ...`` (or ``--resume`` of a population folder)."""
    from garl_warp.training import run
    from garl_warp.training.population import PopulationTrainer

    trainer = PopulationTrainer(cfg, seeds, explicit)
    print(f"population folder: {trainer.pop_dir} ({len(trainer.seeds)} runs, seeds "
          f"{','.join(map(str, trainer.seeds))})")
    trainer.train()
    for d, hist in zip(trainer.run_dirs, trainer.histories, strict=True):
        if hist:
            print(f"{d.name}: iteration {hist[-1]['iteration']} λ={hist[-1]['efficiency']:.4f}")
    if trainer.interrupted is not None:
        print(f"stopped after iteration {trainer.iteration}, checkpoints saved; continue with: "
              f"garl-warp train --resume {trainer.pop_dir}")
        return run.exit_code(trainer.interrupted)
    trainer.evaluate_kept()
    return 0


def train_main(argv: list[str]) -> int:
    """``garl-warp train``; returns the exit status (130 / 143 after SIGINT / SIGTERM)."""
    import shlex

    from garl_warp.console import announce_map, flag_names
    from garl_warp.metrics import PAPER_METRICS, TABLE_METRICS
    from garl_warp.training import make_trainer, run

    seeds, argv = _population_seeds(argv)
    cfg = parse_train_args(argv)
    if not cfg.resume:
        announce_map(cfg.map)
    from pathlib import Path

    from garl_warp.training.population import POPULATION_FILE
    try:
        if seeds is not None or (cfg.resume and (Path(cfg.resume) / POPULATION_FILE).is_file()):
            return _train_population(cfg, seeds or (), run.explicit_fields(argv))
        trainer = make_trainer(cfg, explicit=run.explicit_fields(argv))
    except ValueError as e:
        raise ValueError(flag_names(str(e))) from None
    print(f"run folder: {trainer.run_dir}")
    if trainer.iteration:
        print(f"resuming after iteration {trainer.iteration} of {trainer.cfg.iterations}")
    hist = trainer.train()
    if hist:
        last = hist[-1]
        paper = " ".join(f"{m.symbol}={last[m.key]:.4f}" for m in PAPER_METRICS)
        eq6 = " ".join(f"{m.symbol}={last[m.key]:.4f}" for m in TABLE_METRICS if not m.paper)
        print(f"iteration {last['iteration']}: {paper} (eq. 6: {eq6}) "
              f"world-steps/s={last['world_steps_per_s']:.4g}")
    print(f"checkpoint: {trainer.run_dir / 'checkpoint.pt'}")
    if trainer.interrupted is not None:
        import signal

        name = signal.Signals(trainer.interrupted).name
        print(f"{name}: stopped after iteration {trainer.iteration}, checkpoint saved; continue "
              f"with: garl-warp train --resume {shlex.quote(str(trainer.run_dir))}")
        return run.exit_code(trainer.interrupted)
    trainer.evaluate_kept()
    return 0


SEEDS_HELP = """
population (parsed before the options above):
  --seeds S,S,...  train one run per seed together in one process (a population; every
                   IPPO method but ae-comm): each run learns what it would alone, in its
                   own folder under one population folder; --seed is then ignored, and
                   --resume of the population folder continues every run.
"""


def parse_train_args(argv: list[str]):
    """The ``TrainConfig`` of a ``garl-warp train`` command line (tyro); a parse error is a
    one-line ``ValueError`` naming the flag instead of tyro's box (``--help`` prints as
    tyro does)."""
    import contextlib
    import io

    import tyro

    from garl_warp.console import tyro_error_line
    from garl_warp.training.config import TrainConfig

    err, out = io.StringIO(), io.StringIO()
    helping = bool({"-h", "--help"} & set(argv))
    _unindent_field_docs()  # before tyro reads (and caches) any docstring
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(
                out if helping else sys.stdout):
            return tyro.cli(TrainConfig, args=argv, prog="garl-warp train")
    except SystemExit as e:
        if e.code in (0, None):
            print(help_text(out.getvalue()) + SEEDS_HELP, end="")
            raise
        raise ValueError(f"{tyro_error_line(err.getvalue())} (see garl-warp train --help)"
                         ) from None


def _unindent_field_docs() -> None:
    """Make tyro reflow our field docstrings into paragraphs in ``--help``.

    tyro joins a docstring's lines only where the next one starts with a letter; before
    Python 3.13 an attribute docstring keeps its source indentation, so each of our wrapped
    lines began with spaces and became a line of its own, wrapped again at the terminal's
    width. The indentation is cleaned first (``inspect.cleandoc``, what Python 3.13 does when
    compiling) and a paragraph's lines joined. It changes help texts only; a tyro without
    this helper keeps its own behaviour."""
    import inspect

    try:
        from tyro import _strings
    except ImportError:  # pragma: no cover - another tyro layout: leave it as it is
        return
    join = getattr(_strings, "remove_single_line_breaks", None)
    if join is None or getattr(join, "unindents", False):
        return

    def unindented(text: str) -> str:
        # Lines of a paragraph joined (tyro would keep a break before one starting with a
        # digit or a bracket); blank lines and "- " items stay breaks.
        lines = inspect.cleandoc(text).split("\n")
        out = lines[:1]
        for line in lines[1:]:
            if line and out[-1] and not line.startswith(("- ", "* ")):
                out[-1] += " " + line
            else:
                out.append(line)
        return join("\n".join(out))

    unindented.unindents = True
    _strings.remove_single_line_breaks = unindented


def help_text(text: str) -> str:
    """tyro's help of ``TrainConfig`` as it reads best: the docstrings' reST backticks
    dropped, and no "(default: None)" after a field whose text says what None means."""
    import re

    text = re.sub(r"(:\w+:)?`+([^`]+?)`+", r"\2", text)
    return re.sub(r"\s*\(default:\s+None\)", "", text)


def evaluate(checkpoint: str, episodes: int = EVAL_EPISODES, worlds: int | None = None,
             device: str = "auto", seed: int | None = None, deterministic: bool = False,
             baselines: bool = True, swaps: bool = True, render: str | None = None,
             map_name: str | None = None, env_overrides: dict | None = None,
             acting: dict | None = None) -> dict:
    """The evaluation protocol for a checkpoint (``training.evaluation``): ``episodes``
    held-out episodes of the learned policy, random, greedy and the UGV/UAV swaps, on the
    training map or on ``map_name`` (a campus the policy was not trained on), with the
    training world's fields or ``env_overrides`` (EnvConfig fields), and the run's acting
    fields or ``acting`` (``training.evaluation.ACTING_FIELDS``)."""
    import torch

    from garl_warp.io import IMAGE_SUFFIXES, check_output_path
    from garl_warp.training.config import check_device
    from garl_warp.training.evaluation import EVAL_SEED, evaluate_checkpoint

    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"--episodes must be an integer >= 1, got {episodes!r}")
    if worlds is not None and (not isinstance(worlds, int) or worlds < 1):
        raise ValueError(f"--worlds must be an integer >= 1, got {worlds!r}")
    if check_device(device, "--device") == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {device!r}: CUDA is not available on this machine")
    if render:
        check_output_path(render, "--render", IMAGE_SUFFIXES)
    if map_name is not None:
        from garl_warp.console import announce_map, check_maps

        check_maps([map_name], "--map")
        announce_map(map_name)
    seed = EVAL_SEED if seed is None else seed
    out = evaluate_checkpoint(checkpoint, episodes, worlds, device, seed, deterministic,
                              baselines, swaps, map_name=map_name, env_overrides=env_overrides,
                              acting=acting)
    if render:
        from garl_warp.render import plot_rollout
        from garl_warp.rollout import rollout
        from garl_warp.training.checkpoint import load_checkpoint
        from garl_warp.training.evaluation import checkpoint_policy, eval_env, transfer_target

        state = load_checkpoint(checkpoint, device)
        c = state["config"]
        the_map, env_cfg, target = transfer_target(c["map"], c["env"], map_name, env_overrides)
        env, _ = eval_env(the_map, env_cfg, 1, 1, device, seed)
        make, tc = checkpoint_policy(checkpoint, env, deterministic, target, acting, state)
        traj = rollout(env, make(env), record_world=0)
        plot_rollout(env.map, traj, render, tc.method)
    return out


def eval_main(argv: list[str]) -> None:
    from garl_warp.console import DefaultsFormatter, OneLineParser
    from garl_warp.io import check_output_path, write_json
    from garl_warp.training.evaluation import EVAL_SEED, format_table

    ap = OneLineParser(prog="garl-warp eval", description="evaluate a checkpoint on "
                       "held-out episodes, with random and greedy on the same ones",
                       formatter_class=DefaultsFormatter)
    ap.add_argument("checkpoint", help="a run folder (its checkpoint.pt), or a .pt file "
                    "such as the run's best.pt")
    ap.add_argument("--episodes", type=int, default=EVAL_EPISODES, help="held-out episodes")
    ap.add_argument("--worlds", type=int, help="worlds stepped together (default: "
                    f"min(episodes, {EVAL_WORLDS}))")
    ap.add_argument("--device", default="auto", help="cpu | cuda | cuda:N | auto")
    ap.add_argument("--seed", type=int, default=EVAL_SEED,
                    help=f"env seed of the held-out episodes (default {EVAL_SEED})")
    ap.add_argument("--deterministic", action="store_true",
                    help="the most likely actions instead of sampled ones")
    ap.add_argument("--no-baselines", action="store_true", help="skip random and greedy")
    ap.add_argument("--no-swaps", action="store_true",
                    help="skip learned UGV x greedy UAV and greedy UGV x learned UAV")
    ap.add_argument("--json", help="write the results to this file")
    ap.add_argument("--render", help="write one episode's trajectories to this image "
                                     "(.png, .pdf, .svg, .jpg)")
    ap.add_argument("--map", help="evaluate on this map (built-in name, real campus, file or "
                                  "folder) instead of the training one: a policy on a campus "
                                  "it was not trained on (default: the training map)")
    ap.add_argument("--env", action="append", metavar="FIELD=VALUE",
                    help="a world (EnvConfig) field instead of the training run's "
                         "(repeatable), e.g. num_ugvs=8")
    ap.add_argument("--set", action="append", metavar="FIELD=VALUE",
                    help="a training field that changes how the policy acts but none of its "
                         "weights, instead of the run's (repeatable): " + ", ".join(ACTING_FIELDS))
    a = ap.parse_args(argv)
    if a.json:
        check_output_path(a.json, "--json", (".json",))
    from garl_warp.bench.learn_bench import parse_overrides

    out = evaluate(a.checkpoint, a.episodes, a.worlds, a.device, a.seed, a.deterministic,
                   not a.no_baselines, not a.no_swaps, a.render, map_name=a.map,
                   env_overrides=parse_overrides(a.env, env=True),
                   acting=parse_overrides(a.set))
    mode = "deterministic" if a.deterministic else "stochastic"
    trained = f" ({out['transfer']}; trained on {out['trained_map']})" if "transfer" in out \
        else ""
    print(f"{out['method']} on {out['map']}{trained}: {out['episodes']} held-out episodes "
          f"(env seed {out['seed']}), {mode} policy; mean ± 95 % interval")
    print(format_table(out))
    if a.json:
        print(f"wrote {write_json(a.json, out)}")
    if a.render:
        print(f"wrote {a.render}")
