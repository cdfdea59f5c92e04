"""IPPO for UGVs and UAVs (paper eq. 2, 15, 16; Algorithm 1), everything on the device.

One iteration = one T-slot episode in every world (the worlds reset together inside the
last step): rollout, GAE, then up to J epochs of minibatch updates with separate
optimisers for the UGV and UAV parameters (shared within each agent type). A UGV
contributes a transition only where it decided (it was idle); the data its UAVs bring
back (eq. 12) arrives when they return and is credited to that release decision by the
masked GAE below. Likewise a UAV contributes only the slots it flew, and each of its
flights is its own segment. The critics predict returns in running standard units
(:mod:`.value_norm`); advantages are normalised over the whole batch.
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
from garl_warp.io import remove_stale_temps, write_json
from garl_warp.maps import load_map
from garl_warp.metrics import EPISODE_METRICS
from garl_warp.models import UAVPolicy, UGVGraph
from garl_warp.models.registry import build_ugv_policy
from garl_warp.models.ugv_base import UGVActorCritic

from . import distributed as ddp
from . import run
from .checkpoint import load_checkpoint, save_checkpoint
from .config import TrainConfig
from .value_norm import ReturnNormaliser

BEST_CHECKPOINT = "best.pt"


def masked_gae(rewards: torch.Tensor, values: torch.Tensor, acted: torch.Tensor,
               last_value: torch.Tensor, gamma: float, lam: float,
               segment_end: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """GAE over each agent's own decisions, for one whole episode.

    The reward an agent receives at slot t belongs to its latest decision at or before t,
    so rewards are accumulated backwards until a decision is met. The last decision
    bootstraps from ``last_value`` (the value of the observation after slot T; zeros make
    the end terminal). A decision with ``segment_end`` set ends its segment: it bootstraps
    from the value of the next slot's observation (``values[t + 1]``, or ``last_value``
    after the last slot) instead of the agent's next decision, and no advantage flows back
    across it.

    Shapes: rewards, values, acted, segment_end (T, ...); last_value (...) -> advantages,
    returns (T, ...), zero where the agent did not act.
    """
    adv = torch.zeros_like(values)
    acc = torch.zeros_like(values[0])
    next_v = last_value.to(values.dtype)
    next_adv = torch.zeros_like(values[0])
    zero = torch.zeros_like(values[0])
    T = rewards.shape[0]
    for t in range(T - 1, -1, -1):
        acc = acc + rewards[t]
        m = acted[t]
        nv, na = next_v, next_adv
        if segment_end is not None:
            after = values[t + 1] if t + 1 < T else last_value.to(values.dtype)
            nv = torch.where(segment_end[t], after, nv)
            na = torch.where(segment_end[t], zero, na)
        delta = acc + gamma * nv - values[t]
        a = delta + gamma * lam * na
        adv[t] = torch.where(m, a, zero)
        next_v = torch.where(m, values[t], next_v)
        next_adv = torch.where(m, a, next_adv)
        acc = torch.where(m, zero, acc)
    return adv, torch.where(acted, adv + values, torch.zeros_like(values))


def flight_ends(acted: torch.Tensor) -> torch.Tensor:
    """Slots where a UAV flew and does not fly in the next one (the last slot counts when
    it flew). Shapes: acted (T, W, N) bool -> (T, W, N) bool."""
    nxt = torch.cat([acted[1:], torch.zeros_like(acted[:1])])
    return acted & ~nxt


def ppo_loss(logp: torch.Tensor, old_logp: torch.Tensor, adv: torch.Tensor,
             value: torch.Tensor, old_value: torch.Tensor, ret: torch.Tensor,
             entropy: torch.Tensor, weight: torch.Tensor, cfg: TrainConfig) -> dict:
    """Eq. 2 with the clipped ratio (eq. 15) and clipped value loss (eq. 16), averaged over
    the entries where ``weight`` is 1. ``value``, ``old_value`` and ``ret`` are in the
    same (normalised) units; ``adv`` is already normalised."""
    n = weight.sum().clamp(min=1.0)
    ratio = (logp - old_logp).exp()
    pg = -torch.min(ratio * adv, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * adv)
    vf = (value - ret) ** 2
    if cfg.value_clip > 0:
        v_clip = old_value + (value - old_value).clamp(-cfg.value_clip, cfg.value_clip)
        vf = torch.max(vf, (v_clip - ret) ** 2)
    pol = (pg * weight).sum() / n
    val = (vf * weight).sum() / n
    ent = (entropy * weight).sum() / n
    with torch.no_grad():
        kl = (((ratio - 1) - (logp - old_logp)) * weight).sum() / n
        clipfrac = (((ratio - 1).abs() > cfg.clip).float() * weight).sum() / n
        var = (((ret - (ret * weight).sum() / n) ** 2) * weight).sum() / n
        explained = 1 - (((ret - value) ** 2) * weight).sum() / n / var.clamp(min=1e-8)
    return {"loss": pol + cfg.vf_coef * val - cfg.ent_coef * ent, "policy": pol, "value": val,
            "entropy": ent, "kl": kl, "clipfrac": clipfrac, "explained_var": explained}


def _normalise(adv: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Advantages in standard units over the entries where ``weight`` is 1 (pooled over
    ranks when distributed); the others are left as zeros."""
    s = ddp.sum_tensor(torch.stack([(adv * weight).sum(), (adv ** 2 * weight).sum(),
                                    weight.sum()]))
    n = s[2].clamp(min=1.0)
    mean = s[0] / n
    std = (s[1] / n - mean ** 2).clamp(min=0.0).sqrt()
    return torch.where(weight > 0, (adv - mean) / (std + 1e-8), torch.zeros_like(adv))


