"""Per-space colours: a space's :class:`Style` drawn from its palette, and shared colour lists."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from distnav.world.layout.mesh import rgb
from distnav.world.layout.schema import PaletteConfig


# --------------------------------------------------------------------------------------------
# Per-space colours
# --------------------------------------------------------------------------------------------
@dataclass
class Style:
    """A space's colours (floats 0–1), drawn from its palette with a small per-space variation."""

    wall: np.ndarray
    floor: np.ndarray
    floor_alt: np.ndarray
    pattern: str
    tile: float
    trim: np.ndarray
    accent: np.ndarray
    wood: np.ndarray
    metal: np.ndarray
    upholstery: list[np.ndarray]
    """Seat colours furniture picks from."""


BOOK_COLOURS = [rgb(c) for c in ((150, 30, 30), (30, 60, 130), (30, 100, 60), (200, 160, 40), (230, 230, 220),
                                   (40, 40, 40), (120, 60, 120), (200, 90, 30), (90, 140, 180), (160, 150, 120))]
POSTER_COLOURS = [rgb(c) for c in ((230, 70, 60), (40, 120, 200), (250, 200, 50), (60, 170, 100), (240, 240, 235),
                                     (30, 30, 40), (240, 130, 40), (140, 80, 170), (0, 160, 170))]
GREENS = [rgb(c) for c in ((52, 110, 48), (70, 130, 60), (40, 90, 50), (90, 140, 70))]


def style(palette: PaletteConfig, rng: np.random.Generator) -> Style:
    def vary(colour: Sequence[int], amount: float = 0.03) -> np.ndarray:
        return np.clip(rgb(colour) * (1 + rng.uniform(-amount, amount)) + rng.uniform(-0.01, 0.01, 3), 0, 1)

    accent = vary(palette.accent)
    floor_alt = palette.floor_alt if palette.floor_alt is not None else tuple(int(v * 0.85) for v in palette.floor)
    return Style(
        wall=vary(palette.wall), floor=vary(palette.floor), floor_alt=vary(floor_alt),
        pattern=palette.floor_pattern, tile=palette.tile, trim=vary(palette.trim), accent=accent,
        wood=vary(palette.wood), metal=vary(palette.metal),
        upholstery=[accent, accent * 0.65, rgb((78, 80, 86)), rgb((44, 44, 50)), np.clip(accent * 0.5 + 0.35, 0, 1)],
    )
