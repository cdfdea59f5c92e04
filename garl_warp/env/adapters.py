"""Adapters users expect: a Gymnasium ``VectorEnv`` and a PettingZoo ``ParallelEnv``.

Both wrap the batched env and hand out NumPy arrays (copies on CUDA, shared memory on the
CPU). The native batched API stays the fast path for training.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from pettingzoo import ParallelEnv

from . import make_env
from .config import CROP_CHANNELS, UAV_VEC

VECTOR_ENVS = 4
"""Worlds of a Gymnasium vector env built without ``num_envs``."""


def _np(x: torch.Tensor) -> np.ndarray:
    return x.detach().cpu().numpy()


def _obs_space(env) -> spaces.Dict:
    U, N, B, S = env.num_ugvs, env.num_uavs, env.num_stops, env.cfg.crop_cells
    return spaces.Dict({
        "ugv_memory": spaces.Box(0.0, np.inf, (U, B), np.float32),
        "ugv_stop": spaces.Box(0, B - 1, (U,), np.int32),
        "ugv_pos": spaces.Box(0.0, np.float32(max(env.static.width, env.static.height)),
                              (U, 2), np.float32),
        "uav_crop": spaces.Box(0.0, np.inf, (N, CROP_CHANNELS, S, S), np.float32),
        "uav_vec": spaces.Box(-np.inf, np.inf, (N, UAV_VEC), np.float32),
        "time_left": spaces.Box(0.0, 1.0, (), np.float32),
    })


def _act_space(env) -> spaces.Dict:
    U, N, B = env.num_ugvs, env.num_uavs, env.num_stops
    return spaces.Dict({
        "ugv_release": spaces.MultiBinary(U),
        "ugv_target": spaces.MultiDiscrete(np.full(U, B)),
        "uav_move": spaces.Box(-1.0, 1.0, (N, 2), np.float32),
    })


class GarlVectorEnv(VectorEnv):
    """``gymnasium.vector.VectorEnv`` over the batched worlds (same-step autoreset).

    The reward is the team reward: mean UGV reward + mean UAV reward per world; the
    per-agent rewards are in ``info["reward_ugv"]`` and ``info["reward_uav"]``.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, map="kaist-like", num_envs: int = VECTOR_ENVS, **kwargs):
        self.env = make_env(map, num_worlds=num_envs, **kwargs)
        self.num_envs = num_envs
        self.single_observation_space = _obs_space(self.env)
        self.single_action_space = _act_space(self.env)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space,
                                                              num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)

    def _obs(self, obs: dict) -> dict:
        return {k: _np(v) for k, v in obs.items()}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None and seed != self.env.seed:
            kw = {**self.env.cfg.to_dict(), "device": str(self.env.device)}
            self.env = make_env(self.env.map, num_worlds=self.num_envs, seed=seed, **kw)
        return self._obs(self.env.reset()), {}

    def step(self, actions: dict):
        dev = self.env.device
        a = {"ugv_release": torch.as_tensor(np.asarray(actions["ugv_release"]), device=dev,
                                            dtype=torch.int64),
             "ugv_target": torch.as_tensor(np.asarray(actions["ugv_target"]), device=dev,
                                           dtype=torch.int64),
             "uav_move": torch.as_tensor(np.asarray(actions["uav_move"], dtype=np.float32),
                                         device=dev)}
        obs, rew, term, trunc, info = self.env.step(a)
        team = rew["ugv"].mean(dim=1) + rew["uav"].mean(dim=1)
        out_info = {"reward_ugv": _np(rew["ugv"]), "reward_uav": _np(rew["uav"]),
                    "episode": {k: _np(v) for k, v in info["episode"].items()},
                    "final_obs": {k: _np(v) for k, v in info["final_obs"].items()}}
        return self._obs(obs), _np(team), _np(term), _np(trunc), out_info


def vector_env(map="kaist-like", num_envs: int = VECTOR_ENVS, **kwargs) -> GarlVectorEnv:
    """A Gymnasium vector env of ``num_envs`` worlds (``make_env`` keyword arguments)."""
    return GarlVectorEnv(map, num_envs=num_envs, **kwargs)


