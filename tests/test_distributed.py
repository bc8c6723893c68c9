"""Training on several machines (distnav.train.distributed): two ranks launched by ``torchrun --standalone`` on
one machine, gloo on loopback, a tiny two-region task. One run directory, episodes from both ranks and both
regions, equal parameters on both ranks after the last synchronisation, a checkpoint that evaluates and
resumes on one rank; a killed rank stops the other, which saves and names it."""

from __future__ import annotations

import csv
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from conftest import run
from distnav.runs import load_checkpoint
from distnav.train.distributed import deal_workers
from distnav.train.worker import WorkerSpec
from scenes import tiny_task

TWO_REGIONS = [{"name": "west", "box": [0, 0, 1.0, 1.2]}, {"name": "east", "box": [1.0, 0, 2.0, 1.2]}]
OPTIONS = ["--envs-per-worker", "2", "--n-steps", "10", "--no-tensorboard", "--max-episode-steps", "60",
           "--checkpoint-interval", "600", "--sync-interval", "2", "--precision", "fp32"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def torchrun(*args, launch=False) -> subprocess.Popen:
    """Two ranks of `distnav train` on this machine: by torchrun, or by `distnav launch` (the same launcher,
    called in its process: the ranks are its children)."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    ranks = ["--standalone", "--nproc-per-node", "2"]
    launcher = ["-m", "distnav_cli", "launch", *ranks] if launch else ["-m", "torch.distributed.run", *ranks, "-m",
                                                                        "distnav_cli"]
    return subprocess.Popen([sys.executable, *launcher, "train", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    return tiny_task(tmp_path_factory.mktemp("two"), regions=TWO_REGIONS)


def test_workers_are_dealt_to_the_ranks():
    specs = [WorkerSpec(k, f"h{k // 2}", k // 2, f"h{k // 2}", None, None, 0.0) for k in range(6)]  # 3 heads × 2

    def deal(world, by_head=True):
        return [[(s.rank, s.head_index) for s in share] for share in deal_workers(specs, 3, world, by_head)]

    assert deal(2) == [[(0, 0), (1, 0), (2, 2), (3, 2)], [(4, 1), (5, 1)]]  # a head's workers stay on one rank
    assert deal(3) == [[(0, 0), (1, 0)], [(2, 1), (3, 1)], [(4, 2), (5, 2)]]
    assert deal(4) == [[(0, 0), (1, 2)], [(2, 0), (3, 2)], [(4, 1)], [(5, 1)]]  # more ranks than heads: by worker
    assert deal(8)[6:] == [[(6, 0)], [(7, 0)]]  # more ranks than workers: copies, so every rank has work
    assert [len(share) for share in deal(2, by_head=False)] == [3, 3]  # the baseline: its workers dealt evenly


@pytest.mark.parametrize("local_ranks, own_session", [("2", True), ("1", False), (None, False)])
def test_workers_of_ranks_on_one_machine_leave_the_ranks_session(local_ranks, own_session):
    env = {k: v for k, v in os.environ.items() if k != "LOCAL_WORLD_SIZE"}
    if local_ranks is not None:
        env["LOCAL_WORLD_SIZE"] = local_ranks
    code = ("import os; from distnav.train.distributed import share_cores_as_one_machine; "
            "share_cores_as_one_machine(); print(os.getsid(0) == os.getpid())")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == str(own_session), out.stderr


def _sync_rank(rank: int, port: int, out) -> None:
    """One of two gloo ranks: a shared parameter both train and a head each; start apart, change, synchronise
    (once per mode)."""
    import datetime

    import torch
    import torch.distributed as dist

    from distnav.train.distributed import ParameterSync

    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    dist.init_process_group("gloo", rank=rank, world_size=2, timeout=datetime.timedelta(seconds=30))
    for mode in ("sum", "average"):
        shared, head0, head1 = torch.full((3,), 5.0 * rank), torch.zeros(2), torch.zeros(2)
        sync = ParameterSync([shared, head0, head1], [True, rank == 0, rank == 1], mode)
        start = shared.tolist()  # rank 0's: broadcast at the start
        shared += rank + 1.0  # rank 0 moves it by 1, rank 1 by 2
        (head0 if rank == 0 else head1).add_(10.0 * (rank + 1))
        sync.synchronise()
        out.put((mode, rank, start, shared.tolist(), head0.tolist(), head1.tolist()))
    dist.destroy_process_group()


def test_the_ranks_changes_are_summed_or_averaged():
    import multiprocessing as mp

    port = _free_port()
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    procs = [ctx.Process(target=_sync_rank, args=(r, port, out)) for r in range(2)]
    for p in procs:
        p.start()
    results = sorted(out.get(timeout=60) for _ in range(4))
    for p in procs:
        p.join(30)
    moved = {"sum": 3.0, "average": 1.5}  # 1 + 2 summed, or their mean
    assert [(mode, rank) for mode, rank, *_ in results] == [("average", 0), ("average", 1), ("sum", 0), ("sum", 1)]
    for mode, rank, start, shared, head0, head1 in results:
        assert start == [0.0] * 3, (mode, rank)  # one starting point: rank 0's
        assert shared == [moved[mode]] * 3, (mode, rank)
        assert head0 == [10.0] * 2 and head1 == [20.0] * 2, (mode, rank)  # a head trained on one rank reaches both


@pytest.mark.slow
def test_two_ranks_train_one_run_that_keeps_its_budget_evaluates_and_resumes_on_one(task, tmp_path):
    """One run on two ranks. Each rank learns the others' frames only at a synchronisation (every 2 s here):
    between two it trains its share of the frames left, so the run ends within one update per worker of its
    budget, not one interval."""
    out, budget = tmp_path / "run", 4000
    proc = torchrun("--task", task, "--out", out, "--max-frames", budget, *OPTIONS)
    text = proc.communicate(timeout=180)[0]
    assert proc.returncode == 0, text
    workers, per_update = 2, 2 * 10  # one per region; --envs-per-worker 2 × --n-steps 10
    frames = load_checkpoint(out).counters["frames"]
    assert budget <= frames <= budget + workers * per_update, text
    assert f"the frame budget is reached ({frames:,} ≥ {budget:,} frames)" in text, text
    assert "rank 0: west; rank 1: east" in text  # the split, printed ...
    workers = yaml.safe_load((out / "config.yaml").read_text())["workers"]
    assert [(w["region"], w["on_rank"]) for w in workers] == [("west", 0), ("east", 1)]  # ... and saved
    with open(out / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {(r["region"], r["rank"]) for r in rows} == {("west", "0"), ("east", "1")}  # one log, both ranks
    digests = re.findall(r"rank (\d): \d+ synchronisations.*parameters after the last: (\w+)", text)
    assert sorted(r for r, _ in digests) == ["0", "1"] and len({d for _, d in digests}) == 1, text
    code, output = run("build-db", "--run", out)
    assert code == 0, output
    code, output = run("evaluate", "--task", task, "--run", out, "--trials", "4", "--max-steps", "30")
    assert code == 0 and "4 trials" in output, output
    code, output = run("train", "--resume", out, "--max-frames", 5000)  # on one rank, without torchrun
    assert code == 0 and "frame budget" in output, output


def _rank_process(rank: int, parent: int) -> int | None:
    """The pid of torchrun's child with RANK=rank."""
    for pid in os.listdir("/proc"):
        try:
            environ = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
            stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError, ValueError):
            continue
        if int(stat[1]) == parent and f"RANK={rank}".encode() in environ:
            return int(pid)
    return None


