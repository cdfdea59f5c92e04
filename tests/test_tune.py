"""The tuning sweep (``garl-warp bench tune``) and the settings it leaves in the registry."""

import json
from pathlib import Path

import pytest

from garl_warp.bench import tune
from garl_warp.cli import main
from garl_warp.models import registry

ROOT = Path(__file__).resolve().parents[1]
TINY = ("--world-steps", "120", "--learn-worlds", "2", "--eval-episodes", "2", "--device", "cpu",
        "--set", "hidden=8", "--set", "mc_layers=1", "--set", "e_layers=1",
        "--env", "episode_slots=30")


def _tune(tmp_path, name, *args) -> dict:
    out = tmp_path / name
    assert main(["bench", "tune", *TINY, "--seeds", "1", "--out", str(out), *args]) == 0
    return json.loads(out.read_text())


def test_tune_sweeps_every_method_through_one_grid(tmp_path):
    """An IPPO method's grid trains as one population whose runs keep their settings; a
    method with its own learner (MADDPG) sweeps its own fields over a grid of the same
    size; each method's choice is one of its settings, by the best mean score."""
    res = _tune(tmp_path, "t.json", "--methods", "garl-no-mc-e,maddpg", "--lr", "1e-3,3e-3",
                "--ent", "0.01", "--noise", "0.2")
    garl, mad = res["methods"]["garl-no-mc-e"], res["methods"]["maddpg"]
    assert [s["setting"] for s in garl["settings"]] == [
        {"lr_ugv": 1e-3, "lr_uav": 1e-3, "ent_coef": 0.01},
        {"lr_ugv": 3e-3, "lr_uav": 3e-3, "ent_coef": 0.01}]
    assert [r["population"] for r in garl["runs"]] == [2, 2]
    for r in garl["runs"]:
        assert r["config"]["lr_ugv"] == r["setting"]["lr_ugv"]
    assert len(mad["settings"]) == 2 and [r["population"] for r in mad["runs"]] == [1, 1]
    for r in mad["runs"]:
        assert r["config"]["maddpg"]["lr_actor"] == r["setting"]["maddpg.lr_actor"]
        assert r["config"]["maddpg"]["uav_noise"] == 0.2
    for rec in (garl, mad):
        scores = [s["best_normalised_score"]["mean"] for s in rec["settings"]]
        assert rec["chosen"] == rec["settings"][scores.index(max(scores))]["setting"]
    # Pieces run apart (one per method) combine into the same sweep.
    parts = []
    for m in res["methods"]:
        part = {**res, "methods": {m: res["methods"][m]}}
        parts.append(tmp_path / f"{m}.json")
        parts[-1].write_text(json.dumps(part))
    tune.main([str(tmp_path / "all.json"), *map(str, parts)])
    both = json.loads((tmp_path / "all.json").read_text())
    assert {m: r["chosen"] for m, r in both["methods"].items()} == \
        {m: r["chosen"] for m, r in res["methods"].items()}
    # MADDPG's own fields need only agree among the pieces that trained it: an IPPO piece
    # run with other maddpg.* fields (first, so that its fields would be the ones a careless
    # combine keeps) still combines, and the result keeps MADDPG's, which its registry
    # setting carries.
    ippo, mad_piece = (json.loads(p.read_text()) for p in parts)
    assert "maddpg" not in ippo["methods"] and "maddpg" in mad_piece["methods"]
    ippo["overrides"] = {**ippo["overrides"], "maddpg.ugv_entropy": 0.1}
    parts[0].write_text(json.dumps(ippo))
    mad_piece["overrides"] = {**mad_piece["overrides"], "maddpg.ugv_entropy": 0.5}
    parts[1].write_text(json.dumps(mad_piece))
    tune.main([str(tmp_path / "all2.json"), *map(str, parts)])
    again = json.loads((tmp_path / "all2.json").read_text())
    assert again["overrides"]["maddpg.ugv_entropy"] == 0.5
    assert {k: v for k, v in again["overrides"].items() if not k.startswith("maddpg.")} == \
        {k: v for k, v in both["overrides"].items() if not k.startswith("maddpg.")}
    assert tune.tuned_setting("maddpg", again)["maddpg.ugv_entropy"] == 0.5
    assert "maddpg.ugv_entropy" not in tune.tuned_setting("garl-no-mc-e", again)
    other = {**mad_piece, "overrides": {**mad_piece["overrides"], "maddpg.ugv_entropy": 0.7}}
    (tmp_path / "mad2.json").write_text(json.dumps(other))
    with pytest.raises(ValueError, match=r"maddpg\.\* overrides"):
        tune.combine([str(parts[1]), str(tmp_path / "mad2.json")])
    with pytest.raises(ValueError, match="overrides"):  # a field every method reads
        ippo["overrides"]["hidden"] = 7
        parts[0].write_text(json.dumps(ippo))
        tune.combine(list(map(str, parts)))
    with pytest.raises(ValueError, match="sweeps"):
        tune.run_tune(("garl",), overrides={"ent_coef": 0.1})


