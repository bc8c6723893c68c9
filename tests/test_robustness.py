"""The robustness study (experiments/robustness.py): its conditions reach `distnav evaluate` as its motion options,
an evaluated run is kept, and its report is generated from the condition files and says where the target is met."""

from __future__ import annotations

import json
from pathlib import Path

from experiments import conditions, robustness
from experiments.report.robustness import write_robustness_report


def row(run: str, successes: int, trials: int = 200, **extra) -> dict:
    return {"run": run, "successes": successes, "trials": trials, "success_rate": successes / trials, "spl": 0.8,
            "spl_metres": 0.9, "avg_collisions": 1.25, "frames": 1_700_800, "train_minutes": 24.4,
            "machine": {"cpu": "AMD EPYC", "cores": 2}, **extra}


def write(path: Path, settings: dict, *rows: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"settings": settings, "runs": {r["run"]: r for r in rows}}))


LATTICE = "runs/reproduce/task2/sparse/regional-s2"
NOISY = "runs/reproduce/task2/sparse-gaussian/regional-s2"
A3C = "runs/reproduce/task2/sparse/a3c-s2"


def test_a_condition_is_evaluated_under_its_motion_and_recorded_as_such():
    condition = conditions.Condition("robot", 0.5)
    assert condition.name == "robot-0.5"
    assert condition.options() == ["--motion", "continuous", "--actuation-noise", "robot", "--noise-multiplier", "0.5"]
    recorded = condition.settings(200).recorded()
    assert recorded["motion"] == "continuous" and recorded["actuation_noise"] == "robot"
    assert recorded["noise_multiplier"] == 0.5 and recorded["trials"] == 200
    specs = conditions.study("2")
    noisy = [spec for spec, _ in specs if spec.variant == conditions.NOISE_VARIANT and spec.method == "regional"]
    assert {str(spec.path) for spec in noisy} == {NOISY, NOISY.replace("-s2", "-s3")}
    assert all(spec.extra == conditions.NOISE_TRAINING for spec in noisy)
    assert all(kept == conditions.BASELINE_CONDITIONS for spec, kept in specs if spec.method == "a3c")


def test_evaluate_skips_what_is_evaluated_and_passes_the_motion(tmp_path, monkeypatch):
    calls = []
    frames = {LATTICE: 1_700_800, A3C: 1_700_800, NOISY: 1_700_800, NOISY.replace("-s2", "-s3"): 900_000}
    monkeypatch.setattr(robustness.reproduce, "trained_frames", lambda run: frames.get(str(run)))
    monkeypatch.setattr(robustness.reproduce, "build_db", lambda spec: calls.append(("db", str(spec.path))))
    monkeypatch.setattr(robustness.reproduce, "fingerprint", lambda run: "same")
    monkeypatch.setattr(robustness.reproduce, "distnav_merged", lambda out, *args, finish: calls.append((out, args)))
    done = conditions.CONDITIONS[0]  # evaluated already with these settings and this checkpoint: kept
    write(conditions.condition_json(tmp_path, "2", done), done.settings(200).recorded(),
          *(row(run, 200, fingerprint="same") for run in (LATTICE, NOISY)))
    robustness.evaluate("2", 200, tmp_path)
    assert [path for db, path in calls[:3]] == [LATTICE, A3C, NOISY]  # still training (s3): not evaluated
    calls[:3] = []
    assert [out.name for out, _ in calls] == [f"task2-{c.name}.json" for c in conditions.CONDITIONS[1:]]
    out, args = calls[1]  # gaussian × 1: the A3C baseline too
    assert args[args.index("--noise-multiplier") + 1] == "1" and args[args.index("--actuation-noise") + 1] == "gaussian"
    assert "--no-references" in args  # the report has no oracle or random rows: not evaluated
    assert [args[i + 1] for i, a in enumerate(args) if a == "--run"] == [LATTICE, A3C, NOISY]
    assert "s3" not in " ".join(str(a) for _, args in calls for a in args)
    calls.clear()
    robustness.evaluate("2", 200, tmp_path, only=("robot-1",))  # --conditions robot-1: that column alone
    assert [out.name for out, _ in calls[3:]] == ["task2-robot-1.json"]


