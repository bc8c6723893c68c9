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
              Condition("gaussian", 2.0), Condition("robot", 0.5), Condition("robot", 1.0),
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
    for seed in VIEWS_SEEDS.get(task, ()):
        runs += [(RunSpec(task, "sparse", "regional", seed, ROOT, variant, options), VIEWS_CONDITIONS)
                 for variant, options in VIEWS_TRAINING.items()]
    return runs


def condition_json(results: Path, task: str, condition: Condition) -> Path:
    return Path(results) / f"task{task}-{condition.name}.json"


ANYGOAL_TASK = "1"
"""The any-goal part's task: Task 1's three regions, from any cell to any cell (the any-goal demo's run)."""
ANYGOAL_BUDGET = "1000000"
"""Its runs' frame budget: the any-goal demo's."""
ANYGOAL_EPISODES = 200
"""Its fixed evaluation episodes (`distnav episodes --count 200 --seed 0`), the same for every run and condition."""
ANYGOAL_CONDITIONS = (Condition("gaussian", 1.0), Condition("gaussian", 1.0, True), Condition("robot", 1.0),
                      Condition("robot", 1.0, True))
"""Each with dead reckoning alone and re-localised: the heads read the goal relative to the pose they believe."""


def anygoal_study() -> list[RunSpec]:
    """The any-goal runs: the regional method with ``--goals any`` (no decoder) and A3C's update (what any-goal runs
    learnt with when the study's were trained), on the lattice and under gaussian noise."""
    return [RunSpec(ANYGOAL_TASK, "shaped", "regional-noaux", 1, ROOT, "any", ("--goals", "any", "--algo", "a3c")),
            RunSpec(ANYGOAL_TASK, "shaped", "regional-noaux", 1, ROOT, f"any-{NOISE_VARIANT}",
                    ("--goals", "any", "--algo", "a3c", *NOISE_TRAINING))]


def anygoal_json(results: Path, condition: Condition) -> Path:
    return Path(results) / f"task{ANYGOAL_TASK}-any-{condition.name}.json"

