"""IPPO for UGVs and UAVs (paper eq. 2, 15, 16; Algorithm 1), everything on the device.

One iteration = one T-slot episode in every world (the worlds reset together inside the
last step): rollout, GAE, then J epochs of minibatch updates with separate optimisers
for the UGV and UAV parameters (shared within each agent type). A UGV contributes a
transition only where it decided (it was idle); the data its UAVs bring back (eq. 12)
arrives when they return and is credited to that release decision by the masked GAE
below. Likewise a UAV contributes only the slots it flew.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time
from dataclasses import asdict
from pathlib import Path

import torch
from torch import nn

from garl_warp.env import make_env
from garl_warp.env.base import METRIC_KEYS
from garl_warp.io import remove_stale_temps, write_json
from garl_warp.maps import load_map
from garl_warp.models import UAVPolicy, UGVGraph, UGVPolicy

from . import distributed as ddp
from . import run
from .checkpoint import load_checkpoint, save_checkpoint
from .config import TrainConfig


def masked_gae(rewards: torch.Tensor, values: torch.Tensor, acted: torch.Tensor,
               gamma: float, lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """GAE over each agent's own decisions, for one whole episode.

    The reward an agent receives at slot t belongs to its latest decision at or before t,
    so rewards are accumulated backwards until a decision is met; the episode's end is
    terminal (the task has T slots).

    Shapes: rewards, values, acted (T, ...) -> advantages, returns (T, ...), zero where
    the agent did not act.
    """
    adv = torch.zeros_like(values)
    acc = torch.zeros_like(values[0])
    next_v = torch.zeros_like(values[0])
    next_adv = torch.zeros_like(values[0])
    for t in range(rewards.shape[0] - 1, -1, -1):
        acc = acc + rewards[t]
        m = acted[t]
        delta = acc + gamma * next_v - values[t]
        a = delta + gamma * lam * next_adv
        adv[t] = torch.where(m, a, torch.zeros_like(a))
        next_v = torch.where(m, values[t], next_v)
        next_adv = torch.where(m, a, next_adv)
        acc = torch.where(m, torch.zeros_like(acc), acc)
    return adv, adv + values


def ppo_loss(logp: torch.Tensor, old_logp: torch.Tensor, adv: torch.Tensor,
             value: torch.Tensor, old_value: torch.Tensor, ret: torch.Tensor,
             entropy: torch.Tensor, weight: torch.Tensor, cfg: TrainConfig) -> dict:
    """Eq. 2 with the clipped ratio (eq. 15) and clipped value loss (eq. 16), averaged over
    the entries where ``weight`` is 1."""
    n = weight.sum().clamp(min=1.0)
    ratio = (logp - old_logp).exp()
    pg = -torch.min(ratio * adv, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * adv)
    v_clip = old_value + (value - old_value).clamp(-cfg.value_clip, cfg.value_clip)
    vf = torch.max((value - ret) ** 2, (v_clip - ret) ** 2)
    pol = (pg * weight).sum() / n
    val = (vf * weight).sum() / n
    ent = (entropy * weight).sum() / n
    with torch.no_grad():
        kl = (((ratio - 1) - (logp - old_logp)) * weight).sum() / n
        clipfrac = (((ratio - 1).abs() > cfg.clip).float() * weight).sum() / n
    return {"loss": pol + cfg.vf_coef * val - cfg.ent_coef * ent, "policy": pol, "value": val,
            "entropy": ent, "kl": kl, "clipfrac": clipfrac}


def _normalise(adv: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    n = weight.sum().clamp(min=1.0)
    mean = (adv * weight).sum() / n
    std = (((adv - mean) ** 2 * weight).sum() / n).sqrt()
    return (adv - mean) / (std + 1e-8)


def make_policies(env, cfg: TrainConfig) -> tuple[UGVPolicy, UAVPolicy]:
    """The UGV and UAV policies of ``cfg.method`` for ``env``, on the env's device."""
    ugv = UGVPolicy(UGVGraph.from_env(env), cfg.method, cfg.hidden, cfg.mc_layers,
                    cfg.e_layers, cfg.threshold).to(env.device)
    uav = UAVPolicy(env.cfg.crop_cells, data_norm=env.cfg.data_max).to(env.device)
    return ugv, uav


