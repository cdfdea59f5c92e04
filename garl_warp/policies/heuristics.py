"""Two non-learning policies, batched in torch: random, and a greedy heuristic.

Greedy UGV: head for the stop with the most remembered data (memory where known, else
the prior ``sensors in reach x mean d0``) that no other UGV of the world holds or
targets; release on arrival. Greedy UAV: fly toward the nearest sensor with data left
whose straight path is not blocked (among the few nearest), stopping over it.
"""

from __future__ import annotations

import torch

from ..env.base import BatchedEnvBase
from ..env.torch_env import segments_touch_any

AUTHORS_AXIS_SCALE = 2.0 ** -0.5
"""``RandomPolicy.axis_scale`` of the authors' move parametrisation: each axis of the
action times δ_max/√2, then the norm clipped to δ_max, so a uniform action in the square
moves at most δ_max and never needs the clip."""


class RandomPolicy:
    """Uniform random actions; the UGV target uniform among the stops reachable in the slot
    (``info["ugv_target_mask"]``, as the authors' random baseline samples its masked
    action), and any stop before the first step.

    Args:
        axis_scale: each axis of the uniform UAV action in [-1, 1)² is multiplied by this
            before the env clips the move's norm to 1 (δ_max). 1 (ours): the square clipped
            to the disc, so most moves are long; :data:`AUTHORS_AXIS_SCALE` (1/√2): the
            authors' parametrisation, shorter moves on average (a random policy's λ
            depends on it).
    """

    def __init__(self, env: BatchedEnvBase, seed: int = 0, axis_scale: float = 1.0):
        if not (isinstance(axis_scale, int | float) and 0 < axis_scale <= 1):
            raise ValueError(f"RandomPolicy axis_scale must be in (0, 1], got {axis_scale!r}")
        self.env = env
        self.gen = torch.Generator(device=env.device).manual_seed(seed)
        self.axis_scale = float(axis_scale)

    def __call__(self, obs: dict, info: dict | None = None) -> dict:
        a = self.env.random_action(self.gen)
        if self.axis_scale != 1.0:
            a["uav_move"] = a["uav_move"] * self.axis_scale
        mask = (info or self.env.info).get("ugv_target_mask")
        if mask is not None:
            # Idle UGVs: uniform among reachable stops; a waiting UGV's target is ignored.
            w = mask.float() + (~mask.any(-1, keepdim=True)).float()
            a["ugv_target"] = torch.multinomial(w.flatten(0, 1), 1, generator=self.gen).view(
                w.shape[:2])
        return a


class GreedyPolicy:
    """The greedy heuristic (module docstring). Keeps each UGV's target between steps."""

    def __init__(self, env: BatchedEnvBase, candidates: int = 4):
        self.env = env
        cfg, st, dev = env.cfg, env.static, env.device
        counts = torch.as_tensor(env.stop_reach_counts, device=dev)
        self.prior = counts.float() * (cfg.data_min + cfg.data_max) / 2
        self.free = env.stop_free
        self.target = torch.full((env.num_worlds, env.num_ugvs), -1, dtype=torch.long,
                                 device=dev)
        self.edge_a = torch.as_tensor(st.edge_a, device=dev)
        self.edge_b = torch.as_tensor(st.edge_b, device=dev)
        self.sensor_pos = torch.as_tensor(st.sensor_pos, device=dev)
        self.k = min(candidates, st.num_sensors)

    def _ugv(self, obs: dict, info: dict | None) -> tuple[torch.Tensor, torch.Tensor]:
        mem, stop = obs["ugv_memory"], obs["ugv_stop"].long()
        W, U, B = mem.shape
        if info is not None and "done" in info:
            self.target[info["done"]] = -1
        value = torch.where(mem >= 0, mem, self.prior.expand_as(mem)).clone()
        value[:, :, ~self.free] = -1.0
        held = value.gather(-1, self.target.clamp(min=0)[..., None]).squeeze(-1)
        need_new = (self.target < 0) | (held < 0)
        # UGVs choose in turn, so no two of a world head for the same stop.
        for u in range(U):
            claimed = torch.where(self.target >= 0, self.target, stop)
            mask = torch.nn.functional.one_hot(claimed, B).bool()  # (W, U, B)
            mask[:, u] = False
            v = value[:, u].masked_fill(mask.any(dim=1), -2.0)
            self.target[:, u] = torch.where(need_new[:, u], v.argmax(dim=-1), self.target[:, u])
        arrived = stop == self.target
        release = (arrived & self.free[stop]).long()
        # After a release the target is spent: pick a new one when the UAVs are back.
        can_act = info["ugv_can_act"] if info is not None and "ugv_can_act" in info else \
            torch.ones_like(arrived)
        self.target = torch.where(arrived & can_act & (release > 0),
                                  torch.full_like(self.target, -1), self.target)
        return release, torch.where(self.target >= 0, self.target, stop)

    def _uav(self) -> torch.Tensor:
        env, cfg = self.env, self.env.cfg
        pos = env.state["uav_pos"].float()  # (W, N, 2)
        data = env.state["sensor_data"]  # (W, P)
        d = torch.cdist(pos, self.sensor_pos.expand(pos.shape[0], -1, -1))  # (W, N, P)
        d = d.masked_fill((data <= 1e-6).unsqueeze(1), float("inf"))
        dist, idx = d.topk(self.k, dim=-1, largest=False)  # (W, N, K)
        goal = self.sensor_pos[idx]  # (W, N, K, 2)
        start = pos.unsqueeze(2).expand_as(goal)
        direction = goal - start
        length = direction.norm(dim=-1, keepdim=True).clamp(min=1e-6)
        stepv = direction / length * torch.clamp(length - cfg.sensing_range * 0.5, min=0.0,
                                                 max=cfg.uav_max_travel)
        blocked = segments_touch_any(start, start + stepv, self.edge_a, self.edge_b)
        blocked |= ~torch.isfinite(dist)
        choice = torch.where(blocked, torch.full_like(dist, float("inf")), dist).argmin(dim=-1)
        move = stepv.gather(2, choice[..., None, None].expand(-1, -1, 1, 2)).squeeze(2)
        ok = ~blocked.gather(2, choice[..., None]).squeeze(2)
        move = torch.where(ok[..., None], move, torch.zeros_like(move))
        return move / cfg.uav_max_travel

    def __call__(self, obs: dict, info: dict | None = None) -> dict:
        release, target = self._ugv(obs, info)
        return {"ugv_release": release, "ugv_target": target, "uav_move": self._uav()}


POLICIES = {"random": RandomPolicy, "greedy": GreedyPolicy}
