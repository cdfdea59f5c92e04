"""Hand-made micro worlds with outcomes computed by hand, on every backend."""

import json
import warnings

import numpy as np
import pytest
import torch
import warp as wp

from garl_warp.env import make_env
from garl_warp.env.config import DEFAULT_UGV_REWARD_FACTOR, EnvConfig
from garl_warp.maps import MapError, load_map
from garl_warp.maps.export import to_geojson, write_geojson

BACKENDS = ["warp", "torch", "numpy"]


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
    # The authors' reward (our costs off): the outcomes below are worked out on theirs;
    # test_reward_costs_by_hand adds the costs.
    base = dict(num_ugvs=1, uavs_per_ugv=2, data_min=1.2, data_max=1.2, collect_per_slot=0.5,
                sensing_range=30.0, release_slots=3, episode_slots=6, release_cost=0.0,
                uav_energy_cost=0.0)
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
    """The printed text: back after t_rls slots, the UGV paid the raw data (eq. 12)."""
    env = _env(micro, backend, semantics="paper-text")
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
@pytest.mark.parametrize("slots", [2, 3])
def test_reward_costs_by_hand(micro, backend, slots):
    """Our costs on the authors' rewards: f x release_cost in the slot a release is made,
    uav_energy_cost per kJ the battery falls over a slot; a slot that ends recharged costs
    nothing, and so does the episode's last (the world resets with full batteries)."""
    env = _env(micro, backend, episode_slots=slots, release_cost=1.0, uav_energy_cost=2.0)
    assert env.cfg.ugv_reward_factor == 3.0 and env.cfg.ugv_release_cost == 3.0
    env.reset()
    _, rew, *_ = env.step(_act(env, target=_stop_at(micro, 100, 50)))
    assert rew["ugv"][0, 0].item() == 0.0  # driving costs nothing
    _, rew, *_ = env.step(_act(env, release=1, moves=((0.0, 0.2), (0.0, 0.0))))
    # Both cover p0 and take 0.5 GB (xi = 0.5); UAV 0 flew 20 m for 0.2 kJ: both at the
    # clip 10 of the authors' reward, UAV 0 less 2 x 0.2 unless this is the last slot.
    last = slots == 2
    assert rew["uav"][0].tolist() == pytest.approx([10.0 if last else 9.6, 10.0], abs=1e-5)
    # At T the release under way earns clip(3 x 0.5 x 8 Gbit / 0.2 kJ, 0, 10) = 10, less
    # its cost of 3; before T only the cost.
    assert rew["ugv"][0, 0].item() == pytest.approx(7.0 if last else -3.0, abs=1e-5)
    if last:
        return
    # A battery that empties mid-move comes back recharged in the slot: nothing spent.
    env = _env(micro, backend, uav_battery=0.5, release_cost=0.0, uav_energy_cost=2.0)
    env.reset()
    _, rew, *_ = env.step(_act(env, release=1, moves=((1.0, 0.0), (0.0, 0.0))))
    assert env.state["uav_released"][0].tolist() == [0, 1]
    assert rew["ugv"][0, 0].item() == 0.0 and rew["uav"][0].tolist() == [0.0, 0.0]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("semantics", ["authors", "paper-text"])
