"""The trainer's one typed configuration: every hyperparameter, budget and run option, with its default.

:class:`TrainConfig` is what ``distnav train`` builds from its options (each option's default is
the field's default here), what is saved, fully resolved, in ``RUN/config.yaml``, and what
``distnav train --resume RUN`` reloads. The agent and camera fields belong to the task
(:class:`distnav.config.AgentConfig`) and are saved with it.
"""

from __future__ import annotations

import dataclasses
import math
import re
import typing
from dataclasses import dataclass, field

from distnav.config import (ACTUATION_NOISE, GOAL_FORMATS, GOAL_FRAMES, MOTIONS, NO_REGIONS, PAPER_ENV, VIEW_KINDS,
                            ActuationNoise, ViewKind,
                            LeaveRegion, ModelConfig, MotionKind, Precision, RegionTarget, StartMode, check_env_options,
                            key_path)
from distnav.errors import ConfigError
from distnav_runtime.rules import AFTER_HIT, TURN

A3C_HEAD = "all"
"""Name of the single model of the A3C baseline (``--regions none``), trained over the whole task."""
METHODS = ("regional", "regional-noaux", "a3c")
"""What a run trains (:attr:`TrainConfig.method`): the distributed method, the same without the auxiliary
decoder (the ablation of Fig. 11–12), and plain A3C over the whole task (the paper's baseline)."""
PROFILES: dict[str, dict] = {
    "shaped": {},
    "sparse": {"reward_shaping": PAPER_ENV.reward_shaping},
    "paper": {"reward_shaping": PAPER_ENV.reward_shaping, "leave_region": PAPER_ENV.leave_region, "lr": 1e-3,
              "entry_starts": PAPER_ENV.entry_starts, "model.head_last_action": False,
              "region_target": PAPER_ENV.region_target},
}
"""Named settings: field values that differ from the defaults (which are the 'shaped' setting);
``model.<name>`` keys set a :class:`ModelConfig` field.

'paper' is the paper's setting: Eq. 1's sparse reward (+10 at the target, −0.01 a step), region
episodes from random starts that end at the region's last cells and bootstrap from the critic when
they leave by another door, lr 1e-3 as in the A3C repositories, heads that see image and goal only.
How often it crossed each built-in task, per run and budget: experiments/results/REPORT.md.

'shaped' (the default) adds Habitat's geodesic-progress reward (0.1 per action of progress: the +10
goal reward stays the largest term), ends a region episode that leaves by a wrong door as a failure,
lowers the learning rate to 3e-4 (at 1e-3 heads collapsed in some seeds), starts a quarter of the
episodes where the route enters the region, feeds the last action's displacement to the heads (a
blocked forward reads as zeros), and ends a region episode one step past its exit, so the step
across the door is trained. docs/design-notes.md has the measurements behind each (2026-12-14, the shaped
profile; 2026-12-15, past-exit targets and the vote of 5).

'sparse' is 'shaped' without the progress reward: the paper's Eq. 1 reward (+10 / −0.01) with every
other fix kept — the setting in which to ask whether regions make a sparse-reward task learnable
(shaped tells even plain A3C the way to the goal at every step)."""


