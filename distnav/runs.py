"""The run directory, as a file format: the one module that reads and writes it.

A run directory (``distnav train --out RUN``; by default :func:`default_run_dir`)::

    config.yaml          the resolved task and TrainConfig, seeds, versions (format_version 2)
    checkpoint.pt        the latest checkpoint (periodic or final): weights, optimizer, counters
    checkpoints/         the last few periodic checkpoints, frames-<N>.pt
    episodes.csv         one row per finished episode
    tensorboard/         event files (when the tensorboard package is installed)
    embeddings.h5        the embedding database (distnav build-db; distnav.nav.database)
    embeddings-dense.h5  the denser views embedded, for re-localisation (distnav build-db --dense-views)
    selector.pt          the region selector fit on it (distnav.nav.selector)

:class:`RunDir` names these paths and reads them (config, checkpoint, episodes.csv) for every other module;
:func:`write_run_config` / :func:`read_run_config` and :func:`save_checkpoint` /
:func:`load_checkpoint` are the only code that touches config.yaml and checkpoint.pt;
:func:`open_run` loads a finished run for build-db, evaluation and deployment and checks that its
files belong together. Older run folders stay readable: :func:`upgrade_train_config` turns the
``train`` section of an earlier format into the current one (a removed option is dropped with one
warning line, a renamed one renamed), so a later cleanup never breaks a user's runs.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import hashlib
import logging
import os
import platform
import sys
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import torch
import yaml

from distnav import __version__
from distnav.config import TaskConfig, from_dict, load_task, load_yaml, stable_hash, to_dict
from distnav.errors import ConfigError, DistnavError
from distnav.io import atomic_write, estimate_bytes, save_torch
from distnav.model import ModelConfig, RegionModels
from distnav.precision import cpu_has_bf16_engines
from distnav.train_config import METHODS, PROFILE_NAMES, TrainConfig, train_options
from distnav.world.graph import RegionGraph
from distnav.world.world import World

log = logging.getLogger("distnav")

FORMAT_VERSION = 2
"""Version of config.yaml's and checkpoint.pt's layout. 1: until distnav 0.1 (no version key);
2: ``collision_penalty`` and ``model.head_bump`` removed, ``start`` renamed ``baseline_start``."""
CHECKPOINT_FORMAT = "distnav-region-models-v1"
CONFIG_NAME = "config.yaml"
CHECKPOINT_NAME = "checkpoint.pt"
BEST_NAME = "best.pt"
HANDOFFS_NAME = "handoffs.csv"
CHECKPOINTS_DIR = "checkpoints"
EPISODES_NAME = "episodes.csv"
TENSORBOARD_DIR = "tensorboard"
DB_NAME = "embeddings.h5"
DENSE_DB_NAME = "embeddings-dense.h5"
SELECTOR_NAME = "selector.pt"
GRAPH_NAME = "graph.json"
TRAINING_FILES = (CONFIG_NAME, CHECKPOINT_NAME, CHECKPOINTS_DIR, EPISODES_NAME, TENSORBOARD_DIR, GRAPH_NAME, BEST_NAME,
                  HANDOFFS_NAME)
"""What `distnav train` writes: a folder holding any of them already has a run."""
RUNS_ROOT = Path("runs")
PERIODIC_PATTERN = "frames-*.pt"
"""The periodic checkpoints in checkpoints/: frames-<frames, 12 digits>.pt, so that names sort by frames."""
EPISODES_TEXT_COLUMNS = ("region",)
"""episodes.csv's columns that hold words; every other column holds a number (empty: not recorded)."""
EPISODES_REQUIRED = ("region", "episode")
"""Columns every episodes.csv has (the others came and may come one by one: distnav.train.runlog.EPISODE_FIELDS)."""
BUDGET_KEYS = ("time_budget", "max_frames", "episodes")
"""The TrainConfig budgets (the first reached stops training), as :meth:`RunDir.budget` records them."""