def test_scripted_episode_metrics_by_hand(micro, backend, semantics):
    """Both betas and both lambdas of one scripted episode, under both presets."""
    env = _env(micro, backend, episode_slots=5, semantics=semantics, ugv_reward_clip=100.0)
    env.reset()
    b = _stop_at(micro, 100, 50)
    env.step(_act(env, target=b))
    env.step(_act(env, release=1))  # both UAVs collect 0.5 each from p0
    _, rew, *_ = env.step(_act(env, moves=((0.5, 0.0), (0.0, 0.0))))  # UAV 0 flies 50 m
    # UAV 0 at (150, 50) is 51 m from p0, beyond the 30 m range: the last 0.2 goes to
    # UAV 1 alone. Flying 0.5 kJ for nothing earns 0; hovering with data earns the clip.
    assert rew["uav"][0].tolist() == pytest.approx([0.0, env.cfg.uav_reward_clip])
    _, rew, *_ = env.step(_act(env))  # paper-text: back now; authors': last flying slot
    rew = {k: v.clone() for k, v in rew.items()}  # the Warp env's outputs are live views
    _, rew5, term, _, info = env.step(_act(env))  # slot 5 = T; authors': the recall slot
    assert bool(term[0])
    if semantics == "authors":
        # Eq. 12 shaped: 3 xi_t (8 Gbit/GB x 1.2 GB) / (0.5 kJ + 1e-5), xi_t = 0.5, no hits.
        assert rew["ugv"][0, 0].item() == 0.0
        assert rew5["ugv"][0, 0].item() == pytest.approx(3 * 0.5 * 9.6 / (0.5 + 1e-5), rel=1e-5)
    else:
        assert rew["ugv"][0, 0].item() == pytest.approx(1.2)  # the raw data
    ep = {k: v[0].item() for k, v in info["episode"].items()}
    # psi = 1 - (0 + 1.2) / 2.4; fractions (1, 0): xi = 1 / (2 * 1); zeta = 2 / 2 flights.
    assert ep["collection_ratio"] == pytest.approx(0.5, abs=1e-6)
    assert ep["fairness"] == pytest.approx(0.5, abs=1e-5)
    assert ep["cooperation"] == pytest.approx(1.0)
    # The authors' beta: 0.5 kJ over N delta_max T eta = 2 x 100 x 5 x 0.01 = 10 kJ;
    # eq. 6: 0.5 kJ over 2 x 10 kJ + 0.5 kJ recharged.
    beta, beta6 = 0.5 / 10.0, 0.5 / (20.0 + 0.5)
    lam, lam6 = 0.25 / (beta + env.cfg.metric_eps), 0.25 / (beta6 + env.cfg.metric_eps)
    assert ep["energy_ratio_eq6"] == pytest.approx(beta6, rel=1e-5)
    assert ep["efficiency_eq6"] == pytest.approx(lam6, rel=1e-4)
    if semantics == "authors":
        assert ep["energy_ratio"] == pytest.approx(beta, rel=1e-5)
        assert ep["efficiency"] == pytest.approx(lam, rel=1e-4) and lam == pytest.approx(5.0, rel=1e-4)
    else:
        assert ep["energy_ratio"] == pytest.approx(beta6, rel=1e-5)
        assert ep["efficiency"] == pytest.approx(lam6, rel=1e-4)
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


def test_same_device_reads_cuda_as_the_current_card(monkeypatch):
    """An action on ``cuda:0`` belongs to an env made on ``cuda`` while card 0 is current
    (on a card the parity tests' actions are such tensors); another card or type does not."""
    from garl_warp.env.base import same_device

    monkeypatch.setattr(torch.cuda, "current_device", lambda: 0)
    d = torch.device
    assert same_device(d("cuda:0"), d("cuda")) and same_device(d("cuda"), d("cuda:0"))
    assert same_device(d("cpu"), d("cpu")) and same_device(d("cuda:1"), d("cuda:1"))
    assert not same_device(d("cuda:1"), d("cuda"))
    assert not same_device(d("cpu"), d("cuda")) and not same_device(d("cuda:0"), d("cpu"))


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


@pytest.mark.parametrize("backend", BACKENDS)
def test_blocked_and_tether_rejected_moves_collect_nothing(micro, backend):
    """Both UAVs start over p0 (10 m away). UAV 0 tries to fly into the building, UAV 1
    60 m out on a 40 m tether: both stay over p0 and collect nothing; only the crash is
    penalised. Hovering there next slot, they collect 0.5 each."""
    env = _env(micro, backend, uav_tether=40.0)
    env.reset()
    env.step(_act(env, target=_stop_at(micro, 100, 50)))
    _, rew, *_ = env.step(_act(env, release=1, moves=((0.6, 0.6), (0.6, 0.0))))
    assert np.allclose(env.state["uav_pos"][0].numpy(), [[100, 50], [100, 50]])
    assert env.state["uav_energy"][0].tolist() == [10.0, 10.0]
    assert env.state["sensor_data"][0, 0].item() == pytest.approx(1.2)
    assert rew["uav"][0].tolist() == pytest.approx([-0.1, 0.0])
    _, rew, *_ = env.step(_act(env))
    assert env.state["sensor_data"][0, 0].item() == pytest.approx(0.2)
    assert rew["uav"][0].tolist() == pytest.approx([10.0, 10.0])  # 3 xi 4 Gbit / 1e-5, clipped


