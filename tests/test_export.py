"""The navigator bundle (`distnav export`) and the robot-side runtime (distnav_runtime): what the bundle holds,
that the runtime imports only numpy and onnxruntime, that it chooses as the training stack's navigator does on
recorded trajectories (a tiny any-goal run, Task 1, Task 3), that `distnav evaluate --bundle` gives the run's
result, and that a damaged or foreign bundle is one clear error."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import assert_error, run
from distnav.config import ModelConfig, load_task
from distnav.env import load_world
from distnav.errors import DistnavError
from distnav.export import write_bundle
from distnav.model import RegionModels
from distnav.nav.bundle import compare_navigators, record_trajectory
from distnav.nav.database import build_database, model_embed_fn
from distnav.nav.goals import GoalPlanner, GoalResolver
from distnav.nav.navigator import Navigator as TorchNavigator
from distnav.nav.selector import CNNSelector, MLPSelector
from distnav.runs import open_run
from distnav_runtime import BundleError, Navigator
from distnav_runtime.bundle import MANIFEST, Bundle
from distnav_runtime.relocalise import Relocaliser

STEPS = 200


@pytest.fixture(scope="module")
def task(distinct_anygoal):
    return distinct_anygoal[0]


@pytest.fixture(scope="module")
def anygoal_run(distinct_anygoal):
    """A tiny --goals any run of two rooms (its heads read the goal relative to the robot, the default for any
    goal), with a kNN selector."""
    run_dir = distinct_anygoal[1]
    assert open_run(run_dir).models.config.goal_frame == "robot"
    return run_dir


@pytest.fixture(scope="module")
def bundle(anygoal_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("bundle") / "navigator"
    code, text = run("export", "--run", anygoal_run, "--out", out)
    assert code == 0, text
    assert f"wrote {out}" in text
    return out


def test_the_bundle_holds_the_graphs_the_selector_the_plan_and_a_manifest_of_hashes(task, bundle):
    manifest = json.loads((bundle / MANIFEST).read_text())
    assert sorted(p.name for p in bundle.iterdir()) == sorted([MANIFEST, *manifest["files"]])
    assert set(manifest["files"]) == {"encoder.onnx", "heads.onnx", "selector.npz", "graph.json", "goals.npz",
                                      "database.npz"}  # the run has its database (build-db): re-localisation
    assert manifest["any_goal"] and manifest["selector"]["kind"] == "knn"
    assert manifest["actions"] == ["forward", "left", "right"]
    agent = load_task(task).agent
    assert manifest["camera"]["resolution"] == agent.resolution and manifest["camera"]["fov_deg"] == agent.fov_deg
    assert manifest["model"]["goal_frame"] == "robot"
    assert manifest["vote"] == {"smooth_k": 5, "switch_rule": "reset", "after_hit": "turn"} and manifest["task"]["hash"]
    assert not any("decoder" in name for name in manifest["files"])  # the decoder stays out


RUNTIME_ONLY = textwrap.dedent("""
    import importlib.abc, json, sys
    BLOCKED = {"torch", "pyrender", "trimesh", "h5py", "gymnasium", "scipy", "distnav", "distnav_cli", "matplotlib"}

    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ImportError(f"the runtime imported {name}")

    sys.meta_path.insert(0, Block())
    import numpy as np
    from distnav_runtime import Navigator

    nav = Navigator.load(sys.argv[1], threads=1)
    r = nav.bundle.resolution
    nav.reset(goal="room_b", start=(0.6, 0.6, 0.0))
    actions = [nav.act(np.full((r, r, 3), 40 * i, np.uint8), (0.0, 0.0, 0.0)) for i in range(5)]
    _, info = nav.act(np.zeros((r, r, 3), np.uint8), info=True)
    print(json.dumps({"actions": actions, "region": info["region"], "loaded": sorted(
        m for m in sys.modules if m.split(".")[0] in BLOCKED | {"onnxruntime", "numpy"})}))
