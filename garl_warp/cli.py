"""The ``garl-warp`` command line: maps, rollouts, benchmarks, training, evaluation."""

from __future__ import annotations

import argparse
import signal
import sys

from .console import announce_map

_MAP_COLUMNS = (
    ("map", "name", "{}"), ("extent m", None, ""), ("stops", "stops", "{}"), ("edges", "edges", "{}"),
    ("edge median m", "edge_median_m", "{:.1f}"), ("p10 m", "edge_p10_m", "{:.1f}"),
    ("p90 m", "edge_p90_m", "{:.1f}"), ("road km", "road_km", "{:.2f}"),
    ("buildings", "buildings", "{}"), ("sensors", "sensors", "{}"),
)


def _cell(s: dict, key: str | None, fmt: str) -> str:
    if key is None:
        return f"{s['width_m']:.0f} x {s['height_m']:.0f}"
    v = s.get(key)
    # A row of published figures may lack a column or give a range as text.
    return "-" if v is None else v if isinstance(v, str) else fmt.format(v)


def map_table(summaries: list[dict]) -> str:
    """The stop-graph statistics of maps (``Map.summary()`` dicts), one row per map; edge
    lengths are road metres between neighbouring stops."""
    rows = [[title for title, _, _ in _MAP_COLUMNS]]
    for s in summaries:
        rows.append([_cell(s, key, fmt) for _, key, fmt in _MAP_COLUMNS])
    widths = [max(len(r[i]) for r in rows) for i in range(len(_MAP_COLUMNS))]
    return "\n".join("  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(r, widths, strict=True)))
                     for r in rows)


def _positive(name: str, v, allow_zero: bool = False) -> None:
    if v is not None and (v < 0 or (v == 0 and not allow_zero)):
        raise ValueError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {v}")


def _maps(a: argparse.Namespace) -> None:
    from .io import IMAGE_SUFFIXES, check_output_path
    from .maps import list_builtin, load_map

    if a.maps_cmd == "list":
        from .maps.real import REAL

        print(map_table([load_map(name).summary() for name in list_builtin()]))
        for name, campus in REAL.items():
            where = "present" if campus.path.exists() else "absent"
            print(f"real campus {name}: built from {campus.path} ({where}); garl-warp maps show "
                  f"{name} -o {name}.png prints its statistics beside the authors'")
        return
    opts = {}
    if a.stop_spacing is not None:
        _positive("--stop-spacing", a.stop_spacing)
        opts["stop_spacing"] = a.stop_spacing
    if a.num_sensors is not None:
        opts["num_sensors"] = a.num_sensors
    if a.drop_highways:
        opts["drop_highways"] = tuple(a.drop_highways.split(","))
    if a.connect_gaps is not None:
        _positive("--connect-gaps", a.connect_gaps, allow_zero=True)
        opts["connect_gaps"] = a.connect_gaps
    for name in ("campus_only", "join_edge_cuts", "drop_dead_ends"):
        if getattr(a, name):
            opts[name] = True
    if a.road_km is not None:
        opts["road_km"] = a.road_km
    if a.map_seed is not None:
        if a.source not in list_builtin():
            raise ValueError(f"--map-seed {a.map_seed}: only a built-in campus has layouts "
                             f"({', '.join(list_builtin())}), not {a.source!r}")
        _positive("--map-seed", a.map_seed, allow_zero=True)
        opts["seed"] = a.map_seed
    if a.maps_cmd == "show":
        check_output_path(a.output, "-o/--output", IMAGE_SUFFIXES)
    else:
        check_output_path(a.output, "-o/--output", (".geojson", ".json"))
    announce_map(a.source)
    m = load_map(a.source, **opts)
    s = m.summary()
    authors = m.meta.get("authors")
    # A real campus is shown beside the authors' world it rebuilds.
    print(map_table([s, authors] if authors else [s]))
    start = m.stops.pos[m.start_stop]
    line = f"start stop {m.start_stop} at ({start[0]:.0f}, {start[1]:.0f})"
    if authors and authors.get("start"):
        line += f"; the authors' start ({authors['start'][0]:.0f}, {authors['start'][1]:.0f})"
    print(line)
    kinds = ", ".join(f"{label} {s[k]}" for k, label in (
        ("buildings", "buildings"), ("mountains", "mountains"), ("lakes", "lakes"),
        ("boundarys", "boundary bands")))
    print(f"obstacles {s['obstacles']} ({kinds}); loaded in {m.meta['load_seconds']:.2f} s")
    from .env.config import EnvConfig

    r = m.sensor_reach(EnvConfig().sensing_range)
    print(f"sensors to their nearest stop (straight line): mean {r['mean_m']:.0f} m, 90th "
          f"percentile {r['p90_m']:.0f} m; {100 * r['within']:.0f} % within the sensing range "
          f"({r['radius_m']:.0f} m), {100 * r['beyond_twice']:.0f} % beyond twice it")
    if a.maps_cmd == "show":
        from .render import plot_map

        print(f"wrote {plot_map(m, a.output)}")
    elif a.maps_cmd == "build":
        from .maps.export import write_geojson

        print(f"wrote {write_geojson(m, a.output)}")


