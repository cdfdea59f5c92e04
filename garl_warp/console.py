"""What the command lines print before slow work and how they report usage errors; shared
by ``garl-warp`` and its ``train`` / ``eval`` subcommands, which import it rather than
each other."""

from __future__ import annotations

import argparse
import re
import sys


def announce_map(source: str) -> None:
    """A line before a map file or real campus is built (they take seconds to a minute)."""
    from pathlib import Path

    from .maps.builtin import BUILTIN
    from .maps.real import REAL

    if source in REAL or (source not in BUILTIN and Path(source).exists()):
        print(f"building the map of {source} (stops, shortest paths) ...", flush=True)


def check_maps(sources: tuple[str, ...] | list[str], flag: str) -> None:
    """``ValueError`` naming ``flag`` unless every map is a built-in name, a real campus
    whose data is present, or an existing file or folder; called before any work or any
    file is written."""
    from pathlib import Path

    from .maps.builtin import BUILTIN
    from .maps.real import REAL, real_source

    for s in sources:
        if s in REAL:
            try:
                real_source(s)
            except ValueError as e:
                raise ValueError(f"{flag} {e}") from None
    bad = [s for s in sources if s not in BUILTIN and s not in REAL and not Path(s).exists()]
    if bad:
        raise ValueError(f"{flag} {','.join(bad)}: not a map name ({', '.join([*BUILTIN, *REAL])}) "
                         "nor an existing map file or folder")


def check_methods(methods: tuple[str, ...] | list[str], flag: str) -> None:
    """``ValueError`` naming ``flag`` unless every method is registered."""
    from .models.registry import method_names

    known = method_names()
    bad = [m for m in methods if m not in known]
    if bad or not methods:
        raise ValueError(f"{flag} {','.join(methods)!r}: unknown method(s) {', '.join(bad)}; "
                         f"choose from {', '.join(known)}")


class DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Help with an argument's default appended only where its text does not already say
    it and there is one to show (not None, not a flag's False)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text or action.default in (None, False, argparse.SUPPRESS):
            return text
        return super()._get_help_string(action)


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one line naming the flag (exit status
    2), as every other error of the command line; ``--help`` still prints the usage."""

    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def tyro_error_line(text: str) -> str:
    """tyro's boxed parse error (as it prints it to a stream that is not a terminal) as one
    line: its first paragraph, the flag first; for a value no type accepted, the reason
    of the last type tried (``--num-worlds: invalid literal for int() ...: 'abc'``)."""
    def rule(ln: str) -> bool:
        return set(ln) <= set("-─ ")

    # Below the title: the first paragraph (up to a blank line or a rule) is the message.
    lines = [ln.strip(" │╭╮╰╯") for ln in text.splitlines()][1:]
    body = [ln for ln in lines if ln and not rule(ln)]
    para: list[str] = []
    for ln in lines:
        if not ln or rule(ln):
            if para:
                break
            continue
        para.append(ln)
    line = " ".join(para) or "invalid command line"
    m = re.match(r"Error parsing (\S+): (.*)", line)
    if m:
        flag, line = m.groups()
        reasons = [r.split(": ", 1)[1] for r in body if r.startswith("- <class") and ": " in r
                   and "NoneType" not in r]
        if "no type matching" in line and reasons:
            line = reasons[-1]
        line = f"{flag}: {line}"
    return line


def flag_names(message: str) -> str:
    """A configuration error as the command line says it: ``TrainConfig.num_worlds`` ->
    ``--num-worlds``, ``EnvConfig.x`` -> ``--env.x``, ``MADDPGConfig.x`` -> ``--maddpg.x``."""
    prefix = {"TrainConfig": "", "EnvConfig": "env.", "MADDPGConfig": "maddpg."}

    def flag(m: re.Match) -> str:
        return "--" + prefix[m.group(1)] + m.group(2).replace("_", "-")

    return re.sub(r"\b(TrainConfig|EnvConfig|MADDPGConfig)\.(\w+)", flag, message)


def quiet_warp(verbose: bool = False) -> None:
    """Warp without its start-up banner, CUDA-driver notice and per-module load lines
    (``verbose`` keeps them): the log level (``quiet`` on Warp before 1.10) is set before
    Warp initialises, and the driver's notice, which the native library prints itself, goes
    to a closed stderr while it does."""
    import os

    import warp as wp

    if verbose:
        return
    wp.config.quiet = True
    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            wp.init()
    finally:
        os.dup2(saved, 2)
        os.close(saved)