REMOVED_OPTIONS = {"collision_penalty": 2, "model.head_bump": 2}
"""Removed options and the format that removed them (they did not help: docs/design-notes.md, 2026-12-14, the
shaped profile, and what was tried and removed)."""
RENAMED_OPTIONS = {"start": ("baseline_start", 2)}
"""Renamed options: old key → (new key, the format that renamed it)."""


# -------------------------------------------------------------------------------------------- names and places
def default_run_dir(task_name: str, profile: str, method: str) -> Path:
    """Where a run goes without ``--out``: ``runs/<task>/<profile>/<method>`` (e.g. runs/task1/shaped/regional)."""
    return RUNS_ROOT / (task_name or "task") / profile / method


def default_run_dirs(task_name: str) -> list[Path]:
    """Every default run folder of a task, the default profile first, then the others; methods in
    :data:`METHODS` order. ``distnav evaluate --task T`` evaluates those that exist."""
    return [default_run_dir(task_name, p, m) for p in PROFILE_NAMES for m in METHODS]


def run_dir_of(cfg: TrainConfig, task: TaskConfig) -> Path:
    """The run directory of ``cfg`` on ``task``: its ``out``, or the default."""
    if cfg.out:
        return Path(cfg.out)
    return default_run_dir(task.name, cfg.profile, cfg.method + ("" if cfg.goals == "task" else f"-{cfg.goals}"))


