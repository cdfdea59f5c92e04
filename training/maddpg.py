"""MADDPG (Lowe et al. 2017) for the UGVs and the UAVs, with proportional prioritised
replay (Schaul et al. 2016) on the device: the paper's §V-D baseline.

One iteration = one T-slot episode in every world with the exploring actors (UGV: hard
Gumbel-softmax draws of release and target, i.e. samples of the masked softmaxes; UAV:
bounded move plus Gaussian noise), written straight into the replay ring; then the semi-MDP returns of the
new episodes and their insertion at maximum priority; then ceil(W T / update_every)
gradient steps. Each step draws a prioritised batch per agent type and updates, in turn,
the type's centralised critic (importance-weighted TD loss), its actor (the critic's value
of the actor's action with every other agent's action taken from the buffer, Lowe et al.
eq. 5) and the Polyak targets of all four networks.

Parameters are shared within each agent type; the critic of a type is told whose value it
computes by a one-hot of the agent's index and by features of that agent's own
observation. The loop, logging, checkpoints and resume are the shared training loop's
(:mod:`.loop`).
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict

import torch
import torch.nn.functional as F
from torch import nn

from garl_warp.env import make_env
from garl_warp.models import MemoryFeature, UGVGraph
from garl_warp.models.maddpg import (
    NEG,
    MADDPGCritic,
    MADDPGUAVActor,
    MADDPGUGVActor,
    ugv_choice,
)
from garl_warp.models.uav_encoder import UAVEncoder

from .checkpoint import load_weights
from .config import TrainConfig
from .learner import Learner
from .ppo import flight_ends
from .replay import EpisodeReplay, PrioritizedSampler, semi_mdp_targets
from .value_norm import ReturnNormaliser


def make_actors(env, cfg: TrainConfig) -> tuple[MADDPGUGVActor, MADDPGUAVActor]:
    """The UGV and UAV actors for ``env``, on its device."""
    ugv = MADDPGUGVActor(UGVGraph.from_env(env, cfg.ugv_memory_scale), cfg.hidden, cfg.mc_layers,
                         env.cfg.ugv_max_travel).to(env.device)
    uav = MADDPGUAVActor(env.cfg.crop_cells, data_norm=env.cfg.data_max,
                         hidden=cfg.hidden).to(env.device)
    return ugv, uav


def joint_state(env) -> torch.Tensor:
    """The critics' joint state of every world, from the env's true state: remaining data
    per sensor (fraction of d0), UGV positions and waiting flags, UAV positions, battery,
    released flags and slots left in the window, and the fraction of the episode gone.

    Shapes: -> (W, P + 3U + 5N + 1).
    """
    s, cfg = env.state, env.cfg
    scale = float(max(env.static.width, env.static.height))
    W = env.num_worlds
    return torch.cat([
        s["sensor_data"].float() / s["sensor_data0"].float().clamp(min=1e-6),
        s["ugv_pos"].float().reshape(W, -1) / scale,
        s["ugv_waiting"].float(),
        s["uav_pos"].float().reshape(W, -1) / scale,
        s["uav_energy"].float() / cfg.uav_battery,
        s["uav_released"].float(),
        s["uav_window"].float() / cfg.release_slots,
        (s["t"].float() / cfg.episode_slots).unsqueeze(-1),
    ], dim=-1)


def ugv_env_action(choice: torch.Tensor, stop: torch.Tensor, num_stops: int) -> dict:
    """Choice index (index B = release, b < B = drive to stop b) -> env action fields."""
    release = choice == num_stops
    return {"ugv_release": release.long(),
            "ugv_target": torch.where(release, stop.long(), choice)}


def ugv_entropy(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Entropy of the UGV actor's two draws (:func:`ugv_choice`): the release Bernoulli
    sigmoid(l_release) where a release is allowed (0 where not) plus the softmax over the
    allowed targets, nats.

    Shapes: logits, mask (M, B + 1) -> (M,).
    """
    rel = logits[:, -1]
    p = torch.sigmoid(rel)
    h_rel = (F.softplus(rel) - p * rel) * mask[:, -1]  # -p log p - (1-p) log(1-p)
    logp = torch.log_softmax(logits[:, :-1].masked_fill(~mask[:, :-1], NEG), -1)
    h_tgt = -(logp.exp() * logp).masked_fill(~mask[:, :-1], 0.0).sum(-1)
    return h_rel + h_tgt


