"""`distnav train` → `build-db` → `evaluate` end to end on a tiny task, and every bad input as one line, exit 2."""

import json
import shutil

import h5py
import pytest
import torch
from PIL import Image

from conftest import TINY_TRAIN, assert_error, run
from distnav.runs import this_machine
from distnav.nav.metrics import JSON_KEYS
from scenes import distinct_rooms, two_rooms, write_task


POLICY = "best.pt"
"""The checkpoint build-db and evaluate load: the weights the run's handoff validation kept."""


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """Two tiny runs in the default layout runs/<task>/<profile>/{regional,a3c} under ``base`` (the default
    profile, shaped), with the database built."""
    base = tmp_path_factory.mktemp("e2e")
    task = write_task(base / "task", distinct_rooms(), name="distinct")
    runs = base / "runs" / "distinct" / "shaped"
    regional, a3c = runs / "regional", runs / "a3c"
    for out, regions in ((regional, "task"), (a3c, "none")):
        code, output = run("train", "--task", task, "--regions", regions, "--out", out, *TINY_TRAIN)
        assert code == 0, output
    code, output = run("build-db", "--run", regional, "--extra", "16")
    assert code == 0, output
    assert "confusion matrix" in output and "precision" in output and "selector.pt" in output
    code, output = run("build-db", "--run", a3c)
    assert code == 0, output
    assert "not needed" in output
    return base, task, regional, a3c


def test_build_db_writes_the_database_and_selector(trained):
    _, _, regional, _ = trained
    with h5py.File(regional / "embeddings.h5") as f:
        n = f["embeddings"].shape[0]
        assert f["embeddings"].shape[1] == 256 and n == f["regions"].shape[0] == f["poses"].shape[0]
        # The run's policy: the weights its handoff validation kept (best.pt), not only the last ones.
        assert f.attrs["extra"] == 16 and f.attrs["encoder_checkpoint"].endswith("best.pt")
    payload = torch.load(regional / "selector.pt", weights_only=True)
    assert payload["kind"] in ("knn", "mlp") and set(payload["report"]["scores"]) == {"knn", "mlp"}


def test_evaluate_both_runs_with_json_plot_and_gif(trained, tmp_path):
    _, task, regional, a3c = trained
    out_json, out_png, out_gif = tmp_path / "eval.json", tmp_path / "traj.png", tmp_path / "trial.gif"
    code, output = run("evaluate", "--task", task, "--run", regional, "--run", a3c, "--trials", "6",
                       "--max-steps", "40", "--seed", "3", "--json", out_json, "--plot", out_png, "--gif", out_gif)
    assert code == 0, output
    assert "| Success rate | Average hitting times | Average length | SPL |" in output
    for row in ("| regional |", "| a3c |", "| *shortest-path oracle* | 6/6 |", "| *uniform random* |"):
        assert row in output
    data = json.loads(out_json.read_text())
    assert set(data["runs"]) == {"regional", "a3c"}
    for name, entry in data["runs"].items():
        assert set(JSON_KEYS) <= set(entry)
        assert entry["trials"] == 6 and 0 <= entry["success_rate"] <= 1
    assert 0 <= data["runs"]["regional"]["selector_accuracy"] <= 1
    for entry in data["runs"].values():  # where the failed trials stopped: regions of the task, counts that add up
        assert sum(entry["failed_in"].values()) == entry["trials"] - entry["successes"]
        assert set(entry["failed_in"]) <= {"room_a", "room_b"}
    assert data["runs"]["a3c"]["selector_accuracy"] is None
    assert data["references"]["shortest-path oracle"]["spl"] == 1.0
    assert data["settings"]["seed"] == 3
    assert Image.open(out_png).size[0] > 400
    gif = Image.open(out_gif)
    assert gif.n_frames >= 2
    # Same seed, same numbers.
    again = tmp_path / "again.json"
    code, output = run("evaluate", "--task", task, "--run", regional, "--trials", "6", "--max-steps", "40",
                       "--seed", "3", "--json", again, "--no-references")
    assert code == 0, output
    same = json.loads(again.read_text())["runs"]["regional"]
    assert {k: same[k] for k in JSON_KEYS} == {k: data["runs"]["regional"][k] for k in JSON_KEYS}


