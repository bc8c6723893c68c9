"""Things on walls: baseboards, door frames, posters, boards, pictures, windows, signs, clocks."""

from __future__ import annotations

import numpy as np

from distnav.world.layout.mesh import MeshBuilder, rgb
from distnav.world.layout.plan import SIDES, Rect, door_side, inner_floor, side_span
from distnav.world.layout.schema import Door, LayoutConfig
from distnav.world.layout.style import GREENS, POSTER_COLOURS, Style

DECOR_DEPTH = 0.03
"""The most that wall decor (posters, boards, frames, baseboards) sticks out of a wall, metres."""


# --------------------------------------------------------------------------------------------
# Things on walls: baseboards, door frames, posters, boards, pictures, windows
# --------------------------------------------------------------------------------------------
def _wall_box(b: MeshBuilder, inner: Rect, side: str, u0: float, u1: float, z0: float, z1: float,
              d0: float, d1: float, colour: np.ndarray) -> None:
    """A box on the inner face of ``side``: along the wall u0..u1, height z0..z1, depth d0..d1 into the room."""
    if side == "S":
        b.box((u0, inner.y0 + d0, z0), (u1, inner.y0 + d1, z1), colour, skip=("-y", "-z"))
    elif side == "N":
        b.box((u0, inner.y1 - d1, z0), (u1, inner.y1 - d0, z1), colour, skip=("+y", "-z"))
    elif side == "W":
        b.box((inner.x0 + d0, u0, z0), (inner.x0 + d1, u1, z1), colour, skip=("-x", "-z"))
    else:
        b.box((inner.x1 - d1, u0, z0), (inner.x1 - d0, u1, z1), colour, skip=("+x", "-z"))


def _door_frame(b: MeshBuilder, inner: Rect, side: str, door: Door, height: float, colour: np.ndarray) -> None:
    fw, depth = 0.07, 0.025
    _wall_box(b, inner, side, door.lo - fw, door.lo, 0.0, height, 0.0, depth, colour)
    _wall_box(b, inner, side, door.hi, door.hi + fw, 0.0, height, 0.0, depth, colour)
    _wall_box(b, inner, side, door.lo - fw, door.hi + fw, height, height + fw, 0.0, depth, colour)


