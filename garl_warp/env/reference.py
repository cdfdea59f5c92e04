"""The NumPy reference of one world: the oracle the Warp kernels are tested against.

Written for clarity, not speed: one world, plain loops over UGVs, UAVs and sensors, in the
order of SPEC §1, under either ``semantics`` preset. Arithmetic is float32, in the same
order as the kernels, so the two agree to rounding. :class:`ReferenceWorld` steps one
world; the batched ``backend="numpy"`` env (``garl_warp.env.numpy_env``) holds one per
world.
"""

from __future__ import annotations

import numpy as np

from .config import CROP_CHANNELS, UAV_VEC, EnvConfig
from .static import StaticWorld

F = np.float32
MASK32 = 0xFFFFFFFF


def mix32(x: int) -> int:
    """A 32-bit integer hash (lowbias32); the kernels use the same one."""
    x &= MASK32
    x ^= x >> 16
    x = (x * 0x7FEB352D) & MASK32
    x ^= x >> 15
    x = (x * 0x846CA68B) & MASK32
    x ^= x >> 16
    return x


def uniform01(seed: int, world: int, episode: int, index: int) -> np.float32:
    """Counter-based uniform draw in [0, 1) from (seed, world, episode, index)."""
    h = mix32((seed & MASK32) ^ 0x9E3779B9)
    h = mix32(h ^ (world & MASK32))
    h = mix32(h ^ ((episode * 0x85EBCA6B) & MASK32))
    h = mix32(h ^ ((index * 0xC2B2AE35 + 0x27D4EB2F) & MASK32))
    return F(h >> 8) * F(1.0 / 16777216.0)


def jain(d0: np.ndarray, d: np.ndarray, eps: float) -> np.float32:
    """Jain's fairness over per-sensor collected fractions (eq. 4 / 13b)."""
    s1 = F(0.0)
    s2 = F(0.0)
    for p in range(len(d0)):
        f = (d0[p] - d[p]) / d0[p]
        s1 = F(s1 + f)
        s2 = F(s2 + f * f)
    return F(s1 * s1 / (F(len(d0)) * s2 + F(eps)))


