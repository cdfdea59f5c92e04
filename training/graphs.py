"""CUDA graphs of the update's minibatch steps and the rollout's policy calls
(``TrainConfig.cuda_graphs``).

One minibatch step of the IPPO update (gather, forward, loss, backward, gradient clip,
Adam) is ~1,000 small kernels; on a card the host cannot launch them as fast as the card
runs them (an update of one run at 2,048 worlds on an H200: 2.1 s of kernels in ~3 s,
docs/benchmarks.md). Captured once per input shape and replayed, a step is one launch.
Likewise the policies' forward and the action draws of one rollout slot (the env's step
is a graph of its own, ``garl_warp.env.warp_env``).

The step must then be a pure function of device tensors at fixed addresses: its inputs
are copied into the graph's own tensors before each replay, the state it changes
(parameters, Adam moments and step counts) is changed in place, and it never reads a
value on the host. The first call of a shape runs eagerly on a side stream (the warm-up
a capture needs: cuBLAS workspaces, autograd's streams) and is a real step; the second
captures and replays; later ones replay. A step that cannot be captured (a host sync
somewhere in a network) warns once and runs launch by launch.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import torch
from torch.utils._pytree import tree_flatten, tree_unflatten


def bucket(width: int) -> int:
    """``width`` rounded up to the next of 16 steps per octave (m 2^k, 16 <= m < 32), so
    an update whose minibatch width drifts from iteration to iteration replays a handful of
    graphs instead of capturing a new one each time (at most 1/16 of the rows padding)."""
    if width <= 32:
        return max(1, width)
    k = width.bit_length() - 5
    m = -(-width // (1 << k))
    return m << k


class GraphedStep:
    """``fn(*args)`` on CUDA tensors, captured as one CUDA graph per tuple of the args'
    shapes and dtypes and replayed (module docstring).

    Args:
        fn: the step; it returns a tensor or a dict / tuple of tensors, computed on the
            device from ``args`` and from state it keeps at fixed addresses.
        pool: the memory pool the graphs allocate from (default: a new one); the graphs
            of one trainer share it, so each capture reuses the others' freed
            temporaries. A graph's outputs are valid until the next replay of any graph of
            the pool: read them (or copy them) before.
    """

    def __init__(self, fn: Callable, pool=None):
        self.fn = fn
        self.pool = pool if pool is not None else torch.cuda.graph_pool_handle()
        self._graphs: dict[tuple, tuple] = {}
        self._warm: set[tuple] = set()
        self._eager: set[tuple] = set()

    @property
    def captured(self) -> int:
        """How many graphs (input shapes) are captured."""
        return len(self._graphs)

    @property
    def failed(self) -> int:
        """How many input shapes could not be captured (they run launch by launch)."""
        return len(self._eager)

    def __call__(self, *args):
        """``fn(*args)``; ``args`` are tensors or dicts, lists and tuples of them (the
        graph's key is their structure, shapes and dtypes)."""
        leaves, spec = tree_flatten(args)
        key = (spec, *((tuple(a.shape), a.dtype) for a in leaves))
        if key not in self._graphs:
            if key not in self._warm:
                self._warm.add(key)
                side = torch.cuda.Stream()
                side.wait_stream(torch.cuda.current_stream())
                with torch.cuda.stream(side):
                    out = self.fn(*args)
                torch.cuda.current_stream().wait_stream(side)
                return out
            if key in self._eager:
                return self.fn(*args)
            static = [a.clone() for a in leaves]
            graph = torch.cuda.CUDAGraph()
            try:
                with torch.cuda.graph(graph, pool=self.pool):
                    out = self.fn(*tree_unflatten(static, spec))
            except RuntimeError as e:
                # Something in fn cannot be captured (a host sync in a method's network):
                # that shape runs launch by launch from now on, with the same results.
                # Nothing ran on the device during the failed capture.
                self._eager.add(key)
                warnings.warn(f"CUDA graph capture failed, the step runs without a graph "
                              f"({str(e).splitlines()[0]})", stacklevel=2)
                return self.fn(*args)
            self._graphs[key] = (graph, static, out)
        graph, static, out = self._graphs[key]
        for s, a in zip(static, leaves, strict=True):
            s.copy_(a)
        graph.replay()
        return out
