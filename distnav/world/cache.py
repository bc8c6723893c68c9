"""The observation cache: every discrete pose rendered once into an h5 file.

Layout of ``obs-<resolution>-<backend>-<hash>.h5``:

* ``observations`` (N, H, W, 3) uint8 — contiguous and uncompressed, so every process can
  memory-map it read-only and the operating system keeps one copy in its page cache;
* ``poses`` (N, 3) float32 (x, y, θ) metres/radians; ``cells`` (N,) int32; ``next_pose`` (N, 3)
  int32; ``regions`` (N,) int32 region index (names in the ``region_names`` attribute);
* attributes ``hash`` (scene mesh, grid, agent, camera, backend, renderer version), ``mesh_sha256``,
  ``agent`` (JSON), ``backend``, ``resolution``, ``complete``.

The cache is built in parallel, in ``jobs`` balanced chunks (by default one a core, fewer for a small
scene: :func:`default_jobs`); every process memory-maps the file's observation block and
writes its poses into it. The file is built under a temporary name and renamed when complete, so
an interrupted build never leaves a cache that looks valid; its space is reserved up front (a sparse
file filled through a memory map on a full disk would kill the renderers with SIGBUS), so a full disk
is one :class:`~distnav.errors.WriteFailed` line before any rendering.
"""

from __future__ import annotations

import errno
import json
import logging
import multiprocessing as mp
import os
import signal
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from tqdm import tqdm

from distnav.errors import DistnavError
from distnav.io import write_failures_reported

CACHE_FORMAT = "distnav-observations-v1"
log = logging.getLogger("distnav")


@dataclass
class RenderJob:
    """What one cache-building process renders (picklable for the spawn start method)."""

    mesh_path: str
    transform: np.ndarray
    camera_height: float
    fov_deg: float
    resolution: int
    backend: str
    floor_height: float
    path: str
    offset: int
    num_poses: int
    pose_indices: np.ndarray
    poses_xyt: np.ndarray


def _render_into(job: RenderJob, counter=None, parent: int | None = None, done=None) -> None:
    """Render the job's poses into the cache file's observation block; ``parent``: the pid of the process that
    started this one, which it outlives by no more than a few renders (a killed build leaves no renderer behind);
    ``done``: a shared count of this job's views already written, in order (a restarted renderer goes on from it:
    the views written through the shared file mapping outlive a renderer that dies)."""
    from distnav.world.render import Renderer

    images = np.memmap(
        job.path, dtype=np.uint8, mode="r+", offset=job.offset, shape=(job.num_poses, job.resolution, job.resolution, 3)
    )
    with Renderer(job.mesh_path, job.transform, job.camera_height, job.fov_deg, job.resolution, job.backend) as r:
        for k, (pose, (x, y, theta)) in enumerate(zip(job.pose_indices, job.poses_xyt)):
            images[pose] = r.render(x, y, theta, job.floor_height)
            if counter is not None and (k + 1) % 8 == 0:
                with counter.get_lock():
                    counter.value += 8
                if done is not None:
                    done.value += 8
                if parent is not None and os.getppid() != parent:  # the build was killed: stop rendering
                    os._exit(1)
    images.flush()
    if counter is not None:
        with counter.get_lock():
            counter.value += len(job.pose_indices) % 8
    del images


def _worker_main(job: RenderJob, counter, errors, gl_threads: int, parent: int | None = None, done=None) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    # Mesa's software rasteriser (llvmpipe) starts one thread per core; with several rendering
    # processes they would fight over the cores, so each gets its share (read at context creation).
    os.environ.setdefault("LP_NUM_THREADS", str(gl_threads))
    try:
        _render_into(job, counter, parent, done)
    except BaseException as err:  # reported to the parent, which raises
        errors.put(f"{type(err).__name__}: {err}\n{traceback.format_exc()}")
        raise SystemExit(1)


RENDER_RESTARTS = 3
"""How many times a renderer killed by a signal is started again on the views it had left, before the build fails."""

VIEWS_PER_PROCESS = 1000
"""Views that make one more rendering process worth its start: a process imports pyrender and opens a GL
context first (about 2 s of CPU on this project's 2-core machine, as long as several hundred views take), so
a scene of a few hundred views renders in one process, not one a core or a region."""


