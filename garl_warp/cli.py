"""The ``garl-warp`` command line: maps, rollouts, benchmarks, training, evaluation."""

from __future__ import annotations

import argparse
import sys


def _maps(a: argparse.Namespace) -> None:
    from .maps import list_builtin, load_map

    if a.maps_cmd == "list":
        for name in list_builtin():
            s = load_map(name).summary()
            print(f"{name:<12} {s['width_m']:.0f} x {s['height_m']:.0f} m, {s['stops']} stops, "
                  f"{s['buildings']} buildings, {s['sensors']} sensors")
        return
    opts = {}
    if a.stop_spacing is not None:
        opts["stop_spacing"] = a.stop_spacing
    if a.num_sensors is not None:
        opts["num_sensors"] = a.num_sensors
    if a.drop_highways:
        opts["drop_highways"] = tuple(a.drop_highways.split(","))
    if a.connect_gaps is not None:
        opts["connect_gaps"] = a.connect_gaps
    m = load_map(a.source, **opts)
    s = m.summary()
    print(", ".join(f"{k}={v}" for k, v in s.items()) + f", load_s={m.meta['load_seconds']:.2f}")
    if a.maps_cmd == "show":
        from .render import plot_map

        print(f"wrote {plot_map(m, a.output)}")
    elif a.maps_cmd == "build":
        from .maps.export import write_geojson

        print(f"wrote {write_geojson(m, a.output)}")


def _rollout(a: argparse.Namespace) -> None:
    from .env import make_env
    from .policies.heuristics import POLICIES
    from .rollout import metric_summary, metric_table, rollout

    opts = {"semantics": a.semantics}
    if a.num_sensors is not None:
        opts["num_sensors"] = a.num_sensors
    env = make_env(a.map, num_worlds=a.worlds, num_ugvs=a.ugvs, uavs_per_ugv=a.uavs_per_ugv,
                   device=a.device, seed=a.seed, backend=a.backend, **opts)
    policy = POLICIES[a.policy](env)
    out = rollout(env, policy, episodes=a.episodes, record_world=0 if a.render else None)
    print(f"{a.policy} policy on {env.map.name}: {a.worlds} worlds x {a.episodes} episode(s), "
          f"U={a.ugvs}, V'={a.uavs_per_ugv}, semantics={a.semantics}, backend={a.backend}, "
          f"device={a.device}")
    print(metric_table(out["metrics"]))
    print(f"world-steps/s    {out['world_steps_per_s']:.4g}  (including the policy)")
    if a.json:
        from .io import write_json

        write_json(a.json, {"policy": a.policy, "map": env.map.name, "worlds": a.worlds,
                            "episodes": a.episodes, "seed": a.seed, "env": env.describe(),
                            "metrics": metric_summary(out["metrics"]),
                            "world_steps_per_s": out["world_steps_per_s"]})
        print(f"wrote {a.json}")
    if a.render:
        from .render import plot_rollout

        print(f"wrote {plot_rollout(env.map, out, a.render, a.policy)}")


