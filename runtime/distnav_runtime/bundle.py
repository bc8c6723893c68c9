"""A navigator bundle on disk: ``manifest.json`` beside the files it lists, each with its sha256.

Written by ``distnav export`` (distnav.export), read here with numpy and onnxruntime only::

    manifest.json   format, version, camera and step the policy was trained for, actions in order,
                    regions, the selector, the vote, the task's hash, the distnav commit, files + sha256
    encoder.onnx    frames (B, H, W, 3) uint8 → embedding (B, E) float32 (the scaling inside the graph)
    heads.onnx      head index (), embedding, goal (B, 3), last_action (B, 3), pose (B, 3), h, c (B, hidden)
                    → logits (B, 3), value (B,), h_out, c_out: every region head, stacked
    selector.npz    kNN: the database's unit embeddings and their labels    (or)
    selector.onnx   MLP: embedding → scores; CNN: frames → scores
    graph.json      any-goal bundles: the region graph (distnav_runtime.graph)
    goals.npz       any-goal bundles: each free cell's position, region and actions from its region's doors
    database.npz    the embedding database: each view's embedding and pose, for re-localisation (if built)

Nothing outside the folder is read; a file whose hash differs from the manifest's, another format version,
or a manifest that misses a key is one :class:`~distnav_runtime.errors.BundleError`.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from distnav_runtime.errors import BundleError
from distnav_runtime.goals import TableResolver
from distnav_runtime.graph import RegionGraph
from distnav_runtime.manifest import (BUNDLE_FORMAT, BUNDLE_VERSION, DATABASE_FILE, ENCODER_FILE, GOALS_FILE,
                                      GRAPH_FILE, HEADS_FILE, MANIFEST, Manifest)

__all__ = ["BUNDLE_FORMAT", "BUNDLE_VERSION", "MANIFEST", "HEAD_INPUTS", "Bundle", "Manifest", "knn_predict",
           "read_manifest", "sha256_of"]
HEAD_INPUTS = ("embedding", "goal", "last_action", "pose", "h", "c")
"""The heads graph's inputs after the head index, in order (a graph may drop those its heads do not read)."""


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_manifest(folder: str | Path) -> Manifest:
    """The bundle's manifest (distnav_runtime.manifest), its format, version and entries checked, every listed file
    present with its sha256."""
    folder = Path(folder)
    path = folder / MANIFEST
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise BundleError(f"{folder}: not a navigator bundle (no {MANIFEST}; write one with `distnav export`)") from None
    except (OSError, json.JSONDecodeError) as err:
        raise BundleError(f"{path}: cannot read the manifest ({err})") from None
    typed = Manifest.from_json(manifest, str(path))
    for name, expected in typed.files.items():
        file = folder / name
        if Path(name).is_absolute() or ".." in Path(name).parts:
            raise BundleError(f"{path}: file {name!r} lies outside the bundle")
        if not file.is_file():
            raise BundleError(f"{file}: missing (the manifest lists it)")
        if sha256_of(file) != expected:
            raise BundleError(f"{file}: its sha256 differs from the manifest's: the file was changed or damaged; "
                              "export the run again")
    return typed