ProfileName = typing.Literal["shaped", "sparse", "paper"]
PROFILE_NAMES = typing.get_args(ProfileName)
assert PROFILE_NAMES == tuple(PROFILES)
"""The named settings, in order; the first is the default."""
DEFAULT_PROFILE = PROFILE_NAMES[0]
SyncMode = typing.Literal["sum", "average"]
SYNC_MODES = typing.get_args(SyncMode)
"""How the ranks' parameter changes combine at a synchronisation (distnav.train.distributed.ParameterSync); the first is the default."""
TrainGoals = typing.Literal["task", "any"]
TRAIN_GOALS = typing.get_args(TrainGoals)
"""What a run trains for (:attr:`TrainConfig.goals`): the task's route, or any goal; the first is the default."""
GOALS_DEFAULTS: dict[str, dict] = {"task": {}, "any": {"model.aux": False, "algo": "ppo", "after_hit": "turn"}}
"""Field values (as in PROFILES) a run's ``goals`` changes from the defaults, under the profile's and the user's.
An any-goal run trains without the auxiliary decoder: under any goal the decoder did not pay for the frames
it costs — without it (at the default inside share), Tasks 2 and 3 crossed more of their fixed episodes at the
same budget, every seed (experiments/results/anygoal/REPORT.md, the ``-noaux`` rows). ``--aux`` keeps it;
``--goals task`` runs keep the paper's decoder, bit for bit. It learns with PPO at Stable-Baselines3's settings
(GOALS_ALGO_DEFAULTS): at equal frames every such run of the any-goal study crossed as many episodes or more, with
a higher SPL, than the A3C runs of its task (Tasks 1 and 2 at 1,000,000 frames, Task 3 at 2,500,000); ``--algo a3c``
trains as any-goal runs did before. Its heads turn after a blocked forward (``after_hit`` 'turn', forward masked):
on Task 3 at 2,500,000 frames both seeds trained so crossed more of the fixed episodes, with a higher SPL, than the
runs without it, whose repeated pushes into what they had just hit were the largest share of their actions beyond
the shortest path (experiments/results/anygoal/REPORT.md, the ``-ppo-turn-2p5M`` rows; the dithering study's hits
after a hit); ``--after-hit any`` trains as before."""
GOALS_ALGO_DEFAULTS: dict[tuple[str, str], dict] = {
    ("any", "ppo"): {"n_steps": 128, "envs_per_worker": 8, "ppo_minibatches": 4, "ppo_clip": 0.1, "max_grad_norm": 0.5,
                     "mirror_weight": 1.0},
}
"""Field values a run's goals and algo together change, under the profile's and the user's: an any-goal PPO run's
rollouts (8 environments × 128 steps a worker), minibatches (4 of 2 sequences; 4 epochs, PPO's default here), clip
range and gradient norm are Stable-Baselines3's PPO settings for images (the RL Zoo's Atari ones), which that
peer's own runs on these tasks used (experiments/sb3_baseline.py). It adds the mirror-symmetry loss at weight 1
(:attr:`TrainConfig.mirror_weight`; where the heads read the goal in the robot's frame, :func:`mirror_applies`): on
Task 3 at 2,500,000 frames both seeds with it crossed more of the fixed episodes with a higher SPL, in actions and in
metres, than both seeds without it (experiments/results/anygoal/REPORT.md, the ``-mirror1`` rows), for a second replay
of every minibatch (``--mirror-weight 0`` trains as any-goal runs did before)."""
AfterHit = typing.Literal["any", "turn"]
assert typing.get_args(AfterHit) == AFTER_HIT
"""What a head may choose after a blocked forward (:attr:`TrainConfig.after_hit`, distnav_runtime.rules.AFTER_HIT);
the first, the paper's, is the default."""
Algo = typing.Literal["a3c", "ppo"]
ALGOS = typing.get_args(Algo)
"""How a worker learns from its rollouts (:attr:`TrainConfig.algo`); the first, the paper's, is the default of a route
run (``--goals task``), PPO an any-goal run's (GOALS_DEFAULTS)."""
ALGO_DEFAULTS: dict[str, dict] = {"a3c": {}, "ppo": {"gae_lambda": 0.95}}
"""Field values (as in PROFILES) a run's ``algo`` changes from the defaults, under the profile's and the user's: PPO's
usual GAE λ (Schulman et al. 2017); ``a3c`` changes nothing."""
BUDGETS = ("max_frames", "time_budget", "episodes")
"""The fields a resumed run may change."""


