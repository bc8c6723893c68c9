"""`make reproduce`: the run matrix, the profiles on the command line, and REPORT.md generated from evaluations."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from types import SimpleNamespace

import csv

import torch
import yaml

from distnav.config import ModelConfig, load_regions_file, load_task
from distnav.model import RegionModels
from distnav.runs import save_checkpoint, this_machine, write_run_config
from distnav.train_config import PROFILES, TrainConfig
from distnav.train.runlog import EPISODE_FIELDS
from experiments import reproduce
from experiments.report import episodes_to, write_report
from conftest import TINY_TRAIN, run
from scenes import distinct_rooms, write_task

import numpy as np
import pytest


def test_the_matrix_has_every_method_profile_and_seed_with_the_same_workers():
    args = reproduce.parse_args(["--tasks", "1", "--budget", "2m"])
    specs = reproduce.matrix(args, "1")
    assert len(specs) == len(PROFILES) * 3 * 2  # profiles × methods × seeds
    assert len({s.path for s in specs}) == len(specs)
    assert {s.base_seed for s in specs} == {1, 1001}
    for spec in specs:
        argv = spec.train_args("2m", 64)
        assert argv[argv.index("--profile") + 1] == spec.profile and "--time-budget" in argv
        assert ("--no-aux" in argv) == spec.method.endswith("noaux")
        assert argv[argv.index("--regions") + 1] == ("none" if spec.method == "a3c" else "task")
        assert "--workers-per-region" not in argv  # the baseline runs as many workers as there are regions
    assert len(reproduce.matrix(args, "2")) == len(PROFILES) * 3  # one seed on Task 2 by default
    assert [s.profile for s in specs[::3]][:3] == ["shaped", "shaped", "sparse"]  # distnav train's default first
    # Task 3 asks regions against one model: no decoder ablation there unless --methods names it.
    assert [(s.profile, s.method) for s in reproduce.matrix(args, "3")] == [
        (profile, method) for profile in PROFILES for method in ("regional", "a3c")]
    named = reproduce.parse_args(["--methods", "regional-noaux"])
    assert [s.method for s in reproduce.matrix(named, "3")] == ["regional-noaux"] * len(PROFILES)


def test_episodes_to_reach_a_rolling_success_rate():
    success = np.array([0] * 60 + [1] * 100)
    assert episodes_to(success, 0.5, window=50) == 60 + 25
    assert episodes_to(success, 0.8, window=50) == 60 + 40
    assert episodes_to(np.zeros(80), 0.5, window=50) is None
    assert episodes_to(np.ones(10), 0.5, window=50) is None  # fewer episodes than the window


def test_the_shaped_profile_sets_its_fields_and_options_override_it(tmp_path):
    task = write_task(tmp_path / "task", distinct_rooms(), name="distinct")
    code, out = run("train", "--task", task, "--profile", "shaped", "--reward-shaping", 0.05,
                    "--out", tmp_path / "run", *TINY_TRAIN)
    assert code == 0, out
    config = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())
    assert config["train"]["profile"] == "shaped" and config["method"] == "regional"
    assert config["train"]["reward_shaping"] == 0.05 and config["train"]["leave_region"] == "fail"
    assert config["train"]["lr"] == 3e-4 and config["train"]["model"]["head_last_action"] is True
    # make reproduce retrains a run whose profile has changed since: here the shaping given on the command line.
    assert reproduce.profile_changes(tmp_path / "run", "shaped") == ["reward_shaping 0.05 → 0.1"]
    assert reproduce.profile_changes(tmp_path / "run", "shaped", ("--reward-shaping", "0.05")) == []  # a variant's own
    changes = reproduce.profile_changes(tmp_path / "run", "paper")
    assert {"leave_region fail → truncate", "reward_shaping 0.05 → 0.0"} <= set(changes)
    assert len(changes) == len(PROFILES["paper"])  # every field the paper profile sets differs from the shaped one
    code, out = run("train", "--task", task, "--profile", "shaped", "--no-head-last-action", "--lr", 1e-3,
                    "--out", tmp_path / "run2", *TINY_TRAIN)
    assert code == 0, out
    config = yaml.safe_load((tmp_path / "run2" / "config.yaml").read_text())
    assert config["train"]["model"]["head_last_action"] is False and config["train"]["lr"] == 1e-3
    code, out = run("train", "--task", task, "--profile", "papr", "--out", tmp_path / "bad")
    assert code == 2 and "papr" in out


def _fixture_run(run: Path, task, method: str, episodes: dict[str, list[int]], selector: bool) -> None:
    """A run directory as `distnav train` and `build-db` leave it, written without training: config.yaml,
    a checkpoint of tiny untrained models, episodes.csv with the given per-region successes, selector.pt."""
    regions = list(episodes)
    cfg = TrainConfig(task=str(task.source), regions="none" if method == "a3c" else "task", time_budget="2m",
                      out=str(run), model=ModelConfig(resolution=8, aux=method != "regional-noaux", embedding_dim=8,
                                                      hidden_dim=8))
    workers = [{"rank": k, "region": r, "seed": 1 + k} for k, r in enumerate(regions)]
    write_run_config(run, cfg, task, "hash", regions, workers)
    counters = {"frames": 4000, "elapsed_s": 120.0, "episodes": [len(v) for v in episodes.values()]}
    save_checkpoint(run / "checkpoint.pt", RegionModels(cfg.model, regions), None, counters, task, "hash", cfg, "budget")
    with open(run / "episodes.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=EPISODE_FIELDS)
        writer.writeheader()
        for region, successes in episodes.items():
            for k, success in enumerate(successes):
                writer.writerow({"worker": 0, "region": region, "episode": k + 1, "length": 40 - 20 * success,
                                 "return": 10.0 * success - 0.4, "success": success, "collisions": 0,
                                 "frames": 100 * k, "wall_time": float(k + 1)})
    if selector:  # a selector file as build-db writes it (distnav.nav.selector.files), its held-out scores
        from distnav.nav.selector.files import SELECTOR_FORMAT

        scores = {"knn": {"accuracy": 0.9}, "mlp": {"accuracy": 0.8}}
        state = {"k": 1, "bank": torch.zeros(len(regions), 8), "labels": torch.arange(len(regions))}
        torch.save({"format": SELECTOR_FORMAT, "kind": "knn", "region_names": regions, "state": state,
                    "report": {"best": "knn", "scores": scores}, "database": {}}, run / "selector.pt")


def _row(run: Path | None, successes: int, trials: int, spl: float) -> dict:
    return {"run": None if run is None else str(run), "success_rate": successes / trials, "successes": successes,
            "trials": trials, "avg_collisions": 1.5 if successes else None, "avg_length": 60.0 if successes else None,
            "spl": spl, "final_distance": 3.0, "selector_accuracy": 0.95 if run and "a3c" not in run.name else None,
            "steps_per_second": 100.0}


def test_report_is_generated_from_the_evaluation_json(tmp_path, monkeypatch):
    """REPORT.md from small fixture files: the evaluation JSON and the run folders it names."""
    monkeypatch.chdir(tmp_path)
    task = load_task(write_task(tmp_path / "task", distinct_rooms(), name="distinct"))
    root = Path("runs/reproduce/task1/paper")
    # Twice the episodes of a 50-episode window's fixture: the report's window is distnav's ROLLING, 100.
    curves = {"regional-s1": {"room_a": [0] * 60 + [1] * 140, "room_b": [0] * 120 + [1] * 120},
              "regional-noaux-s1": {"room_a": [0] * 100 + [1] * 100, "room_b": [0] * 180 + [1] * 80},
              "a3c-s1": {"all": [0] * 160 + [1] * 40}}
    for name, episodes in curves.items():
        _fixture_run(root / name, task, name.rsplit("-s", 1)[0], episodes, selector="a3c" not in name)
    results = Path("results")
    results.mkdir()
    settings = {"trials": 4, "max_steps": 30, "seed": 0, "batch": 4, "smooth_k": 5, "switch_rule": "reset",
                "sample": True}
    references = {"shortest-path oracle": _row(None, 4, 4, 1.0), "uniform random": _row(None, 0, 4, 0.0)}
    task1 = {"task": "distinct", "settings": {**settings, "starts": "task"}, "references": references,
             "runs": {str(root / n): _row(root / n, s, 4, spl) for n, s, spl in
                      (("regional-s1", 4, 0.81), ("regional-noaux-s1", 3, 0.52), ("a3c-s1", 1, 0.07))}}
    random = {"task": "distinct", "settings": {**settings, "trials": 3, "starts": "random"}, "references": references,
              "runs": {str(root / n): _row(root / n, s, 3, 0.5) for n, s in (("regional-s1", 2), ("a3c-s1", 1))}}
    task1["runs"][str(root / "a3c-s1")]["failed_in"] = {"room_a": 2, "room_b": 1}
    (results / "task1.json").write_text(json.dumps(task1))
    (results / "taskreal.json").write_text(json.dumps(task1))  # Table III reads the same format

    def point(minute: float, successes: int) -> dict:
        return {"checkpoint": f"frames-{minute}.pt", "elapsed_s": 60.0 * minute, "frames": 1000, "episodes": [1],
                "success_rate": successes / 4, "successes": successes, "trials": 4, "spl": successes / 5}

    curve = {"task": "1", "settings": {"trials": 4, "max_steps": 30, "seed": 0},
             "runs": {str(root / "regional-s1"): {"points": [point(1, 0), point(2, 4)]},
                      str(root / "a3c-s1"): {"points": [point(1, 0), point(2, 1)]}}}
    (results / "task1-curve.json").write_text(json.dumps(curve))
    (results / "task1-random.json").write_text(json.dumps(random))
    (results / "notes.md").write_text("Hand-written reading of the numbers.")
    (results / "commands.txt").write_text("task1: python -m experiments.reproduce --tasks 1 --budget 2m\n")
    for study in ("scaling", "scaling8"):  # the scaling study, and the same at another budget per region
        (results / study).mkdir()
        (results / study / "REPORT.md").write_text("# the study's own report\n")

    text = write_report(SimpleNamespace(results=results, runs=Path("runs/reproduce"))).read_text()
    assert "[scaling/REPORT.md](scaling/REPORT.md)" in text and "[scaling8/REPORT.md](scaling8/REPORT.md)" in text
    for entry in task1["runs"].values():  # every run's evaluated success appears as the JSON has it
        assert f"| paper | {Path(entry['run']).name} | {entry['successes']}/{entry['trials']} |" in text
    assert "| paper | regional-s1 | 4/4 | 1.50 | 60.0 | 0.810 |" in text
    assert "shortest-path oracle" in text and "uniform random" in text
    random_table = text[text.index("### Table II from random starts"):]
    for entry in random["runs"].values():
        assert f"| paper | {Path(entry['run']).name} | {entry['successes']}/3 |" in random_table
    assert "Generated on:" in text and "commit" in text and "python -m experiments.reproduce --tasks 1 --budget 2m" in text
    assert "Hand-written reading" not in text and "[notes.md](notes.md)" in text  # no typed numbers in the report
    # The conclusions follow from Table II: 4/4 against A3C's 1/4.
    assert ("the regional method crosses the route from the start in 100 % of the trials (SPL 0.81), A3C in 25 % "
            "(SPL 0.07): the regional method beats A3C by 75 points") in text
    assert "Without the auxiliary task the regional method crosses in 75 %" in text
    assert "| paper | a3c-s1 | 3/4 | 3.0 | room_a: 2; room_b: 1 | all: 40% |" in text  # where the failures stopped
    # Whole-route success against training time, from the curve JSON.
    assert (results / "task1_success_time.png").is_file() and "task1_success_time.png" in text
    assert "| paper | regional-s1 | 2 | 2.0 min | 4/4 at 2.0 min |" in text
    assert "| paper | a3c-s1 | 2 | – | 1/4 at 2.0 min |" in text
    # The auxiliary task both ways: episodes and minutes to 80 % per region, whole-route time, frames/s.
    assert "| paper | room_a: episodes to 80% | 140 (1/1) | 180 (1/1) |" in text  # equal episodes
    assert "| paper | room_a: minutes to 80% | 2.3 (1/1) | 3.0 (1/1) |" in text  # equal wall-clock
    assert "| paper | whole route: minutes to ≥ 80% (checkpoints) | 2.0 (1/1) | – (0/1) |" in text
    assert "| paper | whole route: Table II success at the budget (%) | 100 (1/1) | 75 (1/1) |" in text
    # Table III beside the paper's.
    real = text[text.index("## The real environment"):]
    assert "### Table III" in real and "| paper | regional-s1 | 4/4 | 1.50 | 60.00 | 0.810 |" in real
    assert "76/100 | 299.03 | 567.53" in real
    assert "the majority of its selector's last 5 answers" in text
    # The training table: frames and frames/s from the checkpoint, episodes to 50 % / 80 % from episodes.csv.
    # The machine: the CPU each run's config.yaml records (these fixtures were written here).
    cpu = this_machine()["cpu"]
    assert f"| paper | regional-s1 | 1 | 2m | {cpu} | auto | 4,000 | 33 | room_a: 200 (110 / 140); room_b: 240 (170 / 200) |" in text
    assert "knn (knn 90%, mlp 80%)" in text
    figure = results / "task1_paper_aux.png"
    assert figure.is_file() and figure.name in text
    assert "cut at 325 episodes (1.25 × the last episode" in text  # every region reached 80 %, the last at 260


def test_more_seeds_beside_earlier_ones_train_on_a_frame_budget():
    args = reproduce.parse_args(["--tasks", "2", "--profiles", "sparse", "--methods", "regional", "a3c",
                                 "--task2-seeds", "3", "--first-seed", "2", "--budget", "1700000"])
    specs = reproduce.matrix(args, "2")
    assert [(s.method, s.seed) for s in specs] == [("regional", 2), ("a3c", 2), ("regional", 3), ("a3c", 3)]
    argv = specs[0].train_args(reproduce.budget_of(args, "2"), 64)
    assert argv[argv.index("--max-frames") + 1] == "1700000" and "--time-budget" not in argv
    with pytest.raises(SystemExit):
        reproduce.parse_args(["--first-seed", "0"])


def test_a_variant_has_its_own_folders_and_regions():
    args = reproduce.parse_args(["--tasks", "2", "--profiles", "sparse", "--methods", "regional", "a3c",
                                 "--regions", "experiments/regions/task2-split-hall.yaml", "--variant", "split-hall"])
    regional, a3c = reproduce.matrix(args, "2")
    assert regional.path == Path("runs/reproduce/task2/sparse-split-hall/regional-s1")
    argv = regional.train_args("8m", 64, checkpoint_every=60)
    assert argv[argv.index("--regions") + 1] == "experiments/regions/task2-split-hall.yaml"
    assert argv[argv.index("--profile") + 1] == "sparse"  # the profile itself is unchanged
    assert argv[argv.index("--checkpoint-interval") + 1] == "60" and "--keep-checkpoints" in argv
    assert a3c.train_args("8m", 64)[a3c.train_args("8m", 64).index("--regions") + 1] == "none"
    with pytest.raises(SystemExit, match="--variant"):
        reproduce.matrix(reproduce.parse_args(["--regions", "some.yaml"]), "1")
    # The regions file is a valid regions file of Task 2: the hall in two, the route through both halves.
    task = load_regions_file("experiments/regions/task2-split-hall.yaml", load_task(2))
    assert [r.name for r in task.regions] == ["start_hall", "corridor", "goal_hall_entry", "goal_hall_far"]


def test_evaluations_merge_with_the_rows_of_earlier_runs(tmp_path):
    path = tmp_path / "task1.json"
    settings = {"trials": 100, "seed": 0}
    reproduce.merge_results(path, {"settings": settings, "references": {}, "runs": {"old": {"successes": 1}}})
    merged = reproduce.merge_results(path, {"settings": settings, "references": {}, "runs": {"new": {"successes": 2}}})
    assert set(merged["runs"]) == {"old", "new"} and json.loads(path.read_text()) == merged
    again = reproduce.merge_results(path, {"settings": settings, "references": {}, "runs": {"old": {"successes": 5}}})
    assert again["runs"]["old"] == {"successes": 5}  # a run evaluated again replaces its row, in its place
    assert list(again["runs"]) == ["old", "new"] and list(json.loads(path.read_text())["runs"]) == ["old", "new"]
    renamed = reproduce.merge_results(path, {"settings": settings, "references": {},
                                             "runs": {"regional": {"run": "runs/r1", "successes": 3}}})
    renamed = reproduce.merge_results(path, {"settings": settings, "references": {},
                                             "runs": {"runs/r1": {"run": "runs/r1", "successes": 4}}})
    assert "regional" not in renamed["runs"] and renamed["runs"]["runs/r1"]["successes"] == 4  # same run, new name
    alone = reproduce.merge_results(path, {"settings": settings, "references": {},
                                           "runs": {"regional": {"run": "runs/r2", "successes": 6}}})
    assert alone["runs"]["runs/r1"]["successes"] == 4 and alone["runs"]["runs/r2"]["successes"] == 6  # named by folder
    other = reproduce.merge_results(path, {"settings": {**settings, "trials": 20}, "references": {}, "runs": {}})
    assert other["runs"] == {}  # other settings: the earlier rows are not comparable, and go


def test_runs_with_one_label_are_drawn_as_their_mean_and_range():
    from distnav.train.plot import group_curve

    a = {"length": np.array([10.0, 20.0, 30.0, 40.0])}
    b = {"length": np.array([30.0, 40.0, 50.0])}
    episode, mean, low, high = group_curve([a, b], "length", smooth=1)
    assert list(episode) == [1, 2, 3] and list(mean) == [20.0, 30.0, 40.0]  # cut to the episodes both have
    assert list(low) == [10.0, 20.0, 30.0] and list(high) == [30.0, 40.0, 50.0]
    assert len(group_curve([a, b], "length", smooth=2, max_episode=2)[0]) == 2


def test_the_verdict_follows_the_numbers_and_their_spread():
    from experiments.report import beats, verdict

    assert beats([1.0, 1.0], [0.01, 0.0]) and not beats([1.0, 0.5], [0.6, 0.6]) and not beats([0.97], [0.9])
    assert verdict([1.0, 1.0], [0.01, 0.0]) == "beats A3C by 100 points"
    assert verdict([0.97, 1.0], [0.9, 0.93]) == "matches A3C (+7 points)"
    assert verdict([1.0, 1.0], [1.0]) == "matches A3C"
    assert verdict([1.0, 0.5], [0.6, 0.6]) == "is 15 points ahead of A3C, but the seeds overlap"
    assert verdict([0.1], [0.9], "the plain run") == "falls behind the plain run by 80 points"


def test_the_rebalancing_table_compares_a_variant_with_its_fixed_split():
    from experiments.report import rebalance_section

    def facts(minutes: dict, frames: dict, elapsed: float) -> dict:
        return {"episodes": dict.fromkeys(minutes, 1), "minutes_to": {r: [None, m] for r, m in minutes.items()},
                "head_frames": frames, "elapsed_s": elapsed}

    parts = {"f": ("shaped", "regional", "1"), "r": ("shaped-rebalance", "regional", "1"), "a": ("shaped", "a3c", "1")}
    runs = {n: {"successes": s, "trials": 100, "spl": spl} for n, s, spl in (("f", 90, 0.8), ("r", 100, 0.9), ("a", 5, 0.1))}
    text = "\n".join(rebalance_section(parts, {
        "f": facts({"hall": 20.0, "room": 4.0}, {"hall": 500, "room": 500}, 2700.0),
        "r": facts({"hall": 12.5, "room": None}, {"hall": 900, "room": 100}, 1800.0),
        "a": facts({}, {}, 2700.0)}, runs))
    assert "| hall | 20.0 | 12.5 | 50% | 90% |" in text and "| room | 4.0 | – | 50% | 10% |" in text
    assert "| every region | 20.0 | – | | |" in text
    assert "fixed split 90/100, SPL 0.800 after 45 min; rebalanced 100/100, SPL 0.900 after 30 min" in text
    assert rebalance_section({"f": parts["f"]}, {"f": facts({}, {}, 1.0)}, runs) == []  # no variant, no table


def test_the_regions_section_is_generated_from_the_measurement(tmp_path):
    from experiments.report import regions_section

    assert regions_section(tmp_path) == []
    (tmp_path / "regions.json").write_text(json.dumps({"3": {
        "threshold_m": 0.95, "found": {"room_1": {}, "corridor_1": {}}, "mean_iou": 0.874, "mean_iou_rooms": 0.998,
        "per_hand": {"office": {"iou": 0.99, "best": "room_1", "kind": "room"}},
        "within": {"corridor_1": {"fraction": 0.55, "in": "corridor_east"}}, "straddling": ["corridor_1"],
        "figure": "regions_task3.png"}}))
    text = "\n".join(regions_section(tmp_path))
    assert "| Task 3 | 2 | 0.95 m | 0.874 | 0.998 | office 0.99 (room_1) | corridor_1 (55% in corridor_east) |" in text


def test_the_scaling_report_fits_minutes_and_frames_to_80_percent(tmp_path):
    from experiments import scaling

    def point(minute: int, frames: int, rate: float) -> dict:
        return {"elapsed_s": 60.0 * minute, "frames": frames, "success_rate": rate}

    for k, (to_minute, frames) in {2: (2, 200_000), 4: (4, 800_000)}.items():
        folder = tmp_path / f"k{k}"
        folder.mkdir()
        run = f"runs/scaling/k{k}/task3/shaped/regional-s1"
        (folder / "task3.json").write_text(json.dumps({"runs": {"regional": {
            "run": run, "success_rate": 1.0, "spl": 0.9, "avg_length": 30.0}}}))
        points = [point(m, m * frames // to_minute, 0.0 if m < to_minute else 0.9) for m in range(1, 2 * k + 1)]
        (folder / "task3-curve.json").write_text(json.dumps({"runs": {run: {"points": points}}}))
    data = json.loads((tmp_path / "k2" / "task3.json").read_text())  # and an A3C run in another profile
    data["runs"]["a3c"] = {"run": "runs/scaling/k2/task3/sparse/a3c-s1", "success_rate": 0.0, "spl": 0.0,
                           "avg_length": None}
    (tmp_path / "k2" / "task3.json").write_text(json.dumps(data))
    text = scaling.write_report(tmp_path).read_text()
    assert "| 2 | shaped | regional | 4.0 | 400,000 | 100% | 0.900 | 2.0 | 200,000 | not recorded |" in text
    assert "| 4 | shaped | regional | 8.0 | 1,600,000 | 100% | 0.900 | 4.0 | 800,000 | not recorded |" in text
    assert "- shaped, regional: minutes b = 1.00, frames b = 2.00 (from k = 2, 4)" in text
    assert "- sparse, a3c: too few points" in text
    assert "- shaped, a3c" not in text and "- sparse, regional" not in text  # no line for a pair without runs
    assert (tmp_path / "scaling.png").is_file() and not (tmp_path / "k2" / "run_facts.json").exists()


def test_a_scaling_variant_trains_beside_the_series_with_its_own_options():
    from experiments import scaling

    args = scaling.parse_args(["--ks", "4", "--train-extra", "--rebalance 0.9", "--variant", "rebalance"])
    run = scaling.spec(4, "sparse", "regional", Path("runs/s"), args.variant, ("--rebalance", "0.9"))
    assert run.path == Path("runs/s/k4/task3/sparse-rebalance/regional-s1")
    command = run.train_args("1920s", 64)
    assert command[command.index("--profile") + 1] == "sparse"  # the profile itself is the series'
    assert command[-4:] == ["--route-regions", "4", "--rebalance", "0.9"]
    with pytest.raises(SystemExit):
        scaling.parse_args(["--train-extra", "--rebalance 0.9"])  # a variant's runs need their own folders


def test_a_comparison_says_when_its_runs_got_different_compute():
    from experiments.report import compute_note

    def fact(cpu: str, precision: str, frames: int) -> dict:
        return {"machines": [{"cpu": cpu}], "precision": precision, "frames": frames}

    regional, a3c = [{"run": "r"}], [{"run": "a"}]
    same = {"r": fact("Xeon", "bf16", 1_000_000), "a": fact("Xeon", "bf16", 1_050_000)}
    assert compute_note(regional, a3c, same) == ""
    assert compute_note(regional, a3c, {"r": same["r"]}) == ""  # the A3C run's facts are not known
    apart = {"r": {**fact("Xeon", "bf16", 14_000_000), "machines": None}, "a": fact("EPYC", "fp32", 10_500_000)}
    assert compute_note(regional, a3c, apart) == (
        " Compute: the regional runs trained on an unrecorded machine, bf16 and got 14,000,000 frames, the A3C runs on EPYC, fp32 and "
        "got 10,500,000 (0.75×) in their budget.")


def test_trajectories_of_a_later_evaluation_keep_the_earlier_figure(tmp_path):
    results, figure = tmp_path / "results", tmp_path / "new.png"
    results.mkdir()
    figure.write_bytes(b"png of the new runs")
    old, new = "runs/reproduce/task3/shaped/regional-s1", Path("runs/reproduce/task3/sparse/a3c-s1")
    (results / "task3_trajectories.png").write_bytes(b"png of the earlier runs")
    settings, path, kept = {"trials": 100}, results / "task3.json", []

    def evaluated(*runs: Path) -> None:  # as evaluate() merges an evaluation of ``runs`` and keeps its figure
        fresh = {"settings": settings, "runs": {str(run): {"run": str(run)} for run in runs}}
        merged = reproduce.merge_results(
            path, fresh, finish=lambda m: kept.append(reproduce.keep_trajectories(results, "3", list(runs), m, figure)))
        reproduce.drop_unnamed_trajectories(results, "3", merged)

    path.write_text(json.dumps({"settings": settings, "runs": {"regional": {"run": old}}}))
    evaluated(new)
    out = kept[-1]
    assert out.name == "task3_trajectories_sparse-a3c-s1.png" and out.read_bytes() == b"png of the new runs"
    assert (results / "task3_trajectories.png").read_bytes() == b"png of the earlier runs"
    saved = json.loads(path.read_text())["runs"]
    assert saved[str(new)]["trajectories"] == out.name and "trajectories" not in saved["regional"]
    # Every run evaluated together again: one figure under the task's name, the per-run one gone.
    evaluated(Path(old), new)
    out = kept[-1]
    assert out.name == "task3_trajectories.png" and out.read_bytes() == b"png of the new runs"
    assert sorted(p.name for p in results.glob("*.png")) == ["task3_trajectories.png"]
    assert set(json.loads(path.read_text())["runs"]) == {old, str(new)}


def test_saved_facts_get_their_regions_back_in_the_tasks_order():
    from experiments.report import in_region_order

    saved = {"episodes": {"corridor": 2, "goal_room": 3, "extra": 9, "start_room": 1}, "frames": 5,
             "to": {"corridor": [1, 2], "start_room": [3, 4]}}
    ordered = in_region_order(saved, ["start_room", "corridor", "goal_room"])
    assert list(ordered["episodes"]) == ["start_room", "corridor", "goal_room", "extra"]
    assert list(ordered["to"]) == ["start_room", "corridor"] and ordered["frames"] == 5


def test_the_scaling_report_says_at_which_k_the_claim_holds():
    from experiments.report import scaling

    def row(k, profile, method, success, to_80=None):
        return {"k": k, "profile": profile, "method": method, "success": success, "to_80": to_80,
                "frames_to_80": None if to_80 is None else int(to_80 * 60_000)}

    rows = [row(2, "sparse", "regional", 1.0, 13.0), row(2, "sparse", "a3c", 0.0),
            row(4, "sparse", "regional", 0.5), row(4, "sparse", "a3c", 0.45),
            row(2, "shaped", "regional", 1.0, 3.0), row(2, "shaped", "a3c", 1.0, 4.0),
            row(4, "sparse-rebalance", "regional", 1.0, 20.0)]  # a variant without A3C runs: no line
    fits = {pair: scaling.fit(mine) for pair, mine in scaling.series(rows).items()}
    lines = scaling.claim_lines(rows, fits)
    assert len(lines) == 2
    shaped, sparse = lines
    assert shaped.startswith("- **shaped**: at k = 2, 100 % against 100 %: the regional method matches A3C;")
    assert shaped.endswith("the claim holds at no k measured.")
    assert "at k = 2, 100 % against 0 %: the regional method beats A3C by 100 points;" in sparse
    assert "at k = 4, 50 % against 45 %: the regional method matches A3C (+5 points);" in sparse
    assert "the regional method reached 80 % at k = 2 and A3C reached 80 % at no k" in sparse
    assert sparse.endswith("the claim holds at k = 2 only.")


def test_a_scaling_fit_lists_each_k_once_and_needs_two_k():
    from experiments.report import scaling

    def row(k, seed, to_80):
        return {"k": k, "seed": seed, "profile": "sparse", "method": "regional", "success": 1.0,
                "to_80": to_80, "frames_to_80": int(to_80 * 60_000)}

    ks, b_min, b_frames = scaling.fit([row(2, 1, 10.0), row(2, 2, 12.0)])
    assert ks == [2] and b_min is None and b_frames is None  # two seeds of one k are not a fit
    ks, b_min, _ = scaling.fit([row(4, 1, 40.0), row(2, 1, 10.0), row(2, 2, 10.0), row(4, 2, 40.0)])
    assert ks == [2, 4] and abs(b_min - 2.0) < 1e-9  # 10 → 40 minutes when k doubles: b = 2


def test_the_evaluate_stage_keeps_runs_evaluated_with_this_checkpoint_and_selector(tmp_path, monkeypatch):
    root, results = tmp_path / "runs", tmp_path / "results"
    runs = [root / "task3" / "sparse" / name for name in ("regional-s1", "a3c-s1")]
    for folder in runs:
        folder.mkdir(parents=True)
        (folder / "checkpoint.pt").write_bytes(b"weights of " + folder.name.encode())
    (runs[0] / "selector.pt").write_bytes(b"selector")
    asked = []

    def fake_distnav(*args):  # writes what `distnav evaluate` would: a row per --run, and the figure
        named = [args[i + 1] for i, a in enumerate(args) if a == "--run"]
        asked.append((args[args.index("--starts") + 1], named))
        settings = reproduce.evaluation_settings(int(args[args.index("--trials") + 1]), 5, asked[-1][0])
        rows = {run: {"run": run, "successes": len(asked)} for run in named}
        Path(args[args.index("--json") + 1]).write_text(json.dumps({"settings": settings, "runs": rows}))
        if "--plot" in args:
            Path(args[args.index("--plot") + 1]).write_bytes(b"png")

    monkeypatch.setattr(reproduce, "distnav", fake_distnav)
    monkeypatch.setattr(reproduce, "trained_runs", lambda root_, task, groups=None: runs)
    evaluate = lambda: reproduce.evaluate("3", root, 100, results, ["task", "random"], 5)  # noqa: E731
    evaluate()
    assert asked == [("task", [str(r) for r in runs]), ("random", [str(r) for r in runs])]
    evaluate()  # nothing changed: nothing evaluated again
    assert len(asked) == 2
    (runs[0] / "selector.pt").write_bytes(b"a refitted selector")  # a new selector: that run again, alone
    evaluate()
    assert asked[2:] == [("task", [str(runs[0])]), ("random", [str(runs[0])])]
    saved = json.loads((results / "task3.json").read_text())["runs"]
    assert saved[str(runs[0])]["successes"] == 3 and saved[str(runs[1])]["successes"] == 1
    assert saved[str(runs[0])]["fingerprint"] == reproduce.fingerprint(runs[0])
    assert saved[str(runs[0])]["trajectories"] == "task3_trajectories_sparse-regional-s1.png"
    reproduce.evaluate("3", root, 50, results, ["task"], 5)  # other settings: every run
    assert asked[-1] == ("task", [str(r) for r in runs])


def test_a_run_whose_checkpoint_cannot_be_read_is_refused_not_trained_over(tmp_path):
    from distnav.errors import DistnavError

    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"\x00not a checkpoint")
    with pytest.raises(DistnavError, match=r"checkpoint.pt: not a readable checkpoint.*does not train over a run"):
        reproduce.trained_frames(run)
    assert reproduce.trained_frames(tmp_path / "nothing") is None  # no checkpoint at all: untrained
    assert (run / "checkpoint.pt").read_bytes() == b"\x00not a checkpoint"


def test_the_distributed_study_keeps_resumes_or_trains_with_the_engines_rule_under_torchrun(monkeypatch, tmp_path):
    from experiments import distributed
    from experiments.matrix import RunSpec

    commands, plain = [], []
    monkeypatch.setattr(distributed, "run_command", lambda command: commands.append(command))
    monkeypatch.setattr(distributed, "distnav", lambda *args: plain.append(args))
    done: dict[str, int | None] = {"frames": None}
    monkeypatch.setattr(reproduce, "trained_frames", lambda run: done["frames"])
    spec = RunSpec("1", "shaped", "regional", 1, tmp_path, variant="2ranks-sum")
    distributed.train(spec, 2, "sum", 800_000)  # new: trained on two ranks, its sync mode given
    torchrun = commands[-1][:commands[-1].index("distnav_cli") + 1]
    assert torchrun[1:] == ["-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2", "-m", "distnav_cli"]
    args = commands[-1][len(torchrun):]
    assert args[0] == "train" and args[args.index("--max-frames") + 1] == "800000" and "--force" in args
    assert args[args.index("--sync-mode") + 1] == "sum" and "--time-budget" not in args
    done["frames"] = 400_000  # stopped short: resumed on its ranks, only the budget given
    distributed.train(spec, 2, "sum", 800_000)
    assert commands[-1][len(torchrun):] == ["train", "--resume", str(spec.path), "--max-frames", "800000"]
    done["frames"] = 800_640  # trained: kept
    distributed.train(spec, 2, "sum", 800_000)
    assert len(commands) == 2 and not plain
    done["frames"] = None
    distributed.train(RunSpec("1", "shaped", "regional", 1, tmp_path, variant="1rank"), 1, "–", 800_000)
    assert len(commands) == 2 and plain[-1][0] == "train" and "--sync-mode" not in plain[-1]


def test_selected_only_evaluates_the_runs_of_the_profiles_and_variant_it_names(tmp_path):
    root = tmp_path / "runs"
    for group, name in [("sparse", "regional-s1"), ("sparse-gaussian", "regional-s1"), ("shaped-any", "regional-s1"),
                        ("sparse", "a3c-s2")]:
        (root / "task1" / group / name).mkdir(parents=True)
        (root / "task1" / group / name / "checkpoint.pt").write_bytes(b"weights")
    groups = lambda argv: reproduce.selected_groups(reproduce.parse_args(argv))  # noqa: E731
    assert groups(["--profiles", "sparse"]) is None  # without the flag: every trained run, as before
    assert len(reproduce.trained_runs(root, "1")) == 4
    chosen = reproduce.trained_runs(root, "1", groups(["--profiles", "sparse", "--selected-only"]))
    assert [(r.parent.name, r.name) for r in chosen] == [("sparse", "regional-s1"), ("sparse", "a3c-s2")]
    chosen = reproduce.trained_runs(root, "1", groups(["--profiles", "sparse", "--variant", "gaussian",
                                                       "--selected-only"]))
    assert [(r.parent.name, r.name) for r in chosen] == [("sparse-gaussian", "regional-s1")]


def test_ctrl_c_lets_the_command_finish_its_own_stop_instead_of_killing_it(monkeypatch):
    """Ctrl-C reaches the training too: the script waits for it to write its final checkpoint, then stops."""
    from experiments import commands

    seen = []

    class Child:
        def __init__(self, command):
            self.waits = 0

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def wait(self):
            self.waits += 1
            seen.append("wait")
            if self.waits == 1:
                raise KeyboardInterrupt  # the first wait is cut by the Ctrl-C
            return -2

        def kill(self):
            seen.append("kill")

    monkeypatch.setattr(commands.subprocess, "Popen", Child)
    with pytest.raises(KeyboardInterrupt):
        commands.distnav("train", "--task", "1")
    assert seen == ["wait", "wait"]  # waited for it to stop, never killed it

    class Failing(Child):
        def wait(self):
            return 2

    monkeypatch.setattr(commands.subprocess, "Popen", Failing)
    with pytest.raises(subprocess.CalledProcessError):
        commands.distnav("train", "--task", "1")
