"""What the command lines print before slow work; shared by ``garl-warp`` and its
``train`` subcommand, which import it rather than each other."""

from __future__ import annotations


def announce_map(source: str) -> None:
    """A line before a map file is built (real campuses take up to a minute)."""
    from pathlib import Path

    from .maps.builtin import BUILTIN

    if source not in BUILTIN and Path(source).exists():
        print(f"building the map of {source} (stops, shortest paths) ...", flush=True)