@dataclass
class TrainConfig:
    """Hyperparameters, budgets and run options of one training run (paper sections IV-A to IV-C)."""

    # ---- what to train
    task: str = "1"
    """Task: 1, 2, real, or the path of a task YAML."""
    regions: str = "task"
    """'task': the task's regions; 'auto': regions found from the geometry (`distnav scene regions`); 'none': the A3C baseline, one model over the whole task; or a regions YAML."""
    route_regions: int | None = None
    """Train for a shorter route in the same building: the task starts where its route enters its k-th region from the goal; the regional method trains those k regions, the A3C baseline plays in them (the scaling study; None: the whole task)."""
    workers_per_region: int = 1
    """Worker processes per region (the A3C baseline runs the same total: this × the task's regions)."""
    workers: int | None = None
    """Worker processes in all, instead of workers_per_region × the regions in play. Fewer than the regions: worker k serves regions k, k + W, k + 2W, …, one update each in turn (each region's episodes pause between its updates), so a building of many regions runs on as many processes as the machine has cores; more: the regions take them in turn. The A3C baseline runs this many too."""
    sync_interval: float = 10.0
    """Several machines (launched by torchrun): seconds between two synchronisations of the parameters over the ranks (distnav.train.distributed)."""
    sync_mode: SyncMode = SYNC_MODES[0]
    """Several machines: how the ranks' changes since the last synchronisation combine — 'sum' (every rank's updates applied, Hogwild across machines) or 'average' (local SGD: their mean; learned worse, docs/distributed.md)."""
    rebalance: float | None = None
    """Move compute to the regions still learning: a worker whose region's rolling success (last 100 episodes) reaches this rate spends its updates on the regions below it, coming home one update in rebalance_home_every (none: each worker stays in its region, the paper's fixed split)."""
    rebalance_home_every: int = 4
    """With rebalance: a worker whose region is learnt still trains it one update in this many, so the region's success stays measured and its head keeps up with the shared encoder."""
    envs_per_worker: int = 16
    """Environments each worker steps in lockstep (one batched forward per step; see the benchmark)."""
    # ---- A3C (and PPO)
    algo: Algo = ALGOS[0]
    """How a worker learns from a rollout: 'a3c' (the paper: one gradient step of the actor-critic loss) or 'ppo' (the rollout replayed for ppo_epochs epochs of ppo_minibatches minibatches of its environments, each a step of PPO's clipped surrogate, inside the same Hogwild workers and shared encoder; GAE λ 0.95 unless given; with --goals any at Stable-Baselines3's settings)."""
    ppo_epochs: int = 4
    """With algo ppo: passes over each rollout."""
    ppo_minibatches: int = 2
    """With algo ppo: minibatches each pass splits the rollout's environments into (whole sequences, for the LSTM); at most envs_per_worker."""
    ppo_clip: float = 0.2
    """With algo ppo: the clip range ε of the probability ratio, in (0, 1)."""
    ppo_advantages: typing.Literal["minibatch", "none"] = "minibatch"
    """With algo ppo: how the surrogate's advantages are scaled — 'minibatch' (mean 0, std 1 over each minibatch, as CleanRL and Stable-Baselines3 do) or 'none' (as GAE gives them, as A3C's loss takes them: a rollout without a reward is then not blown up to unit variance)."""
    mirror_weight: float = 0.0
    """With algo ppo and goals in the robot's frame: weight of a mirror-symmetry loss (Yu et al. 2018's), the KL between the policy on each replayed step mirrored (the image flipped left to right, the goal, pose and last displacement reflected) and the policy on the step itself with left and right swapped, so a head cannot prefer one way to turn (0: none; the mirrored sequence starts from the rollout's own LSTM state)."""
    mirror_epochs: int | None = None
    """With mirror_weight: the mirror-symmetry loss in only the first this many of PPO's epochs over each rollout (none: in every one). Each epoch that carries it replays its minibatches a second time, mirrored: at 4 epochs, 1 costs about a quarter of what all 4 do."""
    after_hit: AfterHit = "any"
    """What a head may do after a forward that moved it nowhere (it met an obstacle; the odometry reads zeros): 'any' (the paper: forward again too) or 'turn' (forward masked, its probability 0, in the rollouts, in the loss and in the navigator that runs the policy, as invalid-action masking does — with no sliding along walls the same forward would meet the obstacle again)."""
    n_steps: int = 20
    """Rollout length: steps per environment between two updates (one update = envs_per_worker × n_steps frames)."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 1.0
    """GAE λ (1.0: A3C's n-step returns; lower trades variance for bias)."""
    value_coef: float = 0.1
    """Weight of the critic's loss ½(R − V)² (low: the +10 goal reward makes value errors large)."""
    entropy_coef: float = 0.01
    """Weight of the entropy bonus."""
    entropy_final: float | None = None
    """With a frame budget (max_frames): the entropy bonus's weight falls linearly from entropy_coef at the first frame to this at the budget, so the policy sharpens as the run ends (none: constant, the paper's)."""
    aux_weight: float = 1.0
    """Weight of the auxiliary previous-frame reconstruction loss (per-pixel mean squared error)."""
    max_grad_norm: float = 40.0
    """Gradient clipping: the largest L2 norm of one worker's gradient."""
    optimizer: typing.Literal["adam", "rmsprop"] = "adam"
    """Shared optimizer, stepped lock-free by every worker."""
    lr: float = 3e-4
    """Learning rate (the paper's A3C: 1e-3)."""
    eps: float | None = None
    """Optimizer epsilon (None: 1e-8 for Adam, 0.1 for RMSprop)."""
    seed: int = 1
    """Base seed; worker k uses seed + k."""
    # ---- reward and episodes
    profile: ProfileName = DEFAULT_PROFILE
    """Named setting the run starts from (PROFILES): 'shaped' (learns in minutes), 'sparse' (shaped without the progress reward: Eq. 1's reward) or 'paper' (the paper's Eq. 1 reward and setting); options given override it."""
    reward_shaping: float = 0.1
    """Weight c of the progress reward c·(d(s) − d(s')) added to Eq. 1, d the geodesic distance in actions (0: the paper)."""
    turn_penalty: float = PAPER_ENV.turn_penalty
    """Charged for each turn on top of the step penalty (0: the paper). Under the progress reward a turn away and back nets zero, so a look around costs only its two step penalties; this makes turning on the spot cost more."""
    leave_region: LeaveRegion = "fail"
    """A region episode leaving its region other than by the exit: 'truncate' (bootstrap from the critic, the paper), 'fail' (ends it) or 'fail-timeout' (ends it, charged the step penalty of the steps left to the limit: never cheaper than timing out)."""
    region_target: RegionTarget = "past-exit"
    """Where a region episode succeeds: 'exit' (the region's last cells before the next region, the paper) or 'past-exit' (the next region's first cells, so the step across the door is trained too)."""
    entry_starts: float = 0.25
    """Probability that an episode starts where the route enters its region (the task's start, or one step past the previous region's exit) instead of a random pose (0: the paper)."""
    max_episode_steps: int = PAPER_ENV.max_episode_steps
    """Step limit of one episode (the paper's 1000 actions), after which it is truncated."""
    baseline_start: StartMode = "random"
    """Starts of the A3C baseline's whole-task episodes ('random', like the regions' random starts, or the task's start)."""
    goals: TrainGoals = TRAIN_GOALS[0]
    """'task': every head learns the task's route, the paper's single route; 'any': each region episode draws one of its region's targets — each of its doors, or a cell inside it — so that one run navigates from any room to any room over the region graph (the A3C baseline: random goals anywhere)."""
    inside_share: float = PAPER_ENV.inside_share
    """With goals 'any': the share of region episodes that reach a cell inside the region (the rest cross one of its doors)."""
    motion: MotionKind = MOTIONS[0]
    """How the robot moves: 'lattice' (the paper: exact cells and 90° turns) or 'continuous' (distnav.world.motion: each command perturbed by actuation_noise, a move stops at contact, and the heads read the goal from the noisy odometry, never the true pose)."""
    actuation_noise: ActuationNoise = ACTUATION_NOISE[0]
    """With motion continuous: 'none', 'gaussian' (RoboTHOR's σ: 2 % of a step, 0.5° a turn) or 'robot' (habitat-sim's LoCoBot figures, with their systematic drift)."""
    noise_multiplier: float = PAPER_ENV.noise_multiplier
    """With motion continuous: scales the actuation and odometry noise (0: noiseless)."""
    views: ViewKind = VIEW_KINDS[0]
    """With motion continuous: what the camera sees — 'lattice' (the view of the lattice pose the true pose reads as: up to 0.28 m and 45° off) or 'dense' (the nearest of finer positions and headings, rendered once into a cache of their own: at most 0.14 m and 11.25° off)."""
    backend: str = "auto"
    """OpenGL backend for the observation cache (auto, egl, osmesa)."""
    precision: Precision = "auto"
    """Numeric precision of the workers' forward and backward: 'bf16' autocast (fp32 weights, optimizer and losses), 'fp32', or 'auto' (bf16 where the CPU has bf16 matrix engines; saved resolved)."""
    # ---- budgets: training stops at the first one reached; none given means `episodes: 1200`
    max_frames: int | None = None
    """Total environment frames over all workers."""
    time_budget: str | None = None
    """Total training wall time, e.g. 30m, 2h, 1h30m, 90s."""
    episodes: int | None = None
    """Episodes per region (the paper: 1200); a region's workers stop when it has them."""
    # ---- the run directory
    out: str = ""
    """Run directory (empty: runs/<task name>/<profile>/<method>)."""
    checkpoint_interval: float = 300.0
    """Seconds of wall time between periodic checkpoints."""
    keep_checkpoints: int = 3
    """Periodic checkpoints kept in RUN/checkpoints/ besides RUN/checkpoint.pt (the latest)."""
    progress_interval: float = 10.0
    """Seconds between two progress lines."""
    # ---- handoffs: what a route needs of each head (distnav.train.handoffs)
    validate_every: int = 100_000
    """Frames between two handoff validations: every head played from where a route enters its region to each exit a route asks of it (any goal: each door to each other door and inside), handoff_episodes each; written to RUN/handoffs.csv, shown in the progress line, and the best-validated weights kept as RUN/best.pt, which build-db, evaluate, navigate and export use."""
    handoff_episodes: int = 16
    """Episodes of each handoff in a validation (0: no validation and no best.pt: the last checkpoint is used)."""
    stop_handoffs: float | None = None
    """End the run before its budget once every handoff's success reached this rate in stop_window validations in a row (none: train to the budget)."""
    stop_window: int = 2
    """With stop_handoffs: the validations in a row every handoff must pass."""
    tensorboard: bool = True
    """Write TensorBoard event files to RUN/tensorboard (when the tensorboard package is installed)."""
    model: ModelConfig = field(default_factory=ModelConfig)
    """Network sizes. Its ``resolution`` is derived, not an option: the task's agent.resolution, set by the trainer
    (distnav.train.trainer.model_for) and saved resolved in config.yaml."""

    def validate(self, where: str = "") -> None:
        """Refuse an option out of its range with one ConfigError naming it (``where`` prefixes the name). Every
        number must be finite: NaN and ±inf fail every rule below (``--lr nan`` is an input error)."""
        def refuse(name: str, rule: str) -> None:
            raise ConfigError(f"{key_path(where, name)}: must be {rule}, got {getattr(self, name)}")

        at_least_1 = ("workers_per_region", "envs_per_worker", "n_steps", "rebalance_home_every", "workers",
                      "max_frames", "episodes", "route_regions", "validate_every", "stop_window", "ppo_epochs",
                      "mirror_epochs", "ppo_minibatches")
        for name in at_least_1:
            if getattr(self, name) is not None and getattr(self, name) < 1:
                refuse(name, "at least 1")
        for name in ("seed", "keep_checkpoints", "handoff_episodes"):
            if getattr(self, name) < 0:
                refuse(name, "at least 0")
        for name in ("gamma", "gae_lambda"):
            if not 0.0 <= getattr(self, name) <= 1.0:  # NaN fails this too
                refuse(name, "in [0, 1]")
        for name in ("value_coef", "entropy_coef", "aux_weight", "mirror_weight"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                refuse(name, "finite and not negative")
        if self.entropy_final is not None:
            if not (math.isfinite(self.entropy_final) and self.entropy_final >= 0):
                refuse("entropy_final", "finite and not negative")
            if self.max_frames is None:
                raise ConfigError(f"{key_path(where, 'entropy_final')}: falls over a frame budget; give --max-frames")
        for name in ("lr", "max_grad_norm", "eps", "checkpoint_interval", "progress_interval", "sync_interval"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                refuse(name, "finite and positive")
        if self.rebalance is not None and not 0.0 < self.rebalance <= 1.0:
            refuse("rebalance", "a success rate in (0, 1]")
        if not 0.0 < self.ppo_clip < 1.0:  # NaN fails this too
            refuse("ppo_clip", "in (0, 1)")
        if self.mirror_weight and self.algo != "ppo":
            raise ConfigError(f"{key_path(where, 'mirror_weight')}: mirrors the steps PPO replays; give --algo ppo")
        if self.mirror_weight and not mirror_applies(self.goals, self.model):
            raise ConfigError(f"{key_path(where, 'mirror_weight')}: a goal in the building's frame has no mirror "
                              "image (the building is not symmetric); it needs the robot's goal frame")
        if self.mirror_epochs is not None and not self.mirror_weight:
            raise ConfigError(f"{key_path(where, 'mirror_epochs')}: says which epochs carry the mirror loss; give "
                              "--mirror-weight too")
        if self.mirror_epochs is not None and self.mirror_epochs > self.ppo_epochs:
            refuse("mirror_epochs", f"at most ppo_epochs ({self.ppo_epochs})")
        if self.algo == "ppo" and self.ppo_minibatches > self.envs_per_worker:
            refuse("ppo_minibatches", f"at most envs_per_worker ({self.envs_per_worker}): give --ppo-minibatches "
                                      f"{self.envs_per_worker} or fewer, or more environments")
        if self.stop_handoffs is not None and not 0.0 < self.stop_handoffs <= 1.0:
            refuse("stop_handoffs", "a success rate in (0, 1]")
        if self.stop_handoffs is not None and self.handoff_episodes == 0:
            raise ConfigError(f"{key_path(where, 'stop_handoffs')}: needs the handoff validation it reads "
                              "(handoff_episodes is 0); give --handoff-episodes 16, say")
        if self.rebalance is not None and self.regions == NO_REGIONS:
            raise ConfigError(f"{key_path(where, 'rebalance')}: the A3C baseline (regions: none) trains one model; "
                              "there is no region to move compute to")
        check_env_options(where, **self.env_options())
        if self.time_budget is not None:
            parse_duration(self.time_budget, f"{key_path(where, 'time_budget')}")
        self.model.validate(f"{key_path(where, 'model')}")

    # ---- derived values
    @property
    def mask_blocked(self) -> bool:
        """Whether the heads are masked from a forward right after one that moved nowhere (``after_hit`` 'turn')."""
        return self.after_hit == TURN

    @property
    def method(self) -> str:
        """One of :data:`METHODS`: 'a3c' (``regions: none``), 'regional', or 'regional-noaux' without the decoder."""
        if self.regions == NO_REGIONS:
            return "a3c"
        return "regional" if self.model.aux else "regional-noaux"

    @property
    def optimizer_eps(self) -> float:
        """eps, or the optimizer's usual value."""
        if self.eps is not None:
            return self.eps
        return 1e-8 if self.optimizer == "adam" else 0.1

    @property
    def time_budget_s(self) -> float | None:
        return None if self.time_budget is None else parse_duration(self.time_budget, "time_budget")

    def env_options(self) -> dict:
        """The NavEnv options this config sets (keyword arguments of NavEnv and of check_env_options): the
        workers' envs and the trainer's up-front check use the same. ``start`` only matters to the baseline's
        whole-task envs (a region env starts at random)."""
        return {"max_episode_steps": self.max_episode_steps, "start": self.baseline_start,
                "reward_shaping": self.reward_shaping, "turn_penalty": self.turn_penalty,
                "leave_region": self.leave_region,
                "entry_starts": self.entry_starts, "region_target": self.region_target,
                "goal": "task" if self.goals == "task" else "random", "inside_share": self.inside_share,
                "motion": self.motion, "actuation_noise": self.actuation_noise, "noise_multiplier": self.noise_multiplier,
                "views": self.views}

    def entropy_weight(self, frames: int) -> float:
        """The entropy bonus's weight after ``frames`` frames of the run: entropy_coef, or with entropy_final the
        straight line from entropy_coef (frame 0) to entropy_final (max_frames, and after)."""
        if self.entropy_final is None or not self.max_frames:
            return self.entropy_coef
        done = min(max(frames / self.max_frames, 0.0), 1.0)
        return self.entropy_coef + (self.entropy_final - self.entropy_coef) * done

    def with_default_budget(self) -> "TrainConfig":
        """This config, with the paper's 1200 episodes per region when no budget was given."""
        if self.max_frames is None and self.time_budget is None and self.episodes is None:
            return dataclasses.replace(self, episodes=1200)
        return self


def mirror_applies(goals: str, model: ModelConfig) -> bool:
    """Whether a run training for ``goals`` with ``model`` has a mirror image to learn from: its heads read the goal
    in the robot's frame (a building is not its own mirror image). Where not, the goals' default mirror weight
    (GOALS_ALGO_DEFAULTS) is 0 and a weight given is refused."""
    return goal_input(goals, model.goal_frame, model.goal_format)[0] == "robot"


def goal_input(goals: str, frame: str | None = None, form: str | None = None) -> tuple[str, str]:
    """The heads' goal frame and format of a run training for ``goals``, where not given (``frame``, ``form``
    None): the robot's frame for any goal, else the paper's global frame; polar in the robot's frame, else
    cartesian (distnav.train.trainer.model_for explains why)."""
    frame = frame or ("robot" if goals == "any" else GOAL_FRAMES[0])
    return frame, form or ("polar" if frame == "robot" else GOAL_FORMATS[0])


NOT_OPTIONS = frozenset({"task", "out", "precision", "eps", "seed", "backend", "tensorboard", "progress_interval",
                         "checkpoint_interval", "keep_checkpoints", "sync_interval", "max_frames", "time_budget",
                         "episodes", "profile", "goals", "model", "algo"})
"""TrainConfig fields :func:`train_options` does not list: what a run is (its task, seed, budgets, goals, profile:
said apart), where it is written, and what does not change what it learns (precision is said apart too)."""


def train_options(cfg: TrainConfig) -> list[str]:
    """What a run was trained with beyond the defaults of ``distnav train --profile P --goals G`` (its profile's and
    its goals' values), as the options that set it — ``["--rebalance 0.9", "--no-aux"]``; [] for a run at them.
    A model field without an option of its own reads ``model.<name>=<value>``; ``--algo`` is listed where it is not
    the goals' default (:func:`default_algo`), and brings its own defaults."""
    base = profile_config(cfg.profile, goals=cfg.goals, algo=cfg.algo)
    if not mirror_applies(cfg.goals, cfg.model):  # no mirror image: the default weight is 0 (profile_config)
        base = dataclasses.replace(base, mirror_weight=0.0)
    out = [] if cfg.algo == default_algo(cfg.goals) else [f"--algo {cfg.algo}"]
    for f in dataclasses.fields(TrainConfig):
        value = getattr(cfg, f.name)
        if f.name == "regions" and value == NO_REGIONS:  # the method (A3C), said apart
            continue
        if f.name not in NOT_OPTIONS and value != getattr(base, f.name):
            out.append(f"--{f.name.replace('_', '-')} {value}")
    frame, form = goal_input(cfg.goals, base.model.goal_frame, base.model.goal_format)
    model_defaults = {**dataclasses.asdict(base.model), "goal_frame": frame, "goal_format": form,
                      "resolution": cfg.model.resolution}
    frame, form = goal_input(cfg.goals, cfg.model.goal_frame, cfg.model.goal_format)  # unresolved: the defaults
    for name, value in {**dataclasses.asdict(cfg.model), "goal_frame": frame, "goal_format": form}.items():
        if value == model_defaults[name]:
            continue
        if isinstance(value, bool) and name in ("aux", "head_last_action"):
            out.append(f"--{'' if value else 'no-'}{name.replace('_', '-')}")
        elif name in ("goal_frame", "goal_format", "decoder_resolution"):
            out.append(f"--{name.replace('_', '-')} {value}")
        else:
            out.append(f"model.{name}={value}")
    return out


def setting(cfg: TrainConfig, key: str):
    """The value of a PROFILES key in ``cfg``: a TrainConfig field, or ``model.<name>``."""
    return getattr(cfg.model, key[len("model."):]) if key.startswith("model.") else getattr(cfg, key)


def profile_config(profile: str = DEFAULT_PROFILE, **given) -> TrainConfig:
    """A TrainConfig from a named profile and the values a user gave (TrainConfig fields, or ``model.<name>``
    keys): defaults, then those of the run's goals (GOALS_DEFAULTS), then the profile's values, then ``given`` —
    what the user gave always wins."""
    if profile not in PROFILES:
        raise ConfigError(f"profile: {profile!r} is not one of {', '.join(map(repr, PROFILES))}")
    goals = given.get("goals", TrainConfig.goals)
    if goals not in GOALS_DEFAULTS:
        raise ConfigError(f"goals: {goals!r} is not one of {', '.join(map(repr, GOALS_DEFAULTS))}")
    algo = given.get("algo", default_algo(goals))
    if algo not in ALGO_DEFAULTS:
        raise ConfigError(f"algo: {algo!r} is not one of {', '.join(map(repr, ALGO_DEFAULTS))}")
    values = {**GOALS_DEFAULTS[goals], **ALGO_DEFAULTS[algo], **GOALS_ALGO_DEFAULTS.get((goals, algo), {}),
              **PROFILES[profile], **given, "profile": profile}
    model = {k[len("model."):]: values.pop(k) for k in [k for k in values if k.startswith("model.")]}
    values["model"] = dataclasses.replace(values.get("model") or ModelConfig(), **model)
    unknown = set(values) - {f.name for f in dataclasses.fields(TrainConfig)}
    if unknown:
        raise ConfigError(f"unknown training option(s): {', '.join(sorted(unknown))}")
    if "mirror_weight" not in given and not mirror_applies(goals, values["model"]):
        values["mirror_weight"] = 0.0  # the goals' default needs a mirror image (a weight given is refused)
    return TrainConfig(**values)


def default_algo(goals: str) -> str:
    """The update a run training for ``goals`` learns with unless ``--algo`` says (GOALS_DEFAULTS)."""
    return GOALS_DEFAULTS.get(goals, {}).get("algo", TrainConfig.algo)


def goals_values(key: str) -> dict[str, typing.Any]:
    """The value an any-goal run's defaults give a key (GOALS_DEFAULTS, then those of its default algo), where they
    set it; {} where they do not — for the help text."""
    out = {}
    for goals, values in GOALS_DEFAULTS.items():
        values = {**values, **GOALS_ALGO_DEFAULTS.get((goals, default_algo(goals)), {})}
        if key in values:
            out[goals] = values[key]
    return out


def profile_values(key: str) -> dict[str, typing.Any]:
    """The value each profile gives a PROFILES key (a TrainConfig field, or ``model.<name>``), for the help text."""
    default = setting(TrainConfig(), key)
    return {name: values.get(key, default) for name, values in PROFILES.items()}


def check_resume_options(given: typing.Iterable[str]) -> None:
    """A resumed run continues as configured: refuse any option ``given`` but the budgets."""
    changed = sorted(set(given) - set(BUDGETS))
    if changed:
        flags = lambda names: ", ".join("--" + n.replace("_", "-") for n in names)  # noqa: E731
        raise ConfigError(f"--resume continues a run as configured; only the budgets ({flags(BUDGETS)}) can "
                          f"change, not {flags(changed)}")


_DURATION = re.compile(r"(\d+(?:\.\d+)?)\s*(h|m|s)")


def parse_duration(text: str | float | int, where: str = "time budget") -> float:
    """'30m', '2h', '1h30m', '90s', '1.5h' or a plain number of seconds → seconds (float > 0)."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        seconds = float(text)
    else:
        s = str(text).strip().lower().replace(" ", "")
        if re.fullmatch(r"\d+(?:\.\d+)?", s):
            seconds = float(s)
        elif s and _DURATION.sub("", s) == "" and re.fullmatch(r"(\d+(?:\.\d+)?(h|m|s))+", s):
            units = {"h": 3600.0, "m": 60.0, "s": 1.0}
            seconds = sum(float(v) * units[u] for v, u in _DURATION.findall(s))
        else:
            raise ConfigError(f"{where}: cannot read {text!r} as a duration (examples: 30m, 2h, 1h30m, 90s)")
    if seconds <= 0:
        raise ConfigError(f"{where}: must be positive, got {text!r}")
    return seconds


def format_duration(seconds: float) -> str:
    """Seconds → '1h02m', '12m05s', '42s'."""
    seconds = max(0, int(round(seconds)))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    if h:
        return f"{h}h{m:02d}m"
    if m:
        return f"{m}m{s:02d}s"
    return f"{s}s"
