"""`distnav export`: a trained run → a navigator bundle a robot loads with numpy and onnxruntime only.

The bundle's layout is :mod:`distnav_runtime.bundle`'s. The graphs come from torch's current ONNX exporter
(``torch.onnx.export(..., dynamo=True)``) and are checked with onnx's checker as they are written:

* the encoder takes the camera's raw uint8 frames (B, H, W, 3): the layout change and the 1/255 scaling
  are inside the graph, so the robot feeds its frames as they come;
* the heads are one graph: every region head's weights stacked, the head index an input, so that a run of
  twelve regions exports in one pass and loads as one session; each head's inputs and outputs are those of
  :class:`distnav.model.RegionHead`, the LSTM state explicit (h, c in; h, c out);
* the selector: the kNN's unit database embeddings and labels as ``.npz``, the MLP (its input
  normalisation inside) or the CNN (raw frames in) as ONNX;
* any-goal runs add the region graph and, for every free cell, its region and the actions from each door
  of its region to it (what the planner needs to plan to a pose goal; distnav.nav.goals.GoalResolver);
* a run with an embedding database (``distnav build-db``; with ``--dense-views``, the denser views') adds its
  embeddings and poses, which the runtime re-localises with (distnav_runtime.relocalise).

The decoder stays out (navigation never reads it). The bundle is written to a temporary folder beside
``out`` and renamed into place: an interrupted export leaves no half bundle, and an existing one stays
unless ``force``.
"""

from __future__ import annotations

import contextlib
import copy
import datetime
import io
import json
import logging
import shutil
import subprocess
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.nn as nn

import distnav
from distnav.config import to_dict
from distnav.env import ACTION_NAMES
from distnav.errors import DistnavError
from distnav.io import write_failure
from distnav.model import RegionHead, images_to_tensor
from distnav.nav import RESET, SMOOTH_K
from distnav.nav.database import relocalisation_database
from distnav.nav.goals import GoalResolver
from distnav.nav.selector import load_selector
from distnav.runs import TrainedRun, encoder_digest, open_run, task_hash
from distnav_runtime.bundle import HEAD_INPUTS, sha256_of
from distnav_runtime.manifest import (DATABASE_FILE, ENCODER_FILE, GOALS_FILE, GRAPH_FILE, HEADS_FILE, KNN_FILE, MANIFEST,
                                      SELECTOR_ONNX_FILE, Camera, Manifest, ModelInfo, SelectorInfo, TaskInfo, Vote)

MAX_BATCH = 4096
"""Largest batch the exported graphs are declared for (any size from 1 up)."""


class FramesEncoder(nn.Module):
    """uint8 frames (B, H, W, 3) → the encoder's (B, E) embedding, the conversion inside."""

    def __init__(self, encoder: nn.Module):
        super().__init__()
        self.encoder = encoder

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return self.encoder(images_to_tensor(frames))


class StackedHeads(nn.Module):
    """Every region head in one module: the heads' parameters stacked, ``head`` (a 0-d int64) picks one, and
    :class:`RegionHead`'s own forward runs with them (torch.func.functional_call), so the graph computes
    exactly what the head does."""

    def __init__(self, heads: list[RegionHead]):
        super().__init__()
        self.template = copy.deepcopy(heads[0])
        self.names = [name for name, _ in heads[0].named_parameters()]
        for i, name in enumerate(self.names):
            stacked = torch.stack([dict(h.named_parameters())[name].detach() for h in heads])
            self.register_buffer(f"stacked_{i}", stacked)

    def forward(self, head, embedding, goal, last_action, pose, h, c):
        params = {name: getattr(self, f"stacked_{i}")[head] for i, name in enumerate(self.names)}
        logits, value, (h_out, c_out) = torch.func.functional_call(
            self.template, params, (embedding, goal, (h, c), last_action, pose))
        return logits, value, h_out, c_out


class MLPScores(nn.Module):
    """The MLP selector: (B, E) embedding → (B, R) scores, its input normalisation inside."""

    mean: torch.Tensor  # buffers (registered in __init__)
    std: torch.Tensor

    def __init__(self, selector):
        super().__init__()
        self.net = selector.net
        self.register_buffer("mean", selector.mean.detach().clone())
        self.register_buffer("std", selector.std.detach().clone())

    def forward(self, embedding: torch.Tensor) -> torch.Tensor:
        return self.net((embedding - self.mean) / self.std)


class CNNScores(nn.Module):
    """The CNN selector: uint8 frames (B, H, W, 3) → (B, R) scores."""

    def __init__(self, selector):
        super().__init__()
        self.net = selector.net

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return self.net(images_to_tensor(frames))


@dataclass
class ExportResult:
    """What `distnav export` wrote."""

    path: Path
    files: dict[str, int]
    """File name → size in bytes."""

    @property
    def size(self) -> int:
        return sum(self.files.values())


