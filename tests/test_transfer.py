"""A policy evaluated on a campus it was not trained on (``garl-warp eval --map``), and the
one-line error where its weights cannot fit the other world."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

TINY = ["--num-worlds", "2", "--hidden", "8", "--epochs", "1", "--uav-minibatch-size", "100",
        "--env.episode-slots", "8", "--iterations", "1", "--best-window", "1", "--seed", "3"]


def _garl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "garl_warp", *args], capture_output=True,
                          text=True, timeout=600)


def _train(run_dir: Path, method: str) -> Path:
    r = _garl("train", "--run-dir", str(run_dir), "--method", method, "--map", "kaist-like", *TINY)
    assert r.returncode == 0, r.stderr[-2000:]
    (run,) = run_dir.iterdir()
    assert (run / "best.pt").is_file()
    return run / "best.pt"


@pytest.fixture(scope="module")
def garl_run(tmp_path_factory) -> Path:
    return _train(tmp_path_factory.mktemp("garl"), "garl")


def test_eval_on_another_campus(garl_run, tmp_path):
    out = tmp_path / "e.json"
    r = _garl("eval", str(garl_run), "--map", "ucla-like", "--episodes", "1", "--no-swaps",
              "--json", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    assert "garl on ucla-like (map ucla-like; trained on kaist-like)" in r.stdout
    res = json.loads(out.read_text())
    assert res["map"] == "ucla-like" and res["trained_map"] == "kaist-like"
    assert res["transfer"] == "map ucla-like"
    assert set(res["policies"]) == {"garl", "random", "greedy"}
    # GARL's UGV and UAV networks are shared by the agents: other counts act too.
    r = _garl("eval", str(garl_run), "--env", "num_ugvs=2", "--env", "uavs_per_ugv=3",
              "--episodes", "1", "--no-swaps", "--no-baselines")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "with num_ugvs=2, uavs_per_ugv=3" in r.stdout


def test_eval_where_the_weights_cannot_fit_is_one_line(garl_run, tmp_path):
    # Another crop size: the UAV CNN's first dense layer has another input size.
    r = _garl("eval", str(garl_run), "--env", "obs_half_width=40", "--episodes", "1",
              "--no-swaps", "--no-baselines")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "cannot transfer" in r.stderr and "UAVPolicy" in r.stderr
    # AE-Comm's listener reads the messages of the U - 1 other UGVs: U is in its layers.
    ae = _train(tmp_path / "ae", "ae-comm")
    r = _garl("eval", str(ae), "--map", "ucla-like", "--env", "num_ugvs=3", "--episodes", "1",
              "--no-swaps", "--no-baselines")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "cannot transfer" in r.stderr and "num_ugvs=3" in r.stderr
    r = _garl("eval", str(ae), "--map", "nowhere.geojson", "--episodes", "1")
    assert r.returncode == 2 and "--map nowhere.geojson" in r.stderr
    assert r.stderr.strip().count("\n") == 0


def test_behaviour_of_a_checkpoint_on_another_campus(garl_run):
    from garl_warp.bench.behaviour import behaviour_table, format_behaviour

    res = behaviour_table(str(garl_run), episodes=2, map_name="ucla-like")
    assert res["map"] == "ucla-like" and res["trained_map"] == "kaist-like"
    assert res["transfer"] == "map ucla-like"
    assert set(res["policies"]) == {"garl", "random", "greedy", "garl_ugv+greedy_uav",
                                    "greedy_ugv+garl_uav"}
    assert "2 held-out episodes on ucla-like (trained on kaist-like)." in format_behaviour(res)
    # Greedy on the other campus is the heuristics table's greedy there, in the world
    # the policy trained in (its episode length).
    from garl_warp.bench.behaviour import heuristics_table
    from garl_warp.training.checkpoint import load_checkpoint

    env_cfg = load_checkpoint(str(garl_run), "cpu")["config"]["env"]
    there = heuristics_table("ucla-like", episodes=2, env_cfg=env_cfg)
    assert res["policies"]["greedy"]["efficiency"] == pytest.approx(
        there["policies"]["greedy"]["efficiency"])


def test_eval_sets_only_fields_that_leave_the_weights(garl_run, tmp_path):
    # ugv_stay_needs_release changes how the UGVs act, none of the weights: an evaluation
    # may set it, and where every stop is free (kaist-like) the result is the same.
    from garl_warp.env import make_env
    from garl_warp.training.evaluation import evaluate_checkpoint, load_learned

    env = make_env("kaist-like", num_worlds=1, seed=0)
    ugv, _, tc = load_learned(str(garl_run), env, acting={"ugv_stay_needs_release": True})
    assert ugv.stay_needs_release and tc.ugv_stay_needs_release
    assert not load_learned(str(garl_run), env)[0].stay_needs_release
    kw = dict(episodes=2, baselines=False, swaps=False)
    on = evaluate_checkpoint(str(garl_run), acting={"ugv_stay_needs_release": True}, **kw)
    off = evaluate_checkpoint(str(garl_run), **kw)
    assert on["acting"] == {"ugv_stay_needs_release": True} and "acting" not in off
    assert on["policies"]["garl"] == off["policies"]["garl"]
    r = _garl("eval", str(garl_run), "--set", "hidden=16", "--episodes", "1", "--no-swaps",
              "--no-baselines")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "--set hidden: an evaluation can set only fields that leave the weights" in r.stderr
    out = tmp_path / "e.json"
    r = _garl("eval", str(garl_run), "--set", "ugv_stay_needs_release=true", "--episodes", "1",
              "--no-swaps", "--no-baselines", "--json", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(out.read_text())["acting"] == {"ugv_stay_needs_release": True}
