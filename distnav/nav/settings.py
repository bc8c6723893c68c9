"""How runs are evaluated: one dataclass whose defaults `distnav evaluate` and `distnav curve` show, which
:func:`distnav.nav.evaluate.evaluate` and :func:`distnav.nav.curve.evaluate_checkpoints` run by, and whose
:meth:`~EvaluationSettings.recorded` dict the evaluation JSON stores as ``settings`` (and experiments/
compares before keeping a row). Light on purpose: the CLI reads it before any torch import."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from distnav.config import PAPER_ENV, EnvOptions
from distnav.errors import ConfigError, DistnavError
from distnav.nav import RESET, SMOOTH_K, STARTS, SWITCH_RULES
from distnav.train_config import AFTER_HIT

CURVE_TRIALS = 20
"""Trials per checkpoint in `distnav curve` (a curve has many points; Table II's 100 per run would take hours)."""


@dataclass(frozen=True)
class EvaluationSettings:
    """The settings of one evaluation (Table II): every trial of every row runs by them."""

    trials: int = 100
    """Trials per run and per reference row."""
    max_steps: int = PAPER_ENV.max_episode_steps
    """Actions before a trial fails."""
    seed: int = 0
    """Seed of the sampled actions and the random starts (the same seed and batch give the same trials)."""
    smooth_k: int = SMOOTH_K
    """The navigator acts with the majority of the selector's last k answers (1: the paper's per-frame choice)."""
    switch_rule: str = RESET
    """'reset': a region head's LSTM state restarts on entering its region; 'keep': it persists (SWITCH_RULES)."""
    batch: int = 100
    """Trials stepped in lockstep; at most ``trials`` are (:attr:`lockstep`)."""
    starts: str = "task"
    """Where trials start: 'task' (the task's start) or 'random' (seeded poses the goal is reachable from; STARTS)."""
    sample: bool = True
    """Actions drawn from the policy (True), or its most likely one each step (False: `--greedy`)."""
    temperature: float = 1.0
    """Sampled actions are drawn from softmax(logits / temperature): 1 the policy itself; below 1 sharper, toward
    its most likely action (which ``sample`` False takes)."""
    after_hit: str | None = None
    """What a head may choose after a forward that moved it nowhere: 'any', 'turn' (forward masked), or None: as
    the run was trained (:attr:`distnav.train_config.TrainConfig.after_hit`)."""
    episodes: str | None = None
    """An episodes file (`distnav episodes`): each row plays its episodes, their starts and goals, one trial each
    (``trials`` is then their number and ``starts`` unused)."""
    motion: str = PAPER_ENV.motion
    """How the robot moves in the trials: 'lattice' (as trained, the paper) or 'continuous' (distnav.world.motion)."""
    actuation_noise: str = PAPER_ENV.actuation_noise
    """With motion continuous: the commands' noise model ('none', 'gaussian', 'robot')."""
    noise_multiplier: float = PAPER_ENV.noise_multiplier
    """With motion continuous: scales the actuation and odometry noise."""
    views: str = PAPER_ENV.views
    """With motion continuous: what the camera sees, 'lattice' or 'dense' (distnav.world.views)."""
    relocalise: bool = False
    """With motion continuous: each navigator corrects its dead-reckoned pose from the run's embedding database
    (distnav_runtime.relocalise); the heads that read their goal relative to the robot read that pose."""

    def __post_init__(self) -> None:
        if self.starts not in STARTS:
            raise DistnavError(f"starts: {self.starts!r} is not one of {', '.join(map(repr, STARTS))}")
        if self.switch_rule not in SWITCH_RULES:
            raise DistnavError(f"switch rule {self.switch_rule!r} is not one of {', '.join(SWITCH_RULES)}")
        if self.trials < 1 or self.max_steps < 1 or self.batch < 1:
            raise DistnavError(f"trials, max-steps and batch must be at least 1 "
                               f"(got {self.trials}, {self.max_steps}, {self.batch})")
        if self.smooth_k < 1:
            raise DistnavError(f"smooth-k must be at least 1 (got {self.smooth_k})")
        if not (math.isfinite(self.temperature) and self.temperature > 0):
            raise ConfigError(f"--temperature: must be finite and positive, got {self.temperature}")
        if self.after_hit not in (None, *AFTER_HIT):
            raise ConfigError(f"--after-hit: {self.after_hit!r} is not one of {', '.join(map(repr, AFTER_HIT))}")
        EnvOptions(**self.motion_options()).validate()
        check_relocalise(self.motion, self.relocalise)

    def motion_options(self) -> dict:
        """The NavEnv keywords of the trials' motion (distnav.config.EnvOptions)."""
        options = {"motion": self.motion, "actuation_noise": self.actuation_noise,
                   "noise_multiplier": self.noise_multiplier}
        if self.views != PAPER_ENV.views:  # the lattice views: what every committed result recorded, by omission
            options["views"] = self.views
        return options

    def replace(self, **changes) -> EvaluationSettings:
        """These settings with ``changes`` (field names; an unknown one is a TypeError)."""
        return dataclasses.replace(self, **changes)

    @property
    def lockstep(self) -> int:
        """Trials actually stepped together: ``batch``, or ``trials`` when fewer."""
        return min(self.batch, self.trials)

    def recorded(self) -> dict:
        """The ``settings`` mapping of the evaluation JSON (`distnav evaluate --json`), exactly; keys in the order
        the committed results have them. ``sample``: actions sampled from the policy (False: its argmax)."""
        recorded = {"trials": self.trials, "max_steps": self.max_steps, "seed": self.seed, "batch": self.lockstep,
                    "smooth_k": self.smooth_k, "switch_rule": self.switch_rule, "sample": self.sample,
                    "starts": self.starts}
        if self.episodes is not None:
            recorded["episodes"] = str(self.episodes)
        if self.motion != PAPER_ENV.motion:  # a lattice evaluation records what the committed results record
            recorded.update(self.motion_options())
        if self.relocalise:
            recorded["relocalise"] = True
        if self.temperature != 1.0:  # the policy itself: what every committed result recorded, by omission
            recorded["temperature"] = self.temperature
        if self.after_hit is not None:
            recorded["after_hit"] = self.after_hit
        return recorded

    def curve_recorded(self) -> dict:
        """The ``settings`` mapping of `distnav curve --json` (its trials start at the task's start, with the
        default switch rule and batch, which it does not record)."""
        return {"trials": self.trials, "max_steps": self.max_steps, "seed": self.seed, "smooth_k": self.smooth_k,
                "starts": "task"}


def check_relocalise(motion: str, relocalise: bool) -> None:
    """Re-localisation corrects a pose that the odometry drifts: refuse it on the lattice, where odometry is exact."""
    if relocalise and motion != "continuous":
        raise ConfigError("--relocalise corrects a pose that odometry drifts: it needs --motion continuous "
                          "(on the lattice the odometry is exact)")


DEFAULTS = EvaluationSettings()
"""`distnav evaluate`'s defaults."""
CURVE_DEFAULTS = EvaluationSettings(trials=CURVE_TRIALS)
"""`distnav curve`'s defaults."""
