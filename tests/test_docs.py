"""Numbers the documentation states that the code can recompute agree with it."""

import re
from pathlib import Path

import pytest

from garl_warp import make_env
from garl_warp.bench.suite import ugv_parameter_count
from garl_warp.models.registry import method_names

ROOT = Path(__file__).resolve().parents[1]


def _flat(path: str) -> str:
    """A documentation file with its line breaks and runs of spaces as single spaces, so
    that a quoted sentence matches however it is wrapped."""
    return " ".join((ROOT / path).read_text().split())


def _kaist_raw() -> str:
    """README and docs/transfer.md, where the real campus's section and its account of
    every transfer recipe live (a number may sit in either)."""
    return (ROOT / "README.md").read_text() + "\n" + (ROOT / "docs" / "transfer.md").read_text()


def _kaist_flat() -> str:
    """:func:`_kaist_raw` as :func:`_flat` words it."""
    return _flat("README.md") + " " + _flat("docs/transfer.md")


def _row_on(table: dict, campus: str) -> dict:
    """The one row of a transfer table (``learn_bench --transfer``) evaluated on ``campus``."""
    (row,) = [r for r in table["rows"] if r["evaluated_on"] == campus]
    return row


def _pm(stat: dict) -> str:
    """A summary statistic as the docs print it: "mean ± 95 % half-width", 3 decimals."""
    return f"{stat['mean']:.3f} ± {stat['ci95']:.3f}"


def _signed(stat: dict) -> str:
    """A difference as the docs' prose prints it: signed, 2 decimals, a true minus sign."""
    return f"{stat['mean']:+.2f} ± {stat['ci95']:.2f}".replace("-", "−")


def _excludes_zero(stat: dict) -> bool:
    """Whether a difference's 95 % interval leaves zero out."""
    return abs(stat["mean"]) > stat["ci95"]


def _chosen_score(method: dict) -> dict:
    """A sweep method's chosen setting's ``best.pt`` normalised score, after checking that
    every setting's 95 % interval overlaps it (two seeds do not tell them apart)."""
    b = next(s for s in method["settings"] if s["setting"] == method["chosen"])["best_normalised_score"]
    for s in method["settings"]:
        o = s["best_normalised_score"]
        assert abs(o["mean"] - b["mean"]) <= o["ci95"] + b["ci95"], s["setting"]
    return b


def _wall_rate(pieces) -> float:
    """Sweep pieces' wall-clock progress together (world-steps/s, 16 worlds x 100 slots an
    iteration per run), between each piece's first and last progress lines."""
    return sum((p["iteration"] - p["first_iteration"]) * p["runs"] * 16 * 100
               / (p["seconds"] - p["first_seconds"]) for p in pieces)


def _g3(x: float) -> str:
    """A throughput as the docs' prose prints it: 3 significant digits, "4.93e4"."""
    return f"{x:.3g}".replace("e+0", "e")


def _each(rows: list[dict], key: str, fmt: str) -> str:
    """One field of every record, "a and b", as the docs list runs made in turn."""
    return " and ".join(format(r[key], fmt) for r in rows)


def _at_home(learn: dict) -> dict[str, str]:
    """The pieces of a many-layout result's "At home" sentence: greedy and random λ on its
    held-out episodes, final and `best.pt` λ, the normalised score, and that of the relative
    `kaist-like` runs it is set beside."""
    import json

    s, ev = learn["summary"]["garl"], learn["eval"]
    rel = json.loads((ROOT / "benchmarks" / "results" /
                      "learn-cpu-trainsh-map-seeds-120-relative.json").read_text())
    return {"greedy": f"{ev['greedy']['efficiency']['mean']:.3f}",
            "random": f"{ev['random']['efficiency']['mean']:.3f}",
            "final": _pm(s["final_efficiency"]), "best": _pm(s["best_efficiency"]),
            "normalised": _pm(s["final_normalised_score"]),
            "relative": _pm(rel["summary"]["garl"]["final_normalised_score"])}


def _home_sentence(learn: dict, lead: str = "") -> str:
    """A many-layout result's "At home" sentence (:func:`_at_home`), ``lead`` opening its
    parenthesis."""
    h = _at_home(learn)
    return (f"At home ({lead}greedy {h['greedy']}, random {h['random']}) final λ {h['final']}, "
            f"`best.pt` {h['best']}, normalised {h['normalised']} (the relative `kaist-like` "
            f"runs: normalised {h['relative']})")


def _on_ucla_beside_relative(table: dict) -> tuple[str, str]:
    """λ on `ucla-like` of a transfer table's runs and of the relative-scale many-layout
    `kaist-like` runs, as the docs print them."""
    import json

    rel = json.loads((ROOT / "benchmarks" / "results" /
                      "transfer-cpu-trainsh-map-seeds-120-relative.json").read_text())
    return tuple(_pm(_row_on(t, "ucla-like")["lambda_transferred"]) for t in (table, rel))


def _on_kaist(learn: dict) -> list[float]:
    """Each run's `best.pt` λ on the real campus (``--transfer-maps kaist``), in run order."""
    return [r["transfer"]["kaist"]["efficiency"] for r in learn["runs"]]


def _per_seed(learn: dict) -> str:
    """:func:`_on_kaist` as the README lists it: "a, b, c", 3 decimals."""
    return ", ".join(f"{x:.3f}" for x in _on_kaist(learn))


def _slashed(xs) -> str:
    """Per-seed numbers as the docs set them beside others: "a / b / c", 3 decimals."""
    return " / ".join(f"{x:.3f}" for x in xs)


def _paired(first, second) -> tuple[float, float]:
    """The seed-paired difference first - second (lists in seed order): mean and 95 % half."""
    from garl_warp.training.evaluation import interval

    return interval([a - b for a, b in zip(first, second, strict=True)])


def _relative_stay_on_kaist() -> list[float]:
    """λ on `kaist` of the relative-scale many-layout runs (seeds 0-2) evaluated with the
    stay mask: the best recipe so far, which later recipes are set beside."""
    import json

    res = ROOT / "benchmarks" / "results"
    return [json.loads((res / f"eval-kaist-map-seeds-120-relative-seed{s}-stay.json").read_text())
            ["policies"]["garl"]["efficiency"]["mean"] for s in range(3)]


def _against_relative_stay(learn: dict) -> tuple[str, float, float]:
    """A run set's λ on `kaist` beside the relative-scale many-layout runs evaluated with the
    stay mask, as the README words it, and their seed-paired difference (mean, 95 % half)."""

    stay = _relative_stay_on_kaist()
    mine = _on_kaist(learn)
    mean, half = _paired(mine, stay)
    return (f"on `kaist` per seed {_slashed(mine)} against {_slashed(stay)} for the "
            "relative-scale runs"), mean, half


def _swaps_against_relative(beh: dict) -> tuple[str, dict, dict]:
    """The README's sentence on a run's swaps on `kaist` beside the relative-scale run's
    (seed 0, with the stay mask), and both swap rows (learned UGV x greedy UAV, greedy UGV x
    learned UAV) of each."""
    import json

    rel = json.loads((ROOT / "benchmarks" / "results" / "behaviour-cpu-transfer-kaist-relative-stay.json"
                      ).read_text())
    b, r = beh["policies"], rel["policies"]
    ug, gu = "garl_ugv+greedy_uav", "greedy_ugv+garl_uav"
    text = (f"Its UAVs flown from greedy's stops reach {b[gu]['efficiency']:.3f} (the relative "
            f"run's {r[gu]['efficiency']:.3f}), its UGVs beside greedy UAVs "
            f"{b[ug]['efficiency']:.3f} (the relative run's {r[ug]['efficiency']:.3f}) and drive "
            f"in {b[ug]['drive_slots_per_ugv']:.1f} slots ({r[ug]['drive_slots_per_ugv']:.1f})")
    return text, {"ugv": b[ug], "uav": b[gu]}, {"ugv": r[ug], "uav": r[gu]}


def _population_transfer(name: str, overrides: dict, then: str = "") -> tuple[dict, dict]:
    """The learning and transfer results ``learn-cpu-trainsh-NAME.json`` and
    ``transfer-cpu-trainsh-NAME.json`` of three seeds trained as one population on the
    campus NAME with ``overrides``, checked against the README: its transfer table and its
    wall time (followed by ``then``)."""
    import json

    from garl_warp.bench.learn_bench import format_transfer

    res = ROOT / "benchmarks" / "results"
    learn = json.loads((res / f"learn-cpu-trainsh-{name}.json").read_text())
    assert learn["map"] == name and [r["seed"] for r in learn["runs"]] == [0, 1, 2]
    assert learn["overrides"] == overrides
    table = json.loads((res / f"transfer-cpu-trainsh-{name}.json").read_text())
    assert format_transfer(table) in _kaist_raw()
    assert (f"one population of three runs in one process, {learn['runs'][0]['wall_s']:,.0f} s"
            f"{then}") in _kaist_flat()
    return learn, table


def _lone_transfer(name: str, campus: str, overrides: dict) -> tuple[dict, dict]:
    """As :func:`_population_transfer`, for three seeds each trained alone on ``campus``:
    NAME's learning and transfer results, checked against docs/transfer.md (its transfer
    table and the runs' wall times)."""
    import json

    from garl_warp.bench.learn_bench import format_transfer

    res = ROOT / "benchmarks" / "results"
    learn = json.loads((res / f"learn-cpu-trainsh-{name}.json").read_text())
    assert learn["map"] == campus
    assert [r["seed"] for r in learn["runs"]] == [0, 1, 2]
    assert learn["overrides"] == overrides
    table = json.loads((res / f"transfer-cpu-trainsh-{name}.json").read_text())
    assert format_transfer(table) in (ROOT / "docs" / "transfer.md").read_text()
    walls = " / ".join(f"{r['wall_s']:,.0f}" for r in learn["runs"])
    assert f"each alone on the box, {walls} s;" in _flat("docs/transfer.md")
    return learn, table


def _readme_methods_table() -> dict[str, list[str]]:
    """README "Baselines": method -> the cells of its row."""
    rows = {}
    for line in (ROOT / "README.md").read_text().splitlines():
        m = re.match(r"\| `([\w-]+)` \|", line)
        if m and line.count("|") == 7:
            rows[m.group(1)] = [c.strip() for c in line.strip("|").split("|")]
    return rows


def test_readme_lists_every_method():
    assert set(_readme_methods_table()) == set(method_names())


@pytest.mark.parametrize("map_name,col", [("kaist-like", 0), ("ucla-like", 1)])
def test_readme_parameter_counts_are_the_models(map_name, col):
    env = make_env(map_name, num_worlds=1, device="cpu", validate=False)
    for method, cells in _readme_methods_table().items():
        stated = cells[4].split("/")[col].strip().replace(",", "")
        assert stated == str(ugv_parameter_count(method, env)), (method, map_name, cells[4])


def test_readme_kaist_tables_are_the_results():
    """README's GARL-on-kaist and transfer tables are what their JSON files print."""
    import json

    from garl_warp.bench.learn_bench import format_paper_table, format_transfer

    readme = _kaist_raw()
    res = ROOT / "benchmarks" / "results"
    learn = json.loads((res / "learn-cpu-trainsh-kaist.json").read_text())
    assert format_paper_table(learn, "kaist") in readme
    for name in ("transfer-cpu-trainsh-kaist.json", "transfer-cpu-trainsh-kaist-like.json",
                 "transfer-cpu-trainsh-map-seeds-8.json", "transfer-cpu-trainsh-ucla-like.json",
                 "transfer-cpu-trainsh-kaist-like-nopos.json",
                 "transfer-cpu-trainsh-kaist-like-memory-max.json",
                 "transfer-cpu-trainsh-map-seeds-120.json"):
        assert format_transfer(json.loads((res / name).read_text())) in readme, name


def test_readme_maddpg_lines_are_the_results():
    """README's MADDPG lines at the train.sh budget are what --brief prints of their JSON."""
    import json

    from garl_warp.bench.learn_bench import format_brief

    readme = _flat("README.md")
    for name in ("learn-cpu-trainsh-maddpg-fixes-v1.json", "learn-cpu-trainsh-maddpg-fixes-v2.json",
                 "learn-cpu-trainsh-maddpg-ugv-entropy.json", "learn-cpu-trainsh-maddpg-full.json",
                 "learn-cpu-trainsh-maddpg-ugv-entropy-0.5.json"):
        res = json.loads((ROOT / "benchmarks" / "results" / name).read_text())
        assert format_brief(res, "maddpg") in readme, name


def test_readme_maddpg_full_budget_account_is_its_record():
    """README's account of MADDPG's full-budget seeds (table, per-seed λ and swaps, seed 1's
    training curve by tens of iterations, its held-out ψ and β) is read off its JSON."""
    import json

    from garl_warp.bench.learn_bench import format_summary

    res = json.loads((ROOT / "benchmarks" / "results" / "learn-cpu-trainsh-maddpg-full.json").read_text())
    assert format_summary(res).rstrip("\n") in (ROOT / "README.md").read_text()
    readme = _flat("README.md")
    start = readme.index("At the full budget, all 120 iterations, three seeds")
    text = readme[start:readme.index("## Benchmarks", start)]
    runs = {r["seed"]: r for r in res["runs"]}
    assert all(r["iterations"] == 120 for r in runs.values())

    def mean(x):
        return x["mean"] if isinstance(x, dict) else x

    final = {s: mean(r["final"]["efficiency"]) for s, r in runs.items()}
    assert f"final λ {final[0]:.3f} and {final[2]:.3f}" in text
    assert f"ends at {final[1]:.3f}, below random" in text
    assert final[1] < res["eval"]["random"]["efficiency"]["mean"] < min(final[0], final[2])
    assert (f"reach {runs[0]['swap']['learned_ugv+greedy_uav']:.3f} and "
            f"{runs[2]['swap']['learned_ugv+greedy_uav']:.3f}") in text
    assert (f"{runs[0]['swap']['greedy_ugv+learned_uav']:.3f} and "
            f"{runs[2]['swap']['greedy_ugv+learned_uav']:.3f})") in text
    def tens(key, first, curve=runs[1]["curve"]):
        """The mean of iterations first .. first + 9 of a training curve."""
        return sum(curve[key][first - 1:first + 9]) / 10

    assert f"peaks at {tens('collection_ratio', 51):.3f} over iterations 51-60" in text
    assert max(range(1, 120, 10), key=lambda i: tens("collection_ratio", i)) == 51
    assert f"falls to {tens('collection_ratio', 111):.3f} over the last 10" in text
    assert (f"energy ratio from {tens('energy_ratio', 41):.3f} (iterations 41-50) to "
            f"{tens('energy_ratio', 111):.3f}") in text
    assert f"({tens('efficiency', 111):.3f} over the last 10 iterations)" in text
    held = runs[1]["final"]
    assert f"(ψ {mean(held['collection_ratio']):.3f}, β {mean(held['energy_ratio']):.3f})" in text

    # The stronger bonus beside it, seed by seed.
    res5 = json.loads((ROOT / "benchmarks" / "results"
                       / "learn-cpu-trainsh-maddpg-ugv-entropy-0.5.json").read_text())
    start = readme.index("A stronger bonus, `ugv_entropy` 0.5")
    text5 = readme[start:readme.index("## Benchmarks", start)]
    runs5 = {r["seed"]: r for r in res5["runs"]}
    assert sorted(runs5) == [0, 1, 2] and "three seeds, each alone on the box" in text5
    f5 = {s: mean(r["final"]["efficiency"]) for s, r in runs5.items()}
    assert f"at λ {f5[1]:.3f} ({final[1]:.3f} with 0.1)" in text5
    assert (f"{tens('collection_ratio', 111, runs5[1]['curve']):.3f} over its last 10 iterations "
            f"({tens('collection_ratio', 111):.3f} with") in text5
    h5 = runs5[1]["final"]
    assert f"(ψ {mean(h5['collection_ratio']):.3f}, β {mean(h5['energy_ratio']):.3f})" in text5
    assert f"at {f5[0]:.3f} ({final[0]:.3f})" in text5
    assert (f"at {runs5[0]['swap']['learned_ugv+greedy_uav']:.3f} "
            f"({runs[0]['swap']['learned_ugv+greedy_uav']:.3f})") in text5
    assert f"Seed 2 ends at {f5[2]:.3f} ({final[2]:.3f} with 0.1)" in text5
    e, rnd = res5["summary"]["maddpg"]["final_efficiency"], res5["eval"]["random"]["efficiency"]
    assert f"λ is {_pm(e)}, an interval that excludes random ({rnd['mean']:.3f})" in text5
    assert e["mean"] - e["ci95"] > rnd["mean"]
    assert f"where 0.1 gave {_pm(res['summary']['maddpg']['final_efficiency'])}" in text5
    sc = res5["summary"]["maddpg"]
    assert (f"normalised score, {_pm(sc['final_normalised_score'])} (`best.pt` "
            f"{_pm(sc['best_normalised_score'])}, a mean of "
            f"{sc['best_normalised_score']['mean']:.4f}), is just under the 0.3") in text5
    assert sc["final_normalised_score"]["mean"] < sc["best_normalised_score"]["mean"] < 0.3
    assert (f"its three seeds at this budget score {_pm(sc['final_normalised_score'])}, "
            f"λ {_pm(e)})") in readme  # beside the every-method table
    assert (f"(learned UGV × greedy UAV {sc['swap_learned_ugv+greedy_uav']['mean']:.3f}, greedy UGV "
            f"× learned UAV {sc['swap_greedy_ugv+learned_uav']['mean']:.3f}; greedy "
            f"{res5['eval']['greedy']['efficiency']['mean']:.3f})") in text5


