"""``garl-warp experiment NAME``: plan, estimate, run and summarise one experiment."""

from __future__ import annotations

import argparse

from .estimate import estimate_seconds
from .plan import build_plan


def _ints(text: str | None, flag: str) -> tuple[int, ...] | None:
    if text is None:
        return None
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ValueError(f"{flag} {text!r}: expected comma-separated integers") from None


def _names(text: str | None) -> tuple[str, ...] | None:
    return None if text is None else tuple(x.strip() for x in text.split(",") if x.strip())


def trainable_methods() -> tuple[str, ...]:
    """The methods ``garl-warp train --method`` accepts."""
    from garl_warp.models.registry import method_names

    return method_names()


def experiment_main(a: argparse.Namespace) -> int:
    """``garl-warp experiment``; returns the exit status (130 / 143 after SIGINT / SIGTERM,
    as ``train``)."""
    import shlex
    import signal

    from garl_warp.console import check_maps
    from garl_warp.training.run import exit_code

    from .runner import SweepInterrupted, _device, run_plan

    if a.maps is not None:
        check_maps(_names(a.maps), "--maps")
    device = _device(a.device)
    plan = build_plan([a.name], preset=a.preset, budget=a.budget, seeds=_ints(a.seeds, "--seeds"),
                      maps=_names(a.maps), methods=_names(a.methods), num_worlds=a.num_worlds,
                      available=trainable_methods())
    trained = plan.trained_runs
    print(f"experiment {a.name} (preset {a.preset}) on {device}: {len(plan.runs)} runs "
          f"({len(trained)} trained, {len(plan.runs) - len(trained)} evaluated only), "
          f"{plan.world_steps:.3g} training world-steps, {plan.eval_episodes} eval episodes each")
    for exp, keys in plan.members.items():
        print(f"  {exp:<8} {len(keys):>5} runs")
    sec, how = estimate_seconds(plan, device, a.population)
    print(f"estimated training time: {sec / 60:.1f} min ({how})" if sec is not None
          else f"estimated training time: unknown ({how})")
    if a.dry_run:
        for s in plan.runs.values():
            print(f"  {s.key}  iterations={s.iterations}")
        return 0
    try:
        path = run_plan(plan, a.out, device=device, resume=a.resume, population=a.population)
    except SweepInterrupted as e:
        cut = f"run {e.key} checkpointed, not finished" if e.key else "finished runs kept"
        print(f"{signal.Signals(e.signum).name}: sweep stopped ({cut}); continue with the same "
              f"command and --resume (--out {shlex.quote(str(a.out))})")
        return exit_code(e.signum)
    print(f"wrote {path}; `garl-warp report {a.out}` renders the tables and figures")
    return 0