def _decor_item(b: MeshBuilder, inner: Rect, side: str, kind: str, u0: float, u1: float, z0: float, z1: float,
                rng: np.random.Generator, st: Style) -> None:
    """Draw one decor item covering u0..u1 × z0..z1 of the wall face, at most DECOR_DEPTH deep."""
    box = lambda a0, a1, h0, h1, d, colour: _wall_box(b, inner, side, a0, a1, h0, h1, 0.0, d, colour)  # noqa: E731
    w, h = u1 - u0, z1 - z0
    if kind == "whiteboard":
        box(u0, u1, z0, z1, 0.015, rgb((186, 188, 194)))
        box(u0 + 0.03, u1 - 0.03, z0 + 0.03, z1 - 0.03, 0.02, rgb((246, 246, 244)))
        for _ in range(int(rng.integers(2, 7))):  # marker scribbles
            a = rng.uniform(u0 + 0.1, u1 - 0.4)
            hz = rng.uniform(z0 + 0.12, z1 - 0.12)
            ink = rgb([(30, 60, 160), (180, 30, 30), (30, 30, 30), (30, 130, 60)][int(rng.integers(4))])
            box(a, a + rng.uniform(0.15, 0.6), hz, hz + 0.02, 0.022, ink)
    elif kind == "poster":
        background = POSTER_COLOURS[int(rng.integers(len(POSTER_COLOURS)))]
        box(u0, u1, z0, z1, 0.012, background)
        box(u0 + 0.05, u1 - 0.05, z1 - 0.05 - 0.12 * h, z1 - 0.05, 0.016, st.accent if rng.random() < 0.5 else 1 - background)
        for _ in range(int(rng.integers(1, 4))):
            a0, a1 = sorted(rng.uniform(u0 + 0.05, u1 - 0.05, 2))
            h0, h1 = sorted(rng.uniform(z0 + 0.05, z1 - 0.2 * h, 2))
            if a1 - a0 > 0.05 and h1 - h0 > 0.05:
                box(a0, a1, h0, h1, 0.016, POSTER_COLOURS[int(rng.integers(len(POSTER_COLOURS)))])
    elif kind == "picture":
        frame = [rgb((40, 32, 26)), st.wood * 0.7, rgb((200, 190, 160))][int(rng.integers(3))]
        box(u0, u1, z0, z1, 0.02, frame)
        sky, ground = rgb((120, 170, 210)) * rng.uniform(0.8, 1.1), GREENS[int(rng.integers(len(GREENS)))] * 1.2
        horizon = z0 + 0.05 + (h - 0.1) * rng.uniform(0.3, 0.6)
        box(u0 + 0.05, u1 - 0.05, horizon, z1 - 0.05, 0.025, np.clip(sky, 0, 1))
        box(u0 + 0.05, u1 - 0.05, z0 + 0.05, horizon, 0.025, np.clip(ground, 0, 1))
        c = rng.uniform(u0 + 0.15, u1 - 0.15)
        box(c - 0.06, c + 0.06, horizon, horizon + rng.uniform(0.08, 0.25), 0.027, rgb((90, 70, 60)))
    elif kind == "noticeboard":
        box(u0, u1, z0, z1, 0.015, st.wood * 0.75)
        box(u0 + 0.04, u1 - 0.04, z0 + 0.04, z1 - 0.04, 0.02, rgb((186, 142, 92)))
        papers = [rgb(c) for c in ((245, 245, 240), (250, 240, 140), (250, 190, 200), (180, 220, 250))]
        for _ in range(int(rng.integers(4, 10))):
            pw, ph = rng.uniform(0.12, 0.25), rng.uniform(0.15, 0.3)
            a = rng.uniform(u0 + 0.06, max(u0 + 0.07, u1 - 0.06 - pw))
            hz = rng.uniform(z0 + 0.06, max(z0 + 0.07, z1 - 0.06 - ph))
            box(a, min(a + pw, u1 - 0.05), hz, min(hz + ph, z1 - 0.05), 0.024, papers[int(rng.integers(len(papers)))])
    elif kind == "window":
        white = rgb((236, 236, 232))
        box(u0, u1, z0, z1, 0.02, white)
        glass = rgb((160, 196, 222)) * rng.uniform(0.9, 1.05)
        panes = max(1, int(round(w / 0.7)))
        pw = (w - 0.06 * (panes + 1)) / panes
        for k in range(panes):
            a = u0 + 0.06 + k * (pw + 0.06)
            box(a, a + pw, z0 + 0.06, z1 - 0.06, 0.025, np.clip(glass, 0, 1))
        box(u0 - 0.03, u1 + 0.03, z0 - 0.04, z0, 0.03, white)  # sill
    elif kind == "sign":
        box(u0, u1, z0, z1, 0.015, st.accent)
        box(u0 + 0.04, u1 - 0.04, z0 + 0.5 * h - 0.015, z0 + 0.5 * h + 0.015, 0.02, rgb((245, 245, 245)))
    elif kind == "clock":
        box(u0, u1, z0, z1, 0.02, rgb((30, 30, 30)))
        box(u0 + 0.03, u1 - 0.03, z0 + 0.03, z1 - 0.03, 0.025, rgb((245, 245, 240)))
        m = 0.5 * (u0 + u1)
        box(m - 0.008, m + 0.008, z0 + 0.5 * h, z1 - 0.06, 0.028, rgb((20, 20, 20)))


_DECOR = {
    # kind: (width range, height range, bottom range) in metres
    "whiteboard": ((1.2, 1.8), (0.9, 1.1), (0.9, 1.0)),
    "poster": ((0.45, 0.7), (0.6, 0.9), (1.1, 1.35)),
    "picture": ((0.5, 1.0), (0.4, 0.7), (1.3, 1.5)),
    "noticeboard": ((0.9, 1.4), (0.6, 0.9), (1.0, 1.2)),
    "window": ((1.0, 2.0), (1.1, 1.3), (0.9, 0.9)),
    "sign": ((0.3, 0.5), (0.12, 0.18), (1.6, 1.7)),
    "clock": ((0.3, 0.3), (0.3, 0.3), (1.85, 1.9)),
}
_DECOR_WEIGHTS: dict[str, dict[str, float]] = {
    "room": {"whiteboard": 3, "poster": 3, "picture": 2, "noticeboard": 2, "clock": 0.5},
    "corridor": {"poster": 3, "picture": 2, "noticeboard": 2, "sign": 2},
    "hall": {"picture": 3, "poster": 2, "noticeboard": 1, "sign": 1, "clock": 0.5},
}
_DECOR_RATE = {"none": 0.0, "some": 0.3, "many": 0.6}
"""Decor items per metre of wall."""


