"""Furniture groups (desks, tables and chairs, shelves, sofas, plants, ...) and each space kind's menu of them."""

from __future__ import annotations

from typing import Callable

import numpy as np

from distnav.world.layout.mesh import MeshBuilder, rgb
from distnav.world.layout.style import BOOK_COLOURS, GREENS, POSTER_COLOURS, Style


# --------------------------------------------------------------------------------------------
# Furniture (paper Fig. 8: tables and chairs, trash cans, office chairs — and the rest of an office)
# Each factory builds one group in a local frame: centred on x = 0, standing on z = 0, its back
# (the side that goes against a wall) towards +y and its front towards -y.
# --------------------------------------------------------------------------------------------
def _chair(rng: np.random.Generator, seat: np.ndarray, frame: np.ndarray) -> MeshBuilder:
    b = MeshBuilder()
    s, h, leg = 0.44, 0.46, 0.03
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (s / 2 - 0.025), sy * (s / 2 - 0.025)
            b.box((x - leg / 2, y - leg / 2, 0.0), (x + leg / 2, y + leg / 2, h - 0.04), frame)
    b.box((-s / 2, -s / 2, h - 0.04), (s / 2, s / 2, h), seat)
    for sx in (-1, 1):
        x = sx * (s / 2 - 0.025)
        b.box((x - leg / 2, s / 2 - 0.04, h), (x + leg / 2, s / 2 - 0.01, h + 0.42), frame)
    b.box((-s / 2 + 0.005, s / 2 - 0.045, h + 0.18), (s / 2 - 0.005, s / 2 - 0.005, h + 0.42), seat)
    return b


def _office_chair(rng: np.random.Generator, seat: np.ndarray, frame: np.ndarray) -> MeshBuilder:
    b = MeshBuilder()
    dark = rgb((28, 28, 30))
    phase = rng.uniform(0, 2 * np.pi)
    for k in range(5):
        arm = MeshBuilder()
        arm.box((0.04, -0.025, 0.05), (0.3, 0.025, 0.09), frame)
        arm.box((0.26, -0.02, 0.0), (0.31, 0.02, 0.05), dark)
        b.add(arm, yaw=phase + 2 * np.pi * k / 5)
    b.cylinder(0.0, 0.0, 0.045, 0.095, 0.07, frame, segments=8)
    b.cylinder(0.0, 0.0, 0.095, 0.43, 0.028, rgb((150, 150, 155)), segments=8)
    b.box((-0.24, -0.23, 0.43), (0.24, 0.23, 0.51), seat)
    b.box((-0.03, 0.2, 0.46), (0.03, 0.245, 0.64), frame)
    b.box((-0.22, 0.215, 0.6), (0.22, 0.28, 1.02), seat)
    if rng.random() < 0.6:
        for sx in (-1, 1):
            b.box((sx * 0.25 - 0.015, -0.05, 0.51), (sx * 0.25 + 0.015, 0.1, 0.66), frame)
            b.box((sx * 0.25 - 0.035, -0.12, 0.66), (sx * 0.25 + 0.035, 0.14, 0.69), dark)
    return b


def _seating(rng: np.random.Generator, st: Style) -> Callable[[], MeshBuilder]:
    """A factory of matching chairs for one group (all the same model and colour)."""
    seat = st.upholstery[int(rng.integers(len(st.upholstery)))]
    if rng.random() < 0.45:
        return lambda: _office_chair(rng, seat, st.metal)
    frame = st.metal if rng.random() < 0.6 else st.wood * 0.7
    seat = seat if rng.random() < 0.7 else st.wood
    return lambda: _chair(rng, seat, frame)


def _table(b: MeshBuilder, w: float, d: float, top: np.ndarray, legs: np.ndarray, height: float = 0.75) -> None:
    b.box((-w / 2, -d / 2, height - 0.03), (w / 2, d / 2, height), top)
    leg = 0.05
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (w / 2 - 0.05 - leg / 2), sy * (d / 2 - 0.05 - leg / 2)
            b.box((x - leg / 2, y - leg / 2, 0.0), (x + leg / 2, y + leg / 2, height - 0.03), legs)


