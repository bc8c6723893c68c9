"""Fixtures and helpers every test file shares (scene builders live in tests/scenes.py)."""

import os
from pathlib import Path

import pytest
from click.testing import CliRunner

os.environ.setdefault("OMP_NUM_THREADS", "1")

from distnav.allocator import keep_freed_memory  # noqa: E402
from distnav_cli.main import main  # noqa: E402  (after the thread setting)

keep_freed_memory()  # as the distnav command and every worker do: the in-process tests' passes run as theirs

ROOT = Path(__file__).resolve().parent.parent
"""The repository's root folder."""

TINY_TRAIN = ["--max-frames", "120", "--envs-per-worker", "2", "--n-steps", "10", "--no-tensorboard",
              "--max-episode-steps", "60", "--checkpoint-interval", "600"]
"""`distnav train` options of a run that takes a few seconds on a tiny task."""

TINY_ANYGOAL = [*TINY_TRAIN, "--ppo-minibatches", "1"]
"""The same for a --goals any run (PPO by default: one minibatch of its 2 environments, not SB3's 4)."""

SMALL_DECODER = {"model.decoder_resolution": 8}
"""TrainConfig values of the learning tests' runs: their 32² images reconstructed at 8² instead of 32² — at 32² the
decoder's last two transposed convolutions are most of a tiny run's compute (a tiny room learnt in half the time
and, on its one deterministic worker, in fewer frames)."""


def pytest_collection_modifyitems(items):
    """The tests marked slow (each a training on a frame budget, mypy, two ranks) run first: `make test` hands
    the xdist workers one test at a time (--maxschedchunk 1), so the long ones start at once and the short ones
    fill in around them, instead of one worker ending the suite alone on a long test drawn last."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)  # stable: the rest keep their order


def session_cache(tmp_path_factory) -> Path:
    """The test session's derived-world folder. Under xdist each worker's base folder lies in the session's,
    and the workers share one cache folder beside them: a world (Task 3's grid, a fixture's observation cache)
    is built once a session, not once a worker (its files are written under temporary names and renamed)."""
    base = tmp_path_factory.getbasetemp()
    return (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "distnav-cache"


@pytest.fixture(scope="session", autouse=True)
def _isolated_cache(tmp_path_factory):
    """Every test session writes derived worlds into its own cache folder, never ~/.cache: set for the whole
    session, before any module's fixtures (a function-scoped setting came after them, and their worlds went to
    ~/.cache/distnav)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DISTNAV_CACHE", str(session_cache(tmp_path_factory)))
        yield


def run(*args) -> tuple[int, str]:
    """The `distnav` CLI in this process: (exit code, stdout and stderr together)."""
    result = CliRunner().invoke(main, [str(a) for a in args])
    return result.exit_code, result.output


def assert_error(args, *needles) -> str:
    """The command exits with status 2 and prints one ``error:`` line containing every needle; → that line."""
    code, out = run(*args)
    lines = [line for line in out.strip().splitlines() if line.startswith("error:")]
    assert code == 2, out
    assert len(lines) == 1, out
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def oracle_episode(env, limit: int = 500) -> list[tuple]:
    """Step ``env`` (a NavEnv, or a gymnasium wrapper of one) with its oracle action until the episode
    ends; → every step's (obs, reward, terminated, truncated, info). An episode still running after
    ``limit`` steps fails the test instead of hanging it."""
    steps = []
    for _ in range(limit):
        steps.append(env.step(env.unwrapped.oracle_action()))
        if steps[-1][2] or steps[-1][3]:
            return steps
    pytest.fail(f"the oracle's episode did not end within {limit} steps")


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    """The session's derived-world folder (the autouse fixture's)."""
    return session_cache(tmp_path_factory)


@pytest.fixture(scope="module")
def distinct_task(cache_dir, tmp_path_factory):
    """Two rooms, red and blue, joined by a door (room_a → room_b): the task file."""
    from scenes import distinct_rooms, write_task

    return write_task(tmp_path_factory.mktemp("distinct") / "task", distinct_rooms(), name="distinct")


@pytest.fixture(scope="session")
def distinct_anygoal(tmp_path_factory) -> tuple[Path, Path]:
    """(the two rooms' task file, a tiny --goals any run of it with its kNN selector), once a worker: the export
    and video tests read the same run (each module trained its own, on each worker, ~15 s apiece)."""
    from scenes import distinct_rooms, write_task

    folder = tmp_path_factory.mktemp("distinct-anygoal")
    task = write_task(folder / "task", distinct_rooms(), name="distinct")
    return task, tiny_anygoal_run(task, folder)


def tiny_anygoal_run(task, folder, *extra):
    """A tiny --goals any run of ``task`` in ``folder``/regional-any (a few hundred frames; ``extra`` train
    options), with its kNN selector: → the run folder."""
    out = folder / "regional-any"
    code, text = run("train", "--task", task, "--goals", "any", "--out", out, *TINY_ANYGOAL, *extra)
    assert code == 0, text
    code, text = run("build-db", "--run", out, "--selector", "knn")
    assert code == 0, text
    return out