def test_choice_prefers_the_default_on_a_tie():
    default = tune.default_setting("garl")
    sets = [{"setting": s, "best_normalised_score": {"mean": 0.5}} for s in tune.grid("garl")]
    assert sets[tune.choose(sets, default)]["setting"] == default
    sets[0]["best_normalised_score"]["mean"] = 0.6
    assert tune.choose(sets, default) == 0


def test_learn_tuned_trains_with_the_registry_setting(tmp_path, monkeypatch):
    """``bench learn --tuned`` trains a method with its registry setting; --set wins."""
    monkeypatch.setitem(registry.TUNED, "garl-no-mc-e",
                        ({"lr_ugv": 3e-3, "lr_uav": 2e-3, "ent_coef": 0.0}, "x.json"))
    out = tmp_path / "l.json"
    assert main(["bench", "learn", *TINY, "--seeds", "1", "--methods", "garl-no-mc-e",
                 "--tuned", "--set", "lr_uav=5e-4", "--out", str(out)]) == 0
    (run,) = json.loads(out.read_text())["runs"]
    assert (run["config"]["lr_ugv"], run["config"]["lr_uav"], run["config"]["ent_coef"]) == \
        (3e-3, 5e-4, 0.0)


def test_registry_settings_are_their_sweeps_choices():
    """Every tuned setting in the registry is what its sweep's JSON chose."""
    for method, (setting, path) in registry.TUNED.items():
        assert tune.tuned_setting(method, json.loads((ROOT / path).read_text())) == setting, method
        assert registry.get_method(method).tuned == setting


def test_learn_transfer_maps_and_the_transfer_table(tmp_path):
    """``bench learn --transfer-maps`` evaluates each run's best.pt on the other campus's
    held-out episodes; the transfer table sets it beside runs trained there (a policy
    trained there against itself scores 1)."""
    from garl_warp.bench import learn_bench

    a, b = tmp_path / "a.json", tmp_path / "b.json"
    common = ["bench", "learn", *TINY, "--seeds", "1", "--methods", "garl-no-mc-e"]
    assert main([*common, "--map", "kaist-like", "--transfer-maps", "ucla-like",
                 "--out", str(a)]) == 0
    assert main([*common, "--map", "ucla-like", "--transfer-maps", "ucla-like",
                 "--out", str(b)]) == 0
    src, there = (json.loads(p.read_text()) for p in (a, b))
    (run,) = src["runs"]
    assert set(run["transfer"]["ucla-like"]) >= {"efficiency", "normalised_score"}
    assert "transfer_ucla-like_efficiency" in src["summary"]["garl-no-mc-e"]
    learn_bench.main(["--transfer", str(tmp_path / "t.json"), str(a), str(b)])
    (row,) = json.loads((tmp_path / "t.json").read_text())["rows"]
    assert row["evaluated_on"] == "ucla-like" and row["trained_on"] == "kaist-like"
    assert row["lambda_transferred"]["mean"] == run["transfer"]["ucla-like"]["efficiency"]
    # Trained on ucla-like and "transferred" to it: the same best.pt on the same episodes.
    (self_row,) = learn_bench.transfer_table(there, [there])["rows"]
    assert self_row["transfer_score"] == pytest.approx(1.0, abs=1e-6)
    assert main([*common, "--transfer-maps", "no-such-campus", "--out", str(a)]) != 0


