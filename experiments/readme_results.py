"""README's results table and the full one of docs/experiments.md, rendered from the committed result files.

Each row names the file its numbers come from; every cell is read from that file, and a row whose file does
not record a value (frames, minutes or the machine of runs from before distnav recorded them) shows "–".
The rows are the project's headline claims: both ``make demo`` parts (experiments/results/demo.json,
demo_anygoal.json), Table II of the route-trained runs under the shaped profile (the quick start's) and the
sparse one (where the paper's claim is tested) for the regional method and A3C on every task
(experiments/results/task<N>.json with run_facts.json beside it), the any-goal study's runs of each task
(experiments/results/anygoal/task<N>-episodes.json), and the robustness study's route runs under the gaussian
noise model at multiplier 1, trained on the lattice and under that noise (experiments/results/robustness/).

README shows the headline rows (:attr:`Row.headline`): the demos, the route claims with every seed, each
task's any-goal run at the defaults beside its baselines at equal frames, and the robustness rows.
docs/experiments.md ("All results") shows every row, the ablations that chose the defaults among them.

``python -m experiments.readme_results`` prints README's table; ``--write`` puts each table between its page's
``<!-- results:begin -->`` and ``<!-- results:end -->`` markers (tests/test_docs.py keeps them equal).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

from distnav.io import atomic_write

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
README = ROOT / "README.md"
ALL_RESULTS = ROOT / "docs" / "experiments.md"
"""The page whose "All results" section holds every row."""
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"
MISSING = "–"
COLUMNS = ("task", "method", "success", "SPL", "frames", "minutes", "machine", "file")


@dataclass(frozen=True)
class Row:
    """One row: ``kind`` says how to read ``file`` ('demo': a row of demo.json's table; 'anygoal-demo':
    demo_anygoal.json; 'table2': a run of a task's evaluation JSON, its training facts from run_facts.json;
    'anygoal': a run of the any-goal study's episodes JSON; 'noise': a run of one of the robustness study's
    condition files, experiments/results/robustness/task<N>-<model>-<multiplier>.json). ``headline``: README
    shows it (an ablation's row is in docs/experiments.md's table alone)."""

    task: str
    method: str
    kind: str
    file: str
    key: str | None = None
    headline: bool = True


NOISE_NAMES = {"gaussian-1": "gaussian noise ×1", "robot-1": "robot noise ×1"}
"""A robustness condition's name (experiments.conditions) → how the table's task column says it."""


def noise_row(task: str, condition: str, trained: str, seed: int) -> Row:
    """The robustness study's regional run of ``task`` and ``seed`` under ``condition``, trained ``trained`` ('on the
    lattice'; 'under the robot model': its ``sparse-robot`` variant; or under gaussian noise: ``sparse-gaussian``)."""
    profile = {"on the lattice": "sparse", "under the robot model": "sparse-robot"}.get(trained, "sparse-gaussian")
    return Row(f"{task}, {NOISE_NAMES[condition]}", f"regional trained {trained}, sparse, seed {seed}", "noise",
               f"robustness/task{task}-{condition}.json", f"runs/reproduce/task{task}/{profile}/regional-s{seed}")


DEMO_SEEDS = (2, 3)
"""The fresh `make demo` runs beside the committed one (seed 1): ``DEMO_SEED=N make demo`` on a fresh cache, their
records copied to experiments/results/demo_seeds/sN/."""