def test_readme_maddpg_entropy_schedule_account_is_its_record():
    """README's account of the UGV bonus falling 0.5 -> 0.1 (line, table, seeds beside the
    constant 0.5, the three-seed intervals) is read off the two JSONs."""
    import json

    from garl_warp.bench.learn_bench import format_summary

    res = ROOT / "benchmarks" / "results"
    new = json.loads((res / "learn-cpu-trainsh-maddpg-ugv-entropy-0.5-to-0.1.json").read_text())
    old = json.loads((res / "learn-cpu-trainsh-maddpg-ugv-entropy-0.5.json").read_text())
    assert format_summary(new).rstrip("\n") in (ROOT / "README.md").read_text()
    readme = _flat("README.md")
    start = readme.index("Letting the bonus fall from 0.5 to 0.1 over the run")
    text = readme[start:readme.index("## Benchmarks", start)]
    assert new["overrides"] == {**old["overrides"], "maddpg.ugv_entropy_final": 0.1}
    assert new["seeds"] == old["seeds"] == [0, 1, 2]

    def mean(x):
        return x["mean"] if isinstance(x, dict) else x

    rn, ro = ({r["seed"]: r for r in x["runs"]} for x in (new, old))
    assert all(r["iterations"] == 120 for r in rn.values())
    fin = {s: (mean(rn[s]["final"]["efficiency"]), mean(ro[s]["final"]["efficiency"])) for s in rn}
    assert (f"seed 0 {fin[0][0]:.3f} ({fin[0][1]:.3f}), seed 1 {fin[1][0]:.3f} ({fin[1][1]:.3f}), "
            f"seed 2 {fin[2][0]:.3f} ({fin[2][1]:.3f})") in text
    assert fin[0][0] > fin[0][1] and fin[1][0] < fin[1][1] and fin[2][0] < fin[2][1]
    assert (f"reaches {rn[0]['swap']['learned_ugv+greedy_uav']:.3f} "
            f"({ro[0]['swap']['learned_ugv+greedy_uav']:.3f} with 0.5)") in text
    h, g = rn[1]["final"], ro[1]["final"]
    assert (f"(held-out ψ {mean(h['collection_ratio']):.3f}, β {mean(h['energy_ratio']):.3f}; "
            f"{mean(g['collection_ratio']):.3f} and {mean(g['energy_ratio']):.3f} with 0.5)") in text
    sn, so = new["summary"]["maddpg"], old["summary"]["maddpg"]
    assert (f"normalised score is {_pm(sn['final_normalised_score'])} (`best.pt` "
            f"{_pm(sn['best_normalised_score'])}; {_pm(so['final_normalised_score'])} with 0.5) and "
            f"λ {_pm(sn['final_efficiency'])}: **the mean passes 0.3, but on one seed of three, and "
            "λ's interval no longer excludes random**") in text
    rnd, top = new["eval"]["random"]["efficiency"]["mean"], new["eval"]["greedy"]["efficiency"]["mean"]
    scores = [(mean(r["final"]["efficiency"]) - rnd) / (top - rnd) for r in rn.values()]
    assert sn["final_normalised_score"]["mean"] >= 0.3 and sum(x >= 0.3 for x in scores) == 1
    e = sn["final_efficiency"]
    assert e["mean"] - e["ci95"] <= rnd < so["final_efficiency"]["mean"] - so["final_efficiency"]["ci95"]


def test_readme_methods_table_is_the_combined_result():
    """README's every-method table at the train.sh budget is format_summary of the
    combined file, and that file is the combination of its pieces."""
    import json

    from garl_warp.bench.learn_bench import combine, format_summary

    res = ROOT / "benchmarks" / "results"
    readme = (ROOT / "README.md").read_text()
    methods = json.loads((res / "learn-cpu-trainsh-methods.json").read_text())
    assert format_summary(methods) in readme
    pieces = [str(res / "learn-cpu-trainsh-population.json")] + [
        str(res / f"learn-cpu-trainsh-{m}.json") for m in methods["methods"] if m != "garl"]
    assert combine(pieces)["summary"] == methods["summary"]


def test_readme_tuned_rows_are_their_results():
    """README's --tuned rows are format_summary of their combined file, that file is its
    pieces combined, each trained with its registry setting, and the seed-paired
    differences with the default rows and the population timing are the records'."""
    import json

    from garl_warp.bench.learn_bench import combine, format_paired, format_summary, paired_differences
    from garl_warp.models import registry

    res = ROOT / "benchmarks" / "results"
    raw = (ROOT / "README.md").read_text()
    readme = _flat("README.md")
    tuned = json.loads((res / "learn-cpu-trainsh-tuned.json").read_text())
    assert tuned["tuned"] and format_summary(tuned) in raw
    # every baseline whose choice is not the defaults, in the order the README names them
    assert tuned["methods"] == ["gam", "cubicmap", "dgn", "gat", "ic3net", "ae-comm"]
    pieces = [str(res / f"learn-cpu-trainsh-tuned-{m}.json") for m in tuned["methods"]]
    assert combine(pieces)["summary"] == tuned["summary"]
    rows = []
    for m in tuned["methods"]:
        setting = registry.get_method(m).tuned
        runs = [r for r in tuned["runs"] if r["method"] == m]
        assert all(r["config"][k] == v for r in runs for k, v in setting.items()), m
        default = json.loads((res / f"learn-cpu-trainsh-{m}.json").read_text())
        assert not default.get("tuned") and default["overrides"] == tuned["overrides"]
        (row,) = paired_differences({**tuned, "methods": [m]}, default)
        assert row["seeds"] == [0, 1, 2], m
        rows.append(row)
    assert format_paired(rows) in raw
    garl = json.loads((res / "learn-cpu-trainsh-population.json").read_text())
    vs = paired_differences(tuned, garl, against="garl")
    assert format_paired(vs) in raw
    keys = ("final_lambda", "best_lambda", "final_score")
    # "of the eighteen differences only DGN's best.pt λ excludes zero"; none against GARL
    assert [(r["method"], k) for r in rows for k in keys if _excludes_zero(r[k])] == [("dgn", "best_lambda")]
    assert not [r for r in vs for k in keys if _excludes_zero(r[k])]
    train = json.loads((res / "cpu-cubicmap-population-train-bench.json").read_text())
    (pop,) = [r for r in train["records"] if r["runner"] == "population"]
    assert pop["population"] == 3 and f"{pop['wall_ratio_vs_one']:.2f}× one run's wall time" in readme
    rec = json.loads((res / "cpu-cubicmap-population-vs-lone.json").read_text())
    lone = rec["lone_seconds_at_24"]
    assert (f"{rec['population_seconds_at_24']} s for its first 24 iterations, where the three "
            f"lone runs took {lone[0]}, {lone[1]} and {lone[2]} s ({sum(lone)} s in turn") in readme
    for m in tuned["methods"][1:]:  # seeds one after the other: their walls are named
        walls = [round(r["wall_s"]) for r in tuned["runs"] if r["method"] == m]
        assert f"{walls[0]:,}, {walls[1]:,} and {walls[2]:,} s" in readme, m


def test_readme_release_table_is_the_result():
    """README's table of what a release nets a UGV is what the behaviour benchmark prints
    of its JSON."""
    import json

    from garl_warp.bench.behaviour import format_behaviour

    readme = _kaist_raw()
    for name in ("behaviour-cpu-heuristics.json", "behaviour-cpu-maddpg-ugv-entropy.json",
                 "behaviour-cpu-transfer-kaist.json", "behaviour-cpu-transfer-kaist-map-seeds-120.json"):
        res = json.loads((ROOT / "benchmarks" / "results" / name).read_text())
        assert format_behaviour(res) in readme, name


def test_headline_trainsh_scores_are_the_result():
    """The train.sh scores the README and docs/results.md lead with are the population
    result's (mean ± 95 % interval, two decimals)."""
    import json

    res = json.loads((ROOT / "benchmarks" / "results" /
                      "learn-cpu-trainsh-population.json").read_text())["summary"]["garl"]
    best, final = (f"{res[k]['mean']:.2f} ± {res[k]['ci95']:.2f}"
                   for k in ("best_normalised_score", "final_normalised_score"))
    readme = _flat("README.md")
    results = _flat("docs/results.md")
    assert (f"its normalised score is {best} for `best.pt` and {final} for the last "
            f"checkpoint") in readme
    assert (f"of **{best}** (95 % interval over 3 seeds) for the kept model (`best.pt`) and "
            f"{final} for the last checkpoint") in results
    assert f"(score {best} through the current sampler" in results


def test_readme_ablation_paragraph_is_the_result():
    """The ablation paragraph's per-seed λ and the paper's gaps scaled to our means are
    the combined file's."""
    import json

    res = json.loads((ROOT / "benchmarks" / "results" /
                      "learn-cpu-trainsh-methods.json").read_text())
    readme = _flat("README.md")
    names = {"garl-no-mc": "GARL-no-MC", "garl-no-e": "GARL-no-E", "garl-no-mc-e": "GARL-no-MC-E"}
    for m, name in names.items():
        seeds = sorted((r for r in res["runs"] if r["method"] == m), key=lambda r: r["seed"])
        assert f"{name} " + ", ".join(f"{r['final']['efficiency']:.3f}" for r in seeds) in readme
    from garl_warp.paper import TABLE3

    paper = TABLE3["kaist"]
    leads, ends = [], []
    for m in ("garl-no-e", "garl-no-mc", "garl-no-mc-e"):
        ratio = paper["garl"][0] / paper[m][0] - 1
        leads.append(f"+{res['summary'][m]['final_efficiency']['mean'] * ratio:.2f}")
        d = res["paired_final_lambda"][f"garl - {m}"]
        ends.append(f"+{d['mean'] + d['ci95']:.2f}")
    assert f"by {leads[0]}, {leads[1]} and {leads[2]} λ" in readme
    assert f"intervals end at {ends[0]}, {ends[1]} and {ends[2]}." in readme
    results = _flat("docs/results.md")
    lam = {m: f"{res['summary'][m]['final_efficiency']['mean']:.3f}"
           for m in ("garl", "garl-no-e", "garl-no-mc", "garl-no-mc-e")}
    assert (f"final λ {lam['garl']} (GARL), {lam['garl-no-e']} (w/o E), {lam['garl-no-mc']} "
            f"(w/o MC), {lam['garl-no-mc-e']} (w/o both)") in results


def test_readme_trainsh_timing_is_the_record():
    """What the README says scripts/train.sh did on a 2-core box is its record's."""
    import json

    rec = json.loads((ROOT / "benchmarks" / "results" / "trainsh-cpu-2core.json").read_text())
    readme = _flat("README.md")
    lam = rec["eval"]["policies"]["garl"]["efficiency"]
    assert (f"; {rec['bench_train_world_steps_per_s_alone']:.0f} training world-steps/s "
            f"there), it stops at the time limit after {rec['iterations_done']} iterations "
            f"({rec['world_steps']:,} world-steps) and ends {rec['wall_s']:.0f} s after its "
            f"start; its `best.pt` scores λ {_pm(lam)}, normalised "
            f"{rec['eval']['normalised_score']['garl']:.3f}.") in readme
    assert rec["iterations_done"] < rec["iterations_asked"] and rec["stopped_by"] == "max_minutes"


def test_readme_transfer_diagnosis_is_the_result():
    """README's account of why the kaist-like policy does not transfer to the real campus:
    the behaviour numbers in its prose and the per-seed λ of the two variants tried."""
    import json

    res = ROOT / "benchmarks" / "results"
    readme = _kaist_flat()
    there = json.loads((res / "behaviour-cpu-transfer-kaist.json").read_text())["policies"]
    home = json.loads((res / "behaviour-cpu-trainsh-kaist-like.json").read_text())["policies"]
    assert (f"flown from greedy's stops they reach λ {there['greedy_ugv+garl_uav']['efficiency']:.3f}, "
            f"against greedy's {there['greedy']['efficiency']:.3f}") in readme
    assert (f"beside greedy UAVs they reach {there['garl_ugv+greedy_uav']['efficiency']:.3f} "
            f"(random {there['random']['efficiency']:.3f})") in readme
    drives = sorted((there["garl_ugv+greedy_uav"]["drive_slots_per_ugv"],
                     there["garl"]["drive_slots_per_ugv"]))
    assert (f"drive in only {drives[0]:.1f}-{drives[1]:.1f} of the 100 slots (greedy "
            f"{there['greedy']['drive_slots_per_ugv']:.1f}; on `kaist-like` the same policy "
            f"drives in {home['garl']['drive_slots_per_ugv']:.1f})") in readme
    base = json.loads((res / "learn-cpu-trainsh-kaist-like-transfer.json").read_text())

    def final(d):
        return _pm(d["summary"]["garl"]["final_efficiency"])

    variants = {}
    for name, setting, override in (
            ("nopos", "without coordinates", {"ugv_stop_positions": False}),
            ("memory-max", "with the authors' scale", {"ugv_memory_scale": "max"})):
        d = variants[name] = json.loads((res / f"learn-cpu-trainsh-kaist-like-{name}.json").read_text())
        assert d["overrides"] == {"hidden": 32, "epochs": 4, **override}
        assert f"{_per_seed(d)} {setting}" in readme, name
        assert f"final λ {final(d)}" in readme, name
    assert f"{_per_seed(base)} with" in readme and final(base) in readme

    mean, half = _paired(_on_kaist(variants["memory-max"]), _on_kaist(base))
    assert f"the authors' scale minus ours is {mean:+.2f} ± {half:.2f} λ" in readme