def default_jobs(num_poses: int) -> int:
    """Rendering processes of a build left to choose (``jobs=None``): one a core, fewer for a small scene
    (one per :data:`VIEWS_PER_PROCESS` views) — more processes than cores only fight over them."""
    return max(1, min(os.cpu_count() or 1, -(-int(num_poses) // VIEWS_PER_PROCESS)))


def split_jobs(pose_regions: np.ndarray, jobs: int | None) -> list[np.ndarray]:
    """Pose indices per process: ``jobs`` balanced chunks (None: :func:`default_jobs`)."""
    jobs = default_jobs(len(pose_regions)) if jobs is None else max(1, int(jobs))
    return [chunk for chunk in np.array_split(np.arange(len(pose_regions)), jobs) if len(chunk)]


def build_cache(
    path: Path,
    attrs: dict,
    arrays: dict[str, np.ndarray],
    job_template: dict,
    poses_xyt: np.ndarray,
    pose_regions: np.ndarray,
    jobs: int | None = None,
    in_process: bool = False,
    progress: bool = True,
) -> Path:
    """Render every pose into a new cache file at ``path`` (atomically). Returns ``path``.

    attrs: h5 attributes to store; arrays: small datasets (poses, cells, next_pose, regions);
    job_template: RenderJob fields shared by all processes (mesh, camera, backend, floor).
    """
    path = Path(path)
    _remove_stale_builds(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    n, res = len(poses_xyt), int(job_template["resolution"])
    size = n * res * res * 3 + sum(int(np.asarray(v).nbytes) for v in arrays.values())
    try:
        # Only the file's creation and its completion are writes to report as such: a renderer's error is its own.
        with write_failures_reported(path, tmp, size, what="observation cache"):
            path.parent.mkdir(parents=True, exist_ok=True)
            offset = _create(tmp, attrs, arrays, n, res)
        start = time.perf_counter()
        processes = _render(tmp, offset, job_template, poses_xyt, pose_regions, jobs, in_process, progress)
        with write_failures_reported(path, tmp, size, what="observation cache"):
            with h5py.File(tmp, "r+") as f:
                f.attrs["complete"] = True
                f.attrs["build_seconds"] = time.perf_counter() - start
                f.attrs["build_processes"] = processes
            os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _remove_stale_builds(path: Path) -> None:
    """Delete the temporary files of earlier builds of ``path`` whose process is gone (killed outright, they
    could not clean up: a Task 3 cache's is gigabytes); a build still running keeps its own."""
    for tmp in path.parent.glob(f".{path.name}.*.tmp"):
        pid = tmp.name[len(path.name) + 2:-len(".tmp")]
        if pid.isdigit() and not _alive(int(pid)):
            tmp.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _create(tmp: Path, attrs: dict, arrays: dict[str, np.ndarray], n: int, res: int) -> int:
    """The cache file at ``tmp`` with every block allocated, its observations not rendered yet → their byte offset."""
    with h5py.File(tmp, "w") as f:
        for name, value in arrays.items():
            f.create_dataset(name, data=value)
        dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
        dcpl.set_alloc_time(h5py.h5d.ALLOC_TIME_EARLY)
        space = h5py.h5s.create_simple((n, res, res, 3))
        h5py.h5d.create(f.id, b"observations", h5py.h5t.NATIVE_UINT8, space, dcpl=dcpl)
        offset = f["observations"].id.get_offset()
        for key, value in attrs.items():
            f.attrs[key] = value
        f.attrs["complete"] = False
    _reserve(tmp)
    return offset


def _reserve(path: Path) -> None:
    """Allocate every block of the file at ``path`` now (it is as large as it will be): ENOSPC here, an
    OSError, rather than SIGBUS in a renderer writing through its memory map later."""
    fd = os.open(path, os.O_RDWR)
    try:
        os.posix_fallocate(fd, 0, os.fstat(fd).st_size)
    except OSError as err:
        if err.errno not in (errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
            raise
        # A file system without fallocate: the renderers' writes find out instead.
    finally:
        os.close(fd)


def _render(tmp: Path, offset: int, job_template: dict, poses_xyt: np.ndarray, pose_regions: np.ndarray,
            jobs: int | None, in_process: bool, progress: bool) -> int:
    """Render every pose into the observation block of ``tmp`` (at byte ``offset``) → the processes that did."""
    n = len(poses_xyt)
    chunks = split_jobs(pose_regions, jobs)
    make = lambda idx: RenderJob(  # noqa: E731
        **job_template, path=str(tmp), offset=offset, num_poses=n, pose_indices=idx, poses_xyt=poses_xyt[idx]
    )
    if in_process:
        _render_into(make(np.arange(n)))
    else:
        ctx = mp.get_context("spawn")
        counter, errors = ctx.Value("l", 0), ctx.Queue()
        gl_threads = max(1, (os.cpu_count() or 1) // len(chunks))
        done = [ctx.Value("l", 0) for _ in chunks]  # each chunk's views written, in its order

        def start(i: int):
            job = make(chunks[i][done[i].value:])
            proc = ctx.Process(target=_worker_main, args=(job, counter, errors, gl_threads, os.getpid(), done[i]),
                               daemon=True)
            proc.start()
            return proc

        procs = [start(i) for i in range(len(chunks))]
        restarts = [0] * len(chunks)
        bar = tqdm(total=n, desc=f"rendering {n} views", unit="view", disable=not progress, leave=False)
        first_failed: list = []  # the renderers that failed of themselves, before the others were stopped
        try:
            while any(p.is_alive() for p in procs):
                time.sleep(0.2)
                bar.n = counter.value
                bar.refresh()
                for i, p in enumerate(procs):
                    # Killed by a signal (the GL library aborting, as seen on Task 3's dense views): start a new
                    # renderer on the chunk's views not yet written, a few times; a Python error is not retried.
                    if p.exitcode is not None and p.exitcode < 0 and restarts[i] < RENDER_RESTARTS:
                        restarts[i] += 1
                        log.warning("renderer %d of %d %s after %d of its %d views; starting it again there",
                                    i + 1, len(chunks), exit_status(p.exitcode), done[i].value, len(chunks[i]))
                        procs[i] = start(i)
                first_failed = [p for p in procs if p.exitcode not in (None, 0)]
                if first_failed:
                    break
        finally:
            for p in procs:
                if p.is_alive() and any(q.exitcode not in (None, 0) for q in procs):
                    p.terminate()
                p.join()
            bar.n = counter.value
            bar.close()
        failed = first_failed or [p for p in procs if p.exitcode != 0]
        if failed:
            message = errors.get(timeout=1) if not errors.empty() else exit_status(failed[0].exitcode)
            raise DistnavError(f"rendering the observation cache failed after {counter.value} of {n} views: "
                               f"{message.splitlines()[0]}")
    return 1 if in_process else len(chunks)


def exit_status(code: int | None) -> str:
    """A renderer's exit code in words: a negative one is the signal that ended it (SIGABRT: the GL library
    aborted; SIGKILL: often the kernel, out of memory)."""
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            pass
    return f"exit status {code}"


class ObservationCache:
    """Read-only, memory-mapped view of a complete cache file."""

    def __init__(self, path: Path, expected_hash: str | None = None):
        self.path = Path(path)
        try:
            with h5py.File(self.path, "r") as f:
                if f.attrs.get("format") != CACHE_FORMAT or not bool(f.attrs.get("complete", False)):
                    raise DistnavError(f"{self.path}: not a complete distnav observation cache")
                if expected_hash is not None and f.attrs["hash"] != expected_hash:
                    raise DistnavError(
                        f"{self.path}: made for another scene or camera (hash {f.attrs['hash']}, expected {expected_hash})"
                    )
                dset = f["observations"]
                self.shape = dset.shape
                offset = dset.id.get_offset()
                self.attrs = dict(f.attrs)
                self.poses = f["poses"][()]
                self.regions = f["regions"][()]
        except OSError as err:
            raise DistnavError(f"{self.path}: unreadable observation cache ({err})") from None
        # A plain ndarray view of the read-only memory map: indexing skips np.memmap's overhead.
        self.images = np.asarray(np.memmap(self.path, dtype=np.uint8, mode="r", offset=offset, shape=self.shape))

    @property
    def agent(self) -> dict:
        return json.loads(self.attrs["agent"])

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, pose: int) -> np.ndarray:
        """(H, W, 3) uint8 read-only view of the image of ``pose``."""
        return self.images[pose]


def is_valid_cache(path: Path, expected_hash: str) -> bool:
    if not Path(path).is_file():
        return False
    try:
        with h5py.File(path, "r") as f:
            return (
                f.attrs.get("format") == CACHE_FORMAT
                and bool(f.attrs.get("complete", False))
                and f.attrs.get("hash") == expected_hash
            )
    except OSError:
        return False
