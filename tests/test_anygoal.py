"""Any-goal navigation: the region graph, the planner, the episodes file, the any-goal env and its errors."""

from __future__ import annotations

import gzip
import json
import os
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import TINY_ANYGOAL, assert_error, oracle_episode, run
from distnav.config import load_task
from distnav.env import NavEnv, load_world
from distnav.errors import ConfigError
from distnav.nav.episodes import read_episodes, sample_episodes
from distnav.nav.plan import PlanError, Replanner, plan_route
from distnav.world.graph import GRAPH_VERSION, Door, RegionGraph, RegionNode, write_graph
from scenes import two_rooms, write_task

LEARNING_FRAMES = 80_000
"""The tiny any-goal learning test's frame cap. The run stops once both doors' handoffs reach 90 % (20 sampled
episodes each) in two validations in a row: five seeds stopped at 36,320–46,400 frames, then crossed 37–40 of 40
fresh sampled episodes of each door. (At a fixed 40,000 frames, judged greedy on 20 episodes, one seed gave 0.75
and another 0.25 on this AMD EPYC with AVX-512, where an earlier machine's float rounding gave 0.95 and 1.0.)"""


@pytest.fixture(scope="module")
def rooms(tmp_path_factory):
    """Two rooms joined by one door, as a task."""
    return write_task(tmp_path_factory.mktemp("rooms"), two_rooms(), name="rooms")


@pytest.fixture(scope="module")
def rooms_run(rooms, tmp_path_factory):
    """A tiny --goals any run of the two rooms, trained into its default folder, with its database (kNN)."""
    folder = tmp_path_factory.mktemp("anyrun")
    here = Path.cwd()
    os.chdir(folder)
    try:
        code, out = run("train", "--task", rooms, "--goals", "any", *TINY_ANYGOAL)
        assert code == 0, out
    finally:
        os.chdir(here)
    run_dir = folder / "runs" / "rooms" / "shaped" / "regional-noaux-any"  # --goals any: no decoder by default
    code, out = run("build-db", "--run", run_dir, "--selector", "knn")
    assert code == 0, out
    return run_dir


# -------------------------------------------------------------------------------------------- the graph
def test_task1_is_a_chain_of_three_regions_and_task3_has_the_doors_its_yaml_declares():
    graph = load_world("1").graph
    assert graph.edges() == {frozenset({"start_room", "corridor"}), frozenset({"corridor", "goal_room"})}
    assert [len(r.doors) for r in graph.regions] == [1, 2, 1]
    task3 = load_task("3")
    declared = {frozenset(d["between"]): d.get("kind", "door") for d in task3.scene.layout["doors"]}
    graph3 = load_world("3").graph
    assert graph3.edges() == set(declared) and len(graph3.doors) == len(declared)
    kinds = {frozenset(graph3.region_names[k] for k in d.regions): d.kind for d in graph3.doors}
    assert kinds == declared and "opening" in kinds.values()  # the L-shaped corridor's opening counts
    opening = next(d for d in graph3.doors if d.kind == "opening")
    assert min(len(c) for c in opening.cells) >= 5  # 2.2 m wide: one door of several cells, not several doors


def test_lengths_through_a_region_are_the_geodesics_inside_it():
    world = load_world("1")
    graph = world.graph
    corridor = graph.region_index("corridor")
    first, second = graph.regions[corridor].doors
    length = graph.length(corridor, first, second)
    assert length == graph.length(corridor, second, first) > 10  # the corridor is 14 m; a 0.4 m step
    for door in graph.doors:  # a door's target pose lies on its far side, facing across it
        for side, region in enumerate(door.regions):
            x, y, theta = door.target(region)
            cell, d = world.grid.nearest_cell((x, y))
            assert d < 1e-6 and cell in door.cells[1 - side]


def test_the_graph_file_round_trips_and_refuses_another_version(tmp_path):
    graph = load_world("1").graph
    path = tmp_path / "graph.json"
    write_graph(graph, path)
    again = RegionGraph.read(path)
    assert again.to_json() == graph.to_json()
    data = json.loads(path.read_text())
    assert data["version"] == GRAPH_VERSION and data["regions"][1]["neighbours"] == ["start_room", "goal_room"]
    data["version"] = GRAPH_VERSION + 1
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match="version"):
        RegionGraph.read(path)


