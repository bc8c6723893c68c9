"""The embedding database (paper Fig. 2): every scene image of every region, embedded by the shared encoder.

``RUN/embeddings.h5`` holds:

* ``embeddings`` (N, D) float32 — the encoder's output for each image (D = 256 in the paper);
* ``regions`` (N,) int32 — region index of the pose (names in the ``region_names`` attribute);
* ``poses`` (N, 3) float32 — (x, y, θ) in metres/radians, global frame;
* ``cells`` (N,) int32 — the lattice cell of the pose (for an off-grid view, the nearest one);
* ``pose_index`` (N,) int32 — the lattice pose, or −1 for an extra live render off the lattice;
* attributes ``format``, ``region_names`` (JSON), ``scene_hash`` (the task hash of
  :func:`distnav.runs.task_hash`: scene geometry, agent and camera, regions, goal),
  ``encoder_checkpoint`` (the file the encoder came from, or a description), ``encoder_sha256``
  (a digest of the encoder's weights), ``task``, ``extra`` and ``seed``.

The first rows are the observation cache's poses in order; ``extra`` rows follow: live renders at
random off-lattice positions (uniform within half a step of a random traversable cell, where the
agent fits) and headings (uniform in [0, 2π)), so the selector is scored on views it never saw.
The region of an off-grid view is its nearest cell's region.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import h5py
import numpy as np
import torch
from tqdm import tqdm

from distnav.errors import DistnavError
from distnav.io import atomic_write
from distnav.runs import TrainedRun, check_provenance, encoder_digest, open_run, task_hash

DB_FORMAT = "distnav-embeddings-v1"
EmbedFn = Callable[[np.ndarray], np.ndarray]
"""(B, H, W, 3) uint8 images → (B, D) float32 embeddings."""


@dataclass
class EmbeddingDatabase:
    """A loaded (or just built) database; see the module docstring for the fields."""

    embeddings: np.ndarray
    regions: np.ndarray
    poses: np.ndarray
    cells: np.ndarray
    pose_index: np.ndarray
    region_names: list[str]
    attrs: dict = field(default_factory=dict)
    path: Path | None = None

    def __len__(self) -> int:
        return len(self.embeddings)

    @property
    def is_extra(self) -> np.ndarray:
        """(N,) bool: rows that are off-grid live renders."""
        return self.pose_index < 0

    @property
    def scene_hash(self) -> str:
        return str(self.attrs.get("scene_hash", ""))

    @property
    def encoder_sha256(self) -> str:
        return str(self.attrs.get("encoder_sha256", ""))


def model_embed_fn(models) -> EmbedFn:
    """The embedding function of a :class:`distnav.model.RegionModels` (no gradients, float32 numpy)."""

    def embed(images: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return models.embed(images).numpy().astype(np.float32, copy=False)

    return embed


def sample_offgrid_poses(world, count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``count`` random off-lattice views: (count, 3) float64 (x, y, θ) and (count,) int32 nearest cells.

    A position is a random traversable cell plus a uniform offset of up to half a step in x and y,
    redrawn until the agent's cylinder fits there; the heading is uniform in [0, 2π).
    """
    grid = world.grid
    poses = np.zeros((count, 3))
    cells = np.zeros(count, dtype=np.int32)
    filled = 0
    for _ in range(100):
        if filled == count:
            break
        need = count - filled
        base = rng.integers(0, grid.num_cells, size=2 * need)
        xy = grid.positions[base] + rng.uniform(-0.5, 0.5, size=(2 * need, 2)) * grid.step
        ok = np.asarray(grid.point_is_free(xy), dtype=bool)
        xy = xy[ok][:need]
        take = len(xy)
        # The nearest lattice cell of each point (it is within half a step, so its own cell or a neighbour).
        d = np.linalg.norm(grid.positions[None] - xy[:, None], axis=2)
        poses[filled : filled + take, :2] = xy
        cells[filled : filled + take] = np.argmin(d, axis=1)
        filled += take
    if filled < count:
        raise DistnavError(f"{world.folder}: could not find {count} free off-grid positions")
    poses[:, 2] = rng.uniform(0.0, 2.0 * np.pi, size=count)
    return poses, cells


