"""`distnav train` and `distnav plot` as a user runs them: both methods, every run file, resume, Ctrl-C, a killed worker."""

from __future__ import annotations

import csv
import errno
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from PIL import Image
from click.testing import CliRunner

from conftest import assert_error, run
from distnav.runs import load_checkpoint, load_models
from distnav.train.handoffs import read_handoffs
from distnav.train.runlog import EPISODE_FIELDS
from distnav_cli.main import main
from scenes import tiny_task

DISTNAV = str(Path(sys.executable).parent / "distnav")
FAST = ["--envs-per-worker", "2", "--n-steps", "10", "--max-episode-steps", "15", "--no-tensorboard"]
HALVES = [{"name": "west", "box": [0, 0, 1.0, 1.2]}, {"name": "east", "box": [1.0, 0, 2.0, 1.2]}]


@pytest.fixture(scope="module")
def task_path(tmp_path_factory):
    """The tiny room as two regions, west (exit into east) and east (holding the goal)."""
    return tiny_task(tmp_path_factory.mktemp("tiny2"), regions=HALVES)


def distnav(*args, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([DISTNAV, *map(str, args)], capture_output=True, text=True, timeout=timeout)


def rows_of(run_dir) -> list[dict]:
    with open(Path(run_dir) / "episodes.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_both_methods_train_and_write_every_file_then_resume_and_plot(task_path, tmp_path):
    regional, a3c = tmp_path / "regional", tmp_path / "a3c"
    # An episode budget (per region): every region trains, whichever worker starts first.
    # Progress every 0.05 s: on a fast CPU (an AVX-512 EPYC) the 25 episodes a region took under 0.5 s, no line.
    common = ["--task", task_path, *FAST, "--episodes", 25, "--checkpoint-interval", 0.3, "--progress-interval", 0.05,
              "--decoder-resolution", 8]
    done = distnav("train", *common, "--out", regional)
    assert done.returncode == 0, done.stderr
    assert "frames/s" in done.stdout and "checkpoint:" in done.stdout
    assert "f/s" in done.stderr and "west" in done.stderr  # the progress lines
    assert re.search(r"memory: about \d+\.\d GiB at the peak \(2 × ", done.stderr)  # the estimate it was checked by
    # The rest in this process (CliRunner): the same command, without a second interpreter and fork server to start.
    code, out = run("train", *common, "--regions", "none", "--out", a3c)
    assert code == 0, out

    for run_dir, heads in ((regional, ["west", "east"]), (a3c, ["all"])):
        config = yaml.safe_load((run_dir / "config.yaml").read_text())
        assert config["train"]["episodes"] == 25 and config["train"]["max_frames"] is None and config["train"]["seed"] == 1
        assert [w["seed"] for w in config["workers"]] == [1, 2]  # same number of workers for both methods
        assert config["distnav_version"] and config["task"]["agent"]["resolution"] == 32
        assert config["train"]["model"]["decoder_resolution"] == 8  # --decoder-resolution
        models = load_models(run_dir / "checkpoint.pt", task_hash=config["task_hash"])
        assert models.region_names == heads
        assert all(load_checkpoint(p).models.region_names == heads for p in (run_dir / "checkpoints").glob("frames-*.pt"))
        assert load_checkpoint(run_dir).counters["frames"] >= 200  # a few hundred frames
        rows = rows_of(run_dir)
        assert list(rows[0]) == EPISODE_FIELDS and {r["region"] for r in rows} == set(heads)
        # The final validation of its handoffs: logged, and its weights kept for evaluation.
        assert {r["head"] for r in read_handoffs(run_dir)} == set(heads) and (run_dir / "best.pt").is_file()
    assert "kept for evaluation" in out and "weakest handoff" in out
    assert config["method"] == "a3c"

    # Resume with a larger budget: counters continue, nothing earlier is lost.
    before = load_checkpoint(regional).counters
    old_rows = rows_of(regional)
    code, out = run("train", "--resume", regional, "--episodes", 40)
    assert code == 0, out
    after = load_checkpoint(regional).counters
    assert after["frames"] > before["frames"] and after["updates"] > before["updates"]
    assert all(a >= 40 and a > b for a, b in zip(after["episodes"], before["episodes"]))
    rows = rows_of(regional)
    assert rows[: len(old_rows)] == old_rows and len(rows) == after["episodes_logged"]
    for head in ("west", "east"):
        numbers = [int(r["episode"]) for r in rows if r["region"] == head]
        assert sorted(numbers) == list(range(1, len(numbers) + 1))  # no episode counted twice
    assert yaml.safe_load((regional / "config.yaml").read_text())["train"]["episodes"] == 40
    assert float(rows[-1]["wall_time"]) >= float(old_rows[-1]["wall_time"])

    assert_error(["train", "--resume", regional, "--lr", 0.1], "can change, not --lr")
    assert_error(["train", "--resume", regional, "--episodes", 30], "every region has its 30 episodes already")
    assert_error(["train", *common, "--out", regional], "a run already exists", "--force")

    figure = tmp_path / "curves.png"
    code, out = run("plot", "--run", regional, "--run", a3c, "--out", figure)
    assert code == 0, out
    assert figure.stat().st_size > 10_000
    assert Image.open(figure).size[0] > 1_500  # a third column: each head's weakest handoff against frames


def test_bad_input_is_one_line_and_status_2(task_path, tmp_path):
    for args, message in [
        (["--task", "nowhere"], "unknown task"),
        (["--task", task_path, "--regions", tmp_path / "missing.yaml"], "no such file"),
        (["--task", task_path, "--time-budget", "soon"], "time_budget"),
        (["--task", task_path, "--resolution", 4], "resolution"),
    ]:
        code, out = run("train", *args, "--out", tmp_path / "run")
        lines = out.strip().splitlines()
        assert code == 2, out
        assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], out  # nothing else
    assert not (tmp_path / "run").exists()
    # The error line goes to stderr: stdout stays empty for a script that reads it.
    done = CliRunner().invoke(main, ["train", "--task", "nowhere", "--out", str(tmp_path / "run")])
    assert done.exit_code == 2 and done.stdout == "" and done.stderr.startswith("error: unknown task"), done.output


@pytest.mark.parametrize("option, value, message", [
    ("--lr", "nan", "lr: must be finite and positive, got nan"),
    ("--lr", "-1", "lr: must be finite and positive, got -1.0"),
    ("--entropy-coef", "inf", "entropy_coef: must be finite and not negative, got inf"),
    ("--entropy-final", "-1", "entropy_final: must be finite and not negative, got -1.0"),
    ("--entropy-final", "0", "entropy_final: falls over a frame budget; give --max-frames"),
    ("--gamma", "1.5", "gamma: must be in [0, 1], got 1.5"),
    ("--turn-penalty", "-0.1", "turn_penalty: must be finite and not negative, got -0.1"),
    ("--turn-penalty", "nan", "turn_penalty: must be finite and not negative, got nan"),
    ("--max-grad-norm", "nan", "max_grad_norm: must be finite and positive"),
    ("--sync-interval", "inf", "sync_interval: must be finite and positive"),
    ("--rebalance", "nan", "rebalance: must be a success rate in (0, 1]"),
    ("--max-frames", "0", "max_frames: must be at least 1"),
    ("--stop-handoffs", "0", "stop_handoffs: must be a success rate in (0, 1], got 0.0"),
    ("--stop-handoffs", "1.5", "stop_handoffs: must be a success rate in (0, 1], got 1.5"),
    ("--stop-handoffs", "nan", "stop_handoffs: must be a success rate in (0, 1]"),
    ("--validate-every", "0", "validate_every: must be at least 1, got 0"),
    ("--stop-window", "0", "stop_window: must be at least 1, got 0"),
    ("--handoff-episodes", "-1", "handoff_episodes: must be at least 0, got -1"),
    ("--decoder-resolution", "6", "decoder_resolution: must be a power of two ≥ 4, got 6"),
])
def test_a_number_out_of_range_is_an_input_error_before_anything_starts(task_path, tmp_path, option, value, message):
    code, out = run("train", "--task", task_path, option, value, "--out", tmp_path / "run")
    lines = out.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], out
    assert not (tmp_path / "run").exists()


