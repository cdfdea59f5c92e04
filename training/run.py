"""Run folders, resume settings, interrupts, memory checks and progress of a training run.

- A run folder is created exclusively (``-2``, ``-3`` ... when the name is taken) and
  locked while a process trains in it, so two runs never share one.
- A resumed run keeps its own settings; only ``iterations`` and ``max_minutes`` may change.
- SIGINT and SIGTERM are deferred to the end of the current iteration; a second one
  abandons the iteration and the run saves the state of the last complete one.
- CPU trainings running at once share the cores (:class:`CpuShare`).
"""

from __future__ import annotations

import glob
import io
import math
import os
import signal
import sys
import tempfile
import threading
from dataclasses import asdict, fields, is_dataclass
from pathlib import Path

import torch

from .config import TrainConfig

# Fields a resumed run may change; ``resume`` and ``run_dir`` only say where the run is.
RESUMABLE = ("iterations", "max_minutes")
LOCATION = ("resume", "run_dir")
LOCK = "run.lock"


# ---------------------------------------------------------------------- CPU threads
CPU_SHARE_DIR = Path(tempfile.gettempdir()) / "garl-warp-cpu-trainings"
"""Where each CPU training process leaves a file named by its pid while it trains."""


class CpuShare:
    """Torch's CPU threads of a training on the CPU: the cores this process may use (its
    affinity) divided evenly among the CPU trainings running on the machine at once, at
    least one, re-read every iteration (:meth:`apply`).

    Why: torch takes every core by default, and two trainings that each do so spin their
    threads against each other; on a 2-core machine each then ran ~18x slower than alone
    (2 threads each), against ~1x of a share of one core each. A process whose
    ``OMP_NUM_THREADS`` is set keeps what it asked for. Use as a context manager around
    the training loop; a file of a process that died is ignored (its pid is gone)."""

    def __init__(self, device: str | torch.device):
        self.active = torch.device(device).type == "cpu" and "OMP_NUM_THREADS" not in os.environ
        self.path = CPU_SHARE_DIR / str(os.getpid())
        self.threads = torch.get_num_threads()

    def __enter__(self) -> CpuShare:
        if self.active:
            try:
                CPU_SHARE_DIR.mkdir(exist_ok=True)
                self.path.touch()
            except OSError:  # a read-only temp folder: train with torch's default
                self.active = False
            self.apply()
        return self

    def __exit__(self, *exc) -> None:
        if self.active:
            self.path.unlink(missing_ok=True)

    @staticmethod
    def running() -> int:
        """CPU trainings alive now (this one included, when registered)."""
        alive = 0
        for f in CPU_SHARE_DIR.glob("*") if CPU_SHARE_DIR.is_dir() else ():
            try:
                os.kill(int(f.name), 0)
            except ProcessLookupError:
                f.unlink(missing_ok=True)
                continue
            except (ValueError, PermissionError, OSError):
                pass
            alive += 1
        return max(1, alive)

    def apply(self) -> int:
        """Set torch's thread count to this process's share now; returns it."""
        if self.active:
            cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") \
                else (os.cpu_count() or 1)
            want = max(1, cores // self.running())
            if want != torch.get_num_threads():
                torch.set_num_threads(want)
            self.threads = want
        return self.threads


# ---------------------------------------------------------------------- run folders
def run_folder_name(cfg: TrainConfig, tag: str, stamp: str) -> str:
    """The name of a run's folder, ``{map}__{method}__{tag}__{stamp}``: ``tag`` is the seed
    of a lone run or ``pop-{seeds}...`` of a population, ``stamp`` the start time
    (``time.strftime("%Y%m%d-%H%M%S")``); ``{map}`` is the name of the map as the
    trainers hold it (:func:`map_source`: a file's or folder's resolved path)."""
    return f"{Path(map_source(str(cfg.map))).name}__{cfg.method}__{tag}__{stamp}"


def run_folder_glob(cfg: TrainConfig, tag: str) -> str:
    """The glob that finds the folders :func:`run_folder_name` gives ``cfg``'s map, method
    and ``tag`` (a trailing ``*`` in ``tag`` is a wildcard; any stamp, and the ``-2``, ``-3``
    ... of :func:`create_run_dir`): what a benchmark continues."""
    wild = tag.endswith("*")
    fixed = run_folder_name(cfg, tag[:-1] if wild else tag, "")
    if wild:
        fixed = fixed[:-2]  # the "__" before the stamp: the wildcard continues the tag
    return glob.escape(fixed) + "*"


def create_run_dir(parent: str | Path, name: str) -> Path:
    """Make ``parent/name`` (or ``name-2``, ``name-3``, ... when taken) and return it; two
    processes never get the same folder."""
    parent = Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    for k in range(1, 10_000):
        p = parent / (name if k == 1 else f"{name}-{k}")
        try:
            p.mkdir()
        except FileExistsError:
            continue
        return p
    raise ValueError(f"{parent}: no free run folder name for {name!r}")


def resume_dir(path: str | Path) -> Path:
    """The run folder of ``--resume PATH`` (a run folder or its checkpoint file)."""
    p = Path(path)
    return p.parent if p.is_file() else p


class RunLock:
    """An exclusive lock on a run folder for as long as a process trains in it."""

    def __init__(self, run_dir: Path):
        self.path = Path(run_dir) / LOCK
        self._fd: int | None = None
        try:
            import fcntl
        except ImportError:  # no advisory locks on this platform
            return
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            other = self.path.read_text().strip() or "another process"
            raise ValueError(f"{run_dir}: run folder is in use (by process {other})") from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


# -------------------------------------------------------------------- resume config
def explicit_fields(argv: list[str]) -> set[str]:
    """The ``TrainConfig`` fields a ``garl-warp train`` command line sets, as dotted names
    (``num_worlds``, ``env.release_slots``); ``--no-amp`` counts as ``amp``."""
    out = set()
    for tok in argv:
        if not tok.startswith("--") or tok == "--":
            continue
        name = tok[2:].split("=", 1)[0].replace("-", "_")
        head = name.rsplit(".", 1)
        if head[-1].startswith("no_"):
            name = ".".join([*head[:-1], head[-1][3:]])
        out.add(name)
    return out


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = list(v) if isinstance(v, tuple) else v
    return out


def map_source(source: str) -> str:
    """A map file or folder as an absolute path (so a run can be evaluated from any
    folder); a map name (built-in or real campus) as it is."""
    from garl_warp.maps.loader import is_map_name

    if is_map_name(source) or not Path(source).exists():
        return source
    return str(Path(source).resolve())


def _same(key: str, given, saved) -> bool:
    if key == "device":
        if given == "auto":
            import torch

            given = "cuda" if torch.cuda.is_available() else "cpu"
        return given == saved or (given == "cuda" and str(saved).startswith("cuda"))
    if key == "map":
        return map_source(str(given)) == map_source(str(saved))
    return given == saved


def same_settings(saved: dict, given: TrainConfig, ignore: tuple[str, ...] = ()) -> bool:
    """Whether a saved run's configuration (``config.json``) is ``given``'s in every field
    but where the run lives, those a resume may change (``iterations``, ``max_minutes``)
    and ``ignore``: a field either side sets differs, not only those ``given`` sets."""
    g, s = _flat(asdict(given)), _flat(saved)
    defaults = _flat(asdict(TrainConfig()))
    skip = set(RESUMABLE) | set(LOCATION) | set(ignore)
    return all(_same(k, v, s.get(k, defaults.get(k))) for k, v in g.items() if k not in skip)


def _rebuild(cls: type, saved: dict):
    """``cls`` (a config dataclass) from its saved JSON form, nested configs (``env``,
    ``maddpg``) rebuilt as theirs; saved names ``cls`` no longer has are left out."""
    kw = {}
    for f in fields(cls):
        if f.name not in saved:
            continue
        v = saved[f.name]
        if isinstance(v, dict) and is_dataclass(f.default_factory):
            v = _rebuild(f.default_factory, v)
        kw[f.name] = v
    return cls(**kw)


def resume_config(saved: dict, given: TrainConfig, explicit: set[str] | None = None) -> TrainConfig:
    """The configuration of a resumed run: the run's own (``saved``, from its checkpoint),
    with ``iterations`` / ``max_minutes`` taken from ``given`` where it sets them.

    Args:
        explicit: the fields the command line set (:func:`explicit_fields`); ``None``
            counts every field of ``given`` that differs from the ``TrainConfig`` default.

    Raises:
        ValueError: ``given`` sets another field to a value other than the run's.
    """
    g, s = _flat(asdict(given)), _flat(saved)
    defaults = _flat(asdict(TrainConfig()))
    if explicit is None:
        explicit = {k for k, v in g.items() if v != defaults.get(k)}
    bad = []
    for k in sorted(explicit):
        if k in RESUMABLE or k in LOCATION or k not in g:
            continue
        # A field the saved run predates was run with its default (as _rebuild builds it).
        had = s[k] if k in s else defaults.get(k)
        if not _same(k, g[k], had):
            bad.append(f"--{k.replace('_', '-')} {g[k]!r} (the run has {had!r})")
    if bad:
        raise ValueError(f"{given.resume}: a resumed run keeps its own settings, only --iterations "
                         f"and --max-minutes may change; the command line sets {', '.join(bad)}")
    cfg = _rebuild(TrainConfig, saved)
    cfg.resume = given.resume
    for k in RESUMABLE:
        if k in explicit:
            setattr(cfg, k, getattr(given, k))
    return cfg


# ----------------------------------------------------------------------- interrupts
class Rollback(BaseException):
    """A second interrupt: abandon the iteration in progress."""


class Interrupts:
    """While active, SIGINT and SIGTERM set :attr:`signum` (the loop finishes its iteration
    and stops); a second one raises :class:`Rollback`. Only the main thread can hold
    signal handlers; elsewhere this does nothing."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, doing: str = "finishing this iteration, then saving (again to abandon "
                                    "it and keep the last complete one)"):
        """Args:
            doing: what the first signal's notice says happens next."""
        self.doing = doing
        self.signum: int | None = None
        self._count = 0
        self._old: dict = {}

    def __enter__(self) -> Interrupts:
        if threading.current_thread() is threading.main_thread():
            self._old = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        return self

    def _handle(self, signum, frame) -> None:
        self._count += 1
        if self._count == 1:
            self.signum = signum
            print(f"\n{signal.Signals(signum).name}: {self.doing}", file=sys.stderr, flush=True)
        elif self._count == 2:
            raise Rollback(signum)

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old = {}


def exit_code(signum: int) -> int:
    """The shell's status for a process ended by ``signum`` (130 for SIGINT, 143 for SIGTERM)."""
    return 128 + int(signum)


# --------------------------------------------------------------------------- memory
PEAK_OVER_BUFFERS = 2.7
"""A training run's peak memory over what :func:`bytes_per_world` counts item by item
(the buffers and the env): the update's per-run copies, minibatch activations and
gradients on top. Measured, GARL at 1,024 worlds per run on an H100
(``benchmarks/results/h100-2026-12-21.json``): 1.8 alone, 2.3-2.6 in populations of 1-8
runs; the largest, rounded up, so that a run refused is one that would not fit."""


def bytes_per_world(cfg: TrainConfig, num_stops: int, num_sensors: int, cuda: bool) -> int:
    """About how many bytes one world of an IPPO run takes at its peak: the rollout buffer
    of ``IPPO._alloc`` twice (the update gathers a copy of the samples) plus the env's
    state and observations, times :data:`PEAK_OVER_BUFFERS`."""
    e = cfg.env
    T, U, N, S, B = e.episode_slots, e.num_ugvs, e.num_uavs, e.crop_cells, num_stops
    crop = 2 if cuda else 4
    per_slot = U * (4 * B + 4 + 8 + 1 + 8 + 8 + 4 * 3 + 1) + N * (crop * 3 * S * S + 4 * 6 + 4 * 2
                                                                  + 4 * 3 + 1)
    obs = 4 * (U * B + U * 3 + N * (3 * S * S + 6))
    env = 3 * obs + 24 * num_sensors + 8 * U * B
    return int(PEAK_OVER_BUFFERS * (2 * T * per_slot + env))


def free_memory(device: str) -> int | None:
    """Bytes free for a new allocation on ``device`` (None when unknown)."""
    if device.startswith("cuda"):
        import torch

        dev = torch.device(device)
        # Memory this process's caching allocator holds but no tensor uses (an earlier
        # trainer's, e.g. the previous population of a benchmark) is free for this one too.
        cached = torch.cuda.memory_reserved(dev) - torch.cuda.memory_allocated(dev)
        return int(torch.cuda.mem_get_info(dev)[0]) + cached
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def memory_error(cfg: TrainConfig, per_world: int, free: int | None) -> str:
    """The one-line message for a ``num_worlds`` that does not fit."""
    need = per_world * cfg.num_worlds
    msg = (f"--num-worlds {cfg.num_worlds} needs about {need / 2**30:.2f} GiB on {cfg.device} "
           f"({per_world / 2**20:.2f} MiB per world)")
    if free is not None:
        msg += (f" but {free / 2**30:.2f} GiB is free; at most about "
                f"{max(0, int(0.9 * free // per_world))} worlds fit")
    return msg


def check_memory(cfg: TrainConfig, num_stops: int, num_sensors: int) -> None:
    """``ValueError`` (:func:`memory_error`) when the run clearly cannot fit."""
    per_world = bytes_per_world(cfg, num_stops, num_sensors, cfg.device.startswith("cuda"))
    free = free_memory(cfg.device)
    if free is not None and per_world * cfg.num_worlds > 0.9 * free:
        raise ValueError(memory_error(cfg, per_world, free))


def wait_for_new_event_file(run_dir: Path) -> None:
    """Sleep until the wall-clock second is past that of the newest tensorboard event file
    in ``run_dir``: files are read in name order, which starts with that second, and a
    resumed run's file must come after the one it continues (its purge of the steps after
    the checkpoint applies to the files read before it)."""
    import time

    stamps = []
    for p in Path(run_dir).glob("events.out.tfevents.*"):
        part = p.name.split(".")[3]
        if part.isdigit():
            stamps.append(int(part))
    if stamps:
        while time.time() < max(stamps) + 1:
            time.sleep(0.05)


# ------------------------------------------------------------------------- progress
class AboveBar(io.TextIOBase):
    """A stdout that prints whole lines above a tqdm bar (Warp's module-load lines would
    otherwise break it)."""

    def __init__(self, out):
        self.out, self._buf = out, ""

    def write(self, s: str) -> int:
        from tqdm import tqdm

        self._buf += s
        while "\n" in self._buf:
            line, self._buf = self._buf.split("\n", 1)
            tqdm.write(line, file=self.out)
        return len(s)

    def flush(self) -> None:
        self.out.flush()


def eta_seconds(done: int, total: int, elapsed: float, sec_per_it: float,
                max_minutes: float | None) -> float:
    """Seconds until the run stops: the remaining iterations at ``sec_per_it`` or the end
    of ``max_minutes`` (the run checks it after each iteration), whichever comes first."""
    left = (total - done) * sec_per_it
    if max_minutes:
        left = min(left, max(0.0, 60 * max_minutes - elapsed) + sec_per_it)
    return left


def eval_reserve_seconds(history: list[dict], num_worlds: int, slots: int, episodes: int,
                         policies: int = 5) -> float:
    """Seconds the evaluation after training (``episodes`` held-out episodes of
    ``policies`` policies: the learned one, random, greedy and the two swaps) is estimated
    to take: its world-steps at the rollout speed of the recent iterations (median of the
    last 5), which ran ``num_worlds`` worlds of ``slots`` slots. The evaluation steps more
    worlds at once than training on the CPU, so this errs on the long side."""
    recent = sorted(r["rollout_s"] for r in history[-5:])
    if not recent or episodes <= 0:
        return 0.0
    per_world_step = recent[len(recent) // 2] / (num_worlds * slots)
    return policies * episodes * slots * per_world_step


def out_of_time(elapsed_s: float, max_minutes: float | None, reserve_s: float = 0.0) -> bool:
    """Whether a run with ``max_minutes`` (None or 0: no limit) must stop training now,
    ``reserve_s`` seconds being kept for what comes after it (the final evaluation)."""
    return bool(max_minutes) and elapsed_s + reserve_s > 60 * max_minutes


def fmt_duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"