def _rollout(a: argparse.Namespace) -> None:
    from .console import check_maps
    from .env import make_env
    from .io import IMAGE_SUFFIXES, check_output_path
    from .policies.heuristics import POLICIES
    from .rollout import metric_summary, metric_table, rollout
    from .training.config import check_device

    for name in ("worlds", "episodes", "ugvs", "uavs_per_ugv"):
        v = getattr(a, name)
        if v < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {v}")
    check_device(a.device, "--device")
    if a.render:
        check_output_path(a.render, "--render", IMAGE_SUFFIXES)
    if a.json:
        check_output_path(a.json, "--json", (".json",))
    check_maps([a.map], "--map")
    announce_map(a.map)
    opts = {"semantics": a.semantics}
    if a.num_sensors is not None:
        opts["num_sensors"] = a.num_sensors
    env = make_env(a.map, num_worlds=a.worlds, num_ugvs=a.ugvs, uavs_per_ugv=a.uavs_per_ugv,
                   device=a.device, seed=a.seed, backend=a.backend, **opts)
    policy = POLICIES[a.policy](env)
    out = rollout(env, policy, episodes=a.episodes, record_world=0 if a.render else None,
                  progress=True)
    print(f"{a.policy} policy on {env.map.name}: {a.worlds} world{'s' if a.worlds != 1 else ''} "
          f"x {a.episodes} episode{'s' if a.episodes != 1 else ''}, "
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


def _int_list(flag: str, text: str) -> tuple[int, ...]:
    try:
        out = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"{flag} must be comma-separated integers, got {text!r}") from None
    if any(v < 1 for v in out):
        raise ValueError(f"{flag} must be integers >= 1, got {text!r}")
    return out


def _float_list(flag: str, text: str | None, default: tuple[float, ...]) -> tuple[float, ...]:
    if text is None:
        return default
    try:
        out = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"{flag} must be comma-separated numbers, got {text!r}") from None
    if not out or any(not (v > 0 and v < float("inf")) for v in out):
        raise ValueError(f"{flag} must be finite numbers > 0, got {text!r}")
    return out


