"""Short subprocess smoke runs of training, resume and evaluation."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

SMALL = ["--num-worlds", "2", "--hidden", "8", "--epochs", "1", "--uav-minibatch-size", "100",
         "--env.episode-slots", "8", "--checkpoint-every", "1", "--seed", "3"]


def _train(run_dir: Path, *extra: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "garl_warp", "train", "--run-dir", str(run_dir), *SMALL, *extra]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return r


def _history(run: Path) -> list[dict]:
    return json.loads((run / "history.json").read_text())


def test_train_resume_and_eval(tmp_path):
    full = tmp_path / "full"
    _train(full, "--iterations", "3")
    (run_full,) = full.iterdir()
    assert (run_full / "config.json").exists() and (run_full / "checkpoint.pt").exists()
    assert any(p.name.startswith("events.out.tfevents") for p in run_full.iterdir())
    h_full = _history(run_full)
    assert [r["iteration"] for r in h_full] == [1, 2, 3]

    part = tmp_path / "part"
    _train(part, "--iterations", "2")
    (run_part,) = part.iterdir()
    _train(part, "--iterations", "3", "--resume", str(run_part))
    h_part = _history(run_part)
    assert [r["iteration"] for r in h_part] == [1, 2, 3]
    for key in ("efficiency", "collection_ratio", "return_uav", "loss_uav_policy"):
        assert h_part[2][key] == h_full[2][key], key  # same seed -> same next iteration

    r = subprocess.run([sys.executable, "-m", "garl_warp", "eval", str(run_full), "--episodes",
                        "2", "--json", str(tmp_path / "e.json"), "--render", str(tmp_path / "t.png")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "greedy_ugv+garl_uav" in r.stdout and (tmp_path / "t.png").stat().st_size > 10_000
    res = json.loads((tmp_path / "e.json").read_text())
    assert res["episodes"] == 2 and set(res["normalised_score"]) == set(res["policies"])
    assert set(res["policies"]) == {"garl", "random", "greedy", "garl_ugv+greedy_uav",
                                    "greedy_ugv+garl_uav"}


def test_train_bad_input_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "garl_warp", "train", "--method", "nope",
                        "--run-dir", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert r.returncode != 0
    r = subprocess.run([sys.executable, "-m", "garl_warp", "eval", str(tmp_path / "none")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode != 0 and "no checkpoint" in r.stderr
    assert r.stderr.strip().count("\n") == 0


def test_rollout_cli(tmp_path):
    r = subprocess.run([sys.executable, "-m", "garl_warp", "rollout", "--policy", "greedy",
                        "--worlds", "2", "--render", str(tmp_path / "g.png")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "world-steps/s" in r.stdout and (tmp_path / "g.png").exists()


def test_one_update_changes_both_policies(tmp_path):
    import torch

    from garl_warp.env.config import EnvConfig
    from garl_warp.training import make_trainer
    from garl_warp.training.config import TrainConfig

    tr = make_trainer(TrainConfig(num_worlds=2, hidden=8, epochs=1, uav_minibatch_size=100,
                                  iterations=1, run_dir=str(tmp_path),
                                  env=EnvConfig(episode_slots=8))).learner
    # networks(): the modules with the learner's current (stacked) parameters loaded.
    before = [p.detach().clone() for net in tr.networks() for p in net.parameters()]
    tr.rollout(0)
    logs = tr.update(0, torch.Generator().manual_seed(0))
    after = [p.detach().clone() for net in tr.networks() for p in net.parameters()]
    n_ugv = len(list(tr.ugv.parameters()))
    assert any(not torch.equal(a, b) for a, b in zip(after[:n_ugv], before[:n_ugv], strict=True))
    assert any(not torch.equal(a, b) for a, b in zip(after[n_ugv:], before[n_ugv:], strict=True))
    assert float(logs["ugv_samples"]) > 0 and float(logs["uav_samples"]) > 0


def test_old_configs_bring_their_reward_costs_into_the_env(tmp_path):
    """A checkpoint saved when the trainer held release_threshold / uav_energy_cost loads
    with them in its env (release_cost, uav_energy_cost): it resumes and evaluates on the
    reward it trained on."""
    from garl_warp.training import run
    from garl_warp.training.checkpoint import load_checkpoint, save_checkpoint
    from garl_warp.training.config import TrainConfig, upgrade_config

    old = {"method": "maddpg", "release_threshold": 0.0, "uav_energy_cost": 0.5,
           "env": {"episode_slots": 8}}
    save_checkpoint(tmp_path, {"iteration": 1, "config": old, "history": []})
    c = load_checkpoint(tmp_path)["config"]
    assert "release_threshold" not in c and "uav_energy_cost" not in c
    assert c["env"] == {"episode_slots": 8, "release_cost": 0.0, "uav_energy_cost": 0.5}
    cfg = run.resume_config(c, TrainConfig(resume=str(tmp_path)), explicit=set())
    assert (cfg.env.release_cost, cfg.env.uav_energy_cost) == (0.0, 0.5)
    # A field the run predates counts as its default: the command line may name that
    # default, and only that.
    from garl_warp.training.config import MADDPGConfig

    same = TrainConfig(resume=str(tmp_path), maddpg=MADDPGConfig(uav_bound="square"))
    assert run.resume_config(c, same, explicit={"maddpg.uav_bound"}).maddpg.uav_bound == "square"
    other = TrainConfig(resume=str(tmp_path), maddpg=MADDPGConfig(uav_bound="disc"))
    with pytest.raises(ValueError, match="uav-bound 'disc' \\(the run has 'square'\\)"):
        run.resume_config(c, other, explicit={"maddpg.uav_bound"})
    # A value the env already holds stays; a config of today passes unchanged.
    both = upgrade_config({**old, "env": {"release_cost": 2.0}})
    assert both["env"] == {"release_cost": 2.0, "uav_energy_cost": 0.5}
    new = {"method": "garl", "env": {"release_cost": 1.0}}
    assert upgrade_config(new) is new


def test_max_minutes_keeps_time_for_the_evaluation():
    from garl_warp.training import run

    # 16 worlds x 100 slots in 2 s of rollout: 1/800 s per world-step (median of the last 5).
    hist = [{"rollout_s": s} for s in (9.0, 2.0, 2.0, 2.0, 1.0, 3.0)]
    reserve = run.eval_reserve_seconds(hist, num_worlds=16, slots=100, episodes=50)
    assert reserve == pytest.approx(5 * 50 * 100 / 800)
    assert run.eval_reserve_seconds(hist, 16, 100, episodes=0) == 0.0
    assert run.eval_reserve_seconds([], 16, 100, episodes=50) == 0.0
    # 14 minutes in all: training stops once what is left no longer holds the evaluation.
    assert not run.out_of_time(14 * 60 - reserve - 1, 14, reserve)
    assert run.out_of_time(14 * 60 - reserve + 1, 14, reserve)
    assert not run.out_of_time(10**6, None, reserve) and not run.out_of_time(10**6, 0.0)


def test_cpu_trainings_share_the_cores(tmp_path, monkeypatch):
    """Each CPU training takes its share of the cores: with another training alive it
    takes half (at least one); a file left by a process that died is dropped; a process
    with OMP_NUM_THREADS set keeps it."""
    import os

    import torch

    from training import run

    monkeypatch.setattr(run, "CPU_SHARE_DIR", tmp_path)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    cores = len(os.sched_getaffinity(0))
    before = torch.get_num_threads()
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    try:
        (tmp_path / str(other.pid)).touch()
        (tmp_path / str(dead.pid)).touch()
        with run.CpuShare("cpu") as share:
            assert run.CpuShare.running() == 2
            assert share.threads == torch.get_num_threads() == max(1, cores // 2)
            assert not (tmp_path / str(dead.pid)).exists()
            other.kill()
            other.wait()
            assert share.apply() == cores  # alone again: every core
        assert not (tmp_path / str(os.getpid())).exists()
        monkeypatch.setenv("OMP_NUM_THREADS", "1")
        with run.CpuShare("cpu") as share:
            assert not share.active and not list(tmp_path.iterdir())
    finally:
        other.kill()
        torch.set_num_threads(before)


def test_free_memory_on_a_card_counts_the_allocators_cache(monkeypatch):
    """On CUDA the memory this process's caching allocator holds without a tensor in it
    (an earlier trainer's, as a benchmark's previous population) counts as free: the check
    once refused 16 x 1,024 worlds on a 141 GB card that one population before had filled."""
    import torch

    from garl_warp.training import run

    gib = 2**30
    monkeypatch.setattr(torch.cuda, "mem_get_info", lambda dev: (80 * gib, 141 * gib))
    monkeypatch.setattr(torch.cuda, "memory_reserved", lambda dev: 50 * gib)
    monkeypatch.setattr(torch.cuda, "memory_allocated", lambda dev: 2 * gib)
    assert run.free_memory("cuda") == 128 * gib
    assert run.free_memory("cpu") != 128 * gib


def test_graph_widths_round_up_to_sixteen_steps_an_octave():
    """``graphs.bucket``: a graphed update's minibatch width, at most 1/16 wider, from a
    few values (one graph each)."""
    from garl_warp.training.graphs import bucket

    assert [bucket(w) for w in (1, 7, 32, 33, 34, 35, 1000, 1024, 1025)] == \
        [1, 7, 32, 34, 34, 36, 1024, 1024, 1088]
    assert all(w <= bucket(w) <= w * 17 / 16 for w in range(1, 20000))
    assert len({bucket(w) for w in range(4097, 8193)}) == 16


def test_draws_of_a_tensor_counter_are_those_of_the_int():
    """The rollout replayed as a CUDA graph passes the slot as a tensor: the same draws."""
    import torch

    from garl_warp.training import sampling as rng

    keys = rng.stream_keys(torch.tensor([0, 7, 123]), 4, 0, rng.ROLLOUT)
    for t in (0, 5, 299):
        assert torch.equal(rng.uniform(keys, torch.tensor(t), rng.UAV_MOVE, (6, 2)),
                           rng.uniform(keys, t, rng.UAV_MOVE, (6, 2)))
    assert not torch.equal(rng.uniform(keys, 1, rng.UAV_MOVE, (6,)),
                           rng.uniform(keys, 2, rng.UAV_MOVE, (6,)))
