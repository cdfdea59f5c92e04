"""torch.distributed on the CPU (gloo, 2 processes): ranks stay in sync, and averaging
their gradients equals one process's update on the whole batch."""

import json
import os
import socket
import subprocess
import sys

import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from garl_warp.training import distributed as ddp


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _worker(rank: int, port: int, x: torch.Tensor, y: torch.Tensor, out: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    dist.init_process_group("gloo", rank=rank, world_size=2)
    torch.manual_seed(0)
    model = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(model.parameters(), lr=0.1)
    half = x.shape[0] // 2
    xs, ys = x[rank * half:(rank + 1) * half], y[rank * half:(rank + 1) * half]
    loss = ((model(xs) - ys) ** 2).mean()
    loss.backward()
    ddp.average_gradients(list(model.parameters()))
    opt.step()
    torch.save({k: v.clone() for k, v in model.state_dict().items()}, f"{out}.{rank}")
    dist.destroy_process_group()


def test_average_gradients_equals_single_process(tmp_path):
    torch.manual_seed(1)
    x, y = torch.randn(8, 3), torch.randn(8, 2)
    out = str(tmp_path / "params")
    mp.spawn(_worker, args=(_free_port(), x, y, out), nprocs=2, join=True)
    torch.manual_seed(0)
    model = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(model.parameters(), lr=0.1)
    ((model(x) - y) ** 2).mean().backward()
    opt.step()
    r0, r1 = torch.load(f"{out}.0"), torch.load(f"{out}.1")
    for k, v in model.state_dict().items():
        assert torch.equal(r0[k], r1[k]), k  # the ranks hold identical parameters
        torch.testing.assert_close(r0[k], v, atol=1e-6, rtol=1e-6)  # = the whole batch


def test_torchrun_train_two_ranks_in_sync(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2",
           "--master-port", str(_free_port()), "-m", "garl_warp", "train",
           "--run-dir", str(tmp_path), "--num-worlds", "2", "--hidden", "8", "--epochs", "1",
           "--uav-minibatch-size", "100", "--env.episode-slots", "8", "--iterations", "2",
           "--checkpoint-every", "1"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    (run,) = tmp_path.iterdir()  # only rank 0 wrote a run folder
    hist = json.loads((run / "history.json").read_text())
    assert [h["world_size"] for h in hist] == [2, 2]
    assert all(h["param_spread"] == 0.0 for h in hist)
    assert json.loads((run / "config.json").read_text())["world_size"] == 2
    # --resume continues a multi-rank run from rank 0's checkpoint.
    cmd2 = cmd[:cmd.index("--iterations")] + ["--iterations", "3", "--resume", str(run)]
    cmd2[cmd2.index("--master-port") + 1] = str(_free_port())
    r = subprocess.run(cmd2, capture_output=True, text=True, timeout=900, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    hist = json.loads((run / "history.json").read_text())
    assert [h["iteration"] for h in hist] == [1, 2, 3]