@pytest.mark.parametrize("backend", BACKENDS)
def test_tether_rejects_only_moves_ending_too_far(micro, backend):
    env = _env(micro, backend, uav_tether=120.0)
    env.reset()  # the UGV waits at (200, 50)
    env.step(_act(env, release=1, moves=((1.0, 0.0), (0.0, 0.0))))  # to (300, 50): 100 m
    _, rew, *_ = env.step(_act(env, moves=((1.0, 0.0), (-1.0, 0.0))))  # (400, 50): 200 m
    pos = env.state["uav_pos"][0].numpy()
    assert np.allclose(pos, [[300, 50], [100, 50]])  # UAV 1's move ends 100 m away: allowed
    assert env.state["uav_energy"][0].tolist() == pytest.approx([9.0, 9.0])
    assert rew["uav"][0, 0].item() == 0.0  # rejected without penalty
    off = make_env(micro, num_worlds=1, backend=backend, num_ugvs=1, semantics="paper-text")
    assert off.cfg.uav_tether == 0.0 and env.cfg.semantics == "authors"


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("semantics", ["authors", "paper-text"])
def test_recall_slot_timing(micro, backend, semantics):
    """t_rls = 3 flying slots; the authors' code adds one recall slot in which nothing
    acts, then the UAVs are back and the UGV decides again."""
    env = _env(micro, backend, semantics=semantics, episode_slots=20)
    env.reset()
    acted, out, can_act = [], [], []
    for slot in range(6):
        _, _, _, _, info = env.step(_act(env, release=1 if slot == 0 else 0))
        acted.append(info["uav_acted"][0].tolist())
        out.append(env.state["uav_released"][0].tolist())
        can_act.append(bool(info["ugv_can_act"][0, 0]))
    recall = env.cfg.recall_slots
    assert recall == (1 if semantics == "authors" else 0)
    flying = [[True, True]] * 3
    assert acted[:3 + recall] == flying + [[False, False]] * recall
    assert out[2 + recall] == [0, 0] and out[1 + recall] == [1, 1]
    assert can_act[:3 + recall] == [False] * (2 + recall) + [True]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("slots, zeta", [(4, 0.0), (5, 1.0)])
def test_flights_count_at_recall(micro, backend, slots, zeta):
    """Drive, release over p0 (slots 2-4 fly, 5 is the recall): with T = 4 both flights
    collected but are still out, so none counts; with T = 5 both count, both effective."""
    env = _env(micro, backend, episode_slots=slots)
    env.reset()
    env.step(_act(env, target=_stop_at(micro, 100, 50)))
    for _ in range(slots - 1):
        _, _, term, _, info = env.step(_act(env, release=1))
    assert bool(term[0])
    assert info["episode"]["cooperation"][0].item() == zeta
    assert info["episode"]["collection_ratio"][0].item() == pytest.approx(0.5)


@pytest.mark.parametrize("backend", BACKENDS)
def test_memory_refreshed_along_the_driven_path(micro, backend):
    """Two UGVs with one UAV each at (200, 50). A collects p0 from (100, 50); B, still at
    the start, remembers the optimistic 1.2 GB until it drives to (300, 50): the stops it
    passes are within 250 m of p0, so it learns what p0 held then. A learns at recall."""
    env = make_env(micro, num_worlds=1, backend=backend, num_ugvs=2, uavs_per_ugv=1,
                   data_min=1.2, data_max=1.2, collect_per_slot=0.5, sensing_range=30.0,
                   release_slots=3, episode_slots=20)
    obs = env.reset()
    west, start, east = (_stop_at(micro, x, 50) for x in (100, 200, 300))
    far = _stop_at(micro, 400, 50)  # beyond 250 m of p0: its d-hat never holds p0

    def act(release, target):
        return {"ugv_release": torch.tensor([release]), "ugv_target": torch.tensor([target]),
                "uav_move": torch.zeros(1, 2, 2)}

    assert obs["ugv_memory"][0, :, west].tolist() == pytest.approx([1.2, 1.2])
    assert obs["ugv_memory"][0, :, far].tolist() == [0.0, 0.0]
    env.step(act([0, 0], [west, start]))  # A drives; B's target is its own stop
    env.step(act([1, 0], [west, start]))  # A's UAV takes 0.5
    env.step(act([0, 0], [west, start]))  # and 0.5 more: 0.2 left
    mem = env.state["sensor_memory"][0, :, 0].tolist()
    assert mem == pytest.approx([1.2, 1.2])  # neither has passed a stop since
    obs, *_ = env.step(act([0, 0], [west, east]))  # B drives past p0; A's UAV takes 0.2
    assert env.state["sensor_memory"][0, :, 0].tolist() == pytest.approx([1.2, 0.2])
    assert obs["ugv_memory"][0, 1, west].item() == pytest.approx(0.2)
    env.step(act([0, 0], [west, east]))  # A's recall slot: A learns p0 is empty
    assert env.state["sensor_memory"][0, :, 0].tolist() == pytest.approx([0.0, 0.2], abs=1e-6)


