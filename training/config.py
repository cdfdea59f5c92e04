"""Training configuration (algorithm defaults live here; world defaults beside the env)."""

from __future__ import annotations

from dataclasses import dataclass, field

from garl_warp.env.config import EnvConfig


@dataclass
class TrainConfig:
    """IPPO training of GARL or one of its ablations (paper Algorithm 1)."""

    method: str = "garl"
    """garl | garl-no-mc | garl-no-e | garl-no-mc-e (paper Table III)."""
    map: str = "kaist-like"
    """Built-in map name, map file or folder (see ``garl-warp maps``)."""
    num_worlds: int | None = None
    """Worlds stepped together; default by device: 4096 on CUDA, 32 on the CPU."""
    iterations: int | None = None
    """Training iterations (one T-slot episode per world each); default by device:
    300 on CUDA, 150 on the CPU."""
    max_minutes: float | None = None
    """Stop (with a checkpoint) once this much wall time has passed; default 12 on the
    CPU so that ``scripts/train.sh`` ends within 15 minutes, none on CUDA."""
    seed: int = 0
    """Run seed: the env draws, the initial weights and the sampling all follow it."""
    device: str = "auto"
    """cpu | cuda | cuda:N | auto (CUDA when available)."""
    run_dir: str = "runs"
    """Runs go to {run_dir}/{map}__{method}__{seed}__{time}/."""
    resume: str | None = None
    """A run folder (or its checkpoint.pt) to continue from its last checkpoint."""
    checkpoint_every: int = 10
    """Iterations between checkpoints (one is always written at the end)."""
    lr_ugv: float = 1e-3
    """Adam step size of the UGV policy (ours)."""
    lr_uav: float = 1e-3
    """Adam step size of the UAV policy (ours)."""
    gamma: float = 0.99
    """Discount per decision (ours)."""
    gae_lambda: float = 0.95
    """GAE lambda (ours)."""
    clip: float = 0.2
    """epsilon_1, the ratio clip of eq. 15 (ours)."""
    value_clip: float = 0.2
    """epsilon_2, the value clip of eq. 16 (ours)."""
    vf_coef: float = 0.5
    """c_1 of eq. 2 (ours)."""
    ent_coef: float = 0.001
    """c_2 of eq. 2 (ours; larger values keep the UAVs' moves random and beta high)."""
    epochs: int = 4
    """J, passes over each batch (ours)."""
    minibatches: int = 4
    """Minibatches per pass (ours)."""
    max_grad_norm: float = 0.5
    """Gradient norm clip (ours)."""
    hidden: int = 64
    """Feature size of the UGV networks (ours)."""
    mc_layers: int = 3
    """L^MC (paper Table II best: 3)."""
    e_layers: int = 3
    """L^E (paper Table II best: 3)."""
    threshold: float = 500.0
    """q of eq. 19, metres (ours)."""
    amp: bool = True
    """bfloat16 autocast for the forward passes on CUDA (ignored on the CPU)."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """World parameters (SPEC §1 defaults)."""

    def resolved(self) -> TrainConfig:
        """Fill the device-dependent defaults."""
        import torch

        from garl_warp.models.ugv_policy import METHODS

        if self.method not in METHODS:
            raise ValueError(f"TrainConfig.method {self.method!r} is not one of {METHODS}")
        dev = check_device(self.device, "TrainConfig.device")
        if dev == "auto":
            dev = "cuda" if torch.cuda.is_available() else "cpu"
        if dev.startswith("cuda") and not torch.cuda.is_available():
            raise ValueError(f"TrainConfig.device {dev!r}: CUDA is not available")
        if dev.startswith("cuda:") and int(dev[5:]) >= torch.cuda.device_count():
            raise ValueError(f"TrainConfig.device {dev!r}: only {torch.cuda.device_count()} "
                             "CUDA device(s)")
        cuda = dev.startswith("cuda")
        out = TrainConfig(**{**self.__dict__, "device": dev})
        if out.num_worlds is None:
            out.num_worlds = 4096 if cuda else 32
        if out.iterations is None:
            out.iterations = 300 if cuda else 150
        if out.max_minutes is None and not cuda:
            out.max_minutes = 12.0
        for name in ("num_worlds", "iterations", "epochs", "minibatches", "checkpoint_every"):
            v = getattr(out, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"TrainConfig.{name} must be an integer >= 1, got {v!r}")
        check_ranges(out)
        self.env.validate()
        return out


# Allowed ranges of the numeric fields: name -> (low, high, low_open, high_open); a field
# that a config does not have is skipped.
RANGES = {
    "hidden": (1, None, False, False), "mc_layers": (1, None, False, False),
    "e_layers": (1, None, False, False), "lr_ugv": (0.0, None, True, False),
    "lr_uav": (0.0, None, True, False), "gamma": (0.0, 1.0, False, False),
    "gae_lambda": (0.0, 1.0, False, False), "clip": (0.0, None, True, False),
    "value_clip": (0.0, None, True, False), "vf_coef": (0.0, None, False, False),
    "ent_coef": (0.0, None, False, False), "max_grad_norm": (0.0, None, True, False),
    "threshold": (0.0, None, True, False), "max_minutes": (0.0, None, True, False),
}


def check_ranges(cfg) -> None:
    """Raise ``ValueError`` naming the first numeric field of ``cfg`` outside its range
    (``None`` is allowed where the field is optional)."""
    import math

    for name, (lo, hi, lo_open, hi_open) in RANGES.items():
        if not hasattr(cfg, name):
            continue
        v = getattr(cfg, name)
        if v is None and name == "max_minutes":
            continue
        integer = type(lo) is int
        ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        ok = ok and (not integer or isinstance(v, int))
        ok = ok and (lo is None or (v > lo if lo_open else v >= lo))
        ok = ok and (hi is None or (v < hi if hi_open else v <= hi))
        if not ok:
            want = ("an integer" if integer else "a finite number") + \
                (f" {'>' if lo_open else '>='} {lo}" if lo is not None else "") + \
                (f" and {'<' if hi_open else '<='} {hi}" if hi is not None else "")
            raise ValueError(f"TrainConfig.{name} must be {want}, got {v!r}")


def check_device(device: str, what: str = "device") -> str:
    """``device`` if it is cpu, cuda, cuda:N or auto, else ``ValueError`` naming it."""
    import re

    if not isinstance(device, str) or not re.fullmatch(r"cpu|auto|cuda(:\d+)?", device):
        raise ValueError(f"{what} {device!r} is not one of cpu, cuda, cuda:N, auto")
    return device