def test_readme_many_layouts_is_the_result():
    """README's account of the runs trained on a new layout every iteration: per-seed λ on
    the real campus beside the one-layout runs', their seed-paired difference, the home
    scores, and the swaps set beside the one-layout run's."""
    import json


    res = ROOT / "benchmarks" / "results"
    readme = _kaist_flat()
    many = json.loads((res / "learn-cpu-trainsh-map-seeds-120.json").read_text())
    one = json.loads((res / "learn-cpu-trainsh-kaist-like-transfer.json").read_text())
    assert many["overrides"] == {"hidden": 32, "epochs": 4, "map_seeds": 120}

    assert [r["seed"] for r in many["runs"]] == [r["seed"] for r in one["runs"]]
    assert (f"per seed {_per_seed(many)} on `kaist` against {_per_seed(one)} for the one-layout "
            "runs") in readme
    mean, half = _paired(_on_kaist(many), _on_kaist(one))
    assert f"seed-paired {mean:+.2f} ± {half:.2f} λ" in readme
    walls = " / ".join(f"{r['wall_s']:,.0f}" for r in many["runs"])
    assert f"{walls} s" in readme
    s = many["summary"]["garl"]
    assert f"final λ {_pm(s['final_efficiency'])}, `best.pt` {_pm(s['best_efficiency'])}" in readme
    new = json.loads((res / "behaviour-cpu-transfer-kaist-map-seeds-120.json").read_text())
    old = json.loads((res / "behaviour-cpu-transfer-kaist-one-layout.json").read_text())
    alone = json.loads((res / "learn-cpu-trainsh-kaist-like-seed0-alone.json").read_text())
    assert alone["overrides"] == {"hidden": 32, "epochs": 4} and alone["seeds"] == [0]
    (a,) = alone["runs"]
    assert a["seed"] == 0 and a["iterations"] == many["runs"][0]["iterations"]
    assert "kaist-like__garl__0__" in old["checkpoint"] and "kaist-like__garl__0__" in new["checkpoint"]
    assert (f"{a['wall_s']:,.0f} s: "
            "`benchmarks/results/learn-cpu-trainsh-kaist-like-seed0-alone.json`") in readme
    assert (f"it reads λ {a['transfer']['kaist']['efficiency']:.3f} on `kaist` where seed 0 of the "
            f"three-run population read {_on_kaist(one)[0]:.3f}") in readme
    n, o = new["policies"], old["policies"]
    assert f"{o['garl']['efficiency']:.3f}" == f"{a['transfer']['kaist']['efficiency']:.3f}"
    for d in (new, old):
        assert d["trained_map"] == "kaist-like" and d["map"] == "kaist" and d["episodes"] == 50
    assert (f"its UGVs reach {n['garl_ugv+greedy_uav']['efficiency']:.3f} and drive in "
            f"{n['garl_ugv+greedy_uav']['drive_slots_per_ugv']:.1f} of the 100 slots (the one-layout "
            f"run's {o['garl_ugv+greedy_uav']['efficiency']:.3f} and "
            f"{o['garl_ugv+greedy_uav']['drive_slots_per_ugv']:.1f}; random {n['random']['efficiency']:.3f}, "
            f"greedy {n['greedy']['efficiency']:.3f} and {n['greedy']['drive_slots_per_ugv']:.1f})") in readme
    assert (f"reach {n['greedy_ugv+garl_uav']['efficiency']:.3f} (the one-layout run's "
            f"{o['greedy_ugv+garl_uav']['efficiency']:.3f})") in readme
    assert (f"(ψ {n['garl']['collection_ratio']:.3f} against {o['garl']['collection_ratio']:.3f}) "
            f"while the UGVs drive more ({n['garl']['drive_slots_per_ugv']:.1f} slots "
            f"against {o['garl']['drive_slots_per_ugv']:.1f})") in readme
    docs = _flat("docs/results.md")
    rows = {r["evaluated_on"]: r for r in json.loads(
        (res / "transfer-cpu-trainsh-map-seeds-120.json").read_text())["rows"]}
    k, u = rows["kaist"], rows["ucla-like"]
    assert (f"reach λ {k['lambda_transferred']['mean']:.2f} ± {k['lambda_transferred']['ci95']:.2f} "
            f"on `kaist`, transfer score {k['transfer_score']:.2f}") in docs
    assert (f"seed-paired {mean:+.2f} ± {half:.2f} above the one-layout runs, and "
            f"{u['transfer_score']:.2f} on `ucla-like`") in docs
    assert (f"(greedy UGVs with its UAVs {n['greedy_ugv+garl_uav']['efficiency']:.3f}, one layout "
            f"{o['greedy_ugv+garl_uav']['efficiency']:.3f}; its UGVs beside greedy UAVs "
            f"{n['garl_ugv+greedy_uav']['efficiency']:.3f}, one layout "
            f"{o['garl_ugv+greedy_uav']['efficiency']:.3f}, random {n['random']['efficiency']:.3f})") in docs


def _stay_row(scale: str, mask: str, values: list[float]) -> str:
    """A row of README's table of λ on `kaist` per seed, with mean ± 95 % interval."""
    from garl_warp.training.evaluation import interval

    mean, half = interval(values)
    cells = " | ".join(f"{v:.3f}" for v in values)
    return f"| {scale} | {mask} | {cells} | {mean:.3f} ± {half:.3f} |"


def test_readme_relative_memory_and_stay_mask_are_the_results():
    """README's runs with the relative memory scale, the λ on `kaist` of every many-layout
    run with and without the stay mask (each an `eval --set` JSON of that run's best.pt),
    and the swaps of the relative run of seed 0."""
    import json

    from garl_warp.bench.behaviour import format_behaviour
    from garl_warp.bench.learn_bench import format_transfer
    from garl_warp.training.evaluation import interval

    res = ROOT / "benchmarks" / "results"
    readme_raw = _kaist_raw()
    readme = _kaist_flat()
    mean_scale = json.loads((res / "learn-cpu-trainsh-map-seeds-120.json").read_text())
    rel = json.loads((res / "learn-cpu-trainsh-map-seeds-120-relative.json").read_text())
    assert rel["overrides"] == {"hidden": 32, "epochs": 4, "map_seeds": 120,
                                "ugv_memory_scale": "relative"}
    assert [r["seed"] for r in rel["runs"]] == [r["seed"] for r in mean_scale["runs"]] == [0, 1, 2]
    assert format_transfer(json.loads(
        (res / "transfer-cpu-trainsh-map-seeds-120-relative.json").read_text())) in readme_raw
    walls = " / ".join(f"{r['wall_s']:,.0f}" for r in rel["runs"])
    assert f"{walls} s" in readme
    stay = {}
    for name, learn in (("map-seeds-120", mean_scale), ("map-seeds-120-relative", rel)):
        values = []
        for run in learn["runs"]:
            e = json.loads((res / f"eval-kaist-{name}-seed{run['seed']}-stay.json").read_text())
            assert e["acting"] == {"ugv_stay_needs_release": True}
            assert e["map"] == "kaist" and e["trained_map"] == "kaist-like" and e["episodes"] == 50
            assert f"kaist-like__garl__{run['seed']}__" in e["checkpoint"]
            values.append(e["policies"]["garl"]["efficiency"]["mean"])
        stay[name] = values
    rows = [_stay_row("mean (ours)", "off", _on_kaist(mean_scale)),
            _stay_row("mean (ours)", "on", stay["map-seeds-120"]),
            _stay_row("relative", "off", _on_kaist(rel)),
            _stay_row("relative", "on", stay["map-seeds-120-relative"])]
    for row in rows:
        assert row in readme_raw, row
    for name, off, on in (("mean", _on_kaist(mean_scale), stay["map-seeds-120"]),
                          ("relative", _on_kaist(rel), stay["map-seeds-120-relative"])):
        mean, half = interval([b - a for a, b in zip(off, on, strict=True)])
        assert f"the mask adds {mean:+.3f} ± {half:.3f} λ to the {name} scale's runs" in readme
    diffs = [b - a for a, b in zip(_on_kaist(mean_scale), _on_kaist(rel), strict=True)]
    mean, half = interval(diffs)
    assert f"relative minus mean scale, seed-paired, {mean:+.3f} ± {half:.3f} λ" in readme
    assert min(diffs) > 0
    assert "{:+.2f}, {:+.2f} and {:+.2f})".format(*diffs) in readme
    there = json.loads((res / "transfer-cpu-trainsh-map-seeds-120-relative.json").read_text())
    trained = _row_on(there, "kaist")["lambda_trained_there"]
    best = interval(stay["map-seeds-120-relative"])[0]
    assert (f"reaches {best:.3f} on `kaist`, transfer score {best / trained['mean']:.2f}"
            in readme)
    s = rel["summary"]["garl"]
    assert f"final λ {_pm(s['final_efficiency'])}, `best.pt` {_pm(s['best_efficiency'])}" in readme
    with_mask = json.loads((res / "behaviour-cpu-transfer-kaist-relative-stay.json").read_text())
    without = json.loads((res / "behaviour-cpu-transfer-kaist-relative.json").read_text())
    before = json.loads((res / "behaviour-cpu-transfer-kaist-map-seeds-120.json").read_text())
    assert with_mask["acting"] == {"ugv_stay_needs_release": True} and "acting" not in without
    for d in (with_mask, without):
        assert "kaist-like__garl__0__" in d["checkpoint"] and d["map"] == "kaist"
        assert d["episodes"] == 50
    assert format_behaviour(with_mask) in readme_raw
    w, o, b = with_mask["policies"], without["policies"], before["policies"]
    ug = "garl_ugv+greedy_uav"
    assert (f"beside greedy UAVs its UGVs reach {w[ug]['efficiency']:.3f} with the mask and "
            f"{o[ug]['efficiency']:.3f} without (mean scale {b[ug]['efficiency']:.3f}) and drive "
            f"in {w[ug]['drive_slots_per_ugv']:.1f} and {o[ug]['drive_slots_per_ugv']:.1f} slots "
            f"(mean scale {b[ug]['drive_slots_per_ugv']:.1f}, greedy "
            f"{w['greedy']['drive_slots_per_ugv']:.1f})") in readme
    docs = _flat("docs/results.md")
    k = _row_on(there, "kaist")
    assert (f"reach λ {k['lambda_transferred']['mean']:.2f} ± {k['lambda_transferred']['ci95']:.2f} "
            f"on `kaist`, transfer score {k['transfer_score']:.2f}") in docs
    assert f"seed-paired {mean:+.2f} ± {half:.2f}), and {best:.2f} with the UGVs' own stop" in docs
    assert (f"beside greedy UAVs reach {w[ug]['efficiency']:.3f} (mean scale "
            f"{b[ug]['efficiency']:.3f};") in docs
    assert (f"release about as often as greedy's ({w['garl']['releases_per_ugv']:.2f} a UGV "
            f"against {w['greedy']['releases_per_ugv']:.2f}) and drive in "
            f"{w['garl']['drive_slots_per_ugv']:.1f} slots") in readme
    gu = "greedy_ugv+garl_uav"
    assert f"its UAVs ({w[gu]['efficiency']:.3f} from greedy's stops)" in readme
    assert abs(w[gu]['efficiency'] - b[gu]['efficiency']) < 0.15  # "about where ... were"


def test_readme_kaist_stops_inside_obstacles():
    """README's count of the real campus's stops where UAVs cannot take off."""
    import numpy as np
    from matplotlib.path import Path as Polygon

    from garl_warp import load_map

    from .conftest import shared_map

    shared_map("kaist")
    m = load_map("kaist")
    blocked = np.flatnonzero(~m.stop_free)
    kinds = []
    for b in blocked:
        (kind,) = {o.kind for o in m.obstacles if Polygon(o.ring).contains_point(m.stops.pos[b])}
        kinds.append(kind)
    assert all(load_map(n).stop_free.all() for n in ("kaist-like", "ucla-like"))
    assert (f"{len(blocked)} of the {m.num_stops} `kaist` stops lie inside obstacles "
            f"({kinds.count('boundary')} of them inside the boundary bands the ring road runs "
            f"along, {kinds.count('lake')} in the lake)") in _kaist_flat()


def test_readme_kaist_like_bands_stops_inside_obstacles():
    """README's average count of stops inside the bands of ``kaist-like-bands``."""
    import numpy as np

    from garl_warp import load_map

    maps = [load_map("kaist-like-bands", seed=s) for s in range(30)]
    blocked = np.mean([(~m.stop_free).sum() for m in maps])
    stops = np.mean([m.num_stops for m in maps])
    assert (f"them ({blocked:.1f} of {stops:.0f} stops on average over seeds 0-29; on the real "
            "`kaist` 30 of 85)") in _flat("README.md")


def test_readme_kaist_ring_statistics():
    """README's averages over the first 30 ``kaist-ring`` layouts (the banded ones share
    their roads and stops)."""
    import numpy as np

    from garl_warp import load_map
    from garl_warp.maps.geometry import polyline_length
    from garl_warp.maps.ring import RING

    n = RING["kaist-ring"].corners
    maps = [load_map("kaist-ring-bands", seed=s) for s in range(30)]
    stops = np.mean([m.num_stops for m in maps])
    km = np.mean([m.summary()["road_km"] for m in maps])
    ring = np.mean([sum(polyline_length(r) for r in m.roads[:n]) / 1000.0 for m in maps])
    blocked = np.mean([(~m.stop_free).sum() for m in maps])
    assert (f"Over seeds 0-29: {stops:.1f} stops and {km:.2f} km of road on average ({ring:.2f} km "
            f"of it the ring; real `kaist` 85 stops, 8.95 km), {blocked:.1f} stops inside the "
            "bands.") in _flat("README.md")


def test_readme_bands_runs_are_the_result():
    """README's runs on layouts with stops inside boundary bands, beside the relative-scale
    runs with the stay mask, and the swaps of its seed 0 on `kaist`."""
    import json

    from garl_warp.bench.behaviour import format_behaviour

    res = ROOT / "benchmarks" / "results"
    readme_raw = _kaist_raw()
    readme = _kaist_flat()
    bands, table = _population_transfer(
        "kaist-like-bands",
        {"hidden": 32, "epochs": 4, "map_seeds": 120, "ugv_memory_scale": "relative",
         "ugv_stop_free_input": True, "ugv_stay_needs_release": True})
    text, mean, half = _against_relative_stay(bands)
    assert text in readme
    assert f"(seed-paired {mean:+.3f} ± {half:.3f} λ)" in readme and mean < 0
    kl = _row_on(table, "kaist-like")
    assert (f"{kl['lambda_transferred']['mean']:.3f} against "
            f"{kl['lambda_trained_there']['mean']:.3f} for runs trained there") in readme
    s = bands["summary"]["garl"]
    assert f"final λ {_pm(s['final_efficiency'])}, `best.pt` {_pm(s['best_efficiency'])}. The" \
        in readme
    beh = json.loads((res / "behaviour-cpu-transfer-kaist-bands.json").read_text())
    assert beh["map"] == "kaist" and beh["episodes"] == 50
    assert format_behaviour(beh) in readme_raw
    text, mine, _ = _swaps_against_relative(beh)
    assert text in readme
    k = _row_on(table, "kaist")
    assert (f"λ {k['lambda_transferred']['mean']:.2f} ± {k['lambda_transferred']['ci95']:.2f} on "
            f"`kaist`, transfer score {k['transfer_score']:.2f}") in _flat("docs/results.md")
    assert f"their UGVs beside greedy UAVs {mine['ugv']['efficiency']:.3f}," in _flat("docs/results.md")