@pytest.mark.parametrize("backend", BACKENDS)
def test_d0_once_per_map_and_seed_unless_redrawn(backend):
    env = make_env("kaist-like", num_worlds=2, seed=3, backend=backend, episode_slots=2)
    env.reset()
    first = env.state["sensor_data0"].clone()
    assert torch.equal(first[0], first[1])
    g = torch.Generator().manual_seed(0)
    for _ in range(2):
        env.step(env.random_action(g))
    assert torch.equal(env.state["sensor_data0"], first)  # the next episode: the same d0
    re = make_env(env.map, num_worlds=2, seed=3, backend=backend, episode_slots=2,
                  data_redraw=True)
    re.reset()
    d0 = re.state["sensor_data0"].clone()
    assert not torch.equal(d0[0], d0[1])
    for _ in range(2):
        re.step(re.random_action(g))
    assert not torch.equal(re.state["sensor_data0"], d0)


def test_ugv_reward_factor_is_map_data(micro, tmp_path):
    """f comes from the map (a built-in's definition, a native file's member), else the
    documented default; a name says nothing; the EnvConfig override wins, silently."""
    assert micro.ugv_reward_factor is None
    assert make_env(micro, backend="numpy").cfg.ugv_reward_factor == DEFAULT_UGV_REWARD_FACTOR == 3.0
    assert load_map("ucla-like").ugv_reward_factor == 0.75
    assert make_env("ucla-like", backend="numpy").cfg.ugv_reward_factor == 0.75
    assert make_env("kaist-like", backend="numpy").cfg.ugv_reward_factor == 3.0
    data = json.loads(json.dumps(to_geojson(micro)))
    assert "ugv_reward_factor" not in data
    named = tmp_path / "ucla_2.geojson"
    named.write_text(json.dumps({**data, "name": "ucla_2"}))
    m = load_map(named)
    assert m.name == "ucla_2" and m.ugv_reward_factor is None
    assert make_env(m, backend="numpy").cfg.ugv_reward_factor == 3.0
    member = tmp_path / "campus.geojson"
    member.write_text(json.dumps({**data, "name": "ucla_2", "ugv_reward_factor": 0.75}))
    m = load_map(member)
    assert m.ugv_reward_factor == 0.75 and make_env(m, backend="numpy").cfg.ugv_reward_factor == 0.75
    back = write_geojson(m, tmp_path / "again.geojson")
    assert json.loads(back.read_text())["ugv_reward_factor"] == 0.75
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = make_env(m, backend="numpy", ugv_reward_factor=1.5, release_cost=2.0)
    assert env.cfg.ugv_reward_factor == 1.5 and env.cfg.ugv_release_cost == 3.0
    member.write_text(json.dumps({**data, "ugv_reward_factor": "high"}))
    with pytest.raises(MapError, match="campus.geojson: 'ugv_reward_factor' must be"):
        load_map(member)
    with pytest.raises(ValueError, match="semantics"):
        make_env(micro, backend="numpy", semantics="paper")


def test_reward_cost_presets_and_checks(micro):
    """Our costs are on by default under the authors' semantics, off under the printed
    text, and refused when negative or not finite (one line naming the field)."""
    assert (EnvConfig().resolved().release_cost, EnvConfig().resolved().uav_energy_cost) == (1.0, 2.0)
    paper = EnvConfig(semantics="paper-text").resolved()
    assert (paper.release_cost, paper.uav_energy_cost) == (0.0, 0.0)
    assert EnvConfig(semantics="paper-text", uav_energy_cost=0.5).resolved().uav_energy_cost == 0.5
    for name, bad in (("release_cost", -1.0), ("uav_energy_cost", float("nan")),
                      ("release_cost", float("inf")), ("uav_energy_cost", "2")):
        with pytest.raises(ValueError, match=f"^EnvConfig.{name} must be a finite number >= 0"):
            make_env(micro, backend="numpy", **{name: bad})