ROWS: tuple[Row, ...] = (
    Row("2", "regional, sparse (`make demo`)", "demo", "demo.json", "regional"),
    Row("2", "one model (the A3C baseline's), sparse (`make demo`)", "demo", "demo.json", "a3c"),
    Row("1, any goal", "regional (`make demo-anygoal`)", "anygoal-demo", "demo_anygoal.json"),
    *(row for seed in DEMO_SEEDS for row in (
        Row("2", f"regional, sparse (`make demo`, DEMO_SEED={seed})", "demo", f"demo_seeds/s{seed}/demo.json", "regional"),
        Row("2", f"one model (the A3C baseline's), sparse (`make demo`, DEMO_SEED={seed})", "demo",
            f"demo_seeds/s{seed}/demo.json", "a3c"),
        Row("1, any goal", f"regional (`make demo-anygoal`, the run beside DEMO_SEED={seed})", "anygoal-demo",
            f"demo_seeds/s{seed}/demo_anygoal.json"))),
    Row("1", "regional, shaped, seed 1", "table2", "task1.json", "runs/reproduce/task1/shaped/regional-s1"),
    Row("1", "A3C, shaped, seed 1", "table2", "task1.json", "runs/reproduce/task1/shaped/a3c-s1"),
    Row("1", "regional, sparse, seed 1", "table2", "task1.json", "runs/reproduce/task1/sparse/regional-s1"),
    Row("1", "A3C, sparse, seed 1", "table2", "task1.json", "runs/reproduce/task1/sparse/a3c-s1"),
    Row("1", "regional, sparse, seed 2", "table2", "task1.json", "runs/reproduce/task1/sparse/regional-s2"),
    Row("1", "A3C, sparse, seed 2", "table2", "task1.json", "runs/reproduce/task1/sparse/a3c-s2"),
    Row("1", "regional, sparse, seed 3", "table2", "task1.json", "runs/reproduce/task1/sparse/regional-s3"),
    Row("1", "A3C, sparse, seed 3", "table2", "task1.json", "runs/reproduce/task1/sparse/a3c-s3"),
    Row("1", "regional, sparse, seed 4", "table2", "task1.json", "runs/reproduce/task1/sparse/regional-s4"),
    Row("1", "A3C, sparse, seed 4", "table2", "task1.json", "runs/reproduce/task1/sparse/a3c-s4"),
    Row("2", "regional, sparse, seed 1", "table2", "task2.json", "runs/reproduce/task2/sparse/regional-s1"),
    Row("2", "A3C, sparse, seed 1", "table2", "task2.json", "runs/reproduce/task2/sparse/a3c-s1"),
    Row("2", "regional, sparse, seed 2", "table2", "task2.json", "runs/reproduce/task2/sparse/regional-s2"),
    Row("2", "A3C, sparse, seed 2", "table2", "task2.json", "runs/reproduce/task2/sparse/a3c-s2"),
    Row("2", "regional, sparse, seed 3", "table2", "task2.json", "runs/reproduce/task2/sparse/regional-s3"),
    Row("2", "A3C, sparse, seed 3", "table2", "task2.json", "runs/reproduce/task2/sparse/a3c-s3"),
    noise_row("1", "gaussian-1", "under that noise", 2),
    noise_row("1", "gaussian-1", "under that noise", 3),
    noise_row("2", "gaussian-1", "on the lattice", 2),
    noise_row("2", "gaussian-1", "under that noise", 2),
    noise_row("2", "gaussian-1", "on the lattice", 3),
    noise_row("2", "gaussian-1", "under that noise", 3),
    noise_row("real", "robot-1", "on the lattice", 2),
    noise_row("real", "robot-1", "under gaussian noise", 2),
    noise_row("real", "robot-1", "under the robot model", 2),
    Row("3", "regional, sparse, seed 1", "table2", "task3.json", "runs/reproduce/task3/sparse/regional-s1"),
    Row("3", "regional, sparse, seed 2 (its best validation's weights, `best.pt`; stopped by hand)", "table2", "task3.json",
        "runs/reproduce/task3/sparse/regional-s2"),
    Row("3", "regional, sparse, seed 3", "table2", "task3.json", "runs/reproduce/task3/sparse/regional-s3"),
    Row("3", "A3C, sparse, seed 1", "table2", "task3.json", "runs/reproduce/task3/sparse/a3c-s1"),
    Row("3", "A3C, sparse, seed 2", "table2", "task3.json", "runs/reproduce/task3/sparse/a3c-s2"),
    Row("3", "A3C, sparse, seed 3", "table2", "task3.json", "runs/reproduce/task3/sparse/a3c-s3"),
    Row("1, any goal", "regional, no decoder, A3C (`--algo a3c`), seed 3", "anygoal", "anygoal/task1-episodes.json",
        "runs/anygoal/task1/shaped/regional-any-polar-noaux-1M-s3", headline=False),
    Row("1, any goal", "A3C, no decoder, seed 3", "anygoal", "anygoal/task1-episodes.json",
        "runs/anygoal/task1/shaped/a3c-any-polar-noaux-1M-s3"),
    Row("1, any goal", "Stable-Baselines3 PPO (its image defaults, the RL Zoo's Atari settings), seed 1", "anygoal",
        "anygoal/task1-episodes.json", "runs/anygoal/task1/shaped/sb3-ppo-polar-s1"),
    Row("1, any goal", "regional, PPO at SB3's settings, no decoder, no mirror loss (`--mirror-weight 0`), seed 3",
        "anygoal", "anygoal/task1-episodes.json", "runs/anygoal/task1/shaped/regional-any-polar-ppo-sb3-1M-s3", headline=False),
    Row("1, any goal", "regional, PPO at SB3's settings, no decoder, no mirror loss (`--mirror-weight 0`), seed 4",
        "anygoal", "anygoal/task1-episodes.json", "runs/anygoal/task1/shaped/regional-any-polar-ppo-sb3-1M-s4", headline=False),
    *(Row("1, any goal", "regional, the `--goals any` defaults (PPO at SB3's settings, no decoder, the mirror loss, "
          f"no forward after a hit), no option, seed {seed}", "anygoal", "anygoal/task1-episodes.json",
          f"runs/anygoal/task1/shaped/regional-any-polar-ppo-turn-1M-s{seed}") for seed in (1, 2)),
    *(Row("2, any goal", "regional, the `--goals any` defaults (PPO at SB3's settings, no decoder, the mirror loss, no "
          f"forward after a hit), no option, seed {seed}", "anygoal", "anygoal/task2-episodes.json",
          f"runs/anygoal/task2/shaped/regional-any-polar-ppo-turn-1M-s{seed}") for seed in (1, 2)),
    Row("2, any goal", "regional, PPO at SB3's settings, no decoder, no mirror loss (`--mirror-weight 0`), seed 1",
        "anygoal", "anygoal/task2-episodes.json", "runs/anygoal/task2/shaped/regional-any-polar-ppo-sb3-1M-s1"),
    Row("2, any goal", "regional, PPO at SB3's settings, no decoder, no mirror loss (`--mirror-weight 0`), seed 2",
        "anygoal", "anygoal/task2-episodes.json", "runs/anygoal/task2/shaped/regional-any-polar-ppo-sb3-1M-s2"),
    Row("2, any goal", "regional, no decoder, A3C (`--algo a3c`), seed 1", "anygoal", "anygoal/task2-episodes.json",
        "runs/anygoal/task2/shaped/regional-any-polar-noaux-s1", headline=False),
    Row("2, any goal", "A3C, no decoder, seed 1", "anygoal", "anygoal/task2-episodes.json",
        "runs/anygoal/task2/shaped/a3c-any-polar-noaux-s1", headline=False),
    Row("2, any goal", "A3C, no decoder, seed 1, at the regional runs' frames", "anygoal", "anygoal/task2-episodes.json",
        "runs/anygoal/task2/shaped/a3c-any-polar-noaux-1M-s1"),
    Row("2, any goal", "Stable-Baselines3 PPO (its image defaults, the RL Zoo's Atari settings), seed 1", "anygoal",
        "anygoal/task2-episodes.json", "runs/anygoal/task2/shaped/sb3-ppo-polar-s1"),
    Row("3, any goal", "regional, no decoder, A3C, inside share 0.7, seed 1", "anygoal", "anygoal/task3-episodes.json",
        "runs/anygoal/task3/shaped/regional-any-polar-noaux-inside07-s1", headline=False),
    Row("3, any goal", "A3C, with the decoder, seed 1", "anygoal", "anygoal/task3-episodes.json",
        "runs/anygoal/task3/shaped/a3c-any-polar-s1", headline=False),
    Row("3, any goal", "A3C, no decoder, 3 workers, seed 1, at the regional runs' frames", "anygoal",
        "anygoal/task3-episodes.json", "runs/anygoal/task3/shaped/a3c-any-polar-noaux-2p5M-s1"),
    Row("3, any goal", "regional, no decoder, A3C, entropy annealed to 0, 3 workers, seed 1 (SB3's frames)", "anygoal",
        "anygoal/task3-episodes.json", "runs/anygoal/task3/shaped/regional-any-polar-ent0-2p5M-s1", headline=False),
    Row("3, any goal", "regional, `--mirror-weight 0`, inside share 0.7, 3 workers, seed 1", "anygoal",
        "anygoal/task3-episodes.json", "runs/anygoal/task3/shaped/regional-any-polar-ppo-sb3-inside07-2p5M-s1", headline=False),
    Row("3, any goal", "regional, `--mirror-weight 0`, inside share 0.7, 3 workers, seed 2", "anygoal",
        "anygoal/task3-episodes.json", "runs/anygoal/task3/shaped/regional-any-polar-ppo-sb3-inside07-2p5M-s2", headline=False),
    Row("3, any goal", "regional, the `--goals any` defaults but `--mirror-weight 0` (12 workers), seed 1", "anygoal",
        "anygoal/task3-episodes.json", "runs/anygoal/task3/shaped/regional-any-polar-ppo-2p5M-s1", headline=False),
    Row("3, any goal", "regional, the `--goals any` defaults but `--mirror-weight 0` (12 workers), seed 2", "anygoal",
        "anygoal/task3-episodes.json", "runs/anygoal/task3/shaped/regional-any-polar-ppo-2p5M-s2", headline=False),
    Row("3, any goal", "regional, the `--goals any` defaults but `--after-hit any` (the mirror loss, no mask after a "
        "hit), seed 1", "anygoal", "anygoal/task3-episodes.json", "runs/anygoal/task3/shaped/regional-any-polar-ppo-mirror1-2p5M-s1", headline=False),
    Row("3, any goal", "regional, the `--goals any` defaults but `--after-hit any` (the mirror loss, no mask after a "
        "hit), seed 2", "anygoal", "anygoal/task3-episodes.json", "runs/anygoal/task3/shaped/regional-any-polar-ppo-mirror1-2p5M-s2", headline=False),
    Row("3, any goal", "regional, the `--goals any` defaults (PPO at SB3's settings, no decoder, the mirror loss, "
        "no forward after a hit), no option, seed 1", "anygoal", "anygoal/task3-episodes.json",
        "runs/anygoal/task3/shaped/regional-any-polar-ppo-turn-2p5M-s1"),
    Row("3, any goal", "regional, the `--goals any` defaults (PPO at SB3's settings, no decoder, the mirror loss, "
        "no forward after a hit), no option, seed 2", "anygoal", "anygoal/task3-episodes.json",
        "runs/anygoal/task3/shaped/regional-any-polar-ppo-turn-2p5M-s2"),
    Row("3, any goal", "regional, the `--goals any` defaults (PPO at SB3's settings, no decoder, the mirror loss, "
        "no forward after a hit), no option, seed 3", "anygoal", "anygoal/task3-episodes.json",
        "runs/anygoal/task3/shaped/regional-any-polar-ppo-turn-2p5M-s3"),
    Row("3, any goal", "Stable-Baselines3 PPO (its image defaults, the RL Zoo's Atari settings), seed 1", "anygoal",
        "anygoal/task3-episodes.json", "runs/anygoal/task3/shaped/sb3-ppo-polar-s1"),
    Row("3, any goal, gaussian noise ×1", "regional, `--mirror-weight 0`, trained on the lattice, seed 1, "
        "dead reckoning", "noise", "robustness/task3-any-gaussian-1.json",
        "runs/anygoal/task3/shaped/regional-any-polar-ppo-2p5M-s1"),
    Row("3, any goal, gaussian noise ×1", "regional, the `--goals any` defaults, trained on the lattice, seed 3, "
        "dead reckoning", "noise", "robustness/task3-any-gaussian-1.json",
        "runs/anygoal/task3/shaped/regional-any-polar-ppo-turn-2p5M-s3"),
    Row("3, any goal, gaussian noise ×1", "the same, re-localised (`--relocalise`)", "noise",
        "robustness/task3-any-gaussian-1-relocalised.json", "runs/anygoal/task3/shaped/regional-any-polar-ppo-turn-2p5M-s3"),
    Row("3, any goal, gaussian noise ×1", "regional, `--mirror-weight 0`, trained under that noise on twice "
        "the frames, seed 1, dead reckoning", "noise", "robustness/task3-any-gaussian-1.json",
        "runs/anygoal/task3/shaped/regional-any-polar-ppo-gauss-5M-s1"),
    Row("3, any goal, gaussian noise ×1", "the same, re-localised from its database (`--relocalise`)", "noise",
        "robustness/task3-any-gaussian-1-relocalised.json", "runs/anygoal/task3/shaped/regional-any-polar-ppo-gauss-5M-s1"),
    Row("3, any goal, gaussian noise ×1", "the same, seed 2, dead reckoning", "noise",
        "robustness/task3-any-gaussian-1.json", "runs/anygoal/task3/shaped/regional-any-polar-ppo-gauss-5M-s2"),
    Row("3, any goal, gaussian noise ×1", "the same, seed 2, re-localised (`--relocalise`)", "noise",
        "robustness/task3-any-gaussian-1-relocalised.json", "runs/anygoal/task3/shaped/regional-any-polar-ppo-gauss-5M-s2"),
    Row("3, any goal, gaussian noise ×1", "regional, the `--goals any` defaults, trained under that noise on twice "
        "the frames, seed 3, dead reckoning", "noise", "robustness/task3-any-gaussian-1.json",
        "runs/anygoal/task3/shaped/regional-any-polar-ppo-turn-gauss-5M-s3"),
    Row("3, any goal, gaussian noise ×1", "the same, re-localised (`--relocalise`)", "noise",
        "robustness/task3-any-gaussian-1-relocalised.json",
        "runs/anygoal/task3/shaped/regional-any-polar-ppo-turn-gauss-5M-s3"),
)


