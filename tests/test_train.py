"""The trainer end to end on tiny tasks: learning on a frame budget, determinism, failures, checks before spawning."""

from __future__ import annotations

import csv
import dataclasses
import multiprocessing as mp
import os
import signal
import sys
import time
import types
from pathlib import Path

import pytest
import torch
import yaml

from distnav.config import load_task
from distnav.errors import ConfigError
from distnav.model import ModelConfig, RegionModels
from distnav.runs import load_checkpoint, this_machine
from distnav.train_config import TrainConfig, profile_config
from distnav.train import trainer
from distnav.train.budget import FrameShare
from distnav.train.counters import RebalanceSignals, SharedCounters
from distnav.train.supervisor import handle_messages
from distnav.train.trainer import train
from distnav.train.worker import WorkerSpec, run_worker
from scenes import tiny_task, two_rooms, write_task


@pytest.fixture(scope="module")
def task_path(tmp_path_factory):
    return tiny_task(tmp_path_factory.mktemp("tiny"))


def small(task_path, out, profile="paper", **kw) -> TrainConfig:
    """A small, fast config of the paper's profile (Eq. 1 reward, lr 1e-3: it learns the tiny room in the
    fewest frames): 4 envs × 10 steps per update, short episodes, no TensorBoard."""
    base = dict(task=str(task_path), out=str(out), envs_per_worker=4, n_steps=10, max_episode_steps=15,
                progress_interval=60.0, tensorboard=False, precision="fp32")  # bf16: tests/test_precision.py
    return profile_config(profile, **{**base, **kw})


def read_rows(run_dir) -> list[dict]:
    with open(Path(run_dir) / "episodes.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_a_single_worker_run_is_deterministic(task_path, tmp_path):
    runs = []
    for name in ("a", "b"):
        train(small(task_path, tmp_path / name, max_frames=1_200, seed=7))
        runs.append((load_checkpoint(tmp_path / name), read_rows(tmp_path / name)))
    (ckpt_a, rows_a), (ckpt_b, rows_b) = runs
    state_a, state_b = ckpt_a.models.state_dict(), ckpt_b.models.state_dict()
    assert all(torch.equal(state_a[k], state_b[k]) for k in state_a)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_time"} for r in rows]  # noqa: E731
    assert strip(rows_a) == strip(rows_b) and len(rows_a) > 10
    torch.manual_seed(7)  # the trainer's initial weights: training did move them
    initial = RegionModels(ckpt_a.models.config, ["room"]).state_dict()
    assert not torch.equal(initial["encoder.fc.weight"], state_a["encoder.fc.weight"])


def test_the_run_directory_holds_the_resolved_config_and_the_checkpoint(task_path, tmp_path):
    out = tmp_path / "run"
    result = train(small(task_path, out, max_frames=400, lr=5e-4, tensorboard=True), agent_overrides={"fov_deg": 70.0})
    try:
        import torch.utils.tensorboard  # noqa: F401  (the optional extra)

        installed = True
    except ImportError:
        installed = False
    assert (out / "tensorboard").is_dir() == installed
    saved = yaml.safe_load((out / "config.yaml").read_text())
    assert saved["distnav_version"] and saved["torch_version"] and saved["method"] == "regional"
    assert saved["train"]["lr"] == 5e-4 and saved["train"]["eps"] == 1e-8 and saved["train"]["model"]["resolution"] == 32
    assert saved["task"]["agent"]["fov_deg"] == 70.0
    assert saved["workers"] == [{"rank": 0, "region": "room", "seed": 1}]
    ckpt = load_checkpoint(result.checkpoint)
    assert ckpt.status == "budget" and ckpt.counters["frames"] == result.frames >= 400
    assert ckpt.counters["episodes_logged"] == len(read_rows(out))
    assert ckpt.task.agent.fov_deg == 70.0 and ckpt.models.region_names == ["room"]
    with pytest.raises(ConfigError, match="a run already exists"):
        train(small(task_path, out, max_frames=400))


def test_the_config_records_each_machine_that_trained_the_run(task_path, tmp_path, monkeypatch):
    out = tmp_path / "run"
    train(small(task_path, out, max_frames=200))
    here = this_machine()
    assert here["cpu"] and here["cores"] >= 1 and isinstance(here["bf16_engines"], bool)
    assert here["isa"] == torch.backends.cpu.get_cpu_capability()  # 'AVX2', 'AVX512', …
    machines = lambda: yaml.safe_load((out / "config.yaml").read_text())["machines"]  # noqa: E731
    assert machines() == [here]
    trainer._write_config(trainer.prepare_resume(out, {"max_frames": 400})[0])  # resumed here: no new entry
    assert machines() == [here]
    other = {**here, "cpu": "Another CPU", "bf16_engines": not here["bf16_engines"]}
    monkeypatch.setattr(trainer, "this_machine", lambda: other)
    trainer._write_config(trainer.prepare_resume(out, {"max_frames": 400})[0])  # resumed elsewhere
    assert machines() == [here, other]


def test_runs_that_cannot_start_fail_before_spawning(task_path, tmp_path):
    with pytest.raises(ConfigError, match="unknown task"):
        train(small("nonsense", tmp_path / "a", max_frames=10))
    bad_regions = tmp_path / "regions.yaml"
    bad_regions.write_text(yaml.safe_dump([{"name": "room", "box": [0, 0, 2, 1.2]}, {"name": "void", "box": [10, 10, 12, 12]}]))
    with pytest.raises(ConfigError, match="contains no traversable cell"):
        train(small(task_path, tmp_path / "b", max_frames=10, regions=str(bad_regions)))
    with pytest.raises(ConfigError, match="expected a list of regions"):
        bad_regions.write_text("regions: 3\n")
        train(small(task_path, tmp_path / "b", max_frames=10, regions=str(bad_regions)))
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ConfigError, match="cannot write the run directory"):
        train(small(task_path, blocker / "run", max_frames=10))
    with pytest.raises(ConfigError, match="gamma"):
        train(small(task_path, tmp_path / "c", max_frames=10, gamma=2.0))
    assert not (tmp_path / "b").exists() and not (tmp_path / "c").exists()


