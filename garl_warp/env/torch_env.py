"""The pure-torch backend: the same world as tensor ops over (worlds, agents, ...), no
custom kernels, the way VMAS-style simulators are written. It is the honest alternative
to the Warp kernels, checked against the NumPy reference like them.

Sums run in torch's order (not the kernels' sensor order), so results agree with the
reference to float32 rounding, not bit for bit.
"""

from __future__ import annotations

import torch

from .base import DEFAULT_NUM_WORLDS, BatchedEnvBase

MASK32 = 0xFFFFFFFF


def mix32(x: torch.Tensor) -> torch.Tensor:
    """lowbias32 on int64 tensors holding uint32 values (products wrap; low bits kept)."""
    x = x & MASK32
    x = x ^ (x >> 16)
    x = (x * 0x7FEB352D) & MASK32
    x = x ^ (x >> 15)
    x = (x * 0x846CA68B) & MASK32
    return x ^ (x >> 16)


def uniform01(seed: int | torch.Tensor, world: torch.Tensor, episode: torch.Tensor,
              index: torch.Tensor) -> torch.Tensor:
    """The counter-based draw of ``reference.uniform01``, broadcast over tensors (``seed``
    an int or an int64 tensor of per-world seeds)."""
    h = mix32((torch.as_tensor(seed, dtype=torch.int64) & MASK32) ^ 0x9E3779B9)
    h = mix32(h ^ (world & MASK32))
    h = mix32(h ^ ((episode * 0x85EBCA6B) & MASK32))
    h = mix32(h ^ ((index * 0xC2B2AE35 + 0x27D4EB2F) & MASK32))
    return (h >> 8).to(torch.float32) * (1.0 / 16777216.0)


def segments_touch_any(p: torch.Tensor, q: torch.Tensor, a: torch.Tensor, b: torch.Tensor
                       ) -> torch.Tensor:
    """Whether each segment p->q touches any edge a->b (the kernels' test: overlapping
    bounding boxes and the orientation test).

    Shapes: p, q (..., 2); a, b (E, 2) -> (...) bool.
    """
    p, q = p.unsqueeze(-2), q.unsqueeze(-2)
    lo, hi = torch.minimum(p, q), torch.maximum(p, q)
    boxes = ((lo <= torch.maximum(a, b)) & (torch.minimum(a, b) <= hi)).all(-1)

    def cross(o, u, v):
        return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (
            v[..., 0] - o[..., 0])

    d1, d2 = cross(a, b, p), cross(a, b, q)
    d3, d4 = cross(p, q, a), cross(p, q, b)
    return (boxes & (d1 * d2 <= 0) & (d3 * d4 <= 0)).any(dim=-1)


