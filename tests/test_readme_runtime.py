"""The docs' latency table (docs/robot.md, "Latency") is experiments/results/runtime_bench.md, which `make bench`
(experiments/bench_runtime.py) writes: a number there that the benchmark did not print fails."""

from __future__ import annotations

import json
from pathlib import Path

from experiments import bench_runtime

PAGE = Path(__file__).parents[1] / "docs" / "robot.md"


def test_the_robot_page_quotes_the_runtime_benchmark():
    text = PAGE.read_text()
    start, end = "<!-- runtime-bench -->\n", "<!-- /runtime-bench -->"
    quoted = text[text.index(start) + len(start):text.index(end)]
    assert quoted == bench_runtime.TABLE.read_text(), (
        "docs/robot.md's latency table differs from experiments/results/runtime_bench.md: paste the file between "
        "the runtime-bench markers (or run `python -m experiments.bench_runtime` again)")


def test_the_table_is_rendered_from_the_record():
    record = json.loads(bench_runtime.JSON.read_text())
    assert bench_runtime.render(record) == bench_runtime.TABLE.read_text()
    assert [r["resolution"] for r in record["resolutions"]] == list(bench_runtime.RESOLUTIONS)
