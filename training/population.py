"""A population: R runs of one IPPO method with different seeds (and, for a sweep,
settings of :data:`.ippo.PER_RUN_FIELDS`), trained in one process.

Each run owns its slice of the env's worlds, its parameters, Adam state, return
normalisers and random streams (:class:`.ippo.IPPO` with ``seeds``), and its own run
folder (``checkpoint.pt``, ``best.pt``, ``history.json``, ``config.json``, tensorboard
events) in a lone run's format: ``garl-warp eval`` reads it and ``--resume`` continues it
alone, exactly as the population would have. The runs' folders sit in one population
folder ``{run_dir}/{map}__{method}__pop-{seeds}__{time}/seed-{s}/`` (a run of a sweep:
``{variant}__seed-{s}/``, :func:`run_name`) with
``population.json``; ``--resume`` of that folder continues every run.
"""

from __future__ import annotations

import json
import math
import statistics
import time
from pathlib import Path

import torch

from garl_warp.io import remove_stale_temps, write_json
from garl_warp.models.registry import get_method

from . import run
from .checkpoint import BEST_CHECKPOINT, load_checkpoint, save_checkpoint
from .config import TrainConfig, jsonable
from .ippo import IPPO, PER_RUN_FIELDS, check_variants
from .loop import Trainer, _clone

POPULATION_FILE = "population.json"


def run_name(seed: int, variant: dict) -> str:
    """A run's folder in its population: ``seed-S``, led by its variant where it has one
    (``ent_coef-0.003__lr_ugv-0.0003__seed-1``)."""
    return "__".join([*(f"{k}-{v:g}" for k, v in sorted(variant.items())), f"seed-{seed}"])