def test_scene_graph_writes_the_json_and_the_picture(tmp_path):
    code, out = run("scene", "graph", "--task", "1", "--json", tmp_path / "g.json", "--png", tmp_path / "g.png")
    assert code == 0, out
    assert "door  0 (door): start_room ↔ corridor" in out
    assert json.loads((tmp_path / "g.json").read_text())["format"] == "distnav-region-graph"
    assert (tmp_path / "g.png").read_bytes()[:4] == b"\x89PNG"


# -------------------------------------------------------------------------------------------- the planner
def hand_graph() -> RegionGraph:
    """A — B — C in a chain, D a side room off B, E alone; lengths through B: 10 from A's door to C's."""
    names = ["A", "B", "C", "D", "E"]
    doors = [Door(0, (0, 1), (np.array([0]), np.array([1])), (0, 0), "door", ((0, 0, 0), (0, 0, 0))),
             Door(1, (1, 2), (np.array([2]), np.array([3])), (0, 0), "door", ((0, 0, 0), (0, 0, 0))),
             Door(2, (1, 3), (np.array([4]), np.array([5])), (0, 0), "door", ((0, 0, 0), (0, 0, 0)))]
    members = [[0], [0, 1, 2], [1], [2], []]
    regions = [RegionNode(n, "room", [(0, 0), (1, 0), (1, 1)], 4, m, (0, 0, 0)) for n, m in zip(names, members)]
    lengths = [np.ones((len(m), len(m)), dtype=np.int64) for m in members]
    lengths[1] = np.array([[1, 10, 4], [10, 1, 5], [4, 5, 1]])
    inside = [np.full(len(m), 3.0) for m in members]
    return RegionGraph("hand", regions, doors, lengths, inside, 0.4)


def test_the_plan_is_the_shortest_way_through_the_doors():
    graph = hand_graph()
    plan = plan_route(graph, 0, 2)
    assert plan.doors == [0, 1] and plan.describe(graph) == "A → B → C" and plan.cost == 3 + 10
    assert plan_route(graph, 1, 1).doors == []  # a goal in the start region: no door to cross
    with pytest.raises(PlanError, match="no way through the doors from region 'A' to region 'E'"):
        plan_route(graph, 0, 4)


def test_the_replanner_follows_the_plan_and_plans_again_after_straying():
    graph = hand_graph()
    replanner = Replanner(graph, goal_region=2)
    assert replanner.update(0) == 0  # in A: cross door 0
    assert replanner.update(1) == 1  # through it into B: next, door 1 to C
    assert replanner.update(3) == 2 and replanner.replans == 1  # strayed into the side room D: back by door 2
    assert replanner.plan.describe(graph) == "D → B → C"
    assert replanner.update(1) == 1 and replanner.replans == 1  # back in B as planned: door 1 again
    assert replanner.update(2) is None  # in the goal's region: the goal itself is the target


# -------------------------------------------------------------------------------------------- episodes
def test_episodes_are_the_same_for_a_seed_and_keep_their_distance(tmp_path):
    world = load_world("1")
    first, again, other = (sample_episodes(world, 40, seed) for seed in (3, 3, 4))
    assert first == again and first != other
    assert all(e["geodesic_actions"] >= 10 for e in first["episodes"])
    assert {e["num_doors"] for e in first["episodes"]} <= {0, 1, 2}
    for e in first["episodes"]:
        assert e["regions"][0] == e["start_region"] and e["regions"][-1] == e["goal_region"]
        assert len(e["doors"]) == len(e["regions"]) - 1 and -1 not in e["doors"]
    code, out = run("episodes", "--task", "1", "--count", "40", "--seed", "3", "--out", tmp_path / "a.json.gz")
    assert code == 0, out
    run("episodes", "--task", "1", "--count", "40", "--seed", "3", "--out", tmp_path / "b.json.gz")
    assert (tmp_path / "a.json.gz").read_bytes() == (tmp_path / "b.json.gz").read_bytes()
    assert json.loads(gzip.decompress((tmp_path / "a.json.gz").read_bytes())) == first
    assert len(read_episodes(tmp_path / "a.json.gz", world)) == 40


