"""The GPU numbers in the docs are the record's: the generated block in docs/benchmarks.md
equals what gpu_record renders from the JSON it names."""

import json
import re
from pathlib import Path

from garl_warp.bench.gpu_record import collect, markdown

ROOT = Path(__file__).resolve().parents[1]


def test_docs_gpu_block_is_generated_from_its_record():
    text = (ROOT / "docs" / "benchmarks.md").read_text()
    blocks = re.findall(r"<!-- gpu-record (\S+) .*?-->\n(.*?)<!-- /gpu-record -->", text, re.S)
    assert blocks, "docs/benchmarks.md has no generated GPU block"
    for path, body in blocks:
        rec = json.loads((ROOT / path).read_text())
        assert body == markdown(rec), f"docs/benchmarks.md block of {path} is stale"
        assert rec["machine"]["gpu"] and rec["commit"] == rec["machine"]["git_commit"]


def test_collect_reads_a_cut_short_part_from_its_log(tmp_path):
    (tmp_path / "card.json").write_text(json.dumps(
        {"nvidia_smi": ["X, 1, 2 MiB, 3 MHz"], "cuda_device": "X", "torch": "t", "warp": "w"}))
    (tmp_path / "parts.jsonl").write_text('{"part": "bench-table4", "rc": 1, "seconds": 9}\n')
    (tmp_path / "bench-table4.log").write_text(
        "table4 kaist-like garl             1.459 ms/UGV (1 world)      1.617 us/UGV (batch of "
        "4096)    83473 params    356.9 MiB\nTraceback (most recent call last):\n")
    rec = collect([tmp_path], "abc1234")
    assert rec["table4"] == [{"map": "kaist-like", "method": "garl", "ms_per_ugv_1_world": 1.459,
                              "us_per_ugv_batched": 1.617, "batch": 4096, "params": 83473,
                              "peak_mib": 356.9}]
    assert rec["parts"][0]["rc"] == 1 and rec["notes"]
    assert "| garl | 1.459 |" in markdown(rec)


def test_docs_population_tables_are_generated_from_their_records():
    """Every population table in the docs is what ``population_table`` renders from the
    JSON record its marker names."""
    from garl_warp.bench.train_bench import population_table

    text = (ROOT / "docs" / "benchmarks.md").read_text()
    blocks = re.findall(r"<!-- population-record (\S+) .*?-->\n(.*?)<!-- /population-record -->",
                        text, re.S)
    assert blocks, "docs/benchmarks.md has no generated population table"
    for path, body in blocks:
        rec = json.loads((ROOT / path).read_text())
        assert body == population_table(rec["records"]), f"table of {path} is stale"


def test_docs_flops_tables_are_generated_from_their_records():
    """Every table of the networks' work in the docs is what ``flops_table`` renders from
    the JSON record its marker names."""
    from garl_warp.bench.flops import flops_table

    text = (ROOT / "docs" / "benchmarks.md").read_text()
    blocks = re.findall(r"<!-- flops-record (\S+) .*?-->\n(.*?)<!-- /flops-record -->", text, re.S)
    assert blocks, "docs/benchmarks.md has no generated flops table"
    for path, body in blocks:
        rec = json.loads((ROOT / path).read_text())
        assert body == flops_table(rec["records"]), f"table of {path} is stale"


def test_population_part_reaches_the_record_and_the_estimate(tmp_path):
    """A GPU run's population part lands in its record (and its Markdown), and
    ``experiment --dry-run`` estimates from a record's training rows as from a bench JSON."""
    from garl_warp.experiments.estimate import measured_throughput

    out = tmp_path / "out"
    out.mkdir()
    (out / "card.json").write_text(json.dumps(
        {"nvidia_smi": ["X, 1, 2 MiB, 3 MHz"], "cuda_device": "X", "torch": "t", "warp": "w"}))
    pop = {"kind": "train_population", "runner": "population", "method": "garl",
           "device": "cuda (X)", "map": "kaist-like", "worlds_per_run": 1024, "population": 5,
           "iterations": 3, "wall_s_per_iteration": 2.0, "aggregate_world_steps_per_s": 2.56e5,
           "per_run_world_steps_per_s": 5.12e4, "wall_ratio_vs_one": 1.5,
           "rollout_share": 0.3, "update_share": 0.7, "threads": 16}
    (out / "population.json").write_text(json.dumps({"machine": {"gpu": "X"}, "records": [pop]}))
    rec = collect([out], "abc1234")
    assert rec["population"] == [pop] and rec["machine"]["git_commit"] == "abc1234"
    assert "| population | default | 5 | 1024 | 2.00 | 2.56e+05 | 5.12e+04 | 1.50 | 30% | 16 |" \
        in markdown(rec)
    results = tmp_path / "results"
    results.mkdir()
    train = {"kind": "train", "method": "garl", "device": "cuda (X)", "worlds": 2048,
             "rollout_s": 1.0, "update_s": 2.5}
    (results / "gpu.json").write_text(json.dumps({**rec, "train": [train]}))
    got = sorted((r["population"], r["worlds"], r["iteration_s"])
                 for r in measured_throughput("cuda", results))
    assert got == [(1, 2048, 3.5), (5, 1024, 2.0)]
    assert measured_throughput("cpu", results) == []


def test_estimate_reads_the_records_at_todays_speed_settings(tmp_path):
    """Rows whose kept speed settings are today's defaults win over older ones (which the
    faster code since makes too slow); with none such, every row counts."""
    from garl_warp.bench.train_bench import speed_settings
    from garl_warp.experiments.estimate import at_current_speed, measured_throughput
    from garl_warp.training.config import TrainConfig

    now = speed_settings(TrainConfig())
    older = {k: v for k, v in now.items() if k != "channels_last"}
    row = {"kind": "train", "method": "garl", "device": "cuda (X)", "worlds": 2048,
           "rollout_s": 1.0, "update_s": 2.0}
    rows = [{**row, "update_s": 9.0}, {**row, "speed": {**now, "cuda_graphs": not now["cuda_graphs"]},
                                       "update_s": 5.0},
            {**row, "speed": now}, {**row, "speed": older, "update_s": 3.0}]
    (tmp_path / "a.json").write_text(json.dumps({"records": rows}))
    got = sorted(r["iteration_s"] for r in at_current_speed(measured_throughput("cuda", tmp_path)))
    assert got == [3.0, 4.0]
    (tmp_path / "a.json").write_text(json.dumps({"records": rows[:2]}))
    assert sorted(r["iteration_s"] for r in at_current_speed(
        measured_throughput("cuda", tmp_path))) == [6.0, 10.0]
