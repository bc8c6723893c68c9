"""The path a new user takes, step by step: install, train with the defaults, evaluate what was trained,
plug the env into another RL library, survive an early crash, and load yesterday's run folders."""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import yaml

from conftest import ROOT, TINY_TRAIN, run
from distnav.env import NavEnv
from distnav.runs import FORMAT_VERSION, read_run_config
from distnav.train_config import DEFAULT_PROFILE, profile_config
from scenes import distinct_rooms, tiny_task, two_rooms, write_task


@pytest.fixture(scope="module")
def distinct(tmp_path_factory):
    return write_task(tmp_path_factory.mktemp("distinct"), distinct_rooms(), name="distinct")


def test_distnav_help_and_the_package_import_stay_cheap():
    """`distnav --help` imports neither torch nor the env module (trimesh, pyrender, h5py)."""
    code = ("import sys\nfrom distnav_cli.main import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "heavy = [m for m in ('torch', 'trimesh', 'pyrender', 'h5py', 'distnav.env') if m in sys.modules]\n"
            "print('HEAVY', heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60).stdout
    assert "HEAVY []" in out and "Commands:" in out
    code = "import sys, gymnasium, distnav\nprint('distnav/Task1-v0' in gymnasium.registry, 'distnav.env' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60).stdout.split() == \
        ["True", "False"]


def test_the_default_profile_is_the_one_that_learns_and_help_says_so(distinct, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out = run("train", "--help")
    out = " ".join(out.split())  # click wraps the help text
    assert code == 0 and "The shaped profile (the default) learns" in out and "paper is the paper's setting" in out
    assert "--lr FLOAT Learning rate (the paper's A3C: 1e-3). [default: (shaped: 0.0003, sparse: 0.0003, paper: 0.001)]" in out
    assert DEFAULT_PROFILE == "shaped" and profile_config().reward_shaping > 0
    code, out = run("train", "--task", distinct, *TINY_TRAIN)
    assert code == 0, out
    run_dir = Path("runs/distinct/shaped/regional")  # the default folder: runs/<task>/<profile>/<method>
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert config["train"]["profile"] == "shaped" and config["train"]["reward_shaping"] == 0.1
    assert config["train"]["out"] == str(run_dir) and config["format_version"] == FORMAT_VERSION
    code, out = run("train", "--task", distinct, "--profile", "paper", "--regions", "none", *TINY_TRAIN)
    assert code == 0, out
    assert yaml.safe_load(Path("runs/distinct/paper/a3c/config.yaml").read_text())["train"]["reward_shaping"] == 0.0


def test_a_bare_evaluate_finds_what_the_readme_train_lines_wrote(distinct, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out = run("evaluate", "--task", distinct)
    assert code == 2 and "no trained run" in out and "runs/distinct/shaped/regional" in out
    for regions in ("task", "none"):  # the README: the regional method, then the baseline
        code, out = run("train", "--task", distinct, "--regions", regions, *TINY_TRAIN)
        assert code == 0, out
    assert run("build-db", "--run", "runs/distinct/shaped/regional")[0] == 0
    code, out = run("evaluate", "--task", distinct, "--trials", 2, "--max-steps", 20, "--no-references",
                    "--json", "table.json")
    assert code == 0, out
    rows = json.loads(Path("table.json").read_text())["runs"]
    assert sorted(rows) == ["a3c", "regional"]
    assert rows["regional"]["run"] == "runs/distinct/shaped/regional" and rows["a3c"]["trials"] == 2


def test_a_non_editable_install_finds_the_built_in_tasks(tmp_path):
    # From a copy of the source: setuptools writes build/ and *.egg-info beside the sources it installs.
    source, target = tmp_path / "source", tmp_path / "site"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        ".git", ".venv", "runs", "build", "*.egg-info", ".distnav-cache", "__pycache__", ".pytest_cache"))
    install = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation", "--target",
         str(target), str(source)], capture_output=True, text=True, timeout=240)
    assert install.returncode == 0, install.stderr
    assert (target / "distnav" / "tasks" / "task1.yaml").is_file()
    code = "import distnav.config as c; t = c.load_task(1); print(c.__file__); print(t.name, len(t.regions))"
    env = {**os.environ, "PYTHONPATH": str(target)}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    module_file, summary = done.stdout.split("\n")[:2]
    assert module_file.startswith(str(target)) and summary == "task1 3"
    done = subprocess.run([sys.executable, "-m", "distnav_cli", "scene", "info", "--task", "real", "--json"],
                          capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["route_actions"] > 0


@pytest.mark.parametrize("region", [None, "room_a"])
def test_stable_baselines3_accepts_the_env_unchanged(tmp_path, region):
    """SB3's env checker passes on a task env and a region env, and its PPO trains on them as they are."""
    check_env = pytest.importorskip("stable_baselines3.common.env_checker").check_env
    from stable_baselines3 import PPO

    task = write_task(tmp_path, two_rooms(), agent={"resolution": 64})  # SB3's image CNN wants ≥ 36²
    env = NavEnv(task, region=region, max_episode_steps=50)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning of the checker is a failure too
        check_env(env)
    _, reward, terminated, truncated, _ = env.step(0)
    assert type(terminated) is bool and type(truncated) is bool and type(reward) is float
    model = PPO("MultiInputPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps >= 256


def test_the_first_checkpoint_comes_within_a_minute_not_after_the_interval(tmp_path):
    """A run killed in its first minutes can be resumed: the first periodic checkpoint does not wait for
    ``checkpoint_interval`` (here 10 minutes). The trainer's checkpointer on a fake clock, ticked every 5 s."""
    from distnav.train.checkpointer import FIRST_CHECKPOINT_S, Checkpointer

    clock = {"now": 1000.0, "frames": 0}
    written = []

    def write(path: Path, state: dict, status: str) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(str(state["frames"]))
        written.append((path.name, status))

    run_dir = tmp_path / "run"
    checkpoints = Checkpointer(run_dir, interval_s=600.0, keep=2, write=write, state=lambda: {"frames": clock["frames"]},
                               clock=lambda: clock["now"])
    periodic = lambda: [p.name for p in sorted((run_dir / "checkpoints").glob("frames-*.pt"))]  # noqa: E731
    for seconds in range(0, 600, 5):  # the first ten minutes, 100 frames a second
        clock["now"], clock["frames"] = 1000.0 + seconds, 100 * seconds
        checkpoints.tick()
    first = int(100 * FIRST_CHECKPOINT_S)
    assert periodic() == [f"frames-{first:012d}.pt"]  # one after a minute, none after (the interval is 10 minutes)
    assert (run_dir / "checkpoint.pt").read_text() == str(first)  # the latest, for --resume
    for seconds in range(600, 1900, 5):  # then one every interval, the last two kept
        clock["now"], clock["frames"] = 1000.0 + seconds, 100 * seconds
        checkpoints.tick()
    assert periodic() == [f"frames-{100 * s:012d}.pt" for s in (1260, 1860)]
    assert checkpoints.save("budget") == run_dir / "checkpoint.pt" and written[-1] == ("checkpoint.pt", "budget")


def test_resuming_a_run_without_a_checkpoint_says_what_to_do(tmp_path):
    task = tiny_task(tmp_path / "task")
    out = tmp_path / "run"
    code, text = run("train", "--task", task, *TINY_TRAIN, "--out", out)
    assert code == 0, text
    (out / "checkpoint.pt").unlink()  # as if killed before its first checkpoint
    code, text = run("train", "--resume", out)
    assert code == 2 and "no checkpoint.pt to resume from" in text and "--force" in text


def _old_config(run_dir: Path, **train_changes) -> Path:
    """A run folder's config.yaml as distnav wrote it before format 2 (no version, removed options)."""
    code, text = run("train", "--task", tiny_task(run_dir.parent / "task"), *TINY_TRAIN, "--out", run_dir,
                     "--precision", "fp32")  # not auto: its probe may pick bf16 on a loaded machine
    assert code == 0, text
    path = run_dir / "config.yaml"
    data = yaml.safe_load(path.read_text())
    del data["format_version"]
    data["train"]["collision_penalty"] = 0.0
    data["train"]["start"] = data["train"].pop("baseline_start")
    data["train"]["model"]["head_bump"] = False
    data["train"].update(train_changes)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_an_older_run_folder_still_loads_with_one_warning_line(tmp_path, caplog):
    path = _old_config(tmp_path / "run", start="task")
    with caplog.at_level(logging.WARNING, logger="distnav"):
        cfg, _, _ = read_run_config(tmp_path / "run")
    assert cfg.baseline_start == "task"  # renamed, value kept
    warned = [r.getMessage() for r in caplog.records]
    assert len(warned) == 1 and str(path) in warned[0]
    assert "collision_penalty=0.0" in warned[0] and "model.head_bump=False" in warned[0]
    code, text = run("build-db", "--run", tmp_path / "run")  # the pipeline still runs on it
    assert code == 0, text
    data = yaml.safe_load(path.read_text())
    data["train"]["model"]["head_bump"] = True
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    code, text = run("build-db", "--run", tmp_path / "run")
    assert code == 2 and "head_bump" in text and "retrain" in text


def test_an_older_run_warns_once_when_opened_for_evaluation(tmp_path, caplog):
    import torch

    from distnav.runs import open_run

    _old_config(tmp_path / "run")
    checkpoint = tmp_path / "run" / "checkpoint.pt"
    payload = torch.load(checkpoint, weights_only=True)  # the checkpoint as format 1 wrote it, too
    del payload["format_version"]
    payload["model_config"]["head_bump"] = False
    payload["train"]["collision_penalty"] = 0.0
    torch.save(payload, checkpoint)
    with caplog.at_level(logging.WARNING, logger="distnav"):
        run_ = open_run(tmp_path / "run")
    assert run_.models.region_names == ["room"] and run_.train.precision == "fp32"
    assert len(caplog.records) == 1 and "config.yaml" in caplog.records[0].getMessage()