def _load(results: Path, name: str, cache: dict[str, dict]) -> dict:
    if name not in cache:
        cache[name] = json.loads((results / name).read_text())
    return cache[name]


def _frames(value) -> str:
    return MISSING if value is None else f"{int(value):,}"


def _minutes(seconds) -> str:
    return MISSING if seconds is None else f"{float(seconds) / 60:.1f}"


def _own_record(result: dict, frames, seconds, machine: str) -> tuple:
    """(frames, seconds, machine), preferring what an evaluation row records of its run's training itself
    (``frames``, ``train_minutes``, ``machine``: rows evaluated since distnav writes them) over ``frames``,
    ``seconds`` and ``machine`` read elsewhere."""
    if result.get("frames") is not None:
        frames = result["frames"]
    if result.get("train_minutes") is not None:
        seconds = float(result["train_minutes"]) * 60
    if isinstance(result.get("machine"), dict) and _machine(result["machine"]) != MISSING:
        machine = _machine(result["machine"])
    return frames, seconds, machine


def _machine(machine: dict | None) -> str:
    if not machine or not machine.get("cpu"):
        return MISSING
    cpu = machine["cpu"] + (f" ({machine['isa']})" if machine.get("isa") else "")
    cores = machine.get("cores")
    return cpu if cores is None else f"{cpu}, {cores} cores"