def _onnx(module: nn.Module, args: tuple, names: list[str], outputs: list[str], path: Path,
          batched: set[str]) -> None:
    """Export ``module`` with torch's dynamo exporter (first dimension of ``batched`` inputs dynamic), check it."""
    import onnx

    batch = torch.export.Dim("batch", min=1, max=MAX_BATCH)
    shapes = {name: ({0: batch} if name in batched else {}) for name in names}
    quiet = logging.getLogger("torch.onnx")
    level = quiet.level
    quiet.setLevel(logging.ERROR)  # its notes on torchvision's operators, which these graphs do not use
    with torch.no_grad(), warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")  # the exporter's progress lines and deprecation notes are not the user's
        program = torch.onnx.export(module.eval(), args, dynamo=True, input_names=names, output_names=outputs,
                                    dynamic_shapes=shapes, verbose=False)
    quiet.setLevel(level)
    assert program is not None, "torch.onnx.export(dynamo=True) returns an ONNXProgram"
    try:
        program.save(str(path))
    except OSError as err:
        raise (write_failure(err, path) or err) from None
    onnx.checker.check_model(onnx.load(str(path)), full_check=True)


def _commit() -> str | None:
    """The distnav checkout's commit (None outside a git checkout)."""
    try:
        done = subprocess.run(["git", "-C", str(Path(distnav.__file__).parent), "rev-parse", "HEAD"],
                              capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def goal_tables(world, graph) -> dict[str, np.ndarray | np.float64]:
    """goals.npz's arrays: every free cell's position and region and the actions from each door of its region
    to it (−1: none), in the order of the region's doors."""
    resolver = GoalResolver(graph, world)
    cells = len(world.grid.positions)
    width = max((len(r.doors) for r in graph.regions), default=0)
    costs = np.full((cells, max(width, 1)), -1.0, dtype=np.float32)
    cell_region = np.asarray(world.cell_region, dtype=np.int64)
    for cell in range(cells):
        if cell_region[cell] < 0:
            continue
        found = resolver.door_costs(cell)
        for i, door in enumerate(graph.regions[cell_region[cell]].doors):
            costs[cell, i] = found.get(door, -1.0)
    return {"positions": np.asarray(world.grid.positions, dtype=np.float64), "cell_region": cell_region,
            "door_costs": costs, "step": np.float64(world.grid.step)}


def export_bundle(run: str | Path | TrainedRun, out: str | Path, *, force: bool = False,
                  smooth_k: int = SMOOTH_K, switch_rule: str = RESET,
                  echo: Callable[[str], None] | None = None) -> ExportResult:
    """Write the navigator bundle of ``run`` to the folder ``out`` (see the module docstring); the navigator
    votes over ``smooth_k`` selector answers and switches heads by ``switch_rule``, as `distnav evaluate`."""
    out = Path(out)
    if out.exists() and not force:  # refuse before loading anything
        raise DistnavError(f"{out}: exists; pass --force to replace it, or choose another --out")
    trained = run if isinstance(run, TrainedRun) else open_run(run, precision="fp32")
    models = trained.models
    selector = None
    if len(models.region_names) > 1:
        selector = load_selector(trained.folder.selector, scene_hash=trained.checkpoint.task_hash,
                                 encoder_sha256=encoder_digest(models.encoder))
    graph = None
    if trained.any_goal and selector is not None:
        graph = trained.folder.read_graph() if trained.folder.graph.is_file() else trained.world.graph
    database = None
    if trained.folder.embeddings.is_file() or trained.folder.dense_embeddings.is_file():
        db = relocalisation_database(trained)  # re-localisation's views, the denser where built
        database = (db.embeddings, db.poses)
    return write_bundle(out, models, selector, trained.world, graph=graph, force=force, smooth_k=smooth_k,
                        after_hit=trained.train.after_hit,
                        switch_rule=switch_rule, run={"run": str(trained.run_dir), "method": trained.method},
                        echo=echo, database=database)


def write_bundle(out: str | Path, models, selector, world, *, graph=None, force: bool = False,
                 smooth_k: int = SMOOTH_K, switch_rule: str = RESET, run: dict | None = None,
                 echo: Callable[[str], None] | None = None,
                 database: tuple[np.ndarray, np.ndarray] | None = None, after_hit: str = "any") -> ExportResult:
    """The bundle of a navigator made of ``models`` (a RegionModels), ``selector`` (None: one head) acting in
    ``world``; ``graph`` (a RegionGraph) makes it an any-goal bundle that plans over it. ``run``: where the
    models came from, for the manifest. ``database``: the embedding database's (N, E) embeddings and (N, 3)
    poses, which the runtime re-localises with (None: the bundle has none). ``after_hit``: the run's rule after a
    blocked forward (TrainConfig.after_hit), which the runtime's navigator follows."""
    echo = echo or (lambda _: None)
    out = Path(out)
    if out.exists() and not force:
        raise DistnavError(f"{out}: exists; pass --force to replace it, or choose another --out")
    models.use_precision("fp32")  # the graphs are fp32 (a bf16 run's weights are fp32 as well)
    heads = list(models.region_names)
    cfg = models.config
    r, e, hd = cfg.resolution, cfg.embedding_dim, cfg.hidden_dim
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        echo(f"export: encoder ({r}×{r} uint8 frames in)")
        frames = torch.zeros(2, r, r, 3, dtype=torch.uint8)
        _onnx(FramesEncoder(models.encoder), (frames,), ["frames"], ["embedding"], tmp / ENCODER_FILE, {"frames"})
        echo(f"export: {len(heads)} region head{'s' if len(heads) > 1 else ''} ({', '.join(heads)})")
        two = lambda n: torch.zeros(2, n)  # noqa: E731
        args = (torch.tensor(0), two(e), two(3), two(3), two(3), two(hd), two(hd))
        _onnx(StackedHeads([models.head(n) for n in heads]), args, ["head", *HEAD_INPUTS],
              ["logits", "value", "h_out", "c_out"], tmp / HEADS_FILE, set(HEAD_INPUTS))
        selector_entry = SelectorInfo()
        if selector is not None:
            regions = list(selector.region_names)
            if selector.kind == "knn":
                selector_entry = SelectorInfo("knn", KNN_FILE, regions, k=int(selector.k))
                np.savez(tmp / KNN_FILE, bank=selector.bank.numpy().astype(np.float32),
                         labels=selector.labels.numpy().astype(np.int64), k=np.int64(selector.k))
            elif selector.kind == "mlp":
                selector_entry = SelectorInfo("mlp", SELECTOR_ONNX_FILE, regions, input="embedding")
                _onnx(MLPScores(selector), (torch.zeros(2, e),), ["embedding"], ["scores"], tmp / SELECTOR_ONNX_FILE,
                      {"embedding"})
            else:
                selector_entry = SelectorInfo(selector.kind, SELECTOR_ONNX_FILE, regions, input="frames")
                _onnx(CNNScores(selector), (frames,), ["frames"], ["scores"], tmp / SELECTOR_ONNX_FILE, {"frames"})
            echo(f"export: the {selector.kind} selector over {len(selector.region_names)} regions")
        any_goal = graph is not None
        if any_goal:
            (tmp / GRAPH_FILE).write_text(json.dumps(graph.to_json(), indent=1) + "\n")
            echo(f"export: the region graph and the goal tables ({len(world.grid.positions)} cells)")
            # ignore: mypy matches **arrays against savez's allow_pickle: bool (no key is called that)
            np.savez(tmp / GOALS_FILE, **goal_tables(world, graph))  # type: ignore[arg-type]
        if database is not None:
            embeddings, poses = database
            echo(f"export: the embedding database ({len(poses)} views), for re-localisation")
            np.savez(tmp / DATABASE_FILE, embeddings=np.asarray(embeddings, np.float32),
                     poses=np.asarray(poses, np.float32))
        task, agent = world.task, world.task.agent
        x, y, theta = world.poses_xyt[world.start_pose]
        files = {p.name: sha256_of(p) for p in sorted(tmp.iterdir())}
        manifest = Manifest(
            written=datetime.datetime.now().isoformat(timespec="seconds"), distnav_version=distnav.__version__,
            distnav_commit=_commit(), torch_version=torch.__version__, run=dict(run or {}),
            task=TaskInfo(name=task.name, hash=task_hash(world),
                          goal=[float(v) for v in world.goal_xyt],  # as the heads observed it: θ in radians
                          start=[float(x), float(y), float(np.rad2deg(theta))]),  # as reset(start=) takes it: θ°
            training_task=to_dict(task),
            camera=Camera(resolution=r, fov_deg=agent.fov_deg, camera_height=agent.camera_height, step=agent.step,
                          turn_deg=agent.turn_deg, radius=agent.radius, height=agent.height),
            actions=list(ACTION_NAMES),
            model=ModelInfo(embedding_dim=e, hidden_dim=hd, head_last_action=cfg.head_last_action,
                            goal_frame=cfg.goal_frame, goal_format=cfg.goal_format or "cartesian",
                            goal_scale=cfg.goal_scale),
            heads=heads, selector=selector_entry, vote=Vote(smooth_k=int(smooth_k), switch_rule=switch_rule,
                                                                   after_hit=after_hit),
            any_goal=any_goal, files=files)
        (tmp / MANIFEST).write_text(json.dumps(manifest.to_json(), indent=1) + "\n")
        sizes = {p.name: p.stat().st_size for p in sorted(tmp.iterdir())}
        if out.exists():  # --force: the old bundle goes only once the new one is complete
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
            out.rename(old / out.name)
            tmp.rename(out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(out)
    except OSError as err:
        raise (write_failure(err, out, tmp, what="the navigator bundle") or err) from None
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return ExportResult(out, sizes)