def test_an_episodes_file_of_another_task_is_refused_in_one_line(tmp_path, rooms, rooms_run):
    run("episodes", "--task", "1", "--count", "5", "--out", tmp_path / "task1.json.gz")
    assert_error(["evaluate", "--task", rooms, "--run", rooms_run, "--no-references",
                  "--episodes", tmp_path / "task1.json.gz"], "task1.json.gz", "belong to task 'task1'")


def test_an_any_goal_run_evaluates_over_episodes_with_the_door_breakdown(tmp_path, rooms, rooms_run):
    run("episodes", "--task", rooms, "--count", "6", "--out", tmp_path / "rooms.json.gz")
    code, out = run("evaluate", "--task", rooms, "--run", rooms_run, "--episodes", tmp_path / "rooms.json.gz",
                    "--max-steps", "40", "--json", tmp_path / "table.json")
    assert code == 0, out
    data = json.loads((tmp_path / "table.json").read_text())
    row = data["runs"]["regional-noaux"]  # a row is named by its method: --goals any trains without the decoder
    assert data["settings"]["episodes"].endswith("rooms.json.gz") and row["trials"] == 6
    assert set(row["by_doors"]) <= {"0", "1"} and sum(g["trials"] for g in row["by_doors"].values()) == 6
    oracle = data["references"]["shortest-path oracle"]
    assert oracle["success_rate"] == 1.0 and oracle["spl"] == 1.0 and oracle["soft_spl"] == 1.0
    # Where the failures stopped, and the job the plan gave the head there; the references have no plan.
    assert sum(sum(jobs.values()) for jobs in row["failed_at"].values()) == row["trials"] - row["successes"]
    assert "failed_at" not in oracle


def test_failed_at_names_the_region_and_the_job_the_plan_gave_its_head(rooms):
    from distnav.nav.evaluate import GOAL_JOB, EvaluationRow, failed_at
    from distnav.nav.metrics import TrialResult

    world = load_world(load_task(rooms))
    a, b = (world.region_index(n) for n in ("room_a", "room_b"))
    door = world.graph.doors[0].id
    in_a, in_b = world.region_poses(a)[0], world.region_poses(b)[0]

    def trial(success, last_pose, told):
        return TrialResult(success=success, actions=2, collisions=0, shortest=1, final_distance=0 if success else 3,
                           poses=np.array([in_a, in_a, last_pose]), doors=np.array([door, told]))

    trials = [trial(False, in_a, door), trial(False, in_a, door), trial(False, in_b, -1), trial(False, in_b, door),
              trial(True, in_b, -1)]
    row = EvaluationRow("regional", "run", {}, trials, world=world)
    assert failed_at(row) == {"room_a": {f"door {door} → room_b": 2},
                              "room_b": {GOAL_JOB: 1, f"door {door} → room_a": 1}}
    assert failed_at(EvaluationRow("oracle", "reference", {}, [TrialResult(False, 1, 0, 1, 1, np.array([in_a, in_a]))],
                                   world=world)) is None


def test_navigate_prints_the_plan_and_refuses_bad_goals_in_one_line(rooms_run):
    code, out = run("navigate", "--run", rooms_run, "--from", "room_a", "--to", "room_b", "--max-steps", "30")
    assert code == 0, out
    assert "plan: room_a → room_b (doors [0]" in out and ("success" in out or "failure" in out)
    # The result line is distnav.nav.metrics' record of the walk: SPL in actions and in metres, as evaluate counts.
    result = [line for line in out.splitlines() if line.startswith(("success:", "failure:"))][-1]
    assert re.search(r"\d+ actions \(\d+ at best, SPL [\d.]+; [\d.]+ m walked, [\d.]+ m at best, SPL \(m\) [\d.]+\)",
                     result), result
    code, out = run("navigate", "--run", rooms_run, "--from", "room_a", "--to", "room_b", "--max-steps", "30",
                    "--motion", "continuous", "--actuation-noise", "robot", "--relocalise")
    assert code == 0 and re.search(r"(success|failure): \d+ actions", out), out
    assert re.search(r"pose at the end: believed \([-\d.]+, [-\d.]+\), true \([-\d.]+, [-\d.]+\): [\d.]+ m apart "
                     r"\(re-localised\)", out), out
    assert_error(["navigate", "--run", rooms_run, "--to", "room_b", "--relocalise"], "needs --motion continuous")
    assert_error(["navigate", "--run", rooms_run, "--to", "attic"], "no region named 'attic'")
    assert_error(["navigate", "--run", rooms_run, "--goal", "3.0", "0.4"], "inside an obstacle or off the floor")
    assert_error(["navigate", "--run", rooms_run, "--to", "room_b", "--goal", "1", "1"], "exactly one of")


