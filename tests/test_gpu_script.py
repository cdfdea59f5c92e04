"""benchmarks/gpu.sh's tune and transfer parts, run with a stand-in interpreter (no card, no
training): the tune pieces are skipped once their JSON exists, run at most TUNE_JOBS at a
time, and are not started when less than a minute of TUNE_TIMEOUT is left; the transfer
part's run folders stay where TRANSFER_RUN_DIR says."""

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

FAKE = """#!/usr/bin/env bash
# card.json's heredoc: read it, write an empty record
if [[ "$1" == "-" ]]; then cat > /dev/null; echo '{}' > "$2"; exit 0; fi
if [[ "$*" == *"bench tune"* ]]; then
  echo "S $(date +%s.%N) $*" >> "$CALLS"; sleep "${SLEEP:-1}"; echo "E $(date +%s.%N)" >> "$CALLS"
fi
prev=""; for a in "$@"; do
  [[ "$prev" == --out ]] && echo '{}' > "$a"
  [[ "$prev" == --run-dir ]] && mkdir -p "$a/run" && echo "$*" >> "$a/run/calls"
  prev=$a
done
"""


def _script(tmp_path: Path, **env) -> subprocess.CompletedProcess:
    """gpu.sh's tune part with the stand-in interpreter and only the test's TUNE_* settings."""
    fake = tmp_path / "py"
    fake.write_text(FAKE)
    fake.chmod(0o755)
    keep = {k: v for k, v in os.environ.items() if not k.startswith(("TUNE_", "TRANSFER_", "PARTS"))}
    return subprocess.run(["bash", str(ROOT / "benchmarks" / "gpu.sh"), str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=120,
                          env={**keep, "PYTHON": str(fake), "PARTS": "tune", **env})


def _run(tmp_path: Path, **env) -> list[tuple[str, float, str]]:
    """The pieces the part started: (S or E, time, arguments of a start)."""
    calls = tmp_path / "calls"
    calls.unlink(missing_ok=True)
    _script(tmp_path, CALLS=str(calls), **env).check_returncode()
    rows = [line.split(" ", 2) for line in calls.read_text().splitlines()] if calls.exists() else []
    return [(r[0], float(r[1]), r[2] if len(r) > 2 else "") for r in rows]


def _most_at_once(rows) -> int:
    now = most = 0
    for kind, _, _ in sorted(rows, key=lambda r: r[1]):
        now += 1 if kind == "S" else -1
        most = max(most, now)
    return most


def test_tune_part_caps_skips_and_splits(tmp_path):
    rows = _run(tmp_path, TUNE_JOBS="2", TUNE_METHODS="garl", TUNE_LONE="maddpg")
    starts = [r for r in rows if r[0] == "S"]
    # by default garl split per step size (3 pieces) and MADDPG per setting and seed (3 x 2 x 2)
    assert len(starts) == 15 and _most_at_once(rows) == 2
    assert sum("--methods garl --lr 1e-3 --ent 0.003,0.01 " in r[2] for r in starts) == 1
    assert sum("--methods maddpg --lr 3e-3 --noise 0.3 --seeds 1 --seed-start 1 " in r[2]
               for r in starts) == 1
    pieces = tmp_path / "out" / "tune"
    assert len(list(pieces.glob("*.json"))) == 15
    (pieces / "maddpg-3e-3-0.3-seed1.json").unlink()
    rows = _run(tmp_path, TUNE_JOBS="2", TUNE_METHODS="garl", TUNE_LONE="maddpg")
    assert [r[2].split("--out ")[1].split()[0].rsplit("/", 1)[1]
            for r in rows if r[0] == "S"] == ["maddpg-3e-3-0.3-seed1.json"]


def test_tune_part_splits_lone_methods_per_seed(tmp_path):
    rows = _run(tmp_path, TUNE_SEEDS="3", TUNE_LRS="1e-3", TUNE_NOISES="0.3", TUNE_METHODS=" ",
                TUNE_LONE="maddpg")
    starts = sorted(r[2].split("--seed-start ")[1].split()[0] for r in rows if r[0] == "S")
    assert starts == ["0", "1", "2"]


def test_tune_part_method_split_leaves_split_pieces_alone(tmp_path):
    # Pieces split by step size or seed, done earlier, are not trained again as a whole.
    _run(tmp_path, TUNE_JOBS="4", TUNE_METHODS="garl", TUNE_LONE="maddpg")
    rows = _run(tmp_path, TUNE_SPLIT="method", TUNE_JOBS="4", TUNE_METHODS="garl",
                TUNE_LONE="maddpg")
    assert [r for r in rows if r[0] == "S"] == []


def test_tune_part_whole_pieces_count_for_split_ones(tmp_path):
    # A method's whole grid (TUNE_SPLIT=method) or a setting's two seeds in one piece, done
    # earlier, are not trained again piece by piece.
    rows = _run(tmp_path, TUNE_SPLIT="method", TUNE_JOBS="4", TUNE_METHODS="garl",
                TUNE_LONE="maddpg")
    starts = [r for r in rows if r[0] == "S"]
    assert len(starts) == 7 and all("--seed-start" not in r[2] for r in starts)
    pieces = tmp_path / "out" / "tune"
    (pieces / "maddpg-1e-3-0.1.json").unlink()
    rows = _run(tmp_path, TUNE_JOBS="4", TUNE_METHODS="garl", TUNE_LONE="maddpg")
    assert sorted(r[2].split("--out ")[1].split()[0].rsplit("/", 1)[1]
                  for r in rows if r[0] == "S") == ["maddpg-1e-3-0.1-seed0.json",
                                                    "maddpg-1e-3-0.1-seed1.json"]


def test_tune_part_starts_no_piece_without_a_minute_left(tmp_path):
    # garl starts with 61-63 s left (bash counts whole seconds); gam, after garl's 5 s, with < 60
    rows = _run(tmp_path, TUNE_JOBS="1", TUNE_TIMEOUT="63", SLEEP="5", TUNE_SPLIT="method",
                TUNE_METHODS="garl gam", TUNE_LONE=" ")
    assert [r[2].split("--methods ")[1].split()[0] for r in rows if r[0] == "S"] == ["garl"]
    assert not (tmp_path / "out" / "tune" / "gam.json").exists()


def test_tune_part_refuses_no_jobs(tmp_path):
    r = _script(tmp_path, TUNE_JOBS="0")
    assert r.returncode == 2 and "TUNE_JOBS must be >= 1" in r.stderr


def test_tune_part_takes_pieces_finished_elsewhere(tmp_path):
    # Pieces of an earlier machine (TUNE_PIECES) are copied in and skipped, not overwritten.
    done = tmp_path / "done"
    done.mkdir()
    (done / "garl-1e-3.json").write_text('{"from": "elsewhere"}')
    rows = _run(tmp_path, TUNE_SPLIT="lr", TUNE_METHODS="garl", TUNE_LONE=" ", TUNE_PIECES=str(done))
    started = sorted(r[2].split("--lr ")[1].split()[0] for r in rows if r[0] == "S")
    assert started == ["3e-3", "3e-4"]
    assert (tmp_path / "out" / "tune" / "garl-1e-3.json").read_text() == '{"from": "elsewhere"}'
    r = _script(tmp_path, TUNE_PIECES=str(tmp_path / "none"))
    assert r.returncode == 2 and "TUNE_PIECES" in r.stderr and "holds no piece" in r.stderr


def test_transfer_part_keeps_its_run_folders_where_asked(tmp_path):
    """The transfer part archives its runs' folders; TRANSFER_RUN_DIR keeps them there as
    well, so the part rerun with the same folder continues them."""
    import tarfile

    out = tmp_path / "out"
    _script(tmp_path, PARTS="transfer", TRANSFER_TRAIN="kaist-like").check_returncode()
    assert not (out / "transfer-runs").exists()  # only in the archive
    with tarfile.open(out / "transfer-runs.tgz") as t:
        assert "transfer-runs/run/calls" in t.getnames()
    kept = tmp_path / "kept"
    for _ in range(2):
        _script(tmp_path, PARTS="transfer", TRANSFER_TRAIN="kaist-like",
                TRANSFER_RUN_DIR=str(kept)).check_returncode()
    calls = (kept / "run" / "calls").read_text().splitlines()
    assert len(calls) == 2 and all(f"--run-dir {kept} " in c for c in calls)
    assert all("--map kaist-like " in c and "--learn-worlds 256 " in c for c in calls)
    with tarfile.open(out / "transfer-runs.tgz") as t:
        assert "kept/run/calls" in t.getnames()
