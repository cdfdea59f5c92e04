"""Durable file writes and early checks of output paths.

A file is written to a temp file in its own folder, flushed to disk (``fsync``), moved onto
its name (``os.replace``, atomic on POSIX) and the folder entry flushed too, so a crash or
power loss leaves either the old file or the new one, never a torn one. Temp files are
named ``.{name}.{random}.tmp``; :func:`remove_stale_temps` deletes those a killed process
left behind.
"""

from __future__ import annotations

import errno
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

TEMP_SUFFIX = ".tmp"
# Image types the plots can be written as.
IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")


def fsync_dir(folder: str | Path) -> None:
    """Flush a folder's entries (a rename inside it) to disk; a no-op where folders cannot
    be opened (Windows)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _out_of_space(e: BaseException) -> bool:
    """Whether a failed write ran out of disk space or quota: an ``OSError`` saying so, or
    the ``RuntimeError`` torch's file writer turns it into (which drops the errno)."""
    if isinstance(e, OSError):
        return e.errno in (errno.ENOSPC, errno.EDQUOT)
    if isinstance(e, RuntimeError):
        text = str(e)
        return "No space left" in text or "file write failed" in text or (
            e.__cause__ is not None and _out_of_space(e.__cause__))
    return False


def atomic_write(path: str | Path, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp_path)``, flush the result to disk and move it onto ``path``;
    nothing is left behind (and ``path`` is untouched) when ``write`` fails.

    Raises:
        OSError: ``ENOSPC`` naming ``path`` when the disk (or quota) is full, whichever
            way the writer reported it; any other error of ``write`` as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TEMP_SUFFIX, dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        # mkstemp makes the file private; give it the permissions a plain open() would.
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if _out_of_space(e):
            what = "the file there before is kept" if path.exists() else "nothing was written"
            raise OSError(errno.ENOSPC, f"no space left on device writing {path} ({what})") from e
        raise
    fsync_dir(path.parent)
    return path


def remove_stale_temps(folder: str | Path) -> list[Path]:
    """Delete the temp files of interrupted :func:`atomic_write` calls in ``folder``."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    stale = [p for p in folder.iterdir()
             if p.name.startswith(".") and p.name.endswith(TEMP_SUFFIX) and p.is_file()]
    for p in stale:
        p.unlink()
    return stale


def write_json(path: str | Path, data) -> Path:
    """Write ``data`` as indented JSON, atomically."""

    def _write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=2)
            f.write("\n")

    return atomic_write(path, _write)


def check_output_path(path: str | Path, what: str = "output",
                      suffixes: tuple[str, ...] | None = None) -> Path:
    """Fail early (``ValueError`` naming ``what`` and the path) when ``path`` cannot be
    written: it is a folder, its folder is missing or not writable, or its suffix is not
    one of ``suffixes``. Call it before the work whose result goes there."""
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{what} {str(path)!r} is a folder, not a file")
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise ValueError(f"{what} {str(path)!r}: unsupported file type {p.suffix or '(none)'!r}; "
                         f"use one of {', '.join(suffixes)}")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"{what} {str(path)!r}: folder {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {str(path)!r}: folder {str(parent)!r} is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"{what} {str(path)!r} exists and is not writable")
    return p


def check_run_dir(path: str | Path, what: str = "--run-dir") -> Path:
    """Create the folder ``path`` (and its parents) for run folders, or fail early
    (``ValueError`` naming ``what`` and the path) when it is a file, cannot be created or
    is not writable."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{what} {str(path)!r} is a file, not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"{what} {str(path)!r}: cannot create it ({e.strerror})") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {str(path)!r} is not writable")
    return p
