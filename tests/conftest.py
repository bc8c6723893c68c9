import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    """Every test session writes derived worlds into its own cache folder, never ~/.cache."""
    monkeypatch.setenv("DISTNAV_CACHE", str(tmp_path_factory.getbasetemp() / "distnav-cache"))
