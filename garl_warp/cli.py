"""The ``garl-warp`` command line: maps, rollouts, benchmarks, training, evaluation."""

from __future__ import annotations

import argparse
import sys


def announce_map(source: str) -> None:
    """A line before a map file is built (real campuses take up to a minute)."""
    from pathlib import Path

    from .maps.builtin import BUILTIN

    if source not in BUILTIN and Path(source).exists():
        print(f"building the map of {source} (stops, shortest paths) ...", flush=True)


def _positive(name: str, v, allow_zero: bool = False) -> None:
    if v is not None and (v < 0 or (v == 0 and not allow_zero)):
        raise ValueError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {v}")


def _maps(a: argparse.Namespace) -> None:
    from .io import IMAGE_SUFFIXES, check_output_path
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
    if a.maps_cmd == "show":
        check_output_path(a.output, "-o/--output", IMAGE_SUFFIXES)
    else:
        check_output_path(a.output, "-o/--output", (".geojson", ".json"))
    announce_map(a.source)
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
    from .io import IMAGE_SUFFIXES, check_output_path
    from .policies.heuristics import POLICIES
    from .rollout import metric_table, rollout
    from .training.config import check_device

    for name in ("worlds", "episodes", "ugvs", "uavs_per_ugv"):
        v = getattr(a, name)
        if v < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {v}")
    check_device(a.device, "--device")
    if a.render:
        check_output_path(a.render, "--render", IMAGE_SUFFIXES)
    announce_map(a.map)
    env = make_env(a.map, num_worlds=a.worlds, num_ugvs=a.ugvs, uavs_per_ugv=a.uavs_per_ugv,
                   device=a.device, seed=a.seed, backend=a.backend)
    policy = POLICIES[a.policy](env)
    out = rollout(env, policy, episodes=a.episodes, record_world=0 if a.render else None,
                  progress=True)
    print(f"{a.policy} policy on {env.map.name}: {a.worlds} worlds x {a.episodes} episode(s), "
          f"U={a.ugvs}, V'={a.uavs_per_ugv}, backend={a.backend}, device={a.device}")
    print(metric_table(out["metrics"]))
    print(f"world-steps/s    {out['world_steps_per_s']:.4g}  (including the policy)")
    if a.render:
        from .render import plot_rollout

        print(f"wrote {plot_rollout(env.map, out, a.render, a.policy)}")


def _int_list(flag: str, text: str) -> tuple[int, ...]:
    try:
        out = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"{flag} must be comma-separated integers, got {text!r}") from None
    if any(v < 1 for v in out):
        raise ValueError(f"{flag} must be integers >= 1, got {text!r}")
    return out


def _bench(a: argparse.Namespace) -> None:
    from .bench.env_bench import DEFAULT_WORLDS, run_env_bench
    from .bench.suite import PARTS
    from .io import check_output_path
    from .training.config import check_device

    worlds = _int_list("--worlds", a.worlds) if a.worlds else DEFAULT_WORLDS
    if a.quick and not a.worlds:
        worlds = (1, 16, 256)
    devices = tuple(a.devices.split(",")) if a.devices else None
    for d in devices or ():
        check_device(d, "--devices entry")
    if a.parts is not None:
        if a.what != "all":
            raise ValueError(f"--parts picks parts of 'bench all', not of 'bench {a.what}'")
        bad = [p for p in a.parts if p not in PARTS]
        if bad or not a.parts:
            raise ValueError(f"--parts {','.join(a.parts)!r}: unknown part(s) {bad}; choose from "
                             f"{','.join(PARTS)}")
    for name in ("train_worlds", "train_iterations"):
        if getattr(a, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(a, name)}")
    check_output_path(a.out, "--out", (".json",))
    if a.what == "soak":
        from .bench.soak import run_soak

        run_soak(map_name=a.map, backend=a.backend, device=(devices or ("cpu",))[0],
                 world_steps=a.world_steps, num_worlds=a.soak_worlds, seed=a.seed, out=a.out)
    elif a.what == "env":
        run_env_bench(a.map, worlds=worlds, devices=devices, quick=a.quick, out=a.out,
                      backends=("warp", "torch", "numpy"), budget_s=1.0 if a.quick else 5.0)
        print(f"wrote {a.out}")
    elif a.what == "train":
        from .bench.train_bench import run_train_bench

        run_train_bench(map_name=a.map, num_worlds=a.train_worlds, iterations=a.train_iterations,
                        out=a.out)
    else:
        from .bench.suite import run_suite

        run_suite(a, worlds=worlds, devices=devices)