# -------------------------------------------------------------------------------------------- the env
def test_a_random_goal_env_draws_doors_and_cells_and_the_oracle_reaches_each(rooms):
    env = NavEnv(rooms, region="room_a", goal="random", region_target="past-exit", leave_region="fail",
                 reward_shaping=0.1, cache=False)
    kinds = set()
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        assert info["region"] == "room_a" and info["geodesic_distance"] > 0
        kinds.add(info["target"].split()[0])
        goal = obs["goal"].copy()
        steps = oracle_episode(env)
        assert steps[-1][4]["is_success"] and all(np.array_equal(s[0]["goal"], goal) for s in steps)
    assert kinds == {"door", "cell"}
    door = env.world.graph.regions[env.region_id].doors[0]
    obs, info = env.reset(seed=0, options={"goal": env.door_target(door)})
    assert info["target"] == f"door {door}" and obs["goal"][0] > 3.0  # the door's far side, in room_b
    whole = NavEnv(rooms, goal="random", start="random", cache=False)
    goals = {tuple(whole.reset(seed=s)[0]["goal"]) for s in range(6)}
    assert len(goals) > 1  # a new goal at every reset, in the observation


def test_the_random_goal_env_passes_sb3s_checker(rooms):
    from stable_baselines3.common.env_checker import check_env

    check_env(NavEnv(rooms, goal="random", start="random", cache=False), warn=False)


def test_a_goal_off_the_floor_or_an_unknown_region_is_a_config_error(rooms):
    env = NavEnv(rooms, cache=False)
    with pytest.raises(ConfigError, match="inside an obstacle or off the floor"):
        env.reset(options={"goal": (3.0, 0.4)})  # in the dividing wall
    with pytest.raises(ConfigError, match="no region named 'attic'"):
        env.reset(options={"goal": "attic"})
    with pytest.raises(ConfigError, match="goal"):
        NavEnv(rooms, goal="everywhere", cache=False)


def test_goals_any_trains_into_its_own_default_folder_and_saves_the_graph(rooms_run):
    saved = yaml.safe_load((rooms_run / "config.yaml").read_text())
    assert saved["train"]["goals"] == "any" and saved["train"]["model"]["aux"] is False
    assert RegionGraph.read(rooms_run / "graph.json").edges() == {frozenset({"room_a", "room_b"})}


def test_an_any_goal_run_learns_with_ppo_at_sb3s_settings_unless_told_and_a_route_run_with_a3c():
    from distnav.train_config import profile_config

    sb3 = {"n_steps": 128, "envs_per_worker": 8, "ppo_minibatches": 4, "ppo_clip": 0.1, "max_grad_norm": 0.5,
           "ppo_epochs": 4, "gae_lambda": 0.95}
    fields = lambda cfg: {k: getattr(cfg, k) for k in sb3}  # noqa: E731
    anygoal = profile_config("shaped", goals="any")
    assert anygoal.algo == "ppo" and fields(anygoal) == sb3
    assert profile_config("sparse", goals="any").algo == "ppo"  # whatever the reward
    paper = {"n_steps": 20, "envs_per_worker": 16, "ppo_minibatches": 2, "ppo_clip": 0.2, "max_grad_norm": 40.0,
             "ppo_epochs": 4, "gae_lambda": 1.0}
    a3c = profile_config("shaped", goals="any", algo="a3c")
    assert a3c.algo == "a3c" and fields(a3c) == paper  # as any-goal runs trained before
    route = profile_config("shaped")
    assert route.algo == "a3c" and fields(route) == paper  # the paper's, bit for bit
    assert fields(profile_config("shaped", algo="ppo")) == {**paper, "gae_lambda": 0.95}  # the demo's PPO
    assert profile_config("shaped", goals="any", n_steps=64).n_steps == 64  # what the user gives wins


