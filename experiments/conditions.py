"""The robustness study's spec (experiments/robustness.py runs it, experiments/report/robustness.py reports it):
the conditions it evaluates under, the runs it evaluates, and where each condition's results go."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from distnav.nav import SMOOTH_K
from distnav.nav.settings import EvaluationSettings
from experiments.matrix import RunSpec

ROOT = Path("runs/reproduce")
NOISE_VARIANT = "gaussian"
"""The reproduce variant of the runs trained under noise: the gaussian model at multiplier 1."""
NOISE_TRAINING = ("--motion", "continuous", "--actuation-noise", "gaussian")


@dataclass(frozen=True)
class Condition:
    """One evaluation condition: a noise model at a multiplier, under continuous motion (``relocalise``: the
    navigators correct their dead-reckoned pose from the run's database)."""

    model: str
    multiplier: float
    relocalise: bool = False
    views: str = "lattice"
    """What the camera sees (``--views``): the lattice pose's view, or the denser views' (distnav.world.views)."""

    @property
    def name(self) -> str:
        return (f"{self.model}-{self.multiplier:g}" + ("-relocalised" if self.relocalise else "")
                + ("" if self.views == "lattice" else f"-{self.views}"))

    def settings(self, trials: int, smooth_k: int = SMOOTH_K, episodes: str | None = None) -> EvaluationSettings:
        return EvaluationSettings(trials=trials, smooth_k=smooth_k, starts="task", motion="continuous",
                                  actuation_noise=self.model, noise_multiplier=self.multiplier,
                                  relocalise=self.relocalise, episodes=episodes, views=self.views)

    def options(self) -> list[str]:
        return (["--motion", "continuous", "--actuation-noise", self.model, "--noise-multiplier", f"{self.multiplier:g}"]
                + (["--relocalise"] if self.relocalise else [])
                + ([] if self.views == "lattice" else ["--views", self.views]))


CONDITIONS = (Condition("gaussian", 0.0), Condition("gaussian", 0.5), Condition("gaussian", 1.0),
              Condition("gaussian", 2.0), Condition("robot", 0.5), Condition("robot", 1.0), Condition("robot", 2.0),
              Condition("robot", 0.5, views="dense"))
"""Every condition the regional runs are evaluated under: multiplier 0 is continuous motion without noise (the
lattice's poses: its rows must equal the lattice evaluation's), 1 the model's own figures."""
BASELINE_CONDITIONS = (Condition("gaussian", 1.0),)
"""The A3C baselines' condition: the target's (a trial that fails takes all of its 1,000 steps: 200 of them were
11 minutes of a Task 2 evaluation here, so one condition only)."""
TARGET = Condition("gaussian", 1.0)
"""Where issue 43's target is read: trained with noise, evaluated at the gaussian model's multiplier 1."""
SEEDS = {"1": (2, 3), "2": (2, 3), "real": (2,)}
"""The seeds of each task's sparse rows trained on this machine (their lattice twins are REPORT.md's)."""
BUDGETS = {"1": "1600000", "2": "1700000", "real": "300000"}
"""Each task's frame budget: the lattice rows' own, so a noise run gets the frames its lattice twin had (``real``:
its lattice rows trained 2 minutes, unrecorded in frames: its budget is this study's own, and the report gives each
run's minutes)."""


ROBOT_VARIANT = "robot"
"""The reproduce variant of the runs trained under the robot model at multiplier 1 (the model the real environment's
rows are set beside Table III's robot under)."""
ROBOT_TRAINING = ("--motion", "continuous", "--actuation-noise", "robot")
ROBOT_SEEDS = {"real": (2,)}
"""The tasks and seeds trained under the robot model too, regional and A3C."""
ROBOT_BASELINE_CONDITIONS = (Condition("gaussian", 1.0), Condition("robot", 1.0))
"""The conditions of an A3C run trained under the robot model: the target's and the model's own."""


VIEWS_SEEDS = {"2": (2,)}
"""The views part: the tasks and seeds trained under the robot model (×0.5) twice, seeing the lattice's views and
the denser ones — whether seeing a heading's drift is what the robot model's failures lack (design notes)."""
VIEWS_TRAINING = {"robot-0.5": ("--motion", "continuous", "--actuation-noise", "robot", "--noise-multiplier", "0.5"),
                  "robot-0.5-dense": ("--motion", "continuous", "--actuation-noise", "robot", "--noise-multiplier",
                                      "0.5", "--views", "dense")}
"""Variant → its `distnav train` options."""
VIEWS_CONDITIONS = (Condition("robot", 0.5), Condition("robot", 0.5, views="dense"))


def study(task: str) -> list[tuple[RunSpec, tuple[Condition, ...]]]:
    """(run, its conditions) of a task: regional and A3C, trained on the lattice and trained under noise (a run not
    trained yet is skipped by the evaluation; the train stage trains the noise runs)."""
    runs: list[tuple[RunSpec, tuple[Condition, ...]]] = []
    for seed in SEEDS[task]:
        runs.append((RunSpec(task, "sparse", "regional", seed, ROOT), CONDITIONS))
        runs.append((RunSpec(task, "sparse", "a3c", seed, ROOT), BASELINE_CONDITIONS))
        runs.append((RunSpec(task, "sparse", "regional", seed, ROOT, NOISE_VARIANT, NOISE_TRAINING), CONDITIONS))
        runs.append((RunSpec(task, "sparse", "a3c", seed, ROOT, NOISE_VARIANT, NOISE_TRAINING), BASELINE_CONDITIONS))
    for seed in ROBOT_SEEDS.get(task, ()):
        runs.append((RunSpec(task, "sparse", "regional", seed, ROOT, ROBOT_VARIANT, ROBOT_TRAINING), CONDITIONS))
        runs.append((RunSpec(task, "sparse", "a3c", seed, ROOT, ROBOT_VARIANT, ROBOT_TRAINING),
                     ROBOT_BASELINE_CONDITIONS))
    for seed in VIEWS_SEEDS.get(task, ()):
        runs += [(RunSpec(task, "sparse", "regional", seed, ROOT, variant, options), VIEWS_CONDITIONS)
                 for variant, options in VIEWS_TRAINING.items()]
    return runs


TRAINED_UNDER = {NOISE_VARIANT: "gaussian × 1", ROBOT_VARIANT: "robot × 1", "robot-0.5": "robot × 0.5",
                 "robot-0.5-dense": "robot × 0.5, dense views"}
"""A trained variant → the noise it was trained under, as the report's "trained" column says it."""


def trained_under(profile: str) -> str:
    """The noise a run of reproduce profile ``profile`` (``sparse``, ``sparse-gaussian``, ``sparse-robot-0.5-dense``)
    was trained under: 'lattice' for none, else :data:`TRAINED_UNDER`'s words for its variant."""
    variant = profile.split("-", 1)[1] if "-" in profile else ""
    return TRAINED_UNDER.get(variant, variant) if variant else "lattice"


def condition_json(results: Path, task: str, condition: Condition) -> Path:
    return Path(results) / f"task{task}-{condition.name}.json"


NOISE_MODELS = ("gaussian", "robot")
MULTIPLIERS = (0.0, 0.5, 1.0, 2.0)
"""The noise multipliers the study evaluates each model at (0: continuous motion without noise, either model)."""
ANYGOAL_CONDITIONS = (
    *(Condition(model, TARGET.multiplier, relocalise) for model in NOISE_MODELS for relocalise in (False, True)),
    Condition(NOISE_MODELS[0], 0.0),
    *(Condition(model, x, relocalise) for x in MULTIPLIERS if x not in (0.0, TARGET.multiplier)
      for model in NOISE_MODELS for relocalise in (False, True)))
"""Each noise model at each of :data:`MULTIPLIERS`, with dead reckoning alone and re-localised (× 0: dead reckoning,
which is then exact): the heads read the goal relative to the pose they believe. × 1 first, the target's: a part
evaluated on a new machine fills its main columns before the others."""


@dataclass(frozen=True)
class AnyGoalRun:
    """One run of the any-goal part: its folder, the frames it trains, whether it trained under noise (gaussian × 1),
    and how it is trained: a reproduce RunSpec (``spec``), or the `python -m experiments.anygoal` arguments of an
    any-goal study run (``anygoal_args``, which name the same folder)."""

    path: Path
    budget: str
    noise: bool
    spec: RunSpec | None = None
    anygoal_args: tuple[str, ...] = ()


@dataclass(frozen=True)
class AnyGoalPart:
    """The any-goal part of one task: its runs over the task's fixed episodes (start and goal anywhere, drawn once
    by `distnav episodes --seed 0`), under each of :data:`ANYGOAL_CONDITIONS`."""

    task: str
    episodes: int
    episodes_path: Path
    runs: tuple[AnyGoalRun, ...]
    target: tuple[float, float] | None = None
    """Issue 43's any-goal target (success, SPL (m)) of a run trained under noise at gaussian × 1; None: none set."""

    def json(self, results: Path, condition: Condition) -> Path:
        return Path(results) / f"task{self.task}-any-{condition.name}.json"


def _spec_run(spec: RunSpec, budget: str, noise: bool) -> AnyGoalRun:
    return AnyGoalRun(spec.path, budget, noise, spec=spec)


def _anygoal_run(task: str, variant: str, budget: str, extra: str, noise: bool, seed: int = 1) -> AnyGoalRun:
    """An any-goal study run (experiments.anygoal's folder naming: regional, shaped, distance and bearing)."""
    return AnyGoalRun(Path("runs/anygoal") / f"task{task}" / "shaped" / f"regional-any-polar-{variant}-s{seed}", budget,
                      noise, anygoal_args=("--tasks", task, "--methods", "regional", "--budget", budget,
                                           "--variant", variant, "--seed", str(seed), "--train-extra", extra))


TASK3_ANYGOAL_TRAINING = "--no-aux --algo ppo --mirror-weight 0 --after-hit any"
"""The Task 3 any-goal part's training beyond the any-goal study's own: `distnav train --goals any`'s defaults of
when the part was trained, before the mirror loss and the turn after a hit (what its records' ``train_options``
name: ``--mirror-weight 0.0``, ``--after-hit any``)."""
ANYGOAL_DEFAULTS = "--no-aux --algo ppo"
"""An any-goal part's training beyond the any-goal study's own at today's `distnav train --goals any` defaults, on
every task (the any-goal report's ``-ppo-turn-1M`` and ``-ppo-turn-2p5M`` rows: the study's script trains ``--aux
--algo a3c`` unless told, so the two options only restore the defaults)."""


ANYGOAL_PARTS = (
    AnyGoalPart("1", 200, ROOT / "task1" / "episodes-200-s0.json.gz", (
        _spec_run(RunSpec("1", "shaped", "regional-noaux", 1, ROOT, "any", ("--goals", "any", "--algo", "a3c")),
                  "1000000", False),
        _spec_run(RunSpec("1", "shaped", "regional-noaux", 1, ROOT, f"any-{NOISE_VARIANT}",
                          ("--goals", "any", "--algo", "a3c", *NOISE_TRAINING)), "1000000", True),
        *(_anygoal_run("1", "ppo-turn-1M", "1000000", ANYGOAL_DEFAULTS, False, seed) for seed in (1, 2)))),
    AnyGoalPart("2", 200, Path("runs/anygoal/episodes/task2-200-s0.json.gz"),
                tuple(_anygoal_run("2", "ppo-turn-1M", "1000000", ANYGOAL_DEFAULTS, False, seed) for seed in (1, 2))),
    AnyGoalPart("3", 500, Path("runs/anygoal/episodes/task3-500-s0.json.gz"), (
        _anygoal_run("3", "ppo-2p5M", "2500000", TASK3_ANYGOAL_TRAINING, False),
        _anygoal_run("3", "ppo-turn-2p5M", "2500000", ANYGOAL_DEFAULTS, False, 3),
        *(_anygoal_run("3", "ppo-gauss-5M", "5000000", " ".join((TASK3_ANYGOAL_TRAINING, *NOISE_TRAINING)), True, seed)
          for seed in (1, 2)),
        *(_anygoal_run("3", "ppo-turn-gauss-5M", "5000000", " ".join((ANYGOAL_DEFAULTS, *NOISE_TRAINING)), True, seed)
          for seed in (3, 2))),
        target=(0.85, 0.6)),
)
"""Task 1: the regional method with ``--goals any`` (no decoder) and A3C's update (what any-goal runs learnt with
when the study's first runs were trained), 1,000,000 frames (the any-goal demo's), on the lattice and under gaussian
noise; and the any-goal study's two runs at today's defaults on the same frames (``-ppo-turn-1M-s1``, ``-s2``), on
the lattice. Task 2: that study's two runs at the defaults, on the lattice, over its 200 episodes.
Task 3: the any-goal study's run at `distnav train --goals any`'s defaults of before the mirror loss (2,500,000
frames, the any-goal report's ``-ppo-2p5M-s1`` row, ``--mirror-weight 0``), the run at today's defaults on the same
frames (``-ppo-turn-2p5M-s3``, the seed of the three this study's machine kept), the first's twins trained under
gaussian noise on twice its frames (issue 43's bound), seeds 1 and 2, and the second's twins so trained, seeds 3 and
2 (seed 3 first: it is the one trained), over the any-goal study's 500 episodes (experiments.anygoal draws the same
file)."""