@pytest.mark.slow
def test_a_killed_rank_stops_the_other_which_saves_and_names_it(task, tmp_path):
    out = tmp_path / "run"
    proc = torchrun("--task", task, "--out", out, "--max-frames", 10**8, *OPTIONS, launch=True)
    try:
        deadline = time.time() + 60
        while not (out / "checkpoint.pt").exists() and not list(out.glob("episodes.csv")) and time.time() < deadline:
            time.sleep(0.5)
        time.sleep(2)  # a synchronisation or two
        victim = _rank_process(1, proc.pid)
        assert victim is not None
        os.kill(victim, signal.SIGKILL)
        killed = time.time()
        text = proc.communicate(timeout=60)[0]
    finally:
        proc.kill()
    assert proc.returncode != 0 and time.time() - killed < 60
    assert re.search(r"error: rank 0: lost the other ranks in a synchronisation: rank 1 failed", text), text
    assert "error: launch: rank 1 of `distnav train` exited with status -9" in text, text
    assert (out / "checkpoint.pt").is_file()


def test_launch_is_torchrun_with_distnavs_defaults():
    from distnav.errors import DistnavError
    from distnav_cli.launch import torchrun_arguments

    argv, command = torchrun_arguments(["--nnodes", "2", "--rdzv-endpoint", "h:1", "train", "--task", "3"])
    assert command == "train" and argv == ["--nnodes", "2", "--rdzv-endpoint", "h:1", "--rdzv-backend", "c10d",
                                           "--rdzv-conf", "join_timeout=60", "-m", "distnav_cli", "train", "--task", "3"]
    argv, _ = torchrun_arguments(["--standalone", "--rdzv_conf=join_timeout=5", "train"])
    assert argv == ["--standalone", "--rdzv_conf=join_timeout=5", "-m", "distnav_cli", "train"]  # given: kept
    with pytest.raises(DistnavError, match="then the command"):
        torchrun_arguments(["--nnodes", "2"])


def test_a_rendezvous_that_cannot_form_fails_in_one_line(task, tmp_path):
    port = _free_port()
    start = time.time()
    proc = subprocess.run([sys.executable, "-m", "distnav_cli", "launch", "--nnodes", "2", "--nproc-per-node", "1",
                           "--rdzv-endpoint", f"127.0.0.1:{port}", "--rdzv-conf", "join_timeout=2", "train",
                           "--task", task, "--out", tmp_path / "run"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and time.time() - start < 60, proc.stderr  # the second machine never comes
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "did not form: not all 2 machine(s) joined within 2 s" in errors[0], proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "run").exists()