def decorate(b: MeshBuilder, layout: LayoutConfig, si: int, doors: list[Door], blocked: dict[str, list],
              st: Style, rng: np.random.Generator) -> None:
    """Baseboards and door frames, then windows on outside walls and posters/boards on the others.

    ``blocked[side]`` lists (u0, u1, top) spans of furniture standing against that side.
    """
    space = layout.spaces[si]
    t = layout.wall_thickness
    inner = inner_floor(space, t)
    my_doors = [d for d in doors if si in d.spaces]
    for side in SIDES:
        lo, hi = side_span(inner, side)
        gaps = sorted((d.lo - 0.07, d.hi + 0.07) for d in my_doors if door_side(d, space) == side)
        u = lo
        for g0, g1 in gaps + [(hi, hi)]:
            if g0 - u > 0.01:
                _wall_box(b, inner, side, u, g0, 0.0, 0.08, 0.0, 0.012, st.trim)
            u = g1
    for d in my_doors:
        if d.kind == "opening":  # a junction has no frame and no room-number plate
            continue
        side = door_side(d, space)
        _door_frame(b, inner, side, d, layout.door_height, st.trim)
        if space.kind == "corridor" and layout.door_height + 0.4 < layout.wall_height:  # a room-number plate
            _decor_item(b, inner, side, "sign", d.at - 0.18, d.at + 0.18, layout.door_height + 0.15,
                        layout.door_height + 0.3, rng, st)
    if space.decor == "none":
        return

    def outside(side: str, u: float) -> bool:
        """Whether the wall at ``u`` on ``side`` faces the outside of the building."""
        x0, y0, x1, y1 = space.box
        probe = {"S": (u, y0 - t), "N": (u, y1 + t), "W": (x0 - t, u), "E": (x1 + t, u)}[side]
        return not any(Rect(*s.box).contains(*probe) for s in layout.spaces)

    ceiling = min(2.2, layout.wall_height - 0.2)
    for side in SIDES:
        lo, hi = side_span(inner, side)
        taken = [(d.lo - 0.35, d.hi + 0.35) for d in my_doors if door_side(d, space) == side]
        tall = [(u0, u1, top) for u0, u1, top in blocked.get(side, [])]
        length = hi - lo
        wanted = rng.poisson(length * _DECOR_RATE[space.decor])
        windows = space.kind != "corridor" and outside(side, 0.5 * (lo + hi))
        kinds = list(_DECOR_WEIGHTS[space.kind])
        weights = np.array([_DECOR_WEIGHTS[space.kind][k] for k in kinds], dtype=float)
        plan = ["window"] * int(length // 2.6) if windows else []
        plan += [kinds[i] for i in rng.choice(len(kinds), size=wanted, p=weights / weights.sum())]
        for kind in plan:
            (w0, w1), (h0, h1), (z0, z1) = _DECOR[kind]
            for _ in range(12):
                w, h, z = rng.uniform(w0, w1), rng.uniform(h0, h1), rng.uniform(z0, z1)
                top = min(z + h, ceiling + (0.3 if kind == "window" else 0.0), layout.wall_height - 0.1)
                if top - z < 0.1 or length - 0.6 < w:
                    continue
                u0 = rng.uniform(lo + 0.3, hi - 0.3 - w)
                u1 = u0 + w
                if any(u0 < b1 + 0.15 and b0 < u1 + 0.15 for b0, b1 in taken):
                    continue
                if any(u0 < f1 and f0 < u1 and z < ftop + 0.1 for f0, f1, ftop in tall):
                    continue
                if kind == "window" and not (outside(side, u0) and outside(side, u1)):
                    continue
                _decor_item(b, inner, side, kind, u0, u1, z, top, rng, st)
                taken.append((u0, u1))
                break