class GarlParallelEnv(ParallelEnv):
    """One world as a PettingZoo ``ParallelEnv``: agents ``ugv_0..`` and ``uav_0..``.

    UGV action: ``[release (0/1), target stop]``; UAV action: a move in [-1, 1]^2.
    UGV observation: its memory (B,), every UGV's stop (U,) and position (U, 2), the
    fraction of the episode left (1,);
    UAV observation: its crop (3, S, S) and vector (6,).
    """

    metadata = {"name": "garl_warp_v0", "render_modes": []}

    def __init__(self, map="kaist-like", **kwargs):
        self._kwargs = kwargs
        self._make(map, kwargs.pop("seed", 0))
        U, N = self.env.num_ugvs, self.env.num_uavs
        self.possible_agents = [f"ugv_{u}" for u in range(U)] + [f"uav_{v}" for v in range(N)]
        self.agents: list[str] = []
        B, S = self.env.num_stops, self.env.cfg.crop_cells
        ext = np.float32(max(self.env.static.width, self.env.static.height))
        ugv_obs = spaces.Dict({"memory": spaces.Box(0.0, np.inf, (B,), np.float32),
                               "ugv_stop": spaces.Box(0, B - 1, (U,), np.int32),
                               "ugv_pos": spaces.Box(0.0, ext, (U, 2), np.float32),
                               "time_left": spaces.Box(0.0, 1.0, (1,), np.float32)})
        uav_obs = spaces.Dict({"crop": spaces.Box(0.0, np.inf, (CROP_CHANNELS, S, S), np.float32),
                               "vec": spaces.Box(-np.inf, np.inf, (UAV_VEC,), np.float32)})
        self._obs_spaces = {a: ugv_obs if a.startswith("ugv") else uav_obs
                            for a in self.possible_agents}
        self._act_spaces = {a: spaces.MultiDiscrete([2, B]) if a.startswith("ugv") else
                            spaces.Box(-1.0, 1.0, (2,), np.float32) for a in self.possible_agents}

    def _make(self, map, seed: int) -> None:
        self.env = make_env(map, num_worlds=1, seed=seed, **self._kwargs)
        self._seed = seed

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self._act_spaces[agent]

    def _split(self, obs: dict) -> dict:
        mem, stop, pos = _np(obs["ugv_memory"][0]), _np(obs["ugv_stop"][0]), _np(obs["ugv_pos"][0])
        crop, vec = _np(obs["uav_crop"][0]), _np(obs["uav_vec"][0])
        left = _np(obs["time_left"][:1]).astype(np.float32)
        out = {}
        for a in self.agents:
            i = int(a.split("_")[1])
            if a.startswith("ugv"):
                out[a] = {"memory": mem[i].copy(), "ugv_stop": stop.astype(np.int32).copy(),
                          "ugv_pos": pos.astype(np.float32).copy(), "time_left": left.copy()}
            else:
                out[a] = {"crop": crop[i].copy(), "vec": vec[i].copy()}
        return out

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None and seed != self._seed:
            self._make(self.env.map, seed)
        self.agents = list(self.possible_agents)
        obs = self.env.reset()
        return self._split(obs), {a: {} for a in self.agents}

    def step(self, actions: dict):
        U, N, dev = self.env.num_ugvs, self.env.num_uavs, self.env.device
        rel, tgt = torch.zeros(1, U, dtype=torch.long), torch.zeros(1, U, dtype=torch.long)
        move = torch.zeros(1, N, 2)
        for a, act in actions.items():
            i = int(a.split("_")[1])
            if a.startswith("ugv"):
                rel[0, i], tgt[0, i] = int(act[0]), int(act[1])
            else:
                move[0, i] = torch.as_tensor(np.asarray(act, dtype=np.float32))
        obs, rew, term, trunc, info = self.env.step(
            {"ugv_release": rel.to(dev), "ugv_target": tgt.to(dev), "uav_move": move.to(dev)})
        done = bool(term[0])
        r_ugv, r_uav = _np(rew["ugv"][0]), _np(rew["uav"][0])
        rewards = {a: float(r_ugv[int(a[4:])] if a.startswith("ugv") else r_uav[int(a[4:])])
                   for a in self.agents}
        # Past the task's end the world has auto-reset: report the final observation.
        obs_out = self._split(info["final_obs"] if done else obs)
        terms = {a: done for a in self.agents}
        truncs = {a: False for a in self.agents}
        infos = {a: {} for a in self.agents}
        if done:
            self.agents = []
        return obs_out, rewards, terms, truncs, infos


def parallel_env(map="kaist-like", **config) -> GarlParallelEnv:
    """One world as a PettingZoo ParallelEnv (``make_env`` keyword arguments)."""
    return GarlParallelEnv(map, **config)