def test_evaluate_from_random_starts(trained, tmp_path):
    _, task, regional, a3c = trained
    out_json = tmp_path / "random.json"
    code, output = run("evaluate", "--task", task, "--run", regional, "--run", a3c, "--trials", "5",
                       "--max-steps", "30", "--starts", "random", "--json", out_json)
    assert code == 0, output
    assert "from random starts" in output
    data = json.loads(out_json.read_text())
    assert data["settings"]["starts"] == "random" and data["references"]["shortest-path oracle"]["spl"] == 1.0
    code, output = run("evaluate", "--task", task, "--run", regional, "--starts", "door")
    assert code == 2 and "'door' is not one of 'task', 'random'" in output


def test_evaluate_finds_the_default_run_directories(trained, monkeypatch):
    base, task, _, _ = trained
    monkeypatch.chdir(base)
    code, output = run("evaluate", "--task", task, "--trials", "2", "--max-steps", "10", "--no-references")
    assert code == 0, output
    assert "| regional |" in output and "| a3c |" in output


def test_missing_runs_are_one_line(trained, tmp_path, monkeypatch):
    _, task, _, _ = trained
    monkeypatch.chdir(tmp_path)
    (tmp_path / "empty").mkdir()
    for args, needles in [
        (["evaluate", "--task", task, "--run", tmp_path / "nope"], ["nope", "no such run directory"]),
        (["evaluate", "--task", task], ["runs/distinct/shaped/regional", "distnav train"]),
        (["build-db", "--run", tmp_path / "empty"], ["empty", "config.yaml"]),
    ]:
        code, out = run(*args)
        lines = out.strip().splitlines()
        assert code == 2, out
        assert len(lines) == 1 and lines[0].startswith("error:"), out  # one line, nothing else: no traceback
        assert all(needle in lines[0] for needle in needles), lines[0]


def copy_run(src, dst):
    shutil.copytree(src, dst)
    return dst


def test_foreign_and_missing_files_in_a_run(trained, tmp_path):
    _, task, regional, a3c = trained
    mixed = copy_run(regional, tmp_path / "mixed")
    shutil.copyfile(a3c / "best.pt", mixed / POLICY)
    assert_error(["evaluate", "--task", task, "--run", mixed], POLICY, "different runs")
    no_ckpt = copy_run(regional, tmp_path / "no_ckpt")
    (no_ckpt / POLICY).unlink()  # without best.pt, checkpoint.pt is the policy; without either, nothing
    (no_ckpt / "checkpoint.pt").unlink()
    assert_error(["build-db", "--run", no_ckpt], "checkpoint.pt")
    foreign = copy_run(regional, tmp_path / "foreign")
    (foreign / POLICY).write_bytes(b"\x00garbage")
    assert_error(["evaluate", "--task", task, "--run", foreign], POLICY, "not a readable checkpoint")
    no_selector = copy_run(regional, tmp_path / "no_selector")
    (no_selector / "selector.pt").unlink()
    assert_error(["evaluate", "--task", task, "--run", no_selector], "selector.pt", "build-db")
    bad_selector = copy_run(regional, tmp_path / "bad_selector")
    (bad_selector / "selector.pt").write_text("hello")
    assert_error(["evaluate", "--task", task, "--run", bad_selector], "selector.pt", "not a readable")
    (tmp_path / "bad_config").mkdir()
    (tmp_path / "bad_config" / "config.yaml").write_text("just: [a, list")
    assert_error(["build-db", "--run", tmp_path / "bad_config"], "config.yaml")


def test_files_made_for_another_scene_are_refused(trained, tmp_path):
    _, task, regional, _ = trained
    other_scene = copy_run(regional, tmp_path / "other_selector")
    payload = torch.load(other_scene / "selector.pt", weights_only=True)
    payload["database"]["scene_hash"] = "0123456789abcdef"
    torch.save(payload, other_scene / "selector.pt")
    assert_error(["evaluate", "--task", task, "--run", other_scene], "selector.pt", "another scene", "build-db")

    other_ckpt = copy_run(regional, tmp_path / "other_ckpt")
    payload = torch.load(other_ckpt / POLICY, weights_only=True)
    payload["task_hash"] = "0123456789abcdef"
    torch.save(payload, other_ckpt / POLICY)
    assert_error(["build-db", "--run", other_ckpt], POLICY, "does not match")
    assert_error(["evaluate", "--task", task, "--run", other_ckpt], POLICY, "does not match")

    retrained = copy_run(regional, tmp_path / "retrained")
    payload = torch.load(retrained / POLICY, weights_only=True)
    payload["model"] = {k: v + 0.01 for k, v in payload["model"].items()}  # another encoder, same task
    torch.save(payload, retrained / POLICY)
    assert_error(["evaluate", "--task", task, "--run", retrained], "selector.pt", "another encoder")


