"""Every user error is one line naming the input, exit status 2, and nothing is written."""

import contextlib
import io
import json
import subprocess
import sys
import warnings

import pytest
import torch

from garl_warp import cli
from garl_warp.maps import MapError, load_map


def _main(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = cli.main(list(argv))
        except SystemExit as e:  # argparse / tyro usage errors
            rc = e.code
    return rc, out.getvalue(), err.getvalue()


def _one_line_error(argv, needle: str) -> str:
    rc, _, err = _main(*argv)
    assert rc == 2, (argv, err)
    assert err.strip().count("\n") == 0 and "Traceback" not in err, err
    assert needle in err, (needle, err)
    return err


TRAIN = ["train", "--num-worlds", "2", "--hidden", "8", "--env.episode-slots", "4"]


@pytest.mark.parametrize("flags,needle", [
    (["--device", "gpu"], "'gpu'"),
    (["--hidden", "0"], "--hidden"),
    (["--gamma", "2"], "--gamma"),
    (["--gae-lambda", "-0.1"], "--gae-lambda"),
    (["--lr-ugv", "0"], "--lr-ugv"),
    (["--max-minutes", "-1"], "--max-minutes"),
    (["--num-worlds", "100000000"], "worlds fit"),
    (["--map", "no-such-map.geojson"], "no-such-map.geojson"),
])
def test_train_flag_errors(tmp_path, flags, needle):
    runs = tmp_path / "runs"
    _one_line_error([*TRAIN, "--run-dir", str(runs), *flags], needle)
    assert not runs.exists()


def test_checkpoint_errors(tmp_path):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(bytes(range(256)) * 4)
    _one_line_error(["eval", str(junk)], "not a garl_warp checkpoint")
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    _one_line_error(["eval", str(other)], "not a garl_warp checkpoint")
    _one_line_error(["train", "--resume", str(other)], "not a garl_warp checkpoint")
    _one_line_error(["eval", str(tmp_path / "none")], "no checkpoint")
    # A run shorter than its best-window has a checkpoint.pt but no best.pt: say so.
    run = tmp_path / "short-run"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"")
    err = _one_line_error(["eval", str(run / "best.pt")], "--best-window")
    assert str(run / "checkpoint.pt") in err


def test_a_closed_pipe_ends_quietly(monkeypatch):
    """`garl-warp methods | head -1`: the reader of our output leaving is not an error of
    the command (status 141, nothing on stderr); another broken pipe still is one line."""
    import os

    r, w = os.pipe()
    os.close(r)  # the reader is gone before the first line
    out = os.fdopen(w, "w", buffering=1)
    err = io.StringIO()
    monkeypatch.setattr(sys, "stdout", out)
    with contextlib.redirect_stderr(err):
        rc = cli.main(["methods"])
    assert rc == 141 and err.getvalue() == ""
    out.close()

    def broken(a):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", io.StringIO())
    monkeypatch.setattr(cli, "_methods", broken)
    rc, _, text = _main("methods")
    assert rc == 2 and "garl-warp methods: error: Broken pipe" in text


def test_damaged_checkpoint_is_refused(tmp_path):
    from garl_warp.training.checkpoint import load_checkpoint, save_checkpoint

    state = {"ugv": {}, "uav": {}, "opt_ugv": {}, "opt_uav": {}, "iteration": 3,
             "config": {}, "history": []}
    path = save_checkpoint(tmp_path, state)
    assert load_checkpoint(tmp_path)["iteration"] == 3
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="checkpoint"):
        load_checkpoint(tmp_path)


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_eval_on_missing_cuda_names_the_device(tmp_path):
    _one_line_error(["eval", str(tmp_path), "--device", "cuda"], "CUDA is not available")


