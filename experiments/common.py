"""What the study scripts (reproduce, scaling, precision, distributed) share: the image size they train at,
their stages and the loop that runs them, and the settings a profile stands for."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable, Mapping, Sequence

from distnav.train_config import PROFILES, TrainConfig, setting

RESOLUTION = 64
"""The image size (pixels a side) every study trains at unless told otherwise: the CPU profile's (the paper's
is 256, which the precision study measures once)."""
STAGES = ("train", "db", "evaluate", "curve", "report")
"""Every stage a study has, in the order they run (a study without curves has no 'curve')."""
SELECTORS = {"paper": "embedding"}
"""`distnav build-db --selector` of a profile's regional runs: the paper's selectors classify the database
embeddings; every other profile lets the fine-tuned CNN selector compete (:data:`DEFAULT_SELECTOR`)."""
DEFAULT_SELECTOR = "auto"


def selector_of(profile: str) -> str:
    """The ``--selector`` that `build-db` is given for a run of ``profile`` (:data:`SELECTORS`)."""
    return SELECTORS.get(profile, DEFAULT_SELECTOR)


def profile_settings(profile: str) -> dict:
    """Every key any profile sets (distnav.train_config.PROFILES), at the value ``profile`` gives it:
    its own values over TrainConfig's defaults. → {key: value}, keys in PROFILES' order."""
    keys = list(dict.fromkeys(k for values in PROFILES.values() for k in values))
    defaults = TrainConfig()
    return {k: PROFILES[profile].get(k, setting(defaults, k)) for k in keys}


def run_stages(stages: Sequence[str], steps: Mapping[str, Callable[[], object]]) -> None:
    """Run each of ``steps`` (stage → what it does) that ``stages`` names, in :data:`STAGES` order."""
    for stage in STAGES:
        if stage in stages and stage in steps:
            steps[stage]()


def exit_status(script: str, work: Callable[[], object]) -> int:
    """``work()``, stopped by the first distnav command that fails: → its exit status, after one line naming
    ``script`` and the status (0: everything ran)."""
    try:
        work()
    except subprocess.CalledProcessError as err:
        print(f"{script}: a step failed with exit status {err.returncode}", file=sys.stderr)
        return err.returncode
    return 0
