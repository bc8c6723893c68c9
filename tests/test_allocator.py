"""The allocator settings every training and evaluation process takes (distnav.allocator)."""

import os
import subprocess
import sys

import pytest

from distnav.allocator import ALLOCATOR_ENV, keep_freed_memory


def _in_a_fresh_process(value: str | None) -> str:
    env = {k: v for k, v in os.environ.items() if k != ALLOCATOR_ENV}
    if value is not None:
        env[ALLOCATOR_ENV] = value
    code = "from distnav.allocator import keep_freed_memory; print(keep_freed_memory(), keep_freed_memory())"
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout


@pytest.mark.skipif(not sys.platform.startswith("linux") or os.confstr("CS_GNU_LIBC_VERSION") is None,
                    reason="the settings are glibc's")
def test_glibc_keeps_freed_memory_unless_the_system_allocator_is_asked_for():
    assert _in_a_fresh_process(None).split() == ["True", "True"]  # in force, and a second call keeps them
    assert _in_a_fresh_process("system").split() == ["False", "False"]
    assert keep_freed_memory()  # the suite's own process (conftest), as the distnav command's


def test_a_worker_process_keeps_freed_memory(monkeypatch):
    from distnav.train import worker

    called = []
    monkeypatch.setattr(worker, "keep_freed_memory", lambda: called.append(True))
    monkeypatch.setattr(worker.torch, "set_num_threads", lambda n: None)
    monkeypatch.setattr(worker.signal, "signal", lambda *a: None)
    worker.enter_worker_process(None)
    assert called == [True]