@dataclass(frozen=True)
class RunDir:
    """A run folder: the paths of its files (the only place their names are spelled for other modules) and
    readers of them. ``RunDir("runs/task1/shaped/regional").checkpoint`` → …/checkpoint.pt."""

    root: Path
    """The folder (``distnav train --out``)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    # ---- paths
    @property
    def config(self) -> Path:
        """config.yaml: the resolved task and TrainConfig (:func:`write_run_config`)."""
        return self.root / CONFIG_NAME

    @property
    def checkpoint(self) -> Path:
        """checkpoint.pt: the latest checkpoint."""
        return self.root / CHECKPOINT_NAME

    @property
    def best(self) -> Path:
        """best.pt: the weights whose handoffs validated best (distnav.train.handoffs), without optimizer state."""
        return self.root / BEST_NAME

    @property
    def policy(self) -> Path:
        """The checkpoint build-db, evaluate, navigate and export use: best.pt where the run kept one, else
        checkpoint.pt (a run trained without handoff validation, or before it existed)."""
        return self.best if self.best.is_file() else self.checkpoint

    @property
    def handoffs(self) -> Path:
        """handoffs.csv: every handoff validation's successes (distnav.train.handoffs)."""
        return self.root / HANDOFFS_NAME

    @property
    def checkpoints(self) -> Path:
        """checkpoints/: the periodic checkpoints kept."""
        return self.root / CHECKPOINTS_DIR

    @property
    def episodes(self) -> Path:
        """episodes.csv: one row per finished episode."""
        return self.root / EPISODES_NAME

    @property
    def tensorboard(self) -> Path:
        """tensorboard/: event files."""
        return self.root / TENSORBOARD_DIR

    @property
    def embeddings(self) -> Path:
        """embeddings.h5: the embedding database of `distnav build-db`."""
        return self.root / DB_NAME

    @property
    def dense_embeddings(self) -> Path:
        """embeddings-dense.h5: the denser views embedded (`distnav build-db --dense-views`), re-localisation's."""
        return self.root / DENSE_DB_NAME

    @property
    def selector(self) -> Path:
        """selector.pt: the region selector of `distnav build-db`."""
        return self.root / SELECTOR_NAME

    @property
    def graph(self) -> Path:
        """graph.json: the region graph the run trained on (distnav.world.graph; any-goal runs plan on it)."""
        return self.root / GRAPH_NAME

    def read_graph(self) -> RegionGraph:
        """The region graph of :attr:`graph`."""
        return RegionGraph.read(self.graph)

    def periodic_checkpoint(self, frames: int) -> Path:
        """checkpoints/frames-<frames>.pt, the periodic checkpoint at ``frames``."""
        return self.checkpoints / f"frames-{int(frames):012d}.pt"

    def kept_checkpoints(self) -> list[Path]:
        """The periodic checkpoints kept, oldest (fewest frames) first."""
        return sorted(self.checkpoints.glob(PERIODIC_PATTERN))

    def has_training(self) -> list[str]:
        """The files of `distnav train` this folder holds already (empty: no run here)."""
        return [name for name in TRAINING_FILES if (self.root / name).exists()]

    def is_trained(self) -> bool:
        """Whether it holds a checkpoint.pt (evaluate and build-db need one)."""
        return self.checkpoint.is_file()

    # ---- readers
    def read_config(self) -> tuple[TrainConfig, TaskConfig, dict]:
        """The TrainConfig, task and raw mapping of config.yaml (any format version; :func:`read_run_config`)."""
        return read_run_config(self.root)

    def raw_config(self) -> dict:
        """config.yaml as written, not upgraded (a missing or unparsable file is a :class:`ConfigError`)."""
        data = load_yaml(self.config)
        if not isinstance(data, dict):
            raise ConfigError(f"{self.config}: not a distnav run config (expected a mapping)")
        return data

    def heads(self) -> list[str]:
        """The run's region models in the task's order (config.yaml's ``heads``)."""
        return [str(h) for h in self.raw_config().get("heads") or []]

    def read_checkpoint(self, task_hash: str | None = None) -> Checkpoint:
        """checkpoint.pt, loaded (:func:`load_checkpoint`)."""
        return load_checkpoint(self.checkpoint, task_hash=task_hash)

    def episode_rows(self) -> list[dict[str, Any]]:
        """episodes.csv's rows in file order: ``region`` a str, every other column a float (NaN where empty).

        A missing file is a :class:`DistnavError`; so is a corrupt one (a missing column, a row of the wrong
        length, a value that is not a number, bytes that are not text), naming the file and the line, never
        read as fewer episodes. An empty file (a run that has not written its header yet) has no rows.
        """
        path = self.episodes
        if not path.is_file():
            raise DistnavError(f"{self.root}: no {EPISODES_NAME} (is this a run directory of `distnav train`?)")
        damaged = "the file is damaged: repair or delete that line"
        rows: list[dict[str, Any]] = []
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            try:
                fields = reader.fieldnames
                if fields is None:
                    return rows
                missing = [c for c in EPISODES_REQUIRED if c not in fields]
                if missing:
                    raise DistnavError(f"{path}, line 1: not an {EPISODES_NAME} header (no {', '.join(missing)} "
                                       f"column); {damaged}")
                for raw in reader:
                    where = f"{path}, line {reader.line_num}"
                    if None in raw:  # DictReader files a row's surplus fields under None
                        raise DistnavError(f"{where}: {len(fields) + len(raw[None])} fields where the header has "
                                           f"{len(fields)}; {damaged}")
                    if None in raw.values():  # ... and pads a short row with None
                        raise DistnavError(f"{where}: fewer fields than the header's {len(fields)} (cut short by "
                                           f"a crash?); {damaged}")
                    row: dict[str, Any] = {}
                    for key, value in raw.items():
                        if key in EPISODES_TEXT_COLUMNS:
                            row[key] = value
                            continue
                        try:
                            row[key] = float(value) if value.strip() else float("nan")
                        except ValueError:
                            raise DistnavError(f"{where}: column {key!r} holds {value!r}, not a number; "
                                               f"{damaged}") from None
                    rows.append(row)
            except csv.Error as err:
                raise DistnavError(f"{path}, line {reader.line_num}: not CSV ({err}); {damaged}") from None
            except UnicodeDecodeError as err:
                raise DistnavError(f"{path}, after line {reader.line_num}: not text ({err.reason}); {damaged}") from None
        return rows

    def budget(self) -> dict:
        """The run's budget as configured (config.yaml) and as trained (checkpoint.pt's counters); see
        :func:`training_budget`."""
        train, _, _ = self.read_config()
        return training_budget(train, self.read_checkpoint().counters)