""")


def test_the_runtime_needs_only_numpy_and_onnxruntime(bundle, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "runtime")}
    done = subprocess.run([sys.executable, "-c", RUNTIME_ONLY, str(bundle)], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert len(out["actions"]) == 5 and set(out["actions"]) <= {0, 1, 2} and out["region"] in ("room_a", "room_b")
    assert {m.split(".")[0] for m in out["loaded"]} == {"numpy", "onnxruntime"}


def assert_parity(parity, min_regions: int = 2):
    assert parity.steps >= STEPS
    assert parity.region_mismatches == 0 and parity.action_mismatches == 0, parity
    assert parity.logits_close, parity
    assert parity.max_state_diff <= 1e-4, parity
    assert parity.regions_acted >= min_regions, parity  # the walk switched heads: the vote and the resets agree


def test_the_runtime_chooses_as_the_training_stack_on_the_tiny_any_goal_run(anygoal_run, bundle):
    nav = TorchNavigator.from_run(open_run(anygoal_run, precision="fp32"), sample=False)  # the bundle's precision
    trajectory = record_trajectory(nav.run.world, STEPS, seed=3)
    for goal in ("room_b", "room_a", tuple(nav.run.world.grid.positions[5]) + (90.0,)):
        assert_parity(compare_navigators(nav, Navigator.load(bundle), trajectory, goal=goal))


def test_the_bundle_carries_the_runs_rule_after_a_hit_and_the_runtime_masks_by_its_odometry(anygoal_run, bundle):
    from distnav_runtime.errors import ConfigError
    from distnav_runtime.rules import FORWARD, MASKED_LOGIT

    trained = open_run(anygoal_run, precision="fp32")
    world = trained.world
    assert Bundle.load(bundle).manifest.vote.after_hit == trained.train.after_hit == "turn"  # an any-goal default
    x, y, theta = world.poses_xyt[world.start_pose]
    r = world.task.agent.resolution
    frame = np.random.default_rng(0).integers(0, 255, (r, r, 3), dtype=np.uint8)
    for rule, masked in ((None, True), ("any", False)):
        robot = Navigator.load(bundle, after_hit=rule)
        robot.reset(goal="room_b", start=(x, y, float(np.rad2deg(theta))))
        steps = [robot.act(frame, odometry=moved, info=True)[1]["logits"][FORWARD]
                 for moved in (None, (0.0, 0.0, 0.0), None, (0.4, 0.0, 0.0))]
        # the wheels said it met a wall: masked; no odometry given, or a move made: nothing is known, or nothing hit
        assert [logit == MASKED_LOGIT for logit in steps] == [False, masked, False, False]
    with pytest.raises(ConfigError, match="after_hit"):
        Navigator.load(bundle, after_hit="stop")


def random_models(world, goal_frame: str) -> RegionModels:
    torch.manual_seed(0)
    models = RegionModels(ModelConfig(resolution=world.task.agent.resolution, goal_frame=goal_frame,
                                     goal_format="polar" if goal_frame == "robot" else "cartesian"),
                          list(world.region_names)).eval()
    for head in models.heads.values():  # away from the near-uniform first policy, so the actions differ
        torch.nn.init.normal_(head.actor.weight, std=0.3)
    return models


def test_task1_parity_on_a_recorded_walk(tmp_path):
    """Task 1 (route, global goal), the CNN selector fit on the walk's frames: the same choices for 200 steps."""
    world = load_world(1, 64)
    trajectory = record_trajectory(world, STEPS, seed=1)
    models = random_models(world, "global")
    selector = CNNSelector(list(world.region_names), models.config, models.encoder.state_dict(), steps=40)
    selector.fit(trajectory.frames, trajectory.regions)
    write_bundle(tmp_path / "b", models, selector, world)
    nav = TorchNavigator(models, selector, sample=False)
    robot = Navigator.load(tmp_path / "b")
    assert robot.bundle.database is None  # exported without one
    assert_parity(compare_navigators(nav, robot, trajectory, task_goal=world.goal_xyt), 1)


@pytest.mark.slow
def test_relocalising_navigators_agree_on_a_noisy_walk(tmp_path):
    """Task 1 under the robot model's noise, goals relative to the robot: both navigators dead-reckon the noisy
    odometry and re-localise from one database (the bundle's database.npz): the same poses and choices."""
    world = load_world(1, 64)
    noisy = {"motion": "continuous", "actuation_noise": "robot"}
    trajectory = record_trajectory(world, STEPS, seed=4, motion=noisy)
    models = random_models(world, "robot")
    db = build_database(world, model_embed_fn(models), tmp_path / "db.h5", progress=False)
    selector = MLPSelector(list(world.region_names), epochs=30).fit(torch.as_tensor(db.embeddings), db.regions)
    write_bundle(tmp_path / "b", models, selector, world, database=(db.embeddings, db.poses))
    relocaliser = Relocaliser(db.embeddings, db.poses)
    nav = TorchNavigator(models, selector, sample=False, relocaliser=relocaliser)
    robot = Navigator.load(tmp_path / "b", relocalise=True)
    parity = compare_navigators(nav, robot, trajectory, task_goal=world.goal_xyt)
    assert_parity(parity, 1)
    assert parity.max_pose_diff <= 1e-3, parity
    relocalised = robot.pose.copy()  # the correction did act: dead reckoning alone ends elsewhere
    plain = TorchNavigator(models, selector, sample=False)
    compare_navigators(plain, Navigator.load(tmp_path / "b"), trajectory, task_goal=world.goal_xyt)
    assert float(np.hypot(*(relocalised[:2] - plain.pose[0, :2]))) > 0.05
    without = dataclasses.replace(Bundle.load(tmp_path / "b"), database=None)  # as a bundle exported before build-db
    with pytest.raises(BundleError, match="no embedding database to re-localise with"):
        Navigator(without, relocalise=True)


