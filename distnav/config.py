"""Typed, validated configuration for tasks: the scene, the agent, the regions, start and goal.

A task YAML (``distnav/tasks/task1.yaml``, or a user's own) is loaded into :class:`TaskConfig`. Every section is a
dataclass whose fields carry their defaults and a one-line doc; unknown keys are errors, with a
suggestion for the likely misspelling. :func:`from_dict` is the one strict loader every config
dataclass in distnav uses (the layout of the procedural generator, the trainer's config).
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import functools
import hashlib
import inspect
import json
import math
import textwrap
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence, Union

import yaml

from distnav.errors import ConfigError

TASKS_DIR = Path(__file__).resolve().parent / "tasks"
"""The built-in task YAMLs, shipped inside the package (so a wheel or non-editable install finds them)."""
BUILTIN_TASKS = {"1": "task1.yaml", "2": "task2.yaml", "3": "task3.yaml", "real": "real.yaml"}


# --------------------------------------------------------------------------------------------
# The strict loader
# --------------------------------------------------------------------------------------------
def key_path(where: str, key: str) -> str:
    """``where`` and ``key`` joined into the key path an error names: ``"FILE: agent"`` + ``"step"`` →
    ``"FILE: agent.step"``; ``"FILE: "`` + ``"regions"`` → ``"FILE: regions"``; ``""`` + ``"lr"`` → ``"lr"``."""
    sep = "." if where and not where.endswith(": ") else ""
    return f"{where}{sep}{key}"


def did_you_mean(name: str, choices: Sequence[str], known: str = "known") -> str:
    """`` (did you mean 'x'?)`` for the closest of ``choices``, or `` (known: a, b, c)`` when none is close."""
    close = difflib.get_close_matches(str(name), list(choices), n=1)
    return f" (did you mean '{close[0]}'?)" if close else f" ({known}: {', '.join(map(str, choices))})"


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """Check ``value`` against the annotation ``tp`` and convert it (ints to floats, lists to tuples)."""
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, where)
            except ConfigError as err:
                errors.append(str(err))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{where}: {value!r} is not a valid value")
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where)
    if tp is Any:
        return value
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)} ({value!r})")
            return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        inner = args[0] if args else Any
        items = [_coerce(v, inner, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        return dict(value)
    if origin is typing.Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            raise ConfigError(f"{where}: {value!r} is not one of {', '.join(map(repr, choices))}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    raise TypeError(f"unsupported annotation {tp!r} at {where}")


def from_dict(cls: type, data: Any, where: str = "") -> Any:
    """Build the dataclass ``cls`` from a mapping, strictly.

    Unknown keys, missing required keys and values of the wrong type raise :class:`ConfigError`
    naming the key path (``where`` is its prefix, usually ``"FILE: section"``). A dataclass may
    define ``validate(self, where)`` to check values across fields; it is called after building.
    """
    if data is None:
        data = {}
    if dataclasses.is_dataclass(data) and isinstance(data, cls):
        return data
    if not isinstance(data, dict):
        raise ConfigError(f"{where or cls.__name__}: expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if key not in fields:
            raise ConfigError(f"{key_path(where, str(key))}: unknown key{did_you_mean(key, list(fields), 'known keys')}")
    kwargs = {}
    for name, f in fields.items():
        path = key_path(where, name)
        if name in data:
            kwargs[name] = _coerce(data[name], hints[name], path)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{path}: missing required key")
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if validate is not None:
        validate(where)
    return obj


def to_dict(obj: Any) -> Any:
    """A dataclass tree as plain YAML/JSON-ready data (tuples become lists)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """The one-line doc written under each field of a dataclass (the CLI's help text comes from here)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    definition = tree.body[0]
    assert isinstance(definition, ast.ClassDef), cls
    body = definition.body
    docs = {}
    for node, nxt in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def stable_hash(*parts: Any) -> str:
    """A short sha256 of JSON-serialisable parts, stable across processes and runs."""
    text = json.dumps([to_dict(p) for p in parts], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_yaml(path: Path) -> Any:
    """Read a YAML file; a missing or unparsable file is a one-line :class:`ConfigError`."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError(f"{path}: invalid YAML{at}: {problem}") from None


