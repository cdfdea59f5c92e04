"""The benchmark commands run and write well-formed records (no timing is asserted)."""

import json
import subprocess
import sys

import pytest
import torch

from garl_warp.models.registry import method_names

KEYS = {"kind", "backend", "device", "worlds", "world_steps_per_s", "agent_steps_per_s"}


def _run(*args):
    r = subprocess.run([sys.executable, "-m", "garl_warp", "bench", *args], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return r


def test_bench_env_quick(tmp_path):
    out = tmp_path / "env.json"
    _run("env", "--quick", "--worlds", "1,4", "--devices", "cpu", "--out", str(out))
    data = json.loads(out.read_text())
    assert data["machine"]["git_commit"] and data["records"]
    backends = {r["backend"] for r in data["records"]}
    assert backends == {"warp", "torch", "numpy"}
    for r in data["records"]:
        assert KEYS <= set(r) and r["world_steps_per_s"] > 0
        if r["backend"] == "warp":
            assert r["bytes_per_world_step"] > 0 and r["bandwidth_floor_sec_per_step"] > 0


def test_bench_all_parts(tmp_path):
    out = tmp_path / "all.json"
    _run("all", "--quick", "--worlds", "2", "--devices", "cpu", "--parts", "backends,table4",
         "--out", str(out))
    recs = json.loads(out.read_text())["records"]
    assert {r["backend"] for r in recs if r["kind"] == "env"} == {"warp", "torch", "numpy"}
    table4 = [r for r in recs if r["kind"] == "inference"]
    assert {r["method"] for r in table4} >= set(method_names("ippo"))
    assert all(r["latency_ms"] > 0 and r["per_ugv_ms"] > 0 and r["params"] > 0 for r in table4)


def test_bench_soak_short(tmp_path):
    out = tmp_path / "soak.json"
    r = _run("soak", "--world-steps", "1200", "--soak-worlds", "4", "--out", str(out))
    assert "violations: data_grew" in r.stdout
    (rec,) = json.loads(out.read_text())["records"]
    assert rec["kind"] == "soak" and rec["world_steps"] >= 1200
    assert rec["ok"], rec["violations"]
    assert len(rec["resident_samples"]) == rec["episodes"]


def test_soak_drift_flags_growing_memory():
    from garl_warp.bench.soak import _drift

    mib = 2**20
    assert _drift([500 * mib, 400 * mib, 400 * mib, 401 * mib])["flat"]
    grown = _drift([500 * mib, 400 * mib, 400 * mib, 480 * mib])
    assert not grown["flat"] and grown["drift_bytes"] == 80 * mib


def test_behaviour_counts_agree_with_the_episode():
    import pytest

    from garl_warp.bench.behaviour import behaviour
    from garl_warp.env import make_env
    from garl_warp.policies.heuristics import GreedyPolicy
    from garl_warp.training.evaluation import run_policy

    env = make_env("kaist-like", num_worlds=3, seed=5, episode_slots=40)
    got = behaviour(env, GreedyPolicy, 1)
    ref = run_policy(env, GreedyPolicy, 1, 0)  # the same episodes, the greedy policy
    assert got["efficiency"] == pytest.approx(float(ref["efficiency"].mean()), rel=1e-6)
    # A release keeps its UAVs out release_slots + recall_slots slots; none is cut short
    # before the 40th slot except the last, so flying slots follow the release count.
    c = env.cfg
    per_release = c.release_slots
    assert 0 < got["releases_per_ugv"] <= 40 / (c.release_slots + c.recall_slots) + 1
    flying_per_ugv = got["flying_slots_per_uav"]  # each UAV flies with its UGV's releases
    assert flying_per_ugv <= got["releases_per_ugv"] * (per_release + c.recall_slots) + 1e-9
    assert flying_per_ugv >= (got["releases_per_ugv"] - 1) * per_release - 1e-9
    assert 0.0 <= got["hover_fraction"] <= 1.0 and 0.0 < got["move_m"] <= c.uav_max_travel * 1.5
    # All UGV reward over the releases, times releases per UGV: the mean UGV return.
    assert got["ugv_reward_per_release"] * got["releases_per_ugv"] == pytest.approx(
        float(ref["return_ugv"].mean()), rel=1e-4, abs=1e-4)


def test_profile_covers_the_pipeline(monkeypatch):
    import warp as wp

    from garl_warp.bench.profile import profile_stages
    from garl_warp.env import make_env
    from garl_warp.kernels import pipeline

    rows = profile_stages("kaist-like", worlds=2, steps=1)
    assert [r["stage"] for r in rows] == [s.name for s in pipeline.STAGES]
    # Every launch of a step belongs to a stage: a step and the stages run one by one
    # launch the same kernels over the same shapes in the same order.
    env = make_env("kaist-like", num_worlds=2, validate=False)
    env.reset()
    env.load_action(env.random_action(torch.Generator().manual_seed(0)))
    launched = []
    real = wp.launch

    def spy(kernel, dim, *args, **kwargs):
        launched.append((kernel.key, dim))
        return real(kernel, dim, *args, **kwargs)

    monkeypatch.setattr(wp, "launch", spy)
    with env.launch_scope():
        pipeline.step(env.model, env.data)
        by_step = list(launched)
        launched.clear()
        for stage in pipeline.STAGES:
            stage.run(env.model, env.data)
    assert by_step and launched == by_step


def test_command_line_defaults_are_the_functions():
    import inspect

    from garl_warp.bench.flops import FLOPS_ITERATIONS, run_flops_bench
    from garl_warp.bench.learn_bench import LEARN_SEEDS, run_learn_bench
    from garl_warp.bench.soak import run_soak
    from garl_warp.bench.train_bench import TRAIN_ITERATIONS, TRAIN_WORLDS, run_train_bench
    from garl_warp.bench.tune import TUNE_SEEDS, run_tune
    from garl_warp.cli import build_parser

    a = build_parser().parse_args(["bench"])

    def default(fn, name):
        return inspect.signature(fn).parameters[name].default

    assert a.learn_worlds == default(run_learn_bench, "num_worlds")
    assert a.eval_episodes == default(run_learn_bench, "eval_episodes")
    assert tuple(a.methods.split(",")) == default(run_learn_bench, "methods")
    # --seeds is resolved per command: learn's LEARN_SEEDS, tune's TUNE_SEEDS.
    assert a.seeds is None
    assert default(run_learn_bench, "seeds") == tuple(range(LEARN_SEEDS))
    assert default(run_tune, "seeds") == tuple(range(TUNE_SEEDS))
    assert a.eval_episodes == default(run_tune, "eval_episodes")
    assert a.learn_worlds == default(run_tune, "num_worlds")
    assert a.soak_worlds == default(run_soak, "num_worlds")
    assert a.train_worlds is None  # resolved by device: CUDA's default, or the CPU's
    assert default(run_train_bench, "num_worlds") == TRAIN_WORLDS
    # --train-iterations is resolved per command: train's, or flops' FLOPS_ITERATIONS.
    assert a.train_iterations is None
    assert default(run_train_bench, "iterations") == TRAIN_ITERATIONS
    assert default(run_flops_bench, "iterations") == FLOPS_ITERATIONS


def test_bench_flops_counts_the_uav_cnn_of_every_rollout_call(tmp_path):
    """The rollout calls the UAV CNN on every UAV at every slot and once more for the
    bootstrap value at the episode's end: its convolution FLOPs are exactly that many
    crops times one crop's multiply-adds (x2) from the layers' shapes."""
    from garl_warp.env import EnvConfig

    out = tmp_path / "flops.json"
    _run("flops", "--methods", "garl", "--train-worlds", "2", "--train-iterations", "1",
         "--set", "hidden=8", "--set", "mc_layers=1", "--set", "e_layers=1",
         "--env", "episode_slots=8", "--out", str(out))
    (rec,) = json.loads(out.read_text())["records"]
    env = EnvConfig.from_kwargs(episode_slots=8)
    s, macs, c_in = env.crop_cells, 0, 3
    for c_out, stride in ((16, 1), (32, 2), (32, 2)):  # models.uav_encoder.UAVEncoder.cnn
        s = (s + 2 - 3) // stride + 1
        macs += s * s * c_out * c_in * 9
        c_in = c_out
    crops = (env.episode_slots + 1) * 2 * env.num_uavs
    assert rec["rollout_by_op"]["convolution"] == 2 * macs * crops
    assert rec["world_steps"] == 2 * env.episode_slots
    # The update's work is forward and backward of the minibatches it stepped.
    assert rec["update_by_op"]["convolution_backward"] > 0 and rec["update_steps"]["uav_steps"] > 0
    assert rec["flops_per_world_step"] == pytest.approx(
        (rec["rollout_flops"] + rec["update_flops"]) / rec["world_steps"])


def test_bench_learn_runs_maddpg(tmp_path):
    out = tmp_path / "learn.json"
    _run("learn", "--methods", "maddpg", "--seeds", "1", "--world-steps", "32", "--learn-worlds",
         "2", "--eval-episodes", "2", "--device", "cpu", "--set", "hidden=8", "--set",
         "mc_layers=1", "--env", "episode_slots=8", "--set", "maddpg.reward_norm=true",
         "--set", "maddpg.warmup_iterations=1", "--run-dir", str(tmp_path / "runs" / "m"),
         "--out", str(out))
    (run,) = json.loads(out.read_text())["runs"]
    assert run["method"] == "maddpg" and run["iterations"] == 2
    # --run-dir keeps the run's folder (a temporary one is removed at the end).
    (folder,) = (tmp_path / "runs" / "m").iterdir()
    assert folder.name.startswith("kaist-like__maddpg__0__")
    assert (folder / "checkpoint.pt").is_file() and (folder / "config.json").is_file()
    assert run["config"]["run_dir"] == str(tmp_path / "runs" / "m")
    assert run["config"]["maddpg"]["buffer_episodes"] == 64  # the CPU default, resolved
    assert run["config"]["maddpg"]["reward_norm"] is True  # a --set maddpg.FIELD
    assert run["config"]["maddpg"]["warmup_iterations"] == 1
    assert set(run["swap"]) == {"learned_ugv+greedy_uav", "greedy_ugv+learned_uav"}


def test_bench_train_runs_maddpg(tmp_path):
    out = tmp_path / "train.json"
    _run("train", "--methods", "maddpg", "--train-worlds", "2", "--train-iterations", "2",
         "--device", "cpu", "--set", "hidden=8", "--set", "maddpg.reward_norm=true",
         "--out", str(out))
    (rec,) = json.loads(out.read_text())["records"]
    assert rec["method"] == "maddpg" and rec["iterations"] == 2 and rec["world_steps_per_s"] > 0
    # --set reaches the lone runs too (it once applied to --populations only).
    assert rec["overrides"] == {"hidden": "8", "maddpg.reward_norm": "True"}
    # The settings that only change speed, as the run used them (defaults included).
    from garl_warp.bench.train_bench import SPEED_FIELDS
    from garl_warp.training.config import TrainConfig

    assert rec["speed"] == {k: getattr(TrainConfig(), k) for k in SPEED_FIELDS}


def test_bench_train_on_the_cpu_defaults_to_the_cpu_size(monkeypatch):
    from garl_warp import cli
    from garl_warp.bench import train_bench

    seen = {}
    monkeypatch.setattr(train_bench, "run_train_bench", lambda *a, **k: seen.update(k))
    cli.main(["bench", "train", "--device", "cpu", "--methods", "garl"])
    assert seen["num_worlds"] == train_bench.TRAIN_WORLDS_CPU


def test_bench_learn_population_is_the_lone_runs(tmp_path):
    """``bench learn`` trains a method's seeds as one population by default; each seed's
    record matches ``--no-population`` (its lone run) to float32 rounding, and the record
    says how it ran."""
    common = ("learn", "--methods", "garl-no-mc-e", "--seeds", "2", "--world-steps", "48",
              "--learn-worlds", "2", "--eval-episodes", "2", "--device", "cpu", "--set",
              "hidden=8", "--set", "mc_layers=1", "--env", "episode_slots=8")
    _run(*common, "--out", str(tmp_path / "pop.json"))
    _run(*common, "--no-population", "--out", str(tmp_path / "lone.json"))
    pop, lone = (json.loads((tmp_path / f).read_text()) for f in ("pop.json", "lone.json"))
    assert [r["population"] for r in pop["runs"]] == [2, 2]
    assert [r["population"] for r in lone["runs"]] == [1, 1]
    for a, b in zip(pop["runs"], lone["runs"], strict=True):
        assert a["seed"] == b["seed"] and a["iterations"] == b["iterations"] == 3
        assert a["curve"]["efficiency"][0] == b["curve"]["efficiency"][0]
        assert abs(a["final"]["efficiency"] - b["final"]["efficiency"]) < 1e-3


def test_bench_learn_continues_what_a_run_dir_holds(tmp_path):
    """A benchmark rerun with the same ``--run-dir`` (after a kill, or with a larger
    budget) continues the runs it finds there from their checkpoints instead of training
    anew: its records are those of one uninterrupted benchmark, population or not, and a
    finished run is read back as it is."""
    common = ("learn", "--methods", "garl-no-mc-e", "--seeds", "2", "--learn-worlds", "2",
              "--eval-episodes", "2", "--device", "cpu", "--set", "hidden=8", "--set",
              "mc_layers=1", "--env", "episode_slots=8")
    for mode in ((), ("--no-population",)):
        tag = "lone" if mode else "pop"
        cut, whole = tmp_path / f"{tag}-cut", tmp_path / f"{tag}-whole"
        _run(*common, *mode, "--world-steps", "32", "--run-dir", str(cut),
             "--out", str(tmp_path / f"{tag}-cut.json"))
        _run(*common, *mode, "--world-steps", "48", "--run-dir", str(cut),
             "--out", str(tmp_path / f"{tag}-again.json"))
        _run(*common, *mode, "--world-steps", "48", "--run-dir", str(cut),
             "--out", str(tmp_path / f"{tag}-read.json"))
        _run(*common, *mode, "--world-steps", "48", "--run-dir", str(whole),
             "--out", str(tmp_path / f"{tag}-whole.json"))
        again, read, ref = (json.loads((tmp_path / f"{tag}-{f}.json").read_text())["runs"]
                            for f in ("again", "read", "whole"))
        assert [r["continued_from_iteration"] for r in again] == [2, 2]
        assert [r["continued_from_iteration"] for r in read] == [3, 3]
        assert all("continued_from_iteration" not in r for r in ref)
        for a, b, c in zip(again, read, ref, strict=True):
            assert a["seed"] == c["seed"] and a["iterations"] == c["iterations"] == 3
            assert a["curve"]["efficiency"] == b["curve"]["efficiency"] == c["curve"]["efficiency"]
            assert a["final"] == b["final"] == c["final"] and a["best"] == c["best"]
    # Other settings in the same folder train anew.
    _run(*common, "--world-steps", "48", "--run-dir", str(tmp_path / "pop-cut"), "--set",
         "epochs=1", "--out", str(tmp_path / "other.json"))
    other = json.loads((tmp_path / "other.json").read_text())["runs"]
    assert all("continued_from_iteration" not in r for r in other)


def test_bench_learn_continues_a_maddpg_run(tmp_path):
    """MADDPG, which trains run by run and fills its replay size from the device, is found
    again in ``--run-dir`` too: a cut run continues and a finished one is read back (its
    saved configuration holds the filled-in defaults the command line leaves unset)."""
    common = ("learn", "--methods", "maddpg", "--seeds", "1", "--learn-worlds", "2",
              "--eval-episodes", "2", "--device", "cpu", "--set", "hidden=8", "--set",
              "maddpg.warmup_iterations=1", "--env", "episode_slots=8", "--run-dir",
              str(tmp_path / "runs"))
    for steps, tag in (("32", "cut"), ("48", "again"), ("48", "read")):
        _run(*common, "--world-steps", steps, "--out", str(tmp_path / f"{tag}.json"))
    again, read = (json.loads((tmp_path / f"{t}.json").read_text())["runs"][0]
                   for t in ("again", "read"))
    assert (again["continued_from_iteration"], read["continued_from_iteration"]) == (2, 3)
    assert again["curve"]["efficiency"] == read["curve"]["efficiency"]
    assert again["final"] == read["final"]
    assert len(list((tmp_path / "runs").iterdir())) == 1