def _bench(a: argparse.Namespace) -> None:
    from .bench.env_bench import DEFAULT_WORLDS, QUICK_WORLDS, run_env_bench
    from .bench.suite import PARTS
    from .bench.train_bench import TRAIN_ITERATIONS, TRAIN_WORLDS, TRAIN_WORLDS_CPU
    from .console import check_maps, check_methods
    from .io import check_output_path, check_run_dir
    from .training.config import check_device

    worlds = _int_list("--worlds", a.worlds) if a.worlds else DEFAULT_WORLDS
    if a.quick and not a.worlds:
        worlds = QUICK_WORLDS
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
    if a.what == "flops":
        from .bench.flops import FLOPS_ITERATIONS, FLOPS_WORLDS

        a.train_worlds = FLOPS_WORLDS if a.train_worlds is None else a.train_worlds
        a.train_iterations = FLOPS_ITERATIONS if a.train_iterations is None else a.train_iterations
    a.train_iterations = TRAIN_ITERATIONS if a.train_iterations is None else a.train_iterations
    if a.train_worlds is None:
        # CUDA's default where training runs on a card, else the CPU's (16: 2048 worlds of
        # training take minutes per iteration on a CPU).
        import torch

        cuda = torch.cuda.is_available() and a.device != "cpu"
        a.train_worlds = TRAIN_WORLDS if cuda else TRAIN_WORLDS_CPU
    for name in ("train_worlds", "train_iterations"):
        if getattr(a, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(a, name)}")
    check_output_path(a.out, "--out", (".json",))
    check_maps([a.map], "--map")
    if a.transfer_maps:
        check_maps([x for x in a.transfer_maps.split(",") if x], "--transfer-maps")
    if a.seeds is None:
        from .bench.learn_bench import LEARN_SEEDS
        from .bench.tune import TUNE_SEEDS

        a.seeds = TUNE_SEEDS if a.what == "tune" else LEARN_SEEDS
    if a.what in ("learn", "train", "tune", "flops"):
        # Before any work: learn evaluates random and greedy for minutes first.
        check_methods(tuple(x for x in a.methods.split(",") if x), "--methods")
    _positive("--world-steps", a.world_steps)
    if a.what == "soak":
        from .bench.soak import SOAK_WORLD_STEPS, run_soak

        _positive("--soak-worlds", a.soak_worlds)
        run_soak(map_name=a.map, backend=a.backend, device=(devices or ("cpu",))[0],
                 world_steps=a.world_steps or SOAK_WORLD_STEPS, num_worlds=a.soak_worlds,
                 seed=a.seed, out=a.out)
    elif a.what == "env":
        run_env_bench(a.map, worlds=worlds, devices=devices, quick=a.quick, out=a.out,
                      backends=("warp", "torch", "numpy"), budget_s=1.0 if a.quick else 5.0)
        print(f"wrote {a.out}")
    elif a.what == "learn":
        from .bench.learn_bench import LEARN_WORLD_STEPS, parse_overrides, run_learn_bench

        if a.seeds < 1 or a.seed_start < 0:
            raise ValueError(f"--seeds must be >= 1 and --seed-start >= 0, got {a.seeds}, "
                             f"{a.seed_start}")
        seeds = tuple(range(a.seed_start, a.seed_start + a.seeds))
        methods = tuple(a.methods.split(","))
        if a.run_dir:
            check_run_dir(a.run_dir)
        if a.jobs > 1:
            from .bench.learn_bench import run_parallel

            parse_overrides(a.set), parse_overrides(a.env, env=True)  # fail before starting
            shared = ["--map", a.map, "--world-steps", str(int(a.world_steps or LEARN_WORLD_STEPS)),
                      "--learn-worlds", str(a.learn_worlds), "--device", a.device,
                      "--eval-episodes", str(a.eval_episodes)]
            shared += [f"--set={x}" for x in a.set or ()] + [f"--env={x}" for x in a.env or ()]
            shared += ["--transfer-maps", a.transfer_maps] if a.transfer_maps else []
            shared += ["--run-dir", a.run_dir] if a.run_dir else []
            run_parallel(methods, seeds, a.jobs, shared, a.out, a.plot, a.population, a.tuned)
            return
        run_learn_bench(methods, seeds, int(a.world_steps or LEARN_WORLD_STEPS),
                        a.learn_worlds, a.map, a.device, a.eval_episodes,
                        parse_overrides(a.set), parse_overrides(a.env, env=True), a.out, a.plot,
                        run_dir=a.run_dir, population=a.population, tuned=a.tuned,
                        transfer_maps=tuple(x for x in (a.transfer_maps or "").split(",") if x))
    elif a.what == "tune":
        from .bench.learn_bench import LEARN_WORLD_STEPS, parse_overrides
        from .bench.tune import TUNE_ENT, TUNE_LR, TUNE_NOISE, run_tune

        if a.seeds < 1 or a.seed_start < 0:
            raise ValueError(f"--seeds must be >= 1 and --seed-start >= 0, got {a.seeds}, "
                             f"{a.seed_start}")
        if a.run_dir:
            check_run_dir(a.run_dir)
        run_tune(tuple(a.methods.split(",")), tuple(range(a.seed_start, a.seed_start + a.seeds)),
                 _float_list("--lr", a.lr, TUNE_LR), _float_list("--ent", a.ent, TUNE_ENT),
                 _float_list("--noise", a.noise, TUNE_NOISE),
                 int(a.world_steps or LEARN_WORLD_STEPS), a.learn_worlds, a.map, a.device,
                 a.eval_episodes, parse_overrides(a.set), parse_overrides(a.env, env=True),
                 a.out, a.population, a.run_dir)
    elif a.what == "flops":
        from .bench.flops import run_flops_bench
        from .bench.learn_bench import parse_overrides

        run_flops_bench(tuple(a.methods.split(",")), a.map, a.train_worlds,
                        a.train_iterations,
                        out=a.out, env_overrides=parse_overrides(a.env, env=True),
                        **parse_overrides(a.set))
        print(f"wrote {a.out}")
    elif a.what == "train":
        from .bench.learn_bench import parse_overrides
        from .bench.train_bench import run_train_bench

        if a.populations:
            from .bench.train_bench import run_population_bench

            run_population_bench(a.methods.split(",")[0], a.map, a.train_worlds,
                                 a.train_iterations,
                                 tuple(int(x) for x in a.populations.split(",")), a.device,
                                 a.out, **parse_overrides(a.set))
            return
        run_train_bench(tuple(a.methods.split(",")), map_name=a.map, num_worlds=a.train_worlds,
                        iterations=a.train_iterations, device=a.device, out=a.out,
                        **parse_overrides(a.set))
    else:
        from .bench.suite import run_suite

        run_suite(a, worlds=worlds, devices=devices)