def make_policies(env, cfg: TrainConfig) -> tuple[UGVActorCritic, UAVPolicy]:
    """The UGV policy of ``cfg.method`` (from the method registry) and the UAV policy for
    ``env``, on the env's device."""
    ugv = build_ugv_policy(cfg.method, UGVGraph.from_env(env), env.num_ugvs, cfg).to(env.device)
    uav = UAVPolicy(env.cfg.crop_cells, data_norm=env.cfg.data_max,
                    dist=cfg.uav_dist).to(env.device)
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
        self.opt_ugv = torch.optim.Adam(self.ugv.parameters(), lr=cfg.lr_ugv, eps=1e-5,
                                        weight_decay=cfg.weight_decay)
        self.opt_uav = torch.optim.Adam(self.uav.parameters(), lr=cfg.lr_uav, eps=1e-5,
                                        weight_decay=cfg.weight_decay)
        self.ugv_norm = ReturnNormaliser(cfg.value_norm_decay).to(self.device)
        self.uav_norm = ReturnNormaliser(cfg.value_norm_decay).to(self.device)
        self.iteration = 0
        self.history: list[dict] = []
        self.best_lambda = -math.inf
        self.interrupted: int | None = None
        if resume_state is not None:
            self.ugv.load_state_dict(resume_state["ugv"])
            self.uav.load_state_dict(resume_state["uav"])
            self.ugv_norm.load_state_dict(resume_state["ugv_norm"])
            self.uav_norm.load_state_dict(resume_state["uav_norm"])
            self.best_lambda = float(resume_state["best_lambda"])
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

        # A dict of (T, W, agents, ...) tensors: a policy with extra per-agent inputs or
        # state adds its own keys here and in ``rollout``.
        self.buf = {
            "time_left": z(T, W), "ugv_last_value": z(W, U), "uav_last_value": z(W, N),
            "ugv_memory": z(T, W, U, B), "ugv_stop": z(T, W, U, dtype=torch.int32),
            "ugv_pos": z(T, W, U, 2), "ugv_can_release": z(T, W, U, dtype=torch.bool),
            "ugv_target_mask": z(T, W, U, B, dtype=torch.bool),
            "ugv_logp": z(T, W, U), "ugv_value": z(T, W, U), "ugv_reward": z(T, W, U),
            "ugv_acted": z(T, W, U, dtype=torch.bool),
            "uav_crop": z(T, W, N, 3, S, S, dtype=crop_dtype), "uav_vec": z(T, W, N, 6),
            "uav_move": z(T, W, N, 2), "uav_logp": z(T, W, N), "uav_value": z(T, W, N),
            "uav_reward": z(T, W, N), "uav_acted": z(T, W, N, dtype=torch.bool),
        }
        # The UGV policy's actions and its recurrent state entering each slot (none for a
        # feed-forward policy): whatever the method, the trainer stores and replays them.
        for k in self.ugv.action_keys():
            self.buf[f"ugv_{k}"] = z(T, W, U, dtype=torch.long)
        for k, shape in self.ugv.state_shapes().items():
            self.buf[f"ugv_state_{k}"] = z(T, W, U, *shape)

    def _autocast(self):
        use = self.cfg.amp and self.device.type == "cuda"
        return torch.autocast("cuda", dtype=torch.bfloat16, enabled=use)

    # ------------------------------------------------------------------ rollout
    @torch.no_grad()
    def rollout(self) -> dict:
        env, b, T = self.env, self.buf, self.env.cfg.episode_slots
        W, N = env.num_worlds, env.num_uavs
        obs = env.reset(episode=self.iteration)
        state = self.ugv.initial_state(W, env.num_ugvs)
        for t in range(T):
            can_release, target_mask = env.info["ugv_can_release"], env.info["ugv_target_mask"]
            for k in ("time_left", "ugv_memory", "ugv_stop", "ugv_pos", "uav_crop", "uav_vec"):
                b[k][t].copy_(obs[k])
            b["ugv_can_release"][t].copy_(can_release)
            b["ugv_target_mask"][t].copy_(target_mask)
            for k, v in state.items():
                b[f"ugv_state_{k}"][t].copy_(v)
            with self._autocast():
                a_ugv, lp_ugv, v_ugv, carried = self.ugv.act(obs, can_release, state,
                                                              target_mask=target_mask)
                move, lp_uav, v_uav = self.uav.act(obs["uav_crop"].flatten(0, 1),
                                                   obs["uav_vec"].flatten(0, 1))
            for k, v in a_ugv.items():
                b[f"ugv_{k}"][t] = v
            b["ugv_logp"][t] = lp_ugv.float()
            b["ugv_value"][t] = self.ugv_norm.denormalise(v_ugv.float())
            move = move.float().view(W, N, 2)
            b["uav_move"][t] = move
            b["uav_logp"][t] = lp_uav.float().view(W, N)
            b["uav_value"][t] = self.uav_norm.denormalise(v_uav.float().view(W, N))
            obs, rew, term, _, info = env.step({"ugv_release": a_ugv["release"],
                                                "ugv_target": a_ugv["target"],
                                                "uav_move": move})
            b["ugv_reward"][t].copy_(rew["ugv"])
            b["uav_reward"][t].copy_(rew["uav"])
            b["ugv_acted"][t].copy_(info["ugv_acted"])
            b["uav_acted"][t].copy_(info["uav_acted"])
            state = self.ugv.reset_state(carried, info["done"])  # worlds that reset start afresh
        # The last step ended every world's episode: its metrics are in info["episode"] and
        # the observation each world ended in (before the automatic reset) in final_obs.
        if self.cfg.bootstrap_end:
            final = info["final_obs"]
            with self._autocast():
                _, _, v_ugv, _ = self.ugv.act(final, torch.zeros_like(can_release), carried)
                _, _, v_uav = self.uav.act(final["uav_crop"].flatten(0, 1),
                                           final["uav_vec"].flatten(0, 1))
            b["ugv_last_value"].copy_(self.ugv_norm.denormalise(v_ugv.float()))
            b["uav_last_value"].copy_(self.uav_norm.denormalise(v_uav.float().view(W, N)))
        else:
            b["ugv_last_value"].zero_()
            b["uav_last_value"].zero_()
        return {k: v.clone() for k, v in info["episode"].items()}

    # ------------------------------------------------------------------- update
    def _minibatch_count(self, samples: int, size: int) -> int:
        """ceil(all ranks' samples / size), within [1, max_minibatches]: the same on every
        rank, so every rank takes the same number of optimiser steps."""
        total = ddp.sum_over_ranks(samples, self.device)
        return max(1, min(self.cfg.max_minibatches, math.ceil(total / size)))

    def _minibatches(self, n: int, count: int, gen: torch.Generator):
        """``count`` disjoint random index sets over ``n`` rows (some may be empty when n
        is small)."""
        perm = torch.randperm(n, generator=gen, device="cpu").to(self.device)
        size = max(1, math.ceil(n / count))
        for i in range(count):
            yield perm[i * size:(i + 1) * size]

    def _step(self, opt, params, loss) -> torch.Tensor:
        params = list(params)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        ddp.average_gradients(params)
        norm = nn.utils.clip_grad_norm_(params, self.cfg.max_grad_norm)
        opt.step()
        return norm

    def _fit(self, prefix: str, model: nn.Module, opt, data: dict, rows: int, samples: int,
             loss_of, gen: torch.Generator, logs: dict) -> None:
        """Up to ``cfg.epochs`` passes of minibatch steps over ``data`` (a dict of tensors
        with ``rows`` rows); stops early once a minibatch's KL (before its step, averaged
        over ranks) exceeds 1.5 x ``cfg.target_kl``. ``loss_of(minibatch)`` -> ppo_loss."""
        cfg = self.cfg
        if ddp.sum_over_ranks(rows, self.device) == 0:
            return
        count = self._minibatch_count(samples, getattr(cfg, f"{prefix}_minibatch_size"))
        steps, stopped = 0, False
        for _ in range(cfg.epochs):
            for idx in self._minibatches(rows, count, gen):
                d = loss_of({k: v[idx] for k, v in data.items()}) if idx.numel() else None
                if cfg.target_kl > 0:
                    kl = d["kl"] if d is not None else torch.zeros((), device=self.device)
                    if ddp.mean_scalar(kl) > 1.5 * cfg.target_kl:
                        stopped = True
                        break
                if d is None:
                    # An empty minibatch still joins the gradient all-reduce (with zero
                    # gradients) under several ranks, so that every rank steps alike.
                    if self.world_size > 1:
                        self._step(opt, model.parameters(),
                                   sum((p * 0).sum() for p in model.parameters()))
                    continue
                gn = self._step(opt, model.parameters(), d["loss"])
                steps += 1
                for k, v in d.items():
                    if k != "loss":
                        logs.setdefault(f"{prefix}_{k}", []).append(v.detach())
                logs.setdefault(f"{prefix}_grad_norm", []).append(gn.detach())
            if stopped:
                break
        logs[f"{prefix}_steps"] = [torch.tensor(float(steps))]
        logs[f"{prefix}_minibatches"] = [torch.tensor(float(count))]
        logs[f"{prefix}_early_stop"] = [torch.tensor(float(stopped))]

    def update(self, gen: torch.Generator) -> dict:
        cfg, b = self.cfg, self.buf
        ugv_acted, uav_acted = b["ugv_acted"], b["uav_acted"]
        adv_u, ret_u = masked_gae(b["ugv_reward"], b["ugv_value"], ugv_acted,
                                  b["ugv_last_value"], cfg.gamma if cfg.ugv_gamma is None
                                  else cfg.ugv_gamma, cfg.gae_lambda)
        ends = flight_ends(uav_acted) if cfg.uav_flight_segments else None
        adv_v, ret_v = masked_gae(b["uav_reward"], b["uav_value"], uav_acted,
                                  b["uav_last_value"], cfg.gamma, cfg.gae_lambda, ends)
        # Value targets in running standard units (statistics updated with this batch);
        # advantages normalised over the whole batch, as the authors do.
        self.ugv_norm.update(ret_u[ugv_acted])
        self.uav_norm.update(ret_v[uav_acted])
        adv_u = _normalise(adv_u, ugv_acted.float())
        adv_v = _normalise(adv_v, uav_acted.float())
        # UGV samples are whole (slot, world) pairs, since E-Comm needs every UGV of the
        # world; the loss is weighted by which UGVs decided.
        flat = lambda x: x.flatten(0, 1)  # noqa: E731
        ugv_rows = flat(ugv_acted).any(dim=1).nonzero().squeeze(1)
        uav_rows = flat(uav_acted).flatten(0, 1).nonzero().squeeze(1)
        ugv_keys = ["time_left", "ugv_memory", "ugv_stop", "ugv_pos", "ugv_can_release",
                    "ugv_target_mask", "ugv_logp", "ugv_acted"]
        ugv_keys += [k for k in b if k.startswith("ugv_state_")]
        ugv_keys += [f"ugv_{k}" for k in self.ugv.action_keys()]
        ugv = {k: flat(b[k])[ugv_rows] for k in ugv_keys}
        ugv["adv"] = flat(adv_u)[ugv_rows]
        ugv["ret"] = self.ugv_norm.normalise(flat(ret_u)[ugv_rows])
        ugv["old_value"] = self.ugv_norm.normalise(flat(b["ugv_value"])[ugv_rows])
        fl2 = lambda x: x.flatten(0, 2)  # noqa: E731
        uav = {k: fl2(b[k])[uav_rows] for k in ("uav_crop", "uav_vec", "uav_move", "uav_logp")}
        uav["adv"] = fl2(adv_v)[uav_rows]
        uav["ret"] = self.uav_norm.normalise(fl2(ret_v)[uav_rows])
        uav["old_value"] = self.uav_norm.normalise(fl2(b["uav_value"])[uav_rows])

        def ugv_loss(mb: dict) -> dict:
            obs = {k: mb[k] for k in ("time_left", "ugv_memory", "ugv_stop", "ugv_pos")}
            actions = {k: mb[f"ugv_{k}"] for k in self.ugv.action_keys()}
            state = {k[len("ugv_state_"):]: v for k, v in mb.items() if k.startswith("ugv_state_")}
            with self._autocast():
                logp, ent, value, aux = self.ugv.evaluate(obs, mb["ugv_can_release"], actions,
                                                          state, mb["ugv_target_mask"])
            d = ppo_loss(logp.float(), mb["ugv_logp"], mb["adv"], value.float(),
                         mb["old_value"], mb["ret"], ent.float(), mb["ugv_acted"].float(), cfg)
            # A method's own auxiliary loss (AE-Comm's reconstruction; zero for the others).
            d["aux"] = aux.float()
            d["loss"] = d["loss"] + d["aux"]
            return d

        def uav_loss(mb: dict) -> dict:
            with self._autocast():
                logp, ent, value = self.uav.evaluate(mb["uav_crop"], mb["uav_vec"], mb["uav_move"])
            return ppo_loss(logp.float(), mb["uav_logp"], mb["adv"], value.float(),
                            mb["old_value"], mb["ret"], ent.float(),
                            torch.ones_like(mb["uav_logp"]), cfg)

        logs: dict[str, list[torch.Tensor]] = {}
        n_ugv = int(ugv_acted.sum())
        self._fit("ugv", self.ugv, self.opt_ugv, ugv, int(ugv_rows.numel()), n_ugv, ugv_loss,
                  gen, logs)
        self._fit("uav", self.uav, self.opt_uav, uav, int(uav_rows.numel()),
                  int(uav_rows.numel()), uav_loss, gen, logs)
        out = {k: torch.stack(v).float().mean() for k, v in logs.items()}
        out["ugv_samples"] = torch.tensor(float(n_ugv))
        out["uav_samples"] = torch.tensor(float(uav_rows.numel()))
        out["ugv_return_std"], out["uav_return_std"] = self.ugv_norm.std, self.uav_norm.std
        return out

    # --------------------------------------------------------------------- loop
    def state(self) -> dict:
        return {"ugv": self.ugv.state_dict(), "uav": self.uav.state_dict(),
                "opt_ugv": self.opt_ugv.state_dict(), "opt_uav": self.opt_uav.state_dict(),
                "ugv_norm": self.ugv_norm.state_dict(), "uav_norm": self.uav_norm.state_dict(),
                "best_lambda": self.best_lambda, "iteration": self.iteration,
                "config": _jsonable(self.cfg), "history": self.history,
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
        self.keep_best()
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
        self.ugv_norm.load_state_dict(snap["ugv_norm"])
        self.uav_norm.load_state_dict(snap["uav_norm"])
        self.best_lambda = snap["best_lambda"]
        self.iteration = snap["iteration"]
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


def _jsonable(cfg: TrainConfig) -> dict:
    return json.loads(json.dumps(asdict(cfg), default=str))