def training_budget(train: TrainConfig, counters: dict) -> dict:
    """What a run was given and what it used, as the evaluation JSON's rows record it: the budgets of
    ``train`` as configured (``time_budget`` e.g. '8m', ``max_frames``, ``episodes`` per region; None: not
    set) and, from a checkpoint's ``counters``, the frames, seconds (``elapsed_s``) and episodes (all regions
    together) it trained."""
    episodes = counters.get("episodes", [])
    trained_episodes = sum(int(n) for n in episodes) if isinstance(episodes, (list, tuple)) else int(episodes)
    return {**{key: getattr(train, key) for key in BUDGET_KEYS},
            "trained_frames": int(counters.get("frames", 0)),
            "trained_s": round(float(counters.get("elapsed_s", 0.0)), 1),
            "trained_episodes": trained_episodes}


def task_hash(world: World) -> str:
    """What a run is tied to: the scene geometry, the agent and camera, the regions and the goal (and a shortened
    route's length)."""
    task = world.task
    shortened = [] if task.route_regions is None else [task.route_regions]
    return stable_hash(world.folder.name, to_dict(task.agent), to_dict(task.regions), list(task.goal), *shortened)


def encoder_digest(encoder: torch.nn.Module) -> str:
    """sha256 of an encoder's weights (names, shapes and bytes): which encoder made a database or selector."""
    digest = hashlib.sha256()
    for name, tensor in sorted(encoder.state_dict().items()):
        digest.update(name.encode())
        digest.update(str(tuple(tensor.shape)).encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def check_provenance(path: Path, recorded: dict, scene_hash: str | None, encoder_sha256: str | None) -> None:
    """Refuse a database or selector file (``path``) whose ``recorded`` scene hash or encoder digest is
    not the expected one (None: not checked); one line naming the file, and the command that rebuilds it."""
    rebuild = f"rebuild it with `distnav build-db --run {Path(path).parent}`"
    if scene_hash is not None and recorded.get("scene_hash") != scene_hash:
        raise DistnavError(
            f"{path}: made for another scene (scene hash {recorded.get('scene_hash')}, expected {scene_hash}); {rebuild}"
        )
    if encoder_sha256 is not None and recorded.get("encoder_sha256") != encoder_sha256:
        made_with = recorded.get("encoder_checkpoint") or "this run"
        raise DistnavError(f"{path}: made with another encoder than {made_with}'s; {rebuild}")


# -------------------------------------------------------------------------------------------- config.yaml
def this_machine() -> dict:
    """The machine this process runs on, as config.yaml's ``machines`` records it: CPU model, cores,
    memory (GiB), whether the CPU has bf16 matrix engines (what ``--precision auto`` decides by), and the vector
    instructions torch's kernels use there (``isa``: 'AVX2', 'AVX512', …; two CPUs of one model name can differ,
    and with them a run's float rounding, hence its walk)."""
    cpu = platform.processor() or platform.machine()
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                   if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    memory = None
    try:
        memory = round(int(Path("/proc/meminfo").read_text().split()[1]) / 2**20)
    except (OSError, ValueError, IndexError):
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gib": memory, "bf16_engines": cpu_has_bf16_engines(),
            "isa": torch.backends.cpu.get_cpu_capability()}


def upgrade_train_config(train: dict, version: int, where: str, warn: bool = True) -> dict:
    """The ``train`` section of a config of format ``version``, in the current format.

    Removed options are dropped (with ``warn``, one warning line naming them and ``where``), renamed ones renamed.
    A removed option whose value would change the model (a head built with the bump bit) cannot be
    honoured: that is an error, not a warning.
    """
    train = dict(train)
    model = dict(train.get("model") or {})
    dropped = []
    for key, removed_in in REMOVED_OPTIONS.items():
        if version >= removed_in:
            continue
        section, name = (model, key[len("model."):]) if key.startswith("model.") else (train, key)
        if name in section:
            value = section.pop(name)
            if key == "model.head_bump" and value:
                raise ConfigError(f"{where}: trained with head_bump, an option removed in distnav's run format "
                                  f"{removed_in}; this run cannot be loaded by this version (retrain it)")
            dropped.append(f"{key}={value}")
    for old, (new, renamed_in) in RENAMED_OPTIONS.items():
        if version < renamed_in and old in train:
            train[new] = train.pop(old)
    if "model" in train:
        train["model"] = model
    if version < 2:
        train.setdefault("precision", "fp32")  # runs before format 2 all trained in fp32
    if dropped and warn:
        log.warning("%s: format %d: dropped the removed option(s) %s", where, version, ", ".join(dropped))
    return train