def uav_squash(pre: torch.Tensor, bound: str) -> torch.Tensor:
    """The UAV actor's move of its output ``pre`` (M, 2) -> (M, 2), within the unit square
    (``square``: tanh per axis) or the unit disc (``disc``: p tanh(|p|) / |p|, whose
    direction keeps its gradient when the length saturates); MADDPGConfig.uav_bound."""
    if bound == "square":
        return torch.tanh(pre)
    r = pre.norm(dim=-1, keepdim=True).clamp_min(1e-6)
    return pre * (torch.tanh(r) / r)


def uav_explore(move: torch.Tensor, noise: float, bound: str) -> torch.Tensor:
    """``move`` (M, 2) plus Gaussian noise of std ``noise``, back inside the bound: each
    axis clipped to [-1, 1] (``square``) or the move scaled onto the unit disc where it
    leaves it (``disc``), so what the replay stores is what the env executes."""
    move = move + noise * torch.randn_like(move)
    if bound == "square":
        return move.clamp(-1, 1)
    return move / move.norm(dim=-1, keepdim=True).clamp_min(1.0)


@torch.no_grad()
def polyak(target: nn.Module, online: nn.Module, tau: float) -> None:
    """theta' <- theta' + tau (theta - theta') for every parameter (one batched op each
    for the difference, the scaling and the sum)."""
    tps, ps = list(target.parameters()), list(online.parameters())
    if len(tps) != len(ps):
        raise ValueError(f"polyak: {len(tps)} target parameters, {len(ps)} online ones")
    torch._foreach_add_(tps, torch._foreach_mul(torch._foreach_sub(ps, tps), tau))


