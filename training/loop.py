"""The training loop, one for every learner (:mod:`.learner`).

:class:`Trainer` owns a run: its folder and lock, resume, signals (:mod:`.run`),
checkpoints (:mod:`.checkpoint`), tensorboard, the progress bar, ``best.pt`` and the
evaluation of the kept model (:mod:`.evaluation`). Per
iteration it seeds the RNGs from (seed, iteration, rank), calls the learner's
``rollout`` and ``update``, appends the history row and logs it. The learner of
``cfg.method`` comes from the method registry (:mod:`garl_warp.models.registry`).
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from pathlib import Path

import torch

from garl_warp.io import remove_stale_temps, write_json
from garl_warp.metrics import EPISODE_METRICS
from garl_warp.models.registry import get_method

from . import distributed as ddp
from . import run
from .checkpoint import BEST_CHECKPOINT, CHECKPOINT, load_checkpoint, save_checkpoint, weights_fit
from .config import TrainConfig, jsonable
from .evaluation import evaluate_checkpoint, format_table
from .learner import LOOP_KEYS, Learner


class Trainer:
    """One training run of ``cfg.method``: builds its learner once; ``train()`` runs the
    loop.

    Attributes:
        learner: the method's :class:`.learner.Learner`. env, device: the learner's.
        run_dir: the run folder. iteration: iterations done. history: one row per
            iteration. interrupted: the signal that stopped :meth:`train`, if any.
    """

    def __init__(self, cfg: TrainConfig, explicit: set[str] | None = None):
        """Args:
            explicit: with ``cfg.resume``, the fields the command line set (see
                :func:`run.resume_config`); others come from the run being resumed.
        """
        resume_state, resumed = None, None
        if cfg.resume:
            resumed = run.resume_dir(cfg.resume)
            resume_state = load_checkpoint(cfg.resume, "cpu")
            # The run's own settings, its method included (whatever the command line's
            # default --method is).
            cfg = run.resume_config(resume_state["config"], cfg, explicit)
            done = int(resume_state["iteration"])
            if cfg.iterations is not None and cfg.iterations < done:
                raise ValueError(f"{cfg.resume}: --iterations {cfg.iterations} is below the "
                                 f"{done} iterations the run has done")
        cfg = cfg.resolved()
        cfg.map = run.map_source(cfg.map)
        self.rank, self.world_size, device = ddp.setup(cfg.device)
        cfg.device = device
        self.cfg = cfg
        if resume_state is not None:
            saved_ws = int(resume_state.get("world_size", 1))
            if saved_ws != self.world_size:
                raise ValueError(f"{cfg.resume}: the run has {saved_ws} process(es), this one "
                                 f"{self.world_size}")
        # The initial weights follow the run's seed.
        torch.manual_seed(cfg.seed)
        learner_cls = get_method(cfg.method).learner_class()
        self.learner: Learner = learner_cls(cfg, self.rank, self.world_size)
        self.env, self.device = self.learner.env, self.learner.device
        self.iteration = 0
        self.history: list[dict] = []
        self.best_lambda = -math.inf
        self.interrupted: int | None = None
        if resume_state is not None:
            with weights_fit(cfg.resume, cfg.method):
                self._restore(resume_state)
        # Locked only now that every check has passed (a refused resume touches nothing).
        self.run_dir, self._lock = self._open_run_dir(resumed)
        self._saved_at = self.iteration if resume_state is not None else None

    def _open_run_dir(self, resumed: Path | None) -> tuple[Path, run.RunLock | None]:
        """The run folder, locked by rank 0 (the only process that writes in it): the
        resumed one, or a new ``{run_dir}/{map}__{method}__{seed}__{time}`` that rank 0
        creates for every rank."""
        lead = self.rank == 0
        if resumed is not None:
            lock = run.RunLock(resumed) if lead else None
            if lead:
                # A killed write's temp files, removed only once the lock says that no
                # other process is writing here.
                remove_stale_temps(resumed)
            return resumed, lock
        cfg = self.cfg
        stamp = time.strftime("%Y%m%d-%H%M%S")
        name = run.run_folder_name(cfg, str(cfg.seed), stamp)
        made = run.create_run_dir(cfg.run_dir, name) if lead else None
        run_dir = Path(ddp.broadcast_object(str(made) if made else None))
        return run_dir, run.RunLock(run_dir) if lead else None

    def state(self) -> dict:
        """The checkpoint: the learner's state and the loop's (:data:`LOOP_KEYS`)."""
        state = self.learner.state_dict()
        clash = set(LOOP_KEYS) & set(state)
        if clash:
            raise ValueError(f"{type(self.learner).__name__}.state_dict uses the loop's keys "
                             f"{sorted(clash)}")
        return {**state, "best_lambda": self.best_lambda, "iteration": self.iteration,
                "config": jsonable(self.cfg), "history": self.history,
                "world_size": self.world_size}

    def keep_best(self) -> Path | None:
        """Write ``best.pt`` beside the checkpoint when the running mean of lambda over the
        last ``cfg.best_window`` iterations is the best so far (rank 0 writes)."""
        k = self.cfg.best_window
        if len(self.history) < k:
            return None
        running = sum(r["efficiency"] for r in self.history[-k:]) / k
        self.history[-1]["efficiency_running"] = running
        if running <= self.best_lambda:
            return None
        self.best_lambda = running
        if self.rank != 0:
            return None
        return save_checkpoint(self.run_dir, self.state(), BEST_CHECKPOINT)

    def save(self, state: dict | None = None) -> Path | None:
        """Write the checkpoint of ``state`` (default: now) and ``history.json`` beside it
        (rank 0 only)."""
        if self.rank != 0:
            return None
        state = self.state() if state is None else state
        path = save_checkpoint(self.run_dir, state)
        write_json(self.run_dir / "history.json", state["history"])
        self._saved_at = state["iteration"]
        return path

    def train(self, progress: bool | int = True) -> list[dict]:
        """Run iterations until ``cfg.iterations`` or ``cfg.max_minutes``; SIGINT / SIGTERM
        end the run after the current iteration (a second one abandons it and keeps the
        last complete one), with the checkpoint saved and :attr:`interrupted` set to the
        signal. Returns the history (one row per iteration). ``progress``: True a progress
        bar, an int k one line every k iterations (for logs), False nothing."""
        from torch.utils.tensorboard import SummaryWriter
        from tqdm import tqdm

        cfg, env = self.cfg, self.env
        lead = self.rank == 0
        if lead:
            write_json(self.run_dir / "config.json",
                       {**jsonable(cfg), "world_size": self.world_size})
        # Events of iterations after the checkpoint (a run killed before it could save)
        # are dropped by tensorboard from this step on, so every step stays unique.
        writer = None
        if lead:
            if self.iteration:
                run.wait_for_new_event_file(self.run_dir)
            writer = SummaryWriter(str(self.run_dir),
                                   purge_step=self.iteration + 1 if self.iteration else None)
        agents = env.num_ugvs + env.num_uavs
        steps_per_iter = env.num_worlds * env.cfg.episode_slots * self.world_size
        t_start = time.perf_counter()
        first_it = self.iteration
        show = progress is True and lead
        every = 0 if isinstance(progress, bool) or not lead else int(progress)
        if show:
            print(f"{cfg.method} on {env.map.name}: λ = efficiency, ψ = collection ratio, "
                  f"sps = world-steps per second ({env.num_worlds * self.world_size} worlds x "
                  f"{env.cfg.episode_slots} slots per iteration)")
        bar = tqdm(total=cfg.iterations, initial=self.iteration, disable=not show,
                   desc=cfg.method, unit="it",
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} "
                              "[{elapsed}{postfix}]")
        stdout = sys.stdout
        boundary, rolled_back = self._snapshot(), None
        try:
            with run.Interrupts() as stop, contextlib.redirect_stdout(
                    run.AboveBar(stdout) if show else stdout), run.CpuShare(self.device) as share:
                try:
                    while self.iteration < cfg.iterations and not self._agree(stop.signum):
                        share.apply()
                        row = self._iterate(steps_per_iter)
                        if lead:
                            self._log(writer, row, agents)
                        boundary = self._snapshot()
                        elapsed = time.perf_counter() - t_start
                        per_it = elapsed / (self.iteration - first_it)
                        eta = run.eta_seconds(self.iteration, cfg.iterations, elapsed, per_it,
                                              cfg.max_minutes)
                        bar.update(1)
                        if every and self.iteration % every == 0:
                            print(f"{cfg.method} seed {cfg.seed}: iteration {self.iteration}/"
                                  f"{cfg.iterations}, λ {row['efficiency']:.3f}, "
                                  f"{elapsed:.0f} s", flush=True)
                        bar.set_postfix_str(
                            f"eta {run.fmt_duration(eta)}, λ={row['efficiency']:.3f}, "
                            f"ψ={row['collection_ratio']:.3f}, sps={row['world_steps_per_s']:.3g}")
                        if self.iteration % cfg.checkpoint_every == 0:
                            self.save(boundary)
                        # max_minutes covers the evaluation of the kept model as well.
                        reserve = run.eval_reserve_seconds(
                            self.history, env.num_worlds, env.cfg.episode_slots,
                            cfg.eval_episodes) if lead else 0.0
                        late = run.out_of_time(elapsed, cfg.max_minutes, reserve)
                        if ddp.broadcast_object(late):
                            print(f"stopping after {self.iteration} iterations: max_minutes "
                                  "reached")
                            break
                    if self._saved_at != self.iteration:
                        self.save(boundary)
                except run.Rollback as e:
                    # The iteration in progress is abandoned: back to the last complete one
                    # (further signals are ignored while it is saved).
                    rolled_back = e.args[0]
                    self._restore(boundary)
                    if self._saved_at != self.iteration:
                        self.save(boundary)
                self.interrupted = stop.signum
        finally:
            bar.close()
            if writer is not None:
                writer.close()
            if self._lock is not None:
                self._lock.release()
        if rolled_back is None:
            ddp.finish()
        return self.history

    def evaluate_kept(self) -> dict | None:
        """``cfg.eval_episodes`` held-out episodes of the kept model (``best.pt``, else the
        last checkpoint) by the evaluation protocol (:mod:`.evaluation`); the table is
        printed and written to the run folder as ``eval.json``. None (and nothing run)
        where ``eval_episodes`` is 0 and on ranks other than 0."""
        if not self.cfg.eval_episodes or self.rank != 0:
            return None
        best = self.run_dir / BEST_CHECKPOINT
        path = best if best.is_file() else self.run_dir / CHECKPOINT
        print(f"evaluating {path.name} on {self.cfg.eval_episodes} held-out episodes with "
              "random, greedy and the swaps ...", flush=True)
        out = evaluate_checkpoint(str(path), self.cfg.eval_episodes, device=self.cfg.device,
                                  progress=True)
        print(f"{path.name} on {out['episodes']} held-out episodes (env seed {out['seed']}), "
              f"stochastic policy; mean ± 95 % interval")
        print(format_table(out))
        print(f"wrote {write_json(self.run_dir / 'eval.json', out)}")
        return out

    def _agree(self, signum: int | None) -> bool:
        """Whether any rank was interrupted (every rank stops at the same iteration)."""
        return ddp.sum_over_ranks(int(signum is not None), self.device) > 0

    def seed_iteration(self, it: int) -> torch.Generator:
        """Seed torch's global generator for iteration ``it`` and return the update's
        generator: a resumed run repeats exactly what it would have done. Sampling seeds
        are offset by rank; the env seed is not (world_offset already gives each rank its
        own worlds)."""
        seed = self.cfg.seed
        torch.manual_seed(seed * 1_000_003 + it + 104_729 * self.rank)
        return torch.Generator().manual_seed(seed * 7_919 + it + 15_485_863 * self.rank)

    def _iterate(self, steps_per_iter: int) -> dict:
        """One training iteration; appends and returns its history row."""
        it = self.iteration
        gen = self.seed_iteration(it)
        t0 = time.perf_counter()
        metrics = self.learner.rollout(it)
        t1 = time.perf_counter()
        losses = self.learner.update(it, gen)
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        t2 = time.perf_counter()
        row = {"iteration": it + 1}
        row.update({k: float(v.float().mean()) for k, v in metrics.items()})
        row.update({f"loss_{k}": float(v) for k, v in losses.items()})
        row["rollout_s"], row["update_s"] = t1 - t0, t2 - t1
        row = {**ddp.mean_over_ranks({k: v for k, v in row.items() if k != "iteration"},
                                     self.device), "iteration": it + 1}
        row["world_steps_per_s"] = steps_per_iter / (t2 - t0)
        if self.world_size > 1:
            row["world_size"] = self.world_size
            row["param_spread"] = ddp.parameter_spread(self.learner.networks(), self.device)
        self.history.append(row)
        self.iteration = it + 1
        self.keep_best()
        return row

    def _snapshot(self) -> dict:
        """A copy of :meth:`state` that later updates do not change."""
        return _clone(self.state())

    def _restore(self, snap: dict) -> None:
        """Put a checkpoint or snapshot back: the learner's state, the iteration, the
        history and the best running lambda."""
        self.learner.load_state_dict(snap)
        self.best_lambda = float(snap["best_lambda"])
        self.iteration = int(snap["iteration"])
        self.history = list(snap["history"])

    def _log(self, writer, row: dict, agents: int) -> None:
        it = row["iteration"]
        for m in EPISODE_METRICS:
            writer.add_scalar(f"charts/{m.tag}", row[m.key], it)
        for k, v in row.items():
            if k.startswith("loss_"):
                writer.add_scalar(f"losses/{k[5:]}", v, it)
        writer.add_scalar("perf/world_steps_per_s", row["world_steps_per_s"], it)
        writer.add_scalar("perf/agent_steps_per_s", row["world_steps_per_s"] * agents, it)
        writer.add_scalar("perf/rollout_s", row["rollout_s"], it)
        writer.add_scalar("perf/update_s", row["update_s"], it)


def _clone(x):
    """Deep copy of a state: tensors cloned, containers rebuilt."""
    if isinstance(x, torch.Tensor):
        return x.detach().clone()
    if isinstance(x, dict):
        return {k: _clone(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return type(x)(_clone(v) for v in x)
    return x

