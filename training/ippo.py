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

The learner trains a population of R runs of one method at once (:mod:`.population`; a
lone run is R = 1): one env of R x W worlds (slice r seeded with run r's seed), the
networks stacked per run (:mod:`.stacked`), every random draw counter-based per run
(:mod:`.sampling`), and the statistics (advantages, return normalisers, minibatch counts,
KL early stopping, gradient clipping, Adam) per run, so run r learns exactly what it
would alone.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict

import torch
from torch import nn

from garl_warp.env import make_env
from garl_warp.env.base import BatchedEnvBase
from garl_warp.maps import Map, load_map
from garl_warp.models import UAVPolicy, UGVGraph
from garl_warp.models.registry import build_ugv_policy
from garl_warp.models.ugv_base import UGVActorCritic, log_prob_entropy

from . import distributed as ddp
from . import run
from . import sampling as rng
from .config import TrainConfig
from .graphs import GraphedStep, bucket
from .learner import Learner
from .ppo import flight_ends, masked_gae, normalise_advantages_per_run, ppo_loss
from .stacked import StackedAdam, StackedModule, clip_grad_norm
from .value_norm import RunNormalisers

PER_RUN_FIELDS = ("lr_ugv", "lr_uav", "ent_coef")
"""Settings the runs of one population may differ in (a hyperparameter sweep in one
process): they change only the arithmetic of an update (Adam's step size, the entropy
weight), never the shapes the runs share (env, networks, minibatches)."""


def check_variants(variants: Sequence[dict] | None, runs: int) -> list[dict]:
    """``variants`` (one dict per run, keys of :data:`PER_RUN_FIELDS`) as a list of
    ``runs`` dicts (empty ones by default); ``ValueError`` naming a wrong key, value or
    count."""
    from .config import RANGES

    out = [{} for _ in range(runs)] if variants is None else [dict(v) for v in variants]
    if len(out) != runs:
        raise ValueError(f"{len(out)} variants for {runs} runs")
    for v in out:
        for k, x in v.items():
            if k not in PER_RUN_FIELDS:
                raise ValueError(f"a population's runs may differ only in {PER_RUN_FIELDS}, "
                                 f"not {k!r}")
            lo, _, lo_open, _ = RANGES[k]
            if not isinstance(x, int | float) or isinstance(x, bool) or not math.isfinite(x) \
                    or (x <= lo if lo_open else x < lo):
                raise ValueError(f"variant {k}={x!r}: must be a finite number "
                                 f"{'>' if lo_open else '>='} {lo}")
    return out


def make_policies(env, cfg: TrainConfig) -> tuple[UGVActorCritic, UAVPolicy]:
    """The UGV policy of ``cfg.method`` (from the method registry) and the UAV policy for
    ``env``, on the env's device."""
    graph = UGVGraph.from_env(env, cfg.ugv_memory_scale)
    ugv = build_ugv_policy(cfg.method, graph, env.num_ugvs, cfg).to(env.device)
    uav = UAVPolicy(env.cfg.crop_cells, data_norm=env.cfg.data_max,
                    dist=cfg.uav_dist).to(env.device)
    return ugv, uav


class IPPO(Learner):
    """The IPPO learner of ``cfg.method``'s UGV policy and the UAV policy for the runs of
    ``seeds`` (module docstring): env, stacked policies, optimisers, return normalisers
    and the rollout buffer, built once.

    Args:
        seeds: the population's run seeds (default: ``cfg.seed`` alone); each run has
            ``cfg.num_worlds`` worlds.
        variants: per run, its values of :data:`PER_RUN_FIELDS` where they differ from
            ``cfg``'s (default: none); a seed may repeat where its variants differ.
    """

    def __init__(self, cfg: TrainConfig, rank: int = 0, world_size: int = 1,
                 seeds: Sequence[int] | None = None,
                 variants: Sequence[dict] | None = None):
        super().__init__(cfg, rank, world_size)
        self.seeds = tuple(int(s) for s in (seeds if seeds is not None else (cfg.seed,)))
        self.runs = R = len(self.seeds)
        self.variants = check_variants(variants, R)
        hyper = [{k: v.get(k, getattr(cfg, k)) for k in PER_RUN_FIELDS} for v in self.variants]
        env_kw = {k: v for k, v in asdict(cfg.env).items()}
        the_map = load_map(cfg.map)
        per_run = TrainConfig(**{**cfg.__dict__, "num_worlds": cfg.num_worlds * R})
        run.check_memory(per_run, the_map.num_stops, the_map.num_sensors)
        try:
            self._env_kw = env_kw
            self.env = self._make_env(the_map)
            ugvs, uavs = [], []
            for s in self.seeds:
                # The initial weights follow each run's seed, as a lone run's do.
                torch.manual_seed(s)
                u, v = make_policies(self.env, cfg)
                ddp.broadcast_parameters([u, v])
                ugvs.append(u)
                uavs.append(v)
            self.ugv, self.uav = ugvs[0], uavs[0]
            loop = cfg.population_calls == "loop"
            # Channels-last is a memory layout of plain calls; vmap's batched tensors keep
            # their own.
            uavs[0].channels_last = cfg.channels_last and (loop if R > 1 else cfg.lone_direct)
            self.ugv_net, self.uav_net = (StackedModule(ugvs, direct=cfg.lone_direct, loop=loop),
                                           StackedModule(uavs, direct=cfg.lone_direct, loop=loop))
            self._alloc()
        except (torch.OutOfMemoryError, MemoryError) as e:
            per = run.bytes_per_world(cfg, the_map.num_stops, the_map.num_sensors,
                                      self.device.type == "cuda")
            raise ValueError(run.memory_error(per_run, per, run.free_memory(cfg.device)) +
                             f" ({type(e).__name__})") from None
        if R > 1 and getattr(self.ugv, "has_aux", False):
            raise ValueError(f"IPPO: method {cfg.method!r} has an auxiliary loss over whole "
                             "minibatches, which a population cannot keep per run; train its "
                             "seeds one by one")
        self.opt_ugv = StackedAdam(self.ugv_net, lr=[h["lr_ugv"] for h in hyper],
                                   eps=1e-5, weight_decay=cfg.weight_decay)
        self.opt_uav = StackedAdam(self.uav_net, lr=[h["lr_uav"] for h in hyper],
                                   eps=1e-5, weight_decay=cfg.weight_decay)
        # Each run's c_2 in the loss's dtype (a lone run's python float is cast alike).
        self.ent_coef = torch.tensor([h["ent_coef"] for h in hyper], dtype=torch.float32,
                                     device=self.device)
        self.ugv_norm = RunNormalisers(R, cfg.value_norm_decay, self.device)
        self.uav_norm = RunNormalisers(R, cfg.value_norm_decay, self.device)
        self.seed_t = torch.tensor(self.seeds, dtype=torch.int64, device=self.device)
        # The map's layouts (TrainConfig.map_seeds): layout -> (env, UGV base module whose
        # buffers hold that stop graph); the parameters stay the stacked ones throughout.
        self._layouts = {0: (self.env, self.ugv)}
        self._layout = 0
        # TrainConfig.cuda_graphs: the update's minibatch steps and the rollout's policy
        # calls replayed as CUDA graphs (:mod:`.graphs`) over one memory pool. Not across
        # ranks (the all-reduces) nor over several layouts (each would need graphs of its
        # own stop graph and data, captured for a layout seen once in map_seeds
        # iterations).
        self.graphed = (cfg.cuda_graphs and self.device.type == "cuda" and world_size == 1
                        and cfg.map_seeds == 1)
        self._graphs: dict[str, GraphedStep] = {}  # "act", "ugv", "uav"
        self._fit_data: dict[str, dict[str, torch.Tensor]] = {}
        self._pool = torch.cuda.graph_pool_handle() if self.graphed else None

    def _make_env(self, the_map: Map) -> BatchedEnvBase:
        """The population's env of R x W worlds on ``the_map`` (slice r seeded with run
        r's seed; each rank owns worlds [rank * W, (rank + 1) * W) of each run)."""
        cfg = self.cfg
        return make_env(the_map, num_worlds=cfg.num_worlds * self.runs, device=cfg.device,
                        seed=self.seeds, validate=False, world_offset=self.rank * cfg.num_worlds,
                        **self._env_kw)

    def layout_of(self, iteration: int) -> int:
        """The map seed iteration ``iteration`` (from 0) trains on (``map_seeds``)."""
        return iteration % self.cfg.map_seeds

    def use_layout(self, k: int) -> None:
        """Point the env and the UGV networks at layout ``k`` of the map (built on first
        use, then kept): the stacked parameters and optimiser states are unchanged, only the
        stop graph the networks read (their buffers) and the worlds they act in move."""
        if k == self._layout:
            return
        if k not in self._layouts:
            cfg = self.cfg
            # Building a module draws initial weights: keep the run's random streams as
            # they are (its own weights are never used; the stacked ones are).
            with torch.random.fork_rng(devices=[self.device] if self.device.type == "cuda"
                                       else []):
                env = self._make_env(load_map(cfg.map, seed=k))
                base = make_policies(env, cfg)[0]
            for n, p in base.named_parameters():
                if p.shape != self.ugv_net.params[n].shape[1:]:
                    raise ValueError(f"TrainConfig.map_seeds: method {cfg.method!r} has "
                                     f"weights shaped by the stop graph ({n}: "
                                     f"{tuple(p.shape)} on layout {k}); it cannot train on "
                                     "several layouts")
            self._layouts[k] = (env, base)
        self.env, self.ugv = self._layouts[k]
        self.ugv_net.rebase(self.ugv)
        self._layout = k

    def _alloc(self) -> None:
        env, T = self.env, self.env.cfg.episode_slots
        W, U, N, B, S = (env.num_worlds, env.num_ugvs, env.num_uavs, env.num_stops,
                         env.cfg.crop_cells)
        dev = self.device
        crop_dtype = torch.float16 if dev.type == "cuda" else torch.float32

        def z(*shape, dtype=torch.float32):
            return torch.zeros(shape, dtype=dtype, device=dev)

        # A dict of (T, R W, agents, ...) tensors (the env's world order: run-major): a
        # policy with extra per-agent inputs or state adds its own keys here and in
        # ``rollout``.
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

    def _runs(self, x: torch.Tensor) -> torch.Tensor:
        """(R W, ...) -> (R, W, ...), a view."""
        return x.view(self.runs, -1, *x.shape[1:])

    # ------------------------------------------------------------------ rollout
    def _act(self, obs: dict, can_release: torch.Tensor, state: dict, target_mask, keys,
             t: int | torch.Tensor):
        """Every run's actions, log-probs and values for slot ``t`` (an int, or a 0-dim
        int64 tensor when replayed as a graph), drawn from the runs' streams. Shapes:
        env-ordered (R W, ...) in and out; UAV outputs (R W, N, ...). Device work only."""
        rs = self._runs
        ugv_obs = {k: rs(obs[k]) for k in ("time_left", "ugv_memory", "ugv_stop", "ugv_pos")}
        st = {k: rs(v) for k, v in state.items()}
        with self._autocast():
            raw = self.ugv_net.call("heads", ugv_obs, rs(can_release), st,
                                    None if target_mask is None else rs(target_mask))
            crop, vec = rs(obs["uav_crop"]), rs(obs["uav_vec"])
            par, v_uav = self.uav_net.call("heads", crop.flatten(1, 2), vec.flatten(1, 2))
        raw = {k: v.float() for k, v in raw.items()}
        release = rng.bernoulli(raw["release"], rng.uniform(keys, t, rng.RELEASE,
                                                            raw["release"].shape[1:]))
        target = rng.categorical(raw["target"], rng.uniform(keys, t, rng.TARGET,
                                                            raw["target"].shape[1:]))
        actions = {"release": release.long(), "target": target}
        carried = {k[len("state_"):]: v for k, v in raw.items() if k.startswith("state_")}
        if "gate" in raw:
            gate = rng.bernoulli(raw["gate"], rng.uniform(keys, t, rng.GATE,
                                                          raw["gate"].shape[1:]))
            actions["gate"] = gate.long()
            carried["gate"] = gate
        lp_ugv, _ = log_prob_entropy(raw, actions)
        par = par.float()
        M = par.shape[1]
        if self.uav.dist_kind == "beta":
            u = rng.uniform(keys, t, rng.UAV_MOVE, (M, 2, 2, rng.GAMMA_TRIES, 3))
            x = rng.beta(par[..., :2], par[..., 2:], u)
        else:
            u = rng.uniform(keys, t, rng.UAV_MOVE, (M, 2, 2))
            x = par[..., :2] + par[..., 2:] * rng.normal(u[..., 0], u[..., 1])
        move = self.uav.move_of(x)
        lp_uav, _ = self.uav.log_prob_entropy(par, move)
        flat = lambda x: x.flatten(0, 1)  # noqa: E731
        return ({k: flat(v) for k, v in actions.items()}, lp_ugv, raw["value"],
                {k: flat(v) for k, v in carried.items()}, move, lp_uav, v_uav.float())

    def _values(self, obs: dict, state: dict) -> tuple[torch.Tensor, torch.Tensor]:
        """Every run's values of ``obs`` (normalised units): UGV (R, W, U), UAV (R, W N)."""
        rs = self._runs
        ugv_obs = {k: rs(obs[k]) for k in ("time_left", "ugv_memory", "ugv_stop", "ugv_pos")}
        cr = torch.zeros_like(rs(self.env.info["ugv_can_release"]))
        with self._autocast():
            raw = self.ugv_net.call("heads", ugv_obs, cr, {k: rs(v) for k, v in state.items()},
                                    None)
            _, v_uav = self.uav_net.call("heads", rs(obs["uav_crop"]).flatten(1, 2),
                                         rs(obs["uav_vec"]).flatten(1, 2))
        return raw["value"].float(), v_uav.float()

    @torch.no_grad()
    def rollout(self, iteration: int) -> dict[str, torch.Tensor]:
        """One episode into the buffer, with each decision's log-prob and value
        (:meth:`.learner.Learner.rollout`); each metric (R W,), run-major."""
        self.use_layout(self.layout_of(iteration))
        if self.buf["ugv_memory"].shape[-1] != self.env.num_stops:
            self._alloc()  # another layout's number of stops
        env, b, T = self.env, self.buf, self.env.cfg.episode_slots
        W, N = env.num_worlds, env.num_uavs
        keys = rng.stream_keys(self.seed_t, iteration, self.rank, rng.ROLLOUT)
        obs = env.reset(episode=iteration)
        state = self.ugv.initial_state(W, env.num_ugvs)
        rs = self._runs
        act, slots = self._act, range(T)
        if self.graphed:
            # One graph of the policies' calls and draws per slot shape; the slot number
            # is then a device tensor (the draws' counter), not a constant of the graph.
            if "act" not in self._graphs:
                self._graphs["act"] = GraphedStep(self._act, self._pool)
            act = self._graphs["act"]
            slots = torch.arange(T, device=self.device)
        for t in range(T):
            can_release, target_mask = env.info["ugv_can_release"], env.info["ugv_target_mask"]
            for k in ("time_left", "ugv_memory", "ugv_stop", "ugv_pos", "uav_crop", "uav_vec"):
                b[k][t].copy_(obs[k])
            b["ugv_can_release"][t].copy_(can_release)
            b["ugv_target_mask"][t].copy_(target_mask)
            for k, v in state.items():
                b[f"ugv_state_{k}"][t].copy_(v)
            a_ugv, lp_ugv, v_ugv, carried, move, lp_uav, v_uav = act(
                obs, can_release, state, target_mask, keys, slots[t])
            for k, v in a_ugv.items():
                b[f"ugv_{k}"][t] = v
            rs(b["ugv_logp"][t]).copy_(lp_ugv)
            rs(b["ugv_value"][t]).copy_(self.ugv_norm.denormalise(v_ugv))
            move = move.reshape(W, N, 2)
            b["uav_move"][t] = move
            b["uav_logp"][t] = lp_uav.reshape(W, N)
            b["uav_value"][t] = self.uav_norm.denormalise(v_uav).reshape(W, N)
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
            v_ugv, v_uav = self._values(info["final_obs"], carried)
            b["ugv_last_value"].copy_(self.ugv_norm.denormalise(v_ugv).flatten(0, 1))
            b["uav_last_value"].copy_(self.uav_norm.denormalise(v_uav).reshape(W, N))
        else:
            b["ugv_last_value"].zero_()
            b["uav_last_value"].zero_()
        return {k: v.clone() for k, v in info["episode"].items()}

    # ------------------------------------------------------------------- update
    def _per_run(self, x: torch.Tensor, agents: int) -> torch.Tensor:
        """(T, R W, ...) -> (R, T W, ...) (``agents`` = 0) or (R, T W A, ...) (``agents`` =
        1, the agent dim A after W folded in): each run's rows, slot-major as a lone run
        flattens them."""
        T = x.shape[0]
        y = x.view(T, self.runs, -1, *x.shape[2:]).transpose(0, 1)
        return y.reshape(self.runs, -1, *x.shape[2 + agents:])

    def _step(self, net: StackedModule, opt: StackedAdam, loss: torch.Tensor,
              active: torch.Tensor) -> torch.Tensor:
        """One optimiser step of the ``active`` (R,) runs on the sum of the runs' losses
        (each run's gradient is its own loss's); returns the norms before clipping (R,)."""
        net.zero_grad()
        loss.backward()
        ddp.average_gradients([net.flat])
        norm = clip_grad_norm([net.flat], self.cfg.max_grad_norm)
        opt.step(active)
        return norm

    def _minibatch(self, prefix: str, idx: torch.Tensor, weight: torch.Tensor,
                   nonempty: torch.Tensor, stopped: torch.Tensor):
        """One minibatch step of the ``prefix`` networks on the rows ``idx`` (R, width) of
        the update's data, ``weight`` (R, width) bool marking each run's real rows: the
        loss, the KL stop (a run stops once a minibatch's KL, before its step, exceeds
        1.5 x ``cfg.target_kl``), and the optimiser step of the runs that still go and
        have rows (``nonempty`` (R,)). A stopped run takes the maths and no step
        (StackedAdam steps the active runs only), so it ends exactly as if it had left the
        loop. Device work only, no host sync: a CUDA graph replays it (:mod:`.graphs`).
        Returns (the loss terms (R,) each, the gradient norms (R,), stopped, active)."""
        cfg = self.cfg
        net, opt = (self.ugv_net, self.opt_ugv) if prefix == "ugv" else (self.uav_net,
                                                                        self.opt_uav)
        data = self._fit_data[prefix]
        run_idx = torch.arange(self.runs, device=idx.device)[:, None]
        mb = {k: v[run_idx, idx] for k, v in data.items()}
        d = (self._ugv_loss if prefix == "ugv" else self._uav_loss)(mb, weight)
        if cfg.target_kl > 0:
            kl = ddp.sum_tensor(torch.where(weight.any(1), d["kl"].detach(), 0.0))
            stopped = stopped | (kl / self.world_size > 1.5 * cfg.target_kl)
        active = ~stopped & nonempty
        gn = self._step(net, opt, d["loss"].sum(), active)
        return {k: v.detach() for k, v in d.items() if k != "loss"}, gn, stopped, active

    def _fit(self, prefix: str, data: dict, valid: torch.Tensor, samples: torch.Tensor,
             keys: torch.Tensor, purpose: int, logs: dict) -> None:
        """Up to ``cfg.epochs`` passes of minibatch steps (:meth:`_minibatch`) over each
        run's valid rows of ``data`` ((R, n, ...) tensors); a run stops early on its KL.
        ``samples`` (R,) sizes the minibatch count."""
        cfg, R, dev = self.cfg, self.runs, self.device
        self._keep_data(prefix, data)
        n = valid.sum(1)
        total = ddp.sum_tensor(samples.to(torch.int64))
        size_cfg = getattr(cfg, f"{prefix}_minibatch_size")
        count = ((total + size_cfg - 1) // size_cfg).clamp(1, cfg.max_minibatches)
        size = ((n + count - 1) // count).clamp(min=1)
        any_rows = ddp.sum_tensor(n) > 0
        n_h, count_h, size_h = n.tolist(), count.tolist(), size.tolist()
        steps = torch.zeros(R, device=dev)
        stopped = ~any_rows
        sums: dict[str, torch.Tensor] = {}
        rows = valid.shape[1]
        if cfg.minibatch_width == "fixed":
            # One width from the configuration alone (no run's minibatch is wider), so that
            # a run's sums see the same shapes in any population: the kernels' summation
            # order, and so the bits, are a lone run's.
            width = min(rows, max(size_cfg, math.ceil(rows / cfg.max_minibatches)))
        else:
            # The widest run's minibatch: rows where no agent decided are never computed.
            # Replayed as graphs, rounded up to a few widths (a graph per width).
            width = max(size_h)
            width = max(1, min(rows, bucket(width) if self.graphed else width))
        if self.graphed:
            if prefix not in self._graphs:
                self._graphs[prefix] = GraphedStep(
                    lambda *a, p=prefix: self._minibatch(p, *a), self._pool)
            step = self._graphs[prefix]
        else:
            step = lambda *a: self._minibatch(prefix, *a)  # noqa: E731
        j = torch.arange(width, device=dev)[None, :]
        run_idx = torch.arange(R, device=dev)[:, None]
        for epoch in range(cfg.epochs):
            u = rng.uniform(keys, epoch, purpose, (rows,))
            # Valid rows first, in random order: the run's permutation of its own rows.
            perm = torch.where(valid, u, 2.0).argsort(dim=1, stable=True)
            for i in range(max(count_h)):
                # This minibatch's rows per run: [i size_r, (i + 1) size_r) of its permutation.
                lens = [max(0, min(s, m - i * s)) if i < c else 0
                        for m, c, s in zip(n_h, count_h, size_h, strict=True)]
                # Alone, the host knows; across ranks another rank may still have rows.
                if (max(lens) == 0 if self.world_size == 1 else
                        int(ddp.sum_tensor(torch.tensor(max(lens), device=dev))) == 0):
                    continue
                lens_t = torch.tensor(lens, device=dev)
                weight = j < lens_t[:, None]
                idx = perm[run_idx, ((i * size)[:, None] + j).clamp(max=rows - 1)]
                d, gn, stopped, active = step(idx, weight, ddp.sum_tensor(lens_t) > 0, stopped)
                # A graph's outputs live until the next replay: keep a copy.
                stopped = stopped.clone()
                # Once no run steps, the loop ends: one host sync per minibatch, which on
                # a card costs far less than the minibatches the KL stop saves (up to an
                # epoch of them).
                if not bool(active.any()):
                    if bool(stopped.all()):
                        break
                    continue
                a = active.float()
                steps += a
                for k, v in d.items():
                    sums[f"{prefix}_{k}"] = sums.get(f"{prefix}_{k}", 0) + v * a
                sums[f"{prefix}_grad_norm"] = sums.get(f"{prefix}_grad_norm", 0) + gn * a
            if bool(stopped.all()):
                break
        for k, v in sums.items():
            logs[k] = torch.where(steps > 0, v / steps.clamp(min=1), 0.0)
        logs[f"{prefix}_steps"] = steps
        logs[f"{prefix}_minibatches"] = count.float()
        logs[f"{prefix}_early_stop"] = (stopped & any_rows).float() if cfg.target_kl > 0 \
            else torch.zeros(R, device=dev)

    def _keep_data(self, prefix: str, data: dict[str, torch.Tensor]) -> None:
        """Hold this update's ``prefix`` data where :meth:`_minibatch` reads it. Replayed
        as graphs, at the addresses of the first update's (copied in; a view of the
        rollout buffer is there already and is not copied)."""
        kept = self._fit_data.get(prefix)
        if not self.graphed or kept is None:
            self._fit_data[prefix] = dict(data)
            return
        for k, v in data.items():
            s = kept[k]
            if s.data_ptr() != v.data_ptr() or s.stride() != v.stride():
                s.copy_(v)

    def _ugv_loss(self, mb: dict, weight: torch.Tensor) -> dict:
        """The PPO loss terms of the UGV networks on minibatch ``mb`` ((R, width, ...)
        tensors) where ``weight`` (R, width) is set: (R,) each."""
        cfg = self.cfg
        obs = {k: mb[k] for k in ("time_left", "ugv_memory", "ugv_stop", "ugv_pos")}
        actions = {k: mb[f"ugv_{k}"] for k in self.ugv.action_keys()}
        state = {k[len("ugv_state_"):]: v for k, v in mb.items() if k.startswith("ugv_state_")}
        with self._autocast():
            raw = self.ugv_net.call("heads", obs, mb["ugv_can_release"], state,
                                    mb["ugv_target_mask"])
        raw = {k: v.float() for k, v in raw.items()}
        logp, ent = log_prob_entropy(raw, actions)
        w = mb["ugv_acted"].float() * weight.unsqueeze(-1).float()
        d = ppo_loss(logp, mb["ugv_logp"], mb["adv"], raw["value"], mb["old_value"],
                     mb["ret"], ent, w, cfg, per_run=True, ent_coef=self.ent_coef)
        # A method's own auxiliary loss (AE-Comm's reconstruction; zero for the others).
        d["aux"] = raw["aux"]
        d["loss"] = d["loss"] + d["aux"]
        return d

    def _uav_loss(self, mb: dict, weight: torch.Tensor) -> dict:
        """The PPO loss terms of the UAV networks (as :meth:`_ugv_loss`)."""
        with self._autocast():
            par, value = self.uav_net.call("heads", mb["uav_crop"], mb["uav_vec"])
        logp, ent = self.uav.log_prob_entropy(par.float(), mb["uav_move"])
        return ppo_loss(logp, mb["uav_logp"], mb["adv"], value.float(), mb["old_value"],
                        mb["ret"], ent, weight.float(), self.cfg, per_run=True,
                        ent_coef=self.ent_coef)

    def update(self, iteration: int, gen: torch.Generator | None = None
               ) -> dict[str, torch.Tensor]:
        """GAE over the buffer, then up to ``cfg.epochs`` passes of minibatch PPO steps per
        agent type and run, minibatches drawn from each run's stream (``gen`` is unused:
        :meth:`.learner.Learner.update`). Returns (R,) tensors, one entry per run."""
        cfg, b, R = self.cfg, self.buf, self.runs
        keys = rng.stream_keys(self.seed_t, iteration, self.rank, rng.UPDATE)
        ugv_acted, uav_acted = b["ugv_acted"], b["uav_acted"]
        adv_u, ret_u = masked_gae(b["ugv_reward"], b["ugv_value"], ugv_acted,
                                  b["ugv_last_value"], cfg.gamma if cfg.ugv_gamma is None
                                  else cfg.ugv_gamma, cfg.gae_lambda)
        ends = flight_ends(uav_acted) if cfg.uav_flight_segments else None
        adv_v, ret_v = masked_gae(b["uav_reward"], b["uav_value"], uav_acted,
                                  b["uav_last_value"], cfg.gamma, cfg.gae_lambda, ends)
        # Per run: value targets in its running standard units (statistics updated with
        # this batch), advantages normalised over its whole batch, as the authors do.
        pr = self._per_run
        acted_u, acted_v = pr(ugv_acted, 0), pr(uav_acted, 1)  # (R, T W, U), (R, T W N)
        self.ugv_norm.update(pr(ret_u, 1), pr(ugv_acted, 1))
        self.uav_norm.update(pr(ret_v, 1), acted_v)
        U = self.env.num_ugvs
        adv_u = normalise_advantages_per_run(pr(adv_u, 1), pr(ugv_acted, 1).float()
                                             ).view(R, -1, U)
        adv_v = normalise_advantages_per_run(pr(adv_v, 1), acted_v.float())
        # UGV samples are whole (slot, world) pairs, since E-Comm needs every UGV of the
        # world; the loss is weighted by which UGVs decided.
        ugv_keys = ["time_left", "ugv_memory", "ugv_stop", "ugv_pos", "ugv_can_release",
                    "ugv_target_mask", "ugv_logp", "ugv_acted"]
        ugv_keys += [k for k in b if k.startswith("ugv_state_")]
        ugv_keys += [f"ugv_{k}" for k in self.ugv.action_keys()]
        ugv = {k: pr(b[k], 0) for k in ugv_keys}
        ugv["adv"] = adv_u
        ugv["ret"] = self.ugv_norm.normalise(pr(ret_u, 0))
        ugv["old_value"] = self.ugv_norm.normalise(pr(b["ugv_value"], 0))
        uav = {k: pr(b[k], 1) for k in ("uav_crop", "uav_vec", "uav_move", "uav_logp")}
        uav["adv"] = adv_v
        uav["ret"] = self.uav_norm.normalise(pr(ret_v, 1))
        uav["old_value"] = self.uav_norm.normalise(pr(b["uav_value"], 1))

        logs: dict[str, torch.Tensor] = {}
        ugv_rows = acted_u.any(dim=2)
        n_ugv = acted_u.sum((1, 2))
        self._fit("ugv", ugv, ugv_rows, n_ugv, keys, rng.UGV_ROWS, logs)
        n_uav = acted_v.sum(1)
        self._fit("uav", uav, acted_v, n_uav, keys, rng.UAV_ROWS, logs)
        out = {k: v.float() for k, v in logs.items()}
        out["ugv_samples"], out["uav_samples"] = n_ugv.float(), n_uav.float()
        out["ugv_return_std"], out["uav_return_std"] = self.ugv_norm.std, self.uav_norm.std
        # Between iterations the learner stands on layout 0: checkpoints, best.pt and the
        # evaluation keep the map's usual stop graph.
        self.use_layout(0)
        return out

    # -------------------------------------------------------------------- state
    def run_state_dict(self, r: int) -> dict:
        """Run r's state in a lone run's checkpoint format: both policies, their Adam
        states (``torch.optim.Adam``'s layout) and both return normalisers (the rollout
        buffer is refilled every iteration)."""
        return {"ugv": self.ugv_net.run_state_dict(r), "uav": self.uav_net.run_state_dict(r),
                "opt_ugv": self.opt_ugv.run_state_dict(r),
                "opt_uav": self.opt_uav.run_state_dict(r),
                "ugv_norm": self.ugv_norm.run_state_dict(r),
                "uav_norm": self.uav_norm.run_state_dict(r)}

    def load_run_state_dict(self, r: int, state: dict) -> None:
        """Put back run r's state from :meth:`run_state_dict`'s (a lone run's) format."""
        self.ugv_net.load_run_state_dict(r, state["ugv"])
        self.uav_net.load_run_state_dict(r, state["uav"])
        self.opt_ugv.load_run_state_dict(r, state["opt_ugv"])
        self.opt_uav.load_run_state_dict(r, state["opt_uav"])
        self.ugv_norm.load_run_state_dict(r, state["ugv_norm"])
        self.uav_norm.load_run_state_dict(r, state["uav_norm"])

    def state_dict(self) -> dict:
        """The lone run's state (:meth:`run_state_dict` of run 0)."""
        self._lone("state_dict")
        return self.run_state_dict(0)

    def load_state_dict(self, state: dict) -> None:
        self._lone("load_state_dict")
        self.load_run_state_dict(0, state)

    def _lone(self, what: str) -> None:
        if self.runs != 1:
            raise ValueError(f"IPPO.{what}: a population of {self.runs} runs has one state per "
                             "run (run_state_dict)")

    def networks(self) -> list[nn.Module]:
        """Run 0's networks with its current parameters (copied in on each call)."""
        return [self.ugv_net.module_of(0), self.uav_net.module_of(0)]