@pytest.mark.slow
def test_task3_any_goal_parity_on_a_recorded_walk(tmp_path):
    """Task 3 (12 regions, any goal, goals relative to the robot), an MLP selector: the same choices."""
    world = load_world(3, 64)
    trajectory = record_trajectory(world, STEPS, seed=2, explore=0.1, cache=False)  # not all 9,928 poses
    models = random_models(world, "robot")
    embeddings = models.embed(trajectory.frames).detach()
    selector = MLPSelector(list(world.region_names), epochs=30).fit(embeddings, trajectory.regions)
    write_bundle(tmp_path / "b", models, selector, world, graph=world.graph)
    nav = TorchNavigator(models, selector, sample=False, planner=GoalPlanner(world.graph, GoalResolver(world.graph, world)))
    robot = Navigator.load(tmp_path / "b")
    assert_parity(compare_navigators(nav, robot, trajectory, goal=world.region_names[0]), 3)
    x, y = world.grid.positions[np.flatnonzero(world.cell_region == 5)[0]]
    assert_parity(compare_navigators(nav, robot, trajectory, goal=(x, y)), 3)


def test_evaluate_bundle_gives_the_runs_result(task, anygoal_run, bundle, tmp_path):
    out = tmp_path / "table.json"
    code, text = run("evaluate", "--task", task, "--run", anygoal_run, "--bundle", bundle, "--greedy", "--trials", "6",
                     "--max-steps", "40", "--starts", "random", "--no-references", "--precision", "fp32", "--json", out)
    assert code == 0, text
    rows = list(json.loads(out.read_text())["runs"].values())
    assert len(rows) == 2 and "greedy" in text
    keys = ("successes", "avg_length", "spl", "final_distance")
    assert {k: rows[0][k] for k in keys} == {k: rows[1][k] for k in keys}, rows


def test_a_damaged_or_foreign_bundle_is_one_clear_error(task, bundle, tmp_path):
    damaged = tmp_path / "damaged"
    shutil.copytree(bundle, damaged)
    with open(damaged / "heads.onnx", "r+b") as f:
        f.seek(200)
        f.write(b"\x00\x01")
    assert_error(["evaluate", "--task", task, "--bundle", damaged, "--trials", "1"], "heads.onnx", "sha256")
    older = tmp_path / "older"
    shutil.copytree(bundle, older)
    manifest = json.loads((older / MANIFEST).read_text())
    (older / MANIFEST).write_text(json.dumps({**manifest, "version": 99}))
    with pytest.raises(BundleError, match="version 99"):
        Navigator.load(older)
    with pytest.raises(BundleError, match="no manifest.json"):
        Navigator.load(tmp_path)
    nav = Navigator.load(bundle)
    r = nav.bundle.resolution
    nav.reset(goal="room_b", start=(0.6, 0.6, 0.0))
    with pytest.raises(BundleError, match=rf"\({r}, {r}, 3\) uint8"):
        nav.act(np.zeros((r + 8, r + 8, 3), np.uint8))
    with pytest.raises(DistnavError, match="start"):
        nav.reset(goal="room_b")
        nav.act(np.zeros((r, r, 3), np.uint8))
    assert_error(["evaluate", "--task", 1, "--bundle", bundle, "--trials", "1"], "manifest.json", "does not match")


def test_the_manifest_is_typed_and_reads_back_as_written(bundle, tmp_path):
    from distnav_runtime.manifest import Manifest

    data = json.loads((bundle / MANIFEST).read_text())
    typed = Manifest.from_json(data, str(bundle / MANIFEST))
    assert typed.to_json() == data  # the layout of bundle version 1, entry for entry
    assert typed.selector.kind == "knn" and typed.selector.file in typed.files and typed.region_names == typed.heads
    assert typed.camera.resolution == data["camera"]["resolution"] and typed.task.goal == data["task"]["goal"]
    for broken, needle in [({k: v for k, v in data.items() if k != "vote"}, "no 'vote' entry"),
                           ({**data, "camera": []}, "'camera' entry is not a dict"),
                           ({**data, "model": {"hidden_dim": 8}}, "'model' entry lacks a field"),
                           ({**data, "files": {}}, "lists no files")]:
        bad = tmp_path / f"bad-{len(needle)}"
        shutil.copytree(bundle, bad)
        (bad / MANIFEST).write_text(json.dumps(broken))
        with pytest.raises(BundleError, match=needle):
            Navigator.load(bad)


def test_export_never_overwrites_a_bundle_unless_forced(anygoal_run, bundle):
    before = (bundle / MANIFEST).read_text()
    assert_error(["export", "--run", anygoal_run, "--out", bundle], str(bundle), "--force")
    assert (bundle / MANIFEST).read_text() == before
    assert not [p for p in bundle.parent.iterdir() if p.name.startswith(".")]  # no temporary folder left
