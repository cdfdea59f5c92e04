"""Hand-made micro worlds with outcomes computed by hand, on both backends."""

import json

import numpy as np
import pytest
import torch
import warp as wp

from garl_warp.env import make_env
from garl_warp.maps import load_map

BACKENDS = ["warp", "numpy"]


@pytest.fixture(scope="module")
def micro(tmp_path_factory):
    """400 x 400 m; a road along y = 50 (stops every 100 m); one building
    [150, 250] x [100, 160]; a sensor at (100, 60) and one at (380, 380)."""
    ring = [[150, 100], [250, 100], [250, 160], [150, 160], [150, 100]]
    feats = [
        {"type": "Feature", "properties": {"kind": "building"},
         "geometry": {"type": "Polygon", "coordinates": [ring]}},
        {"type": "Feature", "properties": {"kind": "road"},
         "geometry": {"type": "LineString", "coordinates": [[0, 50], [400, 50]]}},
        {"type": "Feature", "properties": {"kind": "sensor"},
         "geometry": {"type": "Point", "coordinates": [100, 60]}},
        {"type": "Feature", "properties": {"kind": "sensor"},
         "geometry": {"type": "Point", "coordinates": [380, 380]}},
    ]
    p = tmp_path_factory.mktemp("micro") / "micro.geojson"
    p.write_text(json.dumps({"type": "FeatureCollection", "units": "metres",
                             "bounds": [0, 0, 400, 400], "features": feats}))
    return load_map(p)


def _env(m, backend, **cfg):
    base = dict(num_ugvs=1, uavs_per_ugv=2, data_min=1.2, data_max=1.2, collect_per_slot=0.5,
                sensing_range=30.0, release_slots=3, episode_slots=6)
    base.update(cfg)
    return make_env(m, num_worlds=1, backend=backend, **base)


def _stop_at(m, x, y):
    return int(np.argmin(np.linalg.norm(m.stops.pos - [x, y], axis=1)))


def _act(env, release=0, target=0, moves=((0.0, 0.0), (0.0, 0.0))):
    return {"ugv_release": torch.tensor([[release]]), "ugv_target": torch.tensor([[target]]),
            "uav_move": torch.tensor([list(map(list, moves))], dtype=torch.float32)}