def write_run_config(run_dir: Path, cfg: TrainConfig, task: TaskConfig, task_hash_value: str, heads: list[str],
                     workers: list[dict], machines: list[dict] | None = None) -> Path:
    """Write ``RUN/config.yaml`` (atomically): everything needed to rebuild, resume and evaluate the run.
    ``machines``: the machines that trained it so far (:func:`this_machine` of each session), in order;
    None: this one."""
    data = {
        "format_version": FORMAT_VERSION,
        "distnav_version": __version__,
        "torch_version": str(torch.__version__),
        "python_version": sys.version.split()[0],
        "written": datetime.datetime.now().isoformat(timespec="seconds"),
        "machines": machines if machines is not None else [this_machine()],
        "method": cfg.method,
        "task_hash": task_hash_value,
        "heads": list(heads),
        "workers": workers,
        "train": to_dict(cfg),
        "task": to_dict(task),
    }
    text = yaml.safe_dump(data, sort_keys=False, allow_unicode=True)
    path = Path(run_dir) / CONFIG_NAME
    atomic_write(path, lambda tmp: tmp.write_text(text), size=len(text.encode()), what="run config")
    return path


def read_run_config(run_dir: str | Path) -> tuple[TrainConfig, TaskConfig, dict]:
    """The TrainConfig and task saved in ``RUN/config.yaml`` (any format version), and the raw mapping."""
    path = Path(run_dir) / CONFIG_NAME
    if not path.is_file():
        raise ConfigError(f"{run_dir}: not a run directory (no {CONFIG_NAME}); start one with `distnav train`")
    data = load_yaml(path)
    if not isinstance(data, dict) or "train" not in data or "task" not in data:
        raise ConfigError(f"{path}: not a distnav run config (expected 'train' and 'task')")
    version = data.get("format_version", 1)
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise ConfigError(f"{path}: format_version {version!r} is newer than this distnav reads ({FORMAT_VERSION}); "
                          "upgrade distnav")
    train = upgrade_train_config(data["train"], version, str(path))
    cfg = from_dict(TrainConfig, train, f"{path}: train")
    task = from_dict(TaskConfig, data["task"], f"{path}: task")
    return cfg, task, data


# -------------------------------------------------------------------------------------------- checkpoint.pt
@dataclass
class Checkpoint:
    """A loaded checkpoint: one self-contained file that rebuilds every region model of a run and resumes it."""

    path: Path
    models: RegionModels
    task: TaskConfig
    task_hash: str
    train: dict
    """The resolved TrainConfig, as saved (in the current format)."""
    counters: dict
    """frames, episodes (per head), worker_episodes, updates, elapsed_s, episodes_logged."""
    optimizer: dict | None
    """The shared optimizer's state_dict."""
    status: str
    """Why it was written: 'periodic', 'budget' (training finished), 'interrupted' (Ctrl-C) or 'failed' (a worker died)."""


