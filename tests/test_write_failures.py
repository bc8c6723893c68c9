"""A file that cannot be written (full disk, quota, read-only file system) is one line naming it, its size
and the file kept, exit status 1; nothing half-written is left and the earlier file is intact."""

import errno
import os

import pytest

from conftest import run
from distnav.errors import DistnavError, WriteFailed
from distnav.io import atomic_write, estimate_bytes
from scenes import two_rooms, write_task


def test_a_refused_write_keeps_the_earlier_file_and_leaves_no_temporary_one(tmp_path):
    path = tmp_path / "results.json"
    path.write_text("earlier")

    def full(tmp):
        tmp.write_text("half")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(WriteFailed) as err:
        atomic_write(path, full, size=12_345, what="evaluation JSON")
    failed = err.value
    assert isinstance(failed, DistnavError) and failed.exit_code == 1  # not an input error (2)
    assert failed.path == path and failed.needed == 12_345 and failed.kept == path and failed.free > 0
    message = str(failed)
    assert "\n" not in message and message.startswith(f"could not write evaluation JSON {path}: no space left on device")
    assert "needs about 12.3 kB" in message and "the earlier file there is kept" in message
    assert path.read_text() == "earlier" and os.listdir(tmp_path) == ["results.json"]


@pytest.mark.parametrize("code, reason", [(errno.EDQUOT, "quota"), (errno.EROFS, "read-only file system")])
def test_other_refusals_say_what_refused(tmp_path, code, reason):
    def refused(tmp):
        raise OSError(code, os.strerror(code))

    with pytest.raises(WriteFailed, match=reason) as err:
        atomic_write(tmp_path / "new.pt", refused)
    assert err.value.kept is None and "no earlier file there" in str(err.value)
    assert os.listdir(tmp_path) == []


def test_torch_broken_stream_is_a_write_failure_and_other_errors_pass_unchanged(tmp_path):
    def torch_full(tmp):
        tmp.write_bytes(b"\0" * 64)
        raise RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 64 vs 0")

    with pytest.raises(WriteFailed, match="unexpected pos 64 vs 0|no space left") as err:
        atomic_write(tmp_path / "checkpoint.pt", torch_full)
    assert err.value.written == 64 and "more than the 64 B written" in str(err.value)

    def bug(tmp):
        raise ValueError("a bug, not the disk")

    with pytest.raises(ValueError, match="a bug"):
        atomic_write(tmp_path / "x.json", bug)
    with pytest.raises(RuntimeError, match="other"):
        atomic_write(tmp_path / "x.pt", lambda tmp: (_ for _ in ()).throw(RuntimeError("other")))
    assert os.listdir(tmp_path) == []


def test_estimated_sizes_count_arrays_tensors_and_text():
    import numpy as np
    import torch

    payload = {"model": {"w": torch.zeros(10, 10)}, "counters": [np.zeros(4, np.int64)], "name": "abc", "n": 3}
    assert estimate_bytes(payload) == 400 + 32 + 3


def test_a_full_disk_while_building_the_observation_cache_is_one_line_exit_1(tmp_path, monkeypatch):
    monkeypatch.setenv("DISTNAV_CACHE", str(tmp_path / "cache"))  # a cache of its own: another test's scene may be built
    task = write_task(tmp_path / "task", two_rooms())
    calls = []

    def full_disk(fd, offset, length):
        calls.append(length)
        raise OSError(errno.ENOSPC, "No space left on device")

    with monkeypatch.context() as patched:  # (monkeypatch.undo would drop the test cache folder too)
        patched.setattr(os, "posix_fallocate", full_disk)
        code, output = run("scene", "build", "--task", task, "--resolution", "16")
    assert code == 1, output
    lines = [line for line in output.strip().splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in output, output
    assert "could not write observation cache" in lines[0] and "no space left on device" in lines[0], lines[0]
    assert "needs about" in lines[0] and "obs-16-" in lines[0] and calls, lines[0]
    cache_root = os.environ["DISTNAV_CACHE"]
    leftovers = [os.path.join(d, f) for d, _, files in os.walk(cache_root) for f in files
                 if f.endswith(".tmp") or f.startswith(".obs-")]
    assert leftovers == []
    code, output = run("scene", "build", "--task", task, "--resolution", "16")  # with space: it builds
    assert code == 0 and "observation cache:" in output, output