def build_parser() -> argparse.ArgumentParser:
    fmt = argparse.ArgumentDefaultsHelpFormatter
    ap = argparse.ArgumentParser(prog="garl-warp", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)

    mp = sub.add_parser("maps", help="list, draw or convert campus maps")
    msub = mp.add_subparsers(dest="maps_cmd", required=True)
    msub.add_parser("list", help="the built-in campuses")
    for name, helptext, out in (("show", "draw a map to an image", ".png, .pdf, .svg or .jpg"),
                                ("build", "write a map in the native GeoJSON format",
                                 ".geojson or .json")):
        p = msub.add_parser(name, help=helptext, description=helptext, formatter_class=fmt)
        p.add_argument("source", help="built-in name, .geojson/.json, .osm, or map folder")
        p.add_argument("-o", "--output", required=True, help=f"file to write ({out})")
        p.add_argument("--stop-spacing", type=float,
                       help="longest road distance between stops, metres (map default: 100)")
        p.add_argument("--num-sensors", type=int,
                       help="sensors wanted; missing ones are placed on building outlines "
                            "(default: the source's own)")
        p.add_argument("--drop-highways", help="comma-separated OSM highway values to drop")
        p.add_argument("--connect-gaps", type=float,
                       help="join road parts whose nearest nodes are this close, metres "
                            "(default: 0, never)")

    rp = sub.add_parser("rollout", help="run a heuristic policy and print the metrics",
                        description="run a heuristic policy for whole episodes and print the "
                                    "metrics (mean ± std over worlds)", formatter_class=fmt)
    rp.add_argument("--policy", choices=("random", "greedy"), default="greedy",
                    help="heuristic policy")
    rp.add_argument("--map", default="kaist-like", help="built-in name, map file or folder")
    rp.add_argument("--worlds", type=int, default=16, help="worlds stepped together")
    rp.add_argument("--episodes", type=int, default=1, help="episodes per world (T slots each)")
    rp.add_argument("--ugvs", type=int, default=4, help="U, UGVs per world")
    rp.add_argument("--uavs-per-ugv", type=int, default=2, help="V', UAVs each UGV carries")
    rp.add_argument("--device", default="cpu", help="cpu | cuda | cuda:N")
    rp.add_argument("--backend", choices=("warp", "torch", "numpy"), default="warp",
                    help="env implementation")
    rp.add_argument("--seed", type=int, default=0, help="run seed (the d0 draws)")
    rp.add_argument("--render", help="write world 0's trajectories to this image "
                                     "(.png, .pdf, .svg, .jpg)")

    bp = sub.add_parser("bench", help="benchmarks (tables + JSON)", formatter_class=fmt,
                        description="throughput benchmarks and the soak test; each prints a "
                                    "table and writes JSON to --out")
    bp.add_argument("what", nargs="?", choices=("all", "env", "train", "soak"), default="all",
                    help="all: every throughput part in one run; env: env throughput only; "
                         "train: training iterations only; soak: a long random-action run "
                         "checking NaN/inf, metric invariants and memory drift")
    bp.add_argument("--quick", action="store_true", help="a < 1 minute run on the CPU")
    bp.add_argument("--map", default="kaist-like", help="built-in name, map file or folder")
    bp.add_argument("--worlds", help="comma-separated world counts (default: 1,16,256,4096,16384; "
                                     "1,16,256 with --quick)")
    bp.add_argument("--devices", help="comma-separated devices (default: cpu and cuda if any)")
    bp.add_argument("--out", default="bench.json", help="JSON file to write")
    bp.add_argument("--parts", type=lambda x: [p for p in x.split(",") if p],
                    help="with 'all': comma-separated subset of backends,scaling,policy,table4,"
                         "train (default: all of them)")
    bp.add_argument("--train-worlds", type=int, default=2048,
                    help="worlds of the training part on CUDA (16 on the CPU)")
    bp.add_argument("--train-iterations", type=int, default=10,
                    help="iterations of the training part")
    bp.add_argument("--world-steps", type=float, default=1e7,
                    help="soak: world-steps to run (worlds x slots)")
    bp.add_argument("--soak-worlds", type=int, default=256, help="soak: worlds stepped together")
    bp.add_argument("--backend", choices=("warp", "torch", "numpy"), default="warp",
                    help="soak: env implementation")
    bp.add_argument("--seed", type=int, default=0, help="soak: env and action seed")

    tp = sub.add_parser("train", help="train GARL or an ablation with IPPO", add_help=False)
    tp.add_argument("rest", nargs=argparse.REMAINDER)
    ep = sub.add_parser("eval", help="evaluate a checkpoint", add_help=False)
    ep.add_argument("rest", nargs=argparse.REMAINDER)
    return ap


def torch_oom() -> type[BaseException]:
    """torch's out-of-memory error when torch is loaded (MemoryError otherwise)."""
    torch = sys.modules.get("torch")
    return getattr(torch, "OutOfMemoryError", MemoryError) if torch else MemoryError


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> str:
    return f"garl-warp: warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    import warnings

    argv = sys.argv[1:] if argv is None else argv
    warnings.formatwarning = _one_line_warning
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

            return train_main(a.rest)
        elif a.cmd == "eval":
            from .training_cli import eval_main

            eval_main(a.rest)
    except (ValueError, OSError) as e:
        # One line, no traceback: the message names the file/field and the problem.
        print(f"garl-warp {a.cmd}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except (MemoryError, torch_oom()) as e:
        print(f"garl-warp {a.cmd}: error: out of memory ({type(e).__name__}); use fewer worlds "
              "or a smaller map", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"garl-warp {a.cmd}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