class TorchEnv(BatchedEnvBase):
    """Batched worlds in plain torch (see :mod:`garl_warp.env.base` for the API).

    Args:
        edge_chunk: obstacle edges tested per chunk in the collision test (bounds memory).
    """

    backend = "torch"

    def __init__(self, map, num_worlds: int = DEFAULT_NUM_WORLDS, device: str = "cpu", seed: int = 0,
                 validate: bool | None = None, edge_chunk: int = 256, world_offset: int = 0,
                 **options):
        super().__init__(map, num_worlds, device, seed, validate, world_offset, **options)
        st, cfg, dev = self.static, self.cfg, self.device
        W, U, N, B, P = num_worlds, self.num_ugvs, self.num_uavs, self.num_stops, self.num_sensors
        t = lambda x, dt=None: torch.as_tensor(x, device=dev, dtype=dt)  # noqa: E731
        self.next_hop = t(st.next_hop, torch.long)
        self.edge_a, self.edge_b = t(st.edge_a), t(st.edge_b)
        self.poly_lo, self.poly_hi = t(st.poly_lo), t(st.poly_hi)
        counts = st.poly_start[1:] - st.poly_start[:-1]
        self.edge_poly = torch.repeat_interleave(torch.arange(len(counts), device=dev),
                                                 t(counts, torch.long))
        self.sensor_pos = t(st.sensor_pos)
        reach = torch.zeros(B, P, device=dev)
        for b in range(B):
            reach[b, t(st.reach_sensor[st.reach_start[b]:st.reach_start[b + 1]], torch.long)] = 1
        self.reach = reach
        self.raster = t(st.raster)
        self.edge_chunk = edge_chunk
        min_leg = float(st.sp_dist[st.sp_dist > 0].min()) if B > 1 else 1.0
        self.max_hops = min(B, int(cfg.ugv_max_travel / min_leg) + 2)
        self.owner = torch.arange(N, device=dev) // cfg.uavs_per_ugv
        z = lambda *s, dt=torch.float32: torch.zeros(s, dtype=dt, device=dev)  # noqa: E731
        i32 = torch.int32
        self.t, self.episode = z(W, dt=i32), z(W, dt=i32)
        self.d0, self.d = z(W, P), z(W, P)
        self.ugv_stop, self.ugv_waiting = z(W, U, dt=torch.long), z(W, U, dt=torch.bool)
        self.ugv_acc, self.ugv_spent, self.ugv_hits = z(W, U), z(W, U), z(W, U, dt=i32)
        self.sensor_memory, self.memory = z(W, U, P), z(W, U, B)
        self.uav_pos, self.uav_energy = z(W, N, 2), z(W, N)
        self.uav_released, self.uav_hit = z(W, N, dt=torch.bool), z(W, N, dt=torch.bool)
        self.uav_window, self.uav_rls, self.uav_eff = (z(W, N, dt=i32) for _ in range(3))
        self.uav_used, self.uav_recharged = z(W, N), z(W, N)
        self.ret_ugv, self.ret_uav = z(W), z(W)

    # ------------------------------------------------------------ geometry
    def _blocked(self, p: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """Shapes: p, q (W, N, 2) -> (W, N) bool (bounds, edge touch, end inside)."""
        st = self.static
        out = (q[..., 0] < 0) | (q[..., 0] > st.width) | (q[..., 1] < 0) | (q[..., 1] > st.height)
        K = self.poly_lo.shape[0]
        crossings = torch.zeros(*q.shape[:2], K, device=self.device)
        qe = q.unsqueeze(-2)
        for s in range(0, self.edge_a.shape[0], self.edge_chunk):
            a, b = self.edge_a[s:s + self.edge_chunk], self.edge_b[s:s + self.edge_chunk]
            out |= segments_touch_any(p, q, a, b)
            straddle = (a[:, 1] > qe[..., 1]) != (b[:, 1] > qe[..., 1])
            xc = a[:, 0] + (qe[..., 1] - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
            hit = (straddle & (qe[..., 0] < xc)).float()
            crossings.index_add_(2, self.edge_poly[s:s + self.edge_chunk], hit)
        in_box = ((q.unsqueeze(-2) >= self.poly_lo) & (q.unsqueeze(-2) <= self.poly_hi)).all(-1)
        inside = ((crossings.long() % 2) == 1) & in_box
        return out | inside.any(dim=-1)

    def _jain(self) -> torch.Tensor:
        f = (self.d0 - self.d) / self.d0
        return f.sum(-1) ** 2 / (self.num_sensors * (f * f).sum(-1) + self.cfg.metric_eps)

    # --------------------------------------------------------------- reset
    def _reset_where(self, mask: torch.Tensor) -> None:
        cfg, st = self.cfg, self.static
        P = self.num_sensors
        m1, m2 = mask[:, None], mask[:, None, None]
        self.t = torch.where(mask, 0, self.t)
        world = torch.as_tensor(self.world_index, device=self.device)[:, None]
        seed = torch.as_tensor(self.world_seed, device=self.device)[:, None]
        index = torch.arange(P, device=self.device)[None, :]
        # The span is rounded to float32 first, as the reference and the kernels do.
        span = (torch.tensor(cfg.data_max) - torch.tensor(cfg.data_min)).item()
        if cfg.data_redraw:
            episode = self.episode.long()[:, None]
        else:  # one draw per map and seed: world 0's first episode for every world
            world, episode = torch.zeros_like(world), torch.zeros_like(world)
        draw = cfg.data_min + span * uniform01(seed, world, episode, index)
        self.d0 = torch.where(m1, draw, self.d0)
        self.d = torch.where(m1, draw, self.d)
        self.ugv_stop = torch.where(m1, st.start_stop, self.ugv_stop)
        self.ugv_waiting &= ~m1
        self.ugv_acc = torch.where(m1, 0.0, self.ugv_acc)
        self.ugv_spent = torch.where(m1, 0.0, self.ugv_spent)
        self.ugv_hits = torch.where(m1, 0, self.ugv_hits)
        self.sensor_memory = torch.where(m2, cfg.data_max, self.sensor_memory)
        self.uav_pos = torch.where(m2, self.stop_pos[st.start_stop], self.uav_pos)
        self.uav_energy = torch.where(m1, cfg.uav_battery, self.uav_energy)
        self.uav_released &= ~m1
        self.uav_hit &= ~m1
        for name in ("uav_window", "uav_rls", "uav_eff"):
            setattr(self, name, torch.where(m1, 0, getattr(self, name)))
        for name in ("uav_used", "uav_recharged"):
            setattr(self, name, torch.where(m1, 0.0, getattr(self, name)))
        self.ret_ugv = torch.where(mask, 0.0, self.ret_ugv)
        self.ret_uav = torch.where(mask, 0.0, self.ret_uav)

    def reset(self, episode: int | None = None) -> dict:
        if episode is not None:
            self.episode.fill_(int(episode))
        self._reset_where(torch.ones(self.num_worlds, dtype=torch.bool, device=self.device))
        self.info = {**self._masks(), "done": torch.zeros(self.num_worlds, dtype=torch.bool,
                                                          device=self.device)}
        return self._observe()

    # ---------------------------------------------------------------- step
    def _release_reward(self, xi: torch.Tensor) -> torch.Tensor:
        """The UGV reward of the releases (eq. 12), shaped as the authors' code does unless
        ``semantics="paper-text"``. Shapes: xi (W,) -> (W, U)."""
        cfg = self.cfg
        if cfg.semantics == "paper-text":
            return self.ugv_acc * cfg.ugv_reward_scale
        r = cfg.ugv_reward_factor * xi[:, None] * (cfg.reward_data_unit * self.ugv_acc) / (
            self.ugv_spent + cfg.reward_eps)
        r = r.clamp(0.0, cfg.ugv_reward_clip)
        r = r - cfg.ugv_crash_penalty * self.ugv_hits.float() / cfg.uavs_per_ugv
        return r * cfg.ugv_reward_scale

    def _remember(self, where: torch.Tensor) -> None:
        """Each UGV learns the data left in the sensors within reach of the stops marked in
        ``where`` (W, U, B) bool."""
        seen = (where.float() @ self.reach) > 0  # (W, U, P)
        self.sensor_memory = torch.where(seen, self.d[:, None, :], self.sensor_memory)

    def step(self, action: dict):
        if self.validate:
            self.check_action(action)
        cfg, dev = self.cfg, self.device
        Vp, B = cfg.uavs_per_ugv, self.num_stops
        release = action["ugv_release"].to(dev).long() != 0
        target = action["ugv_target"].to(dev).long()
        move = action["uav_move"].to(dev).float()
        idle = ~self.ugv_waiting
        ugv_acted = idle.clone()
        energy_start = self.uav_energy  # every update below makes a new tensor
        # 1. UGVs: release, or drive along the shortest path noting every stop passed.
        rel = idle & release & self.stop_free[self.ugv_stop]
        self.ugv_waiting |= rel
        self.ugv_acc = torch.where(rel, 0.0, self.ugv_acc)
        self.ugv_spent = torch.where(rel, 0.0, self.ugv_spent)
        self.ugv_hits = torch.where(rel, 0, self.ugv_hits)
        rel_n = rel.repeat_interleave(Vp, dim=1)
        self.uav_released |= rel_n
        self.uav_window = torch.where(rel_n, cfg.release_slots + cfg.recall_slots,
                                      self.uav_window)
        self.uav_hit &= ~rel_n
        drive = idle & ~release
        start = self.ugv_stop
        cur = start.clone()
        passed = torch.zeros(*cur.shape, B, dtype=torch.bool, device=dev)
        for _ in range(self.max_hops):
            nxt = self.next_hop[cur, target]
            ok = drive & (cur != target) & (self.sp_dist[start, nxt] <= cfg.ugv_max_travel)
            passed |= torch.nn.functional.one_hot(torch.where(ok, nxt, start), B).bool() & \
                ok[..., None]
            cur = torch.where(ok, nxt, cur)
        moved_ugv = drive & (cur != start)
        passed |= torch.nn.functional.one_hot(start, B).bool() & moved_ugv[..., None]
        self._remember(passed)
        self.ugv_stop = torch.where(drive, cur, self.ugv_stop)
        drive_n = drive.repeat_interleave(Vp, dim=1)
        home = self.stop_pos[self.ugv_stop[:, self.owner]]  # (W, N, 2)
        self.uav_pos = torch.where(drive_n[..., None], home, self.uav_pos)
        uav_acted = self.uav_released & (self.uav_window > cfg.recall_slots)
        # 2. UAV motion: blocked moves (penalised) and moves beyond the tether are not made.
        n2 = (move * move).sum(-1, keepdim=True)
        a = torch.where(n2 > 1.0, move / n2.sqrt(), move)
        delta = a * cfg.uav_max_travel
        length = delta.norm(dim=-1)
        reach = self.uav_energy / cfg.uav_energy_per_m
        cut = length > reach
        delta = torch.where(cut[..., None], delta * (reach / length)[..., None], delta)
        length = torch.where(cut, reach, length)
        q = self.uav_pos + delta
        blocked = self._blocked(self.uav_pos, q) & uav_acted
        off = q - home
        tether2 = torch.tensor(cfg.uav_tether, dtype=torch.float32) ** 2
        rejected = (off * off).sum(-1) > tether2 if cfg.uav_tether > 0 else torch.zeros_like(
            blocked)
        collects = uav_acted & ~blocked & ~rejected
        self.uav_pos = torch.where(collects[..., None], q, self.uav_pos)
        moved = torch.where(collects, length, 0.0)
        spent = cfg.uav_energy_per_m * moved
        self.uav_energy = self.uav_energy - spent
        self.uav_used = self.uav_used + spent
        # 3. Collection by the UAVs that moved or hovered.
        diff = self.sensor_pos[None, None] - self.uav_pos[:, :, None]
        cover = ((diff * diff).sum(-1) <= cfg.sensing_range**2) & collects[..., None]
        k = cover.sum(1).float()
        given = torch.minimum(k * cfg.collect_per_slot, self.d)
        share = torch.where(k > 0, given / k.clamp(min=1), 0.0)
        self.d = self.d - torch.where(k > 0, given, 0.0)
        got = (cover.float() * share[:, None]).sum(-1)
        self.uav_hit |= got > 0
        # 4. UAV reward (eq. 13).
        xi = self._jain()
        r = (cfg.uav_reward_factor * xi[:, None] * (cfg.reward_data_unit * got)
             / (cfg.uav_energy_per_m * moved + cfg.reward_eps)).clamp(0.0, cfg.uav_reward_clip)
        r = torch.where(blocked, r - cfg.crash_penalty, r)
        uav_reward = torch.where(uav_acted, r * cfg.uav_reward_scale, 0.0)
        # 5. Return after the flying and recall slots (earlier on an empty battery); flights
        # count for zeta here; a UGV with all its UAVs back learns the data near its stop.
        out = self.uav_released
        window = self.uav_window - out.int()
        empty = self.uav_energy <= cfg.uav_battery * 1e-6
        back = out & ((window <= 0) | (empty & (window > cfg.recall_slots)))
        self.uav_window = torch.where(back, 0, window)
        self.uav_recharged = self.uav_recharged + torch.where(back, cfg.uav_battery
                                                              - self.uav_energy, 0.0)
        self.uav_energy = torch.where(back, cfg.uav_battery, self.uav_energy)
        self.uav_pos = torch.where(back[..., None], home, self.uav_pos)
        self.uav_rls += back.int()
        self.uav_eff += (back & self.uav_hit).int()
        self.uav_released = out & ~back
        waiting = self.ugv_waiting
        per_ugv = lambda x: x.view(-1, self.num_ugvs, Vp).sum(-1)  # noqa: E731
        # Only a waiting UGV has UAVs out, and only its UAVs collect, move or crash.
        self.ugv_acc = self.ugv_acc + per_ugv(got)
        self.ugv_spent = self.ugv_spent + per_ugv(spent)
        self.ugv_hits = self.ugv_hits + per_ugv(blocked.int()).int()
        still_out = self.uav_released.view(-1, self.num_ugvs, Vp).any(-1)
        finished = waiting & ~still_out
        self._remember(torch.nn.functional.one_hot(self.ugv_stop, B).bool() & finished[..., None])
        ugv_reward = torch.where(finished, self._release_reward(xi), 0.0)
        self.ugv_acc = torch.where(finished, 0.0, self.ugv_acc)
        self.ugv_spent = torch.where(finished, 0.0, self.ugv_spent)
        self.ugv_hits = torch.where(finished, 0, self.ugv_hits)
        self.ugv_waiting = waiting & still_out
        # 5b. Our costs: a release decided now; the battery's fall over the slot (none where
        # it ends recharged, nor in the last slot, after which the world resets).
        ugv_reward = ugv_reward - cfg.ugv_release_cost * rel.float()
        last = (self.t + 1 >= cfg.episode_slots)[:, None]
        fall = torch.where(last, 0.0, (energy_start - self.uav_energy).clamp(min=0.0))
        uav_reward = uav_reward - cfg.uav_energy_cost * fall
        # 6. Episode end.
        self.t = self.t + 1
        done = self.t >= cfg.episode_slots
        partial = done[:, None] & self.ugv_waiting
        ugv_reward = torch.where(partial, ugv_reward + self._release_reward(xi), ugv_reward)
        self.ret_ugv = self.ret_ugv + ugv_reward.sum(-1) / self.num_ugvs
        self.ret_uav = self.ret_uav + uav_reward.sum(-1) / self.num_uavs
        psi = 1.0 - self.d.sum(-1) / self.d0.sum(-1)
        rls, eff = self.uav_rls.sum(-1).float(), self.uav_eff.sum(-1).float()
        zeta = torch.where(rls > 0, eff / rls.clamp(min=1), 0.0)
        used = self.uav_used.sum(-1)
        beta = used / cfg.energy_cap
        beta6 = used / (self.num_uavs * cfg.uav_battery + self.uav_recharged.sum(-1))
        lam = psi * xi * zeta / (beta + cfg.metric_eps)
        lam6 = psi * xi * zeta / (beta6 + cfg.metric_eps)
        if cfg.semantics == "paper-text":
            beta, lam = beta6, lam6
        episode = {"collection_ratio": psi, "fairness": xi, "cooperation": zeta,
                   "energy_ratio": beta, "efficiency": lam, "energy_ratio_eq6": beta6,
                   "efficiency_eq6": lam6, "return_ugv": self.ret_ugv.clone(),
                   "return_uav": self.ret_uav.clone()}
        final = self._observe()
        self.episode = self.episode + done.int()
        self._reset_where(done)
        obs = self._observe()
        if bool(done.any()):
            final = {k: torch.where(done.view(-1, *([1] * (v.dim() - 1))), v, obs[k])
                     for k, v in final.items()}
        info = {"ugv_acted": ugv_acted, "uav_acted": uav_acted, **self._masks(), "done": done,
                "episode": episode, "final_obs": final}
        self.info = info
        reward = {"ugv": ugv_reward, "uav": uav_reward}
        return obs, reward, done, torch.zeros_like(done), info

    # ---------------------------------------------------------- observation
    def _masks(self) -> dict:
        idle = ~self.ugv_waiting
        near = self.sp_dist[self.ugv_stop] <= self.cfg.ugv_max_travel  # (W, U, B)
        return {"ugv_can_act": idle, "ugv_can_release": idle & self.stop_free[self.ugv_stop],
                "ugv_target_mask": near & idle[..., None]}

    def _observe(self) -> dict:
        cfg, st = self.cfg, self.static
        W, N, S, P = self.num_worlds, self.num_uavs, cfg.crop_cells, self.num_sensors
        c, half = cfg.obs_cell, cfg.obs_half_width
        origin = self.uav_pos - half  # (W, N, 2)
        centres = (torch.arange(S, device=self.device, dtype=torch.float32) + 0.5) * c
        cx = origin[..., 0, None, None] + centres[None, None, None, :]  # (W, N, 1, S) cols
        cy = origin[..., 1, None, None] + centres[None, None, :, None]  # (W, N, S, 1) rows
        cx, cy = cx.expand(W, N, S, S), cy.expand(W, N, S, S)
        inside = (cx >= 0) & (cy >= 0) & (cx < st.width) & (cy < st.height)
        ry, rx = self.raster.shape
        gi = torch.floor(cx / c).long().clamp(0, rx - 1)
        gj = torch.floor(cy / c).long().clamp(0, ry - 1)
        occ = torch.where(inside, self.raster[gj, gi], 1.0)
        rel = (self.sensor_pos[None, None] - origin[:, :, None]) / c  # (W, N, P, 2)
        ij = torch.floor(rel).long()
        ok = ((ij >= 0) & (ij < S)).all(-1)
        cell = (ij[..., 1] * S + ij[..., 0]).clamp(0, S * S - 1)
        data = torch.zeros(W, N, S * S, device=self.device)
        data.scatter_add_(2, cell, torch.where(ok, self.d[:, None, :].expand(W, N, P), 0.0))
        relu = (self.uav_pos[:, None] - origin[:, :, None]) / c  # (W, N, N', 2)
        iju = torch.floor(relu).long()
        oku = ((iju >= 0) & (iju < S)).all(-1) & self.uav_released[:, None, :]
        oku &= ~torch.eye(N, dtype=torch.bool, device=self.device)
        cellu = (iju[..., 1] * S + iju[..., 0]).clamp(0, S * S - 1)
        others = torch.zeros(W, N, S * S, device=self.device)
        others.scatter_add_(2, cellu, oku.float())
        crop = torch.stack([occ, data.view(W, N, S, S), others.view(W, N, S, S)], dim=2)
        home = self.stop_pos[self.ugv_stop[:, self.owner]]
        time_left = (cfg.episode_slots - self.t).float() / cfg.episode_slots
        vec = torch.stack([self.uav_energy / cfg.uav_battery,
                           (self.uav_window - cfg.recall_slots).clamp(min=0).float()
                           / cfg.release_slots,
                           (home[..., 0] - self.uav_pos[..., 0]) / half,
                           (home[..., 1] - self.uav_pos[..., 1]) / half,
                           self.uav_released.float(),
                           time_left[:, None].expand(W, N)], dim=-1)
        self.memory = self.sensor_memory @ self.reach.T  # (W, U, B)
        self.obs = {"ugv_memory": self.memory, "ugv_stop": self.ugv_stop.int(),
                    "ugv_pos": self.stop_pos[self.ugv_stop], "uav_crop": crop, "uav_vec": vec,
                    "time_left": time_left}
        return self.obs

    @property
    def state(self) -> dict:
        return {"ugv_pos": self.stop_pos[self.ugv_stop], "ugv_stop": self.ugv_stop.int(),
                "ugv_waiting": self.ugv_waiting.int(), "uav_pos": self.uav_pos,
                "uav_energy": self.uav_energy, "uav_released": self.uav_released.int(),
                "uav_window": self.uav_window, "sensor_pos": self.sensor_pos,
                "sensor_data": self.d, "sensor_data0": self.d0, "memory": self.memory,
                "sensor_memory": self.sensor_memory,
                "t": self.t, "episode": self.episode}