class Trainer:
    """Builds env, policies, optimisers and buffers once; ``train()`` runs the loop."""

    def __init__(self, cfg: TrainConfig, explicit: set[str] | None = None):
        """Args:
            explicit: with ``cfg.resume``, the fields the command line set (see
                :func:`run.resume_config`); others come from the run being resumed.
        """
        resume_state = None
        if cfg.resume:
            run_dir = run.resume_dir(cfg.resume)
            # Only the first process of a run (torchrun's rank 0) writes in its folder.
            lead = int(os.environ.get("RANK", "0")) == 0
            resume_state = load_checkpoint(cfg.resume, "cpu")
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
        self.device = torch.device(cfg.device)
        if resume_state is not None:
            saved_ws = int(resume_state.get("world_size", 1))
            if saved_ws != self.world_size:
                raise ValueError(f"{cfg.resume}: the run has {saved_ws} process(es), this one "
                                 f"{self.world_size}")
        torch.manual_seed(cfg.seed)
        env_kw = {k: v for k, v in asdict(cfg.env).items()}
        the_map = load_map(cfg.map)
        run.check_memory(cfg, the_map.num_stops, the_map.num_sensors)
        try:
            # Each rank owns worlds [rank * W, (rank + 1) * W) of the whole run.
            self.env = make_env(the_map, num_worlds=cfg.num_worlds, device=cfg.device,
                                seed=cfg.seed, validate=False,
                                world_offset=self.rank * cfg.num_worlds, **env_kw)
            env = self.env
            self.ugv, self.uav = make_policies(env, cfg)
            self._alloc()
        except (torch.OutOfMemoryError, MemoryError) as e:
            per = run.bytes_per_world(cfg, the_map.num_stops, the_map.num_sensors,
                                      self.device.type == "cuda")
            raise ValueError(run.memory_error(cfg, per, run.free_memory(cfg.device)) +
                             f" ({type(e).__name__})") from None
        ddp.broadcast_parameters([self.ugv, self.uav])
        self.opt_ugv = torch.optim.Adam(self.ugv.parameters(), lr=cfg.lr_ugv, eps=1e-5)
        self.opt_uav = torch.optim.Adam(self.uav.parameters(), lr=cfg.lr_uav, eps=1e-5)
        self.iteration = 0
        self.history: list[dict] = []
        self.interrupted: int | None = None
        if resume_state is not None:
            self.ugv.load_state_dict(resume_state["ugv"])
            self.uav.load_state_dict(resume_state["uav"])
            self.opt_ugv.load_state_dict(resume_state["opt_ugv"])
            self.opt_uav.load_state_dict(resume_state["opt_uav"])
            self.iteration = int(resume_state["iteration"])
            self.history = list(resume_state.get("history", []))
            # Locked only now that every check has passed (a refused resume touches nothing).
            self.run_dir = run_dir
            self._lock = run.RunLock(run_dir) if lead else None
            if lead:
                remove_stale_temps(run_dir)
        else:
            # Rank 0 names and creates the run folder for every rank.
            stamp = time.strftime("%Y%m%d-%H%M%S")
            name = f"{Path(str(cfg.map)).name}__{cfg.method}__{cfg.seed}__{stamp}"
            made = run.create_run_dir(cfg.run_dir, name) if self.rank == 0 else None
            self.run_dir = Path(ddp.broadcast_object(str(made) if made else None))
            self._lock = run.RunLock(self.run_dir) if self.rank == 0 else None
        self._saved_at = self.iteration if resume_state is not None else None

    def _alloc(self) -> None:
        env, T = self.env, self.env.cfg.episode_slots
        W, U, N, B, S = (env.num_worlds, env.num_ugvs, env.num_uavs, env.num_stops,
                         env.cfg.crop_cells)
        dev = self.device
        crop_dtype = torch.float16 if dev.type == "cuda" else torch.float32

        def z(*shape, dtype=torch.float32):
            return torch.zeros(shape, dtype=dtype, device=dev)

        self.buf = {
            "ugv_memory": z(T, W, U, B), "ugv_stop": z(T, W, U, dtype=torch.int32),
            "ugv_pos": z(T, W, U, 2), "ugv_can_release": z(T, W, U, dtype=torch.bool),
            "ugv_release": z(T, W, U, dtype=torch.long), "ugv_target": z(T, W, U,
                                                                         dtype=torch.long),
            "ugv_logp": z(T, W, U), "ugv_value": z(T, W, U), "ugv_reward": z(T, W, U),
            "ugv_acted": z(T, W, U, dtype=torch.bool),
            "uav_crop": z(T, W, N, 3, S, S, dtype=crop_dtype), "uav_vec": z(T, W, N, 6),
            "uav_move": z(T, W, N, 2), "uav_logp": z(T, W, N), "uav_value": z(T, W, N),
            "uav_reward": z(T, W, N), "uav_acted": z(T, W, N, dtype=torch.bool),
        }

    def _autocast(self):
        use = self.cfg.amp and self.device.type == "cuda"
        return torch.autocast("cuda", dtype=torch.bfloat16, enabled=use)

    # ------------------------------------------------------------------ rollout
    @torch.no_grad()
    def rollout(self) -> dict:
        env, b, T = self.env, self.buf, self.env.cfg.episode_slots
        W, N = env.num_worlds, env.num_uavs
        obs = env.reset(episode=self.iteration)
        for t in range(T):
            can_release = env.info["ugv_can_release"]
            for k in ("ugv_memory", "ugv_stop", "ugv_pos", "uav_crop", "uav_vec"):
                b[k][t].copy_(obs[k])
            b["ugv_can_release"][t].copy_(can_release)
            with self._autocast():
                a_ugv, lp_ugv, v_ugv = self.ugv.act(obs, can_release)
                move, lp_uav, v_uav = self.uav.act(obs["uav_crop"].flatten(0, 1),
                                                   obs["uav_vec"].flatten(0, 1))
            b["ugv_release"][t], b["ugv_target"][t] = a_ugv["release"], a_ugv["target"]
            b["ugv_logp"][t], b["ugv_value"][t] = lp_ugv.float(), v_ugv.float()
            move = move.float().view(W, N, 2)
            b["uav_move"][t] = move
            b["uav_logp"][t], b["uav_value"][t] = lp_uav.float().view(W, N), v_uav.float().view(
                W, N)
            obs, rew, term, _, info = env.step({"ugv_release": a_ugv["release"],
                                                "ugv_target": a_ugv["target"],
                                                "uav_move": move})
            b["ugv_reward"][t].copy_(rew["ugv"])
            b["uav_reward"][t].copy_(rew["uav"])
            b["ugv_acted"][t].copy_(info["ugv_acted"])
            b["uav_acted"][t].copy_(info["uav_acted"])
        # The last step ended every world's episode: its metrics are in info["episode"].
        return {k: v.clone() for k, v in info["episode"].items()}

    # ------------------------------------------------------------------- update
    def _minibatches(self, n: int, gen: torch.Generator):
        """Exactly ``cfg.minibatches`` index sets (some may be empty when n is small), so
        every rank takes the same number of optimiser steps."""
        perm = torch.randperm(n, generator=gen, device="cpu").to(self.device)
        size = max(1, math.ceil(n / self.cfg.minibatches))
        for i in range(self.cfg.minibatches):
            yield perm[i * size:(i + 1) * size]

    def _step(self, opt, params, loss) -> torch.Tensor:
        params = list(params)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        ddp.average_gradients(params)
        norm = nn.utils.clip_grad_norm_(params, self.cfg.max_grad_norm)
        opt.step()
        return norm

    def _skip_empty(self, idx: torch.Tensor, opt, model: nn.Module) -> bool:
        """An empty minibatch is skipped; under several ranks this one still joins the
        gradient all-reduce (with zero gradients) so that every rank steps alike."""
        if idx.numel():
            return False
        if self.world_size > 1:
            self._step(opt, model.parameters(), sum((p * 0).sum() for p in model.parameters()))
        return True

    def update(self, gen: torch.Generator) -> dict:
        cfg, b = self.cfg, self.buf
        adv_u, ret_u = masked_gae(b["ugv_reward"], b["ugv_value"], b["ugv_acted"], cfg.gamma,
                                  cfg.gae_lambda)
        adv_v, ret_v = masked_gae(b["uav_reward"], b["uav_value"], b["uav_acted"], cfg.gamma,
                                  cfg.gae_lambda)
        # UGV samples are whole (slot, world) pairs, since E-Comm needs every UGV of the
        # world; the loss is weighted by which UGVs decided. One host sync per iteration.
        flat = lambda x: x.flatten(0, 1)  # noqa: E731
        ugv_rows = flat(b["ugv_acted"]).any(dim=1).nonzero().squeeze(1)
        uav_rows = flat(b["uav_acted"]).flatten(0, 1).nonzero().squeeze(1)
        ugv = {k: flat(b[k])[ugv_rows] for k in ("ugv_memory", "ugv_stop", "ugv_pos",
                                                   "ugv_can_release", "ugv_release",
                                                   "ugv_target", "ugv_logp", "ugv_value",
                                                   "ugv_acted")}
        ugv["adv"], ugv["ret"] = flat(adv_u)[ugv_rows], flat(ret_u)[ugv_rows]
        fl2 = lambda x: x.flatten(0, 2)  # noqa: E731
        uav = {k: fl2(b[k])[uav_rows] for k in ("uav_crop", "uav_vec", "uav_move", "uav_logp",
                                                  "uav_value")}
        uav["adv"], uav["ret"] = fl2(adv_v)[uav_rows], fl2(ret_v)[uav_rows]
        logs: dict[str, list[torch.Tensor]] = {}

        def log(prefix: str, d: dict, gn: torch.Tensor) -> None:
            for k, v in d.items():
                if k != "loss":
                    logs.setdefault(f"{prefix}_{k}", []).append(v.detach())
            logs.setdefault(f"{prefix}_grad_norm", []).append(gn.detach())

        any_ugv = ddp.sum_over_ranks(int(ugv_rows.numel()), self.device) > 0
        any_uav = ddp.sum_over_ranks(int(uav_rows.numel()), self.device) > 0
        for _ in range(cfg.epochs):
            if any_ugv:
                for idx in self._minibatches(ugv_rows.numel(), gen):
                    if self._skip_empty(idx, self.opt_ugv, self.ugv):
                        continue
                    mb = {k: v[idx] for k, v in ugv.items()}
                    weight = mb["ugv_acted"].float()
                    obs = {"ugv_memory": mb["ugv_memory"], "ugv_stop": mb["ugv_stop"],
                           "ugv_pos": mb["ugv_pos"]}
                    with self._autocast():
                        logp, ent, value = self.ugv.evaluate(obs, mb["ugv_can_release"],
                                                             mb["ugv_release"], mb["ugv_target"])
                    d = ppo_loss(logp.float(), mb["ugv_logp"], _normalise(mb["adv"], weight),
                                 value.float(), mb["ugv_value"], mb["ret"], ent.float(), weight,
                                 cfg)
                    log("ugv", d, self._step(self.opt_ugv, self.ugv.parameters(), d["loss"]))
            if any_uav:
                for idx in self._minibatches(uav_rows.numel(), gen):
                    if self._skip_empty(idx, self.opt_uav, self.uav):
                        continue
                    mb = {k: v[idx] for k, v in uav.items()}
                    weight = torch.ones_like(mb["uav_logp"])
                    with self._autocast():
                        logp, ent, value = self.uav.evaluate(mb["uav_crop"], mb["uav_vec"],
                                                             mb["uav_move"])
                    d = ppo_loss(logp.float(), mb["uav_logp"], _normalise(mb["adv"], weight),
                                 value.float(), mb["uav_value"], mb["ret"], ent.float(), weight,
                                 cfg)
                    log("uav", d, self._step(self.opt_uav, self.uav.parameters(), d["loss"]))
        out = {k: torch.stack(v).mean() for k, v in logs.items()}
        out["ugv_samples"] = torch.tensor(float(b["ugv_acted"].sum()))
        out["uav_samples"] = torch.tensor(float(uav_rows.numel()))
        return out

    # --------------------------------------------------------------------- loop
    def state(self) -> dict:
        return {"ugv": self.ugv.state_dict(), "uav": self.uav.state_dict(),
                "opt_ugv": self.opt_ugv.state_dict(), "opt_uav": self.opt_uav.state_dict(),
                "iteration": self.iteration, "config": _jsonable(self.cfg),
                "history": self.history, "world_size": self.world_size}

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

    def train(self, progress: bool = True) -> list[dict]:
        """Run iterations until ``cfg.iterations`` or ``cfg.max_minutes``; SIGINT / SIGTERM
        end the run after the current iteration (a second one abandons it and keeps the
        last complete one), with the checkpoint saved and :attr:`interrupted` set to the
        signal. Returns the history (one row per iteration)."""
        from torch.utils.tensorboard import SummaryWriter
        from tqdm import tqdm

        cfg, env = self.cfg, self.env
        lead = self.rank == 0
        if lead:
            write_json(self.run_dir / "config.json",
                       {**_jsonable(cfg), "world_size": self.world_size})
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
        show = progress and lead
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
                    run.AboveBar(stdout) if show else stdout):
                try:
                    while self.iteration < cfg.iterations and not self._agree(stop.signum):
                        row = self._iterate(steps_per_iter)
                        if lead:
                            self._log(writer, row, agents)
                        boundary = self._snapshot()
                        elapsed = time.perf_counter() - t_start
                        per_it = elapsed / (self.iteration - first_it)
                        eta = run.eta_seconds(self.iteration, cfg.iterations, elapsed, per_it,
                                              cfg.max_minutes)
                        bar.update(1)
                        bar.set_postfix_str(
                            f"eta {run.fmt_duration(eta)}, λ={row['efficiency']:.3f}, "
                            f"ψ={row['collection_ratio']:.3f}, sps={row['world_steps_per_s']:.3g}")
                        if self.iteration % cfg.checkpoint_every == 0:
                            self.save(boundary)
                        late = bool(cfg.max_minutes) and elapsed > 60 * cfg.max_minutes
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

    def _agree(self, signum: int | None) -> bool:
        """Whether any rank was interrupted (every rank stops at the same iteration)."""
        return ddp.sum_over_ranks(int(signum is not None), self.device) > 0

    def _iterate(self, steps_per_iter: int) -> dict:
        """One training iteration; appends and returns its history row."""
        cfg, it = self.cfg, self.iteration
        # Seeds per iteration: a resumed run repeats exactly what it would have done.
        # Sampling seeds are offset by rank; the env seed is not (world_offset
        # already gives each rank its own worlds).
        torch.manual_seed(cfg.seed * 1_000_003 + it + 104_729 * self.rank)
        gen = torch.Generator().manual_seed(cfg.seed * 7_919 + it + 15_485_863 * self.rank)
        t0 = time.perf_counter()
        metrics = self.rollout()
        t1 = time.perf_counter()
        losses = self.update(gen)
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
            row["param_spread"] = ddp.parameter_spread([self.ugv, self.uav], self.device)
        self.history.append(row)
        self.iteration = it + 1
        return row

    def _snapshot(self) -> dict:
        """A copy of :meth:`state` that later updates do not change."""
        return _clone(self.state())

    def _restore(self, snap: dict) -> None:
        """Put the weights, optimiser states, iteration and history of ``snap`` back."""
        self.ugv.load_state_dict(snap["ugv"])
        self.uav.load_state_dict(snap["uav"])
        self.opt_ugv.load_state_dict(snap["opt_ugv"])
        self.opt_uav.load_state_dict(snap["opt_uav"])
        self.iteration = snap["iteration"]
        self.history = list(snap["history"])

    def _log(self, writer, row: dict, agents: int) -> None:
        it = row["iteration"]
        names = {"efficiency": "lambda_efficiency", "collection_ratio": "psi_collection",
                 "fairness": "xi_fairness", "cooperation": "zeta_cooperation",
                 "energy_ratio": "beta_energy"}
        for k in METRIC_KEYS:
            writer.add_scalar(f"charts/{names[k]}", row[k], it)
        writer.add_scalar("charts/episode_return_ugv", row["return_ugv"], it)
        writer.add_scalar("charts/episode_return_uav", row["return_uav"], it)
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


def _jsonable(cfg: TrainConfig) -> dict:
    return json.loads(json.dumps(asdict(cfg), default=str))
