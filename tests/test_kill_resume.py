"""Kill tests: a training process is interrupted (SIGINT, SIGTERM, twice, SIGKILL) at a
point in the rollout, the update or the checkpoint write, then resumed; the λ history,
the weights and the optimiser state must equal those of an uninterrupted run (for IPPO,
and for MADDPG with its replay in the checkpoint).

The interrupted process is a real ``garl-warp train`` in a subprocess whose driver sends
the signal to itself at the n-th call of the chosen function. ``GARL_FUZZ=nightly`` adds
more cases with randomly drawn points.
"""

import contextlib
import io
import json
import os
import random
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

SMALL = ["--num-worlds", "2", "--hidden", "16", "--epochs", "2", "--uav-minibatch-size", "100",
         "--env.episode-slots", "8", "--checkpoint-every", "2", "--seed", "5", "--device", "cpu"]
ITERATIONS = 4
# Env steps and optimiser steps per iteration: 2 epochs of 1 UGV and 2 UAV minibatches.
SLOTS, STEPS_PER_ITER = 8, 2 * (1 + 2)
# MADDPG: ceil(2 worlds x 8 slots / 4) = 4 gradient steps per iteration, each 4 optimiser
# steps (both critics and actors).
MADDPG_SMALL = ["--method", "maddpg", "--num-worlds", "2", "--hidden", "8", "--mc-layers", "1",
                "--env.episode-slots", "8", "--checkpoint-every", "2", "--seed", "5",
                "--device", "cpu", "--maddpg.buffer-episodes", "4", "--maddpg.batch-size", "16",
                "--maddpg.update-every", "4", "--maddpg.checkpoint-replay"]
MADDPG_STEPS_PER_ITER = 4 * 4

# Signals itself at the n-th call of one function, then runs the ordinary CLI.
DRIVER = textwrap.dedent("""
    import os, sys
    from garl_warp import cli
    from garl_warp.env.warp_env import WarpEnv
    from garl_warp.training import checkpoint, ippo, maddpg

    point, sig, nth, times = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    calls = [0]

    def fire():
        calls[0] += 1
        if calls[0] == nth:
            for _ in range(times):
                os.kill(os.getpid(), sig)

    def wrap(owner, name):
        orig = getattr(owner, name)

        def wrapped(*a, **k):
            fire()
            return orig(*a, **k)
        setattr(owner, name, wrapped)

    if point == "rollout":
        wrap(WarpEnv, "step")
    elif point == "update":
        wrap(ippo.IPPO, "_step")
    elif point == "maddpg-update":
        wrap(maddpg.MADDPG, "_opt_step")
    elif point == "checkpoint":
        # Inside the write: the temp file holds the new checkpoint, not yet renamed.
        orig_atomic = checkpoint.atomic_write

        def atomic(path, write):
            def w(tmp):
                write(tmp)
                fire()
            return orig_atomic(path, w)
        checkpoint.atomic_write = atomic
    sys.exit(cli.main(["train", *sys.argv[5:]]))
""")

NIGHTLY = os.environ.get("GARL_FUZZ") == "nightly"


