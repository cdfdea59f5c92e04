"""IPPO for UGVs and UAVs (paper eq. 2, 15, 16; Algorithm 1), everything on the device.

One iteration = one T-slot episode in every world (the worlds reset together inside the
last step): rollout, GAE, then up to J epochs of minibatch updates with separate
optimisers for the UGV and UAV parameters (shared within each agent type). A UGV
contributes a transition only where it decided (it was idle); the data its UAVs bring
back (eq. 12) arrives when they return and is credited to that release decision by the
masked GAE below. Likewise a UAV contributes only the slots it flew, and each of its
flights is its own segment. The critics predict returns in running standard units
(:mod:`.value_norm`); advantages are normalised over the whole batch. The PPO maths is in
:mod:`.ppo`; the loop around this learner (checkpoints, resume, logging) in :mod:`.loop`.
"""

from __future__ import annotations

import math
from dataclasses import asdict

import torch
from torch import nn

from garl_warp.env import make_env
from garl_warp.maps import load_map
from garl_warp.models import UAVPolicy, UGVGraph
from garl_warp.models.registry import build_ugv_policy
from garl_warp.models.ugv_base import UGVActorCritic

from . import distributed as ddp
from . import run
from .config import TrainConfig
from .learner import Learner
from .ppo import flight_ends, masked_gae, normalise_advantages, ppo_loss
from .value_norm import ReturnNormaliser


def make_policies(env, cfg: TrainConfig) -> tuple[UGVActorCritic, UAVPolicy]:
    """The UGV policy of ``cfg.method`` (from the method registry) and the UAV policy for
    ``env``, on the env's device."""
    ugv = build_ugv_policy(cfg.method, UGVGraph.from_env(env), env.num_ugvs, cfg).to(env.device)
    uav = UAVPolicy(env.cfg.crop_cells, data_norm=env.cfg.data_max,
                    dist=cfg.uav_dist).to(env.device)
    return ugv, uav


class IPPO(Learner):
    """The IPPO learner of ``cfg.method``'s UGV policy and the UAV policy (module docstring):
    env, policies, optimisers, return normalisers and the rollout buffer, built once."""

    def __init__(self, cfg: TrainConfig, rank: int = 0, world_size: int = 1):
        super().__init__(cfg, rank, world_size)
        env_kw = {k: v for k, v in asdict(cfg.env).items()}
        the_map = load_map(cfg.map)
        run.check_memory(cfg, the_map.num_stops, the_map.num_sensors)
        try:
            # Each rank owns worlds [rank * W, (rank + 1) * W) of the whole run.
            self.env = make_env(the_map, num_worlds=cfg.num_worlds, device=cfg.device,
                                seed=cfg.seed, validate=False,
                                world_offset=rank * cfg.num_worlds, **env_kw)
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
    def rollout(self, iteration: int) -> dict[str, torch.Tensor]:
        """One episode into the buffer, with each decision's log-prob and value
        (:meth:`.learner.Learner.rollout`)."""
        env, b, T = self.env, self.buf, self.env.cfg.episode_slots
        W, N = env.num_worlds, env.num_uavs
        obs = env.reset(episode=iteration)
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

    def update(self, iteration: int, gen: torch.Generator) -> dict[str, torch.Tensor]:
        """GAE over the buffer, then up to ``cfg.epochs`` passes of minibatch PPO steps per
        agent type, minibatches drawn from ``gen`` (:meth:`.learner.Learner.update`)."""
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
        adv_u = normalise_advantages(adv_u, ugv_acted.float())
        adv_v = normalise_advantages(adv_v, uav_acted.float())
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

    # -------------------------------------------------------------------- state
    def state_dict(self) -> dict:
        """Both policies, their Adam states and both return normalisers (the rollout
        buffer is refilled every iteration)."""
        return {"ugv": self.ugv.state_dict(), "uav": self.uav.state_dict(),
                "opt_ugv": self.opt_ugv.state_dict(), "opt_uav": self.opt_uav.state_dict(),
                "ugv_norm": self.ugv_norm.state_dict(), "uav_norm": self.uav_norm.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.ugv.load_state_dict(state["ugv"])
        self.uav.load_state_dict(state["uav"])
        self.opt_ugv.load_state_dict(state["opt_ugv"])
        self.opt_uav.load_state_dict(state["opt_uav"])
        self.ugv_norm.load_state_dict(state["ugv_norm"])
        self.uav_norm.load_state_dict(state["uav_norm"])

    def networks(self) -> list[nn.Module]:
        return [self.ugv, self.uav]