def test_the_report_says_which_noise_trained_seed_meets_the_target(tmp_path):
    folder = tmp_path / "robustness"
    for condition in conditions.CONDITIONS:
        rows = [row(LATTICE, 180), row(NOISY, 196 if condition == conditions.TARGET else 150)]
        if condition in conditions.BASELINE_CONDITIONS:
            rows.append(row(A3C, 0, avg_collisions=None))
        write(conditions.condition_json(folder, "2", condition), condition.settings(200).recorded(), *rows)
    write(tmp_path / "task2.json", {}, row(LATTICE, 100, trials=100))
    text = write_robustness_report(folder).read_text()
    assert "| regional | lattice | 2 | 1,700,800 | 24.4 | 180/200 · 0.90 · 1.2 |" in text
    assert "| a3c | lattice | 2 | 1,700,800 | 24.4 | – | – | 0/200 · 0.90 · – |" in text
    assert ("regional trained under gaussian noise (seed 2, 1,700,800 frames, 1.0× the lattice rows' budget), at gaussian-1: "
            "196/200 = 98.0 %, SPL (m) 0.90: meets the target of ≥ 95 %") in text
    assert "regional seed 2 90.0 % against 100.0 %" in text  # multiplier 0 beside the lattice's Table II
    assert "Task 1" not in text  # no results: no section


def test_the_real_environment_is_set_beside_the_papers_real_robot(tmp_path):
    folder = tmp_path / "robustness"
    robot = conditions.Condition("robot", 1.0)
    write(conditions.condition_json(folder, "real", robot), robot.settings(200).recorded(),
          row("runs/reproduce/taskreal/sparse/regional-s2", 150, avg_length=31.5))
    text = write_robustness_report(folder).read_text()
    assert "## The real environment (the paper's Table III)" in text and "target" not in text  # set for Tasks 1, 2
    assert ("The paper's real robot (Table III, a P3-DX on 1 m steps and 90° turns): 76/100, 299.03 hits and 567.53 "
            "actions a success; simulated here under the robot model at × 1: regional (lattice, seed 2) 150/200, "
            "1.25 hits and 31.50 actions a success.") in text
    # The real environment is trained under the robot model too, regional and A3C, and the report says so.
    robot_runs = {str(spec.path): (spec.extra, kept) for spec, kept in conditions.study("real")
                  if spec.variant == conditions.ROBOT_VARIANT}
    regional, a3c = "runs/reproduce/taskreal/sparse-robot/regional-s2", "runs/reproduce/taskreal/sparse-robot/a3c-s2"
    assert robot_runs == {regional: (conditions.ROBOT_TRAINING, conditions.CONDITIONS),
                          a3c: (conditions.ROBOT_TRAINING, conditions.ROBOT_BASELINE_CONDITIONS)}
    assert conditions.study("2") and not any(spec.variant == conditions.ROBOT_VARIANT for spec, _ in conditions.study("2"))
    write(conditions.condition_json(folder, "real", robot), robot.settings(200).recorded(),
          row("runs/reproduce/taskreal/sparse/regional-s2", 150, avg_length=31.5), row(regional, 170, avg_length=40.0))
    text = write_robustness_report(folder).read_text()
    assert "| regional | robot × 1 | 2 | 1,700,800 | 24.4 |" in text
    assert "regional (robot × 1, seed 2) 170/200, 1.25 hits and 40.00 actions a success" in text
    assert conditions.trained_under("sparse-robot-0.5-dense") == "robot × 0.5, dense views"
    assert conditions.trained_under("sparse") == "lattice" and conditions.trained_under("sparse-gaussian") == "gaussian × 1"


ANY = "runs/reproduce/task1/shaped-any/regional-noaux-s1"
ANY_NOISY = "runs/reproduce/task1/shaped-any-gaussian/regional-noaux-s1"


