"""Device containers of the batched world: the static ``Model`` and the per-world ``Data``.

Shapes use W worlds, U UGVs, N = U*V' UAVs, B stops, P sensors, E obstacle edges,
K obstacle polygons, S crop cells a side. Everything is allocated here, once; the step
never allocates.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import warp as wp

from garl_warp.layout import CROP_CHANNELS, UAV_VEC

if TYPE_CHECKING:  # annotations only: the env package imports the kernels, not the reverse
    from garl_warp.env.config import EnvConfig
    from garl_warp.env.static import StaticWorld


@wp.struct
class Params:
    """Scalars every kernel may read (from ``EnvConfig`` and the map)."""

    num_ugvs: int
    uavs_per_ugv: int
    num_uavs: int
    num_stops: int
    num_sensors: int
    num_polys: int
    episode_slots: int
    release_slots: int
    recall_slots: int
    paper_text: int
    data_redraw: int
    start_stop: int
    width: float
    height: float
    ugv_max_travel: float
    uav_max_travel: float
    uav_battery: float
    battery_empty: float
    eta: float
    sensing_range2: float
    collect_per_slot: float
    data_min: float
    data_max: float
    data_span: float
    uav_tether: float
    uav_tether2: float
    reward_data_unit: float
    uav_reward_factor: float
    crash_penalty: float
    uav_reward_clip: float
    ugv_reward_factor: float
    ugv_reward_clip: float
    ugv_crash_penalty: float
    release_cost: float
    uav_energy_cost: float
    reward_eps: float
    energy_cap: float
    metric_eps: float
    ugv_reward_scale: float
    uav_reward_scale: float
    half_width: float
    obs_cell: float
    crop_cells: int
    raster_nx: int
    raster_ny: int
    grid_nx: int
    grid_ny: int
    grid_cell: float


def make_params(st: StaticWorld, cfg: EnvConfig) -> Params:
    p = Params()
    p.num_ugvs, p.uavs_per_ugv, p.num_uavs = cfg.num_ugvs, cfg.uavs_per_ugv, cfg.num_uavs
    p.num_stops, p.num_sensors, p.num_polys = st.num_stops, st.num_sensors, len(st.poly_lo)
    p.episode_slots, p.release_slots, p.start_stop = (cfg.episode_slots, cfg.release_slots,
                                                      st.start_stop)
    p.recall_slots = cfg.recall_slots
    p.paper_text = 1 if cfg.semantics == "paper-text" else 0
    p.data_redraw = 1 if cfg.data_redraw else 0
    p.width, p.height = st.width, st.height
    p.ugv_max_travel, p.uav_max_travel = cfg.ugv_max_travel, cfg.uav_max_travel
    p.uav_battery = cfg.uav_battery
    p.battery_empty = float(np.float32(cfg.uav_battery) * np.float32(1e-6))
    p.eta = cfg.uav_energy_per_m
    p.sensing_range2 = float(np.float32(cfg.sensing_range) * np.float32(cfg.sensing_range))
    p.collect_per_slot = cfg.collect_per_slot
    p.data_min, p.data_max = cfg.data_min, cfg.data_max
    p.data_span = float(np.float32(cfg.data_max) - np.float32(cfg.data_min))
    p.uav_tether = cfg.uav_tether
    p.uav_tether2 = float(np.float32(cfg.uav_tether) * np.float32(cfg.uav_tether))
    p.reward_data_unit, p.uav_reward_factor = cfg.reward_data_unit, cfg.uav_reward_factor
    p.crash_penalty, p.uav_reward_clip = cfg.crash_penalty, cfg.uav_reward_clip
    p.ugv_reward_factor, p.ugv_reward_clip = cfg.ugv_reward_factor, cfg.ugv_reward_clip
    p.ugv_crash_penalty = cfg.ugv_crash_penalty
    # The release cost per release, in the UGV reward's units (f x release_cost).
    p.release_cost, p.uav_energy_cost = cfg.ugv_release_cost, cfg.uav_energy_cost
    p.reward_eps, p.metric_eps = cfg.reward_eps, cfg.metric_eps
    p.energy_cap = cfg.energy_cap
    p.ugv_reward_scale, p.uav_reward_scale = cfg.ugv_reward_scale, cfg.uav_reward_scale
    p.half_width, p.obs_cell, p.crop_cells = cfg.obs_half_width, cfg.obs_cell, cfg.crop_cells
    p.raster_ny, p.raster_nx = st.raster.shape
    p.grid_nx, p.grid_ny, p.grid_cell = st.grid_nx, st.grid_ny, st.grid_cell
    return p


class Model:
    """Static arrays on the device (shared by all worlds).

    Attributes:
        params: :class:`Params`.
        world_seed (W,) u32 and world_index (W,) i32: each world's seed and index within
        its run, the counters of its d0 draws (a population of runs differs per slice).
        stop_pos (B,) vec2; next_hop (B, B) i32; sp_dist (B, B) f32; stop_free (B,) i32;
        edge_a, edge_b (E,) vec2; poly_start (K+1,) i32; poly_lo, poly_hi (K,) vec2;
        cell_start (grid cells + 1,) i32; cell_edges (L,) i32; sensor_pos (P,) vec2;
        reach_start (B+1,) i32; reach_sensor (R,) i32; raster (RY, RX) f32.
    """

    def __init__(self, st: StaticWorld, cfg: EnvConfig, world_seed: np.ndarray,
                 world_index: np.ndarray, device):
        def arr(x, dtype):
            x = np.ascontiguousarray(x)
            if x.size == 0:  # warp needs at least one element to bind an array
                x = np.zeros((1,) + x.shape[1:], dtype=x.dtype)
            return wp.array(x, dtype=dtype, device=device)

        self.params = make_params(st, cfg)
        self.world_seed = arr(world_seed & 0xFFFFFFFF, wp.uint32)
        self.world_index = arr(world_index, wp.int32)
        self.stop_pos = arr(st.stop_pos, wp.vec2)
        self.next_hop = arr(st.next_hop, wp.int32)
        self.sp_dist = arr(st.sp_dist, wp.float32)
        self.stop_free = arr(st.stop_free, wp.int32)
        self.edge_a = arr(st.edge_a, wp.vec2)
        self.edge_b = arr(st.edge_b, wp.vec2)
        self.poly_start = arr(st.poly_start, wp.int32)
        self.poly_lo = arr(st.poly_lo, wp.vec2)
        self.poly_hi = arr(st.poly_hi, wp.vec2)
        self.cell_start = arr(st.cell_start, wp.int32)
        self.cell_edges = arr(st.cell_edges, wp.int32)
        self.sensor_pos = arr(st.sensor_pos, wp.vec2)
        self.reach_start = arr(st.reach_start, wp.int32)
        self.reach_sensor = arr(st.reach_sensor, wp.int32)
        self.raster = arr(st.raster, wp.float32)


class Data:
    """Per-world state, step outputs and observations on the device.

    State: t, episode (W,) i32; d0, d (W, P) f32; ugv_stop (W, U) i32, ugv_pos (W, U) vec2,
    ugv_waiting (W, U) i32, ugv_acc, ugv_spent (W, U) f32 and ugv_hits (W, U) i32 (data,
    energy and blocked moves of the release under way); sensor_memory (W, U, P) f32 (what
    each UGV remembers of each sensor) and memory (W, U, B) f32 (d-hat of eq. 9, its sum
    over each stop's reach; recomputed where memory_dirty (W, U) i32 is set);
    uav_pos (W, N) vec2, uav_energy (W, N) f32, uav_released, uav_window, uav_hit (W, N)
    i32 (out, flying + recall slots left, this flight collected); uav_rls, uav_eff (W, N)
    i32 and uav_used, uav_recharged (W, N) f32 for zeta and beta; ret_ugv, ret_uav (W,) f32
    running mean returns.
    Scratch: share (W, P) f32, uav_moved, uav_got (W, N) f32, uav_crash, uav_collects
    (W, N) i32 (blocked; moved or hovered, so it collects), xi (W,) f32 (fairness after
    this slot's collection), ugv_released_now (W, U) i32 (released its UAVs this slot),
    uav_energy_start (W, N) f32 (battery at the start of this slot).
    Actions: act_release, act_target (W, U) i32, act_move (W, N) vec2.
    Outputs: ugv_reward (W, U), uav_reward (W, N) f32; ugv_acted (W, U), uav_acted (W, N),
    done (W,) i32; action masks for the next step ugv_can_act, ugv_can_release (W, U) i32,
    ugv_target_mask (W, U, B) i32; episode metrics ep_psi, ep_xi, ep_zeta, ep_beta,
    ep_lambda, ep_beta6, ep_lambda6, ep_ret_ugv, ep_ret_uav (W,) f32 (valid where done).
    Observations: uav_crop (W, N, 3, S*S) f32, uav_vec (W, N, 6) f32, time_left (W,) f32
    (fraction of the episode left); final_* copies of the observations of worlds whose
    episode just ended.
    """

    def __init__(self, num_worlds: int, st: StaticWorld, cfg: EnvConfig, device):
        W, U, N = num_worlds, cfg.num_ugvs, cfg.num_uavs
        B, P, S2 = st.num_stops, st.num_sensors, cfg.crop_cells**2

        def z(shape, dtype=wp.float32):
            return wp.zeros(shape, dtype=dtype, device=device)

        self.num_worlds = W
        self.t, self.episode, self.done = z(W, wp.int32), z(W, wp.int32), z(W, wp.int32)
        self.d0, self.d, self.share = z((W, P)), z((W, P)), z((W, P))
        self.ugv_stop, self.ugv_waiting = z((W, U), wp.int32), z((W, U), wp.int32)
        self.ugv_pos, self.ugv_acc = z((W, U), wp.vec2), z((W, U))
        self.ugv_spent, self.ugv_hits = z((W, U)), z((W, U), wp.int32)
        self.sensor_memory, self.memory = z((W, U, P)), z((W, U, B))
        self.memory_dirty = z((W, U), wp.int32)
        self.uav_pos, self.uav_energy = z((W, N), wp.vec2), z((W, N))
        self.uav_released, self.uav_window = z((W, N), wp.int32), z((W, N), wp.int32)
        self.uav_hit, self.uav_rls, self.uav_eff = (z((W, N), wp.int32) for _ in range(3))
        self.uav_used, self.uav_recharged = z((W, N)), z((W, N))
        self.uav_moved, self.uav_got, self.uav_crash = z((W, N)), z((W, N)), z((W, N), wp.int32)
        self.uav_collects, self.xi = z((W, N), wp.int32), z(W)
        self.ugv_released_now, self.uav_energy_start = z((W, U), wp.int32), z((W, N))
        self.ret_ugv, self.ret_uav = z(W), z(W)
        self.act_release, self.act_target = z((W, U), wp.int32), z((W, U), wp.int32)
        self.act_move = z((W, N), wp.vec2)
        self.ugv_reward, self.uav_reward = z((W, U)), z((W, N))
        self.ugv_acted, self.uav_acted = z((W, U), wp.int32), z((W, N), wp.int32)
        self.ugv_can_act, self.ugv_can_release = z((W, U), wp.int32), z((W, U), wp.int32)
        self.ugv_target_mask = z((W, U, B), wp.int32)
        self.ep_psi, self.ep_xi, self.ep_zeta, self.ep_beta = z(W), z(W), z(W), z(W)
        self.ep_lambda, self.ep_beta6, self.ep_lambda6 = z(W), z(W), z(W)
        self.ep_ret_ugv, self.ep_ret_uav = z(W), z(W)
        self.uav_crop = z((W, N, CROP_CHANNELS, S2))
        self.uav_vec = z((W, N, UAV_VEC))
        self.time_left = z(W)
        self.final_memory = z((W, U, B))
        self.final_ugv_stop, self.final_ugv_pos = z((W, U), wp.int32), z((W, U), wp.vec2)
        self.final_uav_crop = z((W, N, CROP_CHANNELS, S2))
        self.final_uav_vec = z((W, N, UAV_VEC))
        self.final_time_left = z(W)
        # (W, -1) views of each observation and its final copy, made once here.
        self.final_pairs = [(s.reshape((W, -1)), f.reshape((W, -1))) for s, f in (
            (self.memory, self.final_memory), (self.ugv_stop, self.final_ugv_stop),
            (self.ugv_pos, self.final_ugv_pos), (self.uav_crop, self.final_uav_crop),
            (self.uav_vec, self.final_uav_vec), (self.time_left, self.final_time_left))]
