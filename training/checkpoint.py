"""Checkpoints: atomic writes (temp file + rename), so a killed run never loses one."""

from __future__ import annotations

from pathlib import Path

import torch

from garl_warp.io import atomic_write

CHECKPOINT = "checkpoint.pt"


def save_checkpoint(run_dir: Path, state: dict) -> Path:
    """Write ``state`` to ``run_dir/checkpoint.pt`` atomically."""
    return atomic_write(Path(run_dir) / CHECKPOINT, lambda tmp: torch.save(state, tmp))


def find_checkpoint(path: str | Path) -> Path:
    """A run folder or a checkpoint file -> the checkpoint file (clear error if none)."""
    p = Path(path)
    if p.is_dir():
        p = p / CHECKPOINT
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no checkpoint found")
    return p


def load_checkpoint(path: str | Path, device: str = "cpu") -> dict:
    p = find_checkpoint(path)
    try:
        return torch.load(p, map_location=device, weights_only=False)
    except (RuntimeError, EOFError, ValueError) as e:
        raise ValueError(f"{p}: unreadable checkpoint ({e})") from None
