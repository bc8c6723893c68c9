"""The experiment matrix of `make reproduce` (task × profile × method × seed), and where its files go.

Shared by the reproduction script (which trains and evaluates the runs) and the report (which reads
them back): the method and profile names are distnav's own (distnav.train_config).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from distnav.config import NO_REGIONS
from distnav.train_config import METHODS, PROFILE_NAMES

PROFILE_ORDER = PROFILE_NAMES
"""The profiles in the order `make reproduce` trains them: distnav train's default first."""
RESULTS = Path("experiments/results")
__all__ = ["METHODS", "PROFILE_ORDER", "RESULTS", "RunSpec", "results_json", "run_parts", "trajectories_png"]


@dataclass(frozen=True)
class RunSpec:
    """One training run of the matrix: task × profile × method × seed."""

    task: str
    profile: str
    method: str
    seed: int
    root: Path
    variant: str = ""
    """A study's label (e.g. 'bf16-256'): the run folder is <profile>-<variant>, the report's profile column."""
    extra: tuple[str, ...] = ()
    """More `distnav train` options of this run (e.g. --precision bf16)."""
    regions: str = "task"
    """The regional methods' --regions: the task's own, or a regions YAML (the A3C baseline has none)."""

    @property
    def path(self) -> Path:
        group = f"{self.profile}-{self.variant}" if self.variant else self.profile
        return self.root / f"task{self.task}" / group / f"{self.method}-s{self.seed}"

    @property
    def base_seed(self) -> int:
        """The run's --seed: worker k seeds with base + k, so seeds 1, 1001, 2001… never share a stream."""
        return 1 + 1000 * (self.seed - 1)

    def train_args(self, budget: str, resolution: int, checkpoint_every: float | None = None) -> list[str]:
        """`distnav train`'s arguments; ``checkpoint_every`` seconds: keep a periodic checkpoint that often
        (RUN/checkpoints/, all of them), which the success-against-time figure evaluates."""
        args = ["train", "--task", self.task, "--regions", NO_REGIONS if self.method == "a3c" else self.regions,
                "--profile", self.profile, "--seed", str(self.base_seed), "--resolution", str(resolution),
                *budget_options(budget), "--out", str(self.path), "--no-tensorboard", "--progress-interval", "30"]
        if checkpoint_every:
            args += ["--checkpoint-interval", f"{checkpoint_every:g}", "--keep-checkpoints", "1000"]
        return args + (["--no-aux"] if self.method.endswith("-noaux") else []) + list(self.extra)


def budget_options(budget: str) -> list[str]:
    """A study's budget as `distnav train` options: a frame count (digits, e.g. 1000000) → ``--max-frames``, else a
    duration (8m, 1h30m) → ``--time-budget``."""
    return ["--max-frames", budget] if budget.isdigit() else ["--time-budget", budget]


def run_parts(run: str | Path) -> tuple[str, str, str]:
    """The inverse of :attr:`RunSpec.path`: ``…/task<N>/<profile>/<method>-s<seed>`` → (profile, method, seed)."""
    run = Path(run)
    method, _, seed = run.name.rpartition("-s")
    return run.parent.name, method, seed


def results_json(results: Path, task: str, starts: str = "task") -> Path:
    """RESULTS/task<N>.json (trials from the task's start), task<N>-random.json (random starts) or
    task<N>-curve.json (``starts="curve"``: every kept checkpoint from the task's start)."""
    return results / (f"task{task}.json" if starts == "task" else f"task{task}-{starts}.json")


def trajectories_png(results: Path, task: str, runs: list[Path] | None = None) -> Path:
    """RESULTS/task<N>_trajectories.png: an evaluation's trajectories from the task's start, a panel per run;
    with ``runs``, the figure of an evaluation of only these runs beside rows of earlier ones:
    task<N>_trajectories_<profile>-<method>-s<seed>[_…].png."""
    if not runs:
        return results / f"task{task}_trajectories.png"
    return results / f"task{task}_trajectories_{'_'.join(f'{Path(r).parent.name}-{Path(r).name}' for r in runs)}.png"