@pytest.mark.parametrize("backend", BACKENDS)
def test_uav_into_wall_stays_put(micro, backend):
    env = _env(micro, backend)
    env.reset()
    assert np.allclose(env.state["ugv_pos"][0, 0].numpy(), [200, 50])  # start nearest centre
    _, rew, *_ = env.step(_act(env, release=1, moves=((0.0, 1.0), (1.0, 0.0))))
    pos = env.state["uav_pos"][0].numpy()
    assert np.allclose(pos[0], [200, 50])  # would cross y = 100 into the building: blocked
    assert np.allclose(pos[1], [300, 50])  # the free move went through
    e = env.state["uav_energy"][0].numpy()
    assert e[0] == pytest.approx(10.0) and e[1] == pytest.approx(9.0)
    assert rew["uav"][0, 0].item() == pytest.approx(-env.cfg.crash_penalty)
    assert rew["uav"][0, 1].item() == pytest.approx(0.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_two_uavs_share_a_sensor_and_return_on_time(micro, backend):
    env = _env(micro, backend)
    env.reset()
    b = _stop_at(micro, 100, 50)
    _, rew, _, _, info = env.step(_act(env, target=b))  # drive 100 m to (100, 50)
    assert env.state["ugv_stop"][0, 0].item() == b and bool(info["ugv_acted"][0, 0])
    _, rew, _, _, info = env.step(_act(env, release=1))  # slot 1: release; both cover p0
    d = env.state["sensor_data"][0].numpy()
    assert d[0] == pytest.approx(0.2)  # min(2 x 0.5, 1.2) taken, 0.5 each
    assert info["uav_acted"][0].tolist() == [True, True]
    assert rew["ugv"][0, 0].item() == 0.0  # paid when the UAVs are back
    # Hovering with data: r+ = clip(xi * 0.5 / (0 + eps), 0, eps3) = eps3.
    assert rew["uav"][0, 0].item() == pytest.approx(env.cfg.uav_reward_clip)
    _, rew, _, _, info = env.step(_act(env))  # slot 2: the last 0.2 split 0.1 each
    assert env.state["sensor_data"][0, 0].item() == pytest.approx(0.0, abs=1e-7)
    assert not bool(info["ugv_can_act"][0, 0])
    _, rew, _, _, info = env.step(_act(env))  # slot 3: t_rls = 3 slots out, back now
    assert env.state["uav_released"][0].tolist() == [0, 0]
    assert rew["ugv"][0, 0].item() == pytest.approx(1.2)  # eq. 12: all it collected
    assert bool(info["ugv_can_act"][0, 0])
    assert env.state["memory"][0, 0, b].item() == pytest.approx(0.0, abs=1e-7)


@pytest.mark.parametrize("backend", BACKENDS)
def test_battery_runs_out_mid_move(micro, backend):
    env = _env(micro, backend, uav_battery=0.5)  # 50 m of flight
    env.reset()
    env.step(_act(env, release=1, moves=((1.0, 0.0), (0.0, 0.0))))
    # Cut at 50 m, the battery empty: back on the UGV at the end of the slot, recharged.
    assert env.state["uav_released"][0].tolist() == [0, 1]
    assert np.allclose(env.state["uav_pos"][0, 0].numpy(), [200, 50])
    assert env.state["uav_energy"][0, 0].item() == pytest.approx(0.5)


@pytest.mark.parametrize("backend", BACKENDS)
def test_scripted_episode_metrics_by_hand(micro, backend):
    env = _env(micro, backend, episode_slots=5)
    env.reset()
    b = _stop_at(micro, 100, 50)
    env.step(_act(env, target=b))
    env.step(_act(env, release=1))  # both UAVs collect 0.5 each from p0
    env.step(_act(env, moves=((0.5, 0.0), (0.0, 0.0))))  # UAV 0 flies 50 m; 0.2 shared
    env.step(_act(env))  # back at the end of this slot
    _, _, term, _, info = env.step(_act(env))  # slot 5 = T: the UGV drives (target = here)
    assert bool(term[0])
    ep = {k: v[0].item() for k, v in info["episode"].items()}
    # psi = 1 - (0 + 1.2) / 2.4; fractions (1, 0): xi = 1 / (2 * 1) ; zeta = 2 / 2 releases;
    # beta = 0.5 kJ / (2 x 10 + 0.5 recharged); lambda = psi xi zeta / beta.
    # UAV 0 at (150, 50) after 50 m: still within 30 m? no (|(150,50)-(100,60)| = 51),
    # so the last 0.2 went to UAV 1 alone, k = 1.
    assert ep["collection_ratio"] == pytest.approx(0.5, abs=1e-6)
    assert ep["fairness"] == pytest.approx(0.5, abs=1e-5)
    assert ep["cooperation"] == pytest.approx(1.0)
    beta = 0.5 / (20.0 + 0.5)
    assert ep["energy_ratio"] == pytest.approx(beta, rel=1e-5)
    assert ep["efficiency"] == pytest.approx(0.25 / (beta + env.cfg.metric_eps), rel=1e-4)
    # The world restarted inside the step: fresh data, t = 0, UAVs on board.
    assert env.state["t"][0].item() == 0
    assert env.state["sensor_data"][0].tolist() == pytest.approx([1.2, 1.2])


def test_zero_copy_views(micro):
    env = _env(micro, "warp")
    obs = env.reset()
    assert obs["ugv_memory"].data_ptr() == env.data.memory.ptr
    assert obs["uav_crop"].data_ptr() == env.data.uav_crop.ptr
    assert env.state["uav_pos"].data_ptr() == env.data.uav_pos.ptr
    _, rew, *_ = env.step(_act(env, release=1))
    assert rew["uav"].data_ptr() == env.data.uav_reward.ptr
    with pytest.raises(TypeError, match="read-only"):
        env.state["uav_pos"] = None


def test_determinism_and_seed_dependence():
    def run(seed):
        env = make_env("kaist-like", num_worlds=4, seed=seed, episode_slots=8)
        env.reset()
        g = torch.Generator().manual_seed(0)
        out = []
        for _ in range(10):
            _, r, *_ = env.step(env.random_action(g))
            out.append(r["uav"].clone())
        return torch.stack(out), env.state["sensor_data0"].clone()

    a, d0a = run(1)
    b, d0b = run(1)
    c, d0c = run(2)
    assert torch.equal(a, b) and torch.equal(d0a, d0b)
    assert not torch.equal(d0a, d0c)
    assert ((d0a >= 1.0) & (d0a <= 1.5)).all()


def test_only_finished_worlds_reset():
    env = make_env("kaist-like", num_worlds=3, episode_slots=5)
    env.reset()
    wp.to_torch(env.data.t)[1] = 2  # world 1 is 2 slots behind the others
    g = torch.Generator().manual_seed(0)
    for _ in range(3):
        _, _, term, *_ = env.step(env.random_action(g))
    assert term.tolist() == [False, True, False]
    t = env.state["t"].tolist()
    assert t == [3, 0, 3]
    assert env.state["episode"].tolist() == [0, 1, 0]
    assert env.state["uav_released"][1].sum().item() == 0


@pytest.mark.parametrize("backend", BACKENDS)
def test_bad_actions_and_config(micro, backend):
    env = _env(micro, backend)
    env.reset()
    a = _act(env)
    a["uav_move"][0, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="uav_move.*non-finite"):
        env.step(a)
    a = _act(env, target=999)
    with pytest.raises(ValueError, match="ugv_target.*999"):
        env.step(a)
    a = _act(env)
    a["uav_move"] = a["uav_move"][:, :1]
    with pytest.raises(ValueError, match="shape"):
        env.step(a)
    with pytest.raises(ValueError, match="lacks"):
        env.step({"ugv_release": a["ugv_release"]})
    for field, value in (("uavs_per_ugv", 0), ("episode_slots", 0), ("sensing_range", -1.0)):
        with pytest.raises(ValueError, match=field):
            _env(micro, backend, **{field: value})
    with pytest.raises(ValueError, match="unknown option"):
        _env(micro, backend, sensing_rnge=5)
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA"):
            make_env(micro, device="cuda", backend=backend)


def test_adapters():
    from pettingzoo.test import parallel_api_test

    import garl_warp

    parallel_api_test(garl_warp.parallel_env("kaist-like", episode_slots=6), num_cycles=20)
    v = garl_warp.vector_env("kaist-like", num_envs=2, episode_slots=3)
    obs, _ = v.reset(seed=5)
    assert v.observation_space.contains(obs)
    for _ in range(3):
        obs, r, term, trunc, info = v.step(v.action_space.sample())
    assert term.all() and r.shape == (2,) and v.observation_space.contains(obs)
    assert set(info["episode"]) >= {"efficiency", "collection_ratio"}


@pytest.mark.parametrize("backend", ["warp", "torch", "numpy"])
def test_world_offset_selects_the_same_worlds(backend):
    whole = make_env("kaist-like", num_worlds=4, seed=9, backend=backend)
    part = make_env(whole.map, num_worlds=2, seed=9, backend=backend, world_offset=2)
    whole.reset()
    part.reset()
    assert torch.equal(whole.state["sensor_data0"][2:], part.state["sensor_data0"])


@pytest.mark.parametrize("backend", ["warp", "torch", "numpy"])
def test_time_left_seen_by_the_deciding_agents(micro, backend):
    env = _env(micro, backend, episode_slots=4)
    obs = env.reset()
    assert obs["time_left"].shape == (1,) and obs["time_left"].dtype == torch.float32
    seen = [obs["time_left"].item()]
    for _ in range(4):
        obs, _, term, _, info = env.step(_act(env))
        seen.append(obs["time_left"].item())
    assert seen == [1.0, 0.75, 0.5, 0.25, 1.0]  # the last step reset the world
    assert bool(term[0]) and info["final_obs"]["time_left"].item() == 0.0