def test_a_missing_or_failing_tensorboard_is_said_as_what_it_is(tmp_path, monkeypatch):
    from distnav.train.runlog import RunLog

    def note(tensorboard: bool = True) -> str | None:
        log = RunLog(tmp_path, ["room"], tensorboard)
        log.close()
        return log.tensorboard_note

    monkeypatch.delitem(sys.modules, "torch.utils.tensorboard", raising=False)
    monkeypatch.setitem(sys.modules, "tensorboard", None)  # the optional package absent
    assert note() == "install the 'tensorboard' package, or pass --no-tensorboard"
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # torch's own part missing: not "install"
    assert note().startswith("TensorBoard did not load (ModuleNotFoundError: ")

    class Refused:
        def __init__(self, folder):
            raise PermissionError(13, "Permission denied", folder)

    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", types.SimpleNamespace(SummaryWriter=Refused))
    assert note() == f"cannot write {tmp_path / 'tensorboard'}: Permission denied; pass --no-tensorboard to train without it"
    assert note(tensorboard=False) is None  # not asked for: nothing to say


def test_a_run_is_refused_before_the_precision_probe_and_the_world(task_path, tmp_path, monkeypatch):
    out = tmp_path / "run"
    train(small(task_path, out, max_frames=200))
    before = (out / "checkpoint.pt").read_bytes()

    def spent(*args, **kwargs):
        raise AssertionError("the precision probe or the world ran before the run folder was checked")

    with monkeypatch.context() as patched:
        patched.setattr(trainer, "training_precision", spent)
        patched.setattr(trainer, "load_world", spent)
        with pytest.raises(ConfigError, match="a run already exists"):
            trainer.prepare(small(task_path, out, max_frames=200, precision="auto"))
        blocker = tmp_path / "file"
        blocker.write_text("")
        with pytest.raises(ConfigError, match="cannot write the run directory"):
            trainer.prepare(small(task_path, blocker / "run", max_frames=200))
    # --force removes the earlier run only once the new one passed its checks.
    bad_regions = tmp_path / "regions.yaml"
    bad_regions.write_text(yaml.safe_dump([{"name": "room", "box": [0, 0, 2, 1.2]},
                                           {"name": "void", "box": [10, 10, 12, 12]}]))
    with pytest.raises(ConfigError, match="contains no traversable cell"):
        trainer.prepare(small(task_path, out, max_frames=200, regions=str(bad_regions)), force=True)
    assert (out / "checkpoint.pt").read_bytes() == before


def test_a_users_regions_file_replaces_the_tasks_regions(task_path, tmp_path):
    regions = tmp_path / "halves.yaml"
    regions.write_text(yaml.safe_dump({"regions": [
        {"name": "west", "box": [0, 0, 1.0, 1.2]}, {"name": "east", "box": [1.0, 0, 2.0, 1.2]},
    ]}))
    result = train(small(task_path, tmp_path / "run", max_frames=400, regions=str(regions)))
    assert load_checkpoint(result.checkpoint).models.region_names == ["west", "east"]
    assert {r["region"] for r in read_rows(tmp_path / "run")} == {"west", "east"}