class MADDPG(Learner):
    """The MADDPG learner (module docstring): env, actors, critics, targets, optimisers and
    the replay, built once."""

    def __init__(self, cfg: TrainConfig, rank: int = 0, world_size: int = 1):
        super().__init__(cfg, rank, world_size)
        if cfg.method != "maddpg":
            raise ValueError(f"MADDPG: TrainConfig.method must be 'maddpg', got {cfg.method!r}")
        if world_size > 1:
            raise ValueError("MADDPG trains in one process; run it without torchrun")
        m = cfg.maddpg
        if m.buffer_episodes < cfg.num_worlds:
            raise ValueError(f"MADDPGConfig.buffer_episodes ({m.buffer_episodes}) must be >= "
                             f"num_worlds ({cfg.num_worlds})")
        env_kw = {k: v for k, v in asdict(cfg.env).items()}
        self.env = env = make_env(cfg.map, num_worlds=cfg.num_worlds, device=cfg.device,
                                  seed=cfg.seed, validate=False, **env_kw)
        U, N, B = env.num_ugvs, env.num_uavs, env.num_stops
        self.ugv_actor, self.uav_actor = make_actors(env, cfg)
        state_dim = env.num_sensors + 3 * U + 5 * N + 1
        joint = U * (B + 1) + N * 3
        own_u, own_v = (B + 1, 3) if m.critic_own_action else (0, 0)
        graph = UGVGraph.from_env(env, cfg.ugv_memory_scale)
        self.ugv_critic = MADDPGCritic(state_dim + joint + U + own_u, cfg.hidden,
                                       MemoryFeature(graph), B).to(self.device)
        uav_enc = UAVEncoder(env.cfg.crop_cells, data_norm=env.cfg.data_max, hidden=cfg.hidden)
        self.uav_critic = MADDPGCritic(state_dim + joint + N + own_v, cfg.hidden, uav_enc,
                                       cfg.hidden).to(self.device)
        self.nets = {"ugv_actor": self.ugv_actor, "uav_actor": self.uav_actor,
                     "ugv_critic": self.ugv_critic, "uav_critic": self.uav_critic}
        self.targets = {k: copy.deepcopy(v).requires_grad_(False) for k, v in self.nets.items()}
        lr = {"ugv_actor": m.lr_actor, "uav_actor": m.lr_actor, "ugv_critic": m.lr_critic,
              "uav_critic": m.lr_critic}
        self.opts = {k: torch.optim.Adam(v.parameters(), lr=lr[k]) for k, v in self.nets.items()}
        self._tau = m.gumbel_tau  # the actor loss's temperature, set per iteration
        self._ent = m.ugv_entropy  # the UGV actor's entropy weight, set per iteration
        # Per agent type: the scale of its returns (MADDPGConfig.reward_norm).
        self.ret_norm = {k: ReturnNormaliser(cfg.value_norm_decay).to(self.device)
                         for k in ("ugv", "uav")}
        self._alloc(state_dim)

    def schedule(self, iteration: int) -> tuple[float, float, float]:
        """(Gumbel temperature, UAV noise std, UGV epsilon) at ``iteration`` (from 0):
        each falls linearly to its ``_final`` value at the last iteration where one is
        set."""
        m = self.cfg.maddpg
        return (self._lerp(iteration, m.gumbel_tau, m.gumbel_tau_final),
                self._lerp(iteration, m.uav_noise, m.uav_noise_final),
                self._lerp(iteration, m.ugv_epsilon, m.ugv_epsilon_final))

    def entropy_weight(self, iteration: int) -> float:
        """The UGV actor's entropy weight at ``iteration`` (from 0): ``ugv_entropy``,
        falling linearly to ``ugv_entropy_final`` at the last iteration where it is set."""
        m = self.cfg.maddpg
        return self._lerp(iteration, m.ugv_entropy, m.ugv_entropy_final)

    def _lerp(self, iteration: int, first: float, last: float | None) -> float:
        """``first`` at iteration 0, falling linearly to ``last`` at the run's last
        iteration; ``first`` throughout where ``last`` is None."""
        if last is None:
            return first
        frac = min(1.0, iteration / max(1, self.cfg.iterations - 1))
        return first + (last - first) * frac

    def warming_up(self, iteration: int) -> bool:
        """Whether ``iteration`` acts uniformly and takes no actor step (nor any critic
        step unless ``critic_warmup``; ``MADDPGConfig.warmup_iterations``)."""
        return iteration < self.cfg.maddpg.warmup_iterations

    def _alloc(self, state_dim: int) -> None:
        env, m = self.env, self.cfg.maddpg
        U, N, B, S = env.num_ugvs, env.num_uavs, env.num_stops, env.cfg.crop_cells
        # Half precision for the two large observation fields on CUDA (as the IPPO buffer).
        big = torch.float16 if self.device.type == "cuda" else torch.float32
        f32, i32, b8 = torch.float32, torch.int32, torch.bool
        spec = {
            "state": ((state_dim,), f32),
            "ugv_memory": ((U, B), big), "ugv_stop": ((U,), i32), "ugv_can_release": ((U,), b8),
            "ugv_action": ((U,), i32), "ugv_acted": ((U,), b8), "ugv_reward": ((U,), f32),
            "ugv_ret": ((U,), f32), "ugv_next": ((U,), i32), "ugv_disc": ((U,), f32),
            "uav_crop": ((N, 3, S, S), big), "uav_vec": ((N, 6), f32), "uav_move": ((N, 2), f32),
            "uav_acted": ((N,), b8), "uav_reward": ((N,), f32),
            "uav_ret": ((N,), f32), "uav_next": ((N,), i32), "uav_disc": ((N,), f32),
        }
        T = env.cfg.episode_slots
        self.replay = EpisodeReplay(m.buffer_episodes, T, spec, self.device)
        self.samplers = {
            "ugv": PrioritizedSampler(m.buffer_episodes * T * U, m.alpha, m.priority_eps, self.device),
            "uav": PrioritizedSampler(m.buffer_episodes * T * N, m.alpha, m.priority_eps, self.device),
        }

    # ------------------------------------------------------------------ rollout
    @torch.no_grad()
    def rollout(self, iteration: int) -> dict[str, torch.Tensor]:
        """One episode of the exploring actors into the replay ring, then its semi-MDP
        targets and its transitions at the largest priority
        (:meth:`.learner.Learner.rollout`)."""
        env, m, T = self.env, self.cfg.maddpg, self.env.cfg.episode_slots
        W, U, N, B = env.num_worlds, env.num_ugvs, env.num_uavs, env.num_stops
        f = self.replay.frames
        rows = self.replay.claim(W)
        obs = env.reset(episode=iteration)
        tau, noise, eps = self.schedule(iteration)
        uniform = self.warming_up(iteration)
        for t in range(T):
            can_release = env.info["ugv_can_release"]
            f["state"][rows, t] = joint_state(env)
            f["ugv_memory"][rows, t] = obs["ugv_memory"].to(f["ugv_memory"].dtype)
            f["ugv_stop"][rows, t] = obs["ugv_stop"].int()
            f["ugv_can_release"][rows, t] = can_release
            f["uav_crop"][rows, t] = obs["uav_crop"].to(f["uav_crop"].dtype)
            f["uav_vec"][rows, t] = obs["uav_vec"].float()
            logits, _ = self.ugv_actor(obs["ugv_memory"].flatten(0, 1), obs["ugv_stop"].flatten(),
                                       can_release.flatten())
            if uniform or eps > 0:
                # Every allowed choice alike (masked logits stay masked): the warm-up's
                # decision, and the ε-exploring UGVs' this slot. Warm-up moves are uniform
                # over the unit disc.
                flat = torch.where(logits > NEG / 2, 0.0, NEG)
                logits = flat if uniform else torch.where(
                    torch.rand_like(logits[:, :1]) < eps, flat, logits)
            choice = ugv_choice(logits, tau).argmax(-1).view(W, U)
            pre = self.uav_actor(obs["uav_crop"].flatten(0, 1), obs["uav_vec"].flatten(0, 1))
            if uniform:
                r = torch.rand_like(pre[:, :1]).sqrt()
                a = 2 * math.pi * torch.rand_like(pre[:, :1])
                move = torch.cat([r * a.cos(), r * a.sin()], -1).view(W, N, 2)
            else:
                move = uav_explore(uav_squash(pre, m.uav_bound), noise, m.uav_bound).view(W, N, 2)
            f["ugv_action"][rows, t] = choice.int()
            f["uav_move"][rows, t] = move
            obs, rew, _, _, info = env.step({**ugv_env_action(choice, obs["ugv_stop"], B),
                                             "uav_move": move})
            f["ugv_reward"][rows, t] = rew["ugv"]
            f["uav_reward"][rows, t] = rew["uav"]
            f["ugv_acted"][rows, t] = info["ugv_acted"]
            f["uav_acted"][rows, t] = info["uav_acted"]
        for kind, agents in (("ugv", U), ("uav", N)):
            acted = f[f"{kind}_acted"][rows]
            ret, nxt, disc = semi_mdp_targets(f[f"{kind}_reward"][rows], acted, m.gamma)
            if kind == "uav" and m.uav_flight_terminal:
                # A flight's last move ends its return (flight_ends takes slots first).
                end = flight_ends(acted.transpose(0, 1)).transpose(0, 1)
                nxt, disc = nxt.masked_fill(end, T), disc.masked_fill(end, 0.0)
            if m.reward_norm:
                self.ret_norm[kind].update(ret[acted])
            f[f"{kind}_ret"][rows], f[f"{kind}_next"][rows], f[f"{kind}_disc"][rows] = (
                ret, nxt.int(), disc)
            self.samplers[kind].insert(self.replay.item_index(rows, agents).flatten(), acted.flatten())
        # The last step ended every world's episode: its metrics are in info["episode"].
        return {k: v.clone() for k, v in info["episode"].items()}

    # ------------------------------------------------------------------- update
    def _joint(self, rows: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Stored joint actions at (rows, t): UGV one-hots (M, U, B + 1), zero for a UGV
        that did not decide; UAV [move, acted] (M, N, 3), zero for a UAV on board."""
        f, nb = self.replay.frames, self.env.num_stops + 1
        ugv = F.one_hot(f["ugv_action"][rows, t].long(), nb).float()
        ugv = ugv * f["ugv_acted"][rows, t].unsqueeze(-1)
        acted = f["uav_acted"][rows, t].float().unsqueeze(-1)
        return ugv, torch.cat([f["uav_move"][rows, t] * acted, acted], dim=-1)

    def _target_joint(self, rows: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The target actors' joint action at (rows, t), laid out as :meth:`_joint`; the
        target policies are deterministic (UGV: :func:`ugv_choice` deterministic; UAV: the
        noiseless move)."""
        f, env = self.replay.frames, self.env
        M, U, N, nb = rows.numel(), env.num_ugvs, env.num_uavs, env.num_stops + 1
        logits, _ = self.targets["ugv_actor"](f["ugv_memory"][rows, t].flatten(0, 1),
                                              f["ugv_stop"][rows, t].flatten(0, 1),
                                              f["ugv_can_release"][rows, t].flatten(0, 1))
        ugv = ugv_choice(logits, 1.0, deterministic=True).view(M, U, nb)
        ugv = ugv * f["ugv_acted"][rows, t].unsqueeze(-1)
        # The target UAV actor runs on the flying UAVs only: an on-board UAV's move is zeroed
        # anyway, and at the defaults about five in six (slot, UAV) rows are on board, so the
        # CNN over all M x N crops was most of a gradient step's time.
        flying = f["uav_acted"][rows, t]
        fr, ft = rows.unsqueeze(1).expand(M, N)[flying], t.unsqueeze(1).expand(M, N)[flying]
        fa = torch.arange(N, device=rows.device).expand(M, N)[flying]
        move = torch.zeros(M, N, 2, device=rows.device)
        move[flying] = uav_squash(self.targets["uav_actor"](f["uav_crop"][fr, ft, fa],
                                                            f["uav_vec"][fr, ft, fa]),
                                  self.cfg.maddpg.uav_bound).float()
        return ugv, torch.cat([move, flying.float().unsqueeze(-1)], dim=-1)

    def _own_obs(self, kind: str, rows, t, a) -> tuple[torch.Tensor, ...]:
        """The observation of agent ``a`` at (rows, t) that its critic encodes."""
        f = self.replay.frames
        if kind == "ugv":
            return (f["ugv_memory"][rows, t, a],)
        return f["uav_crop"][rows, t, a], f["uav_vec"][rows, t, a]

    def _critic_input(self, kind: str, state, ugv, uav, agent_onehot) -> torch.Tensor:
        """[state, joint UGV and UAV actions, one-hot] (M, in_dim), and with
        ``critic_own_action`` the agent's own action once more at a fixed place."""
        parts = [state, ugv.flatten(1), uav.flatten(1), agent_onehot]
        if self.cfg.maddpg.critic_own_action:
            # Shared parameters: without it the critic must pick its agent's action out of
            # the joint one by the one-hot, a product an MLP learns slowly.
            parts.append(((ugv if kind == "ugv" else uav) * agent_onehot.unsqueeze(-1)).sum(1))
        return torch.cat(parts, dim=-1)

    def _opt_step(self, name: str, loss: torch.Tensor) -> torch.Tensor:
        opt, params = self.opts[name], list(self.nets[name].parameters())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        norm = nn.utils.clip_grad_norm_(params, self.cfg.max_grad_norm)
        opt.step()
        return norm

    def _learn(self, kind: str, beta: float, actor: bool = True) -> dict:
        """One critic step and (``actor``) one actor step of agent type ``kind`` on a
        prioritised batch."""
        m, env, f = self.cfg.maddpg, self.env, self.replay.frames
        T = env.cfg.episode_slots
        agents = env.num_ugvs if kind == "ugv" else env.num_uavs
        sampler = self.samplers[kind]
        idx, w = sampler.sample(m.batch_size, beta)
        rows, t, a = self.replay.decode(idx, agents)
        nxt = f[f"{kind}_next"][rows, t, a].long().clamp(max=T - 1)
        ret, disc = f[f"{kind}_ret"][rows, t, a], f[f"{kind}_disc"][rows, t, a]
        if m.reward_norm:
            # Returns in the type's running scale: the critic's targets stay O(1) whatever
            # the reward's units (a scale only, so the bootstrap sum stays consistent).
            ret = ret / self.ret_norm[kind].std
        onehot = F.one_hot(a, agents).float()
        s = f["state"][rows, t]
        ja_ugv, ja_uav = self._joint(rows, t)
        own_obs = self._own_obs(kind, rows, t, a)
        with torch.no_grad():
            tu, tv = self._target_joint(rows, nxt)
            y = ret + disc * self.targets[f"{kind}_critic"](
                self._critic_input(kind, f["state"][rows, nxt], tu, tv, onehot),
                *self._own_obs(kind, rows, nxt, a))
        critic = self.nets[f"{kind}_critic"]
        q = critic(self._critic_input(kind, s, ja_ugv, ja_uav, onehot), *own_obs)
        td = q - y
        critic_loss = (w * td.pow(2)).mean()
        critic_norm = self._opt_step(f"{kind}_critic", critic_loss)
        sampler.update(idx, td)  # new priorities; the actor step draws nothing
        stats = {"critic": critic_loss.detach(), "q": q.detach().mean(),
                 "td_abs": td.detach().abs().mean(), "weight": w.mean(),
                 "critic_grad_norm": critic_norm.detach()}
        if not actor:
            return stats
        sel = onehot.unsqueeze(-1)
        bonus = 0.0
        if kind == "ugv":
            logits, mask = self.ugv_actor(f["ugv_memory"][rows, t, a], f["ugv_stop"][rows, t, a],
                                          f["ugv_can_release"][rows, t, a])
            own = ugv_choice(logits, self._tau)
            ja_ugv = ja_ugv * (1 - sel) + own.unsqueeze(1) * sel
            reg = logits.masked_fill(~mask, 0.0).pow(2).sum() / mask.sum()
            if self._ent > 0:
                bonus = self._ent * ugv_entropy(logits, mask).mean()
        else:
            pre = self.uav_actor(f["uav_crop"][rows, t, a], f["uav_vec"][rows, t, a])
            own = torch.cat([uav_squash(pre, m.uav_bound), torch.ones_like(pre[:, :1])], dim=-1)
            ja_uav = ja_uav * (1 - sel) + own.unsqueeze(1) * sel
            reg = pre.pow(2).mean()
        # The critic is frozen for the actor's loss: its gradients there would be thrown away
        # (the next critic step zeroes them), and frozen, the backward pass skips its
        # observation encoder (for a UAV a CNN), which does not depend on the actor.
        critic.requires_grad_(False)
        try:
            q_pi = critic(self._critic_input(kind, s, ja_ugv, ja_uav, onehot), *own_obs)
        finally:
            critic.requires_grad_(True)
        actor_loss = -q_pi.mean() + m.reg * reg - bonus
        actor_norm = self._opt_step(f"{kind}_actor", actor_loss)
        return {**stats, "actor": actor_loss.detach(), "actor_grad_norm": actor_norm.detach()}

    def gradient_step(self, beta: float, kinds: tuple[str, ...] = ("ugv", "uav"),
                      actors: bool = True) -> dict:
        """Learn each agent type in ``kinds`` once (critics, and actors where ``actors``),
        then move every target network."""
        out = {}
        for kind in kinds:
            out.update({f"{kind}_{k}": v for k, v in self._learn(kind, beta, actors).items()})
        for name, net in self.nets.items():
            polyak(self.targets[name], net, self.cfg.maddpg.tau)
        return out

    def beta(self, iteration: int) -> float:
        """Importance exponent of ``iteration`` (from 0), linear from beta0 (the first) to 1
        (iteration ``beta_iterations``, default the last) and 1 after."""
        m = self.cfg.maddpg
        span = (m.beta_iterations or self.cfg.iterations) - 1
        return min(1.0, m.beta0 + (1.0 - m.beta0) * iteration / max(1, span))

    def update(self, iteration: int, gen: torch.Generator) -> dict[str, torch.Tensor]:
        """ceil(W T / update_every) gradient steps. The draws use the device RNG, which the
        loop seeds per iteration; ``gen`` is not needed. One host sync: whether each agent
        type has any transition yet."""
        env, m = self.env, self.cfg.maddpg
        self._tau, noise, eps = self.schedule(iteration)
        self._ent = self.entropy_weight(iteration)
        warm = self.warming_up(iteration)
        kinds = () if warm and not m.critic_warmup else tuple(
            k for k in ("ugv", "uav") if float(self.samplers[k].count) > 0)
        steps = math.ceil(env.num_worlds * env.cfg.episode_slots / m.update_every)
        beta = self.beta(iteration)
        logs: dict[str, list[torch.Tensor]] = {}
        if kinds:
            for _ in range(steps):
                for k, v in self.gradient_step(beta, kinds, actors=not warm).items():
                    logs.setdefault(k, []).append(v)
        out = {k: torch.stack(v).mean() for k, v in logs.items()}
        out["beta"] = torch.tensor(beta)
        out["gumbel_tau"], out["uav_noise"] = torch.tensor(self._tau), torch.tensor(noise)
        out["ugv_epsilon"], out["ugv_entropy_weight"] = torch.tensor(eps), torch.tensor(self._ent)
        if m.reward_norm:
            out["ugv_return_std"] = self.ret_norm["ugv"].std.detach().clone()
            out["uav_return_std"] = self.ret_norm["uav"].std.detach().clone()
        out["ugv_samples"] = self.samplers["ugv"].count.float()
        out["uav_samples"] = self.samplers["uav"].count.float()
        return out

    # --------------------------------------------------------------------- state
    def state_dict(self) -> dict:
        """The four networks, their targets and Adam states; with
        ``MADDPGConfig.checkpoint_replay`` also the replay ring and both samplers' sum
        trees (exact resume; without them a resumed run starts with an empty buffer)."""
        out = {**{k: v.state_dict() for k, v in self.nets.items()},
               "targets": {k: v.state_dict() for k, v in self.targets.items()},
               "opts": {k: v.state_dict() for k, v in self.opts.items()},
               "ret_norm": {k: v.state_dict() for k, v in self.ret_norm.items()}}
        if self.cfg.maddpg.checkpoint_replay:
            out["replay"] = self.replay.state_dict()
            out["samplers"] = {k: v.state_dict() for k, v in self.samplers.items()}
        return out

    def load_state_dict(self, state: dict) -> None:
        for k, net in self.nets.items():
            net.load_state_dict(state[k])
            self.targets[k].load_state_dict(state["targets"][k])
            self.opts[k].load_state_dict(state["opts"][k])
        for k, v in state.get("ret_norm", {}).items():  # absent in older checkpoints
            self.ret_norm[k].load_state_dict(v)
        if "replay" in state:
            self.replay.load_state_dict(state["replay"])
            for k, v in self.samplers.items():
                v.load_state_dict(state["samplers"][k])

    def networks(self) -> list[nn.Module]:
        return list(self.nets.values())


class MADDPGPolicy:
    """The trained actors as a ``rollout`` policy: ``policy(obs, info) -> action``.

    Stochastic (default): the UGV samples release and target from its masked softmaxes,
    the UAV takes its deterministic move (the exploration noise is a training device
    only). Deterministic: the UGV's choice is :func:`ugv_choice` deterministic.
    """

    def __init__(self, env, ugv: MADDPGUGVActor, uav: MADDPGUAVActor, deterministic: bool = False,
                 uav_bound: str = "square"):
        self.env, self.ugv, self.uav, self.deterministic = env, ugv, uav, deterministic
        self.uav_bound = uav_bound

    @torch.no_grad()
    def __call__(self, obs: dict, info: dict | None) -> dict:
        env = self.env
        W, U, N = env.num_worlds, env.num_ugvs, env.num_uavs
        can = (info or env.info)["ugv_can_release"]
        logits, _ = self.ugv(obs["ugv_memory"].flatten(0, 1), obs["ugv_stop"].flatten(),
                             can.flatten())
        choice = ugv_choice(logits, 1.0, self.deterministic).argmax(-1)
        move = uav_squash(self.uav(obs["uav_crop"].flatten(0, 1), obs["uav_vec"].flatten(0, 1)),
                          self.uav_bound)
        return {**ugv_env_action(choice.view(W, U), obs["ugv_stop"], env.num_stops),
                "uav_move": move.view(W, N, 2)}


def load_policy(env, state: dict, deterministic: bool = False) -> MADDPGPolicy:
    """The policy of a MADDPG checkpoint ``state`` for ``env``."""
    c = state["config"]
    cfg = TrainConfig(hidden=int(c["hidden"]), mc_layers=int(c["mc_layers"]), method="maddpg")
    ugv, uav = make_actors(env, cfg)
    # The actors' map buffers stay env's, so a policy acts on another map too.
    load_weights(ugv, state["ugv_actor"])
    load_weights(uav, state["uav_actor"])
    # Checkpoints written before uav_bound existed were trained with the square bound.
    bound = (c.get("maddpg") or {}).get("uav_bound", "square")
    return MADDPGPolicy(env, ugv.eval(), uav.eval(), deterministic, bound)


def ugv_actor(env, cfg: TrainConfig):
    """(UGV actor, step(obs, can_release)) for ``bench table4``: the computation from a
    UGV observation to its action (the deterministic choice, as at test time)."""
    ugv, _ = make_actors(env, cfg)
    ugv.eval()
    W, U = env.num_worlds, env.num_ugvs

    def step(obs: dict, can: torch.Tensor) -> dict:
        logits, _ = ugv(obs["ugv_memory"].flatten(0, 1), obs["ugv_stop"].flatten(),
                        can.flatten())
        choice = ugv_choice(logits, 1.0, True).argmax(-1)
        return ugv_env_action(choice.view(W, U), obs["ugv_stop"], env.num_stops)

    return ugv, step
