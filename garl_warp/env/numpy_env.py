"""The NumPy backend: one :class:`ReferenceWorld` per world, the same API as Warp's.

Slow by design (a Python loop over worlds); it exists as the oracle and as the
"one world in Python" baseline of the benchmarks.
"""

from __future__ import annotations

import numpy as np
import torch

from ..metrics import EPISODE_KEYS
from .base import DEFAULT_NUM_WORLDS, BatchedEnvBase, as_numpy
from .reference import ReferenceWorld


class NumpyEnv(BatchedEnvBase):
    backend = "numpy"

    def __init__(self, map, num_worlds: int = DEFAULT_NUM_WORLDS, device: str = "cpu", seed: int = 0,
                 validate: bool | None = None, world_offset: int = 0, **options):
        super().__init__(map, num_worlds, device, seed, validate, world_offset, **options)
        self.worlds = [ReferenceWorld(self.static, self.cfg, int(self.world_seed[w]),
                                      int(self.world_index[w])) for w in range(num_worlds)]
        self.obs: dict | None = None

    def _stack_obs(self, per_world: list[dict]) -> dict:
        out = {k: torch.as_tensor(np.stack([o[k] for o in per_world]), device=self.device)
               for k in per_world[0]}
        out["ugv_stop"] = out["ugv_stop"].to(torch.int32)
        return out

    @property
    def state(self) -> dict:
        ws = self.worlds
        t = lambda x: torch.as_tensor(np.stack(x), device=self.device)  # noqa: E731
        return {
            "ugv_pos": t([w.ugv_pos for w in ws]), "ugv_stop": t([w.ugv_stop for w in ws]),
            "ugv_waiting": t([w.ugv_waiting.astype(np.int32) for w in ws]),
            "uav_pos": t([w.uav_pos for w in ws]), "uav_energy": t([w.uav_energy for w in ws]),
            "uav_released": t([w.uav_released.astype(np.int32) for w in ws]),
            "uav_window": t([w.uav_window for w in ws]),
            "sensor_pos": torch.as_tensor(self.static.sensor_pos, device=self.device),
            "sensor_data": t([w.d for w in ws]), "sensor_data0": t([w.d0 for w in ws]),
            "memory": t([w.memory for w in ws]),
            "sensor_memory": t([w.sensor_memory for w in ws]),
            "t": t([np.int32(w.t) for w in ws]), "episode": t([np.int32(w.episode) for w in ws]),
        }

    def _masks(self) -> dict:
        can_act = np.stack([~w.ugv_waiting for w in self.worlds])
        free = self.static.stop_free.astype(bool)
        can_rel = np.stack([(~w.ugv_waiting) & free[w.ugv_stop] for w in self.worlds])
        near = self.static.sp_dist <= np.float32(self.cfg.ugv_max_travel)
        target = np.stack([(~w.ugv_waiting)[:, None] & near[w.ugv_stop] for w in self.worlds])
        return {"ugv_can_act": torch.as_tensor(can_act, device=self.device),
                "ugv_can_release": torch.as_tensor(can_rel, device=self.device),
                "ugv_target_mask": torch.as_tensor(target, device=self.device)}

    def reset(self, episode: int | None = None) -> dict:
        for w in self.worlds:
            if episode is not None:
                w.episode = int(episode)
            w.reset()
        self.obs = self._stack_obs([w.observe() for w in self.worlds])
        W = self.num_worlds
        self.info = {**self._masks(), "done": torch.zeros(W, dtype=torch.bool)}
        return self.obs

    def step(self, action: dict):
        if self.validate:
            self.check_action(action)
        rel, tgt = as_numpy(action["ugv_release"]), as_numpy(action["ugv_target"])
        move = as_numpy(action["uav_move"]).astype(np.float32)
        W = self.num_worlds
        outs = [w.step(rel[i], tgt[i], move[i]) for i, w in enumerate(self.worlds)]
        done = np.array([o["done"] for o in outs])
        now = [w.observe() for w in self.worlds]
        obs = self._stack_obs(now)
        final_obs = self._stack_obs([o.get("final_obs", n) for o, n in zip(outs, now, strict=True)])
        dev = self.device
        reward = {"ugv": torch.as_tensor(np.stack([o["ugv"] for o in outs]), device=dev),
                  "uav": torch.as_tensor(np.stack([o["uav"] for o in outs]), device=dev)}
        episode = {k: torch.zeros(W, device=dev) for k in EPISODE_KEYS}
        for i, o in enumerate(outs):
            if o["done"]:
                for k in EPISODE_KEYS:
                    episode[k][i] = float(o["episode"][k])
        terminated = torch.as_tensor(done, device=dev)
        info = {"ugv_acted": torch.as_tensor(np.stack([o["ugv_acted"] for o in outs]), device=dev),
                "uav_acted": torch.as_tensor(np.stack([o["uav_acted"] for o in outs]), device=dev),
                **self._masks(), "done": terminated, "episode": episode,
                "final_obs": final_obs}
        self.obs = obs
        self.info = info
        return obs, reward, terminated, torch.zeros(W, dtype=torch.bool, device=dev), info