def _methods(a: argparse.Namespace) -> None:
    from .models.registry import get_method, method_names

    for name in method_names():
        m = get_method(name)
        tuned = (", ".join(f"{k}={_value(v)}" for k, v in m.tuned.items()) + f" ({m.tuned_by})"
                 if m.tuned else "none (no sweep yet: the defaults)")
        print(f"{name:<13} {m.kind:<8} replaces: {m.replaces}\n{'':<22} {m.description}\n"
              f"{'':<22} source: {m.source}\n{'':<22} tuned: {tuned}")


def _value(v) -> str:
    """A setting's value as --set takes it: floats in ``%g`` (0.001, 3e-05), flags as
    true/false, the rest as is (MADDPG's tuned fields hold names, e.g. uav_bound=disc)."""
    return f"{v:g}" if isinstance(v, float) else str(v).lower() if isinstance(v, bool) else str(v)


def _floats(xs: tuple[float, ...]) -> str:
    return ",".join(f"{x:g}" for x in xs)


def _counts(xs: tuple[int, ...]) -> str:
    return ",".join(map(str, xs))


def _sci(x: float) -> str:
    """1e7 for 10,000,000: how the help texts write world-step counts."""
    return f"{x:.0e}".replace("e+0", "e").replace("e+", "e")


def build_parser() -> argparse.ArgumentParser:
    # The defaults shown here are the functions' own, read from where they are defined.
    from .bench.env_bench import DEFAULT_WORLDS, QUICK_WORLDS
    from .bench.flops import FLOPS_ITERATIONS
    from .bench.learn_bench import LEARN_SEEDS, LEARN_WORLD_STEPS, LEARN_WORLDS
    from .bench.soak import SOAK_WORLD_STEPS, SOAK_WORLDS
    from .bench.train_bench import TRAIN_ITERATIONS, TRAIN_WORLDS, TRAIN_WORLDS_CPU
    from .bench.tune import TUNE_ENT, TUNE_LR, TUNE_NOISE, TUNE_SEEDS
    from .console import DefaultsFormatter, OneLineParser
    from .env import BACKENDS, EnvConfig
    from .env.config import SEMANTICS
    from .experiments.plan import EXPERIMENTS, PRESETS
    from .maps.model import MapOptions
    from .models import METHODS
    from .training.evaluation import EVAL_EPISODES

    fmt = DefaultsFormatter
    # Subcommand parsers are of the same class (one-line usage errors).
    ap = OneLineParser(prog="garl-warp", description=__doc__)
    ap.add_argument("--verbose", action="store_true",
                    help="show Warp's start-up banner, CUDA-driver notice and kernel-module "
                         "load lines (given anywhere on the line, for every command)")
    sub = ap.add_subparsers(dest="cmd", required=True)

    mp = sub.add_parser("maps", help="list, draw or convert campus maps")
    msub = mp.add_subparsers(dest="maps_cmd", required=True)
    msub.add_parser("list", help="the built-in campuses")
    for name, helptext, out in (("show", "draw a map to an image", ".png, .pdf, .svg or .jpg"),
                                ("build", "write a map in the native GeoJSON format",
                                 ".geojson or .json")):
        p = msub.add_parser(name, help=helptext, description=helptext, formatter_class=fmt)
        p.add_argument("source", help="map name (built-in, or the real campus kaist), "
                                      ".geojson/.json, .osm, or map folder")
        p.add_argument("-o", "--output", required=True, help=f"file to write ({out})")
        p.add_argument("--stop-spacing", type=float,
                       help="longest road distance between stops, metres (map default: "
                            f"{MapOptions.stop_spacing:g})")
        p.add_argument("--num-sensors", type=int,
                       help="sensors wanted; missing ones are placed on building outlines "
                            "(default: the source's own)")
        p.add_argument("--drop-highways", help="comma-separated OSM highway values to drop")
        p.add_argument("--connect-gaps", type=float,
                       help="join road parts whose nearest nodes are this close, metres "
                            "(default: 0, never)")
        p.add_argument("--campus-only", action="store_true",
                       help="keep only the roads inside the boundary obstacles' outline")
        p.add_argument("--join-edge-cuts", action="store_true",
                       help="join where a road leaves the workzone and its net comes back on "
                            "the same side, along the edge")
        p.add_argument("--drop-dead-ends", action="store_true",
                       help="drop dead-end roads until every road lies on a loop")
        p.add_argument("--road-km", type=float,
                       help="thin the road net to at most this many km (default: keep all; "
                            "the real campus kaist: 9)")
        p.add_argument("--map-seed", type=int,
                       help="layout of a built-in campus (default: 0, its usual one; "
                            "training with map_seeds=N meets layouts 0..N-1)")

    rp = sub.add_parser("rollout", help="run a heuristic policy and print the metrics",
                        description="run a heuristic policy for whole episodes and print the "
                                    "metrics (mean ± std over worlds)", formatter_class=fmt)
    rp.add_argument("--policy", choices=("random", "greedy"), default="greedy",
                    help="heuristic policy")
    rp.add_argument("--map", default="kaist-like", help="built-in name, map file or folder")
    rp.add_argument("--worlds", type=int, default=16, help="worlds stepped together")
    rp.add_argument("--episodes", type=int, default=1, help="episodes per world (T slots each)")
    rp.add_argument("--ugvs", type=int, default=EnvConfig.num_ugvs, help="U, UGVs per world")
    rp.add_argument("--uavs-per-ugv", type=int, default=EnvConfig.uavs_per_ugv,
                    help="V', UAVs each UGV carries")
    rp.add_argument("--device", default="cpu", help="cpu | cuda | cuda:N")
    rp.add_argument("--backend", choices=BACKENDS, default="warp", help="env implementation")
    rp.add_argument("--seed", type=int, default=0, help="run seed (the d0 draws)")
    rp.add_argument("--semantics", choices=SEMANTICS, default=EnvConfig.semantics,
                    help="world semantics preset: the authors' code or the printed equations")
    rp.add_argument("--num-sensors", type=int, help="sensors wanted on the map (default: the map's)")
    rp.add_argument("--json", help="also write the metrics (mean, std, n) to this JSON file")
    rp.add_argument("--render", help="write world 0's trajectories to this image "
                                     "(.png, .pdf, .svg, .jpg)")

    bp = sub.add_parser("bench", help="benchmarks (tables + JSON)", formatter_class=fmt,
                        description="throughput benchmarks and the soak test; each prints a "
                                    "table and writes JSON to --out")
    bp.add_argument("what", nargs="?", choices=("all", "env", "train", "learn", "tune", "soak",
                                                    "flops"),
                    default="all",
                    help="all: every throughput part in one run; env: env throughput only; "
                         "train: training iterations only; learn: methods x seeds trained "
                         "to a world-step budget and evaluated on held-out episodes; tune: "
                         "every method through one grid of step sizes x exploration weights "
                         "at learn's budget, the best setting per method; soak: a "
                         "long random-action run checking NaN/inf, metric invariants and "
                         "memory drift; flops: the networks' matmul and convolution work per "
                         "world-step of a training iteration, counted on the CPU")
    bp.add_argument("--quick", action="store_true", help="a < 1 minute run on the CPU")
    bp.add_argument("--map", default="kaist-like", help="built-in name, map file or folder")
    bp.add_argument("--worlds", help=f"comma-separated world counts (default: "
                                     f"{_counts(DEFAULT_WORLDS)}; {_counts(QUICK_WORLDS)} with "
                                     f"--quick)")
    bp.add_argument("--devices", help="comma-separated devices (default: cpu and cuda if any)")
    bp.add_argument("--out", default="bench.json", help="JSON file to write")
    bp.add_argument("--parts", type=lambda x: [p for p in x.split(",") if p],
                    help="with 'all': comma-separated subset of backends,scaling,policy,table4,"
                         "train (default: all of them)")
    bp.add_argument("--train-worlds", type=int, default=None,
                    help=f"worlds per training run of 'train' and of the training part "
                         f"(default: {TRAIN_WORLDS} on CUDA, {TRAIN_WORLDS_CPU} on the CPU)")
    bp.add_argument("--train-iterations", type=int, default=None,
                    help=f"iterations of the training part (default: {TRAIN_ITERATIONS}; "
                         f"flops: {FLOPS_ITERATIONS}, the last one counted)")
    bp.add_argument("--populations", default=None, metavar="R,R,...",
                    help="train: time populations of these sizes (R runs of --train-worlds "
                         "worlds each in one process, garl-warp train --seeds) against one "
                         "run alone, for the first of --methods; --set FIELD=VALUE applies")
    bp.add_argument("--world-steps", type=float,
                    help=f"soak: world-steps to run (worlds x slots; default "
                         f"{_sci(SOAK_WORLD_STEPS)}); learn: world-steps per training run "
                         f"(default {_sci(LEARN_WORLD_STEPS)})")
    bp.add_argument("--soak-worlds", type=int, default=SOAK_WORLDS,
                    help="soak: worlds stepped together")
    bp.add_argument("--backend", choices=BACKENDS, default="warp",
                    help="soak: env implementation")
    bp.add_argument("--seed", type=int, default=0, help="soak: env and action seed")
    bp.add_argument("--methods", default=",".join(METHODS),
                    help="learn, train: comma-separated methods to train (any of garl-warp "
                         "methods)")
    bp.add_argument("--device", default="auto",
                    help="learn, train: training (and learn's evaluation) device")
    lg = bp.add_argument_group("learn")
    lg.add_argument("--seeds", type=int, default=None, help="runs per method (learn, default "
                    f"{LEARN_SEEDS}) or per setting (tune, default {TUNE_SEEDS}): seeds "
                    "seed-start ... seed-start + N - 1")
    lg.add_argument("--seed-start", type=int, default=0,
                    help="the first seed of --seeds (a piece of a benchmark run apart)")
    lg.add_argument("--learn-worlds", type=int, default=LEARN_WORLDS, help="worlds per training run")
    lg.add_argument("--eval-episodes", type=int, default=EVAL_EPISODES,
                    help="held-out episodes each run is evaluated on, with random and greedy")
    lg.add_argument("--set", action="append", metavar="FIELD=VALUE",
                    help="a TrainConfig field for every run of learn, tune and train "
                         "(repeatable), e.g. hidden=32 or maddpg.reward_norm=true")
    lg.add_argument("--env", action="append", metavar="FIELD=VALUE",
                    help="an EnvConfig field for training and evaluation (repeatable), e.g. "
                         "num_ugvs=8")
    lg.add_argument("--plot", help="write the learning curves to this image")
    lg.add_argument("--jobs", type=int, default=1,
                    help="trainings at a time, each its own process: a method's population, "
                         "or one seed of a method that cannot train as one (a GPU runs "
                         "several small trainings at once faster than in turn)")
    lg.add_argument("--tuned", action="store_true",
                    help="learn: train each method with the setting its tuning sweep chose "
                         "(garl-warp methods lists them; --set wins; methods without one "
                         "keep the defaults)")
    lg.add_argument("--run-dir", metavar="DIR",
                    help="learn, tune: keep every run's folder (checkpoints, best.pt, "
                         "tensorboard) under DIR instead of a temporary folder removed at the "
                         "end; rerun with the same DIR to continue the runs found there")
    lg.add_argument("--transfer-maps", metavar="MAP,MAP,...",
                    help="learn: also evaluate each run's best.pt on these campuses' held-out "
                         "episodes (python -m garl_warp.bench.learn_bench --transfer sets "
                         "them beside runs trained there)")
    tg = bp.add_argument_group("tune")
    tg.add_argument("--lr", help=f"step sizes (default {_floats(TUNE_LR)}): lr_ugv = lr_uav, "
                    "or MADDPG's lr_actor = lr_critic")
    tg.add_argument("--ent", help=f"IPPO entropy weights ent_coef (default {_floats(TUNE_ENT)})")
    tg.add_argument("--noise", help="MADDPG's UAV exploration noise maddpg.uav_noise (default "
                    f"{_floats(TUNE_NOISE)})")
    lg.add_argument("--no-population", dest="population", action="store_false",
                    help="train every seed alone, one after the other, instead of the seeds "
                         "of a method as one population in one process (the default where "
                         "the method can: every IPPO method but ae-comm)")

    xp = sub.add_parser("experiment", help="run one of the paper's experiments (tables, figures)")
    xp.add_argument("name", choices=(*EXPERIMENTS, "all"),
                    help="the experiment: table2 (layer counts), table3 (ablations), table4 "
                         "(latency, parameters, memory), fig3-6 (U and V' sweeps), fig7 "
                         "(trajectories), or all of them")
    xp.add_argument("--preset", choices=tuple(PRESETS), default="full",
                    help="full: the authors' budget, 5 seeds, both campuses (default); "
                         "smoke: every experiment at a tiny budget on the CPU in minutes")
    xp.add_argument("--budget", type=int, help="world-steps per training run (preset's default)")
    xp.add_argument("--seeds", help="comma-separated training seeds (preset's default)")
    xp.add_argument("--maps", help="comma-separated maps (preset's default)")
    xp.add_argument("--methods", help="comma-separated methods for the Figs. 3-6 sweeps "
                                      "(default: every trainable method and random)")
    xp.add_argument("--num-worlds", type=int, help="worlds per training run (preset's default)")
    xp.add_argument("--device", default="auto", help="cpu | cuda | cuda:N | auto (default)")
    xp.add_argument("--out", default="experiments", help="output folder (default experiments/)")
    xp.add_argument("--resume", action="store_true",
                    help="continue a killed sweep in --out, keeping its finished runs")
    xp.add_argument("--dry-run", action="store_true",
                    help="print the plan and its estimated time, run nothing")
    xp.add_argument("--no-population", dest="population", action="store_false",
                    help="train every run alone instead of the seeds of one run as one "
                         "population in one process (the default where the method can)")
    rep = sub.add_parser("report", help="Markdown tables and figures of an experiment folder")
    rep.add_argument("folder", help="the --out folder of garl-warp experiment")

    sub.add_parser("methods", help="every method train --method accepts: what it replaces, "
                   "its source")
    tp = sub.add_parser("train", help="train GARL, an ablation or a baseline", add_help=False)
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


