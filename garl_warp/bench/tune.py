"""The tuning sweep: every method gets the same small grid of step sizes and exploration
weights at the learning benchmark's budget, so a comparison of methods is one of methods,
not of tuning effort.

Per method, every setting of the grid (step size x exploration) trains ``seeds`` runs;
each run is evaluated as :mod:`.learn_bench` evaluates one (its ``best.pt`` and its last
checkpoint on the held-out episodes, beside random and greedy), and the setting with the
highest mean normalised score of ``best.pt`` over its seeds is the method's choice (ties
go to the default setting, then to the first in the grid). An IPPO method that trains
together trains its whole grid as one population in one process (the runs differ in
:data:`garl_warp.training.ippo.PER_RUN_FIELDS`); the others train run after run.

The axes: IPPO methods sweep ``lr_ugv = lr_uav`` (Adam's step size of both policies) and
``ent_coef`` (c_2 of eq. 2); MADDPG, which has no entropy term, sweeps ``lr_actor =
lr_critic`` and ``uav_noise`` (its UAVs' exploration noise) over grids of the same size.
The choice a sweep made is stored in the method registry
(:attr:`garl_warp.models.registry.Method.tuned`), and ``bench learn --tuned`` trains
each method with it.
"""

from __future__ import annotations

import math
import tempfile
import time

import torch

from garl_warp.training.evaluation import EVAL_EPISODES

from ..io import write_json
from ..models.registry import get_method
from .env_bench import machine_info
from .learn_bench import (
    LEARN_WORLD_STEPS,
    LEARN_WORLDS,
    _interval_dict,
    budget,
    check_same_benchmark,
    held_out,
    run_one,
    run_population,
)

TUNE_LR = (3e-4, 1e-3, 3e-3)
"""Step sizes of the sweep (the default 1e-3 in the middle)."""
TUNE_ENT = (0.003, 0.01)
"""IPPO entropy weights c_2 of the sweep (the default 0.01 and a third of it)."""
TUNE_NOISE = (0.1, 0.3)
"""MADDPG's UAV exploration noise of the sweep (the default 0.1 and three times it)."""
TUNE_SEEDS = 2
"""Seeds per setting."""


def grid(method: str, lrs=TUNE_LR, ents=TUNE_ENT, noises=TUNE_NOISE) -> list[dict]:
    """The sweep's settings for ``method``: TrainConfig fields (``maddpg.FIELD`` for
    MADDPG's own) -> value, one dict per setting."""
    if get_method(method).kind == "ippo":
        return [{"lr_ugv": lr, "lr_uav": lr, "ent_coef": e} for lr in lrs for e in ents]
    return [{"maddpg.lr_actor": lr, "maddpg.lr_critic": lr, "maddpg.uav_noise": n}
            for lr in lrs for n in noises]


def default_setting(method: str) -> dict:
    """The values the sweep's fields take when nothing is set (the registry's defaults)."""
    from garl_warp.training.config import TrainConfig

    cfg = TrainConfig(method=method)
    return {k: getattr(cfg.maddpg, k[len("maddpg."):]) if k.startswith("maddpg.")
            else getattr(cfg, k) for k in grid(method)[0]}


def choose(settings: list[dict], default: dict) -> int:
    """Index of the setting with the highest mean ``best`` normalised score (ties: the
    default setting, then the first)."""
    def key(i):
        m = settings[i]["best_normalised_score"]["mean"]
        return (-math.inf if m is None else m, settings[i]["setting"] == default, -i)

    return max(range(len(settings)), key=key)


def summarise(method: str, runs: list[dict], settings: list[dict]) -> dict:
    """Per setting: its runs' scores with 95 % intervals over seeds; and the choice."""
    out = []
    for s in settings:
        rs = [r for r in runs if r["setting"] == s]
        out.append({"setting": s, "seeds": [r["seed"] for r in rs],
                    **{f"{w}_{k}": _interval_dict([r[w][k] for r in rs])
                       for w in ("best", "final") for k in ("normalised_score", "efficiency")}})
    i = choose(out, default_setting(method))
    return {"settings": out, "chosen": out[i]["setting"], "default": default_setting(method)}