def test_a_task_that_does_not_match_the_run(trained, tmp_path):
    _, _, regional, _ = trained
    other = write_task(tmp_path / "other", two_rooms(), name="distinct", goal=(4.6, 1.4, 0.0))
    assert_error(["evaluate", "--task", other, "--run", regional], POLICY, "does not match")


def test_curve_evaluates_every_kept_checkpoint_without_touching_the_run(trained, tmp_path):
    """`distnav curve`: one point per kept checkpoint (and the last), each regional one with a selector fit on
    its own encoder in a temporary folder; the run's database and selector stay as they were."""
    _, task, regional, a3c = trained
    for run_dir in (regional, a3c):  # an earlier periodic checkpoint, as --keep-checkpoints leaves them
        (run_dir / "checkpoints").mkdir(exist_ok=True)
        shutil.copyfile(run_dir / "checkpoint.pt", run_dir / "checkpoints" / "frames-000000000060.pt")
    before = {f: (regional / f).stat().st_mtime_ns for f in ("embeddings.h5", "selector.pt")}
    out_json, out_png = tmp_path / "curve.json", tmp_path / "curve.png"
    code, output = run("curve", "--task", task, "--run", regional, "--run", a3c, "--trials", "3", "--max-steps", "30",
                       "--json", out_json, "--plot", out_png)
    assert code == 0, output
    data = json.loads(out_json.read_text())
    for run_dir in (regional, a3c):
        points = data["runs"][str(run_dir)]["points"]
        assert [p["checkpoint"] for p in points] == ["frames-000000000060.pt", "checkpoint.pt"]
        for p in points:
            assert p["trials"] == 3 and 0 <= p["success_rate"] <= 1 and p["frames"] > 0 and p["elapsed_s"] > 0
            assert (p["selector"] in ("knn", "mlp")) == (run_dir == regional)
        assert f"| {run_dir} | checkpoint.pt |" in output
    assert out_png.stat().st_size > 0
    assert {f: (regional / f).stat().st_mtime_ns for f in before} == before
    for run_dir in (regional, a3c):
        shutil.rmtree(run_dir / "checkpoints")


def test_curve_every_n_keeps_every_nth_checkpoint_and_the_last(tmp_path):
    from distnav.errors import DistnavError
    from distnav.nav.curve import checkpoint_files

    (tmp_path / "checkpoints").mkdir()
    for k in range(1, 8):
        (tmp_path / "checkpoints" / f"frames-{k:012d}.pt").write_bytes(b"")
    frames = lambda every: [int(p.stem.split("-")[1]) for p in checkpoint_files(tmp_path, every)]  # noqa: E731
    assert frames(1) == [1, 2, 3, 4, 5, 6, 7]
    assert frames(3) == [3, 6, 7] and frames(7) == [7] and frames(10) == [7]
    with pytest.raises(DistnavError, match="every"):
        checkpoint_files(tmp_path, 0)


def test_the_reproduce_stage_knows_the_settings_evaluate_writes(trained, tmp_path):
    from experiments.reproduce import evaluation_settings

    _, task, regional, _ = trained
    out_json = tmp_path / "settings.json"
    code, output = run("evaluate", "--task", task, "--run", regional, "--trials", "2", "--smooth-k", "3",
                       "--no-references", "--json", out_json)
    assert code == 0, output
    # What the stage compares before keeping a run's row: a mismatch would evaluate every run every time.
    assert json.loads(out_json.read_text())["settings"] == evaluation_settings(2, 3, "task")