@pytest.mark.parametrize("argv, aux", [((), True), (("--no-aux",), False), (("--goals", "any"), False),
                                       (("--goals", "any", "--aux"), True), (("--goals", "any", "--no-aux"), False)])
def test_an_any_goal_run_drops_the_decoder_unless_told_and_a_route_run_keeps_it(monkeypatch, argv, aux):
    from distnav.train import trainer

    trained = []
    monkeypatch.setattr(trainer, "train", lambda cfg, *a, **k: trained.append(cfg) or
                        type("Result", (), {"status": "budget", "summary": lambda self: "done"})())
    code, out = run("train", "--task", "1", *argv)
    assert code == 0, out
    assert trained[0].model.aux is aux
    assert trained[0].method == ("regional" if aux else "regional-noaux")  # the default folder says which


@pytest.mark.slow
def test_a_tiny_any_goal_run_learns_both_doors_of_two_rooms_on_a_frame_budget(tmp_path):
    """Door episodes only (inside_share 0): the west room's head must learn to cross east, the east room's to
    cross west — the two directions of one door, told apart by the goal input, on a frame budget."""
    from distnav.nav.heads import head_success
    from distnav.runs import open_run
    from distnav.train_config import profile_config
    from distnav.train.trainer import train
    from scenes import tiny_two_rooms_task

    task = tiny_two_rooms_task(tmp_path / "task")
    # One worker serving both rooms in turn; stopped once both doors are learnt (the handoffs, sampled as a
    # navigator samples), then judged on fresh episodes.
    cfg = profile_config("shaped", task=str(task), out=str(tmp_path / "run"), goals="any", algo="a3c", inside_share=0.0,
                         workers=1, envs_per_worker=8, n_steps=10, max_episode_steps=20, progress_interval=60.0,
                         tensorboard=False, precision="fp32", max_frames=LEARNING_FRAMES, validate_every=2_000,
                         handoff_episodes=80, stop_handoffs=0.95, stop_window=2)
    result = train(cfg)
    assert result.status == "budget" and "every handoff ≥ 95%" in result.reason, result.summary()
    trained = open_run(tmp_path / "run")
    success = head_success(trained, episodes=40, sample=True)
    frames = trained.checkpoint.counters["head_frames"]
    assert success["west"]["door 0 → east"] >= 0.85 and success["east"]["door 0 → west"] >= 0.85, (success, frames)


def test_the_committed_report_is_its_jsons_rendered():
    from experiments.report.anygoal import RESULTS, load_results, render

    folder = Path(__file__).resolve().parents[1] / RESULTS
    assert render(load_results(folder)) == (folder / "REPORT.md").read_text()


def test_the_report_says_where_the_regional_method_stands_at_equal_frames():
    from experiments.report.anygoal import equal_frames

    def row(run, frames, successes, spl):
        return {"run": run, "trials": 10, "successes": successes, "success_rate": successes / 10, "spl": spl,
                "budget": {"trained_frames": frames}}

    runs = {r["run"]: r for r in [
        row("x/regional-any-polar-s1", 1_000_640, 10, 0.7), row("x/regional-any-polar-s2", 1_000_640, 9, 0.9),
        row("x/a3c-any-polar-s1", 1_000_640, 9, 0.8), row("x/sb3-ppo-polar-s1", 1_000_448, 10, 0.9),
        row("x/regional-any-polar-8m-s1", 384_640, 5, 0.3),  # no baseline at its frames: no line
        row("x/regional-s1", 1_000_640, 1, 0.1)]}  # route-trained: not compared
    (line, blank) = equal_frames(runs)
    assert blank == "" and line == (
        "At equal frames (1,000,448–1,000,640): regional-any-polar-s1 10/10, SPL 0.700; a3c-any-polar-s1 9/10, "
        "SPL 0.800 (the regional run is ahead on success and behind on SPL); sb3-ppo-polar-s1 10/10, SPL 0.900 "
        "(the regional run is level on success and behind on SPL).")