def test_readme_ring_runs_are_the_result():
    """README's runs on layouts shaped like the real campus (``kaist-ring``), beside the
    relative-scale runs with the stay mask, and the swaps of its seed 0 on `kaist`."""
    import json

    from garl_warp.bench.behaviour import format_behaviour

    res = ROOT / "benchmarks" / "results"
    readme_raw = _kaist_raw()
    readme = _kaist_flat()
    ring, table = _population_transfer(
        "kaist-ring",
        {"hidden": 32, "epochs": 4, "map_seeds": 120, "ugv_memory_scale": "relative",
         "ugv_stay_needs_release": True}, then=";")
    text, mean, half = _against_relative_stay(ring)
    assert text in readme
    assert f"(seed-paired {mean:+.3f} ± {half:.3f} λ, an interval that includes zero)" in readme
    assert abs(mean) < half
    s, ev = ring["summary"]["garl"], ring["eval"]
    rel = json.loads((res / "learn-cpu-trainsh-map-seeds-120-relative.json").read_text())
    assert (f"greedy {ev['greedy']['efficiency']['mean']:.3f}, random "
            f"{ev['random']['efficiency']['mean']:.3f}) final λ {_pm(s['final_efficiency'])}, "
            f"`best.pt` {_pm(s['best_efficiency'])}, normalised "
            f"{_pm(s['final_normalised_score'])}: below greedy there") in readme
    assert s["final_efficiency"]["mean"] + s["final_efficiency"]["ci95"] < ev["greedy"]["efficiency"]["mean"]
    assert f"(normalised {_pm(rel['summary']['garl']['final_normalised_score'])})" in readme
    beh = json.loads((res / "behaviour-cpu-transfer-kaist-ring.json").read_text())
    assert beh["map"] == "kaist" and beh["episodes"] == 50
    assert beh["acting"] == {"ugv_stay_needs_release": True}
    assert format_behaviour(beh) in readme_raw
    text, mine, rel = _swaps_against_relative(beh)
    assert f"{text}: both agent types lose" in readme
    assert all(mine[a]["efficiency"] < rel[a]["efficiency"] for a in ("ugv", "uav"))
    k = _row_on(table, "kaist")
    results = _flat("docs/results.md")
    assert (f"λ {k['lambda_transferred']['mean']:.2f} ± {k['lambda_transferred']['ci95']:.2f} on "
            f"`kaist`, transfer score {k['transfer_score']:.2f}") in results
    assert f"their UGVs beside greedy UAVs {mine['ugv']['efficiency']:.3f}," in results
    assert f"(normalised {s['final_normalised_score']['mean']:.2f})" in results


def test_readme_one_layout_relative_is_the_result():
    """README's one-layout runs with the relative memory scale beside those with ours."""
    import json

    from garl_warp.bench.learn_bench import format_transfer
    from garl_warp.training.evaluation import interval

    res = ROOT / "benchmarks" / "results"
    readme = _kaist_flat()
    one = json.loads((res / "learn-cpu-trainsh-kaist-like-transfer.json").read_text())
    rel = json.loads((res / "learn-cpu-trainsh-kaist-like-relative.json").read_text())
    assert rel["overrides"] == {"hidden": 32, "epochs": 4, "ugv_memory_scale": "relative"}
    assert one["overrides"] == {"hidden": 32, "epochs": 4}
    assert [r["seed"] for r in rel["runs"]] == [r["seed"] for r in one["runs"]] == [0, 1, 2]
    table = format_transfer(json.loads(
        (res / "transfer-cpu-trainsh-kaist-like-relative.json").read_text()))
    assert table in _kaist_raw()
    walls = " / ".join(f"{r['wall_s']:,.0f}" for r in rel["runs"])
    assert f"{walls} s" in readme
    assert (f"Per seed on `kaist` {_per_seed(rel)} against {_per_seed(one)} for the one-layout "
            "runs with our scale") in readme
    diffs = [b - a for a, b in zip(_on_kaist(one), _on_kaist(rel), strict=True)]
    mean, half = interval(diffs)
    assert f"(seed-paired {mean:+.3f} ± {half:.3f} λ)" in readme
    assert min(diffs) > 0 and mean - half < 0  # "every seed gains", "includes zero"
    s = rel["summary"]["garl"]
    assert f"final λ {_pm(s['final_efficiency'])}, `best.pt` {_pm(s['best_efficiency'])}" in readme


def test_readme_longer_budget_and_target_mask_are_the_result():
    """README's best recipe at twice the train.sh budget (its learning and transfer files,
    its `ucla-like` evaluations) and both masks at evaluation on every relative-scale
    many-layout run, recomputed from the result files; docs/results.md's summary of them."""
    import json

    from garl_warp.bench.learn_bench import format_transfer
    from garl_warp.training.evaluation import interval

    res = ROOT / "benchmarks" / "results"
    raw, readme, results = _kaist_raw(), _kaist_flat(), _flat("docs/results.md")

    def load(name: str) -> dict:
        return json.loads((res / name).read_text())

    def lam(name: str, policy: str = "garl") -> float:
        return load(name)["policies"][policy]["efficiency"]["mean"]

    def spm(xs: list[float]) -> str:
        m, h = interval(xs)
        return f"{m:+.3f} ± {h:.3f}"

    long = load("learn-cpu-2x-trainsh-map-seeds-240-relative-stay.json")
    assert long["overrides"] == {"hidden": 32, "epochs": 4, "map_seeds": 240,
                                 "ugv_memory_scale": "relative", "ugv_stay_needs_release": True}
    assert long["world_steps"] == 384000 and long["iterations"] == 240
    assert [r["seed"] for r in long["runs"]] == [0, 1, 2]
    assert all(r["population"] == 1 for r in long["runs"])
    assert " / ".join(f"{r['wall_s']:,.0f}" for r in long["runs"]) + " s" in readme
    table = load("transfer-cpu-2x-trainsh-map-seeds-240-relative-stay.json")
    assert format_transfer(table) in raw
    assert table["trained_there"]["kaist"]["world_steps"] * 2 == long["world_steps"]
    s = long["summary"]["garl"]
    rel = load("learn-cpu-trainsh-map-seeds-120-relative.json")["summary"]["garl"]
    assert (f"(final λ {_pm(s['final_efficiency'])}, `best.pt` {_pm(s['best_efficiency'])}, "
            f"normalised {_pm(s['final_normalised_score'])}, against "
            f"{_pm(rel['final_efficiency'])}, normalised {_pm(rel['final_normalised_score'])} "
            "for the relative-scale runs at 120 iterations)") in readme
    stay = _relative_stay_on_kaist()
    mine = _on_kaist(long)
    assert (f"per seed {_slashed(mine)} against {_slashed(stay)} at 120 iterations with the mask "
            f"(seed-paired {spm([a - b for a, b in zip(mine, stay, strict=True)])} λ)") in readme
    ucla = [load(f"eval-ucla-like-2x-map-seeds-240-seed{k}.json") for k in range(3)]
    assert all(u["map"] == "ucla-like" and u["episodes"] == 50 for u in ucla)
    lu = [u["policies"]["garl"]["efficiency"]["mean"] for u in ucla]
    m, h = interval(lu)
    assert f"λ {m:.3f} ± {h:.3f} (per seed {_slashed(lu)})" in readme
    both = {"ugv_stay_needs_release": True, "ugv_targets_need_release": True}
    short = [f"eval-kaist-map-seeds-120-relative-seed{k}-targets.json" for k in range(3)]
    longer = [f"eval-kaist-2x-map-seeds-240-seed{k}-targets.json" for k in range(3)]
    for name in short + longer:
        e = load(name)
        assert e["map"] == "kaist" and e["episodes"] == 50 and e["acting"] == both
    for label, base, files in (("120 iterations", stay, short), ("240 iterations", mine, longer)):
        for k, (a, name) in enumerate(zip(base, files, strict=True)):
            b = lam(name)
            assert f"| {label}, seed {k} | {a:.3f} | {b:.3f} | {b - a:+.3f} |" in raw
            assert b < a  # "Every one of the six runs loses with it"
    d120 = spm([lam(n) - a for a, n in zip(stay, short, strict=True)])
    d240 = spm([lam(n) - a for a, n in zip(mine, longer, strict=True)])
    assert f"(seed-paired, 120 iterations {d120} λ, 240 iterations {d240} λ)" in readme
    assert f"UGVs beside greedy UAVs: {lam(short[0], 'garl_ugv+greedy_uav'):.3f} (1.476" in readme
    k = table["rows"][0]
    assert (f"(normalised {s['final_normalised_score']['mean']:.2f}) and no higher on `kaist`: "
            f"λ {k['lambda_transferred']['mean']:.2f} ± {k['lambda_transferred']['ci95']:.2f}, "
            f"transfer score {k['transfer_score']:.2f}") in results


# The README's summary of every transfer recipe measured on `kaist` (docs/transfer.md has
# each in full): the row's label, then the transfer table whose `kaist` row it is, or the
# eval files (seed S) of runs evaluated on `kaist` apart from their training.
TRANSFER_SUMMARY = [
    ("`kaist-like`, one layout", "transfer-cpu-trainsh-kaist-like.json"),
    ("one layout, no stop coordinates (`ugv_stop_positions=false`)",
     "transfer-cpu-trainsh-kaist-like-nopos.json"),
    ("one layout, the authors' memory scale (`ugv_memory_scale=max`)",
     "transfer-cpu-trainsh-kaist-like-memory-max.json"),
    ("8 layouts (`map_seeds=8`; 2 seeds)", "transfer-cpu-trainsh-map-seeds-8.json"),
    ("`ucla-like`, one layout", "transfer-cpu-trainsh-ucla-like.json"),
    ("a new layout every iteration (`map_seeds=120`)", "transfer-cpu-trainsh-map-seeds-120.json"),
    ("one layout, relative memory scale", "transfer-cpu-trainsh-kaist-like-relative.json"),
    ("a new layout every iteration, relative scale",
     "transfer-cpu-trainsh-map-seeds-120-relative.json"),
    ("the same, evaluated with the stay mask (**the best so far**)",
     "eval-kaist-map-seeds-120-relative-seedS-stay.json"),
    ("`kaist-like-bands` layouts, stop-free input, relative scale, stay mask",
     "transfer-cpu-trainsh-kaist-like-bands.json"),
    ("`kaist-ring` layouts, relative scale, stay mask", "transfer-cpu-trainsh-kaist-ring.json"),
    ("a new layout every iteration, relative scale, stay mask, twice the budget",
     "transfer-cpu-2x-trainsh-map-seeds-240-relative-stay.json"),
    ("the best so far evaluated with both masks (`ugv_targets_need_release=true`)",
     "eval-kaist-map-seeds-120-relative-seedS-targets.json"),
    ("`kaist-mix` layouts (street grids and ring roads in turn), relative scale, stay mask",
     "transfer-cpu-trainsh-kaist-mix.json"),
    ("`ucla-like`, one layout, relative scale, stay mask", "transfer-cpu-trainsh-ucla-like-relative.json"),
    ("a new layout every iteration, relative scale, stay mask, 256 worlds per run on an H100 "
     "(21 iterations: its 4-minute cap)", "transfer-h100-transfer-kaist-like.json"),
    ("`ucla-like`, a new layout every iteration, relative scale, stay mask",
     "transfer-cpu-trainsh-ucla-like-many-relative.json"),
    ("`campus-mix` layouts (`kaist-like` and `ucla-like` in turn, f = 3), relative scale, stay mask",
     "transfer-cpu-trainsh-campus-mix.json"),
]


def _transfer_summary_row(label: str, name: str) -> str:
    """One row of the README's transfer summary, from its result files."""
    import json

    from garl_warp.training.evaluation import interval

    res = ROOT / "benchmarks" / "results"
    there = json.loads((res / "learn-cpu-trainsh-kaist.json").read_text())["summary"]["garl"]
    there = there["best_efficiency"]["mean"]
    if "seedS" in name:
        lam = [json.loads((res / name.replace("seedS", f"seed{s}")).read_text())
               ["policies"]["garl"]["efficiency"]["mean"] for s in range(3)]
        mean, half = interval(lam)
        runs, steps, score = len(lam), 192000, mean / there
    else:
        table = json.loads((res / name).read_text())
        row = _row_on(table, "kaist")
        runs = row["lambda_transferred"]["n"]
        mean, half = row["lambda_transferred"]["mean"], row["lambda_transferred"]["ci95"]
        # What the runs trained (a run stopped by max_minutes trains less than its budget).
        src = table["source"]
        steps, score = src.get("world_steps_trained", src["world_steps"]), row["transfer_score"]
    return (f"| {label} | {runs} | {steps:.1e} | {mean:.3f} ± {half:.3f} | {score:.3f} | "
            f"`{name}` |")


def test_readme_transfer_summary_is_the_result_files():
    """README's summary of every transfer recipe: each row's runs, budget, λ on `kaist` and
    transfer score are its result files' (λ trained there: the `kaist` runs' best.pt)."""
    import json

    readme = (ROOT / "README.md").read_text()
    head = "| trained on, with | runs | world-steps per run | λ on `kaist` | transfer score |"
    rows = readme[readme.index(head):].split("\n\n")[0].splitlines()[2:]
    assert rows == [_transfer_summary_row(label, name) for label, name in TRANSFER_SUMMARY]
    res = ROOT / "benchmarks" / "results"
    there = json.loads((res / "learn-cpu-trainsh-kaist.json").read_text())
    ev = json.loads((res / "transfer-cpu-trainsh-kaist-like.json").read_text())
    row = _row_on(ev, "kaist")
    learn = json.loads((res / "learn-cpu-trainsh-kaist-like-transfer.json").read_text())
    base = learn["transfer"]["kaist"]
    assert (f"the transfer score its mean over the `kaist` runs' "
            f"{there['summary']['garl']['best_efficiency']['mean']:.3f}; greedy reaches "
            f"{base['greedy']['efficiency']['mean']:.3f} there, random "
            f"{base['random']['efficiency']['mean']:.3f}") in _flat("README.md")
    assert row["lambda_trained_there"]["mean"] == there["summary"]["garl"]["best_efficiency"]["mean"]