def save_checkpoint(path: Path, models: RegionModels, optimizer: torch.optim.Optimizer | None, counters: dict,
                    task: TaskConfig, task_hash_value: str, cfg: TrainConfig, status: str = "periodic") -> None:
    """Write a checkpoint atomically (the weights are copied first: workers may be stepping them)."""
    weights = {k: v.detach().clone() for k, v in models.state_dict().items()}
    payload = {
        "format": CHECKPOINT_FORMAT,
        "format_version": FORMAT_VERSION,
        "distnav_version": __version__,
        "model_config": to_dict(models.config),
        "region_names": models.region_names,
        "model": weights,
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "counters": counters,
        "task": to_dict(task),
        "task_hash": task_hash_value,
        "train": to_dict(cfg),
        "status": status,
    }
    atomic_write(Path(path), lambda tmp: save_torch(payload, tmp), size=estimate_bytes(payload), what="checkpoint")


def load_checkpoint(path: str | Path, task_hash: str | None = None) -> Checkpoint:
    """Load a checkpoint (a file, or a run directory's ``checkpoint.pt``); with ``task_hash``, refuse another task's."""
    path = Path(path)
    if path.is_dir():
        path = path / CHECKPOINT_NAME
    if not path.is_file():
        raise DistnavError(f"{path}: no such checkpoint (train first, or give RUN/{CHECKPOINT_NAME})")
    try:
        payload: dict[str, Any] = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        first_line = (str(err).strip().splitlines() or [""])[0]
        raise DistnavError(f"{path}: not a readable checkpoint ({type(err).__name__}: {first_line})") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise DistnavError(f"{path}: not a distnav checkpoint (expected format {CHECKPOINT_FORMAT})")
    if task_hash is not None and payload["task_hash"] != task_hash:
        task_name = payload["task"].get("name", "?")
        raise DistnavError(
            f"{path}: this checkpoint was trained on another task or agent (task '{task_name}', hash "
            f"{payload['task_hash']}, expected {task_hash}); train on this task or pass the matching checkpoint"
        )
    version = int(payload.get("format_version", 1))
    # No second warning: the run's config.yaml, read first by open_run and resume, already names what it drops.
    train = upgrade_train_config({**payload["train"], "model": payload["model_config"]}, version, str(path),
                                 warn=False)
    config = from_dict(ModelConfig, train.pop("model"), f"{path}: model_config")
    models = RegionModels(config, list(payload["region_names"]))
    models.load_state_dict(payload["model"])
    task = from_dict(TaskConfig, payload["task"], f"{path}: task")
    return Checkpoint(path=path, models=models, task=task, task_hash=payload["task_hash"],
                      train={**train, "model": to_dict(config)}, counters=payload["counters"],
                      optimizer=payload["optimizer"], status=payload["status"])


def load_models(path: str | Path, task_hash: str | None = None) -> RegionModels:
    """Every region model of a checkpoint (or run directory), for inference; see :func:`load_checkpoint`."""
    return load_checkpoint(path, task_hash=task_hash).models


# -------------------------------------------------------------------------------------------- a finished run
@dataclass
class TrainedRun:
    """A checked run directory: its configs, checkpoint and world (see :func:`open_run`)."""

    run_dir: Path
    train: TrainConfig
    checkpoint: Checkpoint
    world: World
    """The World of the run's task (its regions and agent)."""

    @property
    def models(self) -> RegionModels:
        return self.checkpoint.models

    @property
    def single_model(self) -> bool:
        """One model for the whole task (the A3C baseline): no selector needed."""
        return len(self.models.region_names) == 1

    @property
    def method(self) -> str:
        return self.train.method

    @property
    def any_goal(self) -> bool:
        """Trained with ``--goals any``: its heads cross doors and reach cells, and a plan tells them which."""
        return self.train.goals == "any"

    @property
    def folder(self) -> RunDir:
        """The run folder's paths and readers."""
        return RunDir(self.run_dir)

    @cached_property
    def trained_counters(self) -> dict:
        """The counters of the run's latest checkpoint (checkpoint.pt: all it trained), whichever was loaded."""
        latest = self.folder.checkpoint
        if self.checkpoint.path == latest or not latest.is_file():
            return self.checkpoint.counters
        return load_checkpoint(latest).counters

    @property
    def budget(self) -> dict:
        """Its budget as configured and as trained (:func:`training_budget` of its latest checkpoint), and the frames
        of the checkpoint loaded (``kept_frames``: best.pt's, where training kept one)."""
        return {**training_budget(self.train, self.trained_counters),
                "kept_frames": int(self.checkpoint.counters.get("frames", 0))}

    @property
    def record(self) -> dict:
        """What an evaluated run's row says of its training: the options beyond the defaults (``train_options``,
        :func:`distnav.train_config.train_options`; [] at the defaults), profile, goals, seed, precision, the frames
        and minutes it trained, the frames of the checkpoint evaluated, and the machine it (last) trained on."""
        machines = (read_run_config(self.run_dir)[2].get("machines") or [None])
        options = train_options(self.train) + agent_options(self.world.task, self.train.task)
        return {"train_options": options, "profile": self.train.profile, "goals": self.train.goals,
                "seed": self.train.seed, "precision": self.train.precision,
                "frames": int(self.trained_counters.get("frames", 0)),
                "kept_frames": int(self.checkpoint.counters.get("frames", 0)),
                "train_minutes": round(float(self.trained_counters.get("elapsed_s", 0.0)) / 60, 1),
                "machine": machines[-1]}


