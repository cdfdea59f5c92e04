"""Experiment drivers: plans, intervals, a smoke sweep that resumes, and its report."""

import json
import math
import subprocess
import sys

import pytest

from garl_warp.experiments.plan import RunSpec, build_plan
from garl_warp.experiments.stats import interval

METHODS = ("garl", "garl-no-mc", "garl-no-e", "garl-no-mc-e")


def test_plan_shares_runs_between_experiments():
    plan = build_plan(["table2", "table3"], preset="smoke", available=METHODS)
    keys = list(plan.runs)
    assert len(keys) == len(set(keys))
    # GARL at L = (3, 3), U = 4, V' = 2 belongs to both tables but is trained once.
    shared = set(plan.members["table2"]) & set(plan.members["table3"])
    assert shared and all(plan.runs[k].method == "garl" for k in shared)
    for s in plan.trained_runs:
        assert s.world_steps >= s.budget > s.world_steps - s.world_steps_per_iteration


def test_run_spec_defaults_are_the_configs():
    from dataclasses import MISSING, fields

    from garl_warp.env.config import EnvConfig
    from garl_warp.paper import AUTHORS_BUDGET
    from garl_warp.training.config import TrainConfig

    spec = RunSpec("kaist-like", "garl")
    env, train = EnvConfig(), TrainConfig()
    shared = 0
    for f in fields(RunSpec):
        for cfg in (env, train):
            # Aside: fields without a default (map, method), those a config leaves to the
            # device (num_worlds) and those the spec leaves to training (hidden=None).
            if (f.default not in (MISSING, None)) and getattr(cfg, f.name, None) is not None:
                assert getattr(spec, f.name) == getattr(cfg, f.name), f.name
                shared += 1
    assert shared == 5  # U, V', both layer counts, the seed
    assert spec.budget == AUTHORS_BUDGET
    assert spec.world_steps_per_iteration == spec.num_worlds * env.episode_slots
    # What the runner trains: every field the spec shares with the configs, handed over.
    s = RunSpec("ucla-like", "garl-no-e", num_ugvs=6, uavs_per_ugv=3, mc_layers=2, seed=4,
                budget=5000, num_worlds=8, hidden=16)
    cfg = s.train_config(device="cpu", run_dir="runs")
    assert cfg == TrainConfig(method="garl-no-e", map="ucla-like", num_worlds=8,
                              iterations=s.iterations, seed=4, device="cpu", run_dir="runs",
                              mc_layers=2, hidden=16, env=EnvConfig(num_ugvs=6, uavs_per_ugv=3))
    assert RunSpec("m", "garl").train_config().hidden == train.hidden


def test_plan_errors_name_the_input():
    with pytest.raises(ValueError, match="experiment 'table9'"):
        build_plan(["table9"], available=METHODS)
    with pytest.raises(ValueError, match="--methods: nope"):
        build_plan(["fig3-6"], methods=("nope",), available=METHODS)
    with pytest.raises(ValueError, match="--budget"):
        build_plan(["table3"], budget=0, available=METHODS)
    with pytest.raises(ValueError, match="preset"):
        build_plan(["table3"], preset="huge", available=METHODS)


def test_interval_is_the_t_interval():
    mean, half = interval([1.0, 2.0, 3.0])
    assert mean == 2.0
    assert half == pytest.approx(4.302652729911275 * 1.0 / math.sqrt(3))
    assert math.isnan(interval([5.0])[1])


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "garl_warp", *args], capture_output=True,
                          text=True, timeout=900)


def test_smoke_sweep_resumes_and_reports(tmp_path):
    out = tmp_path / "exp"
    args = ["experiment", "table3", "--preset", "smoke", "--seeds", "0,1", "--device", "cpu",
            "--out", str(out)]
    r = _cli(*args)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    methods = {x["method"] for x in rows}
    assert methods == {*METHODS, "random", "greedy"}
    assert {x["seed"] for x in rows} == {0, 1}
    assert all(0.0 <= x["value"] for x in rows if x["metric"] != "efficiency")
    summary = json.loads((out / "summary.json").read_text())
    cell = next(c for c in summary if c["method"] == "garl" and c["metric"] == "efficiency"
                and c["checkpoint"] == "final")
    assert cell["n"] == 2 and cell["ci95"] is not None

    # A second start without --resume refuses to mix sweeps; with it nothing is retrained.
    again = _cli(*args)
    assert again.returncode == 2 and "--resume" in again.stderr
    before = (out / "runs").stat().st_mtime_ns
    r2 = _cli(*args, "--resume")
    assert r2.returncode == 0, r2.stderr[-2000:]
    assert r2.stdout.count("done earlier, kept") == 12
    assert (out / "runs").stat().st_mtime_ns == before

    rep = _cli("report", str(out))
    assert rep.returncode == 0, rep.stderr[-2000:]
    text = (out / "report.md").read_text()
    assert "Table III — kaist-like" in text and "0.9970" in text  # the paper's GARL λ