def _table_group(rng: np.random.Generator, st: Style) -> MeshBuilder:
    """A meeting table with chairs along its long sides (and sometimes its ends)."""
    b = MeshBuilder()
    w, d = float(rng.choice([1.2, 1.4, 1.6, 1.8, 2.0, 2.4])), float(rng.choice([0.8, 0.9, 1.0]))
    _table(b, w, d, st.wood, st.metal if rng.random() < 0.6 else st.wood * 0.8)
    chair = _seating(rng, st)
    n = max(1, int(w // 0.65))
    for side in (-1, 1):
        for i in range(n):
            if rng.random() < 0.15:
                continue
            x = (i + 0.5) * w / n - w / 2 + rng.uniform(-0.04, 0.04)
            y = side * (d / 2 + 0.16 + rng.uniform(-0.04, 0.3))
            b.add(chair(), yaw=(0.0 if side > 0 else np.pi) + rng.uniform(-0.15, 0.15), offset=(x, y, 0.0))
    if w >= 1.6:
        for side in (-1, 1):
            if rng.random() < 0.4:
                x = side * (w / 2 + 0.16 + rng.uniform(0.0, 0.25))
                b.add(chair(), yaw=-side * np.pi / 2 + rng.uniform(-0.15, 0.15), offset=(x, 0.0, 0.0))
    return b


def _round_table_group(rng: np.random.Generator, st: Style) -> MeshBuilder:
    b = MeshBuilder()
    r = rng.uniform(0.45, 0.6)
    b.cylinder(0.0, 0.0, 0.0, 0.03, 0.25, st.metal, segments=10)
    b.cylinder(0.0, 0.0, 0.03, 0.72, 0.04, st.metal, segments=8)
    b.cylinder(0.0, 0.0, 0.72, 0.75, r, st.wood, segments=16)
    chair = _seating(rng, st)
    k = int(rng.integers(2, 5))
    phase = rng.uniform(0, 2 * np.pi)
    for i in range(k):
        a = phase + 2 * np.pi * i / k + rng.uniform(-0.2, 0.2)
        dist = r + 0.12 + rng.uniform(0.0, 0.25)
        b.add(chair(), yaw=a - np.pi / 2, offset=(dist * np.cos(a), dist * np.sin(a), 0.0))
    return b


def _desk(b: MeshBuilder, rng: np.random.Generator, st: Style, w: float, d: float) -> None:
    """A desk with side panels, a modesty panel, a drawer pedestal, a monitor and a keyboard."""
    h = 0.74
    top = st.wood
    body = st.wood * 0.85 if rng.random() < 0.5 else st.metal
    b.box((-w / 2, -d / 2, h - 0.03), (w / 2, d / 2, h), top)
    for sx in (-1, 1):
        x = sx * (w / 2 - 0.015)
        b.box((x - 0.015, -d / 2 + 0.03, 0.0), (x + 0.015, d / 2 - 0.02, h - 0.03), body)
    b.box((-w / 2 + 0.03, d / 2 - 0.06, 0.3), (w / 2 - 0.03, d / 2 - 0.04, h - 0.03), body)
    side = 1 if rng.random() < 0.5 else -1
    px0, px1 = sorted((side * (w / 2 - 0.035), side * (w / 2 - 0.45)))
    b.box((px0, -d / 2 + 0.06, 0.0), (px1, d / 2 - 0.08, 0.62), body)
    for k in range(3):
        z0 = 0.04 + k * 0.195
        b.box((px0 + 0.01, -d / 2 + 0.05, z0), (px1 - 0.01, -d / 2 + 0.06, z0 + 0.18), body * 1.1)
        m = 0.5 * (px0 + px1)
        b.box((m - 0.06, -d / 2 + 0.035, z0 + 0.13), (m + 0.06, -d / 2 + 0.05, z0 + 0.15), rgb((170, 170, 170)))
    dark, screen = rgb((30, 30, 32)), rgb((40, 60, 96)) * rng.uniform(0.7, 1.3)
    for mx in ([0.0] if rng.random() < 0.7 or w < 1.4 else [-0.3, 0.3]):
        mx += rng.uniform(-0.1, 0.1)
        b.box((mx - 0.1, 0.05, h), (mx + 0.1, 0.25, h + 0.015), dark)
        b.box((mx - 0.02, 0.17, h + 0.015), (mx + 0.02, 0.2, h + 0.16), dark)
        b.box((mx - 0.28, 0.12, h + 0.12), (mx + 0.28, 0.16, h + 0.46), dark)
        b.box((mx - 0.26, 0.112, h + 0.14), (mx + 0.26, 0.12, h + 0.44), np.clip(screen, 0, 1), skip=("+y",))
    kx = rng.uniform(-0.1, 0.1)
    b.box((kx - 0.22, -0.2, h), (kx + 0.22, -0.05, h + 0.02), rgb((60, 60, 64)))
    if rng.random() < 0.6:  # papers
        px = rng.uniform(-w / 2 + 0.15, w / 2 - 0.35)
        b.box((px, -d / 2 + 0.08, h), (px + 0.21, -d / 2 + 0.38, h + 0.01), rgb((240, 240, 236)))


def _desk_station(rng: np.random.Generator, st: Style) -> MeshBuilder:
    """A desk against a wall with an office chair in front of it."""
    b = MeshBuilder()
    w, d = float(rng.choice([1.2, 1.4, 1.6])), float(rng.choice([0.7, 0.8]))
    _desk(b, rng, st, w, d)
    seat = st.upholstery[int(rng.integers(len(st.upholstery)))]
    b.add(_office_chair(rng, seat, st.metal), yaw=np.pi + rng.uniform(-0.5, 0.5),
          offset=(rng.uniform(-0.2, 0.2), -d / 2 - rng.uniform(0.05, 0.4), 0.0))
    return b


def _desk_island(rng: np.random.Generator, st: Style) -> MeshBuilder:
    """Two or four desks back to back with a divider panel, each with its chair."""
    b = MeshBuilder()
    w, d = float(rng.choice([1.2, 1.4])), 0.7
    columns = [0.0] if rng.random() < 0.5 else [-w / 2, w / 2]
    for x in columns:
        for yaw, y in ((0.0, -d / 2 - 0.02), (np.pi, d / 2 + 0.02)):
            station = _desk_station(rng, st)
            b.add(station, yaw=yaw, offset=(x, y, 0.0))
    span = w * len(columns)
    b.box((-span / 2, -0.02, 0.0), (span / 2, 0.02, 1.15), st.accent * 0.6 + 0.25)
    return b


def _bookshelf(rng: np.random.Generator, st: Style) -> MeshBuilder:
    b = MeshBuilder()
    w, d, h, t = float(rng.choice([0.8, 1.0, 1.2])), rng.uniform(0.3, 0.4), rng.uniform(1.8, 2.1), 0.02
    frame = st.wood if rng.random() < 0.7 else rgb((225, 225, 220))
    b.box((-w / 2, -d / 2, 0.0), (-w / 2 + t, d / 2, h), frame)
    b.box((w / 2 - t, -d / 2, 0.0), (w / 2, d / 2, h), frame)
    b.box((-w / 2 + t, -d / 2, h - t), (w / 2 - t, d / 2, h), frame)
    b.box((-w / 2 + t, d / 2 - 0.01, 0.0), (w / 2 - t, d / 2, h - t), frame * 0.8)
    b.box((-w / 2 + t, -d / 2 + 0.02, 0.0), (w / 2 - t, d / 2 - 0.01, 0.08), frame * 0.7)
    shelves = int(rng.integers(4, 6))
    levels = np.linspace(0.08, h - t, shelves + 1)
    for k, (z_lo, z_hi) in enumerate(zip(levels[:-1], levels[1:])):
        if 0 < k:
            b.box((-w / 2 + t, -d / 2 + 0.01, z_lo - t), (w / 2 - t, d / 2 - 0.01, z_lo), frame)
        gap = z_hi - z_lo - (t if k < shelves - 1 else 0.0)
        fill = rng.uniform(0.3, 1.0)
        x = -w / 2 + t + 0.01
        while x < -w / 2 + t + (w - 2 * t) * fill - 0.03:
            if rng.random() < 0.06:
                x += rng.uniform(0.05, 0.15)
                continue
            bw = rng.uniform(0.02, 0.06)
            colour = BOOK_COLOURS[int(rng.integers(len(BOOK_COLOURS)))] * rng.uniform(0.8, 1.1)
            b.box((x, -d / 2 + 0.03 + rng.uniform(0, 0.03), z_lo), (x + bw, d / 2 - 0.03, z_lo + gap * rng.uniform(0.6, 0.9)),
                  np.clip(colour, 0, 1), skip=("-z", "+y"))
            x += bw + 0.002
    return b


def _cabinet(rng: np.random.Generator, st: Style) -> MeshBuilder:
    """A tall two-door cabinet, a low sideboard, or a filing cabinet."""
    b = MeshBuilder()
    style = rng.choice(["tall", "low", "filing"])
    body = [st.metal * 1.6, st.wood, rgb((222, 220, 212))][int(rng.integers(3))]
    body = np.clip(body, 0, 1)
    handle = rgb((160, 160, 165))
    if style == "filing":
        w, d, h = 0.47, 0.62, float(rng.choice([0.72, 1.02, 1.32]))
        b.box((-w / 2, -d / 2 + 0.01, 0.0), (w / 2, d / 2, h), body)
        drawers = int(round(h / 0.33))
        for k in range(drawers):
            z0 = 0.03 + k * (h - 0.03) / drawers
            z1 = z0 + (h - 0.03) / drawers - 0.02
            b.box((-w / 2 + 0.015, -d / 2, z0), (w / 2 - 0.015, -d / 2 + 0.01, z1), body * 0.95, skip=("+y",))
            b.box((-0.07, -d / 2 - 0.02, z1 - 0.08), (0.07, -d / 2, z1 - 0.06), handle, skip=("+y",))
        return b
    w, d = float(rng.choice([0.8, 1.0, 1.2])), 0.45
    h = rng.uniform(1.8, 2.0) if style == "tall" else rng.uniform(0.75, 0.95)
    b.box((-w / 2, -d / 2 + 0.02, 0.0), (w / 2, d / 2, h), body)
    for sx in (-1, 1):
        x0, x1 = sorted((sx * 0.004, sx * (w / 2 - 0.01)))
        b.box((x0, -d / 2, 0.06), (x1, -d / 2 + 0.02, h - 0.02), body * 0.93, skip=("+y",))
        hx = sx * 0.04
        b.box((hx - 0.01, -d / 2 - 0.025, h / 2 - 0.08), (hx + 0.01, -d / 2, h / 2 + 0.08), handle, skip=("+y",))
    if style == "low" and rng.random() < 0.7:  # things on top
        for _ in range(int(rng.integers(1, 4))):
            x = rng.uniform(-w / 2 + 0.1, w / 2 - 0.25)
            colour = BOOK_COLOURS[int(rng.integers(len(BOOK_COLOURS)))]
            b.box((x, -0.12, h), (x + rng.uniform(0.08, 0.2), 0.15, h + rng.uniform(0.05, 0.3)), colour)
    return b


def _printer(rng: np.random.Generator, st: Style) -> MeshBuilder:
    b = MeshBuilder()
    grey, dark = rgb((214, 214, 210)), rgb((70, 72, 76))
    b.box((-0.32, -0.3, 0.0), (0.32, 0.32, 0.9), grey)
    b.box((-0.3, -0.28, 0.9), (0.3, 0.3, 1.02), dark)
    b.box((0.1, -0.33, 0.8), (0.3, -0.3, 0.88), rgb((40, 110, 60)), skip=("+y",))
    for k in range(3):
        b.box((-0.28, -0.31, 0.1 + k * 0.22), (0.28, -0.3, 0.28 + k * 0.22), grey * 0.92, skip=("+y",))
    return b


def _water_cooler(rng: np.random.Generator, st: Style) -> MeshBuilder:
    b = MeshBuilder()
    b.box((-0.16, -0.16, 0.0), (0.16, 0.16, 0.95), rgb((236, 236, 236)))
    b.box((-0.06, -0.17, 0.7), (0.06, -0.16, 0.8), rgb((50, 90, 170)), skip=("+y",))
    b.cylinder(0.0, 0.0, 0.95, 1.35, 0.13, rgb((150, 196, 232)), segments=10)
    b.cylinder(0.0, 0.0, 1.35, 1.4, 0.05, rgb((40, 90, 170)), segments=8)
    return b


def _trash_can(rng: np.random.Generator, st: Style) -> MeshBuilder:
    b = MeshBuilder()
    r, h = rng.uniform(0.14, 0.2), rng.uniform(0.35, 0.6)
    colour = [rgb((60, 60, 64)), rgb((40, 90, 160)), rgb((50, 120, 60)), rgb((170, 170, 170)), st.accent][
        int(rng.integers(5))
    ]
    b.cylinder(0.0, 0.0, 0.0, h, r, colour, segments=12, top=colour * 0.3)
    b.cylinder(0.0, 0.0, h - 0.03, h, r + 0.01, colour * 0.85, segments=12, top=colour * 0.3)
    return b


def _plant(rng: np.random.Generator, st: Style) -> MeshBuilder:
    b = MeshBuilder()
    r, h = rng.uniform(0.15, 0.22), rng.uniform(0.3, 0.45)
    pot = [rgb((176, 96, 60)), rgb((235, 235, 230)), rgb((70, 70, 74))][int(rng.integers(3))]
    b.cylinder(0.0, 0.0, 0.0, h, r, pot, segments=10, top=rgb((70, 50, 35)))
    z = h
    size = rng.uniform(0.28, 0.38)
    for _ in range(int(rng.integers(3, 5))):
        dz = rng.uniform(0.2, 0.35)
        green = GREENS[int(rng.integers(len(GREENS)))]
        b.cylinder(rng.uniform(-0.04, 0.04), rng.uniform(-0.04, 0.04), z, z + dz, size, green, segments=7,
                   phase=rng.uniform(0, np.pi))
        z += dz * 0.85
        size *= rng.uniform(0.6, 0.8)
    return b


def _sofa(rng: np.random.Generator, st: Style, w: float | None = None) -> MeshBuilder:
    b = MeshBuilder()
    w = float(rng.choice([1.6, 1.9, 2.2])) if w is None else w
    d = 0.85
    colour = st.upholstery[int(rng.integers(len(st.upholstery)))]
    dark = colour * 0.6
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (w / 2 - 0.06), sy * (d / 2 - 0.06)
            b.box((x - 0.03, y - 0.03, 0.0), (x + 0.03, y + 0.03, 0.1), dark)
    b.box((-w / 2, -d / 2, 0.1), (w / 2, d / 2, 0.4), colour * 0.85)
    b.box((-w / 2, d / 2 - 0.2, 0.4), (w / 2, d / 2, 0.86), colour)
    for sx in (-1, 1):
        x0, x1 = sorted((sx * w / 2, sx * (w / 2 - 0.18)))
        b.box((x0, -d / 2, 0.4), (x1, d / 2 - 0.2, 0.62), colour)
    n = 1 if w < 1.2 else (2 if w < 2.0 else 3)
    span = (w - 0.36 - 0.01 * (n + 1)) / n
    for k in range(n):
        x0 = -w / 2 + 0.185 + k * (span + 0.01)
        b.box((x0, -d / 2 + 0.02, 0.4), (x0 + span, d / 2 - 0.205, 0.5), np.clip(colour * 1.12, 0, 1))
    return b


def _lounge(rng: np.random.Generator, st: Style) -> MeshBuilder:
    """Sofas or armchairs around a coffee table on a rug."""
    b = MeshBuilder()
    rug = st.accent * 0.5 + 0.3
    b.quad((-1.4, -1.3, 0.004), (1.4, -1.3, 0.004), (1.4, 1.3, 0.004), (-1.4, 1.3, 0.004), np.clip(rug, 0, 1))
    b.quad((-1.2, -1.1, 0.006), (1.2, -1.1, 0.006), (1.2, 1.1, 0.006), (-1.2, 1.1, 0.006), np.clip(rug * 1.15, 0, 1))
    _table(b, 1.0, 0.55, st.wood * 0.8, st.wood * 0.6, height=0.42)
    b.add(_sofa(rng, st, 1.9), yaw=0.0, offset=(0.0, 0.85, 0.0))
    if rng.random() < 0.5:
        b.add(_sofa(rng, st, 1.9), yaw=np.pi, offset=(0.0, -0.85, 0.0))
    else:
        for x in (-0.5, 0.5):
            b.add(_sofa(rng, st, 0.9), yaw=np.pi + rng.uniform(-0.2, 0.2), offset=(x, -0.9, 0.0))
    return b


def _reception(rng: np.random.Generator, st: Style) -> MeshBuilder:
    """A reception counter with a desk and chair behind it."""
    b = MeshBuilder()
    w = rng.uniform(1.8, 2.4)
    b.box((-w / 2, -0.35, 0.0), (w / 2, -0.05, 1.05), st.accent * 0.7)
    b.box((-w / 2 - 0.03, -0.38, 1.05), (w / 2 + 0.03, -0.02, 1.08), st.wood)
    b.box((-w / 2, -0.05, 0.71), (w / 2, 0.45, 0.74), st.wood)
    for sx in (-1, 1):
        x = sx * (w / 2 - 0.02)
        b.box((x - 0.02, -0.05, 0.0), (x + 0.02, 0.45, 0.71), st.wood * 0.8)
    seat = st.upholstery[int(rng.integers(len(st.upholstery)))]
    b.add(_office_chair(rng, seat, st.metal), yaw=rng.uniform(-0.4, 0.4), offset=(rng.uniform(-0.3, 0.3), 0.75, 0.0))
    return b


def _bench(rng: np.random.Generator, st: Style) -> MeshBuilder:
    b = MeshBuilder()
    w = rng.uniform(1.2, 1.8)
    b.box((-w / 2, -0.21, 0.4), (w / 2, 0.21, 0.45), st.wood)
    for sx in (-1, 1):
        x = sx * (w / 2 - 0.1)
        b.box((x - 0.025, -0.18, 0.0), (x + 0.025, 0.18, 0.4), st.metal)
    return b


def _vending(rng: np.random.Generator, st: Style) -> MeshBuilder:
    b = MeshBuilder()
    body = [rgb((170, 30, 30)), rgb((30, 60, 140)), rgb((40, 40, 44))][int(rng.integers(3))]
    b.box((-0.45, -0.4, 0.0), (0.45, 0.4, 1.85), body)
    b.box((-0.4, -0.41, 0.6), (0.18, -0.4, 1.78), rgb((214, 226, 236)), skip=("+y",))
    for row in range(5):
        z = 0.68 + row * 0.22
        for col in range(4):
            x = -0.37 + col * 0.135
            colour = POSTER_COLOURS[int(rng.integers(len(POSTER_COLOURS)))]
            b.box((x, -0.415, z), (x + 0.1, -0.41, z + 0.14), colour, skip=("+y",))
    b.box((0.24, -0.41, 1.1), (0.4, -0.4, 1.5), rgb((30, 30, 30)), skip=("+y",))
    b.box((-0.35, -0.41, 0.15), (0.1, -0.4, 0.35), rgb((20, 20, 20)), skip=("+y",))
    return b


def _boxes(rng: np.random.Generator, st: Style) -> MeshBuilder:
    """A stack of cardboard boxes."""
    b = MeshBuilder()
    z = 0.0
    cardboard, tape = rgb((170, 128, 84)), rgb((200, 180, 140))
    for _ in range(int(rng.integers(1, 4))):
        w, d, h = rng.uniform(0.4, 0.6), rng.uniform(0.35, 0.5), rng.uniform(0.25, 0.45)
        x, y = rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05)
        b.box((x - w / 2, y - d / 2, z), (x + w / 2, y + d / 2, z + h), cardboard * rng.uniform(0.85, 1.05))
        b.box((x - 0.04, y - d / 2 - 0.002, z + h - 0.002), (x + 0.04, y + d / 2 + 0.002, z + h + 0.002), tape)
        z += h
    return b


def _loose_chair(rng: np.random.Generator, st: Style) -> MeshBuilder:
    """A chair left standing in the open, at any angle."""
    b = MeshBuilder()
    b.add(_seating(rng, st)(), yaw=rng.uniform(0, 2 * np.pi))
    return b


Factory = Callable[[np.random.Generator, Style], MeshBuilder]
MENUS: dict[str, list[tuple[Factory, float, str, int]]] = {
    # (factory, weight, placement, most per space): "wall" groups stand against a wall, "centre" in the open
    "room": [
        (_desk_station, 3.0, "wall", 99), (_bookshelf, 2.0, "wall", 99), (_cabinet, 2.0, "wall", 99),
        (_printer, 0.4, "wall", 1), (_trash_can, 0.5, "wall", 3), (_plant, 0.4, "wall", 2),
        (_water_cooler, 0.15, "wall", 1), (_boxes, 0.5, "wall", 3),
        (_table_group, 3.0, "centre", 99), (_desk_island, 2.0, "centre", 99), (_round_table_group, 1.2, "centre", 99),
        (_loose_chair, 0.8, "centre", 4), (_boxes, 0.3, "centre", 2), (_trash_can, 0.3, "centre", 1),
    ],
    "hall": [
        (_sofa, 1.5, "wall", 4), (_bench, 1.0, "wall", 4), (_plant, 1.5, "wall", 4), (_vending, 0.6, "wall", 1),
        (_water_cooler, 0.5, "wall", 1), (_trash_can, 1.0, "wall", 3), (_bookshelf, 0.6, "wall", 3),
        (_cabinet, 0.5, "wall", 3), (_lounge, 2.0, "centre", 2), (_round_table_group, 2.5, "centre", 99),
        (_reception, 0.5, "centre", 1), (_plant, 0.8, "centre", 3),
    ],
    "corridor": [
        (_bench, 1.5, "wall", 99), (_plant, 1.5, "wall", 4), (_trash_can, 1.0, "wall", 3), (_water_cooler, 0.5, "wall", 1),
        (_cabinet, 1.0, "wall", 99), (_vending, 0.4, "wall", 1), (_bookshelf, 0.8, "wall", 99), (_printer, 0.3, "wall", 1),
        (_boxes, 0.3, "wall", 2),
    ],
}