def test_transfer_doc_mix_runs_are_the_result():
    """docs/transfer.md's runs on street grids and ring roads in turn (``kaist-mix``): its
    transfer table, the per-seed comparison with the relative-scale runs, the home score and
    seed 0's swaps."""
    import json

    from garl_warp.bench.behaviour import format_behaviour

    res = ROOT / "benchmarks" / "results"
    doc = _flat("docs/transfer.md")
    learn, table = _lone_transfer(
        "kaist-mix", "kaist-mix", {"hidden": 32, "epochs": 4, "map_seeds": 120,
                                   "ugv_memory_scale": "relative", "ugv_stay_needs_release": True})
    text, mean, half = _against_relative_stay(learn)
    assert f"{text} (seed-paired {mean:+.3f} ± {half:.3f} λ, an interval that includes zero)" in doc
    assert abs(mean) < half
    mu, ru = _on_ucla_beside_relative(table)
    assert f"`ucla-like` λ {mu} against {ru} for the relative runs" in doc
    assert _home_sentence(learn) in doc
    # Layout 0 of kaist-mix is kaist-like's: the home episodes are the kaist-like runs'.
    rel = json.loads((res / "learn-cpu-trainsh-map-seeds-120-relative.json").read_text())
    assert learn["eval"]["greedy"] == rel["eval"]["greedy"]
    k = _row_on(table, "kaist")
    assert (f"λ {k['lambda_transferred']['mean']:.2f} ± {k['lambda_transferred']['ci95']:.2f} on "
            f"`kaist`, transfer score {k['transfer_score']:.2f}") in _flat("docs/results.md")
    home = learn["summary"]["garl"]["final_normalised_score"]["mean"]
    assert f"normalised {home:.2f} at home" in _flat("docs/results.md")
    # Seed 0's swaps on kaist beside the relative run's seed 0.
    beh = json.loads((res / "behaviour-cpu-transfer-kaist-mix.json").read_text())
    assert beh["map"] == "kaist" and beh["episodes"] == 50 and beh["trained_map"] == "kaist-mix"
    assert beh["acting"] == {"ugv_stay_needs_release": True}
    assert "kaist-mix__garl__0__" in beh["checkpoint"]
    assert format_behaviour(beh) in (ROOT / "docs" / "transfer.md").read_text()
    # The same best.pt on the same episodes as the run's transfer evaluation (float32 there).
    assert abs(beh["policies"]["garl"]["efficiency"]
               - learn["runs"][0]["transfer"]["kaist"]["efficiency"]) < 1e-6
    text, mine, rel = _swaps_against_relative(beh)
    assert f"{text}: both agent types lose against the relative run's seed 0, by similar amounts" in doc
    loss = [rel[a]["efficiency"] - mine[a]["efficiency"] for a in ("ugv", "uav")]
    assert min(loss) > 0 and max(loss) < 1.5 * min(loss)


def _ucla_relative_text(learn: dict, base: dict, table: dict) -> str:
    """docs/transfer.md's sentence on the relative-scale `ucla-like` runs (``learn``) beside
    the mean-scale ones (``base``): per seed on `kaist`, their seed-paired difference, and
    the home scores of both."""

    mine, theirs = _on_kaist(learn), _on_kaist(base)
    mean, half = _paired(mine, theirs)
    k = _row_on(table, "kaist-like")
    s, b = learn["summary"]["garl"], base["summary"]["garl"]
    return (f"on `kaist` per seed {_slashed(mine)} against {_slashed(theirs)} with the mean "
            f"scale (seed-paired "
            f"{mean:+.3f} ± {half:.3f} λ); on `kaist-like` {_pm(k['lambda_transferred'])}, transfer "
            f"score {k['transfer_score']:.3f}. At home final λ {_pm(s['final_efficiency'])}, "
            f"`best.pt` {_pm(s['best_efficiency'])} (mean scale: {_pm(b['final_efficiency'])}, "
            f"{_pm(b['best_efficiency'])})")


def test_transfer_doc_ucla_relative_runs_are_the_result():
    """docs/transfer.md's `ucla-like` runs with the relative scale: its transfer table and
    its sentence beside the mean-scale `ucla-like` runs."""
    import json

    res = ROOT / "benchmarks" / "results"
    learn, table = _lone_transfer(
        "ucla-like-relative", "ucla-like",
        {"hidden": 32, "epochs": 4, "ugv_memory_scale": "relative", "ugv_stay_needs_release": True})
    base = json.loads((res / "learn-cpu-trainsh-ucla-like.json").read_text())
    assert learn["eval"]["greedy"] == base["eval"]["greedy"]
    assert _ucla_relative_text(learn, base, table) in _flat("docs/transfer.md")
    k = _row_on(table, "kaist")
    then = json.loads((res / "transfer-cpu-trainsh-ucla-like.json").read_text())
    k0 = _row_on(then, "kaist")
    assert (f"λ {k['lambda_transferred']['mean']:.2f} ± {k['lambda_transferred']['ci95']:.2f} on "
            f"`kaist`, transfer score {k['transfer_score']:.2f} "
            f"(`transfer-cpu-trainsh-ucla-like-relative.json`; the mean scale's "
            f"{k0['transfer_score']:.2f})") in _flat("docs/results.md")


def test_readme_gpu_sweep_numbers_are_its_records():
    """README's account of the sweep on an H100 and then an H200 (rates, progress,
    finished pieces, MADDPG's collapse, the two whole grids' choices) is its records', and
    the committed pieces are the ones the last call had finished."""
    import json

    from garl_warp.bench import tune

    res = ROOT / "benchmarks" / "results"
    h100, h200 = (json.loads((res / f"{c}-tune-sweep-2026-12-22.json").read_text())
                  for c in ("h100", "h200"))
    readme = _flat("README.md")
    assert "H100" in h100["card"] and "H200" in h200["card"]
    assert h100["commit"] in readme and h200["commit"] in readme
    pops = [p["world_steps_per_s_in_all"] for p in h100["calls"][-1]["pieces"].values()
            if "runs" in p]
    assert len(pops) == 6
    lines = [sum(p["world_steps_per_s_in_all"] for p in c["pieces"].values() if "runs" in p)
             for c in h200["calls"][1:]]
    assert (f"summed to {sum(pops):.2e} world-steps/s on the H100 and to {lines[0]:.2e} and "
            f"{lines[1]:.2e} in the H200's second and third runs").replace("e+04", "e4") in readme
    busy = [u for c in h200["calls"] for u in c["gpu_utilization_percent_samples"][1:] if u > 50]
    assert f"the H200 {min(busy)}-{max(busy)} % busy while they ran" in readme
    walls = []
    for c in h200["calls"][1:]:
        ps = [p for p in c["pieces"].values() if "runs" in p]
        assert len(ps) == 6
        walls.append(_wall_rate(ps))
    assert (f"was {walls[0]:.1e} and {walls[1]:.1e} world-steps/s together".replace("e+03", "e3")
            in readme)
    total = 6 * 12 * 192_000  # six population methods x 12 runs at the train.sh budget
    assert (f"their {total:.2e} world-steps need {total / max(walls) / 60:.0f}-"
            f"{total / min(walls) / 60:.0f} minutes of one card").replace("e+07", "e7") in readme
    last = h200["calls"][-1]["pieces"]
    at = {n: p["iteration"] for n, p in last.items() if "runs" in p}
    assert at["garl"] == 96 and at["cubicmap"] == 72 and last["ic3net"]["finished"]
    assert all(at[m] == 120 and not last[m]["finished"] for m in ("dgn", "gam", "gat"))
    assert "GARL at 96, CubicMap at 72" in readme
    # MADDPG's finished pieces are kept apart: the sweep has since moved to another recipe.
    later = [p for f in ("h100-tune-sweep-2026-12-23.json", "h200-tune-sweep-2026-12-23.json",
                         "h200-tune-sweep-2026-12-24.json")
             for p in json.loads((res / f).read_text())["pieces_finished_after"]]
    kept = sorted(f.stem for f in (res / "tune-cuda-trainsh").glob("*.json") if f.stem not in later)
    apart = sorted(f.stem for f in (res / "tune-cuda-trainsh-maddpg-first-recipe").glob("*.json"))
    assert sorted(kept + apart) == h200["calls"][-1]["pieces_finished_after"]
    assert all(k.startswith("maddpg") for k in apart) and len(apart) == 2
    assert sum(k.startswith("ae-comm") for k in kept) == 6 and "ic3net" in kept
    cards = sorted(json.loads((res / "tune-cuda-trainsh" / f"{k}.json").read_text())["machine"]["gpu"]
                   for k in kept if k.startswith("ae-comm"))
    assert [cards.count(c) for c in sorted(set(cards))] == [3, 3]
    assert ("finished AE-Comm's 6 settings (3 on each card; training code the same at both "
            "commits), IC3Net's whole grid and 2 of MADDPG's 6 settings") in readme
    mb = h200["population_run_folder_mb"].values()
    assert f"GARL's and CubicMap's too ({min(mb)}-{max(mb)} MB each, too large to keep)" in readme
    paths = [str(res / "tune-cuda-trainsh" / f"{k}.json") for k in kept] + [
        str(res / "tune-cuda-trainsh-maddpg-first-recipe" / f"{k}.json") for k in apart]
    for p in paths:
        piece = json.loads(Path(p).read_text())
        assert piece["device"].startswith("cuda") and piece["methods"] and piece["world_steps"] == 192_000
    sweep = tune.combine(paths)
    md = sweep["methods"]["maddpg"]
    tail = [x for r in md["runs"] for x in r["curve"]["efficiency"][-5:]]
    assert f"trains at λ {min(tail):.2f}-{max(tail):.2f} with exploration" in readme
    assert all(r["final"]["efficiency"] == 0 for r in md["runs"])
    assert f"at most {max(r['best']['efficiency'] for r in md['runs']):.3f})" in readme
    assert {r["config"]["maddpg"]["buffer_episodes"] for r in md["runs"]} == {8192}
    assert {r["config"]["maddpg"]["ugv_entropy"] for r in md["runs"]} == {0.1}
    # The sweep's recipe for MADDPG now is the one measured above random on the CPU.
    gpu = (ROOT / "benchmarks" / "gpu.sh").read_text()
    cpu = json.loads((res / "learn-cpu-trainsh-maddpg-ugv-entropy-0.5.json").read_text())
    recipe = {k: v for k, v in cpu["overrides"].items()
              if k.startswith("maddpg.") and k != "maddpg.uav_noise"}  # the noise is swept
    mine = gpu[gpu.index("${TUNE_MADDPG_SET:-"):]
    mine = " ".join(mine[:mine.index("})")].split())
    for k, v in recipe.items():
        assert f"--set {k}={str(v).lower()}" in mine, k
    assert "--set maddpg.batch_size=256" in mine  # the CPU's default, a card's is 1024
    # The part's default TUNE_SET is what the committed pieces ran with, or the next
    # machine's pieces would not combine with them.
    tset = gpu[gpu.index("${TUNE_SET:-") + len("${TUNE_SET:-"):]
    tset = dict(x.strip().split("=", 1) for x in tset[:tset.index("}")].split("--set")[1:])
    for p in paths:
        piece = json.loads(Path(p).read_text())["overrides"]
        assert {k: str(v) for k, v in piece.items() if not k.startswith("maddpg.")} == tset, p
    for m in ("ae-comm", "ic3net"):
        rec = sweep["methods"][m]
        assert len(rec["settings"]) == 6 and rec["chosen"] == {"lr_ugv": 3e-3, "lr_uav": 3e-3,
                                                              "ent_coef": 0.01}
        assert _pm(_chosen_score(rec)) in readme, m


def test_readme_dgn_sweep_is_its_record():
    """README's account of DGN's sweep on an H100 (pieces, rate, choice) is its record's and
    its pieces', and the committed pieces are the ones that call finished."""
    import json

    from garl_warp.bench import tune

    res = ROOT / "benchmarks" / "results"
    rec = json.loads((res / "h100-tune-sweep-2026-12-23.json").read_text())
    readme = _flat("README.md")
    assert "H100" in rec["card"] and f"commit {rec['commit']}, one call" in readme
    (call,) = rec["calls"]
    ps = call["pieces"].values()
    assert all(p["finished"] for p in ps) and len(ps) == 3
    assert rec["pieces_finished_after"] == ["dgn-1e-3", "dgn-3e-3", "dgn-3e-4"]
    paths = [res / "tune-cuda-trainsh" / f"{k}.json" for k in rec["pieces_finished_after"]]
    assert all(json.loads(p.read_text())["machine"]["gpu"] == rec["card"] for p in paths)
    walls = _wall_rate(ps)
    slowest = max(p["piece_seconds"] for p in ps)
    busy = [u for u in call["gpu_utilization_percent_samples"] if u > 50]
    assert (f"all three finished, the slowest in {slowest} s, their 12 runs' wall-clock progress "
            f"{walls:.1e} world-steps/s together (the H100 {min(busy)}-{max(busy)} % busy)"
            ).replace("e+04", "e4") in readme
    sweep = tune.combine([str(p) for p in paths])["methods"]["dgn"]
    assert len(sweep["settings"]) == 6
    assert sweep["chosen"] == {"lr_ugv": 1e-3, "lr_uav": 1e-3, "ent_coef": 0.003}
    b = _chosen_score(sweep)
    assert f"DGN chooses lr 1e-3 with c_2 0.003 (`best.pt` normalised score {_pm(b)}" in readme


def test_readme_h200_sweep_is_its_record():
    """README's account of the H200's three sweep calls (pieces, rates, choices) is its
    record's and its pieces'; the combined sweep is those pieces combined, and the registry
    holds the choice of every method whose grid is whole."""
    import json

    from garl_warp.bench import tune
    from garl_warp.models import registry

    res = ROOT / "benchmarks" / "results"
    rec = json.loads((res / "h200-tune-sweep-2026-12-23.json").read_text())
    readme = _flat("README.md")
    assert rec["card"] == "NVIDIA H200" and f"(commit {rec['commit']}," in readme
    paths = [res / "tune-cuda-trainsh" / f"{k}.json" for k in rec["pieces_finished_after"]]
    assert all(json.loads(p.read_text())["machine"]["gpu"] == rec["card"] for p in paths)
    one, two, three = rec["calls"]
    slow, rate, busy = [], [], []
    for call in (one, two):
        ps = call["pieces"].values()
        assert len(ps) == 6 and all(p["finished"] and p["runs"] == 4 for p in ps)
        slow.append(max(p["piece_seconds"] for p in ps))
        rate.append(_wall_rate(ps))
        u = [x for x in call["gpu_utilization_percent_samples"] if x > 50]
        busy.append(f"{min(u)}-{max(u)}")
    assert (f"all finished, the slowest in {slow[0]} and {slow[1]} s, each call's 24 runs "
            f"{rate[0]:.2e} and {rate[1]:.2e} world-steps/s together (the H200 {busy[0]} and "
            f"{busy[1]} % busy)").replace("e+04", "e4") in readme
    done = [p for p in three["pieces"].values() if p["finished"]]
    assert len(done) == 6 and len(three["pieces"]) == 12
    assert (f"MADDPG's first six per-seed pieces finished in {min(p['piece_seconds'] for p in done)}-"
            f"{max(p['piece_seconds'] for p in done)} s each") in readme
    assert all(p["iteration"] < 120 for p in three["pieces"].values() if not p["finished"])
    # The combined sweep: every committed piece, the curves left out.
    pieces = sorted(str(p) for p in (res / "tune-cuda-trainsh").glob("*.json"))
    kept = json.loads((res / "tune-cuda-trainsh.json").read_text())
    assert json.loads(json.dumps(tune.without_curves(tune.combine(pieces)))) == kept
    names = {"cubicmap": "CubicMap", "gam": "GAM", "gat": "GAT", "garl": "GARL"}
    for m, rec_m in kept["methods"].items():
        b = _chosen_score(rec_m)
        if m in names:
            c = rec_m["chosen"]
            assert f"{names[m]} " in readme and f"c_2 {c['ent_coef']:g} ({_pm(b)})" in readme, m
            lr = f"{c['lr_ugv']:.0e}".replace("e-0", "e-")
            assert f"lr {lr} with c_2 {c['ent_coef']:g} ({_pm(b)})" in readme, m
    # The registry: every method, each from its whole grid.
    whole_grids = {m for m, r in kept["methods"].items() if len(r["settings"]) == 6}
    assert set(registry.TUNED) == whole_grids == set(kept["methods"]) and "maddpg" in whole_grids
    assert all(path == "benchmarks/results/tune-cuda-trainsh.json" for _, path in registry.TUNED.values())


