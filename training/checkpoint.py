"""Checkpoints: durable atomic writes and a checksum verified on load.

``checkpoint.pt`` is a ``torch.save`` file of ``{"format", "version", "sha256", "state"}``
where ``state`` holds the ``torch.save`` bytes of the training state and ``sha256`` their
digest, so a torn or altered file is refused instead of half-loaded. It is written temp
file -> fsync -> rename -> fsync(folder) (:func:`garl_warp.io.atomic_write`); both levels
load with ``weights_only=True`` (no code runs from a checkpoint).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import re
from collections.abc import Iterator
from pathlib import Path

import torch

from garl_warp.io import atomic_write

from .config import upgrade_config

CHECKPOINT = "checkpoint.pt"
BEST_CHECKPOINT = "best.pt"
"""The state with the best running mean of the training lambda (the model a run keeps)."""
FORMAT, VERSION = "garl_warp.checkpoint", 1
# What every training state holds (written by the loop); IPPO states (``IPPO.state_dict``) also
# hold the two policies and their optimisers, while a method with its own learner keeps its
# own nets.
STATE_KEYS = ("iteration", "config", "history")
IPPO_KEYS = ("ugv", "uav", "opt_ugv", "opt_uav")


def save_checkpoint(run_dir: Path, state: dict, name: str = CHECKPOINT) -> Path:
    """Write ``state`` to ``run_dir/name`` (default ``checkpoint.pt``) atomically and
    durably, with its checksum."""
    buf = io.BytesIO()
    torch.save(state, buf)
    payload = buf.getvalue()
    outer = {"format": FORMAT, "version": VERSION, "sha256": hashlib.sha256(payload).hexdigest(),
             "state": payload}
    # Serialised in memory and written by Python, so a full disk surfaces as OSError(ENOSPC)
    # (torch's own file writer reports it as a RuntimeError without the cause).
    buf = io.BytesIO()
    torch.save(outer, buf)
    return atomic_write(Path(run_dir) / name, lambda tmp: _write_bytes(tmp, buf.getbuffer()))


def _write_bytes(path: str, data: memoryview) -> None:
    with open(path, "wb") as f:
        f.write(data)


def find_checkpoint(path: str | Path) -> Path:
    """A run folder or a checkpoint file -> the checkpoint file (clear error if none)."""
    p = Path(path)
    if p.is_dir():
        p = p / CHECKPOINT
    if not p.is_file():
        last = p.parent / CHECKPOINT
        if p.name == BEST_CHECKPOINT and last.is_file():
            # A run writes best.pt once it has a full window of iterations to average.
            from .config import TrainConfig

            window = TrainConfig.__dataclass_fields__["best_window"].default
            raise FileNotFoundError(f"{p}: no checkpoint found (a run writes {BEST_CHECKPOINT} "
                                    f"only after --best-window iterations, default {window}; "
                                    f"its last checkpoint is {last})")
        raise FileNotFoundError(f"{p}: no checkpoint found")
    return p


def load_checkpoint(path: str | Path, device: str = "cpu") -> dict:
    """The training state saved at ``path`` (a run folder or its checkpoint.pt).

    A configuration saved before the reward costs moved into the world is upgraded
    (:func:`~garl_warp.training.config.upgrade_config`).

    Raises:
        FileNotFoundError: no checkpoint there.
        ValueError: the file is not a garl_warp checkpoint, is damaged (checksum) or lacks
            part of the state; the message names the file.
    """
    p = find_checkpoint(path)
    try:
        outer = torch.load(p, map_location="cpu", weights_only=True)
    except MemoryError:
        raise
    except Exception as e:  # noqa: BLE001 - any unpickling failure means "not a checkpoint"
        raise ValueError(f"{p}: not a garl_warp checkpoint ({type(e).__name__})") from None
    if not isinstance(outer, dict) or outer.get("format") != FORMAT:
        raise ValueError(f"{p}: not a garl_warp checkpoint")
    if outer.get("version") != VERSION:
        raise ValueError(f"{p}: checkpoint version {outer.get('version')!r}, this garl_warp "
                         f"reads version {VERSION}")
    payload = outer.get("state")
    if not isinstance(payload, bytes) or hashlib.sha256(payload).hexdigest() != outer.get("sha256"):
        raise ValueError(f"{p}: damaged checkpoint (checksum mismatch)")
    try:
        state = torch.load(io.BytesIO(payload), map_location=device, weights_only=True)
    except MemoryError:
        raise
    except Exception as e:  # noqa: BLE001
        raise ValueError(f"{p}: unreadable checkpoint state ({type(e).__name__}: {e})") from None
    missing = [k for k in STATE_KEYS if not isinstance(state, dict) or k not in state]
    if not missing and _is_ippo(state["config"].get("method")):
        missing = [k for k in IPPO_KEYS if k not in state]
    if missing:
        raise ValueError(f"{p}: checkpoint lacks {missing}")
    state["config"] = upgrade_config(state["config"])
    return state


def _is_ippo(method) -> bool:
    """Whether ``method`` trains with the IPPO learner (unknown names count as IPPO, so
    their states are checked the strictest way)."""
    from garl_warp.models.registry import get_method

    try:
        return get_method(str(method)).kind == "ippo"
    except ValueError:
        return True


def _mismatch(e: BaseException) -> str:
    """The first concrete difference in a failed ``load_state_dict``: the module and its
    first missing / unexpected key or size mismatch (torch lists them all, over lines)."""
    text = str(e)
    head = re.search(r"loading state_dict for (\w+)", text)
    where = f"{head.group(1)}: " if head else ""
    for pattern, say in ((r"size mismatch for ([\w.]+): copying a param with shape "
                          r"torch\.Size\(\[([^\]]*)\]\) from checkpoint, the shape in current "
                          r"model is torch\.Size\(\[([^\]]*)\]\)",
                          "{0} is [{1}] in the checkpoint, [{2}] in the model"),
                         (r"Missing key\(s\) in state_dict: ([^\n]*)", "missing {0}"),
                         (r"Unexpected key\(s\) in state_dict: ([^\n]*)", "unexpected {0}")):
        m = re.search(pattern, text)
        if m:
            groups = list(m.groups())
            keys = re.findall(r'"([^"]+)"', groups[0]) if len(groups) == 1 else []
            if keys:
                more = f" (and {len(keys) - 1} more)" if len(keys) > 1 else ""
                groups = [f"key {keys[0]!r}{more}"]
            return where + say.format(*groups)
    if isinstance(e, KeyError):
        return f"no {e.args[0]!r} in the state"
    return where + " ".join(text.split())


@contextlib.contextmanager
def weights_fit(path: str | Path, method: str, target: str | None = None) -> Iterator[None]:
    """Turn a ``load_state_dict`` failure inside the block (weights of another method, of
    other sizes, of an older version) into a one-line ``ValueError`` naming the checkpoint,
    the module and the first difference; ``target`` names the world the policy was built
    for when it is not the checkpoint's own (an evaluation on another map)."""
    try:
        yield
    except (RuntimeError, ValueError, KeyError) as e:
        p = Path(path)
        p = p / CHECKPOINT if p.is_dir() else p
        where = f"its {method!r} configuration" if target is None else \
            f"a {method!r} policy for {target}: this architecture cannot transfer there"
        raise ValueError(f"{p}: the checkpoint's weights do not fit {where} "
                         f"({_mismatch(e)})") from None


def load_weights(module: torch.nn.Module, state: dict) -> None:
    """Load learned weights into ``module``, built for the env it is to act in.

    The module's buffers (its stop graph: positions, distances, adjacency, neighbour
    lists) describe that env's map and stay as built, so a policy trained on one map acts
    on another; every parameter must be in ``state`` with the module's shape, as for a
    strict ``load_state_dict`` (whose error text this raises otherwise).
    """
    buffers = {k for k, _ in module.named_buffers()}
    result = module.load_state_dict({k: v for k, v in state.items() if k not in buffers},
                                    strict=False)
    missing = [k for k in result.missing_keys if k not in buffers]
    for what, keys in (("Missing", missing), ("Unexpected", result.unexpected_keys)):
        if keys:
            names = ", ".join(f'"{k}"' for k in keys)
            raise RuntimeError(f"Error(s) in loading state_dict for {type(module).__name__}:"
                               f"\n\t{what} key(s) in state_dict: {names}.")