class PopulationTrainer:
    """R runs of ``cfg.method`` (an IPPO method), one per seed, trained together.

    Args:
        cfg: the runs' configuration (``num_worlds`` per run; ``seed`` ignored), or with
            ``cfg.resume`` a population folder to continue (only ``iterations`` and
            ``max_minutes`` may change).
        seeds: the runs' seeds (ignored on resume).
        variants: per run, the values of :data:`.ippo.PER_RUN_FIELDS` it trains with
            where they differ from ``cfg``'s (a hyperparameter sweep in one process;
            default none); every (seed, variant) pair distinct.

    Attributes:
        learner: the population's :class:`.ippo.IPPO`. run_dirs: one folder per run.
        histories: one history per run. iteration: iterations done (every run alike).
    """

    def __init__(self, cfg: TrainConfig, seeds: list[int] | tuple[int, ...] = (0,),
                 explicit: set[str] | None = None, variants: list[dict] | None = None):
        states = None
        if cfg.resume:
            pop = Path(cfg.resume)
            if not (pop / POPULATION_FILE).is_file():
                raise ValueError(f"{cfg.resume}: not a population folder (no {POPULATION_FILE})")
            meta = json.loads((pop / POPULATION_FILE).read_text())
            seeds = meta["seeds"]
            variants = meta.get("variants")
            dirs = [pop / d for d in meta["runs"]]
            states = [load_checkpoint(d, "cpu") for d in dirs]
            cfg = run.resume_config(states[0]["config"], cfg, explicit)
            # Run 0's config holds its own variant; the others' are relative to the base.
            cfg = TrainConfig(**{**cfg.__dict__, **meta.get("base", {})})
        seeds = tuple(int(s) for s in seeds)
        variants = check_variants(variants, len(seeds))
        keys = [(s, tuple(sorted(v.items()))) for s, v in zip(seeds, variants, strict=True)]
        if not seeds or len(set(keys)) != len(keys):
            raise ValueError(f"PopulationTrainer: the runs (seed, variant) must be distinct "
                             f"and at least one, got seeds {list(seeds)}"
                             + (f" with variants {variants}" if any(variants) else ""))
        method = get_method(cfg.method)
        if method.kind != "ippo":
            raise ValueError(f"PopulationTrainer: method {cfg.method!r} has its own learner; "
                             "a population trains IPPO methods only")
        if not method.trains_together and len(seeds) > 1:
            raise ValueError(f"PopulationTrainer: method {cfg.method!r} cannot train as a "
                             "population (its loss couples a whole minibatch); train its "
                             "seeds one by one")
        cfg = TrainConfig(**{**cfg.__dict__, "seed": seeds[0]}).resolved()
        cfg.map = run.map_source(cfg.map)
        self.cfg, self.seeds, self.variants = cfg, seeds, variants
        self.learner = IPPO(cfg, seeds=seeds, variants=variants)
        self.env, self.device = self.learner.env, self.learner.device
        R = len(seeds)
        self.iteration = 0
        self.histories: list[list[dict]] = [[] for _ in range(R)]
        self.best_lambda = [-math.inf] * R
        self.interrupted: int | None = None
        if states is not None:
            done = {int(s["iteration"]) for s in states}
            if len(done) != 1:
                raise ValueError(f"{cfg.resume}: the runs stopped at different iterations "
                                 f"{sorted(done)}")
            self._restore(states)
            self.run_dirs = dirs
        else:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            tag = "-".join(map(str, dict.fromkeys(seeds)))
            settings = len({tuple(sorted(v.items())) for v in variants})
            if settings > 1:
                tag += f"-x{settings}-settings"
            pop = run.create_run_dir(cfg.run_dir, run.run_folder_name(cfg, f"pop-{tag}", stamp))
            self.run_dirs = [run.create_run_dir(pop, run_name(s, v))
                             for s, v in zip(seeds, variants, strict=True)]
            write_json(pop / POPULATION_FILE, {
                "seeds": list(seeds), "variants": variants,
                "base": {k: getattr(cfg, k) for k in PER_RUN_FIELDS},
                "runs": [d.name for d in self.run_dirs]})
        self.pop_dir = pop
        self._locks = [run.RunLock(d) for d in self.run_dirs]
        for d in self.run_dirs:
            remove_stale_temps(d)
        self._saved_at = self.iteration if states is not None else None

    def run_config(self, r: int) -> TrainConfig:
        """Run r's configuration, as a lone run of its seed (and variant) would have it."""
        return TrainConfig(**{**self.cfg.__dict__, "seed": self.seeds[r], **self.variants[r],
                              "resume": None})

    def run_state(self, r: int) -> dict:
        """Run r's checkpoint, in a lone run's format."""
        return {**self.learner.run_state_dict(r), "best_lambda": self.best_lambda[r],
                "iteration": self.iteration, "config": jsonable(self.run_config(r)),
                "history": self.histories[r], "world_size": 1}

    def save(self, states: list[dict] | None = None) -> None:
        """Write every run's checkpoint and ``history.json`` (default: now)."""
        states = [self.run_state(r) for r in range(len(self.seeds))] if states is None \
            else states
        for d, s in zip(self.run_dirs, states, strict=True):
            save_checkpoint(d, s)
            write_json(d / "history.json", s["history"])
        self._saved_at = states[0]["iteration"]

    def train(self, progress: bool | int = True) -> list[list[dict]]:
        """Run iterations until ``cfg.iterations`` or ``cfg.max_minutes`` (signals as
        :meth:`.loop.Trainer.train`). Returns every run's history. ``progress``: True a
        line every iteration, an int k one every k iterations, False none."""
        from torch.utils.tensorboard import SummaryWriter

        cfg, env, R = self.cfg, self.env, len(self.seeds)
        for r, d in enumerate(self.run_dirs):
            write_json(d / "config.json", {**jsonable(self.run_config(r)), "world_size": 1})
            if self.iteration:
                run.wait_for_new_event_file(d)
        writers = [SummaryWriter(str(d), purge_step=self.iteration + 1 if self.iteration
                                 else None) for d in self.run_dirs]
        agents = env.num_ugvs + env.num_uavs
        t_start = time.perf_counter()
        boundary = self._snapshot()
        try:
            with run.Interrupts() as stop, run.CpuShare(self.device) as share:
                try:
                    while self.iteration < cfg.iterations and stop.signum is None:
                        share.apply()
                        rows = self._iterate()
                        for w, row in zip(writers, rows, strict=True):
                            Trainer._log(self, w, row, agents)
                        boundary = self._snapshot()
                        elapsed = time.perf_counter() - t_start
                        every = 1 if progress is True else int(progress)
                        if every and self.iteration % every == 0:
                            lam = statistics.mean(r["efficiency"] for r in rows)
                            print(f"{cfg.method} population: iteration {self.iteration}/"
                                  f"{cfg.iterations}: mean λ over {R} runs {lam:.3f}, "
                                  f"{rows[0]['aggregate_world_steps_per_s']:.3g} world-steps/s "
                                  f"in all, {elapsed:.0f} s", flush=True)
                        if self.iteration % cfg.checkpoint_every == 0:
                            self.save(boundary)
                        if cfg.max_minutes and elapsed > 60 * cfg.max_minutes:
                            print(f"stopping after {self.iteration} iterations: max_minutes "
                                  "reached")
                            break
                    if self._saved_at != self.iteration:
                        self.save(boundary)
                except run.Rollback:
                    self._restore(boundary)
                    if self._saved_at != self.iteration:
                        self.save(boundary)
                self.interrupted = stop.signum
        finally:
            for w in writers:
                w.close()
            for lock in self._locks:
                lock.release()
        return self.histories

    def evaluate_kept(self) -> list[dict] | None:
        """Each run's kept model evaluated as a lone run's is
        (:meth:`.loop.Trainer.evaluate_kept`: ``cfg.eval_episodes`` held-out episodes of
        ``best.pt``, else the last checkpoint, with random, greedy and the swaps on the same
        episodes), written to its folder as ``eval.json``; None where ``eval_episodes`` is
        0."""
        from .checkpoint import CHECKPOINT
        from .evaluation import evaluate_checkpoint, format_table

        if not self.cfg.eval_episodes:
            return None
        outs = []
        for d in self.run_dirs:
            path = d / BEST_CHECKPOINT if (d / BEST_CHECKPOINT).is_file() else d / CHECKPOINT
            print(f"{d.name}: evaluating {path.name} on {self.cfg.eval_episodes} held-out "
                  "episodes with random, greedy and the swaps ...", flush=True)
            out = evaluate_checkpoint(str(path), self.cfg.eval_episodes, device=self.cfg.device)
            print(format_table(out))
            print(f"wrote {write_json(d / 'eval.json', out)}")
            outs.append(out)
        return outs

    def _iterate(self) -> list[dict]:
        """One iteration of every run; appends and returns the runs' history rows."""
        it, R = self.iteration, len(self.seeds)
        t0 = time.perf_counter()
        metrics = self.learner.rollout(it)
        t1 = time.perf_counter()
        losses = self.learner.update(it)
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        t2 = time.perf_counter()
        per_run = {k: v.float().view(R, -1).mean(1).tolist() for k, v in metrics.items()}
        loss = {k: v.float().view(R).tolist() for k, v in losses.items()}
        steps = self.env.num_worlds * self.env.cfg.episode_slots
        rows = []
        for r in range(R):
            row = {"iteration": it + 1}
            row.update({k: v[r] for k, v in per_run.items()})
            row.update({f"loss_{k}": v[r] for k, v in loss.items()})
            row["rollout_s"], row["update_s"] = t1 - t0, t2 - t1
            row["world_steps_per_s"] = steps / R / (t2 - t0)
            row["aggregate_world_steps_per_s"] = steps / (t2 - t0)
            row["population"] = R
            self.histories[r].append(row)
            rows.append(row)
        self.iteration = it + 1
        self._keep_best()
        return rows

    def _keep_best(self) -> None:
        """Each run's ``best.pt``, as :meth:`.loop.Trainer.keep_best` writes a lone run's."""
        k = self.cfg.best_window
        for r, hist in enumerate(self.histories):
            if len(hist) < k:
                continue
            running = sum(row["efficiency"] for row in hist[-k:]) / k
            hist[-1]["efficiency_running"] = running
            if running > self.best_lambda[r]:
                self.best_lambda[r] = running
                save_checkpoint(self.run_dirs[r], self.run_state(r), BEST_CHECKPOINT)

    def _snapshot(self) -> list[dict]:
        return [_clone(self.run_state(r)) for r in range(len(self.seeds))]

    def _restore(self, states: list[dict]) -> None:
        for r, s in enumerate(states):
            self.learner.load_run_state_dict(r, s)
            self.best_lambda[r] = float(s["best_lambda"])
            self.histories[r] = list(s["history"])
        self.iteration = int(states[0]["iteration"])