def test_the_cli_defaults_and_the_json_settings_are_the_settings_dataclass(trained, tmp_path):
    from distnav.nav.settings import CURVE_DEFAULTS, DEFAULTS, EvaluationSettings
    from distnav.runs import load_checkpoint
    from distnav_cli.nav import curve, evaluate

    defaults = {p.name: p.default for p in evaluate.params}
    for field in ("trials", "max_steps", "seed", "smooth_k", "switch_rule", "batch", "starts"):
        assert defaults[field] == getattr(DEFAULTS, field), field
    curve_defaults = {p.name: p.default for p in curve.params}
    assert {f: curve_defaults[f] for f in ("trials", "max_steps", "seed", "smooth_k")} == {
        "trials": CURVE_DEFAULTS.trials, "max_steps": DEFAULTS.max_steps, "seed": DEFAULTS.seed,
        "smooth_k": DEFAULTS.smooth_k}
    _, task, regional, a3c = trained
    out_json = tmp_path / "budget.json"
    code, output = run("evaluate", "--task", task, "--run", regional, "--run", a3c, "--trials", "2",
                       "--max-steps", "20", "--seed", "4", "--json", out_json)
    assert code == 0, output
    data = json.loads(out_json.read_text())
    assert data["settings"] == EvaluationSettings(trials=2, max_steps=20, seed=4).recorded()
    assert data["settings"]["batch"] == 2  # the lockstep batch is the trials when fewer
    for name, run_dir in (("regional", regional), ("a3c", a3c)):
        counters = load_checkpoint(run_dir).counters
        budget = data["runs"][name]["budget"]  # as configured (TINY_TRAIN's --max-frames 120) and as trained
        assert budget["max_frames"] == 120 and budget["time_budget"] is None and budget["episodes"] is None
        assert budget["trained_frames"] == counters["frames"] >= 120
        assert budget["trained_s"] == round(counters["elapsed_s"], 1) > 0
        assert budget["trained_episodes"] == sum(counters["episodes"])
        assert budget["kept_frames"] == load_checkpoint(run_dir / "best.pt").counters["frames"] <= counters["frames"]
        # What it was trained with beyond `distnav train`'s defaults (TINY_TRAIN's options), and where.
        entry = data["runs"][name]
        assert entry["train_options"] == ["--envs-per-worker 2", "--n-steps 10", "--max-episode-steps 60"]
        assert entry["frames"] == counters["frames"] and entry["train_minutes"] == round(counters["elapsed_s"] / 60, 1)
        assert entry["machine"] == this_machine() and entry["profile"] == "shaped" and entry["seed"] == 1
    assert "budget" not in data["references"]["shortest-path oracle"]
    with pytest.raises(Exception, match="switch rule"):
        EvaluationSettings(switch_rule="never")


def only_errors(output):
    return [line for line in output.strip().splitlines() if line.startswith("error:")]


def test_a_full_disk_when_writing_the_evaluation_json_is_one_line_exit_1(trained, tmp_path, monkeypatch):
    import errno
    from pathlib import Path

    _, task, regional, _ = trained
    out_dir = tmp_path / "results"
    out_dir.mkdir()
    out_json = out_dir / "eval.json"
    out_json.write_text('{"earlier": true}\n')
    real_write_text = Path.write_text

    def full_disk(self, text, *args, **kwargs):
        if self.parent == out_dir and self.name.startswith("."):  # atomic_write's temporary file
            real_write_text(self, text[:10])
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write_text(self, text, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full_disk)
    code, output = run("evaluate", "--task", task, "--run", regional, "--trials", "2", "--max-steps", "10",
                       "--no-references", "--json", out_json)
    assert code == 1, output
    [line] = only_errors(output)
    assert line == output.strip().splitlines()[-1] and "Traceback" not in output
    for needle in ("could not write evaluation JSON", str(out_json), "no space left on device", "needs about",
                   "free there", "earlier file there is kept"):
        assert needle in line, line
    assert out_json.read_text() == '{"earlier": true}\n'
    assert [p.name for p in out_dir.iterdir()] == ["eval.json"]  # no temporary file left