def _machines(machines: list[dict] | None) -> str:
    said = [_machine(m) for m in machines or []]
    said = [m for m in dict.fromkeys(said) if m != MISSING]
    return " + ".join(said) if said else MISSING


def _success(result: dict) -> str:
    return f"{result['successes']}/{result['trials']}"


def _spl(result: dict) -> str:
    return MISSING if result.get("spl") is None else f"{result['spl']:.2f}"


def cells(row: Row, results: Path = RESULTS, cache: dict[str, dict] | None = None) -> list[str]:
    """The row's cells, in :data:`COLUMNS`' order, read from its file."""
    cache = {} if cache is None else cache
    record = _load(results, row.file, cache)
    if row.kind == "demo":
        result = next(r for r in record["table"] if r["method"] == row.key)
        frames, seconds, machine = result.get("frames"), result.get("train_s"), _machine(record.get("machine"))
    elif row.kind == "anygoal-demo":
        result = record["result"]
        frames, seconds, machine = result.get("frames"), result.get("train_s"), _machine(record.get("machine"))
    elif row.kind == "table2":
        result = record["runs"][row.key]
        facts = _load(results, "run_facts.json", cache).get(row.key, {})
        frames, seconds, machine = _own_record(result, facts.get("frames"), facts.get("elapsed_s"),
                                               _machines(facts.get("machines")))
    elif row.kind in ("anygoal", "noise"):
        result = record["runs"][row.key]
        budget = result.get("budget") or {}
        frames, seconds, machine = _own_record(result, budget.get("trained_frames"), budget.get("trained_s"), MISSING)
    else:
        raise ValueError(f"unknown row kind {row.kind!r}")
    files = row.file + (", run_facts.json" if row.kind == "table2" else "")
    method = row.method
    algo = record.get("settings", {}).get("algo") if row.kind == "demo" else None
    if algo is not None:  # the learner both demo runs trained with
        method = method.replace(" (`make demo`", f", `--algo {algo}` (`make demo`")
    return [row.task, method, _success(result), _spl(result), _frames(frames), _minutes(seconds), machine, files]


