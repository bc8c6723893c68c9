"""``RUN/selector.pt``: the kept selector, its held-out scores and the database it was fit on."""

from __future__ import annotations

from pathlib import Path

import torch

from distnav.errors import DistnavError
from distnav.io import atomic_write, estimate_bytes, save_torch
from distnav.nav.selector.base import RegionSelector
from distnav.nav.selector.kinds import SELECTOR_CLASSES
from distnav.nav.selector.scoring import SelectorReport
from distnav.runs import check_provenance

SELECTOR_FORMAT = "distnav-selector-v1"


def save_selector(path: Path, report: SelectorReport, database_attrs: dict) -> Path:
    """Write the kept selector, its held-out scores and the database it was fit on (atomically)."""
    payload = {
        "format": SELECTOR_FORMAT,
        "kind": report.selector.kind,
        "region_names": report.region_names,
        "state": report.selector.state(),
        "report": report.to_dict(),
        "database": {k: database_attrs[k] for k in ("scene_hash", "encoder_sha256") if k in database_attrs},
    }
    atomic_write(Path(path), lambda tmp: save_torch(payload, tmp), size=estimate_bytes(payload), what="selector")
    return Path(path)


def load_selector(path: Path, scene_hash: str | None = None, encoder_sha256: str | None = None) -> RegionSelector:
    """Read ``selector.pt``; refuse one fit for another scene or on another encoder's embeddings."""
    path = Path(path)
    if not path.is_file():
        raise DistnavError(f"{path}: no selector (run `distnav build-db --run {path.parent}` first)")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        raise DistnavError(
            f"{path}: not a readable distnav selector ({type(err).__name__}); "
            f"rerun `distnav build-db --run {path.parent}`"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != SELECTOR_FORMAT:
        raise DistnavError(f"{path}: not a distnav selector file (format {SELECTOR_FORMAT} expected)")
    check_provenance(path, payload.get("database", {}), scene_hash, encoder_sha256)
    kind = payload.get("kind")
    cls = SELECTOR_CLASSES.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise DistnavError(f"{path}: unknown selector kind {payload.get('kind')!r}")
    selector = cls.from_state(payload["region_names"], payload["state"])
    selector.report = payload.get("report", {})
    return selector
