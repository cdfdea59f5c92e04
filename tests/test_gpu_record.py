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
