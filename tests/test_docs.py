"""The docs: the site builds with `mkdocs build --strict` (no broken link, anchor or docstring), README.md stays a
five-minute read (at most 200 lines), and its results table is what experiments/readme_results.py renders from
the committed result files."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from experiments import readme_results

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
README_LINES = 200


def test_readme_is_short():
    lines = README.read_text().splitlines()
    assert len(lines) <= README_LINES, (
        f"README.md has {len(lines)} lines (at most {README_LINES}): move reference text into a docs/ page")


def test_readme_results_table_is_the_generated_one():
    assert readme_results.quoted(README.read_text()) == readme_results.render(), (
        "README.md's results table differs from the result files: run `python -m experiments.readme_results --write`")


def test_the_all_results_table_holds_every_row_and_readme_the_headline_ones():
    page = readme_results.ALL_RESULTS
    assert readme_results.quoted(page.read_text()) == readme_results.render(rows=readme_results.ROWS), (
        f"{page.name}'s results table differs from the result files: run `python -m experiments.readme_results --write`")
    readme_lines = readme_results.render().splitlines()[2:]
    every_line = set(readme_results.render(rows=readme_results.ROWS).splitlines()[2:])
    assert set(readme_lines) <= every_line, "a README row is missing from docs/experiments.md's All results"
    assert 0 < len(readme_lines) < len(every_line)  # the README shows some rows, not all


def test_every_results_row_names_a_committed_file():
    for row in readme_results.ROWS:
        assert (readme_results.RESULTS / row.file).is_file(), row
        cells = readme_results.cells(row)
        assert len(cells) == len(readme_results.COLUMNS)
        assert all(cells), (row, cells)  # a missing value reads "–", never an empty cell


def test_a_missing_value_reads_a_dash(tmp_path):
    (tmp_path / "demo.json").write_text(
        '{"table": [{"method": "regional", "successes": 3, "trials": 4, "spl": 0.5}], "machine": null}')
    row = readme_results.Row("2", "regional", "demo", "demo.json", "regional")
    assert readme_results.cells(row, tmp_path) == ["2", "regional", "3/4", "0.50", "–", "–", "–", "demo.json"]


def test_write_replaces_only_the_table():
    text = "before\n" + readme_results.BEGIN + "\n| old |\n" + readme_results.END + "\nafter\n"
    written = readme_results.replace(text, "| new |\n")
    assert written == "before\n" + readme_results.BEGIN + "\n| new |\n" + readme_results.END + "\nafter\n"
    assert readme_results.quoted(written) == "| new |\n"


def test_mkdocs_builds_strict(tmp_path):
    if importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("mkdocstrings") is None:
        pytest.skip("mkdocs or mkdocstrings is not installed (the dev extra installs both)")
    built = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                           check=False, cwd=ROOT, capture_output=True, text=True, timeout=300,
                           env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert built.returncode == 0, built.stdout + built.stderr
    assert (tmp_path / "site" / "index.html").is_file()
    for page in ("api/env", "api/navigator", "api/runtime"):
        html = (tmp_path / "site" / page / "index.html").read_text()
        assert 'class="doc doc-object' in html, f"{page}: mkdocstrings rendered no object"


def test_a_row_that_records_its_training_is_read_first(tmp_path):
    # Rows evaluated since distnav writes them carry their run's frames, minutes and machine themselves.
    run = "runs/reproduce/task1/sparse/regional-s1"
    row_record = {"successes": 1, "trials": 2, "spl": 0.25, "frames": 1000, "train_minutes": 2.5,
                  "machine": {"cpu": "Some CPU", "cores": 4}}
    (tmp_path / "task1.json").write_text(json.dumps({"runs": {run: row_record}}))
    (tmp_path / "run_facts.json").write_text(json.dumps({run: {"frames": 999, "elapsed_s": 60.0}}))
    row = readme_results.Row("1", "regional", "table2", "task1.json", run)
    assert readme_results.cells(row, tmp_path)[2:7] == ["1/2", "0.25", "1,000", "2.5", "Some CPU, 4 cores"]