@dataclass
class Bundle:
    """A loaded bundle: its manifest, the ONNX sessions, the selector's data and, any-goal, the planner's."""

    folder: Path
    manifest: Manifest
    encoder: Any
    """onnxruntime.InferenceSession of encoder.onnx."""
    heads: Any
    """onnxruntime.InferenceSession of heads.onnx."""
    head_inputs: tuple[str, ...]
    """The heads graph's inputs after the index (HEAD_INPUTS, less any its heads do not read)."""
    selector: Any
    """None (one head), a dict of the kNN's arrays, or the MLP's / CNN's InferenceSession."""
    graph: RegionGraph | None = None
    resolver: TableResolver | None = None
    database: tuple[np.ndarray, np.ndarray] | None = None
    """The embedding database's (N, E) float32 embeddings and (N, 3) poses (None: the bundle has none)."""

    @classmethod
    def load(cls, folder: str | Path, threads: int = 1) -> "Bundle":
        """Read and check ``folder``; the sessions run on ``threads`` threads (1: one core, a robot's default)."""
        import onnxruntime as ort

        folder = Path(folder)
        manifest = read_manifest(folder)
        options = ort.SessionOptions()
        options.intra_op_num_threads = int(threads)
        options.inter_op_num_threads = 1

        def session(name: str):
            return ort.InferenceSession(str(folder / name), options, providers=["CPUExecutionProvider"])

        heads = session(HEADS_FILE)
        names = [i.name for i in heads.get_inputs()]
        selector_info = manifest.selector
        selector = None
        if selector_info.kind is not None and selector_info.file is None:
            raise BundleError(f"{folder / MANIFEST}: its {selector_info.kind} selector names no file")
        if selector_info.kind == "knn":
            with np.load(folder / str(selector_info.file)) as data:
                selector = {"bank": data["bank"].astype(np.float32), "labels": data["labels"].astype(np.int64),
                            "k": int(data["k"])}
        elif selector_info.kind is not None:
            selector = session(str(selector_info.file))
        graph = resolver = None
        if manifest.any_goal:
            graph = RegionGraph.read(folder / GRAPH_FILE)
            with np.load(folder / GOALS_FILE) as data:
                resolver = TableResolver(graph, data["positions"], data["cell_region"], data["door_costs"],
                                         float(data["step"]))
        database = None
        if DATABASE_FILE in manifest.files:
            with np.load(folder / DATABASE_FILE) as data:
                database = (data["embeddings"].astype(np.float32), data["poses"].astype(np.float64))
        return cls(folder, manifest, session(ENCODER_FILE), heads, tuple(n for n in HEAD_INPUTS if n in names),
                   selector, graph, resolver, database)

    @property
    def resolution(self) -> int:
        return int(self.manifest.camera.resolution)

    def embed(self, frames: np.ndarray) -> np.ndarray:
        """(B, H, W, 3) uint8 → (B, E) float32."""
        return self.encoder.run(None, {"frames": frames})[0]

    def select(self, embedding: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """(B,) index into the selector's regions (zeros for a one-head bundle)."""
        kind = self.manifest.selector.kind
        if kind is None:
            return np.zeros(len(embedding), dtype=np.int64)
        if kind == "knn":
            return knn_predict(self.selector, embedding, len(self.manifest.region_names))
        feed = {self.selector.get_inputs()[0].name: frames if kind == "cnn" else embedding}
        return np.argmax(self.selector.run(None, feed)[0], axis=1)

    def act(self, head: int, inputs: dict[str, np.ndarray]) -> tuple[np.ndarray, ...]:
        """Head ``head`` on ``inputs`` (HEAD_INPUTS' arrays) → logits, value, h, c."""
        feed = {"head": np.asarray(head, dtype=np.int64), **{n: inputs[n] for n in self.head_inputs}}
        return tuple(self.heads.run(None, feed))


def knn_predict(data: dict, embedding: np.ndarray, num_regions: int) -> np.ndarray:
    """The kNN selector's answer (distnav.nav.selector.knn, in numpy): a similarity-weighted vote of the
    ``k`` nearest unit database embeddings by cosine similarity."""
    query = embedding / np.maximum(np.linalg.norm(embedding, axis=1, keepdims=True), 1e-12)
    similarity = query @ data["bank"].T
    k = min(data["k"], similarity.shape[1])
    index = np.argsort(-similarity, axis=1, kind="stable")[:, :k]
    top = np.take_along_axis(similarity, index, axis=1)
    votes = np.zeros((len(query), num_regions))
    np.add.at(votes, (np.repeat(np.arange(len(query)), k), data["labels"][index].ravel()), (top + 1.0 + 1e-6).ravel())
    return np.argmax(votes, axis=1)