def _message(e: Exception) -> str:
    """An error's text for the one-line report: an ``OSError``'s without its ``[Errno N]``."""
    if isinstance(e, OSError) and e.strerror:
        return f"{e.strerror}: {e.filename}" if e.filename else e.strerror
    return str(e)


# Commands that never step a world: Warp is left alone (not even imported) for them.
_NO_WARP = ("maps", "report", "methods")


def main(argv: list[str] | None = None) -> int:
    import warnings

    # Called as the process's command (not from Python with its own argv): SIGINT is ours.
    as_command = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    # --verbose is the command line's, wherever it stands (train and eval parse the rest).
    verbose = "--verbose" in argv
    argv = [x for x in argv if x != "--verbose"]
    cmd = next((x for x in argv if not x.startswith("-")), None)
    prog = f"garl-warp {cmd}" if cmd else "garl-warp"
    warnings.formatwarning = _one_line_warning
    # Everything below, the imports of torch and Warp included, is inside the handlers: a
    # Ctrl-C in the first second is the same one line as later.
    previous = _end_on_sigint(prog) if as_command else None
    try:
        return _dispatch(argv, cmd, prog, verbose)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _stdout_closed() -> bool:
    """Whether standard output is a pipe whose reader has gone (a flush fails with EPIPE)."""
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        return True
    except (OSError, ValueError):
        return False
    return False