def test_a_full_disk_in_build_db_keeps_the_database_and_selector(trained, tmp_path, monkeypatch):
    import errno
    from pathlib import Path
    from types import SimpleNamespace

    import distnav.io
    import distnav.nav.database

    from distnav.world.world import World

    _, task, regional, _ = trained
    run_dir = copy_run(regional, tmp_path / "copy")
    before = {p.name: p.read_bytes() for p in run_dir.iterdir() if p.is_file()}
    World.load(task).ensure_cache(progress=False)  # the patch below is h5py's own File: the cache's too
    real_file = h5py.File

    def database_full(name, mode="r", *args, **kwargs):
        if mode == "w":  # the database's temporary file: some bytes, then the disk is full
            Path(name).write_bytes(b"\0" * 100)
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_file(name, mode, *args, **kwargs)

    monkeypatch.setattr(distnav.nav.database.h5py, "File", database_full)
    code, output = run("build-db", "--run", run_dir)
    assert code == 1, output
    [line] = only_errors(output)
    assert "could not write embedding database" in line and str(run_dir / "embeddings.h5") in line, line
    assert "no space left on device" in line and "needs about" in line and "kept" in line, line
    assert {p.name: p.read_bytes() for p in run_dir.iterdir() if p.is_file()} == before
    monkeypatch.setattr(distnav.nav.database.h5py, "File", real_file)

    real_save = torch.save

    def selector_full(obj, f, *args, **kwargs):  # what torch.save raises on a full disk (it gives no errno)
        (f.write if hasattr(f, "write") else Path(f).write_bytes)(b"\0" * 64)
        raise RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 64 vs 0")

    monkeypatch.setattr(torch, "save", selector_full)
    monkeypatch.setattr(distnav.io.shutil, "disk_usage", lambda path: SimpleNamespace(free=1000))
    code, output = run("build-db", "--run", run_dir, "--selector", "knn")  # any kind's save: the quickest to fit
    monkeypatch.setattr(torch, "save", real_save)
    assert code == 1, output
    [line] = only_errors(output)
    assert "could not write selector" in line and str(run_dir / "selector.pt") in line, line
    assert "no space left on device" in line and "1.1 kB free there" in line and "kept" in line, line
    assert (run_dir / "selector.pt").read_bytes() == before["selector.pt"]
    assert not [p for p in run_dir.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_evaluate_under_continuous_noisy_motion_records_it(trained, tmp_path):
    """A lattice-trained run walked by a noisy robot (`--motion continuous --actuation-noise robot`): the JSON's
    settings say which robot; a lattice evaluation's settings stay those the committed results have."""
    _, task, regional, a3c = trained
    out = tmp_path / "noisy.json"
    code, output = run("evaluate", "--task", task, "--run", regional, "--run", a3c, "--trials", "4", "--max-steps", "40",
                       "--motion", "continuous", "--actuation-noise", "robot", "--noise-multiplier", "2", "--json", out)
    assert code == 0, output
    data = json.loads(out.read_text())
    assert data["settings"]["motion"] == "continuous" and data["settings"]["actuation_noise"] == "robot"
    assert data["settings"]["noise_multiplier"] == 2.0
    assert data["runs"]["regional"]["trials"] == 4 and data["references"]["shortest-path oracle"]["trials"] == 4
    assert data["runs"]["a3c"]["spl_metres"] is not None  # metres the true pose walked, not the lattice path's
    lattice = tmp_path / "lattice.json"
    code, output = run("evaluate", "--task", task, "--run", regional, "--trials", "2", "--max-steps", "20",
                       "--json", lattice)
    assert code == 0, output
    assert "motion" not in json.loads(lattice.read_text())["settings"]
    relocalised = tmp_path / "relocalised.json"  # the run's own database corrects each robot's pose
    code, output = run("evaluate", "--task", task, "--run", regional, "--trials", "2", "--max-steps", "20",
                       "--motion", "continuous", "--actuation-noise", "robot", "--relocalise", "--json", relocalised)
    assert code == 0, output
    assert json.loads(relocalised.read_text())["settings"]["relocalise"] is True
    assert_error(["evaluate", "--task", task, "--run", regional, "--relocalise"], "--relocalise",
                 "needs --motion continuous")
    assert_error(["evaluate", "--task", task, "--run", regional, "--actuation-noise", "gaussian"],
                 "actuation_noise", "needs motion 'continuous'")
    assert_error(["evaluate", "--task", task, "--run", regional, "--motion", "continuous", "--noise-multiplier",
                  "inf"], "noise_multiplier")
