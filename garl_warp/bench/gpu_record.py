"""One JSON record of a GPU measurement (the folders ``benchmarks/gpu.sh`` writes) and the
Markdown that ``docs/benchmarks.md`` shows of it, so the page's numbers come from the record.

    python -m garl_warp.bench.gpu_record OUT1 [OUT2 ...] --commit SHA --out REC.json
    python -m garl_warp.bench.gpu_record --markdown REC.json

A part cut short leaves its log but no JSON; the Table IV rows are then read from the log
lines it printed (``table4 MAP METHOD x ms/UGV ... params ... MiB``), and the record says so.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from ..io import write_json
from .report import settings

_TABLE4 = re.compile(r"^table4 (\S+) (\S+)\s+([\d.]+) ms/UGV \(1 world\)\s+([\d.]+) us/UGV "
                     r"\(batch of (\d+)\)\s+(\d+) params\s+([\d.]+) MiB")


PARTS = (("bench-backends.json", "env"), ("train.json", "train"),
         ("population.json", "population"), ("soak.json", "soak"),
         ("bench-table4.json", "table4"))
"""(file a part of ``benchmarks/gpu.sh`` writes, the record's key for its records)."""
TRAINING_PARTS = ("train", "population")
"""The record's keys whose rows are training throughput (``experiment --dry-run`` reads
them)."""


def _load(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def collect(folders: list[Path], commit: str) -> dict:
    """Merge the parts found in ``folders`` (later folders add parts, never replace one).

    Returns {"commit", "card", "machine", "tests", "env", "train", "population", "soak",
    "table4", "parts", "notes"}; a part that did not run is absent.
    """
    rec: dict = {"commit": commit, "parts": [], "notes": []}
    for folder in folders:
        card = _load(folder / "card.json")
        if card and "card" not in rec:
            rec["card"] = {k: card[k] for k in ("nvidia_smi", "cuda_device", "torch", "warp")}
        parts = folder / "parts.jsonl"
        if parts.is_file():
            rec["parts"] += [json.loads(line) for line in parts.read_text().splitlines()]
        tests = _load(folder / "pytest.json")
        if tests and "tests" not in rec:
            rec["tests"] = tests
        for name, key in PARTS:
            data = _load(folder / name)
            if data and key not in rec:
                rec.setdefault("machine", data["machine"])
                rec[key] = data["records"]
        log = folder / "bench-table4.log"
        if "table4" not in rec and log.is_file():
            rows = [m for m in map(_TABLE4.match, log.read_text().splitlines()) if m]
            if rows:
                rec["table4"] = [{"map": m[1], "method": m[2], "ms_per_ugv_1_world": float(m[3]),
                                  "us_per_ugv_batched": float(m[4]), "batch": int(m[5]),
                                  "params": int(m[6]), "peak_mib": float(m[7])} for m in rows]
                rec["notes"].append("table4: the part stopped with an error after these rows; "
                                    "they are read from its log")
    if "machine" in rec:
        # The commit that ran is the one given here (a shipped tree may carry a stale .git).
        rec["machine"] = {**rec["machine"], "git_commit": commit}
    return rec


def _sci(x: float) -> str:
    return f"{x:.3g}"


def markdown(rec: dict) -> str:
    """The tables of ``rec`` for docs/benchmarks.md (env throughput, ratios, training,
    populations, soak, Table IV, tests)."""
    card = rec["card"]["cuda_device"]
    out = [f"Card: {card} ({rec['card']['nvidia_smi'][0]}); warp {rec['card']['warp']}, torch "
           f"{rec['card']['torch']}; commit {rec['commit']}.", ""]
    env = rec.get("env", [])
    if env:
        out += ["| backend | device | worlds | world-steps/s | µs/step | bandwidth floor µs |",
                "|---|---|---:|---:|---:|---:|"]
        for r in env:
            floor = r.get("bandwidth_floor_sec_per_step")
            out.append(f"| {r['backend']} | {r['device']} | {r['worlds']} | "
                       f"{_sci(r['world_steps_per_s'])} | {r['sec_per_step'] * 1e6:.1f} | "
                       + (f"{floor * 1e6:.1f} |" if floor else "|"))
        best = {}
        for r in env:
            if r["worlds"] >= best.get(r["backend"], {"worlds": -1})["worlds"]:
                best[r["backend"]] = r
        if "warp+graph" in best:
            g = best["warp+graph"]
            parts = [f"warp+graph at {g['worlds']} worlds: {_sci(g['world_steps_per_s'])} "
                     f"world-steps/s"]
            for other in ("torch", "numpy"):
                if other in best:
                    n = best[other]["worlds"]
                    parts.append(f"{g['world_steps_per_s'] / best[other]['world_steps_per_s']:.3g}× "
                                 f"{other} (at its largest measured size, {n} "
                                 f"world{'s' if n != 1 else ''})")
            out += ["", "; ".join(parts) + "."]
    if rec.get("train"):
        out += ["", "| training (one run) | settings | worlds | iterations | world-steps/s | "
                    "rollout s | update s | peak GiB |", "|---|---|---:|---:|---:|---:|---:|---:|"]
        for r in rec["train"]:
            out.append(f"| {r['method']} | {settings(r.get('overrides'))} | {r['worlds']} | "
                       f"{r['iterations']} | {_sci(r['world_steps_per_s'])} | "
                       f"{r['rollout_s']:.2f} | {r['update_s']:.2f} | "
                       f"{r.get('peak_mem_bytes', 0) / 2**30:.1f} |")
    if rec.get("population"):
        from .train_bench import population_table  # torch only where a record has one

        out += ["", population_table(rec["population"]).rstrip("\n")]
    for s in rec.get("soak", []):
        viol = sum(s["violations"].values()) if isinstance(s.get("violations"), dict) else s.get(
            "violations")
        out += ["", f"Soak: {s['world_steps']:,} world-steps at {s['worlds']} worlds in "
                    f"{s['seconds']:.1f} s ({_sci(s['world_steps_per_s'])} world-steps/s), "
                    f"{viol} violations, device memory drift "
                    f"{s['device_memory']['drift_bytes'] / 2**20:+.1f} MiB."]
    if rec.get("table4"):
        out += ["", "| Table IV (per UGV) | ms, 1 world | µs, batch | batch | parameters | peak MiB |",
                "|---|---:|---:|---:|---:|---:|"]
        for r in rec["table4"]:
            out.append(f"| {r['method']} | {r['ms_per_ugv_1_world']:.3f} | "
                       f"{r['us_per_ugv_batched']:.3f} | {r['batch']} | {r['params']:,} | "
                       f"{r['peak_mib']:.1f} |")
    if rec.get("tests"):
        t = rec["tests"]["summary"]
        out += ["", f"Tests on the card: {t['passed']} passed, {t['failed']} failed, "
                    f"{t['skipped']} skipped."]
    for note in rec.get("notes", []):
        out.append(f"Note: {note}.")
    return "\n".join(out) + "\n"


def steps_markdown(rec: dict) -> str:
    """The table of a record of code steps (``"steps"``: ``bench train`` rows each with
    the ``hold`` it ran in, its ``commit`` and what that ``code`` is) for docs/benchmarks.md."""
    out = ["| hold | commit | code | settings | world-steps/s | rollout s | update s |",
           "|---:|---|---|---|---:|---:|---:|"]
    for r in rec["steps"]:
        out.append(f"| {r['hold']} | {r['commit']} | {r['code']} | {settings(r.get('overrides'))} "
                   f"| {_sci(r['world_steps_per_s'])} | {r['rollout_s']:.2f} | "
                   f"{r['update_s']:.2f} |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="*", type=Path)
    ap.add_argument("--commit", help="the commit that ran (required with folders)")
    ap.add_argument("--out", type=Path, help="record to write")
    ap.add_argument("--note", action="append", default=[], help="a note kept in the record")
    ap.add_argument("--markdown", type=Path, help="print the Markdown of this record")
    ap.add_argument("--steps", type=Path, help="print the table of a record of code steps")
    a = ap.parse_args(argv)
    if a.steps:
        print(steps_markdown(json.loads(a.steps.read_text())), end="")
        return
    if a.markdown:
        print(markdown(json.loads(a.markdown.read_text())), end="")
        return
    if not a.folders or not a.commit or not a.out:
        ap.error("give the output folders, --commit and --out (or --markdown RECORD)")
    rec = collect(a.folders, a.commit)
    rec["notes"] += a.note
    print(f"wrote {write_json(a.out, rec)}")


if __name__ == "__main__":
    main()