# --------------------------------------------------------------------------------------------
# The task
# --------------------------------------------------------------------------------------------
@dataclass
class AgentConfig:
    """The robot and its camera (paper Table I)."""

    radius: float = 0.2
    """Radius of the agent's collision cylinder, metres."""
    height: float = 1.4
    """Height of the collision cylinder above the floor, metres."""
    step: float = 0.4
    """Forward step length, metres; also the spacing of the traversable lattice."""
    turn_deg: float = 90.0
    """Rotation of one turn action, degrees (90 or 45; 45 adds diagonal moves)."""
    camera_height: float = 1.2
    """Camera height above the floor, metres."""
    fov_deg: float = 60.0
    """Vertical (and, for the square image, horizontal) field of view, degrees."""
    resolution: int = 256
    """Image width and height, pixels (the CPU profile uses 64)."""

    def validate(self, where: str) -> None:
        for name in ("radius", "height", "step", "camera_height", "fov_deg"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{key_path(where, name)}: must be positive, got {getattr(self, name)}")
        if self.turn_deg not in (45.0, 90.0):
            raise ConfigError(f"{key_path(where, 'turn_deg')}: must be 90 or 45, got {self.turn_deg}")
        if not 8 <= self.resolution <= 2048:
            raise ConfigError(f"{key_path(where, 'resolution')}: must be between 8 and 2048, got {self.resolution}")
        if not 0 < self.camera_height < self.height + 1e-9:
            raise ConfigError(
                f"{key_path(where, 'camera_height')}: {self.camera_height} must lie within the agent's height {self.height}"
            )
        if not 1 <= self.fov_deg < 180:
            raise ConfigError(f"{key_path(where, 'fov_deg')}: must be between 1 and 180, got {self.fov_deg}")

    @property
    def num_headings(self) -> int:
        return int(round(360.0 / self.turn_deg))


@dataclass
class SceneConfig:
    """Where the geometry comes from: a procedural ``layout`` or a user's ``mesh`` file."""

    layout: dict | None = None
    """Procedural building (see distnav.world.layout.LayoutConfig)."""
    mesh: str | None = None
    """Path to a .obj (with .mtl and textures), .ply or .glb mesh; relative to the task file."""
    up_axis: typing.Literal["z", "y"] = "z"
    """Which axis of the mesh file points up (S3DIS: z; glTF: y)."""
    scale: float = 1.0
    """Multiplier from mesh units to metres."""
    floor_height: float | None = None
    """Floor height in metres after scaling and up-axis conversion; detected when omitted."""

    def validate(self, where: str) -> None:
        if (self.layout is None) == (self.mesh is None):
            raise ConfigError(f"{where}: give exactly one of 'layout' or 'mesh'")
        if self.scale <= 0:
            raise ConfigError(f"{where}.scale: must be positive, got {self.scale}")


@dataclass
class RegionConfig:
    """One local region (room, corridor, hall): an axis-aligned box or a polygon, global frame."""

    name: str
    box: tuple[float, float, float, float] | None = None
    """[xmin, ymin, xmax, ymax] in metres."""
    polygon: list[tuple[float, float]] | None = None
    """[[x, y], ...] in metres, at least three corners."""

    def validate(self, where: str) -> None:
        if (self.box is None) == (self.polygon is None):
            raise ConfigError(f"{where}: region '{self.name}' needs exactly one of 'box' or 'polygon'")
        if self.box is not None and not (self.box[0] < self.box[2] and self.box[1] < self.box[3]):
            raise ConfigError(f"{where}.box: expected [xmin, ymin, xmax, ymax] with min < max, got {list(self.box)}")
        if self.polygon is not None and len(self.polygon) < 3:
            raise ConfigError(f"{where}.polygon: needs at least three corners")

    @property
    def corners(self) -> list[tuple[float, float]]:
        """The region's outline as a list of (x, y) corners."""
        if self.box is not None:
            x0, y0, x1, y1 = self.box
            return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        assert self.polygon is not None, "a region has a box or a polygon (validate checks)"
        return list(self.polygon)


@dataclass
class TaskConfig:
    """A navigation task: scene, agent, regions, start and goal. Loaded from a task YAML."""

    scene: SceneConfig
    regions: list[RegionConfig]
    """The local regions; ``regions: auto`` in a task YAML finds them from the geometry (distnav.world.segment)."""
    start: tuple[float, float, float]
    """[x, y, theta_deg]: start pose, metres and degrees (counterclockwise from +x)."""
    goal: tuple[float, float, float]
    """[x, y, theta_deg]: goal pose, metres and degrees."""
    agent: AgentConfig = field(default_factory=AgentConfig)
    name: str = ""
    """Short name used in file names (defaults to the YAML file's stem)."""
    goal_heading: bool = False
    """When true, the goal is reached only at the goal heading; otherwise at the goal cell."""
    route_regions: int | None = None
    """A shorter task in the same building: start where the shortest route from ``start`` enters its k-th region
    from the goal, and play in the route's last k regions only (None: the whole task; the scaling study of issue #12)."""
    source: str = field(default="", metadata={"internal": True})
    """Path of the YAML file this task was read from (filled in by the loader)."""
    auto_regions: bool = field(default=False, metadata={"internal": True})
    """The regions are still to be found from the geometry (``regions: auto``; the world resolves them)."""

    def validate(self, where: str) -> None:
        if self.route_regions is not None and self.route_regions < 1:
            raise ConfigError(f"{where}route_regions: must be at least 1, got {self.route_regions}")
        if self.auto_regions:
            return
        if not self.regions:
            raise ConfigError(f"{where}regions: at least one region is needed")
        names = [r.name for r in self.regions]
        for name in names:
            if names.count(name) > 1:
                raise ConfigError(f"{where}regions: the name '{name}' is used twice")
            if name == NO_REGIONS or not name.replace("_", "").replace("-", "").isalnum():
                raise ConfigError(
                    f"{where}regions: '{name}' is not a usable region name (letters, digits, '_' and '-')"
                )

    @property
    def base_dir(self) -> Path:
        """The folder relative paths in the task (the mesh) are resolved against."""
        return Path(self.source).parent if self.source else Path.cwd()

    def mesh_path(self) -> Path | None:
        if self.scene.mesh is None:
            return None
        path = Path(self.scene.mesh).expanduser()
        return path if path.is_absolute() else (self.base_dir / path)

    def region(self, name: str) -> RegionConfig:
        for r in self.regions:
            if r.name == name:
                return r
        raise ConfigError(f"{self.source or self.name}: no region named '{name}' (regions: {self.region_names})")

    @property
    def region_names(self) -> list[str]:
        return [r.name for r in self.regions]


# --------------------------------------------------------------------------------------------
# The environment's options (distnav.env.NavEnv; TrainConfig sets them for its workers)
# --------------------------------------------------------------------------------------------
# Each set of choices is a Literal type (what a field is annotated with, and the CLI's click.Choice) and its tuple.
LeaveRegion = typing.Literal["truncate", "fail", "fail-timeout"]
LEAVE_REGION = typing.get_args(LeaveRegion)
"""A region episode leaving its region other than by the exit: bootstrap from the critic, or fail."""
GOAL_FRAMES = ("global", "robot")
"""The frames a head's goal input can be in (:attr:`ModelConfig.goal_frame`); the first is the paper's."""
GOAL_FORMATS = ("cartesian", "polar")
"""How a head's goal position enters it (:attr:`ModelConfig.goal_format`); the first is the paper's."""
RegionTarget = typing.Literal["exit", "past-exit"]
REGION_TARGET = typing.get_args(RegionTarget)
"""Where a region episode succeeds: the region's exit cells, or one forward move past them."""
Precision = typing.Literal["auto", "fp32", "bf16"]
PRECISIONS = typing.get_args(Precision)
"""Numeric precisions of training and inference (distnav.precision)."""
StartMode = typing.Literal["task", "random"]
START_MODES = typing.get_args(StartMode)
"""Where a whole-task episode starts: the task's start pose, or a random pose that can reach the goal."""
GOAL_MODES = ("task", "random")
"""Which target an episode has: the task's (its goal; a region env: its exit on the task's route), or one drawn
at every reset — a random cell for the whole task, one of its doors or a cell inside it for a region env."""
MotionKind = typing.Literal["lattice", "continuous"]
MOTIONS = typing.get_args(MotionKind)
"""How the robot moves (distnav.world.motion): the lattice's exact cells and headings (the paper), or a continuous
pose moved by noisy commands; the first is the default."""
ActuationNoise = typing.Literal["none", "gaussian", "robot"]
ACTUATION_NOISE = typing.get_args(ActuationNoise)
"""The noise models of continuous motion (distnav.world.motion.NOISE_MODELS); the first is the default."""
ViewKind = typing.Literal["lattice", "dense"]
VIEW_KINDS = typing.get_args(ViewKind)
"""What a continuous pose sees (distnav.world.views): the view of the lattice pose it reads as (the first, the
default), or the nearest of the denser view cache's finer positions and headings."""


@dataclass(frozen=True)
class EnvOptions:
    """The episode options of :class:`distnav.env.NavEnv`, with the paper's values as defaults.

    The one place these values are typed: NavEnv's keywords default to them, the trainer's profiles take
    the paper's from here (distnav.train_config.PROFILES), and :meth:`validate` is the one check."""

    max_episode_steps: int = 1000
    """Step limit of one episode (the paper's 1000 actions), after which it is truncated."""
    start: str = "task"
    """Whole-task episodes: start at the task's start or at a random pose (START_MODES); a region env starts at random."""
    reward_shaping: float = 0.0
    """Weight c of the progress reward c·(d(s) − d(s')) added to Eq. 1, d the geodesic distance in actions (0: the paper)."""
    turn_penalty: float = 0.0
    """Charged for each turn on top of the step penalty (0: the paper). Under the progress reward a turn away and
    back nets zero, so a look around costs only its step penalties; this makes it cost more."""
    leave_region: str = "truncate"
    """A region episode leaving its region other than by its target: 'truncate' (the paper), 'fail' (ends it) or
    'fail-timeout' (ends it, charging the step penalty of the steps left to the limit, as timing out would) (LEAVE_REGION)."""
    entry_starts: float = 0.0
    """Probability that a region episode starts where a route enters its region instead of at random (0: the paper)."""
    region_target: str = "exit"
    """Where a region episode leaving by a door succeeds: its last cells ('exit', the paper) or the far side ('past-exit')."""
    goal: str = "task"
    """The task's goal, or a goal drawn at every reset (GOAL_MODES)."""
    inside_share: float = 0.5
    """``goal="random"`` region envs: the share of episodes whose target is a cell inside the region (the rest
    cross one of its doors, alike likely). Half by default: reaching a cell from a view is the harder job (the
    doors are a few fixed targets), and every any-goal route ends with it in the goal's region."""
    motion: str = "lattice"
    """How the robot moves (MOTIONS): 'lattice' (exact cells and headings, the paper) or 'continuous'
    (distnav.world.motion: noisy commands, contact without sliding, the goal read from odometry)."""
    actuation_noise: str = "none"
    """With continuous motion, the noise of each command (ACTUATION_NOISE: 'none', 'gaussian', 'robot')."""
    noise_multiplier: float = 1.0
    """Scales the actuation and odometry noise (habitat-sim's noise_multiplier; 0: noiseless)."""
    views: str = "lattice"
    """With continuous motion, what the camera sees (VIEW_KINDS): 'lattice' (the view of the lattice pose the true
    pose reads as: up to 0.28 m and 45° off at 0.4 m and 90°) or 'dense' (the nearest of finer positions and
    headings, distnav.world.views: at most 0.14 m and 11.25° off)."""

    def validate(self, where: str = "") -> "EnvOptions":
        """Refuse invalid values with one :class:`ConfigError` naming the option (``where`` prefixes it); → self."""
        choices = {"leave_region": (self.leave_region, LEAVE_REGION), "region_target": (self.region_target, REGION_TARGET),
                   "start": (self.start, START_MODES), "goal": (self.goal, GOAL_MODES)}
        for name, (value, allowed) in choices.items():
            if value not in allowed:
                raise ConfigError(f"{key_path(where, name)}: {value!r} is not one of {', '.join(map(repr, allowed))}")
        for name in ("reward_shaping", "turn_penalty"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ConfigError(f"{key_path(where, name)}: must be finite and not negative, got {getattr(self, name)}")
        for name in ("entry_starts", "inside_share"):
            if not 0.0 <= getattr(self, name) <= 1.0:  # NaN fails this too
                raise ConfigError(f"{key_path(where, name)}: must lie in [0, 1], got {getattr(self, name)}")
        if self.max_episode_steps < 1:
            raise ConfigError(f"{key_path(where, 'max_episode_steps')}: must be at least 1, got {self.max_episode_steps}")
        for name, (value, allowed) in {"motion": (self.motion, MOTIONS),
                                       "actuation_noise": (self.actuation_noise, ACTUATION_NOISE),
                                       "views": (self.views, VIEW_KINDS)}.items():
            if value not in allowed:
                raise ConfigError(f"{key_path(where, name)}: {value!r} is not one of {', '.join(map(repr, allowed))}")
        k = self.noise_multiplier
        if isinstance(k, bool) or not isinstance(k, (int, float)) or not (math.isfinite(k) and k >= 0):
            raise ConfigError(f"{key_path(where, 'noise_multiplier')}: must be a finite number of at least 0, got {k!r}")
        if self.motion == "lattice" and self.actuation_noise != "none":
            raise ConfigError(f"{key_path(where, 'actuation_noise')}: {self.actuation_noise!r} needs motion 'continuous' "
                              "(the lattice moves exactly)")
        if self.motion == "lattice" and self.views != "lattice":
            raise ConfigError(f"{key_path(where, 'views')}: {self.views!r} needs motion 'continuous' "
                              "(a lattice pose has its own view)")
        return self


PAPER_ENV = EnvOptions()
"""The paper's episode setting (the defaults)."""


def check_env_options(where: str = "", **values: Any) -> None:
    """Refuse invalid NavEnv options (keywords of :class:`EnvOptions`) with one ConfigError naming the option."""
    EnvOptions(**values).validate(where)


# --------------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------------
@dataclass
class ModelConfig:
    """Sizes of the local region model. Saved with every checkpoint, so a checkpoint rebuilds its model."""

    resolution: int = 64
    """Input image width and height, pixels (filled in from the task's agent by the trainer)."""
    embedding_dim: int = 256
    """Size of the shared image embedding (paper: 256)."""
    hidden_dim: int = 256
    """Width of the head's fully connected layer and of its LSTM."""
    encoder_channels: tuple[int, ...] = (32, 32, 64, 64, 64, 64)
    """Output channels of the encoder's convolutions, first to last (unused tail entries are ignored)."""
    decoder_resolution: int = 32
    """Size the previous frame is reconstructed at (capped at the input resolution; a power of two)."""
    aux: bool = True
    """Build the auxiliary decoder (False: the no-auxiliary ablation of Fig. 11–12)."""
    goal_scale: float = 10.0
    """Metres that map to 1 when the goal's x and y enter the head."""
    head_last_action: bool = True
    """Feed the last action's displacement (x_r, y_r, θ_r; zeros after a blocked forward) to each head too (the paper: no)."""
    goal_frame: str | None = None
    """The frame the head's goal input is in (GOAL_FRAMES): 'global' (the paper: the target's (x, y, θ) in the
    building's frame) or 'robot' (the target relative to the robot's pose — PointNav's GPS+compass goal —
    the pose dead-reckoned from the start pose and the odometry by the navigator). None: the trainer's
    default, 'robot' for a ``--goals any`` run and 'global' otherwise (:func:`distnav.train.trainer.model_for`)."""
    goal_format: str | None = None
    """How the goal's position enters the head (GOAL_FORMATS): 'cartesian' (x/s, y/s, the paper) or, in the
    robot's frame only, 'polar' (ρ/s, cos φ, sin φ: the distance and bearing, habitat-lab's PointNav default,
    so which way to turn is the sign of one input). The trainer sets it (:func:`distnav.train.trainer.model_for`):
    polar in the robot's frame, cartesian in the global. None — a config saved before the field — builds cartesian."""
    num_actions: int = 3
    """Discrete actions: forward, left, right."""

    def validate(self, where: str = "") -> None:
        if self.resolution < 8:
            raise ConfigError(f"{key_path(where, 'resolution')}: must be at least 8, got {self.resolution}")
        if not self.encoder_channels or min(self.encoder_channels) < 1:
            raise ConfigError(f"{key_path(where, 'encoder_channels')}: needs at least one positive entry")
        d = self.decoder_resolution
        if d < 4 or d & (d - 1):
            raise ConfigError(f"{key_path(where, 'decoder_resolution')}: must be a power of two ≥ 4, got {d}")
        for name in ("embedding_dim", "hidden_dim", "num_actions"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{key_path(where, name)}: must be positive, got {getattr(self, name)}")
        if self.goal_frame is not None and self.goal_frame not in GOAL_FRAMES:
            raise ConfigError(f"{key_path(where, 'goal_frame')}: {self.goal_frame!r} is not one of "
                              f"{', '.join(map(repr, GOAL_FRAMES))}")
        if self.goal_format is not None and self.goal_format not in GOAL_FORMATS:
            raise ConfigError(f"{key_path(where, 'goal_format')}: {self.goal_format!r} is not one of "
                              f"{', '.join(map(repr, GOAL_FORMATS))}")
        if self.goal_format == "polar" and self.goal_frame == "global":
            raise ConfigError(f"{key_path(where, 'goal_format')}: 'polar' needs the robot's goal frame "
                              "(a bearing from the building's origin means nothing)")
        if self.goal_scale <= 0:
            raise ConfigError(f"{key_path(where, 'goal_scale')}: must be positive, got {self.goal_scale}")

    @property
    def target_resolution(self) -> int:
        """Resolution of the decoder's output: decoder_resolution, or the largest power of two ≤ the input."""
        return min(self.decoder_resolution, 1 << (int(self.resolution).bit_length() - 1))


def resolve_task_path(task: str | int | Path) -> Path:
    """``1``, ``2``, ``real`` or a YAML path → the task file's path."""
    key = str(task)
    if key in BUILTIN_TASKS:
        return TASKS_DIR / BUILTIN_TASKS[key]
    path = Path(key).expanduser()
    if path.suffix.lower() in (".yaml", ".yml") or path.exists():
        return path
    raise ConfigError(f"unknown task '{task}': give {', '.join(BUILTIN_TASKS)}, or the path of a task YAML")


def load_task(task: str | int | Path | TaskConfig, **agent_overrides: Any) -> TaskConfig:
    """Load and validate a task; ``agent_overrides`` (e.g. ``resolution=64``) replace agent fields.

    Overrides that are ``None`` are ignored, so CLI options can be passed straight through.
    """
    if isinstance(task, TaskConfig):
        cfg = task
    else:
        path = resolve_task_path(task)
        data = load_yaml(path)
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a mapping of task keys at the top level")
        auto = data.get("regions") == AUTO_REGIONS
        fields: dict[str, Any] = {k: ([] if auto and k == "regions" else v) for k, v in data.items()
                                  if k not in ("source", "auto_regions")}
        cfg = from_dict(TaskConfig, {**fields, "auto_regions": auto} if auto else fields, f"{path}: ")
        for key in ("source", "auto_regions"):
            if key in data:
                raise ConfigError(f"{path}: {key}: unknown key")
        cfg.source = str(path)
        if not cfg.name:
            cfg.name = path.stem
    overrides = {k: v for k, v in agent_overrides.items() if v is not None}
    if overrides:
        unknown = set(overrides) - {f.name for f in dataclasses.fields(AgentConfig)}
        if unknown:
            raise ConfigError(f"unknown agent option(s): {', '.join(sorted(unknown))}")
        merged = {**to_dict(cfg.agent), **overrides}
        cfg = dataclasses.replace(cfg, agent=from_dict(AgentConfig, merged, f"{cfg.source or cfg.name}: agent"))
    return cfg


AUTO_REGIONS = "auto"
"""``regions: auto`` (task YAML) and ``--regions auto`` (distnav train): regions found from the geometry."""
NO_REGIONS = "none"
"""``--regions none`` (distnav train): no regions, the A3C baseline's one model over the whole task."""


def with_auto_regions(task: TaskConfig) -> TaskConfig:
    """The task with its regions to be found from the geometry (resolved when its world loads)."""
    return dataclasses.replace(task, regions=[], auto_regions=True)


def load_regions_file(path: str | Path, task: TaskConfig) -> TaskConfig:
    """The task with its regions replaced by a user's regions YAML (a list, or a mapping with ``regions``)."""
    data = load_yaml(Path(path))
    if isinstance(data, dict) and "regions" in data:
        extra = set(data) - {"regions"}
        if extra:
            raise ConfigError(f"{path}: unknown key(s) {', '.join(sorted(extra))} (a regions file holds 'regions' only)")
        data = data["regions"]
    if not isinstance(data, list) or not data:
        raise ConfigError(f"{path}: expected a list of regions, e.g. '- {{name: hall, box: [0, 0, 5, 4]}}'")
    regions = [from_dict(RegionConfig, item, f"{path}: regions[{i}]") for i, item in enumerate(data)]
    replaced = dataclasses.replace(task, regions=regions)
    replaced.validate(f"{path}: ")
    return replaced