def _embed_cached(embed: EmbedFn, images: np.ndarray, batch_size: int, bar) -> np.ndarray:
    """(N, D) float32 embeddings of the (N, H, W, 3) uint8 memory-mapped cache, batch by batch."""
    out = []
    for start in range(0, len(images), batch_size):
        out.append(np.asarray(embed(np.array(images[start : start + batch_size])), dtype=np.float32))
        bar.update(min(batch_size, len(images) - start))
    return np.concatenate(out)


def build_database(
    world,
    embed: EmbedFn,
    out: Path,
    *,
    backend: str = "auto",
    extra: int = 0,
    seed: int = 0,
    batch_size: int = 256,
    encoder_checkpoint: str = "",
    encoder_sha256: str = "",
    scene_hash: str | None = None,
    progress: bool = True,
    views: str = "lattice",
) -> EmbeddingDatabase:
    """Embed every cached pose of ``world`` (and ``extra`` live off-grid renders) into ``out`` (atomically).

    The observation cache is built first when missing. ``scene_hash`` defaults to the world's task
    hash. ``views="dense"``: every view of the denser view cache instead (distnav.world.views; each row's cell
    the nearest lattice cell's, ``pose_index`` −1), the database re-localisation reads. Returns the database
    as written.
    """
    if extra < 0:
        raise DistnavError(f"--extra must not be negative, got {extra}")
    dense = views == "dense"
    if dense:
        world.ensure_views(backend, progress=progress)
        cache = world.open_views(backend)
    else:
        world.ensure_cache(backend, progress=progress)
        cache = world.open_cache(backend)
    n = len(cache)
    bar = tqdm(total=n + extra, desc="embedding views", unit="view", disable=not progress, leave=False)
    try:
        embeddings = _embed_cached(embed, cache.images, batch_size, bar)
        if dense:
            poses = np.asarray(cache.poses, dtype=np.float32)
            cells = world.nearest_cells(poses[:, :2]).astype(np.int32)
            pose_index = np.full(n, -1, dtype=np.int32)
        else:
            poses = world.poses_xyt.astype(np.float32)
            cells = (np.arange(n) // world.grid.num_headings).astype(np.int32)
            pose_index = np.arange(n, dtype=np.int32)
        if extra:
            rng = np.random.default_rng(seed)
            extra_poses, extra_cells = sample_offgrid_poses(world, extra, rng)
            extra_emb = []
            with world.renderer(backend) as renderer:
                for start in range(0, extra, batch_size):
                    batch = extra_poses[start : start + batch_size]
                    images = np.stack([world.render_pose(renderer, x, y, theta) for x, y, theta in batch])
                    extra_emb.append(np.asarray(embed(images), dtype=np.float32))
                    bar.update(len(batch))
            embeddings = np.concatenate([embeddings, np.concatenate(extra_emb)])
            poses = np.concatenate([poses, extra_poses.astype(np.float32)])
            cells = np.concatenate([cells, extra_cells])
            pose_index = np.concatenate([pose_index, np.full(extra, -1, np.int32)])
    finally:
        bar.close()
    regions = world.cell_region[cells].astype(np.int32)
    attrs = {
        "format": DB_FORMAT,
        "region_names": json.dumps(list(world.region_names)),
        "scene_hash": scene_hash if scene_hash is not None else task_hash(world),
        "encoder_checkpoint": str(encoder_checkpoint),
        "encoder_sha256": str(encoder_sha256),
        "task": world.task.name,
        "extra": int(extra),
        "seed": int(seed),
        "backend": str(cache.attrs.get("backend", backend)),
        "resolution": int(world.task.agent.resolution),
        "views": views,
    }
    db = EmbeddingDatabase(embeddings, regions, poses, cells, pose_index, list(world.region_names), attrs, Path(out))
    write_database(db, Path(out))
    return db


def write_database(db: EmbeddingDatabase, path: Path) -> None:
    def write(tmp: Path) -> None:
        with h5py.File(tmp, "w") as f:
            f.create_dataset("embeddings", data=db.embeddings.astype(np.float32))
            f.create_dataset("regions", data=db.regions.astype(np.int32))
            f.create_dataset("poses", data=db.poses.astype(np.float32))
            f.create_dataset("cells", data=db.cells.astype(np.int32))
            f.create_dataset("pose_index", data=db.pose_index.astype(np.int32))
            for key, value in db.attrs.items():
                f.attrs[key] = value

    # The arrays as stored (float32 embeddings; int32 indices): the file's size but for h5's few kB of headers.
    size = 4 * (db.embeddings.size + db.regions.size + db.poses.size + db.cells.size + db.pose_index.size)
    atomic_write(path, write, size=size, what="embedding database")


def load_database(
    path: Path, scene_hash: str | None = None, encoder_sha256: str | None = None
) -> EmbeddingDatabase:
    """Read a database; refuse a foreign file, one of another scene, or one of another encoder."""
    path = Path(path)
    if not path.is_file():
        raise DistnavError(f"{path}: no embedding database (run `distnav build-db --run {path.parent}` first)")
    try:
        with h5py.File(path, "r") as f:
            attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
            if attrs.get("format") != DB_FORMAT:
                raise DistnavError(f"{path}: not a distnav embedding database (format {DB_FORMAT} expected)")
            arrays = {k: f[k][()] for k in ("embeddings", "regions", "poses", "cells", "pose_index")}
    except OSError as err:
        raise DistnavError(f"{path}: unreadable embedding database ({err})") from None
    except KeyError as err:
        raise DistnavError(f"{path}: embedding database lacks the dataset {err}") from None
    check_provenance(path, attrs, scene_hash, encoder_sha256)
    return EmbeddingDatabase(
        embeddings=arrays["embeddings"].astype(np.float32),
        regions=arrays["regions"].astype(np.int32),
        poses=arrays["poses"].astype(np.float32),
        cells=arrays["cells"].astype(np.int32),
        pose_index=arrays["pose_index"].astype(np.int32),
        region_names=list(json.loads(attrs["region_names"])),
        attrs=attrs,
        path=path,
    )


def load_run_database(trained: TrainedRun, views: str = "lattice") -> EmbeddingDatabase:
    """A trained run's ``embeddings.h5`` (``views="dense"``: its ``embeddings-dense.h5``), refused unless it was
    built for this checkpoint's scene and encoder."""
    path = trained.folder.dense_embeddings if views == "dense" else trained.folder.embeddings
    return load_database(path, scene_hash=trained.checkpoint.task_hash,
                         encoder_sha256=encoder_digest(trained.models.encoder))


def relocalisation_database(trained: TrainedRun) -> EmbeddingDatabase:
    """The database a run re-localises with: its denser views' where `distnav build-db --dense-views` built one
    (positions ≤ 0.2 m apart, 16 headings), else its lattice views'."""
    return load_run_database(trained, "dense" if trained.folder.dense_embeddings.is_file() else "lattice")


def build_run_database(
    run, *, extra: int = 0, seed: int = 0, backend: str | None = None, batch_size: int = 256, progress: bool = True,
    precision: str | None = None, views: str = "lattice",
) -> EmbeddingDatabase:
    """``RUN/embeddings.h5`` from the run's trained shared encoder (``run``: a directory or TrainedRun);
    ``views="dense"``: ``RUN/embeddings-dense.h5``, of the denser views (no ``extra``).

    The backend defaults to the one the run trained with, so the views are the ones it saw; the
    precision (fp32 or bf16) too, unless ``precision`` says otherwise.
    """
    trained = run if isinstance(run, TrainedRun) else open_run(run, precision=precision)
    models = trained.models.eval()
    return build_database(
        trained.world,
        model_embed_fn(models),
        trained.folder.dense_embeddings if views == "dense" else trained.folder.embeddings,
        backend=backend or trained.train.backend,
        extra=0 if views == "dense" else extra,
        views=views,
        seed=seed,
        batch_size=batch_size,
        encoder_checkpoint=str(trained.checkpoint.path),
        encoder_sha256=encoder_digest(models.encoder),
        scene_hash=trained.checkpoint.task_hash,
        progress=progress,
    )