def test_readme_maddpg_sweep_is_its_record_and_its_tuned_row_the_recipe_row():
    """README's account of the H200 calls that finished MADDPG's grid is their record's and
    the pieces'; its choice is the configuration the CPU recipe row trained with, so that
    row is its --tuned row, as README and its MADDPG section say."""
    import json
    from dataclasses import asdict

    from garl_warp.models import registry
    from garl_warp.training.config import TrainConfig

    res = ROOT / "benchmarks" / "results"
    rec = json.loads((res / "h200-tune-sweep-2026-12-24.json").read_text())
    readme = _flat("README.md")
    first, second = rec["calls"]
    cut, done = first["pieces"].values(), second["pieces"].values()
    assert len(cut) == len(done) == 6 and not any(p["finished"] for p in cut)
    assert all(p["finished"] and p["iteration"] == 120 for p in done)
    at = sorted({p["iteration"] for p in cut})
    secs = [p["seconds"] for p in cut]
    u = [x for x in first["gpu_utilization_percent_samples"] if x > 50]
    assert (f"(commit {rec['commit']}, `benchmarks/results/h200-tune-sweep-2026-12-24.json`") in readme
    assert (f"reached iteration {at[0]} at {min(secs)}-{max(secs)} s (the H200 {min(u)}-{max(u)} % busy;"
            ) in readme and len(at) == 1
    pieces = {k: json.loads((res / "tune-cuda-trainsh" / f"{k}.json").read_text())
              for k in rec["pieces_finished_after"]}
    cont = sorted({r["continued_from_iteration"] for p in pieces.values()
                   for r in p["methods"]["maddpg"]["runs"]})
    assert f"the iteration it was in, {cont[0]} or {cont[-1]})" in readme and len(cont) == 2
    walls = [p["seconds"] for p in done]
    assert f"finished all six in {min(walls)}-{max(walls)} s of training" in readme
    assert all(p["machine"]["gpu"] == rec["card"] for p in pieces.values())
    md = json.loads((res / "tune-cuda-trainsh.json").read_text())["methods"]["maddpg"]
    assert len(md["settings"]) == 6
    assert md["chosen"] == {"maddpg.lr_actor": 1e-3, "maddpg.lr_critic": 1e-3, "maddpg.uav_noise": 0.3}
    b = _chosen_score(md)
    assert (f"MADDPG chooses lr 1e-3 with noise 0.3 (`best.pt` normalised score {_pm(b)} "
            "over 2 seeds)") in readme
    lr3 = sorted(s["best_normalised_score"]["mean"] for s in md["settings"]
                 if s["setting"]["maddpg.lr_actor"] == 3e-3)
    assert f"both lr 3e-3 settings score about zero ({lr3[0]:.3f} and {lr3[1]:.3f})" in readme
    assert max(s["best_normalised_score"]["mean"] for s in md["settings"]) == b["mean"]
    assert f"the best mean `best.pt` score of any setting is {b['mean']:.3f} (2 seeds)" in readme
    # The --tuned configuration is the one every run of the recipe row trained with.
    row = json.loads((res / "learn-cpu-trainsh-maddpg-ugv-entropy-0.5.json").read_text())
    tuned = TrainConfig(method="maddpg", **{k: v for k, v in row["overrides"].items()
                                            if "." not in k and k != "max_minutes"})
    for k, v in registry.get_method("maddpg").tuned.items():
        setattr(tuned.maddpg, k.split(".", 1)[1], v)
    # (a field added since the row ran, e.g. ugv_entropy_final, counts at its default)
    want, default = asdict(tuned.maddpg), asdict(TrainConfig(method="maddpg").maddpg)
    for run in row["runs"]:
        got = run["config"]["maddpg"]
        assert set(got) <= set(want) and {k: got.get(k, default[k]) for k in want} == want
        assert run["config"]["hidden"] == tuned.hidden and run["config"]["epochs"] == tuned.epochs
        assert run["iterations"] == row["iterations"] == 120  # max_minutes did not cut it
    s = row["summary"]["maddpg"]
    assert (f"its `--tuned` row is the recipe row of its section: normalised score "
            f"{_pm(s['final_normalised_score'])}, λ {_pm(s['final_efficiency'])}") in readme
    # the IPPO methods' choices in the same sweep, on the same measure
    sweep = json.loads((res / "tune-cuda-trainsh.json").read_text())["methods"]
    ippo = [next(s for s in r["settings"] if s["setting"] == r["chosen"])["best_normalised_score"]["mean"]
            for m, r in sweep.items() if m != "maddpg"]
    assert len(ippo) == 7 and f"choice in the same sweep scores at least {min(ippo):.3f}." in readme
    # the continuation is said to be inexact because the sweep kept no replay in its checkpoints
    assert all(not p["methods"]["maddpg"]["runs"][0]["config"]["maddpg"]["checkpoint_replay"]
               for p in pieces.values())
    left = sorted({120 - c for c in cont})
    assert f"each run's last {left[0]}-{left[-1]} of 120 iterations drew from a replay refilled" in readme


def test_readme_gpu_numbers_are_the_h200_record():
    """README's H200 numbers (Benchmarks, Reliability) are those of its record."""
    import json

    rec = json.loads((ROOT / "benchmarks" / "results" / "h200-2026-12-15.json").read_text())
    readme = _flat("README.md")
    env = {(r["backend"], r["worlds"]): r["world_steps_per_s"] for r in rec["env"]}
    graph = env[("warp+graph", 65536)]
    assert f"steps {graph:.1e} world-steps/s at 65,536 worlds".replace("e+07", "e7") in readme
    assert (f"({graph / env[('torch', 65536)]:.0f}× the torch backend at 65,536 worlds, "
            f"{graph / env[('numpy', 1)]:.1e}× the NumPy reference at the one world it was run "
            "with)").replace("e+05", "e5") in readme
    assert f"{1024 / env[('warp+graph', 1024)] * 1e6:.0f} µs per step at 1,024 worlds" in readme
    (garl,) = [r for r in rec["train"] if r["method"] == "garl"]
    assert (f"one GARL training run {garl['world_steps_per_s']:.1e} world-steps/s at "
            f"{garl['worlds']:,} worlds").replace("e+04", "e4") in readme
    (soak,) = rec["soak"]
    assert soak["ok"] and soak["resident"]["flat"]
    assert not any(soak["violations"].values())
    assert (f"--soak-worlds {soak['worlds']}`; `benchmarks/results/h200-2026-12-15.json`): "
            f"{soak['world_steps']:,} world-steps ({soak['episodes']} episodes, "
            f"{soak['episodes_finished']:,} finished world-episodes) in {soak['seconds']:.1f} s, "
            f"0 violations of every check, resident memory drift "
            f"+{soak['resident']['drift_bytes'] // 1024} KiB (flat)") in readme


def test_transfer_doc_h100_runs_are_the_result():
    """docs/transfer.md's runs on an H100 (the best recipe with 256 worlds per run): the
    transfer table, the iterations the cap left, the per-seed comparison, home and swaps."""
    import json

    from garl_warp.bench.behaviour import format_behaviour
    from garl_warp.bench.learn_bench import format_transfer
    from garl_warp.training.evaluation import interval

    res = ROOT / "benchmarks" / "results"
    raw = (ROOT / "docs" / "transfer.md").read_text()
    doc = _flat("docs/transfer.md")
    learn = json.loads((res / "learn-h100-transfer-kaist-like.json").read_text())
    assert learn["device"] == "cuda" and learn["worlds"] == 256 and learn["map"] == "kaist-like"
    assert "H100" in learn["runs"][0]["device"]
    assert learn["overrides"] == {"hidden": 32, "epochs": 4, "max_minutes": 4.0, "map_seeds": 120,
                                  "ugv_memory_scale": "relative", "ugv_stay_needs_release": True}
    assert [r["seed"] for r in learn["runs"]] == [0, 1, 2] and learn["transfer_maps"] == [
        "kaist", "ucla-like"]
    table = json.loads((res / "transfer-h100-transfer-kaist-like.json").read_text())
    assert format_transfer(table) in raw
    r0 = learn["runs"][0]
    it = r0["iterations"]
    assert all(r["iterations"] == it < learn["iterations"] for r in learn["runs"])
    assert table["source"]["world_steps_trained"] == r0["world_steps"] == it * 256 * 100
    assert (f"after {it} of the 120 iterations ({r0['world_steps']:,} world-steps each, "
            f"{r0['wall_s'] / it:.1f} s an iteration), so they met {it} layouts") in doc
    assert f"(about {120 * r0['wall_s'] / it / 60:.0f} minutes at this speed: 120 × " \
           f"{r0['wall_s'] / it:.1f} s)" in doc
    text, mean, half = _against_relative_stay(learn)
    assert f"{text} (seed-paired {mean:+.3f} ± {half:.3f} λ, an interval that includes zero)" in doc
    assert abs(mean) < half
    k = _row_on(table, "kaist")["lambda_transferred"]
    assert (f"(± {k['ci95']:.3f} against the CPU runs' ± "
            f"{interval(_relative_stay_on_kaist())[1]:.3f})") in doc
    h = _at_home(learn)
    assert (f"At home (greedy {h['greedy']}, random {h['random']} on the card) final λ "
            f"{h['final']}, normalised {h['normalised']} (the CPU runs at 120 iterations: "
            f"normalised {h['relative']})") in doc
    beh = json.loads((res / "behaviour-h100-transfer-kaist-like.json").read_text())
    assert beh["map"] == "kaist" and beh["episodes"] == 50 and "seed-0/best.pt" in beh["checkpoint"]
    assert format_behaviour(beh) in raw
    assert (f"the policy's λ there {beh['policies']['garl']['efficiency']:.3f}, where the card's "
            f"evaluation gave {r0['transfer']['kaist']['efficiency']:.3f}") in doc
    stext, mine, relb = _swaps_against_relative(beh)
    assert f"{stext}: its UGVs do better than the CPU run's, its UAVs worse" in doc
    assert mine["ugv"]["efficiency"] > relb["ugv"]["efficiency"]
    assert mine["uav"]["efficiency"] < relb["uav"]["efficiency"]


def test_benchmarks_doc_h100_population_is_the_record():
    """docs/benchmarks.md's reading of the H100 population record: aggregate, ratio, update
    shares, memory per world beside the trainer's estimate, the lone run and the CPU check."""
    import json
    import math

    from garl_warp.maps import load_map
    from garl_warp.training import run
    from garl_warp.training.config import TrainConfig

    res = ROOT / "benchmarks" / "results"
    doc = _flat("docs/benchmarks.md")
    rec = json.loads((res / "h100-2026-12-21.json").read_text())
    pop = {r["population"]: r for r in rec["population"] if r["runner"] == "population"}
    (alone,) = [r for r in rec["population"] if r["runner"] == "alone"]
    assert all(r["worlds_per_run"] == 1024 and r["method"] == "garl" for r in rec["population"])
    e = lambda x, d: f"{x:.{d}e}".replace("e+0", "e")  # noqa: E731
    r8 = pop[8]
    assert (f"8 runs of 1,024 worlds train at {e(r8['aggregate_world_steps_per_s'], 1)} world-steps/s "
            f"in all, {r8['aggregate_world_steps_per_s'] / alone['aggregate_world_steps_per_s']:.1f}× "
            f"one run alone, in {r8['wall_ratio_vs_one']:.2f}× its wall time per iteration") in doc
    assert (f"The update is {r8['update_share'] * 100:.0f} % of an iteration in a population "
            f"({alone['update_share'] * 100:.0f} % alone)") in doc
    m = load_map("kaist-like")
    counted = run.bytes_per_world(TrainConfig(), m.num_stops, m.num_sensors, True) / run.PEAK_OVER_BUFFERS
    assert (f"peaks at {pop[1]['peak_mem_bytes'] / 1e9:.1f} GB, about "
            f"{pop[1]['peak_mem_bytes'] / 1024 / 1e6:.1f} MB per world, where "
            f"`training.run.bytes_per_world` counted {counted / 1e6:.1f} MB") in doc
    ratios = {r["runner"] + str(r["population"]): r["peak_mem_bytes"] / (
        r["worlds_per_run"] * r["population"]) / counted for r in rec["population"]}
    # The estimate covers every peak measured, and by no more than the largest of them.
    assert run.PEAK_OVER_BUFFERS == math.ceil(max(ratios.values()) * 10) / 10
    lo = min(v for k, v in ratios.items() if k.startswith("pop"))
    assert (f"(`training.run.PEAK_OVER_BUFFERS`, {run.PEAK_OVER_BUFFERS}: "
            f"{ratios['alone1']:.1f} alone, {lo:.1f}-{max(ratios.values()):.1f} in populations)") in doc
    assert f"**One run alone**: {e(alone['aggregate_world_steps_per_s'], 2)} world-steps/s" in doc
    old, new = (json.loads((res / f"train-cpu-64w-{c}.json").read_text()) for c in ("78bc609", "4b385c1"))
    assert old["machine"]["git_commit"].startswith("78bc609")
    assert new["machine"]["git_commit"].startswith("4b385c1")
    (o,), (n,) = old["records"], new["records"]
    assert o["worlds"] == n["worlds"] == 64 and n["world_steps_per_s"] > o["world_steps_per_s"]
    assert (f"{n['world_steps_per_s']:.0f} world-steps/s against {o['world_steps_per_s']:.0f}") in doc
    t = rec["tests"]
    assert len(t["cuda_passed"]) == 3 and len(t["failed"]) == 5
    readme = _flat("README.md")
    assert (f"GARL at 1,024 worlds per run: {e(alone['aggregate_world_steps_per_s'], 2)} world-steps/s "
            f"alone, {e(r8['aggregate_world_steps_per_s'], 1)} in all for 8 runs in one process "
            f"({r8['wall_ratio_vs_one']:.2f}× one run's wall time per iteration, "
            f"{r8['update_share'] * 100:.0f} % of it in the update)") in readme