def tune_method(method: str, settings: list[dict], seeds: tuple[int, ...], map_name: str,
                num_worlds: int, iterations: int, device: str, overrides: dict,
                env_overrides: dict, env, per_world: int, lam_random: float,
                lam_greedy: float, population: bool = True,
                run_dir: str | None = None) -> list[dict]:
    """Train and evaluate every (setting, seed) of one method; returns the run records
    (:func:`.learn_bench._record`'s, with ``setting``). ``run_dir`` keeps the runs'
    folders (default: a temporary folder); a sweep rerun with the same one continues the
    runs it finds there (:func:`.learn_bench._unfinished`)."""
    with tempfile.TemporaryDirectory() as tmp:
        shared = (map_name, num_worlds, iterations, device)
        evals = (env, per_world, lam_random, lam_greedy, tmp)
        where = run_dir or tmp
        if population and get_method(method).trains_together:
            pairs = [(s, v) for v in settings for s in seeds]
            recs = run_population(method, tuple(s for s, _ in pairs), *shared, overrides,
                                  env_overrides, where, *evals,
                                  variants=[v for _, v in pairs])
            runs = [{**r, "setting": v} for r, (_, v) in zip(recs, pairs, strict=True)]
        else:
            runs = [{**run_one(method, s, *shared, {**overrides, **v}, env_overrides, where,
                               *evals), "setting": v} for v in settings for s in seeds]
    return runs


def run_tune(methods: tuple[str, ...], seeds: tuple[int, ...] = tuple(range(TUNE_SEEDS)),
             lrs=TUNE_LR, ents=TUNE_ENT, noises=TUNE_NOISE,
             world_steps: int = LEARN_WORLD_STEPS, num_worlds: int = LEARN_WORLDS,
             map_name: str = "kaist-like", device: str = "auto",
             eval_episodes: int = EVAL_EPISODES,
             overrides: dict | None = None, env_overrides: dict | None = None,
             out: str | None = None, population: bool = True,
             run_dir: str | None = None) -> dict:
    """The sweep of every method (module docstring); returns (and writes to ``out``
    after each method) the JSON-ready dict. ``run_dir``: see :func:`tune_method`."""
    from garl_warp.training.evaluation import EVAL_SEED

    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    overrides, env_overrides = dict(overrides or {}), dict(env_overrides or {})
    swept = {k for m in methods for k in grid(m, lrs, ents, noises)[0]}
    bad = sorted(k for k in overrides if k in swept)
    if bad:
        raise ValueError(f"bench tune sweeps {bad} itself: leave them out of --set")
    if not methods or not seeds or not (lrs and ents and noises):
        raise ValueError("bench tune needs at least one method, seed and value per axis")
    T, iterations = budget(map_name, env_overrides, world_steps, num_worlds)
    held = held_out(map_name, env_overrides, eval_episodes, device)
    env, per_world, lam_random, lam_greedy = (held.env, held.per_world, held.lam_random,
                                              held.lam_greedy)
    base = held.baselines
    print(f"held-out episodes: {per_world * env.num_worlds}; random λ {lam_random:.4f}, "
          f"greedy λ {lam_greedy:.4f}; {iterations} iterations x {num_worlds} worlds x {T} "
          f"slots per run", flush=True)
    result = {"machine": machine_info(), "device": device, "map": map_name,
              "worlds": num_worlds, "world_steps": iterations * num_worlds * T,
              "iterations": iterations, "seeds": list(seeds),
              "axes": {"lr": list(lrs), "ent_coef": list(ents), "maddpg.uav_noise": list(noises)},
              "overrides": overrides, "env_overrides": env_overrides,
              "eval": {"seed": EVAL_SEED, "episodes": per_world * env.num_worlds,
                       "random": base["random"], "greedy": base["greedy"]},
              "methods": {}}
    for method in methods:
        settings = grid(method, lrs, ents, noises)
        t0 = time.perf_counter()
        runs = tune_method(method, settings, tuple(seeds), map_name, num_worlds, iterations,
                           device, overrides, env_overrides, env, per_world, lam_random,
                           lam_greedy, population, run_dir)
        result["methods"][method] = {**summarise(method, runs, settings),
                                     "wall_s": time.perf_counter() - t0, "runs": runs}
        print(format_method(method, result["methods"][method]), flush=True)
        if out:
            write_json(out, result)
    if out:
        print(f"wrote {write_json(out, result)}")
    return result