def test_the_any_goal_part_runs_its_episodes_with_and_without_relocalisation(tmp_path, monkeypatch):
    calls = []
    episodes = tmp_path / "episodes.json.gz"
    task1 = conditions.ANYGOAL_PARTS[0]
    monkeypatch.setattr(robustness, "episodes_file", lambda part: episodes)
    monkeypatch.setattr(robustness.reproduce, "trained_frames", lambda run: {ANY: 1_000_320}.get(str(run)))
    monkeypatch.setattr(robustness.reproduce, "build_db", lambda spec: None)
    monkeypatch.setattr(robustness.reproduce, "fingerprint", lambda run: "same")
    monkeypatch.setattr(robustness.reproduce, "distnav_merged", lambda out, *args, finish: calls.append((out, args)))
    robustness.evaluate_anygoal(tmp_path)  # Task 3's runs are not trained here: only Task 1's is evaluated
    assert [out.name for out, _ in calls][:5] == ["task1-any-gaussian-1.json", "task1-any-gaussian-1-relocalised.json",
                                                  "task1-any-robot-1.json", "task1-any-robot-1-relocalised.json",
                                                  "task1-any-gaussian-0.json"]  # the target's multiplier first
    assert {out.name for out, _ in calls[5:]} == {f"task1-any-{model}-{x}{fix}.json" for model in ("gaussian", "robot")
                                                 for x in ("0.5", "2") for fix in ("", "-relocalised")}
    for out, args in calls:
        assert args[args.index("--episodes") + 1] == str(episodes) and ANY_NOISY not in args  # not trained yet
        assert ("--relocalise" in args) == out.name.endswith("relocalised.json")
    folder = tmp_path / "robustness"
    for condition in conditions.ANYGOAL_CONDITIONS:
        write(task1.json(folder, condition), {}, row(ANY, 150 + 30 * condition.relocalise), row(ANY_NOISY, 160))
    text = write_robustness_report(folder).read_text()
    assert "## Task 1, any goal: dead reckoning and re-localisation" in text
    by_hand = "150/200 · 0.90 · 1.2 → 180/200 · 0.90 · 1.2"  # dead reckoning → re-localised
    assert (f"| regional-noaux | lattice | 1 | 1,700,800 | 24.4 | robot | 150/200 · 0.90 · 1.2 | {by_hand} | {by_hand} | "
            f"{by_hand} |") in text  # × 0 is the gaussian model's condition (no noise), under either
    assert f"{ANY} at robot-1: 75.0 % by dead reckoning, 90.0 % re-localised" in text
    assert "## Task 3, any goal" not in text and "the target of" not in text.split("## Task 1, any goal")[1]


TASK3_LATTICE = "runs/anygoal/task3/shaped/regional-any-polar-ppo-2p5M-s1"
TASK3_DEFAULT = "runs/anygoal/task3/shaped/regional-any-polar-ppo-turn-2p5M-s3"
TASK3_NOISY = "runs/anygoal/task3/shaped/regional-any-polar-ppo-gauss-5M-s1"
TASK3_DEFAULT_NOISY = "runs/anygoal/task3/shaped/regional-any-polar-ppo-turn-gauss-5M-s3"
TASK3_NOISY_2 = "runs/anygoal/task3/shaped/regional-any-polar-ppo-gauss-5M-s2"
TASK3_DEFAULT_NOISY_2 = "runs/anygoal/task3/shaped/regional-any-polar-ppo-turn-gauss-5M-s2"


def trained_into(argv: list[str], folder: str):
    """The any-goal study's arguments ``argv``, parsed, once checked to train into ``folder``: the folder the part
    evaluates, at the options its records name."""
    args = robustness.anygoal.parse_args(argv)
    assert str(robustness.anygoal.run_dir(args.tasks[0], "shaped", "regional", args.seed, args.goal_frame,
                                          args.goal_format, args.variant)) == folder
    return args