def agent_options(task: TaskConfig, stock: Any) -> list[str]:
    """The `distnav train` agent options (``--fov-deg 90.0``) by which a run's ``task`` differs from the ``stock``
    task it names (the image size is said apart; a task that no longer loads: none known)."""
    try:
        base = load_task(stock).agent
    except (DistnavError, OSError):
        return []
    return [f"--{f.name.replace('_', '-')} {getattr(task.agent, f.name)}" for f in dataclasses.fields(base)
            if f.name != "resolution" and getattr(task.agent, f.name) != getattr(base, f.name)]


def open_run(run_dir: str | Path, task: Any = None, precision: str | None = None,
             checkpoint: str | Path | None = None) -> TrainedRun:
    """Load ``RUN/config.yaml`` and the run's policy checkpoint (:attr:`RunDir.policy`: ``RUN/best.pt`` where
    training kept one, else ``RUN/checkpoint.pt``; or ``checkpoint``, e.g. one of the periodic ones in
    RUN/checkpoints/) and check that they belong together.

    The models compute in ``precision`` ('auto', 'fp32', 'bf16'; default: the one the run trained in),
    which build-db, the navigator and evaluation then inherit.

    With ``task`` (a task id, path or TaskConfig) the run must have been trained on that task's scene,
    start and goal; the agent, camera and regions are the run's own. Any mismatch, missing or foreign
    file is one :class:`DistnavError` line naming the file.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise DistnavError(f"{run_dir}: no such run directory (train one with `distnav train --out {run_dir}`)")
    train_cfg, _, saved = read_run_config(run_dir)
    loaded = load_checkpoint(RunDir(run_dir).policy if checkpoint is None else Path(checkpoint))
    heads = saved.get("heads")
    if heads is not None and list(heads) != loaded.models.region_names:
        raise DistnavError(
            f"{loaded.path}: its region models {loaded.models.region_names} are not the ones "
            f"{CONFIG_NAME} lists ({heads}); the files come from different runs"
        )
    if task is not None:
        wanted = load_task(task)
        # The run's own agent, regions and route length on the requested task's scene, start and goal.
        run_task = dataclasses.replace(wanted, agent=loaded.task.agent, regions=loaded.task.regions,
                                       route_regions=loaded.task.route_regions)
    else:
        run_task = loaded.task
    world = World.load(run_task)
    if task_hash(world) != loaded.task_hash:
        trained_on = loaded.task.source or loaded.task.name
        what = f"the task given ({run_task.source or run_task.name})" if task is not None else "that task file as it is now"
        raise DistnavError(
            f"{loaded.path}: trained on the task in {trained_on}, which does not match {what}: "
            "the scene, start or goal differ; evaluate with the task the run was trained on, or train again"
        )
    loaded.models.use_precision(precision or train_cfg.precision)
    return TrainedRun(run_dir, train_cfg, loaded, world)