def _what_a_worker_sees(environ, out) -> None:
    from distnav.train.worker import enter_worker_process

    enter_worker_process(environ)
    out.put((os.environ.get("DISTNAV_TEST_PROBE"), os.getcwd(), signal.getsignal(signal.SIGTERM) == signal.SIG_DFL,
             "torch" in sys.modules))


def test_a_forked_worker_has_the_trainers_environment_and_directory(tmp_path, monkeypatch):
    ctx = trainer.worker_context()
    out = ctx.Queue()

    def sees(environ):
        worker = ctx.Process(target=_what_a_worker_sees, args=(environ, out))
        worker.start()  # the first start in this process starts the fork server, with the environment of then
        seen = out.get(timeout=60)
        worker.join(30)
        return seen

    sees(None)
    monkeypatch.setenv("DISTNAV_TEST_PROBE", "later")
    monkeypatch.chdir(tmp_path)
    assert sees(None)[0] is None  # the server's environment: from before the variable was set
    probe, cwd, sigterm_default, preloaded = sees(dict(os.environ))
    assert probe == "later" and cwd == str(tmp_path)  # the trainer's environment and directory of now
    assert sigterm_default and preloaded  # a SIGTERM stops a worker; torch came imported from the server


def test_a_worker_that_raises_reports_its_traceback(task_path):
    ctx = mp.get_context("spawn")
    task = load_task(task_path)
    cfg = dataclasses.replace(TrainConfig(task=str(task_path)), envs_per_worker=1)
    spec = WorkerSpec(0, "nowhere", 0, "nowhere", task, cfg, 0.0)  # a region the task lacks
    messages, stop = ctx.Queue(), ctx.Event()
    from distnav.train.shared_optim import SharedAdam

    models = RegionModels(ModelConfig(resolution=32), ["nowhere"])
    with pytest.raises(SystemExit):
        handoff = types.SimpleNamespace(get=lambda timeout: (models, SharedAdam(models.parameters())))
        run_worker(spec, handoff, SharedCounters(ctx, 1, 1), RebalanceSignals(ctx, 1, 1), FrameShare(ctx, None, 1.0, 0),
                   messages, stop)
    kind, rank, message, trace = messages.get(timeout=10)
    assert kind == "error" and rank == 0 and "nowhere" in message and "Traceback" in trace
    messages.put((kind, rank, message, trace))

    class Log:
        def episode(self, row): ...
        def update(self, stats): ...

    exited = types.SimpleNamespace(exitcode=1)  # what the trainer sees of that process
    failure = None
    for _ in range(100):
        failure = failure or handle_messages([exited], [messages], Log(), [spec])
        if failure:
            break
        time.sleep(0.05)
    assert failure.startswith("worker 0 (region nowhere) failed:") and "Traceback" in failure


# -------------------------------------------------------------------------------------------- rebalancing
def test_choose_head_moves_a_learnt_regions_worker_to_the_regions_still_learning():
    from distnav.train.runlog import ROLLING
    from distnav.train.schedule import choose_head

    rolling, n = [0.95, 0.2, 0.5, 1.0], [ROLLING, ROLLING, 40, ROLLING]
    assert choose_head(0, 0, 1, rolling, n, None, 4) == 0  # no rebalancing: always home
    assert choose_head(1, 1, 1, rolling, n, 0.9, 4) == 1  # home still learning: stays
    # Home learnt: the heads still learning, weakest first, spread over the workers by rank...
    assert choose_head(0, 0, 1, rolling, n, 0.9, 4) == 1
    assert choose_head(0, 1, 1, rolling, n, 0.9, 4) == 2  # (head 2 has too few episodes to count as learnt)
    assert choose_head(3, 2, 1, rolling, n, 0.9, 4) == 1
    assert choose_head(0, 0, 4, rolling, n, 0.9, 4) == 0  # ...and one update in home_every at home
    assert choose_head(0, 0, 1, [0.95, 0.9], [ROLLING, ROLLING], 0.9, 4) == 0  # everything learnt: home
    assert choose_head(0, 0, 1, rolling, n, 0.9, 4, done=[False, True, True, False]) == 0  # budgets used count as learnt