def test_benchmarks_doc_lone_direct_is_its_result():
    """docs/benchmarks.md's `lone_direct` numbers are its result file's, and the rollout's
    slot times beside it are the H100 and H200 records'."""
    import json

    res = ROOT / "benchmarks" / "results"
    doc = _flat("docs/benchmarks.md")
    d = json.loads((res / "lone-direct-cpu-2core.json").read_text())
    assert all(r["overrides"].get("lone_direct") == "True" for r in d["direct"])
    assert not any("lone_direct" in r["overrides"] for r in d["vmap"])
    assert all(r["worlds"] == 16 and r["iterations"] == 4 for r in d["direct"] + d["vmap"])

    assert (f"the rollout takes {_each(d['direct'], 'rollout_s', '.2f')} s where vmap takes "
            f"{_each(d['vmap'], 'rollout_s', '.2f')} s, {_each(d['direct'], 'world_steps_per_s', '.0f')} "
            f"world-steps/s against {_each(d['vmap'], 'world_steps_per_s', '.0f')}") in doc
    assert max(r["rollout_s"] for r in d["direct"]) < min(r["rollout_s"] for r in d["vmap"])
    h100 = json.loads((res / "h100-2026-12-21.json").read_text())
    (alone,) = [r for r in h100["population"] if r["runner"] == "alone"]
    h200 = [r for r in json.loads((res / "h200-2026-12-15.json").read_text())["train"]
            if r["method"] == "garl"][0]
    # Seconds per slot of the rollout: the H100's lone run (share of its iteration) and the
    # H200's (bench train's rollout_s is per iteration), 100 slots an iteration.
    slot = alone["wall_s_per_iteration"] * alone["rollout_share"] / 100
    assert alone["worlds_per_run"] == 1024 and h200["worlds"] == 2048
    assert (f"({slot * 1e3:.0f} ms at 1,024 worlds here, {h200['rollout_s'] / 100 * 1e3:.1f} ms "
            "at 2,048 on the H200)") in doc


def test_benchmarks_doc_h200_update_steps_are_the_records():
    """docs/benchmarks.md's H200 section: the steps table is generated from its record, and
    each throughput its reading quotes (one run at 2,048 / 4,096 / 8,192 worlds, with and
    without autocast, the population of 8, the CPU pairs) is the record's."""
    import json

    from garl_warp.bench.gpu_record import steps_markdown
    from garl_warp.training.config import TrainConfig

    res = ROOT / "benchmarks" / "results"
    text = (ROOT / "docs" / "benchmarks.md").read_text()
    doc = _flat("docs/benchmarks.md")
    blocks = re.findall(r"<!-- steps-record (\S+) .*?-->\n(.*?)<!-- /steps-record -->", text, re.S)
    assert blocks
    for path, body in blocks:
        assert body == steps_markdown(json.loads((ROOT / path).read_text())), path
    rec = json.loads((res / "h200-2026-12-21.json").read_text())
    fast = {"lone_direct": "True", "minibatch_width": "tight"}
    # The fast settings the section reads are the defaults now.
    assert TrainConfig().lone_direct and TrainConfig().minibatch_width == "tight"

    def one(worlds: int, **extra) -> str:
        (r,) = [r for r in rec["train"] if r["worlds"] == worlds and r["overrides"] == extra]
        return _g3(r["world_steps_per_s"])

    assert (f"{one(2048, **fast)} world-steps/s at 2,048 worlds with the new defaults (the old "
            f"defaults on the same code {one(2048)}), {one(4096, **fast)} at 4,096 and "
            f"{one(8192, **fast)} at 8,192") in doc
    assert (f"without it (`amp=False`) {one(2048, **fast, amp='False')} and "
            f"{one(4096, **fast, amp='False')}") in doc
    (r8,) = [r for r in rec["population"] if r["population"] == 8]
    assert f"R = 8 trains {_g3(r8['aggregate_world_steps_per_s'])}" in doc
    best = max(r["world_steps_per_s"] for r in rec["train"])
    assert r8["aggregate_world_steps_per_s"] < best and round(1e6 / best) == 14
    assert "a factor ~14 short" in doc
    cpu = json.loads((res / "defaults-cpu-2core.json").read_text())
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert (f"one GARL run trains {one(2048, **fast)} world-steps/s at 2,048 worlds and "
            f"{one(8192, **fast)} at 8,192; 8 runs of 1,024 worlds in one process "
            f"{_g3(r8['aggregate_world_steps_per_s'])} in all") in readme
    cfg = {"hidden": "32", "epochs": "4"}
    assert all(r["overrides"] == {**cfg, "minibatch_width": "tight", "lone_direct": "True"}
               for r in cpu["fast"])
    assert all(r["overrides"] == {**cfg, "minibatch_width": "fixed", "lone_direct": "False"}
               for r in cpu["exact"])

    assert (f"the new defaults train {_each(cpu['fast'], 'world_steps_per_s', '.0f')} world-steps/s "
            f"against {_each(cpu['exact'], 'world_steps_per_s', '.0f')}, the update taking "
            f"{_each(cpu['fast'], 'update_s', '.2f')} s against "
            f"{_each(cpu['exact'], 'update_s', '.2f')} s") in doc


def test_benchmarks_doc_loop_population_is_its_record():
    """docs/benchmarks.md's run-by-run population section quotes its record's ratios and
    speeds, and the vmap ratios beside them are the H200 record's."""
    import json

    res = ROOT / "benchmarks" / "results"
    doc = _flat("docs/benchmarks.md")
    rec = json.loads((res / "h100-loop-2026-12-21.json").read_text())
    rows = {(r["runner"], r["population"], r["worlds_per_run"]): r for r in rec["population"]}
    assert all(r["overrides"] == {"population_calls": "loop"} for r in rows.values())
    a4, p2 = rows[("alone", 1, 4096)], rows[("population", 2, 4096)]
    a1, p8 = rows[("alone", 1, 1024)], rows[("population", 8, 1024)]

    vm = {(r["population"], r["worlds_per_run"]): r
          for r in json.loads((res / "h200-2026-12-21.json").read_text())["population"]}
    assert (f"take {p2['wall_ratio_vs_one']:.2f}× one run's wall time called run by run "
            f"({_g3(p2['aggregate_world_steps_per_s'])} world-steps/s in all against "
            f"{_g3(a4['aggregate_world_steps_per_s'])} alone), where under vmap they took "
            f"{vm[(2, 4096)]['wall_ratio_vs_one']:.2f}× on the H200") in doc
    assert (f"take {p8['wall_ratio_vs_one']:.2f}× (vmap: {vm[(8, 1024)]['wall_ratio_vs_one']:.2f}× "
            "on the H200") in doc
    (h200_alone,) = [r for r in json.loads((res / "h200-2026-12-21.json").read_text())["population"]
                     if r["runner"] == "alone" and r["worlds_per_run"] == 1024]
    assert (f"needs {a1['wall_s_per_iteration']:.2f} s an iteration on this H100 and one of "
            f"4,096 {a4['wall_s_per_iteration']:.2f} s") in doc
    assert f"(the H200 above took {h200_alone['wall_s_per_iteration']:.2f} s)" in doc
    assert (f"slow kernels: {vm[(2, 4096)]['wall_ratio_vs_one']:.2f}× one run's wall time for 2 "
            f"runs of 4,096 worlds on an H200, where run by run they took "
            f"{p2['wall_ratio_vs_one']:.2f}× on an H100;") in _flat("README.md")


def test_benchmarks_doc_population_calls_on_the_cpu_is_its_record():
    """docs/benchmarks.md's CPU sentence on vmap against run-by-run calls is its record's."""
    import json

    d = json.loads((ROOT / "benchmarks" / "results" / "population-calls-cpu-2core.json").read_text())
    pop = {r["overrides"]["population_calls"]: r for r in d["records"] if r["runner"] == "population"}
    assert pop["vmap"]["population"] == pop["loop"]["population"] == 3
    assert (f"On the CPU both ways take {pop['vmap']['wall_ratio_vs_one']:.2f}× and "
            f"{pop['loop']['wall_ratio_vs_one']:.2f}× one run's wall time") in _flat("docs/benchmarks.md")


def _learning_row(label: str, name: str) -> str:
    """docs/learning.md's train.sh table row of a `bench learn` result (GARL, 3 seeds)."""
    import json

    s = json.loads((ROOT / "benchmarks" / "results" / name).read_text())["summary"]["garl"]

    def pm(k: str) -> str:
        return f"{s[k]['mean']:.3f} ± {s[k]['ci95']:.3f}"

    cells = [label, pm("final_efficiency"), pm("final_normalised_score"), pm("best_efficiency"),
             pm("best_normalised_score")]
    cells += [f"{s[k]['mean']:.3f}" for k in ("final_collection_ratio", "final_fairness",
                                              "final_cooperation", "final_energy_ratio")]
    cells += [pm("swap_learned_ugv+greedy_uav"), pm("swap_greedy_ugv+learned_uav"),
              f"{s['wall_s']['mean']:.0f} (all three together)"]
    return "| " + " | ".join(cells) + " |"


def test_learning_doc_fast_defaults_row_is_the_result():
    """docs/learning.md's train.sh row with the faster update's defaults is its result's,
    beside the population row before them (whose cells the same function gives)."""
    text = (ROOT / "docs" / "learning.md").read_text()
    assert _learning_row("the faster update's defaults (`lone_direct`, `minibatch_width=tight`, "
                         "`population_calls=loop`), one population",
                         "learn-cpu-trainsh-fast-defaults.json") in text
    assert _learning_row("the defaults, current sampler, the 3 seeds as one population",
                         "learn-cpu-trainsh-population.json") in text.replace("**", "")

    import json

    res = ROOT / "benchmarks" / "results"
    new = json.loads((res / "learn-cpu-trainsh-fast-defaults.json").read_text())
    old = json.loads((res / "learn-cpu-trainsh-population.json").read_text())["summary"]["garl"]
    for k in ("final_normalised_score", "best_normalised_score"):
        assert abs(new["summary"]["garl"][k]["mean"] - old[k]["mean"]) <= old[k]["ci95"], k
    runs = sorted(new["runs"], key=lambda r: r["seed"])
    per = ", ".join(f"{r['final']['normalised_score']:.3f} / {r['best']['normalised_score']:.3f}"
                    for r in runs)
    assert (f"per seed {per} (final / `best.pt`); both mean scores lie inside the intervals of "
            "the row above") in _flat("docs/learning.md")
    assert new["population"] and new["overrides"] == {"hidden": 32, "epochs": 4}


def test_benchmarks_doc_flops_account_is_its_records():
    """docs/benchmarks.md's account of the work per world-step (the card's rate over the
    counted work, the target's ask, the UAV network's share) is the two records'."""
    import json

    res = ROOT / "benchmarks" / "results"
    flops = {r["method"]: r for r in json.loads((res / "flops-cpu.json").read_text())["records"]}
    card = json.loads((res / "h100-2026-12-23.json").read_text())
    assert "H100" in card["card"]["cuda_device"]
    rate = {r["method"]: r["world_steps_per_s"] for r in card["train"]}
    assert {r["worlds"] for r in card["train"]} == {8192}
    doc = _flat("docs/benchmarks.md")
    g, d = (flops[m]["flops_per_world_step"] * rate[m] / 1e12 for m in ("garl", "dgn"))
    assert (f"GARL trained {_g3(rate['garl'])} world-steps/s and DGN {_g3(rate['dgn'])}: with the "
            f"counted work, {g:.1f} and {d:.1f} TFLOP/s") in doc
    assert f"{g / 989:.1%} and {d / 989:.1%} of the 989 dense bfloat16 TFLOP/s" in doc
    garl = flops["garl"]
    assert (f"1e6 world-steps/s asks {garl['tflops_at_target']:.1f} TFLOP/s of GARL's networks, "
            f"{1e6 / rate['garl']:.1f}× what they reach") in doc
    conv = garl["rollout_by_op"]["convolution"] / garl["world_steps"] / 1e6
    share = sum(v for k, v in garl["update_by_op"].items() if k.startswith("convolution"))
    assert (f"costs {conv:.2f} MFLOP per world-step in the rollout alone (8 UAVs at every slot, "
            f"flying or not) and {share / garl['update_flops']:.0%} of GARL's update") in doc
    assert f"ends GARL's UGV epochs after {garl['update_steps']['ugv_steps']:g} of its 64 steps" in doc
    assert {r["worlds"] for r in flops.values()} == {64} and "--train-worlds 64" in doc
    readme = _flat("README.md")
    assert (f"GARL's is {garl['flops_per_world_step'] / 1e6:.1f} MFLOP at the default settings "
            f"(`benchmarks/results/flops-cpu.json`), so 1e6 world-steps/s would ask "
            f"{garl['tflops_at_target']:.1f} TFLOP/s of small convolutions and GEMMs, "
            f"{1e6 / rate['garl']:.1f}× what one H100 reaches on them ({_g3(rate['garl'])} "
            f"world-steps/s at 8,192 worlds") in readme
    assert not garl["overrides"]


def test_benchmarks_doc_cuda_graphs_is_its_record():
    """docs/benchmarks.md's CUDA-graphs section (and the README's sentence) quotes its
    records, and the estimates it gives are what ``experiment --dry-run`` computes from
    the records today."""
    import json

    from garl_warp.experiments.estimate import estimate_seconds
    from garl_warp.experiments.plan import build_plan
    from garl_warp.models.registry import method_names
    from garl_warp.training.config import TrainConfig

    res = ROOT / "benchmarks" / "results"
    doc = _flat("docs/benchmarks.md")
    rec = json.loads((res / "h200-graphs-2026-12-21.json").read_text())
    first = json.loads((res / "h200-graphs-first-2026-12-21.json").read_text())
    assert TrainConfig().cuda_graphs and TrainConfig().channels_last

    def one(worlds: int, **off) -> dict:
        (r,) = [r for r in rec["train"] if r["worlds"] == worlds and r["overrides"] == off]
        return r

    old = one(2048, channels_last="False", cuda_graphs="False")
    nocl, new, w8 = one(2048, channels_last="False"), one(2048), one(8192)
    assert (f"One run alone**: {_g3(new['world_steps_per_s'])} world-steps/s at 2,048 worlds "
            f"against {_g3(old['world_steps_per_s'])} with both off in the same call "
            f"({new['world_steps_per_s'] / old['world_steps_per_s']:.2f}×): the rollout went "
            f"from {old['rollout_s']:.2f} s to {new['rollout_s']:.2f} s, the update from "
            f"{old['update_s']:.2f} s to {new['update_s']:.2f} s. Graphs alone gave "
            f"{_g3(nocl['world_steps_per_s'])}, channels-last the rest. At 8,192 worlds "
            f"{_g3(w8['world_steps_per_s'])}, the fastest GARL run measured here") in doc
    files = [json.loads(f.read_text()) for f in res.glob("*.json")]
    assert max(r["world_steps_per_s"] for d in files if isinstance(d, dict)
               for r in (d.get("train") or []) + (d.get("records") or [])
               if isinstance(r, dict) and r.get("kind") == "train" and r.get("method") == "garl"
               and str(r.get("device", "")).startswith("cuda")) == w8["world_steps_per_s"] < 1e5
    assert (f"the step from {_g3(nocl['world_steps_per_s'])} to "
            f"{_g3(new['world_steps_per_s'])} above") in doc
    pop = {(r["runner"], r["population"]): r for r in rec["population"]}
    (p8,) = [r for r in first["population"] if r["population"] == 8]
    p2 = pop[("population", 2)]
    assert (f"R = 2 × 4,096 worlds take {p2['wall_ratio_vs_one']:.2f}× one run's wall time "
            f"({_g3(p2['aggregate_world_steps_per_s'])} world-steps/s in all against "
            f"{_g3(pop[('alone', 1)]['aggregate_world_steps_per_s'])} alone), and R = 8 × "
            f"1,024 {p8['wall_ratio_vs_one']:.2f}× ({_g3(p8['aggregate_world_steps_per_s'])} "
            "in all, the first record)") in doc
    assert f"(a factor ~{round(1e6 / w8['world_steps_per_s'])} short)" in doc
    plans = {n: build_plan([n], available=tuple(method_names())) for n in ("table3", "all")}
    est = {n: estimate_seconds(p, "cuda")[0] for n, p in plans.items()}
    assert (f"Table III (40 runs, 8.2e7 world-steps) {est['table3'] / 60:.1f} minutes of "
            f"training on one card, `experiment all` (1,510 runs, 3.1e9) "
            f"{est['all'] / 3600:.1f} hours") in doc
    assert len(plans["table3"].trained_runs) == 40 and len(plans["all"].trained_runs) == 1510
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert (f"one GARL run trains {_g3(new['world_steps_per_s'])} world-steps/s at 2,048 "
            f"worlds ({_g3(old['world_steps_per_s'])} without them in the same call) and "
            f"{_g3(w8['world_steps_per_s'])} at 8,192; two runs of 4,096 worlds in one "
            f"process take {p2['wall_ratio_vs_one']:.2f}× one run's wall time") in readme