HEADLINE: tuple[Row, ...] = tuple(row for row in ROWS if row.headline)
"""README's rows."""


def render(results: Path = RESULTS, rows: tuple[Row, ...] = HEADLINE) -> str:
    """The markdown table (header, rule, one line per row; README's rows unless told), ending in a newline."""
    cache: dict[str, dict] = {}
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(cells(row, results, cache)) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def quoted(text: str) -> str:
    """What ``text`` (README's) holds between the results markers."""
    start = text.index(BEGIN) + len(BEGIN)
    return text[start:text.index(END, start)].strip("\n") + "\n"


def replace(text: str, table: str) -> str:
    """``text`` with ``table`` between the results markers."""
    start = text.index(BEGIN) + len(BEGIN)
    end = text.index(END, start)
    return text[:start] + "\n" + table + text[end:]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv not in ([], ["--write"]):
        print("usage: python -m experiments.readme_results [--write]", file=sys.stderr)
        return 2
    if not argv:
        sys.stdout.write(render())
        return 0
    pages = {README: render(), ALL_RESULTS: render(rows=ROWS)}
    texts = {page: page.read_text() for page in pages}
    for page, now in texts.items():
        if BEGIN not in now or END not in now:
            print(f"error: {page}: no {BEGIN} … {END} markers to write the table between", file=sys.stderr)
            return 2
    for page, table in pages.items():
        text = replace(texts[page], table)

        def write(path: Path, text: str = text) -> None:
            path.write_text(text)

        atomic_write(page, write)
        print(f"wrote the results table into {page}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
