"""The suite keeps to its own folders: a module's fixtures build their worlds in the session's cache folder."""

import os

import pytest


@pytest.fixture(scope="module")
def cache_seen_by_a_module_fixture():
    return os.environ.get("DISTNAV_CACHE")


def test_module_fixtures_build_worlds_in_the_sessions_cache_folder(cache_seen_by_a_module_fixture, cache_dir):
    assert cache_seen_by_a_module_fixture == str(cache_dir) == os.environ["DISTNAV_CACHE"]
    assert "pytest" in str(cache_dir) and not str(cache_dir).startswith(os.path.expanduser("~/.cache"))