def test_results_md_baselines_bullet_is_the_results():
    """docs/results.md's summary of the baselines against GARL: the untuned pair, the tuned
    pairs (none excludes zero) and MADDPG's recipe row, from their result files."""
    import json

    from garl_warp.bench.learn_bench import paired_differences

    res = ROOT / "benchmarks" / "results"
    docs = _flat("docs/results.md")
    untuned = json.loads((res / "learn-cpu-trainsh-methods.json").read_text())
    tuned = json.loads((res / "learn-cpu-trainsh-tuned.json").read_text())
    garl = json.loads((res / "learn-cpu-trainsh-population.json").read_text())
    vs = {r["method"]: r for r in paired_differences(tuned, garl, against="garl")}
    assert not any(_excludes_zero(r[k]) for r in vs.values()
                   for k in ("final_lambda", "best_lambda", "final_score"))
    d = untuned["paired_final_lambda"]["garl - ic3net"]
    assert _excludes_zero(d) and f"GARL − IC3Net {_signed(d)} λ" in docs
    assert f"IC3Net − GARL {_signed(vs['ic3net']['final_lambda'])} λ" in docs
    mad = json.loads((res / "learn-cpu-trainsh-maddpg-ugv-entropy-0.5.json").read_text())
    e = mad["summary"]["maddpg"]["final_efficiency"]
    assert f"(λ {e['mean']:.3f} ± {e['ci95']:.3f}, its own section)" in docs


def test_benchmarks_doc_cpu_population_ceiling_is_its_record():
    """docs/benchmarks.md's account of why 3 CPU runs cannot take 1.5x one run's wall time on
    the 2-core box: every number is recomputed from its record."""
    import json

    d = json.loads((ROOT / "benchmarks" / "results" / "population-threads-cpu-2core.json").read_text())
    recs = d["records"]
    one = {r["threads"]: r for r in recs if r["runner"] == "alone"}
    pop = {r["threads"]: r for r in recs if r["runner"] == "population"}
    pair = [r["aggregate_world_steps_per_s"] for r in recs if r["runner"] == "alone, two at once"]
    assert len(pair) == 2 and pop[1]["population"] == pop[2]["population"] == 3
    a2, a1 = one[2]["aggregate_world_steps_per_s"], one[1]["aggregate_world_steps_per_s"]
    ceiling, need = sum(pair), 3 * a2 / 1.5
    doc = _flat("docs/benchmarks.md")
    assert (f"One run trains {a2:.1f} world-steps/s on both cores and {a1:.1f} on one") in doc
    assert (f"side by side, train {pair[0]:.1f} and {pair[1]:.1f}, together {ceiling:.1f} "
            "world-steps/s") in doc
    assert f"need 3 x {a2:.1f} / 1.5 = {need:.1f} world-steps/s in all, {need / ceiling:.2f}x" in doc
    assert (f"at least {3 * a2 / ceiling:.2f}x one run's wall time, against the population's "
            f"{pop[2]['wall_ratio_vs_one']:.2f}x ({pop[1]['wall_ratio_vs_one']:.2f}x on one thread") in doc
    assert max(pair) < a1 and 3 * a2 / ceiling > 1.5  # the claim: the target is out of reach


def test_readme_smoke_preset_is_the_preset():
    """README's description of `experiment --preset smoke` is the preset's fields."""
    from garl_warp.experiments.plan import PRESETS

    p = PRESETS["smoke"]
    seeds = " and ".join(str(s) for s in p.seeds)
    want = (f"(`smoke`: {p.budget} world-steps per run on {p.num_worlds} worlds, seeds {seeds}, "
            f"`{p.maps[0]}` only, {p.eval_episodes} evaluation episodes, "
            f"U in {{{', '.join(map(str, p.ugv_counts))}}}, "
            f"V' in {{{', '.join(map(str, p.uav_counts))}}}, "
            f"layers {' and '.join(map(str, p.layers))}, hidden {p.hidden}:")
    assert len(p.maps) == 1 and want in _flat("README.md")


def _ucla_many_text(learn: dict, one: dict, table: dict, one_table: dict) -> str:
    """docs/transfer.md's sentence on the many-layout `ucla-like` runs (``learn``) beside the
    relative-scale `kaist-like` runs with the stay mask and the one-layout `ucla-like` runs
    with the same settings (``one``)."""

    head, mean, half = _against_relative_stay(learn)
    theirs = _on_kaist(one)
    m2, h2 = _paired(_on_kaist(learn), theirs)
    k, k1 = _row_on(table, "kaist-like"), _row_on(one_table, "kaist-like")
    s, b = learn["summary"]["garl"], one["summary"]["garl"]
    return (f"{head} on `kaist-like` layouts with the mask (seed-paired {mean:+.3f} ± {half:.3f} "
            f"λ) and {_slashed(theirs)} for one `ucla-like` layout with "
            f"the same settings (seed-paired {m2:+.3f} ± {h2:.3f} λ). On `kaist-like` "
            f"{_pm(k['lambda_transferred'])}, transfer score {k['transfer_score']:.3f} (one "
            f"layout: {_pm(k1['lambda_transferred'])}, {k1['transfer_score']:.3f}). At home final "
            f"λ {_pm(s['final_efficiency'])}, `best.pt` {_pm(s['best_efficiency'])}, normalised "
            f"{_pm(s['final_normalised_score'])} (one layout: {_pm(b['final_efficiency'])}, "
            f"{_pm(b['best_efficiency'])}, normalised {_pm(b['final_normalised_score'])})")


def test_transfer_doc_ucla_many_relative_runs_are_the_result():
    """docs/transfer.md's runs on a new `ucla-like` layout every iteration: its settings,
    walls, transfer table and comparison sentence; README's summary row is checked with
    the others (TRANSFER_SUMMARY)."""
    import json

    from garl_warp.bench.learn_bench import format_transfer

    res = ROOT / "benchmarks" / "results"
    learn = json.loads((res / "learn-cpu-trainsh-ucla-like-many-relative.json").read_text())
    one = json.loads((res / "learn-cpu-trainsh-ucla-like-relative.json").read_text())
    assert learn["map"] == "ucla-like" and [r["seed"] for r in learn["runs"]] == [0, 1, 2]
    assert learn["overrides"] == {**one["overrides"], "map_seeds": 120}
    assert learn["eval"] == one["eval"] and not learn["population"]
    table = json.loads((res / "transfer-cpu-trainsh-ucla-like-many-relative.json").read_text())
    one_table = json.loads((res / "transfer-cpu-trainsh-ucla-like-relative.json").read_text())
    doc = _flat("docs/transfer.md")
    assert format_transfer(table) in (ROOT / "docs" / "transfer.md").read_text()
    walls = " / ".join(f"{r['wall_s']:,.0f}" for r in learn["runs"])
    assert f"part of its run, {walls} s;" in doc
    assert _ucla_many_text(learn, one, table, one_table) in doc
    # "the highest transfer score of any table on this page", "below ... 0.583", "below greedy"
    scores = [r["transfer_score"] for f in res.glob("transfer-*.json")
              for r in json.loads(f.read_text())["rows"]]
    k = _row_on(table, "kaist-like")["transfer_score"]
    assert k == max(scores) and "runs trained there reach, the highest transfer score" in doc
    best = sum(_relative_stay_on_kaist()) / 3 / _row_on(table, "kaist")["lambda_trained_there"]["mean"]
    assert f"stays at {_row_on(table, 'kaist')['transfer_score']:.3f}, below the best `kaist-like` " \
           f"recipe's {best:.3f}" in doc
    s = learn["summary"]["garl"]
    g = learn["eval"]["greedy"]["efficiency"]["mean"]
    assert s["final_efficiency"]["mean"] < g and f"below greedy ({g:.3f})" in doc
    assert s["final_efficiency"]["mean"] < one["summary"]["garl"]["final_efficiency"]["mean"]
    assert (f"many `ucla-like` layouts reach {_row_on(table, 'kaist')['transfer_score']:.2f} on "
            f"`kaist` but {k:.2f} on `kaist-like`, the highest transfer score measured between "
            "two campuses") in _flat("README.md")


def test_transfer_doc_campus_mix_runs_are_the_result():
    """docs/transfer.md's runs on both procedural campuses in turn (``campus-mix``): settings,
    wall, transfer table, the per-seed comparisons on `kaist`, `ucla-like` beside the
    relative `kaist-like` runs, the home score; docs/results.md's line. README's summary row
    is checked with the others (TRANSFER_SUMMARY)."""
    import json

    res = ROOT / "benchmarks" / "results"
    rel = json.loads((res / "learn-cpu-trainsh-map-seeds-120-relative.json").read_text())
    learn, table = _population_transfer(
        "campus-mix", {**rel["overrides"], "ugv_stay_needs_release": True}, ", alone on the box;")
    assert learn["population"] and learn["world_steps"] == 192000
    doc = _flat("docs/transfer.md")
    text, mean, half = _against_relative_stay(learn)
    ucla = _on_kaist(json.loads((res / "learn-cpu-trainsh-ucla-like-many-relative.json").read_text()))
    m2, h2 = _paired(_on_kaist(learn), ucla)
    assert (f"{text} (seed-paired {_signed({'mean': mean, 'ci95': half})} λ) and {_slashed(ucla)} "
            f"for many `ucla-like` layouts ({_signed({'mean': m2, 'ci95': h2})} λ); both intervals "
            "include zero") in doc
    assert abs(mean) < half and abs(m2) < h2
    mine_u, rel_u = _on_ucla_beside_relative(table)
    assert f"On `ucla-like` they reach {mine_u} (the relative `kaist-like` runs {rel_u})" in doc
    assert _home_sentence(learn, "layout 0 is `kaist-like`'s: ") in doc
    # Layout 0 of campus-mix is kaist-like's: the home episodes are the kaist-like runs'.
    assert learn["eval"]["greedy"] == rel["eval"]["greedy"]
    home = learn["summary"]["garl"]["final_normalised_score"]["mean"]
    assert home > rel["summary"]["garl"]["final_normalised_score"]["mean"]
    k = _row_on(table, "kaist")
    best = sum(_relative_stay_on_kaist()) / 3 / k["lambda_trained_there"]["mean"]
    assert f"real campus: {k['transfer_score']:.3f}, below the best recipe's {best:.3f}" in doc
    assert (f"λ {k['lambda_transferred']['mean']:.2f} ± {k['lambda_transferred']['ci95']:.2f} on "
            f"`kaist`, transfer score {k['transfer_score']:.2f}") in _flat("docs/results.md")
    assert f"normalised {home:.2f} at home" in _flat("docs/results.md")


def _reach_table() -> str:
    """docs/transfer.md's table of how far the sensors lie from the stops
    (``Map.sensor_reach``): the real campus, and the mean over layouts 0-9 of each
    procedural family trained on."""
    import numpy as np

    from garl_warp.maps import load_map

    def row(label: str, reach: list[dict]) -> str:
        m = {k: float(np.mean([r[k] for r in reach])) for k in ("mean_m", "p90_m", "within",
                                                                   "beyond_twice")}
        return (f"| {label} | {m['mean_m']:.1f} | {m['p90_m']:.1f} | {100 * m['within']:.1f} % | "
                f"{100 * m['beyond_twice']:.1f} % |")

    lines = ["| campus | mean m | 90th percentile m | within 60 m | beyond 120 m |",
             "|---|---|---|---|---|", row("`kaist` (real)", [load_map("kaist").sensor_reach()])]
    lines += [row(f"`{n}`, layouts 0-9", [load_map(n, seed=k).sensor_reach() for k in range(10)])
              for n in ("kaist-like", "kaist-ring", "ucla-like")]
    return "\n".join(lines)


def test_transfer_doc_sensor_reach_is_the_maps():
    """docs/transfer.md's sensor-reach table is ``Map.sensor_reach`` of the real campus and
    of each family's layouts 0-9, and README's sentence on the real campus's reach is its
    numbers; the families' transfer scores it cites are their tables'."""
    import json

    from garl_warp.maps import load_map
    from garl_warp.maps.real import REAL

    if not REAL["kaist"].path.exists():
        pytest.skip("the real KAIST data is not beside the checkout")
    table = _reach_table()
    assert table in (ROOT / "docs" / "transfer.md").read_text()
    beyond = {line.split(" | ")[0][2:]: float(line.split(" | ")[-1].rstrip(" %|"))
              for line in table.splitlines()[2:]}
    assert 20 < beyond["`kaist` (real)"] < 30  # "about a quarter"
    assert (f"({beyond['`kaist` (real)']:.0f} % beyond twice the sensing range, "
            f"{beyond['`kaist-like`, layouts 0-9']:.0f} % on `kaist-like` layouts;") in _flat("README.md")
    assert f"stop, against {beyond['`kaist-like`, layouts 0-9']:.0f} % on `kaist-like` layouts" in \
        _flat("docs/transfer.md")
    r = load_map("kaist").sensor_reach()
    assert (f"a sensor is {r['mean_m']:.0f} m from the nearest stop on average (theirs 80 m) and "
            f"{100 * r['within']:.0f} % of the sensors lie within sensing range (60 m) of a stop"
            ) in _flat("README.md")
    res = ROOT / "benchmarks" / "results"
    ring, ucla = (_row_on(json.loads((res / f"transfer-cpu-trainsh-{n}.json").read_text()), "kaist")
                  for n in ("kaist-ring", "ucla-like-many-relative"))
    best = sum(_relative_stay_on_kaist()) / 3 / ring["lambda_trained_there"]["mean"]
    assert (f"({beyond['`kaist-ring`, layouts 0-9']:.0f} % beyond 120 m) and transfer worst of "
            f"the three families in the table ({ring['transfer_score']:.3f}, against {best:.3f} "
            f"for `kaist-like` and {ucla['transfer_score']:.3f} for `ucla-like` with the same "
            "recipe)") in _flat("docs/transfer.md")
    assert ring["transfer_score"] < min(best, ucla["transfer_score"])