class ReferenceWorld:
    """One world, stepped in plain Python/NumPy.

    Args:
        st: the flattened map.
        cfg: the world parameters.
        seed: the run seed (the same for every world of a batch).
        world: this world's index in its batch (drives its random draws).
    """

    def __init__(self, st: StaticWorld, cfg: EnvConfig, seed: int, world: int = 0):
        self.st, self.cfg, self.seed, self.world = st, cfg, int(seed), int(world)
        self.U, self.Vp, self.N = cfg.num_ugvs, cfg.uavs_per_ugv, cfg.num_uavs
        self.P, self.B = st.num_sensors, st.num_stops
        self.episode = 0
        self.reset()

    # ------------------------------------------------------------------ reset
    def reset(self) -> None:
        """Start an episode: d0 (redrawn only with ``data_redraw``), every agent back at the
        start stop, every UGV assuming ``data_max`` of every sensor."""
        cfg, st = self.cfg, self.st
        self.t = 0
        span = F(cfg.data_max) - F(cfg.data_min)
        world, episode = (self.world, self.episode) if cfg.data_redraw else (0, 0)
        self.d0 = np.array([F(cfg.data_min) + span * uniform01(self.seed, world, episode, p)
                            for p in range(self.P)], dtype=F)
        self.d = self.d0.copy()
        self.ugv_stop = np.full(self.U, st.start_stop, dtype=np.int32)
        self.ugv_waiting = np.zeros(self.U, dtype=bool)
        self.ugv_acc = np.zeros(self.U, dtype=F)
        self.ugv_spent = np.zeros(self.U, dtype=F)
        self.ugv_hits = np.zeros(self.U, dtype=np.int32)
        self.sensor_memory = np.full((self.U, self.P), cfg.data_max, dtype=F)
        self.uav_pos = np.tile(st.stop_pos[st.start_stop], (self.N, 1)).astype(F)
        self.uav_energy = np.full(self.N, cfg.uav_battery, dtype=F)
        self.uav_released = np.zeros(self.N, dtype=bool)
        self.uav_window = np.zeros(self.N, dtype=np.int32)
        self.uav_hit = np.zeros(self.N, dtype=bool)
        self.uav_rls = np.zeros(self.N, dtype=np.int32)
        self.uav_eff = np.zeros(self.N, dtype=np.int32)
        self.uav_used = np.zeros(self.N, dtype=F)
        self.uav_recharged = np.zeros(self.N, dtype=F)
        self.ret_ugv = F(0.0)
        self.ret_uav = F(0.0)

    @property
    def ugv_pos(self) -> np.ndarray:
        return self.st.stop_pos[self.ugv_stop]

    # ------------------------------------------------------------- geometry
    def blocked(self, p: np.ndarray, q: np.ndarray) -> bool:
        """A move p -> q is blocked if q leaves the workzone, the segment touches any
        obstacle edge (their bounding boxes overlap and the orientation test holds), or q
        lies inside an obstacle."""
        st = self.st
        if q[0] < 0 or q[0] > F(st.width) or q[1] < 0 or q[1] > F(st.height):
            return True
        for a, b in zip(st.edge_a, st.edge_b, strict=True):
            if min(p[0], q[0]) > max(a[0], b[0]) or min(a[0], b[0]) > max(p[0], q[0]):
                continue
            if min(p[1], q[1]) > max(a[1], b[1]) or min(a[1], b[1]) > max(p[1], q[1]):
                continue
            d1 = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
            d2 = (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])
            d3 = (q[0] - p[0]) * (a[1] - p[1]) - (q[1] - p[1]) * (a[0] - p[0])
            d4 = (q[0] - p[0]) * (b[1] - p[1]) - (q[1] - p[1]) * (b[0] - p[0])
            if d1 * d2 <= 0 and d3 * d4 <= 0:
                return True
        return self.inside(q)

    def inside(self, q: np.ndarray) -> bool:
        """Even-odd test of q against every obstacle polygon."""
        st = self.st
        for k in range(len(st.poly_lo)):
            lo, hi = st.poly_lo[k], st.poly_hi[k]
            if q[0] < lo[0] or q[0] > hi[0] or q[1] < lo[1] or q[1] > hi[1]:
                continue
            crossings = 0
            for e in range(st.poly_start[k], st.poly_start[k + 1]):
                a, b = st.edge_a[e], st.edge_b[e]
                if (a[1] > q[1]) != (b[1] > q[1]):
                    xc = a[0] + (q[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
                    if q[0] < xc:
                        crossings += 1
            if crossings % 2 == 1:
                return True
        return False

    def remember_near(self, u: int, b: int) -> None:
        """UGV u learns the data left in the sensors within reach of stop b."""
        st = self.st
        for i in range(st.reach_start[b], st.reach_start[b + 1]):
            p = st.reach_sensor[i]
            self.sensor_memory[u, p] = self.d[p]

    @property
    def memory(self) -> np.ndarray:
        """d-hat (U, B): per stop, the summed memory of the sensors within its reach."""
        st = self.st
        out = np.zeros((self.U, self.B), dtype=F)
        for u in range(self.U):
            for b in range(self.B):
                s = F(0.0)
                for i in range(st.reach_start[b], st.reach_start[b + 1]):
                    s = F(s + self.sensor_memory[u, st.reach_sensor[i]])
                out[u, b] = s
        return out

    def flying(self, v: int) -> bool:
        """Released and in a flying slot (not the recall slots at the end)."""
        return bool(self.uav_released[v]) and self.uav_window[v] > self.cfg.recall_slots

    def ugv_release_reward(self, u: int, xi: np.float32) -> np.float32:
        """The UGV reward of a release (eq. 12): the authors' shaping, or the raw data."""
        cfg = self.cfg
        if cfg.semantics == "paper-text":
            return F(self.ugv_acc[u] * F(cfg.ugv_reward_scale))
        r = F(cfg.ugv_reward_factor) * xi * (F(cfg.reward_data_unit) * self.ugv_acc[u]) / (
            self.ugv_spent[u] + F(cfg.reward_eps))
        r = min(max(r, F(0.0)), F(cfg.ugv_reward_clip))
        r = F(r - F(cfg.ugv_crash_penalty) * F(self.ugv_hits[u]) / F(self.Vp))
        return F(r * F(cfg.ugv_reward_scale))

    # ------------------------------------------------------------------ step
    def step(self, release: np.ndarray, target: np.ndarray, move: np.ndarray) -> dict:
        """One slot. Shapes: release (U,) int, target (U,) int, move (N, 2) float.

        Returns a dict with rewards ``ugv`` (U,), ``uav`` (N,), flags ``ugv_acted`` (U,),
        ``uav_acted`` (N,), ``done`` and, when done, ``episode`` metrics and ``final_obs``
        (both taken before the automatic reset).
        """
        cfg, st = self.cfg, self.st
        move = np.asarray(move, dtype=F)
        ugv_reward = np.zeros(self.U, dtype=F)
        uav_reward = np.zeros(self.N, dtype=F)
        ugv_acted = ~self.ugv_waiting.copy()
        released_now = np.zeros(self.U, dtype=bool)
        energy_start = self.uav_energy.copy()

        # 1. UGVs: an idle UGV releases its UAVs (at a stop outside obstacles) or drives,
        # learning the data near every stop it passes.
        for u in range(self.U):
            if self.ugv_waiting[u]:
                continue
            b = self.ugv_stop[u]
            if release[u]:
                if st.stop_free[b]:
                    released_now[u] = True
                    self.ugv_waiting[u] = True
                    self.ugv_acc[u], self.ugv_spent[u], self.ugv_hits[u] = 0.0, 0.0, 0
                    for v in range(u * self.Vp, (u + 1) * self.Vp):
                        self.uav_released[v] = True
                        self.uav_window[v] = cfg.release_slots + cfg.recall_slots
                        self.uav_hit[v] = False
                continue
            cur, tar = b, int(target[u])
            while cur != tar:
                nxt = st.next_hop[cur, tar]
                if st.sp_dist[b, nxt] > F(cfg.ugv_max_travel):
                    break
                if cur == b:
                    self.remember_near(u, b)
                self.remember_near(u, nxt)
                cur = nxt
            self.ugv_stop[u] = cur
            for v in range(u * self.Vp, (u + 1) * self.Vp):
                self.uav_pos[v] = st.stop_pos[cur]
        uav_acted = np.array([self.flying(v) for v in range(self.N)], dtype=bool)

        # 2. UAV motion: clip to the unit disc, scale, cut at an empty battery; a move that
        # is blocked (penalised) or ends beyond the tether (not penalised) is not made.
        moved = np.zeros(self.N, dtype=F)
        crashed = np.zeros(self.N, dtype=bool)
        collects = np.zeros(self.N, dtype=bool)
        eta = F(cfg.uav_energy_per_m)
        tether2 = F(cfg.uav_tether) * F(cfg.uav_tether)
        for v in range(self.N):
            if not uav_acted[v]:
                continue
            ax, ay = move[v]
            n2 = ax * ax + ay * ay
            if n2 > F(1.0):
                n = np.sqrt(n2, dtype=F)
                ax, ay = ax / n, ay / n
            dx, dy = ax * F(cfg.uav_max_travel), ay * F(cfg.uav_max_travel)
            length = np.sqrt(dx * dx + dy * dy, dtype=F)
            reach = self.uav_energy[v] / eta
            if length > reach:
                s = reach / length
                dx, dy, length = dx * s, dy * s, reach
            p = self.uav_pos[v]
            q = np.array([p[0] + dx, p[1] + dy], dtype=F)
            home = st.stop_pos[self.ugv_stop[v // self.Vp]]
            hx, hy = q[0] - home[0], q[1] - home[1]
            if self.blocked(p, q):
                crashed[v] = True
            elif cfg.uav_tether > 0 and hx * hx + hy * hy > tether2:
                pass
            else:
                self.uav_pos[v] = q
                moved[v] = length
                self.uav_energy[v] = self.uav_energy[v] - eta * length
                self.uav_used[v] = self.uav_used[v] + eta * length
                collects[v] = True

        # 3. Collection: k UAVs over one sensor share min(k * dd, d_p) equally.
        r2 = F(cfg.sensing_range) * F(cfg.sensing_range)
        cover = np.zeros((self.N, self.P), dtype=bool)
        for v in range(self.N):
            if collects[v]:
                diff = st.sensor_pos - self.uav_pos[v]
                cover[v] = diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1] <= r2
        share = np.zeros(self.P, dtype=F)
        for p in range(self.P):
            k = int(cover[:, p].sum())
            if k > 0:
                given = min(F(k) * F(cfg.collect_per_slot), self.d[p])
                share[p] = given / F(k)
                self.d[p] = self.d[p] - given
        got = np.zeros(self.N, dtype=F)
        for v in range(self.N):
            if not collects[v]:
                continue
            for p in range(self.P):
                if cover[v, p]:
                    got[v] = got[v] + share[p]
            if got[v] > 0:
                self.uav_hit[v] = True

        # 4. UAV reward (eq. 13) with the fairness after this slot's collection.
        xi = jain(self.d0, self.d, cfg.metric_eps)
        for v in range(self.N):
            if uav_acted[v]:
                r = F(cfg.uav_reward_factor) * xi * (F(cfg.reward_data_unit) * got[v]) / (
                    eta * moved[v] + F(cfg.reward_eps))
                r = min(max(r, F(0.0)), F(cfg.uav_reward_clip))
                if crashed[v]:
                    r = r - F(cfg.crash_penalty)
                uav_reward[v] = r * F(cfg.uav_reward_scale)

        # 5. Return after the flying and recall slots, or early on an empty battery; a flight
        # counts for zeta here. A UGV whose UAVs are all back learns the data near its stop
        # and earns the release's reward.
        empty = F(cfg.uav_battery) * F(1e-6)
        for u in range(self.U):
            if not self.ugv_waiting[u]:
                continue
            out = 0
            for v in range(u * self.Vp, (u + 1) * self.Vp):
                if not self.uav_released[v]:
                    continue
                self.ugv_acc[u] = self.ugv_acc[u] + got[v]
                self.ugv_spent[u] = self.ugv_spent[u] + eta * moved[v]
                self.ugv_hits[u] += int(crashed[v])
                self.uav_window[v] -= 1
                w = self.uav_window[v]
                if w <= 0 or (self.uav_energy[v] <= empty and w > cfg.recall_slots):
                    self.uav_released[v] = False
                    self.uav_window[v] = 0
                    self.uav_recharged[v] = self.uav_recharged[v] + (F(cfg.uav_battery)
                                                                     - self.uav_energy[v])
                    self.uav_energy[v] = F(cfg.uav_battery)
                    self.uav_pos[v] = st.stop_pos[self.ugv_stop[u]]
                    self.uav_rls[v] += 1
                    self.uav_eff[v] += int(self.uav_hit[v])
                else:
                    out += 1
            if out == 0:
                self.remember_near(u, self.ugv_stop[u])
                self.ugv_waiting[u] = False
                ugv_reward[u] = self.ugv_release_reward(u, xi)
                self.ugv_acc[u], self.ugv_spent[u], self.ugv_hits[u] = 0.0, 0.0, 0

        # 5b. Our costs: f x release_cost for a release decided now; uav_energy_cost per kJ
        # of the battery's fall over the slot (none where it ends recharged, nor in the last
        # slot, after which the world resets with full batteries).
        for u in range(self.U):
            if released_now[u]:
                ugv_reward[u] = ugv_reward[u] - F(cfg.ugv_release_cost)
        if self.t + 1 < cfg.episode_slots:
            for v in range(self.N):
                spent = max(energy_start[v] - self.uav_energy[v], F(0.0))
                uav_reward[v] = uav_reward[v] - F(cfg.uav_energy_cost) * spent

        # 6. Episode end at T: a release still under way is credited with what it got.
        self.t += 1
        out = {"ugv_acted": ugv_acted, "uav_acted": uav_acted, "done": False}
        if self.t >= cfg.episode_slots:
            for u in range(self.U):
                if self.ugv_waiting[u]:
                    ugv_reward[u] = ugv_reward[u] + self.ugv_release_reward(u, xi)
        self.ret_ugv = F(self.ret_ugv + ugv_reward.sum(dtype=F) / F(self.U))
        self.ret_uav = F(self.ret_uav + uav_reward.sum(dtype=F) / F(self.N))
        out["ugv"], out["uav"] = ugv_reward, uav_reward
        if self.t >= cfg.episode_slots:
            out["done"] = True
            out["episode"] = self.metrics()
            out["final_obs"] = self.observe()
            self.episode += 1
            self.reset()
        return out

    def metrics(self) -> dict[str, np.float32]:
        """Eq. 3-7 of the episode so far (both betas), plus the mean return per agent type."""
        cfg = self.cfg
        psi = F(1.0) - self.d.sum(dtype=F) / self.d0.sum(dtype=F)
        xi = jain(self.d0, self.d, cfg.metric_eps)
        rls, eff = int(self.uav_rls.sum()), int(self.uav_eff.sum())
        zeta = F(eff) / F(rls) if rls > 0 else F(0.0)
        used = self.uav_used.sum(dtype=F)
        beta = used / F(cfg.energy_cap)
        beta6 = used / (F(self.N) * F(cfg.uav_battery) + self.uav_recharged.sum(dtype=F))
        lam = psi * xi * zeta / (beta + F(cfg.metric_eps))
        lam6 = psi * xi * zeta / (beta6 + F(cfg.metric_eps))
        if cfg.semantics == "paper-text":
            beta, lam = beta6, lam6
        return {"collection_ratio": F(psi), "fairness": xi, "cooperation": F(zeta),
                "energy_ratio": F(beta), "efficiency": F(lam), "energy_ratio_eq6": F(beta6),
                "efficiency_eq6": F(lam6), "return_ugv": self.ret_ugv,
                "return_uav": self.ret_uav}

    # ----------------------------------------------------------- observation
    def observe(self) -> dict[str, np.ndarray]:
        """Observations of eq. 9-11 (see ``config.CROP_CHANNELS`` and ``UAV_VEC``).

        Shapes: ugv_memory (U, B), ugv_stop (U,), ugv_pos (U, 2), uav_crop (N, 3, S, S)
        with S cells a side (row index along +y), uav_vec (N, 6), time_left () the
        fraction of the episode left to the agents deciding now, (T - t) / T.
        """
        cfg, st = self.cfg, self.st
        S = cfg.crop_cells
        cell, half = F(cfg.obs_cell), F(cfg.obs_half_width)
        crop = np.zeros((self.N, CROP_CHANNELS, S, S), dtype=F)
        vec = np.zeros((self.N, UAV_VEC), dtype=F)
        ry, rx = st.raster.shape
        for v in range(self.N):
            ox, oy = self.uav_pos[v][0] - half, self.uav_pos[v][1] - half
            for j in range(S):
                for i in range(S):
                    cx = ox + (F(i) + F(0.5)) * cell
                    cy = oy + (F(j) + F(0.5)) * cell
                    if cx < 0 or cy < 0 or cx >= F(st.width) or cy >= F(st.height):
                        crop[v, 0, j, i] = 1.0
                    else:
                        gi = min(int(np.floor(cx / cell)), rx - 1)
                        gj = min(int(np.floor(cy / cell)), ry - 1)
                        crop[v, 0, j, i] = st.raster[gj, gi]
            for p in range(self.P):
                i = int(np.floor((st.sensor_pos[p][0] - ox) / cell))
                j = int(np.floor((st.sensor_pos[p][1] - oy) / cell))
                if 0 <= i < S and 0 <= j < S:
                    crop[v, 1, j, i] += self.d[p]
            for w in range(self.N):
                if w == v or not self.uav_released[w]:
                    continue
                i = int(np.floor((self.uav_pos[w][0] - ox) / cell))
                j = int(np.floor((self.uav_pos[w][1] - oy) / cell))
                if 0 <= i < S and 0 <= j < S:
                    crop[v, 2, j, i] += 1.0
            home = st.stop_pos[self.ugv_stop[v // self.Vp]]
            vec[v] = [self.uav_energy[v] / F(cfg.uav_battery),
                      F(max(self.uav_window[v] - cfg.recall_slots, 0)) / F(cfg.release_slots),
                      (home[0] - self.uav_pos[v][0]) / half,
                      (home[1] - self.uav_pos[v][1]) / half,
                      F(1.0) if self.uav_released[v] else F(0.0),
                      F(cfg.episode_slots - self.t) / F(cfg.episode_slots)]
        return {"ugv_memory": self.memory.copy(), "ugv_stop": self.ugv_stop.copy(),
                "ugv_pos": self.ugv_pos.copy(), "uav_crop": crop, "uav_vec": vec,
                "time_left": F(cfg.episode_slots - self.t) / F(cfg.episode_slots)}