def _bench(a: argparse.Namespace) -> None:
    from .bench.env_bench import DEFAULT_WORLDS, run_env_bench

    worlds = tuple(int(x) for x in a.worlds.split(",")) if a.worlds else DEFAULT_WORLDS
    if a.quick and not a.worlds:
        worlds = (1, 16, 256)
    devices = tuple(a.devices.split(",")) if a.devices else None
    if a.what == "env":
        run_env_bench(a.map, worlds=worlds, devices=devices, quick=a.quick, out=a.out,
                      budget_s=1.0 if a.quick else 5.0)
        print(f"wrote {a.out}")
    elif a.what == "learn":
        from .bench.learn_bench import parse_overrides, run_learn_bench

        if a.seeds < 1 or a.seed_start < 0:
            raise ValueError(f"--seeds must be >= 1 and --seed-start >= 0, got {a.seeds}, "
                             f"{a.seed_start}")
        seeds = tuple(range(a.seed_start, a.seed_start + a.seeds))
        run_learn_bench(tuple(a.methods.split(",")), seeds, int(float(a.world_steps)),
                        a.learn_worlds, a.map, a.device, a.eval_episodes,
                        parse_overrides(a.set), parse_overrides(a.env, env=True), a.out, a.plot)
    elif a.what == "train":
        from .bench.train_bench import run_train_bench

        run_train_bench(map_name=a.map, num_worlds=a.train_worlds, iterations=a.train_iterations,
                        out=a.out)
    else:
        from .bench.suite import run_suite

        run_suite(a, worlds=worlds, devices=devices)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="garl-warp", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)

    mp = sub.add_parser("maps", help="list, draw or convert campus maps")
    msub = mp.add_subparsers(dest="maps_cmd", required=True)
    msub.add_parser("list", help="the built-in campuses")
    for name, helptext in (("show", "draw a map to an image"),
                           ("build", "write a map in the native GeoJSON format")):
        p = msub.add_parser(name, help=helptext)
        p.add_argument("source", help="built-in name, .geojson/.json, .osm, or map folder")
        p.add_argument("-o", "--output", required=True)
        p.add_argument("--stop-spacing", type=float)
        p.add_argument("--num-sensors", type=int)
        p.add_argument("--drop-highways", help="comma-separated OSM highway values to drop")
        p.add_argument("--connect-gaps", type=float,
                       help="join road parts whose nearest nodes are this close (m)")

    rp = sub.add_parser("rollout", help="run a heuristic policy and print the metrics")
    rp.add_argument("--policy", choices=("random", "greedy"), default="greedy")
    rp.add_argument("--map", default="kaist-like")
    rp.add_argument("--worlds", type=int, default=16)
    rp.add_argument("--episodes", type=int, default=1)
    rp.add_argument("--ugvs", type=int, default=4)
    rp.add_argument("--uavs-per-ugv", type=int, default=2)
    rp.add_argument("--device", default="cpu")
    rp.add_argument("--backend", choices=("warp", "torch", "numpy"), default="warp")
    rp.add_argument("--seed", type=int, default=0)
    rp.add_argument("--semantics", choices=("authors", "paper-text"), default="authors",
                    help="world semantics preset (default: the authors' code)")
    rp.add_argument("--num-sensors", type=int, help="sensors wanted on the map")
    rp.add_argument("--json", help="also write the metrics (mean, std, n) to this JSON file")
    rp.add_argument("--render", help="write world 0's trajectories to this image")

    bp = sub.add_parser("bench", help="throughput benchmarks (tables + JSON)")
    bp.add_argument("what", nargs="?", choices=("all", "env", "train", "learn"), default="all",
                    help="all: every part in one run (default); env: env throughput only; "
                         "train: training iterations only; learn: methods x seeds trained "
                         "to a world-step budget and evaluated on held-out episodes")
    bp.add_argument("--quick", action="store_true", help="a < 1 minute run on the CPU")
    bp.add_argument("--map", default="kaist-like")
    bp.add_argument("--worlds", help="comma-separated world counts")
    bp.add_argument("--devices", help="comma-separated devices (default: cpu and cuda if any)")
    bp.add_argument("--out", default="bench.json")
    bp.add_argument("--parts", type=lambda x: x.split(","),
                    help="with 'all': comma-separated subset of backends,scaling,policy,table4,train")
    bp.add_argument("--train-worlds", type=int, default=2048)
    bp.add_argument("--train-iterations", type=int, default=10)
    lg = bp.add_argument_group("learn")
    lg.add_argument("--methods", default="garl,garl-no-mc,garl-no-e,garl-no-mc-e")
    lg.add_argument("--seeds", type=int, default=5, help="runs per method (seeds "
                    "seed-start ... seed-start + N - 1)")
    lg.add_argument("--seed-start", type=int, default=0)
    lg.add_argument("--world-steps", default="2e5", help="world-steps per run (worlds x slots "
                    "x iterations)")
    lg.add_argument("--learn-worlds", type=int, default=16, help="worlds per training run")
    lg.add_argument("--eval-episodes", type=int, default=50)
    lg.add_argument("--device", default="auto", help="training and evaluation device")
    lg.add_argument("--set", action="append", metavar="FIELD=VALUE",
                    help="a TrainConfig field for every run (repeatable), e.g. hidden=32")
    lg.add_argument("--env", action="append", metavar="FIELD=VALUE",
                    help="an EnvConfig field for training and evaluation (repeatable), e.g. "
                         "num_ugvs=8")
    lg.add_argument("--plot", help="write the learning curves to this image")

    tp = sub.add_parser("train", help="train GARL or an ablation with IPPO", add_help=False)
    tp.add_argument("rest", nargs=argparse.REMAINDER)
    ep = sub.add_parser("eval", help="evaluate a checkpoint", add_help=False)
    ep.add_argument("rest", nargs=argparse.REMAINDER)
    return ap


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = build_parser()
    if argv and argv[0] in ("train", "eval"):
        # These parse their own options (tyro / argparse) from the rest of the line.
        a = argparse.Namespace(cmd=argv[0], rest=argv[1:])
    else:
        a = ap.parse_args(argv)
    try:
        if a.cmd == "maps":
            _maps(a)
        elif a.cmd == "rollout":
            _rollout(a)
        elif a.cmd == "bench":
            _bench(a)
        elif a.cmd == "train":
            from .training_cli import train_main

            train_main(a.rest)
        elif a.cmd == "eval":
            from .training_cli import eval_main

            eval_main(a.rest)
    except (ValueError, OSError) as e:
        # One line, no traceback: the message names the file/field and the problem.
        print(f"garl-warp {a.cmd}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"garl-warp {a.cmd}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