def test_a_rebalancing_worker_trains_the_region_still_learning(tmp_path):
    """A worker whose region is learnt (rolling success set by hand) spends 3 updates in 4 on the other
    region, keeps that region's environments between its updates, and logs their episodes under it."""
    from distnav.env import load_world
    from distnav.train.runlog import ROLLING
    from distnav.train.shared_optim import SharedAdam

    task_path = tiny_task(tmp_path, regions=[{"name": "west", "box": [0, 0, 1.0, 1.2]},
                                             {"name": "east", "box": [1.0, 0, 2.0, 1.2]}])
    task = load_task(task_path)
    load_world(task).ensure_cache("auto")
    cfg = dataclasses.replace(small(task_path, tmp_path / "run", rebalance=0.9, rebalance_home_every=4),
                              model=ModelConfig(resolution=32))
    models = RegionModels(cfg.model, ["west", "east"])
    counters = SharedCounters(mp.get_context("spawn"), 2, 2)
    signals = RebalanceSignals(mp.get_context("spawn"), 2, 2)
    signals.rolling[0], signals.rolling_n[0] = 1.0, ROLLING  # west is learnt, east is not
    messages = []
    updates = lambda: sum(1 for m in messages if m[0] == "update")  # noqa: E731
    spec = WorkerSpec(0, "west", 0, "west", task, cfg, time.time())
    from distnav.train.worker import train_worker

    train_worker(spec, models, SharedAdam(models.parameters()), counters, messages.append, lambda: updates() >= 8,
                 signals)
    regions = [m[1]["region"] for m in messages if m[0] == "update"]
    assert regions == ["west", "east", "east", "east"] * 2
    assert counters.head_frames[1] == 3 * counters.head_frames[0] > 0
    assert {m[1]["region"] for m in messages if m[0] == "episode"} <= {"west", "east"}
    assert counters.episodes[1] > 0 and signals.training[0] == 1


def test_a_rebalanced_run_trains_and_saves_each_regions_frames(tmp_path):
    task_path = tiny_task(tmp_path, regions=[{"name": "west", "box": [0, 0, 1.0, 1.2]},
                                             {"name": "east", "box": [1.0, 0, 2.0, 1.2]}])
    result = train(small(task_path, tmp_path / "run", max_frames=800, rebalance=0.5))
    counters = load_checkpoint(result.checkpoint).counters
    assert sum(counters["head_frames"]) == counters["frames"] == result.frames
    cfg = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())
    assert cfg["train"]["rebalance"] == 0.5


# -------------------------------------------------------------------------------------------- fewer workers than regions
def test_workers_are_dealt_to_the_regions_round_robin(task_path):
    from distnav.train.trainer import _worker_specs

    heads = ["a", "b", "c", "d", "e"]
    task = load_task(task_path)

    def deal(heads=heads, **kw) -> list[tuple[str, tuple[int, ...]]]:
        return [(s.head, s.homes) for s in _worker_specs(TrainConfig(**kw), task, heads, 5)]

    assert deal(workers=2) == [("a", (0, 2, 4)), ("b", (1, 3))]  # each worker serves several regions
    assert deal(workers=7) == [("a", (0,)), ("b", (1,)), ("c", (2,)), ("d", (3,)), ("e", (4,)), ("a", (0,)), ("b", (1,))]
    assert deal(workers_per_region=2)[:3] == [("a", (0,)), ("a", (0,)), ("b", (1,))]  # the default: K per region
    assert deal(["all"], workers=3, regions="none") == [("all", (0,))] * 3


FIVE_REGIONS = [{"name": f"strip{k}", "box": [x0, 0, x1, 3]}
                for k, (x0, x1) in enumerate([(0, 1.5), (1.5, 3), (3, 4), (4, 5), (5, 6)])]  # of two_rooms


def test_one_worker_serving_five_regions_trains_them_in_turn(tmp_path):
    # Five heads: 64 parameters, 256 shared tensors with Adam's state, more than a forked worker's start
    # arguments can carry (the trainer hands them over through a queue).
    task_path = write_task(tmp_path, two_rooms(), regions=FIVE_REGIONS)
    result = train(small(task_path, tmp_path / "run", max_frames=800, workers=1))
    counters = load_checkpoint(result.checkpoint).counters
    assert counters["head_frames"] == [result.frames // 5] * 5  # one update each in turn
    names = [r["name"] for r in FIVE_REGIONS]
    assert {r["region"] for r in read_rows(tmp_path / "run")} == set(names)
    workers = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())["workers"]
    assert workers == [{"rank": 0, "region": "strip0", "seed": 1, "serves": names}]


def test_rebalancing_needs_regions_and_a_rate(task_path, tmp_path):
    with pytest.raises(ConfigError, match="rebalance"):
        train(small(task_path, tmp_path / "a", max_frames=10, rebalance=1.5))
    with pytest.raises(ConfigError, match="A3C baseline"):
        train(small(task_path, tmp_path / "b", max_frames=10, rebalance=0.9, regions="none"))