def test_add_transfer_is_what_transfer_maps_gives(tmp_path):
    """``learn_bench --add-transfer MAP`` evaluates a finished result's kept ``best.pt`` on
    MAP afterwards (a result trained where MAP's data is not): the same numbers as
    ``--transfer-maps MAP`` during the benchmark; a checkpoint of another run, a count that
    is not one per run and a campus the result already has are refused."""
    from garl_warp.bench import learn_bench

    a, runs = tmp_path / "a.json", tmp_path / "runs"
    assert main(["bench", "learn", *TINY, "--seeds", "2", "--methods", "garl-no-mc-e",
                 "--map", "kaist-like", "--transfer-maps", "ucla-like", "--run-dir", str(runs),
                 "--out", str(a)]) == 0
    full = json.loads(a.read_text())
    # One population of both seeds; a run shorter than the best window keeps no best.pt,
    # and the benchmark evaluated its last checkpoint instead.
    ckpts = [str(d / "best.pt") if (d / "best.pt").is_file() else str(d / "checkpoint.pt")
             for d in sorted(runs.glob("*/seed-*"))]
    bare = {**full, "transfer_maps": [], "transfer": {},
            "runs": [{**r, "transfer": {}} for r in full["runs"]]}
    (tmp_path / "bare.json").write_text(json.dumps(bare))
    learn_bench.main(["--add-transfer", "ucla-like", str(tmp_path / "b.json"),
                      str(tmp_path / "bare.json"), *ckpts])
    added = json.loads((tmp_path / "b.json").read_text())
    assert added["transfer_maps"] == ["ucla-like"]
    assert added["transfer"] == full["transfer"]
    assert [r["transfer"] for r in added["runs"]] == [r["transfer"] for r in full["runs"]]
    assert added["summary"] == full["summary"]
    assert added["transfer_added"]["ucla-like"]["device"] == "cpu"
    with pytest.raises(ValueError, match="seed 1, where the result's run is 'garl-no-mc-e' seed 0"):
        learn_bench.add_transfer(bare, "ucla-like", ckpts[::-1])
    with pytest.raises(ValueError, match="1 checkpoint"):
        learn_bench.add_transfer(bare, "ucla-like", ckpts[:1])
    with pytest.raises(ValueError, match="already evaluated there"):
        learn_bench.add_transfer(full, "ucla-like", ckpts)


def test_maddpg_registry_setting_keeps_the_fixes_its_sweep_ran_with():
    """MADDPG's registry entry is its chosen setting plus the sweep's maddpg.* fields; an
    IPPO method's is its chosen setting only."""
    result = {"overrides": {"hidden": 32, "maddpg.reward_norm": True, "maddpg.ugv_epsilon": 0.3},
              "methods": {"maddpg": {"chosen": {"maddpg.lr_actor": 3e-4, "maddpg.uav_noise": 0.3}},
                          "garl": {"chosen": {"lr_ugv": 1e-3, "ent_coef": 0.01}}}}
    assert tune.tuned_setting("maddpg", result) == {
        "maddpg.reward_norm": True, "maddpg.ugv_epsilon": 0.3, "maddpg.lr_actor": 3e-4,
        "maddpg.uav_noise": 0.3}
    assert tune.tuned_setting("garl", result) == {"lr_ugv": 1e-3, "ent_coef": 0.01}
    lines = tune.registry_lines(result, "benchmarks/results/tune.json")
    assert "'maddpg.reward_norm': True" in lines and lines.startswith("TUNED = {")


def test_docs_tune_blocks_are_generated_from_their_records():
    """Every sweep block in the docs is ``python -m garl_warp.bench.tune --markdown`` of the
    JSON it names, so its numbers cannot drift from the record."""
    import re

    blocks = []
    for doc in ("README.md", "docs/learning.md"):
        text = (ROOT / doc).read_text()
        blocks += re.findall(r"<!-- tune-record (\S+) -->\n(.*?)<!-- /tune-record -->", text, re.S)
    assert blocks, "no generated sweep block in README.md or docs/learning.md"
    opened = sum((ROOT / doc).read_text().count("<!-- tune-record")
                 for doc in ("README.md", "docs/learning.md"))
    assert opened == len(blocks), "a tune-record block whose tags do not parse"
    for path, body in blocks:
        assert body == tune.markdown(json.loads((ROOT / path).read_text())), f"{path}: stale block"


