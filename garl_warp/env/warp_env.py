"""The Warp backend: every world's state in device arrays, stepped by the kernel pipeline,
seen by torch zero-copy. On CUDA the step is one captured graph by default."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch
import warp as wp

from garl_warp.kernels import pipeline
from garl_warp.kernels.types import Data, Model

from ..metrics import EPISODE_METRICS
from .base import DEFAULT_NUM_WORLDS, BatchedEnvBase

wp.config.quiet = True


def _warp_device(device: torch.device) -> str:
    if device.type == "cuda":
        return f"cuda:{device.index if device.index is not None else torch.cuda.current_device()}"
    return "cpu"


class WarpEnv(BatchedEnvBase):
    """Batched worlds in Warp kernels (see :mod:`garl_warp.env.base` for the API).

    Args:
        use_graph: capture the step in a CUDA graph (default: on for CUDA; ignored on CPU).
    """

    backend = "warp"

    def __init__(self, map, num_worlds: int = DEFAULT_NUM_WORLDS, device: str = "cpu", seed: int = 0,
                 validate: bool | None = None, use_graph: bool | None = None,
                 world_offset: int = 0, **options):
        super().__init__(map, num_worlds, device, seed, validate, world_offset, **options)
        wp.init()
        self.wp_device = wp.get_device(_warp_device(self.device))
        self.use_graph = (self.device.type == "cuda") if use_graph is None else bool(use_graph)
        if self.device.type != "cuda":
            self.use_graph = False
        self._torch_stream = None
        self._stream = None
        if self.device.type == "cuda":
            current = torch.cuda.current_stream(self.device)
            # A CUDA graph cannot be captured on the legacy default stream (torch's unless
            # the caller picked another): the env then works on a stream of its own, ordered
            # against the caller's stream by events (see _ordered), never by a host sync.
            self._torch_stream = (torch.cuda.Stream(self.device) if current.cuda_stream == 0
                                  else current)
            self._stream = wp.stream_from_torch(self._torch_stream)
        self.model = Model(self.static, self.cfg, self.world_seed, self.world_index,
                           self.wp_device)
        self.data = Data(num_worlds, self.static, self.cfg, self.wp_device)
        self._make_views()
        self._graph = None
        if self.device.type == "cuda":
            # The arrays were made on Warp's own stream; the steps run on self._stream.
            wp.synchronize_device(self.wp_device)
        if self.use_graph:
            wp.force_load(device=self.wp_device)
            with self.launch_scope():
                # One plain step first, so every module and overload is built before capture.
                pipeline.reset(self.model, self.data)
                pipeline.step(self.model, self.data)
                pipeline.reset(self.model, self.data)
                with wp.ScopedCapture(device=self.wp_device, stream=self._stream) as cap:
                    pipeline.step(self.model, self.data)
            self._graph = cap.graph
            wp.synchronize_stream(self._stream)

    # ------------------------------------------------------------------ views
    def _make_views(self) -> None:
        d, W, N, S = self.data, self.num_worlds, self.num_uavs, self.cfg.crop_cells
        t = wp.to_torch
        self._act_release, self._act_target = t(d.act_release), t(d.act_target)
        self._act_move = t(d.act_move)
        self.obs = {
            "ugv_memory": t(d.memory), "ugv_stop": t(d.ugv_stop), "ugv_pos": t(d.ugv_pos),
            "uav_crop": t(d.uav_crop).view(W, N, 3, S, S), "uav_vec": t(d.uav_vec),
            "time_left": t(d.time_left),
        }
        self.reward = {"ugv": t(d.ugv_reward), "uav": t(d.uav_reward)}
        self._done_i = t(d.done)
        dev = self.device
        self.terminated = torch.zeros(W, dtype=torch.bool, device=dev)
        self.truncated = torch.zeros(W, dtype=torch.bool, device=dev)
        self._flags_i = {"ugv_acted": t(d.ugv_acted), "uav_acted": t(d.uav_acted),
                         "ugv_can_act": t(d.ugv_can_act),
                         "ugv_can_release": t(d.ugv_can_release),
                         "ugv_target_mask": t(d.ugv_target_mask)}
        self._flags = {k: torch.zeros(v.shape, dtype=torch.bool, device=dev)
                       for k, v in self._flags_i.items()}
        episode = {m.key: t(getattr(d, m.field)) for m in EPISODE_METRICS}
        final = {"ugv_memory": t(d.final_memory), "ugv_stop": t(d.final_ugv_stop),
                 "ugv_pos": t(d.final_ugv_pos),
                 "uav_crop": t(d.final_uav_crop).view(W, N, 3, S, S),
                 "uav_vec": t(d.final_uav_vec), "time_left": t(d.final_time_left)}
        self.info = {**self._flags, "done": self.terminated, "episode": episode,
                     "final_obs": final}
        self.state = _ReadOnly({
            "ugv_pos": t(d.ugv_pos), "ugv_stop": t(d.ugv_stop),
            "ugv_waiting": t(d.ugv_waiting), "uav_pos": t(d.uav_pos),
            "uav_energy": t(d.uav_energy), "uav_released": t(d.uav_released),
            "uav_window": t(d.uav_window), "sensor_pos": t(self.model.sensor_pos),
            "sensor_data": t(d.d), "sensor_data0": t(d.d0), "memory": t(d.memory),
            "sensor_memory": t(d.sensor_memory),
            "t": t(d.t), "episode": t(d.episode),
        })

    def _refresh_flags(self) -> None:
        torch.ne(self._done_i, 0, out=self.terminated)
        for k, v in self._flags_i.items():
            torch.ne(v, 0, out=self._flags[k])

    # ------------------------------------------------------------------- API
    def reset(self, episode: int | None = None) -> dict:
        """Reset every world (to episode number ``episode`` when given: it picks the d0
        draw); returns the observation dict (views, overwritten by the next step)."""
        if episode is not None:
            t = wp.to_torch(self.data.episode)
            t.fill_(int(episode))
        with self._ordered():
            with self.launch_scope():
                pipeline.reset(self.model, self.data)
            self._done_i.zero_()
            self._refresh_flags()
        return self.obs

    def step(self, action: dict):
        """One slot for every world. Returns (obs, reward, terminated, truncated, info),
        all views of device memory that the next step overwrites."""
        if self.validate:
            self.check_action(action)
        with self._ordered():
            self.load_action(action)
            with self.launch_scope():
                if self._graph is not None:
                    wp.capture_launch(self._graph)
                else:
                    pipeline.step(self.model, self.data)
            self._refresh_flags()
        return self.obs, self.reward, self.terminated, self.truncated, self.info

    def load_action(self, action: dict) -> None:
        """Copy ``action`` (the dict :meth:`step` takes) into the device arrays the kernels
        read. :meth:`step` does this itself; the per-stage profile calls it, then runs
        ``kernels.pipeline.STAGES`` one at a time inside :meth:`launch_scope`."""
        self._act_release.copy_(action["ugv_release"])
        self._act_target.copy_(action["ugv_target"])
        self._act_move.copy_(action["uav_move"])

    @contextlib.contextmanager
    def launch_scope(self) -> Iterator[None]:
        """Warp's device and the env's stream, where every launch of this env runs."""
        with wp.ScopedDevice(self.wp_device), wp.ScopedStream(self._stream):
            yield

    @contextlib.contextmanager
    def _ordered(self):
        """Run the block on the env's stream, after the caller's pending work (the actions)
        and before anything the caller queues next (reading the observations)."""
        if self._torch_stream is None:
            yield
            return
        caller = torch.cuda.current_stream(self.device)
        if caller == self._torch_stream:
            yield
            return
        self._torch_stream.wait_stream(caller)
        with torch.cuda.stream(self._torch_stream):
            yield
        caller.wait_stream(self._torch_stream)


class _ReadOnly(dict):
    """A dict of tensors that refuses item assignment (the tensors are live state)."""

    def __setitem__(self, key, value):
        raise TypeError("env.state is read-only; it views the live world state")