def test_dry_run_prints_plan_and_estimate():
    r = _cli("experiment", "table3", "--preset", "smoke", "--device", "cpu", "--dry-run")
    assert r.returncode == 0, r.stderr
    assert "estimated training time" in r.stdout and "iterations=" in r.stdout


# Signals itself at the first training iteration of a sweep, then runs the ordinary CLI.
SWEEP_DRIVER = """
import os, sys
from garl_warp import cli
from garl_warp.training.loop import Trainer

sig, orig = int(sys.argv[1]), Trainer._iterate

def iterate(self, *a, **k):
    if self.iteration == 0:
        os.kill(os.getpid(), sig)
    return orig(self, *a, **k)

Trainer._iterate = iterate
sys.exit(cli.main(sys.argv[2:]))
"""


def _rows(out) -> list[dict]:
    return [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]


def test_interrupted_sweep_resumes_to_the_uninterrupted_one(tmp_path):
    import signal

    # GARL (2 iterations of 1 world), random and greedy; the signal comes during GARL's
    # first iteration.
    args = ["experiment", "table3", "--preset", "smoke", "--seeds", "0", "--methods", "garl",
            "--num-worlds", "1", "--budget", "200", "--device", "cpu", "--out"]
    ref = tmp_path / "ref"
    r = _cli(*args, str(ref))
    assert r.returncode == 0, r.stderr[-2000:]
    for sig in (signal.SIGINT, signal.SIGTERM):
        out = tmp_path / sig.name
        cut = subprocess.run([sys.executable, "-c", SWEEP_DRIVER, str(int(sig)), *args, str(out)],
                             capture_output=True, text=True, timeout=900)
        assert cut.returncode == 128 + sig, cut.stderr[-2000:]
        assert "Traceback" not in cut.stderr and "--resume" in cut.stdout
        run = next((out / "runs").glob("*__garl__*"))
        assert not (run / "result.json").exists()
        assert len(list(run.glob("*/checkpoint.pt"))) == 1
        assert not (out / "results.jsonl").exists()  # the sweep did not go on
        r2 = _cli(*args, str(out), "--resume")
        assert r2.returncode == 0, r2.stderr[-2000:]
        assert "done earlier" not in r2.stdout
        assert _rows(out) == _rows(ref)


POPULATION_DRIVER = SWEEP_DRIVER.replace(
    "from garl_warp.training.loop import Trainer", "from garl_warp.training.population "
    "import PopulationTrainer as Trainer")


def test_population_sweep_resumes_to_the_uninterrupted_one(tmp_path):
    """The seeds of a run train as one population; SIGTERM during its first iteration
    leaves no result, and --resume ends where the uninterrupted sweep does (and where
    --no-population does, to float32 rounding)."""
    import signal

    args = ["experiment", "table3", "--preset", "smoke", "--seeds", "0,1", "--methods",
            "garl", "--num-worlds", "1", "--budget", "200", "--device", "cpu", "--out"]
    ref = tmp_path / "ref"
    r = _cli(*args, str(ref))
    assert r.returncode == 0, r.stderr[-2000:]
    assert "as one population" in r.stdout
    assert len(list((ref / "populations").glob("*/*/population.json"))) == 1
    out = tmp_path / "cut"
    cut = subprocess.run([sys.executable, "-c", POPULATION_DRIVER, str(int(signal.SIGTERM)),
                          *args, str(out)], capture_output=True, text=True, timeout=900)
    assert cut.returncode == 128 + signal.SIGTERM, cut.stderr[-2000:]
    assert not list((out / "runs").glob("*__garl__*/result.json"))
    r2 = _cli(*args, str(out), "--resume")
    assert r2.returncode == 0, r2.stderr[-2000:]
    assert _rows(out) == _rows(ref)
    lone = tmp_path / "lone"
    r3 = _cli(*args, str(lone), "--no-population")
    assert r3.returncode == 0 and not (lone / "populations").exists()
    for a, b in zip(_rows(ref), _rows(lone), strict=True):
        assert (a["method"], a["seed"], a["metric"]) == (b["method"], b["seed"], b["metric"])
        assert a["value"] == pytest.approx(b["value"], rel=1e-3, abs=1e-3)
