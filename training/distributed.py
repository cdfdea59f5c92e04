"""Multi-process training with torch.distributed (``torchrun --nproc-per-node N``).

Each rank owns its own batch of worlds (on its own GPU with NCCL, or on the CPU with
gloo); gradients are averaged with one all-reduce per optimiser step, metrics are
averaged across ranks, and only rank 0 writes logs and checkpoints.
"""

from __future__ import annotations

import os

import torch
import torch.distributed as dist


def setup(device: str) -> tuple[int, int, str]:
    """Join the process group when launched by torchrun. Returns (rank, size, device):
    under CUDA each rank takes the GPU of its LOCAL_RANK."""
    size = int(os.environ.get("WORLD_SIZE", "1"))
    if size <= 1:
        return 0, 1, device
    if not dist.is_initialized():
        dist.init_process_group("nccl" if device.startswith("cuda") else "gloo")
    if device.startswith("cuda"):
        local = int(os.environ.get("LOCAL_RANK", "0"))
        torch.cuda.set_device(local)
        device = f"cuda:{local}"
    return dist.get_rank(), dist.get_world_size(), device


def active() -> bool:
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def average_gradients(params: list[torch.nn.Parameter]) -> None:
    """Replace every gradient by its mean over the ranks (one flat all-reduce)."""
    if not active():
        return
    grads = [p.grad if p.grad is not None else torch.zeros_like(p) for p in params]
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat)
    flat /= dist.get_world_size()
    offset = 0
    for p, g in zip(params, grads, strict=True):
        n = g.numel()
        p.grad = flat[offset:offset + n].view_as(p).clone()
        offset += n


def mean_over_ranks(values: dict[str, float], device) -> dict[str, float]:
    """Average a dict of floats over the ranks (identity in a single process)."""
    if not active():
        return values
    keys = sorted(values)
    t = torch.tensor([values[k] for k in keys], dtype=torch.float64, device=device)
    dist.all_reduce(t)
    t /= dist.get_world_size()
    return dict(zip(keys, t.tolist(), strict=True))


def sum_over_ranks(x: int, device) -> int:
    if not active():
        return x
    t = torch.tensor([x], dtype=torch.int64, device=device)
    dist.all_reduce(t)
    return int(t.item())


def sum_tensor(t: torch.Tensor) -> torch.Tensor:
    """The element-wise sum of ``t`` over the ranks (``t`` itself in a single process)."""
    if not active():
        return t
    t = t.clone()
    dist.all_reduce(t)
    return t


def mean_scalar(x: torch.Tensor) -> float:
    """A scalar tensor's mean over the ranks, as a float (one host sync)."""
    return float(sum_tensor(x.detach().float().reshape(1))) / (dist.get_world_size()
                                                               if active() else 1)


def broadcast_object(obj):
    """Rank 0's value of ``obj`` on every rank."""
    if not active():
        return obj
    box = [obj]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def broadcast_parameters(modules: list[torch.nn.Module]) -> None:
    """Start every rank from rank 0's weights."""
    if not active():
        return
    for m in modules:
        for p in m.state_dict().values():
            dist.broadcast(p, src=0)


def parameter_spread(modules: list[torch.nn.Module], device) -> float:
    """Largest difference between any rank's parameters and rank 0's (0 when in sync)."""
    if not active():
        return 0.0
    flat = torch.cat([p.detach().reshape(-1).float() for m in modules for p in m.parameters()])
    ref = flat.clone()
    dist.broadcast(ref, src=0)
    spread = (flat - ref).abs().max().reshape(1).to(torch.float64)
    dist.all_reduce(spread, op=dist.ReduceOp.MAX)
    return float(spread.item())


def finish() -> None:
    if active():
        dist.barrier()
        dist.destroy_process_group()