def _end_on_sigint(prog: str):
    """Make SIGINT end the process at once with the one line and status 130; returns the
    handler it replaced.

    A KeyboardInterrupt raised while torch's or Warp's bindings call back into Python (as
    they do while loading) unwinds through native code and aborts the process instead.
    Whatever keeps state takes SIGINT over with its own handler for as long as it runs (a
    training run: ``training.run.Interrupts``, which a sweep's runs use too), so what is
    left to stop here has nothing to save: files are written atomically and run folders
    are locked by ``flock``, which ends with the process.
    """
    import os

    # The line goes to a copy of stderr taken now: while Warp loads, fd 2 points at
    # /dev/null (console.quiet_warp), and a Ctrl-C then would end the process silently.
    err = os.dup(2)

    def end(signum, frame):
        os.write(err, f"{prog}: interrupted\n".encode())
        os._exit(130)

    return signal.signal(signal.SIGINT, end)


def _dispatch(argv: list[str], cmd: str | None, prog: str, verbose: bool) -> int:
    """Run the command line's command; errors become one line and an exit status."""
    try:
        if cmd is not None and cmd not in _NO_WARP and not {"-h", "--help"} & set(argv):
            from .console import quiet_warp

            quiet_warp(verbose)
        ap = build_parser()
        if argv and argv[0] in ("train", "eval"):
            # These parse their own options (tyro / argparse) from the rest of the line.
            a = argparse.Namespace(cmd=argv[0], rest=argv[1:])
        else:
            a = ap.parse_args(argv)
        if a.cmd == "maps":
            _maps(a)
        elif a.cmd == "rollout":
            _rollout(a)
        elif a.cmd == "bench":
            _bench(a)
        elif a.cmd == "experiment":
            from .experiments.cli import experiment_main

            return experiment_main(a)
        elif a.cmd == "report":
            from .experiments import write_report

            print(f"wrote {write_report(a.folder)}")
        elif a.cmd == "methods":
            _methods(a)
        elif a.cmd == "train":
            from .training_cli import train_main

            return train_main(a.rest)
        elif a.cmd == "eval":
            from .training_cli import eval_main

            eval_main(a.rest)
    except BrokenPipeError as e:
        if not _stdout_closed():  # another pipe (a subprocess's, a socket): a real error
            print(f"{prog}: error: {' '.join(_message(e).split())}", file=sys.stderr)
            return 2
        # The reader of our output went away (`... | head`): nothing is wrong with the
        # command; stop quietly, and keep Python's exit flush from failing on it again.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except (ValueError, OSError) as e:
        # One line, no traceback: the message names the file/field and the problem.
        print(f"{prog}: error: {' '.join(_message(e).split())}", file=sys.stderr)
        return 2
    except (MemoryError, torch_oom()) as e:
        print(f"{prog}: error: out of memory ({type(e).__name__}); use fewer worlds "
              "or a smaller map", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        print(f"{prog}: interrupted", file=sys.stderr)
        # A benchmark's training stopped by SIGTERM ends with SIGTERM's status (143), as
        # training.run.exit_code; nothing is imported here, since the interrupt may have
        # come in the middle of an import (a second import of the package would run again).
        return 128 + int(getattr(e, "signum", signal.SIGINT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
