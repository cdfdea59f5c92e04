"""R parameter sets of one network, stacked in one (R, P) tensor, and what trains them as
R independent networks: the forward run by run on each run's slice or batched
(``torch.func.vmap`` over ``functional_call``), gradient-norm clipping per run and Adam
per run, each a few operations on the whole tensor.

A population of R runs of one method holds its networks this way; a lone run is R = 1,
so both follow one code path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.func import functional_call, vmap

from .ppo import row_sum


class _Method(nn.Module):
    """Calls ``inner.<name>``: ``functional_call`` runs ``forward`` only."""

    def __init__(self, inner: nn.Module, name: str):
        super().__init__()
        self.inner, self.name = inner, name

    def forward(self, *args):
        return getattr(self.inner, self.name)(*args)


class StackedModule:
    """R copies of ``modules[0]``'s architecture with each module's own parameters.

    The parameters of all runs live in one (R, P) tensor, :attr:`flat`, row r holding run
    r's P values in the module's parameter order: gradient clipping, the gradient
    all-reduce and Adam are then a handful of operations on one tensor, however many
    parameter tensors the network has (41 in GARL's UGV network; one by one, their
    optimiser steps cost more than a minibatch's forward and backward on a card).

    Args:
        modules: R modules of one architecture (built with each run's seed); the first
            keeps the structure and the buffers, which the runs share (the stop graph).
        direct: with R = 1, call the module directly rather than under vmap
            (``TrainConfig.lone_direct``).
        loop: with R > 1, call the module once per run rather than once under vmap
            (``TrainConfig.population_calls = "loop"``).

    Attributes:
        flat: (R, P) leaf tensor of every run's parameters, trained in place.
        names, shapes: the parameters' names and shapes, in :attr:`flat`'s order.
    """

    def __init__(self, modules: list[nn.Module], direct: bool = False, loop: bool = False):
        self.base = modules[0]
        self.runs = len(modules)
        named = list(self.base.named_parameters())
        self.names = [n for n, _ in named]
        self.shapes = [tuple(p.shape) for _, p in named]
        dtypes = {p.dtype for _, p in named}
        if len(dtypes) != 1:
            raise ValueError(f"StackedModule: {type(self.base).__name__} mixes parameter "
                             f"dtypes {sorted(map(str, dtypes))}")
        self.flat = torch.stack([
            torch.cat([dict(m.named_parameters())[n].detach().reshape(-1) for n in self.names])
            for m in modules]).clone().requires_grad_(True)
        self._calls: dict[str, _Method] = {}
        self._direct = direct and self.runs == 1
        self._loop = loop and self.runs > 1

    def split(self, t: torch.Tensor) -> dict[str, torch.Tensor]:
        """Views of an (R, P) tensor laid out as :attr:`flat` (its gradient, an Adam
        moment) as name -> (R, *shape)."""
        out, o = {}, 0
        for n, shape in zip(self.names, self.shapes, strict=True):
            k = math.prod(shape)
            out[n] = t[:, o:o + k].view(t.shape[0], *shape)
            o += k
        return out

    @property
    def params(self) -> dict[str, torch.Tensor]:
        """name -> (R, *shape) views of :attr:`flat` (gradients reach :attr:`flat`)."""
        return self.split(self.flat)

    def call(self, name: str, *args):
        """``base.<name>(*args)`` for every run. Shapes: every tensor of ``args`` (and of
        the output) has the run dim first, (R, ...). A lone run (R = 1) is vmapped too
        (unless built ``direct``): the same kernels for every R keep a population's runs
        closest to lone ones. Built ``loop``, a population calls the module run by run on
        each run's slice: R launches of each kernel instead of one batched one, which pays
        where one run's batch already fills the device and vmap's batched weights reach
        slow kernels (docs/benchmarks.md)."""
        if name not in self._calls:
            self._calls[name] = _Method(self.base, name)
        wrapper = self._calls[name]
        def one(p, *a):
            return functional_call(wrapper, {f"inner.{n}": v for n, v in p.items()}, a)

        if self._direct or self._loop:
            params = self.params
            outs = [functional_call(wrapper, {f"inner.{n}": v[r] for n, v in params.items()},
                                    tuple(_tree(a, lambda t, r=r: t[r]) for a in args))
                    for r in range(self.runs)]
            return _stack(outs)
        in_dims = (0, *(None if a is None else 0 for a in args))
        try:
            return vmap(one, in_dims=in_dims, randomness="error")(self.params, *args)
        except torch.OutOfMemoryError:
            raise  # the trainer's memory message, not "cannot be batched"
        except (RuntimeError, ValueError) as e:
            # A network vmap cannot batch (an in-place index write, an LSTM cell) still
            # trains alone, called directly; a population of it cannot.
            if self.runs > 1:
                raise ValueError(f"StackedModule: {type(self.base).__name__} cannot be "
                                 f"batched over a population ({e}); train its seeds one by "
                                 "one") from None
            self._direct = True
            return self.call(name, *args)

    def rebase(self, base: nn.Module) -> None:
        """Take ``base`` (same architecture) for the structure and buffers: e.g. another
        stop graph (``TrainConfig.map_seeds``); the parameters stay."""
        self.base = base
        self._calls.clear()

    def run_state_dict(self, r: int) -> dict[str, torch.Tensor]:
        """Run r's ``state_dict`` in the format of a lone module's (buffers included)."""
        out = {k: v for k, v in self.base.state_dict().items()}
        # Copies: a view would carry the whole (R, P) storage into a saved checkpoint.
        out.update({n: v[r].detach().clone() for n, v in self.params.items()})
        return out

    @torch.no_grad()
    def load_run_state_dict(self, r: int, state: dict[str, torch.Tensor]) -> None:
        """Put back run r's parameters from a lone module's ``state_dict``.

        The state is first loaded strictly into ``base`` (whose own parameters are never
        trained): weights of another method or size fail there with torch's own message,
        naming the module and the first missing, unexpected or mis-sized key."""
        self.base.load_state_dict(state)
        for n, v in self.params.items():
            v[r].copy_(state[n])

    def module_of(self, r: int) -> nn.Module:
        """``base`` with run r's parameters loaded (for evaluation and the spread check)."""
        self.base.load_state_dict(self.run_state_dict(r))
        return self.base

    def zero_grad(self) -> None:
        self.flat.grad = None


def _stack(outs: list):
    """The runs' outputs (tensors, or dicts, lists and tuples of them) stacked along a new
    leading run dim; one run's only gain the dim (a view, no copy)."""
    x = outs[0]
    if isinstance(x, torch.Tensor):
        return x.unsqueeze(0) if len(outs) == 1 else torch.stack(outs)
    if isinstance(x, dict):
        return {k: _stack([o[k] for o in outs]) for k in x}
    if isinstance(x, list | tuple):
        return type(x)(_stack([o[i] for o in outs]) for i in range(len(x)))
    return x


def _tree(x, fn):
    if isinstance(x, torch.Tensor):
        return fn(x)
    if isinstance(x, dict):
        return {k: _tree(v, fn) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return type(x)(_tree(v, fn) for v in x)
    return x


@torch.no_grad()
def clip_grad_norm(params: list[torch.Tensor], max_norm: float) -> torch.Tensor:
    """Clip each run's gradient to ``max_norm`` (torch's ``clip_grad_norm_`` per run).
    Shapes: params (R, ...) each -> the norms before clipping (R,)."""
    grads = [p.grad if p.grad is not None else torch.zeros_like(p) for p in params]
    norms = torch.stack([row_sum(g * g).sqrt() for g in grads])
    norms = row_sum((norms * norms).T.contiguous()).sqrt()
    coef = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(coef.view(-1, *([1] * (g.dim() - 1))))
    return norms


class StackedAdam:
    """Adam with L2 weight decay (``torch.optim.Adam``'s arithmetic, element by element)
    over a :class:`StackedModule`'s (R, P) parameters, with a step count per run, stepping
    only the runs asked to; its state reads and writes ``torch.optim.Adam``'s format.

    Args:
        net: the stacked parameters. lr: the step size, one for all runs or one per run
            (R values). eps, weight_decay, betas: Adam's.
    """

    def __init__(self, net: StackedModule, lr: float | Sequence[float],
                 eps: float = 1e-8, weight_decay: float = 0.0,
                 betas: tuple[float, float] = (0.9, 0.999)):
        self.net = net
        flat = net.flat
        R = flat.shape[0]
        lrs = [float(lr)] * R if isinstance(lr, int | float) else [float(x) for x in lr]
        if len(lrs) != R:
            raise ValueError(f"StackedAdam: {len(lrs)} step sizes for {R} runs")
        # float64 as the bias corrections are: lr / bc1 has a lone run's bits either way.
        self.lrs = lrs
        self.lr = torch.tensor(lrs, dtype=torch.float64, device=flat.device)
        self.eps, self.weight_decay, self.betas = eps, weight_decay, betas
        self.steps = torch.zeros(R, dtype=torch.float64, device=flat.device)
        self.exp_avg = torch.zeros_like(flat, requires_grad=False)
        self.exp_avg_sq = torch.zeros_like(flat, requires_grad=False)

    @torch.no_grad()
    def step(self, active: torch.Tensor) -> None:
        """One Adam step of the runs where ``active`` (R,) bool is set."""
        b1, b2 = self.betas
        p = self.net.flat
        steps = self.steps + active.double()
        bc1 = 1 - b1 ** steps.clamp(min=1)
        bc2 = 1 - b2 ** steps.clamp(min=1)
        step_size = (self.lr / bc1).float()[:, None]
        bc2_sqrt = bc2.sqrt().float()[:, None]
        on = active[:, None]
        g = p.grad if p.grad is not None else torch.zeros_like(p)
        if self.weight_decay:
            g = g.add(p, alpha=self.weight_decay)
        m = self.exp_avg.lerp(g, 1 - b1)
        v = self.exp_avg_sq.mul(b2).addcmul_(g, g, value=1 - b2)
        denom = (v.sqrt() / bc2_sqrt).add_(self.eps)
        new = p - step_size * m / denom
        p.copy_(torch.where(on, new, p))
        self.exp_avg.copy_(torch.where(on, m, self.exp_avg))
        self.exp_avg_sq.copy_(torch.where(on, v, self.exp_avg_sq))
        self.steps.copy_(steps)  # in place: a CUDA graph of the step keeps its address

    def run_state_dict(self, r: int) -> dict:
        """Run r's state in ``torch.optim.Adam.state_dict``'s format (parameters numbered
        in module order)."""
        avg, sq = self.net.split(self.exp_avg), self.net.split(self.exp_avg_sq)
        state = {} if self.steps[r] == 0 else {
            i: {"step": torch.tensor(float(self.steps[r])), "exp_avg": avg[n][r].clone(),
                "exp_avg_sq": sq[n][r].clone()}
            for i, n in enumerate(self.net.names)}
        group = {"lr": self.lrs[r], "betas": self.betas, "eps": self.eps,
                 "weight_decay": self.weight_decay, "amsgrad": False, "maximize": False,
                 "foreach": None, "capturable": False, "differentiable": False,
                 "fused": None, "params": list(range(len(self.net.names)))}
        return {"state": state, "param_groups": [group]}

    @torch.no_grad()
    def load_run_state_dict(self, r: int, state: dict) -> None:
        """Put back run r's state from :meth:`run_state_dict`'s (or a lone
        ``torch.optim.Adam``'s) format."""
        per = state["state"]
        names = self.net.names
        if len(per) not in (0, len(names)):
            raise ValueError(f"StackedAdam: the state has {len(per)} parameters, the network "
                             f"{len(names)}")
        avg, sq = self.net.split(self.exp_avg), self.net.split(self.exp_avg_sq)
        for i, n in enumerate(names):
            s = per.get(i) if i in per else per.get(str(i))
            avg[n][r].copy_(s["exp_avg"] if s else 0)
            sq[n][r].copy_(s["exp_avg_sq"] if s else 0)
        first = per.get(0, per.get("0")) if per else None
        self.steps[r] = float(first["step"]) if first else 0.0