def test_docs_reading_of_garls_cpu_sweep():
    """docs/learning.md's reading of GARL's CPU sweep: the default is chosen and every other
    setting's 95 % interval overlaps the default's."""
    rec = json.loads((ROOT / "benchmarks/results/tune-cpu-trainsh-garl.json").read_text())
    garl = rec["methods"]["garl"]
    assert garl["chosen"] == tune.default_setting("garl") and len(garl["settings"]) == 6
    # combined from one piece per step size: the record's axes are the union of the pieces'
    assert rec["axes"]["lr"] == sorted({s["setting"]["lr_ugv"] for s in garl["settings"]})
    best = {tuple(sorted(s["setting"].items())): s["best_normalised_score"] for s in garl["settings"]}
    d = best[tuple(sorted(garl["chosen"].items()))]
    for s in best.values():
        assert abs(s["mean"] - d["mean"]) <= s["ci95"] + d["ci95"]
    assert "Every other setting's interval overlaps the default's" in " ".join(
        (ROOT / "docs/learning.md").read_text().split())


def test_tune_cli_refuses_what_it_cannot_do(capsys):
    for argv, says in ((["out.json"], "combining needs OUT.json"),
                       (["--registry", "--markdown", "sweep.json"], "not allowed with"),
                       (["--markdown", "a.json", "b.json"], "read one sweep file")):
        with pytest.raises(SystemExit) as e:
            tune.main(argv)
        assert e.value.code == 2 and says in capsys.readouterr().err


def test_paired_differences_are_seed_by_seed(capsys):
    """--tuned rows against the default rows: per method the mean and interval of the
    per-seed differences, on the same held-out episodes only."""
    from garl_warp.bench import learn_bench

    res = ROOT / "benchmarks" / "results"
    tuned_path, default_path = res / "learn-cpu-trainsh-tuned-dgn.json", res / "learn-cpu-trainsh-dgn.json"
    tuned, default = (json.loads(p.read_text()) for p in (tuned_path, default_path))
    (row,) = learn_bench.paired_differences(tuned, default)
    by_seed = {r["seed"]: r for r in default["runs"]}
    d = [r["best"]["efficiency"] - by_seed[r["seed"]]["best"]["efficiency"] for r in tuned["runs"]]
    assert row["method"] == "dgn" and row["seeds"] == [0, 1, 2]
    assert row["best_lambda"] == learn_bench._interval_dict(d)
    # one seed fewer on the second side: the pairs are the seeds both ran
    fewer = {**default, "runs": [r for r in default["runs"] if r["seed"] != 1]}
    assert learn_bench.paired_differences(tuned, fewer)[0]["seeds"] == [0, 2]
    with pytest.raises(ValueError, match="other held-out episodes"):
        learn_bench.paired_differences(tuned, {**default, "eval": {**default["eval"], "episodes": 49}})
    with pytest.raises(ValueError, match="share no method and seed"):
        learn_bench.paired_differences(tuned, {**default, "runs": []})
    learn_bench.main(["--paired", str(tuned_path), str(res / "learn-cpu-trainsh-gam.json"),
                      str(default_path)])
    assert learn_bench.format_paired([row]) in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        learn_bench.main(["--paired", str(tuned_path), str(res / "learn-cpu-trainsh-gam.json")])
    assert e.value.code == 2 and "ran a method of" in capsys.readouterr().err
    # --against: every method of the first file against one method's runs of the second
    garl = json.loads((res / "learn-cpu-trainsh-population.json").read_text())
    (vs,) = learn_bench.paired_differences(tuned, garl, against="garl")
    g = {r["seed"]: r for r in garl["runs"]}
    assert vs["against"] == "garl" and vs["final_lambda"] == learn_bench._interval_dict(
        [r["final"]["efficiency"] - g[r["seed"]]["final"]["efficiency"] for r in tuned["runs"]])
    learn_bench.main(["--paired", str(tuned_path), str(res / "learn-cpu-trainsh-population.json"),
                      "--against", "garl"])
    assert learn_bench.format_paired([vs]) in capsys.readouterr().out