REFUSALS = {"ENOSPC": lambda: OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)),
            "torch": lambda: RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 64 vs 0")}
"""How a full disk reaches a checkpoint write: an OSError, or torch's RuntimeError of a broken stream."""


def _refusing_disk(monkeypatch, refusal: str) -> None:
    """torch.save (the checkpoints' writer) writes a few bytes, then fails as on a full disk."""
    import torch

    def save(obj, f, *args, **kwargs):
        if hasattr(f, "write"):  # a file object (distnav.io.save_torch), or a path
            f.write(b"PK\x03\x04")
        else:
            Path(f).write_bytes(b"PK\x03\x04")
        raise REFUSALS[refusal]()

    monkeypatch.setattr(torch, "save", save)


def _leftovers(run_dir: Path) -> list[str]:
    """Temporary files (atomic_write's are hidden: .<stem>.*) left in the run folder."""
    return sorted(p.name for p in run_dir.rglob(".*") if p.is_file())


@pytest.mark.parametrize("refusal", sorted(REFUSALS))
def test_a_full_disk_at_the_final_checkpoint_is_one_line_and_keeps_the_earlier_one(task_path, tmp_path,
                                                                                   monkeypatch, refusal):
    out = tmp_path / "run"
    code, text = run("train", "--task", task_path, *FAST, "--max-frames", 200, "--out", out)
    assert code == 0, text
    before = load_checkpoint(out)
    _refusing_disk(monkeypatch, refusal)
    code, text = run("train", "--resume", out, "--max-frames", 400)
    errors = [line for line in text.splitlines() if line.startswith("error:")]
    assert code == 1 and len(errors) == 1 and "Traceback" not in text, text
    assert errors[0].startswith(f"error: could not write checkpoint {out / 'checkpoint.pt'}: "), errors[0]
    assert "needs about" in errors[0] and "the earlier file there is kept" in errors[0], errors[0]
    if refusal == "ENOSPC":
        assert "no space left on device" in errors[0], errors[0]
    monkeypatch.undo()
    kept = load_checkpoint(out)  # the earlier checkpoint, intact
    assert kept.counters["frames"] == before.counters["frames"] < 400 and kept.status == "budget"
    assert _leftovers(out) == []