def _kill(run_dir: Path, driver: tuple, small: list[str] = SMALL) -> subprocess.CompletedProcess:
    """The interrupted run, in a subprocess."""
    cmd = [sys.executable, "-c", DRIVER, *map(str, driver), "--run-dir", str(run_dir), *small,
           "--iterations", str(ITERATIONS)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


def _cli(*args: str) -> tuple[int, str, str]:
    """``garl-warp train ARGS`` in this process (the uninterrupted and resumed runs)."""
    from garl_warp import cli

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli.main(["train", *args])
    return rc, out.getvalue(), err.getvalue()


def _train(run_dir: Path, *extra: str, small: list[str] = SMALL) -> tuple[int, str, str]:
    return _cli("--run-dir", str(run_dir), *small, *extra)


def _state(run: Path) -> dict:
    from garl_warp.training.checkpoint import load_checkpoint

    return load_checkpoint(run)


def _lambdas(history: list[dict]) -> list[float]:
    return [r["efficiency"] for r in history]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    parent = tmp_path_factory.mktemp("ref")
    rc, _, err = _train(parent, "--iterations", str(ITERATIONS))
    assert rc == 0, err[-2000:]
    (run,) = parent.iterdir()
    return _state(run)


def _same_state(a: dict, b: dict) -> None:
    assert a["iteration"] == b["iteration"] == ITERATIONS
    assert _lambdas(a["history"]) == _lambdas(b["history"])
    for key in ("ugv", "uav"):
        assert a[key].keys() == b[key].keys()
        for name in a[key]:
            assert torch.equal(a[key][name], b[key][name]), (key, name)
    for key in ("opt_ugv", "opt_uav"):
        for pid, s in a[key]["state"].items():
            for name, v in s.items():
                assert torch.equal(v, b[key]["state"][pid][name]), (key, pid, name)


CASES = [
    # point, signal, n-th call, how many signals
    ("rollout", signal.SIGINT, SLOTS + 5, 1),              # iteration 2, slot 5: finish it
    ("update", signal.SIGTERM, STEPS_PER_ITER + 3, 1),     # iteration 2, 3rd optimiser step
    ("update", signal.SIGINT, STEPS_PER_ITER + 3, 2),      # twice: roll back to iteration 1
    ("checkpoint", signal.SIGTERM, 1, 2),                  # twice inside the first write
    ("checkpoint", signal.SIGKILL, 2, 1),                  # killed inside the last write
]
if NIGHTLY:
    rng = random.Random(0)
    for _ in range(12):
        point = rng.choice(("rollout", "update", "checkpoint"))
        sig = rng.choice((signal.SIGINT, signal.SIGTERM, signal.SIGKILL))
        if point == "checkpoint":  # two writes (iterations 2 and 4)
            nth = 2 if sig == signal.SIGKILL else rng.randint(1, 2)
        else:
            span = SLOTS if point == "rollout" else STEPS_PER_ITER
            # A SIGKILL needs a checkpoint to resume from: after iteration 2.
            lo = 2 * span + 1 if sig == signal.SIGKILL else 1
            nth = rng.randint(lo, ITERATIONS * span)
        CASES.append((point, sig, nth, rng.choice((1, 2))))


def _interrupted(tmp_path: Path, r: subprocess.CompletedProcess, sig: int) -> Path:
    """The run folder of an interrupted run, checked: its exit status, the command it
    printed and a history.json that matches its checkpoint."""
    (run,) = tmp_path.iterdir()
    if sig == signal.SIGKILL:
        assert r.returncode == -signal.SIGKILL
    else:
        assert r.returncode == 128 + sig, r.stderr[-2000:]
        assert f"garl-warp train --resume {run}" in r.stdout
        # history.json is written on an interrupt and matches the checkpoint.
        saved = _state(run)
        assert json.loads((run / "history.json").read_text()) == saved["history"]
        assert [row["iteration"] for row in saved["history"]] == list(
            range(1, saved["iteration"] + 1))
    return run


@pytest.mark.parametrize("point,sig,nth,times", CASES,
                         ids=[f"{p}-{s.name}-{n}x{t}" for p, s, n, t in CASES])
def test_interrupt_then_resume_equals_uninterrupted(tmp_path, reference, point, sig, nth, times):
    run = _interrupted(tmp_path, _kill(tmp_path, (point, int(sig), nth, times)), sig)
    rc, _, err = _cli("--resume", str(run))
    assert rc == 0, err[-2000:]
    assert not [p for p in run.iterdir() if p.name.endswith(".tmp")]
    _same_state(_state(run), reference)


@pytest.fixture(scope="module")
def maddpg_reference(tmp_path_factory):
    parent = tmp_path_factory.mktemp("maddpg_ref")
    rc, _, err = _train(parent, "--iterations", str(ITERATIONS), small=MADDPG_SMALL)
    assert rc == 0, err[-2000:]
    (run,) = parent.iterdir()
    return _state(run)


def _same_tensors(a, b, path: str = "") -> int:
    """Assert that two states hold equal tensors wherever ``a`` has one; returns how many."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b), path
        return 1
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        return sum(_same_tensors(a[k], b[k], f"{path}.{k}") for k in a)
    return 0


MADDPG_CASES = [
    # point, signal, n-th call, how many signals, resume flags
    ("rollout", signal.SIGINT, SLOTS + 5, 1, ()),                      # iteration 2: finish it
    ("maddpg-update", signal.SIGTERM, MADDPG_STEPS_PER_ITER + 6, 2,    # twice: roll back
     ("--method", "maddpg")),
    ("rollout", signal.SIGKILL, 3 * SLOTS + 2, 1, ()),                 # from iteration 2's save
]


@pytest.mark.parametrize("point,sig,nth,times,flags", MADDPG_CASES,
                         ids=[f"{p}-{s.name}-{n}x{t}" for p, s, n, t, _ in MADDPG_CASES])
def test_maddpg_interrupt_then_resume_equals_uninterrupted(tmp_path, maddpg_reference, point, sig,
                                                          nth, times, flags):
    run = _interrupted(tmp_path, _kill(tmp_path, (point, int(sig), nth, times), MADDPG_SMALL), sig)
    assert "__maddpg__" in run.name
    # The command the run printed: its method and settings come from the checkpoint.
    rc, _, err = _cli("--resume", str(run), *flags)
    assert rc == 0, err[-2000:]
    got, want = _state(run), maddpg_reference
    assert got["iteration"] == want["iteration"] == ITERATIONS
    timing = ("rollout_s", "update_s", "world_steps_per_s")
    assert ([{k: v for k, v in r.items() if k not in timing} for r in got["history"]]
            == [{k: v for k, v in r.items() if k not in timing} for r in want["history"]])
    assert got.keys() == want.keys() and {"replay", "samplers", "targets", "opts"} <= got.keys()
    # Every weight, target, Adam moment, replay frame and priority.
    assert _same_tensors({k: v for k, v in got.items() if k not in ("config", "history")},
                         {k: v for k, v in want.items() if k not in ("config", "history")}) > 100


def test_killed_run_resumes_with_unique_tensorboard_steps(tmp_path, reference):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    # Killed in iteration 4's rollout: iterations 3 is logged but not checkpointed.
    r = _kill(tmp_path, ("rollout", int(signal.SIGKILL), 3 * SLOTS + 2, 1))
    assert r.returncode == -signal.SIGKILL
    (run,) = tmp_path.iterdir()
    assert _state(run)["iteration"] == 2
    rc, _, err = _cli("--resume", str(run))
    assert rc == 0, err[-2000:]
    ev = EventAccumulator(str(run))
    ev.Reload()
    scalars = ev.Scalars("charts/lambda_efficiency")
    assert [s.step for s in scalars] == list(range(1, ITERATIONS + 1))
    assert [s.value for s in scalars] == pytest.approx(_lambdas(reference["history"]), rel=1e-6)


def test_resume_keeps_the_runs_settings(tmp_path):
    rc, _, err = _train(tmp_path, "--iterations", "1")
    assert rc == 0, err[-2000:]
    (run,) = tmp_path.iterdir()
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    for flags in (["--hidden", "32"], ["--num-worlds", "3"], ["--env.release-slots", "4"],
                  ["--lr-ugv", "0.01"], ["--seed", "6"], ["--method", "garl-no-e"]):
        rc, _, err = _cli("--resume", str(run), *flags)
        assert rc == 2, (flags, err[-2000:])
        assert err.count("\n") == 1 and flags[0] in err, err
    rc, _, err = _cli("--resume", str(run), "--iterations", "0")
    assert rc == 2 and "below the 1 iterations" in err, err
    after = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    assert after == before  # nothing written or overwritten
    # The run's own hidden size (16) is used although the default is 64.
    rc, _, err = _cli("--resume", str(run), "--iterations", "2")
    assert rc == 0, err[-2000:]
    assert _state(run)["iteration"] == 2


def test_run_folders_are_exclusive(tmp_path):
    from garl_warp.training import run

    a, b = run.create_run_dir(tmp_path, "x"), run.create_run_dir(tmp_path, "x")
    assert a != b and a.is_dir() and b.is_dir()
    lock = run.RunLock(a)
    with pytest.raises(ValueError, match="in use"):
        run.RunLock(a)
    lock.release()
    run.RunLock(a).release()


def test_run_folder_glob_finds_exactly_the_names_given(tmp_path):
    """What a benchmark continues (``run_folder_glob``) is what the trainers name
    (``run_folder_name``, with create_run_dir's ``-2``), for a map path with glob
    characters and through a symbolic link too, and not another seed's or method's."""
    from garl_warp.training import run
    from garl_warp.training.config import TrainConfig

    real = tmp_path / "m[1].json"
    real.write_text("{}")
    (tmp_path / "link.json").symlink_to(real)
    made = tmp_path / "runs"
    for cfg in (TrainConfig(method="garl", map=str(real), seed=1),
                TrainConfig(method="garl", map=str(tmp_path / "link.json"), seed=1)):
        stamp = "20261222-000000"
        names = {run.create_run_dir(made, run.run_folder_name(cfg, "1", stamp)).name,
                 run.create_run_dir(made, run.run_folder_name(cfg, "pop-1-2", stamp)).name}
        other = TrainConfig(method="gam", map=str(real), seed=11)
        run.create_run_dir(made, run.run_folder_name(other, "11", stamp))
        run.create_run_dir(made, run.run_folder_name(cfg, "11", stamp))
        found = {p.name for tag in ("1", "pop-*") for p in made.glob(run.run_folder_glob(cfg, tag))}
        assert found == names and len(found) == 2
        for p in made.iterdir():
            p.rmdir()
