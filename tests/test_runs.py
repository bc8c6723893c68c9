"""The run directory's files (distnav/runs.py): a checkpoint rebuilds the region models it saved."""

import numpy as np
import pytest
import torch

from distnav.config import load_task
from distnav.errors import DistnavError
from distnav.model import ModelConfig, RegionModels
from distnav.runs import load_checkpoint, load_models, save_checkpoint
from distnav.train_config import TrainConfig
from scenes import two_rooms, write_task


def test_checkpoint_rebuilds_every_region_model_and_refuses_another_task(tmp_path):
    task = load_task(write_task(tmp_path, two_rooms()))
    models = RegionModels(ModelConfig(resolution=32), ["room_a", "room_b"])
    path = tmp_path / "checkpoint.pt"
    counters = {"frames": 123, "episodes": [4, 5]}
    save_checkpoint(path, models, None, counters, task, "hash-1", TrainConfig(), status="budget")
    loaded = load_models(path, task_hash="hash-1")
    assert loaded.region_names == ["room_a", "room_b"]
    images = np.random.default_rng(2).integers(0, 256, (2, 32, 32, 3), dtype=np.uint8)
    with torch.no_grad():
        for name in loaded.region_names:
            a = models.act(name, models.embed(images), np.zeros((2, 3)), models.initial_hidden(2))[0]
            b = loaded.act(name, loaded.embed(images), np.zeros((2, 3)), loaded.initial_hidden(2))[0]
            assert torch.equal(a, b)
    ckpt = load_checkpoint(tmp_path)  # a run directory works too
    assert ckpt.counters == counters and ckpt.status == "budget" and ckpt.task.name == task.name
    with pytest.raises(DistnavError, match="another task"):
        load_models(path, task_hash="hash-2")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(DistnavError, match="not a readable checkpoint"):
        load_checkpoint(junk)
    with pytest.raises(DistnavError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")


def test_the_run_folder_names_its_files_in_one_place(tmp_path):
    from distnav.runs import RunDir

    run = RunDir(tmp_path / "run")
    assert (run.config.name, run.checkpoint.name, run.checkpoints.name, run.episodes.name, run.tensorboard.name,
            run.embeddings.name, run.selector.name) == ("config.yaml", "checkpoint.pt", "checkpoints", "episodes.csv",
                                                        "tensorboard", "embeddings.h5", "selector.pt")
    assert run.periodic_checkpoint(1234) == tmp_path / "run" / "checkpoints" / "frames-000000001234.pt"
    assert run.has_training() == [] and not run.is_trained()
    run.checkpoints.mkdir(parents=True)
    for frames in (300, 20, 1000):
        run.periodic_checkpoint(frames).write_bytes(b"")
    assert [p.name for p in run.kept_checkpoints()] == [f"frames-{n:012d}.pt" for n in (20, 300, 1000)]
    assert run.has_training() == ["checkpoints"]


EPISODES_HEADER = "worker,region,episode,length,return,success,collisions,frames,wall_time,rank\n"


def test_episodes_rows_are_parsed_and_a_damaged_file_names_its_line(tmp_path):
    from distnav.runs import RunDir
    from distnav.train.plot import read_episodes

    run = RunDir(tmp_path)
    with pytest.raises(DistnavError, match="no episodes.csv"):
        run.episode_rows()
    run.episodes.write_text("")
    assert run.episode_rows() == []  # a run that has not written its header yet
    run.episodes.write_text(EPISODES_HEADER + "0,room_a,2,7,0.5,1,0,70,1.5,0\n0,room_a,1,9,-0.2,0,1,40,,0\n"
                            "1,room_b,1,4,1.0,1,0,50,0.9,0\n")
    rows = run.episode_rows()
    assert [r["region"] for r in rows] == ["room_a", "room_a", "room_b"] and rows[0]["episode"] == 2.0
    assert np.isnan(rows[1]["wall_time"])  # an empty value: not recorded
    curves = read_episodes(tmp_path)
    assert list(curves["room_a"]["episode"]) == [1.0, 2.0] and list(curves["room_a"]["length"]) == [9.0, 7.0]
    damaged = {
        "0,room_a,1,9,-0.2,0,1,40,1.0,0\n0,room_a,2,abc,0.5,1,0,70,1.5,0\n": ("line 3", "'length'", "'abc'"),
        "0,room_a,1,9,-0.2,0,1,40,1.0,0\n0,room_a,2,7,0.5\n": ("line 3", "fewer fields"),
        "0,room_a,1,9,-0.2,0,1,40,1.0,0,7,7\n": ("line 2", "12 fields where the header has 10"),
    }
    for body, needles in damaged.items():
        run.episodes.write_text(EPISODES_HEADER + body)
        for read in (run.episode_rows, lambda: read_episodes(tmp_path)):  # never read as fewer episodes
            with pytest.raises(DistnavError) as err:
                read()
            assert str(run.episodes) in str(err.value) and all(n in str(err.value) for n in needles), str(err.value)
    run.episodes.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(DistnavError, match="line 1: not an episodes.csv header"):
        run.episode_rows()
    run.episodes.write_bytes(EPISODES_HEADER.encode() + b"0,room_a,1,9,\xff\xfe,0,1,40,1.0,0\n")
    with pytest.raises(DistnavError, match="not text"):
        run.episode_rows()


def test_the_budget_is_the_configured_one_and_the_trained_counters():
    from distnav.runs import training_budget

    budget = training_budget(TrainConfig(time_budget="4m"), {"frames": 5000, "elapsed_s": 241.26, "episodes": [3, 4]})
    assert budget == {"time_budget": "4m", "max_frames": None, "episodes": None, "trained_frames": 5000,
                      "trained_s": 241.3, "trained_episodes": 7}