def test_a_full_disk_at_a_periodic_checkpoint_stops_the_run_in_one_line(task_path, tmp_path, monkeypatch):
    out = tmp_path / "run"
    code, text = run("train", "--task", task_path, *FAST, "--max-frames", 200, "--checkpoint-interval", 0.3,
                     "--out", out)
    assert code == 0, text
    frames = load_checkpoint(out).counters["frames"]
    _refusing_disk(monkeypatch, "ENOSPC")
    code, text = run("train", "--resume", out, "--max-frames", 10**9)  # stopped by the refused periodic checkpoint
    errors = [line for line in text.splitlines() if line.startswith("error:")]
    assert code == 1 and len(errors) == 1 and "Traceback" not in text, text
    assert "could not write checkpoint" in errors[0] and "no space left on device" in errors[0], errors[0]
    assert f"{out / 'checkpoint.pt'}" in errors[0] and "kept, intact" in errors[0], errors[0]
    monkeypatch.undo()
    assert load_checkpoint(out).counters["frames"] == frames
    assert _leftovers(out) == []


class Training:
    """A `distnav train` subprocess whose stderr lines are collected as they come."""

    def __init__(self, *args):
        self.proc = subprocess.Popen([DISTNAV, "train", *map(str, args)], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self.reader = threading.Thread(target=lambda: self.lines.extend(iter(self.proc.stderr.readline, "")),
                                       daemon=True)
        self.reader.start()

    def wait_for_progress(self, timeout=90.0) -> None:
        """Until a progress line reports trained frames ("[3s] 1,240 frames ...")."""
        deadline = time.time() + timeout
        while not any(re.match(r"\[\w+\] [1-9][\d,]* frames", line) for line in self.lines):
            assert self.proc.poll() is None, "".join(self.lines)
            assert time.time() < deadline, "no progress line in time:\n" + "".join(self.lines)
            time.sleep(0.1)

    def workers(self) -> list[int]:
        """Pids of the worker processes: the children of the trainer's multiprocessing fork server."""
        children = lambda pid: [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]  # noqa: E731
        servers = [c for c in children(self.proc.pid) if b"forkserver" in Path(f"/proc/{c}/cmdline").read_bytes()]
        return sorted(w for server in servers for w in children(server))

    def finish(self, timeout=45.0) -> tuple[int, str, str]:
        self.proc.wait(timeout=timeout)
        out = self.proc.stdout.read()
        self.reader.join(5)
        return self.proc.returncode, out, "".join(self.lines)


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_saves_a_loadable_checkpoint_and_prints_a_summary(task_path, tmp_path, stop_signal):
    training = Training("--task", task_path, *FAST, "--max-frames", 10**9, "--progress-interval", 0.5, "--out", tmp_path / "r")
    training.wait_for_progress()
    training.proc.send_signal(stop_signal)
    code, out, err = training.finish()
    assert code == 130, err
    assert "interrupted" in out and "frames" in out
    ckpt = load_checkpoint(tmp_path / "r")
    assert ckpt.status == "interrupted" and ckpt.counters["frames"] > 0
    assert ckpt.models.region_names == ["west", "east"]
    assert len(rows_of(tmp_path / "r")) == ckpt.counters["episodes_logged"]


def test_a_killed_worker_stops_the_run_with_an_error(task_path, tmp_path):
    training = Training("--task", task_path, *FAST, "--max-frames", 10**9, "--progress-interval", 0.5, "--out", tmp_path / "r")
    training.wait_for_progress()
    workers = training.workers()
    assert len(workers) == 2
    started = time.time()
    os.kill(workers[1], signal.SIGKILL)
    code, out, err = training.finish(timeout=45)
    assert code == 1 and time.time() - started < 30
    assert "worker 1 (region east) was killed by signal 9 (SIGKILL, which on Linux is most often the kernel's " in err
    assert load_checkpoint(tmp_path / "r").status == "failed"


def test_workers_stop_when_the_trainer_is_killed_outright(task_path, tmp_path):
    training = Training("--task", task_path, *FAST, "--max-frames", 10**9, "--progress-interval", 0.5, "--out", tmp_path / "r")
    training.wait_for_progress()
    workers = training.workers()
    assert len(workers) == 2
    training.proc.kill()  # SIGKILL: no handler runs, no stop flag is set
    training.finish()

    def running(pid: int) -> bool:
        try:
            return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
        except FileNotFoundError:
            return False

    deadline = time.time() + 30
    while any(running(w) for w in workers):
        assert time.time() < deadline, "orphaned workers kept running after the trainer died"
        time.sleep(0.2)