@pytest.mark.parametrize("argv,needle", [
    (["rollout", "--episodes", "0"], "--episodes"),
    (["rollout", "--worlds", "0"], "--worlds"),
    (["rollout", "--device", "gpu"], "'gpu'"),
    (["rollout", "--render", "/no/such/folder/x.png"], "/no/such/folder"),
    (["rollout", "--render", "traj.txt"], "unsupported file type"),
    (["maps", "show", "kaist-like", "-o", "/no/such/folder/m.png"], "/no/such/folder"),
    (["maps", "show", "kaist-like", "-o", "m.png", "--connect-gaps", "-1"], "--connect-gaps"),
    (["maps", "show", "kaist-like", "-o", "m.png", "--stop-spacing", "0"], "--stop-spacing"),
    (["bench", "soak", "--world-steps", "-5"], "--world-steps"),
    (["bench", "soak", "--soak-worlds", "0"], "--soak-worlds"),
    (["bench", "learn", "--world-steps", "-5"], "--world-steps"),
    (["maps", "build", "kaist-like", "-o", "m.png"], "unsupported file type"),
    (["bench", "all", "--parts", "bogus"], "bogus"),
    (["bench", "env", "--parts", "backends"], "--parts"),
    (["bench", "env", "--worlds", "1,x"], "--worlds"),
    (["bench", "env", "--out", "/no/such/folder/b.json"], "/no/such/folder"),
    # Names are checked before any work (bench learn first evaluates random and greedy)
    # and before any file (a sweep's plan.json would block a rerun with the same --out).
    (["bench", "learn", "--methods", "garl,nosuch"], "nosuch"),
    (["bench", "train", "--methods", "nosuch"], "nosuch"),
    (["bench", "env", "--map", "nosuchmap"], "nosuchmap"),
    (["rollout", "--map", "nosuchmap"], "nosuchmap"),
    (["experiment", "table3", "--maps", "nosuchmap", "--dry-run"], "nosuchmap"),
    (["experiment", "table3", "--maps", "nosuchmap", "--out", "x"], "nosuchmap"),
    (["experiment", "fig3-6", "--methods", "nosuch", "--out", "x"], "nosuch"),
])
def test_cli_errors_before_any_work(tmp_path, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    _one_line_error(argv, needle)
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_bench_learn_run_dir_that_is_a_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs").write_text("")
    _one_line_error(["bench", "learn", "--methods", "garl", "--run-dir", "runs"], "--run-dir")


def test_report_without_arguments_is_usage():
    r = subprocess.run([sys.executable, "-m", "garl_warp.bench.report"], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 2 and "usage" in r.stderr and "Traceback" not in r.stderr


# --------------------------------------------------------------------------- maps
def _campus(**change) -> dict:
    from tests.test_fuzz import _base_native

    data = _base_native()
    data.update(change)
    return data


def _write(tmp_path, data) -> str:
    p = tmp_path / "m.geojson"
    p.write_text(json.dumps(data))
    return str(p)


def test_map_without_sensors_is_an_error(tmp_path):
    data = _campus()
    data["features"] = [f for f in data["features"] if f["geometry"]["type"] != "Point"]
    with pytest.raises(MapError, match="no sensors"):
        load_map(_write(tmp_path, data))
    assert load_map(_write(tmp_path, data), num_sensors=5).num_sensors == 5


def test_sensors_outside_bounds_are_an_error(tmp_path):
    data = _campus()
    data["features"].append({"type": "Feature", "properties": {"kind": "sensor"},
                             "geometry": {"type": "Point", "coordinates": [900, 900]}})
    with pytest.raises(MapError, match="1 of 4 sensors lie outside"):
        load_map(_write(tmp_path, data))


def test_unknown_feature_kind_is_an_error(tmp_path):
    data = _campus()
    data["features"][3]["properties"]["kind"] = "river"
    with pytest.raises(MapError, match="feature 3 has kind 'river'"):
        load_map(_write(tmp_path, data))


def test_dropped_road_parts_are_reported(tmp_path):
    data = _campus()
    # A long road far from the grid: a separate part the stop graph leaves out.
    data["features"].append({"type": "Feature", "properties": {"kind": "road"},
                             "geometry": {"type": "LineString",
                                          "coordinates": [[10, 390], [140, 390]]}})
    data["features"].append({"type": "Feature", "properties": {"kind": "road"},
                             "geometry": {"type": "LineString",
                                          "coordinates": [[390, 10], [390, 140]]}})
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        load_map(_write(tmp_path, data))
    assert any("keeps only" in str(x.message) for x in w)


def test_run_stores_an_absolute_map_path(tmp_path, monkeypatch):
    from garl_warp.training.run import map_source

    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.geojson").write_text("{}")
    assert map_source("m.geojson") == str(tmp_path / "m.geojson")
    assert map_source("kaist-like") == "kaist-like"


# ------------------------------------------------------------------ disk full, bad weights
TINY = [*TRAIN, "--iterations", "2", "--checkpoint-every", "1", "--best-window", "100",
        "--eval-episodes", "0", "--device", "cpu"]


@pytest.mark.parametrize("error", [
    OSError(28, "No space left on device"),
    # What torch.save to a file name raises for the same failure (the errno is lost).
    RuntimeError("[enforce fail at inline_container.cc:603] . PytorchStreamWriter failed "
                 "writing file data/0: file write failed"),
])
def test_disk_full_keeps_the_previous_checkpoint(tmp_path, monkeypatch, error):
    from garl_warp.training import checkpoint

    writes, orig = [], checkpoint._write_bytes

    def write(path, data):
        writes.append(path)
        if len(writes) == 2:  # the checkpoint of iteration 2
            raise error
        orig(path, data)

    monkeypatch.setattr(checkpoint, "_write_bytes", write)
    rc, _, err = _main(*TINY, "--run-dir", str(tmp_path))
    # The progress bar shares stderr: the error is its one last line.
    last = err.strip().splitlines()[-1]
    assert rc == 2 and "Traceback" not in err and "no space left on device" in last, err
    (run,) = tmp_path.iterdir()
    assert str(run / "checkpoint.pt") in last
    assert checkpoint.load_checkpoint(run)["iteration"] == 1
    assert json.loads((run / "history.json").read_text())[-1]["iteration"] == 1
    assert not [p for p in run.iterdir() if p.name.endswith(".tmp")]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A run folder of one tiny GARL iteration."""
    parent = tmp_path_factory.mktemp("tiny")
    rc, _, err = _main(*TINY, "--iterations", "1", "--run-dir", str(parent))
    assert rc == 0, err
    (run,) = parent.iterdir()
    return run


@pytest.mark.parametrize("change,needle", [
    # Another method's weights under this config: the modules' keys differ.
    ({"method": "garl-no-mc"}, "key '"),
    # Weights of other sizes (an older version's defaults).
    ({"hidden": 16}, "in the checkpoint, ["),
])
def test_weights_that_do_not_fit_the_config(tmp_path, tiny_run, change, needle):
    from garl_warp.training.checkpoint import load_checkpoint, save_checkpoint

    state = load_checkpoint(tiny_run)
    state["config"].update(change)
    bad = save_checkpoint(tmp_path / "bad", state)
    for argv in (["eval", str(bad), "--episodes", "1", "--no-baselines", "--no-swaps",
                  "--device", "cpu"],
                 ["train", "--resume", str(bad.parent), "--eval-episodes", "0"]):
        err = _one_line_error(argv, "do not fit")
        assert str(bad) in err and needle in err and "UGV" in err, err


# ------------------------------------------------------------------- the command line
def _sigint_default() -> None:
    # A shell's background job ignores SIGINT and its children inherit that: undo it.
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("delay", [0.3, 1.0])
def test_ctrl_c_while_starting_is_one_line(tmp_path, delay):
    import signal
    import time

    p = subprocess.Popen([sys.executable, "-m", "garl_warp", *TINY, "--run-dir", str(tmp_path)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=_sigint_default)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 130, err
    assert "Traceback" not in err
    if "stopped after iteration" in out:
        # On a fast machine the training had begun: its own handler stopped it cleanly.
        assert "checkpoint saved" in out
    else:
        assert err.strip().splitlines()[-1] == "garl-warp train: interrupted"


@pytest.mark.parametrize("argv,needle", [
    (["train", "--num-worlds", "abc"], "--num-worlds: invalid literal"),
    (["train", "--bogus"], "--bogus"),
    (["train", "--env.num-ugvs", "x"], "--env.num-ugvs"),
    (["eval"], "checkpoint"),
    (["maps", "show", "kaist-like"], "-o/--output"),
    (["rollout", "--worlds", "x"], "--worlds"),
    (["experiment", "nosuch"], "nosuch"),
])
def test_parse_errors_are_one_line(argv, needle):
    _one_line_error(argv, needle)


def test_cpu_commands_are_quiet_unless_verbose(tmp_path):
    argv = [sys.executable, "-m", "garl_warp", "rollout", "--worlds", "1", "--device", "cpu"]
    quiet = subprocess.run(argv, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert quiet.returncode == 0, quiet.stderr
    assert "Warp" not in quiet.stdout + quiet.stderr and "Module" not in quiet.stdout
    loud = subprocess.run([*argv, "--verbose"], capture_output=True, text=True, timeout=300,
                          cwd=tmp_path)
    assert loud.returncode == 0 and "Module" in loud.stdout + loud.stderr


def test_help_texts():
    from garl_warp.models.registry import method_names

    rc, out, _ = _main("train", "--help")
    assert rc == 0 and all(m in out for m in method_names()), out
    assert "`" not in out and "(default: None)" not in out
    for argv in (["maps", "show", "--help"], ["rollout", "--help"], ["bench", "--help"],
                 ["eval", "--help"]):
        rc, out, _ = _main(*argv)
        assert rc == 0 and "(default: None)" not in out, out
    rc, out, _ = _main("experiment", "--help")
    assert rc == 0 and "the experiment:" in out


def test_train_help_reflows_field_docstrings():
    """An attribute docstring's wrapped, indented lines read as one paragraph in --help
    (tyro alone kept each apart before Python 3.13: they start with spaces or digits)."""
    from tyro import _strings

    from garl_warp.training_cli import _unindent_field_docs

    _unindent_field_docs()
    _unindent_field_docs()  # twice is once
    doc = "Training iterations; default by\n    device:\n    300 on CUDA.\n\n    Second."
    assert _strings.remove_single_line_breaks(doc) == \
        "Training iterations; default by device: 300 on CUDA.\n\nSecond."
