"""The bundle's manifest as types: what ``distnav export`` writes and the runtime reads, each file named once.

``manifest.json`` keeps the layout of bundle version 1 (so every bundle written before these types loads
alike); :meth:`Manifest.from_json` checks that each entry is there and of its kind, naming the first that is
not in one :class:`~distnav_runtime.errors.BundleError`, and :meth:`Manifest.to_json` writes it back.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from distnav_runtime.errors import BundleError

BUNDLE_FORMAT = "distnav-navigator-bundle"
BUNDLE_VERSION = 1
"""Version of the bundle layout; a runtime reads only its own."""
MANIFEST = "manifest.json"
ENCODER_FILE = "encoder.onnx"
"""frames (B, H, W, 3) uint8 → embedding (B, E) float32."""
HEADS_FILE = "heads.onnx"
"""Every region head, stacked: head index, embedding, goal, last_action, pose, h, c → logits, value, h, c."""
KNN_FILE = "selector.npz"
"""A kNN selector: the database's unit embeddings, their labels and k."""
SELECTOR_ONNX_FILE = "selector.onnx"
"""An MLP selector (embedding → scores) or a CNN one (frames → scores)."""
GRAPH_FILE = "graph.json"
"""Any-goal bundles: the region graph."""
GOALS_FILE = "goals.npz"
"""Any-goal bundles: each free cell's position, region and actions from its region's doors."""
DATABASE_FILE = "database.npz"
"""The embedding database (``distnav build-db``): each view's embedding and pose (x, y metres, θ radians), for
re-localisation (distnav_runtime.relocalise); a bundle of a run without one has none."""


@dataclass(frozen=True)
class Camera:
    """The camera and the motion the policy was trained for."""

    resolution: int
    fov_deg: float
    camera_height: float
    step: float
    turn_deg: float
    radius: float
    height: float
    frame: str = "(H, W, 3) uint8 RGB, row 0 at the top"


@dataclass(frozen=True)
class ModelInfo:
    """What the heads read, and their sizes."""

    embedding_dim: int
    hidden_dim: int
    head_last_action: bool
    goal_frame: str | None
    goal_format: str
    goal_scale: float


@dataclass(frozen=True)
class SelectorInfo:
    """The region selector: its kind (None: a one-head bundle), its file and the regions it answers."""

    kind: str | None = None
    file: str | None = None
    regions: list[str] | None = None
    k: int | None = None
    """A kNN selector's k."""
    input: str | None = None
    """An ONNX selector's input: 'embedding' (MLP) or 'frames' (CNN)."""

    def to_json(self) -> dict[str, Any]:
        out = {"kind": self.kind, "file": self.file, "regions": self.regions}
        out |= {name: getattr(self, name) for name in ("k", "input") if getattr(self, name) is not None}
        return out


@dataclass(frozen=True)
class Vote:
    """The navigator's step rule: the majority of the last ``smooth_k`` answers, a head's LSTM on a switch, and
    what a head may do after a blocked forward (``after_hit``: 'any', or 'turn' — forward masked; a bundle
    written before it: 'any')."""

    smooth_k: int
    switch_rule: str
    after_hit: str = "any"


@dataclass(frozen=True)
class TaskInfo:
    """The task the run trained on: its name, hash, goal (radians, the heads' input) and start (degrees)."""

    name: str
    hash: str
    goal: list[float]
    start: list[float]
    angles: str = "goal: radians (the heads' input); start: degrees (Navigator.reset's start)"


@dataclass(frozen=True)
class Manifest:
    """manifest.json (see the module docstring)."""

    camera: Camera
    actions: list[str]
    model: ModelInfo
    heads: list[str]
    selector: SelectorInfo
    vote: Vote
    task: TaskInfo
    training_task: dict[str, Any]
    """The run's task as its config saves it (distnav's TaskConfig), for the training stack's checks."""
    any_goal: bool
    files: dict[str, str]
    """Every file of the bundle but the manifest → its sha256."""
    written: str = ""
    distnav_version: str = ""
    distnav_commit: str | None = None
    torch_version: str = ""
    run: dict[str, Any] = field(default_factory=dict)
    """Where the models came from (``run``, ``method``), written at the top level."""

    @property
    def region_names(self) -> list[str]:
        """The regions the selector answers (a one-head bundle: its head)."""
        return list(self.selector.regions or self.heads)

    def to_json(self) -> dict[str, Any]:
        """The manifest.json mapping, in the layout of bundle version 1."""
        return {"format": BUNDLE_FORMAT, "version": BUNDLE_VERSION, "written": self.written,
                "distnav_version": self.distnav_version, "distnav_commit": self.distnav_commit,
                "torch_version": self.torch_version, **self.run,
                "task": dataclasses.asdict(self.task), "training_task": self.training_task,
                "camera": dataclasses.asdict(self.camera), "actions": list(self.actions),
                "model": dataclasses.asdict(self.model), "heads": list(self.heads),
                "selector": self.selector.to_json(), "vote": dataclasses.asdict(self.vote),
                "any_goal": self.any_goal, "files": dict(self.files)}

    @classmethod
    def from_json(cls, data: Any, where: str) -> "Manifest":
        """The manifest of ``data`` (manifest.json's mapping), its format and version checked; ``where`` names the
        file in the one BundleError a missing or mistyped entry gives."""
        if not isinstance(data, dict) or data.get("format") != BUNDLE_FORMAT:
            raise BundleError(f"{where}: not a distnav navigator bundle manifest")
        if data.get("version") != BUNDLE_VERSION:
            raise BundleError(f"{where}: bundle version {data.get('version')}, this runtime reads version "
                              f"{BUNDLE_VERSION}: export the run again with this distnav")
        files = data.get("files")
        if not isinstance(files, dict) or not files:
            raise BundleError(f"{where}: the manifest lists no files")

        def part(key: str, kind: Any) -> Any:
            if key not in data:
                raise BundleError(f"{where}: no {key!r} entry")
            value = data[key]
            if kind is not None and not isinstance(value, kind):
                raise BundleError(f"{where}: its {key!r} entry is not a {getattr(kind, '__name__', kind)}")
            return value

        def record(key: str, cls_: type) -> Any:
            value = part(key, dict)
            names = {f.name for f in dataclasses.fields(cls_)}
            try:
                return cls_(**{k: v for k, v in value.items() if k in names})
            except TypeError as err:
                raise BundleError(f"{where}: its {key!r} entry lacks a field ({err})") from None

        run = {k: data[k] for k in ("run", "method") if k in data}
        return cls(camera=record("camera", Camera), actions=list(part("actions", list)), model=record("model", ModelInfo),
                   heads=list(part("heads", list)), selector=record("selector", SelectorInfo), vote=record("vote", Vote),
                   task=record("task", TaskInfo), training_task=part("training_task", dict),
                   any_goal=bool(data.get("any_goal", False)), files=dict(files), written=str(data.get("written", "")),
                   distnav_version=str(data.get("distnav_version", "")), distnav_commit=data.get("distnav_commit"),
                   torch_version=str(data.get("torch_version", "")), run=run)