def test_task3s_any_goal_part_trains_by_the_any_goal_study_and_reports_its_target(tmp_path, monkeypatch):
    task3 = next(part for part in conditions.ANYGOAL_PARTS if part.task == "3")
    assert task3.task == "3" and [str(run.path) for run in task3.runs] == [TASK3_LATTICE, TASK3_DEFAULT, TASK3_NOISY,
                                                                           TASK3_NOISY_2, TASK3_DEFAULT_NOISY,
                                                                           TASK3_DEFAULT_NOISY_2]
    trained = []
    monkeypatch.setattr(robustness.anygoal, "main", lambda argv: trained.append(argv))
    monkeypatch.setattr(robustness, "build_anygoal_db", lambda run: None)
    robustness.train_anygoal((task3,))
    assert len(trained) == 6
    for argv, folder in zip(trained, (TASK3_LATTICE, TASK3_DEFAULT, TASK3_NOISY, TASK3_NOISY_2, TASK3_DEFAULT_NOISY,
                                      TASK3_DEFAULT_NOISY_2), strict=True):
        args = trained_into(argv, folder)
        assert args.train_extra.startswith("--no-aux --algo ppo") and argv[-2:] == ["--stages", "train"]
        defaults = folder in (TASK3_DEFAULT, TASK3_DEFAULT_NOISY, TASK3_DEFAULT_NOISY_2)
        assert ("--mirror-weight 0 --after-hit any" in args.train_extra) == (not defaults)
        noisy = "--motion continuous --actuation-noise gaussian" in args.train_extra
        assert noisy == (folder != TASK3_LATTICE and folder != TASK3_DEFAULT)
        assert args.budget == ("5000000" if noisy else "2500000")
    folder = tmp_path / "robustness"
    for condition in conditions.ANYGOAL_CONDITIONS:
        write(task3.json(folder, condition), {},
              row(TASK3_LATTICE, 300, 500, frames=2_511_872), row(TASK3_DEFAULT, 310, 500, frames=2_511_872),
              row(TASK3_NOISY, 440, 500, frames=5_001_000), row(TASK3_NOISY_2, 420, 500, frames=5_011_456))
    text = write_robustness_report(folder).read_text()
    assert "## Task 3, any goal: dead reckoning and re-localisation" in text
    assert "| regional-any-polar-ppo-gauss-5M | gaussian × 1 | 1 | 5,001,000 |" in text
    assert "| regional-any-polar-ppo-turn-2p5M | lattice | 3 | 2,511,872 |" in text
    assert "| regional-any-polar-ppo-gauss-5M | gaussian × 1 | 2 | 5,011,456 |" in text
    assert f"{TASK3_NOISY_2} at gaussian-1: 84.0 %, SPL (m) 0.90, 2.0× its lattice twin's frames: misses" in text
    assert (f"{TASK3_NOISY} at gaussian-1: 88.0 %, SPL (m) 0.90, 2.0× its lattice twin's frames: meets the target "
            "of ≥ 85 % and SPL (m) ≥ 0.6") in text
    write(task3.json(folder, conditions.TARGET), {}, row(TASK3_LATTICE, 300, 500, frames=2_511_872),
          row(TASK3_NOISY, 400, 500, frames=5_001_000))
    text = write_robustness_report(folder).read_text()
    assert f"{TASK3_NOISY} at gaussian-1: 80.0 %, SPL (m) 0.90, 2.0× its lattice twin's frames: misses" in text
    assert f"{TASK3_NOISY} at gaussian-1-relocalised: 88.0 %, SPL (m) 0.90, 2.0× its lattice twin's frames: meets" in text


def test_tasks_1_and_2s_any_goal_parts_hold_the_any_goal_studys_runs_at_the_defaults(monkeypatch):
    parts = {part.task: part for part in conditions.ANYGOAL_PARTS}
    assert sorted(parts) == ["1", "2", "3"]
    trained = []
    monkeypatch.setattr(robustness.anygoal, "main", lambda argv: trained.append(argv))
    monkeypatch.setattr(robustness, "build_anygoal_db", lambda run: None)
    monkeypatch.setattr(robustness.reproduce, "train", lambda *args: None)  # Task 1's first two are reproduce runs
    robustness.train_anygoal((parts["1"], parts["2"]))
    folders = [f"runs/anygoal/task{task}/shaped/regional-any-polar-ppo-turn-1M-s{seed}" for task in "12" for seed in (1, 2)]
    assert [str(run.path) for run in parts["1"].runs][2:] + [str(run.path) for run in parts["2"].runs] == folders
    for argv, folder in zip(trained, folders, strict=True):
        args = trained_into(argv, folder)
        assert args.train_extra == "--no-aux --algo ppo" and args.budget == "1000000"
    assert parts["2"].episodes == 200 and parts["2"].target is None


def test_no_routes_and_anygoal_tasks_pick_the_any_goal_part_alone(monkeypatch):
    seen = []
    monkeypatch.setattr(robustness, "evaluate", lambda *args: seen.append(("route", args[0])))
    monkeypatch.setattr(robustness, "evaluate_anygoal", lambda results, parts: seen.append(("any", *[p.task for p in parts])))
    assert robustness.main(["--no-routes", "--anygoal-tasks", "3", "--stages", "evaluate"]) == 0
    assert seen == [("any", "3")]
    seen.clear()
    assert robustness.main(["--tasks", "2", "--no-anygoal", "--stages", "evaluate"]) == 0
    assert seen == [("route", "2")]