def _short(setting: dict) -> str:
    return ", ".join(f"{k.removeprefix('maddpg.')}={v:g}" for k, v in setting.items()
                     if k not in ("lr_uav", "maddpg.lr_critic"))


def format_method(method: str, rec: dict) -> str:
    """A markdown table of one method's sweep: a row per setting, the choice marked."""
    lines = [f"{method} ({rec['wall_s']:.0f} s)",
             "| setting | score best | score final | λ best |", "|---|---|---|---|"]
    for s in rec["settings"]:
        cells = []
        for k in ("best_normalised_score", "final_normalised_score", "best_efficiency"):
            d = s[k]
            cells.append(f"{d['mean']:.3f} ± {d['ci95']:.3f}" if d["n"] else "–")
        mark = " (chosen)" if s["setting"] == rec["chosen"] else ""
        lines.append(f"| {_short(s['setting'])}{mark} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def markdown(result: dict) -> str:
    """The documentation block of a whole sweep (``--markdown``): its budget and held-out
    episodes, then :func:`format_method`'s table of each method."""
    ev = result["eval"]
    head = (f"{result['map']}, {result['worlds']} worlds x {result['iterations']} iterations "
            f"({result['world_steps']:,} world-steps) per run, seeds "
            f"{', '.join(map(str, result['seeds']))}, device {result['device']}; "
            f"{ev['episodes']} held-out episodes (random λ {ev['random']['efficiency']['mean']:.3f}, "
            f"greedy λ {ev['greedy']['efficiency']['mean']:.3f}); ± is the 95 % interval over "
            "the seeds.")
    return "\n\n".join([head, *(format_method(m, r) for m, r in result["methods"].items())]) + "\n"


def _shared_overrides(piece: dict) -> dict:
    """A piece's ``--set`` overrides that every method reads (all but ``maddpg.*``)."""
    return {k: v for k, v in piece.get("overrides", {}).items() if not k.startswith("maddpg.")}


def _maddpg_overrides(piece: dict) -> dict:
    """A piece's ``maddpg.*`` overrides (MADDPG's own fields)."""
    return {k: v for k, v in piece.get("overrides", {}).items() if k.startswith("maddpg.")}


def combine(paths: list[str]) -> dict:
    """One sweep from pieces run apart (``bench tune`` per method, or per setting of a
    method that trains run by run) on the same map, budget and held-out episodes; the
    ``maddpg.*`` overrides need only agree among the pieces that trained MADDPG (the
    result carries theirs)."""
    import json
    from pathlib import Path

    parts = [json.loads(Path(p).read_text()) for p in paths]
    first = parts[0]
    # The IPPO methods ignore MADDPG's own fields (maddpg.*): pieces must agree on the rest,
    # and the pieces that trained MADDPG on those too, so that MADDPG's recipe can change
    # without retraining the other methods' pieces.
    check_same_benchmark(paths, [{**p, "overrides": _shared_overrides(p)} for p in parts])
    own = [(path, _maddpg_overrides(p)) for path, p in zip(paths, parts, strict=True)
           if "maddpg" in p["methods"]]
    for path, fields in own[1:]:
        if fields != own[0][1]:
            raise ValueError(f"{path}: its maddpg.* overrides {fields!r} differ from "
                             f"{own[0][0]}'s {own[0][1]!r}")
    out = {k: v for k, v in first.items() if k != "methods"}
    out["overrides"] = {**_shared_overrides(first), **(own[0][1] if own else {})}
    out["machine"] = [p["machine"] for p in parts]
    # each piece may sweep part of an axis (one step size, one setting): the union
    out["axes"] = {k: sorted({x for p in parts for x in p.get("axes", {}).get(k, [])})
                   for k in dict.fromkeys(k for p in parts for k in p.get("axes", {}))}
    runs: dict[str, list[dict]] = {}
    walls: dict[str, float] = {}
    for p in parts:
        for m, rec in p["methods"].items():
            runs.setdefault(m, []).extend(rec["runs"])
            walls[m] = max(walls.get(m, 0.0), rec["wall_s"])
    out["methods"] = {}
    for m, rs in runs.items():
        keys = [(r["seed"], tuple(sorted(r["setting"].items()))) for r in rs]
        if len(set(keys)) != len(keys):
            raise ValueError(f"{paths}: a ({m}, seed, setting) run appears more than once")
        settings = list({tuple(sorted(r["setting"].items())): r["setting"] for r in rs}.values())
        out["methods"][m] = {**summarise(m, rs, settings), "wall_s": walls[m], "runs": rs}
    out["seeds"] = sorted({r["seed"] for rs in runs.values() for r in rs})
    return out


def tuned_setting(method: str, result: dict) -> dict:
    """What ``bench learn --tuned`` should train ``method`` with after the sweep
    ``result``: its chosen setting, and for MADDPG also the ``maddpg.*`` fields the whole
    sweep ran with (its fixes against the collapse: they were part of what was tuned; the
    IPPO methods ignore them)."""
    fixed = {k: v for k, v in result.get("overrides", {}).items()
             if method == "maddpg" and k.startswith("maddpg.")}
    return {**fixed, **result["methods"][method]["chosen"]}


def without_curves(result: dict) -> dict:
    """``result`` (a combined sweep) with each run's learning curve left out, in place
    (the pieces keep theirs); returns ``result``."""
    for rec in result["methods"].values():
        rec["runs"] = [{k: v for k, v in r.items() if k != "curve"} for r in rec["runs"]]
    return result


def registry_lines(result: dict, path: str) -> str:
    """The :data:`garl_warp.models.registry.TUNED` entries a sweep's result gives."""
    lines = ["TUNED = {"]
    for m in result["methods"]:
        lines.append(f"    {m!r}: ({tuned_setting(m, result)!r},\n{' ' * 10}{path!r}),")
    return "\n".join(lines + ["}"])


def main(argv: list[str] | None = None) -> None:
    """``python -m garl_warp.bench.tune OUT.json IN.json [IN.json ...]``: combine a sweep
    run in pieces; ``--registry FILE``: print the registry entries of a sweep;
    ``--markdown FILE``: print its documentation block; ``--no-curves``: leave each run's
    learning curve out of the combined file (the pieces keep theirs), which is then a
    fraction of their size."""
    import argparse
    import json
    from pathlib import Path

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("files", nargs="+")
    show = ap.add_mutually_exclusive_group()
    show.add_argument("--registry", action="store_true",
                      help="print the TUNED entries of the one sweep file given")
    show.add_argument("--markdown", action="store_true",
                      help="print the documentation block of the one sweep file given")
    ap.add_argument("--no-curves", action="store_true",
                    help="combine without each run's learning curve (kept in the pieces)")
    a = ap.parse_args(argv)
    if a.registry or a.markdown:
        if len(a.files) != 1:
            ap.error("--registry and --markdown read one sweep file")
        (path,) = a.files
        rec = json.loads(Path(path).read_text())
        print(registry_lines(rec, path) + "\n" if a.registry else markdown(rec), end="")
        return
    if len(a.files) < 2:
        ap.error("combining needs OUT.json and at least one piece (IN.json ...)")
    out, *inputs = a.files
    result = without_curves(combine(inputs)) if a.no_curves else combine(inputs)
    for m, rec in result["methods"].items():
        print(format_method(m, rec))
    print(f"wrote {write_json(out, result)}")


if __name__ == "__main__":
    main()
