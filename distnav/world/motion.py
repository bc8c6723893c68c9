"""Continuous motion: a pose (x, y, θ) moved by noisy forward and turn commands, stopped at contact, with odometry.

The lattice (:mod:`distnav.world.grid`) moves a pose to the next cell or the next of four headings, exactly, and a
blocked move does nothing. A wheeled base does neither: it over- and under-shoots, slips sideways, turns a little
while it drives and drives a little while it turns, and its wheel odometry reports all that with an error of its
own. :class:`Motion` is that robot, on the same free-space raster the lattice was cut from:

* **Commands.** Forward by the task's ``step``, or a turn by its ``turn_deg``, each perturbed by a
  :class:`NoiseModel`, scaled by a ``multiplier`` (habitat-sim's ``noise_multiplier``: 0 is noiseless, 0.5 the
  Habitat Challenge 2020's setting, 2 twice the figures). Every draw is a normal truncated at 3 σ, as in habitat-sim;
  a forward always covers at least 5 % of its step and a turn at least 5 % of its angle.
* **Contact, no sliding.** The centre moves along the straight segment of the command in samples of the raster's
  resolution; the first sample where the robot's disc would touch an obstacle (or leave the floor) ends the move
  at the sample before, and counts a hit. Nothing slides along the wall: Kadian et al. 2020 (*Sim2Real
  Predictivity*) found simulation predicts the real robot far better so. A turn never collides (the disc is round);
  its slip does, by the same rule.
* **Odometry.** What the wheels report of the motion that happened, in the robot's frame before it
  (x forward, y left, θ): a forward's distance along the heading and every heading change, each with a Gaussian
  error of the model's ``odometry`` figures; a move that stopped at contact reports the part it made. The wheels
  cannot see the body slip sideways or a turn drift (a differential drive makes neither): those read as zero, and
  dead reckoning drifts by them.
* **Seeded.** Every draw comes from the generator given, so the same seed walks the same walk.

With the ``none`` model a command lands exactly on the lattice's pose (forward to the next cell along a lattice
heading, turns by exactly ``turn_deg``); a forward the lattice blocks moves to contact instead of not at all.

The models (:data:`NOISE_MODELS`), per command at multiplier 1:

* ``gaussian`` — RoboTHOR's motion noise (``movementGaussianSigma`` 0.005 m on its 0.25 m moves, along and across:
  2 % of the step; ``rotateGaussianSigma`` 0.5° on its 90° turns), as fractions of this task's step and turn: no bias.
  Odometry: σ 1 % of the distance moved and 0.5° a turn.
* ``robot`` — PyRobot's LoCoBot with its ILQR controller, the figures habitat-sim ships (``pyrobot_noisy_controls``,
  means and variances in metres and radians per command, applied whatever the command's size, as habitat-sim does):
  a forward overshoots 1.4 cm (σ 7.7 cm), drifts 0.9 cm to the right (σ 7.1 cm) and turns 0.46° left (σ 3.6°); a
  turn over-turns 1.3° (σ 6.3°) and slips 0.3 cm forward and sideways (σ 4.5 and 5.5 cm). Systematic: the means
  add up, walk after walk. Odometry: σ 2 % of the distance moved, 1° a turn and 1° per metre driven (wheel slip).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from distnav.config import ACTUATION_NOISE, EnvOptions
from distnav.errors import ConfigError
from distnav.world.grid import FORWARD, LEFT, RASTER_RES, RIGHT, Grid



@dataclass(frozen=True)
class Gaussian:
    """A normal draw (mean, σ), truncated at 3 σ; the unit is the field's (see :class:`NoiseModel`)."""

    mean: float = 0.0
    sigma: float = 0.0


@dataclass(frozen=True)
class NoiseModel:
    """What one command does besides what it was asked (see the module docstring). Along/across/slip figures are in
    metres, or in fractions of the step where ``relative``; angles in radians, or fractions of the turn where
    ``relative``."""

    name: str
    relative: bool
    """Figures are fractions of the task's step and turn (gaussian), or absolute metres and radians (robot)."""
    forward_along: Gaussian = Gaussian()
    """Distance added to a forward (positive: overshoot)."""
    forward_across: Gaussian = Gaussian()
    """Sideways slip of a forward (positive: to the left)."""
    forward_turn: Gaussian = Gaussian()
    """Heading change of a forward (positive: counterclockwise)."""
    turn_angle: Gaussian = Gaussian()
    """Angle added to a turn, in the turn's direction (positive: over-turn)."""
    turn_along: Gaussian = Gaussian()
    """Forward slip of a turn."""
    turn_across: Gaussian = Gaussian()
    """Sideways slip of a turn."""
    odometry_distance: float = 0.0
    """σ of the odometry's error in each of x and y, a fraction of the distance moved."""
    odometry_turn: float = 0.0
    """σ of the odometry's heading error for a turn, radians."""
    odometry_drive: float = 0.0
    """σ of the odometry's heading error per metre driven, radians."""


def _var(mean: float, variance: float) -> Gaussian:
    return Gaussian(mean, math.sqrt(variance))


NOISE_MODELS: dict[str, NoiseModel] = {
    "none": NoiseModel("none", relative=True),
    "gaussian": NoiseModel(
        "gaussian", relative=True, forward_along=Gaussian(0.0, 0.02), forward_across=Gaussian(0.0, 0.02),
        turn_angle=Gaussian(0.0, 0.5 / 90.0), odometry_distance=0.01, odometry_turn=math.radians(0.5)),
    # habitat-sim's pyrobot_noise_models["LoCoBot"].ILQR: (mean, variance) of (along, across) and of the rotation.
    # Its lateral axis is the robot's right (+x of a camera looking down −z), its rotations counterclockwise.
    "robot": NoiseModel(
        "robot", relative=False, forward_along=_var(0.014, 0.006), forward_across=_var(-0.009, 0.005),
        forward_turn=_var(0.008, 0.004), turn_angle=_var(0.023, 0.012), turn_along=_var(0.003, 0.002),
        turn_across=_var(-0.003, 0.003), odometry_distance=0.02, odometry_turn=math.radians(1.0),
        odometry_drive=math.radians(1.0)),
}
"""The actuation noise models by name (``--actuation-noise``; their names are distnav.config.ACTUATION_NOISE); see the
module docstring for their sources."""
assert tuple(NOISE_MODELS) == ACTUATION_NOISE
TRUNCATE = 3.0
"""Every draw is truncated at this many σ (habitat-sim's truncation)."""
LEAST = 0.05
"""A forward covers at least this share of its step, a turn at least this share of its angle (habitat-sim's)."""


def noise_model(name: str, where: str = "actuation_noise") -> NoiseModel:
    """The model named ``name``, or one ConfigError naming the choices."""
    if name not in NOISE_MODELS:
        raise ConfigError(f"{where}: {name!r} is not one of {', '.join(map(repr, NOISE_MODELS))}")
    return NOISE_MODELS[name]


def check_motion(motion: str, actuation_noise: str, multiplier: float, where: str = "") -> None:
    """Refuse an unknown motion or noise model, a bad multiplier, or noise on the lattice: one ConfigError
    (:meth:`distnav.config.EnvOptions.validate`, the one check)."""
    EnvOptions(motion=motion, actuation_noise=actuation_noise, noise_multiplier=multiplier).validate(where)


def wrap(theta: float) -> float:
    """An angle in radians → [0, 2π)."""
    return float(theta % (2.0 * math.pi))


@dataclass
class Step:
    """What one command did: the new pose, whether it stopped at contact, and the odometry's reading of it."""

    pose: tuple[float, float, float]
    hit: bool
    odometry: tuple[float, float, float]
    """(dx forward, dy left, dθ) in the robot's frame before the command, as the wheels measured it."""
    moved: tuple[float, float, float]
    """The same, as it truly happened."""


class Motion:
    """A robot's continuous motion on ``grid``'s free space (see the module docstring)."""

    def __init__(self, grid: Grid, step: float, turn_deg: float, noise: str | NoiseModel = "none",
                 multiplier: float = 1.0):
        self.grid = grid
        self.step_length = float(step)
        self.turn = math.radians(turn_deg)
        check_motion("continuous", "none" if isinstance(noise, NoiseModel) else noise, multiplier)
        self.noise = noise if isinstance(noise, NoiseModel) else NOISE_MODELS[noise]
        self.multiplier = float(multiplier)

    # ---------------------------------------------------------------------------------------- noise
    def _draw(self, g: Gaussian, scale: float, rng: np.random.Generator, least: float | None = None) -> float:
        """One truncated normal draw of ``g`` × ``scale`` × the multiplier; ``least``: the draw is ≥ it."""
        sigma, mean = g.sigma * scale * self.multiplier, g.mean * scale * self.multiplier
        if sigma == 0.0:
            return mean if least is None else max(mean, least)
        lo = -TRUNCATE if least is None else max(-TRUNCATE, (least - mean) / sigma)
        while True:
            z = rng.standard_normal()
            if lo <= z <= TRUNCATE:
                return mean + sigma * float(z)

    def forward_length(self, theta: float) -> float:
        """A forward's commanded length at heading ``theta``: the step, or √2 steps nearest a diagonal lattice
        heading (45° turns), as the lattice moves."""
        h = self.grid.nearest_heading(theta)
        return self.step_length * (math.sqrt(2.0) if self.grid.num_headings == 8 and h % 2 == 1 else 1.0)

    def command(self, action: int, rng: np.random.Generator, theta: float = 0.0) -> tuple[float, float, float]:
        """The motion an ``action`` at heading ``theta`` asks for, with its noise: (along, across, dθ) in the robot's
        frame."""
        n = self.noise
        metres = self.step_length if n.relative else 1.0
        radians = self.turn if n.relative else 1.0
        if action == FORWARD:
            length = self.forward_length(theta)
            along = length + self._draw(n.forward_along, metres, rng, least=(LEAST - 1) * length)
            return along, self._draw(n.forward_across, metres, rng), self._draw(n.forward_turn, radians, rng)
        if action not in (LEFT, RIGHT):
            raise ValueError(f"invalid action {action}: use 0 (forward), 1 (left), 2 (right)")
        sign = 1.0 if action == LEFT else -1.0
        angle = self.turn + self._draw(n.turn_angle, radians, rng, least=(LEAST - 1) * self.turn)
        return self._draw(n.turn_along, metres, rng), self._draw(n.turn_across, metres, rng), sign * angle

    # ---------------------------------------------------------------------------------------- contact
    def advance(self, xy: tuple[float, float], delta: tuple[float, float]) -> tuple[tuple[float, float], bool]:
        """Move the centre from ``xy`` by ``delta`` (metres, world frame) until contact → (where it stopped, hit).
        The segment is sampled every raster pixel; the move ends at the last free sample before the first that is
        not (the start is free: it is where the robot stands)."""
        x, y = float(xy[0]), float(xy[1])
        length = math.hypot(*delta)
        if length == 0.0:
            return (x, y), False
        n = max(1, int(math.ceil(length / RASTER_RES)))
        free = _free_test(self.grid)
        last = (x, y)
        for k in range(1, n + 1):
            point = (x + delta[0] * k / n, y + delta[1] * k / n)
            if not free(point[0], point[1]):
                return last, True
            last = point
        return last, False

    # ---------------------------------------------------------------------------------------- one command
    def move(self, pose: tuple[float, float, float], action: int, rng: np.random.Generator) -> Step:
        """Carry out ``action`` from ``pose`` (x, y, θ) → :class:`Step`. The slip is applied at the command's start
        heading, the heading change after it (a forward drives, then has turned by its drift)."""
        x, y, theta = (float(v) for v in pose)
        along, across, dtheta = self.command(int(action), rng, theta)
        cos, sin = math.cos(theta), math.sin(theta)
        (nx, ny), hit = self.advance((x, y), (cos * along - sin * across, sin * along + cos * across))
        if hit and action == FORWARD:  # stopped at contact: the heading drift is a share of the distance driven
            made = math.hypot(nx - x, ny - y) / max(math.hypot(along, across), 1e-12)
            dtheta *= made
        new_theta = wrap(theta + dtheta)
        if (self.noise.name == "none" or self.multiplier == 0.0) and not hit:
            # Exact: no rounding walks a noiseless robot off the lattice, and it moved as commanded.
            nx, ny, new_theta = self._snap(nx, ny, new_theta)
            moved = (along, across, dtheta)
        else:
            dx, dy = nx - x, ny - y
            moved = (cos * dx + sin * dy, -sin * dx + cos * dy, _angle_between(theta, new_theta))
        return Step((nx, ny, new_theta), hit, self.measure(moved, int(action), rng), moved)

    def measure(self, moved: tuple[float, float, float], action: int,
                rng: np.random.Generator) -> tuple[float, float, float]:
        """The wheel odometry's reading of a motion ``moved`` (robot frame) that ``action`` made. The wheels see what
        they drive: a forward's distance along the heading and every heading change, each with its Gaussian error;
        they do not see the body slip sideways, nor a turn's drift (a differential drive cannot make either), so
        those read as zero and only re-localisation can recover them."""
        n = self.noise
        k = self.multiplier
        along = moved[0] if action == FORWARD else 0.0
        sigma_along = n.odometry_distance * abs(along) * k
        sigma_theta = k * (n.odometry_turn * (abs(moved[2]) / self.turn if self.turn else 0.0)
                           + n.odometry_drive * abs(along))
        if sigma_along == 0.0 and sigma_theta == 0.0:
            return along, 0.0, moved[2]
        noise = rng.standard_normal(2)
        return along + sigma_along * float(noise[0]), 0.0, moved[2] + sigma_theta * float(noise[1])

    def _snap(self, x: float, y: float, theta: float) -> tuple[float, float, float]:
        """A noiseless pose onto the lattice it lies on (within 1 µm and 1 µrad): floating point adds no drift."""
        ij = (np.array([x, y]) - self.grid.origin) / self.grid.step
        near = np.round(ij)
        if np.abs(ij - near).max() * self.grid.step < 1e-6:
            x, y = (self.grid.origin + near * self.grid.step).tolist()
        k = round(theta / self.turn) if self.turn else 0
        if abs(theta - k * self.turn) < 1e-6:
            theta = wrap(k * self.turn)
        return float(x), float(y), theta


def _angle_between(a: float, b: float) -> float:
    """The signed angle from ``a`` to ``b``, in (−π, π]."""
    d = (b - a) % (2.0 * math.pi)
    return d - 2.0 * math.pi if d > math.pi else d


def dead_reckon(pose: tuple[float, float, float], odometry: tuple[float, float, float]) -> tuple[float, float, float]:
    """The pose after a motion ``odometry`` (robot frame: dx forward, dy left, dθ) from ``pose`` (x, y, θ)."""
    x, y, theta = pose
    cos, sin = math.cos(theta), math.sin(theta)
    return (x + cos * odometry[0] - sin * odometry[1], y + sin * odometry[0] + cos * odometry[1],
            wrap(theta + odometry[2]))


def nearest_pose(grid: Grid, pose: tuple[float, float, float]) -> int:
    """The lattice pose a continuous ``pose`` is read as (its view, its region, its distance to a target): the
    nearest lattice cell whose straight segment to the position is free — never one behind a wall — and the
    nearest lattice heading. −1 when no lattice cell within two steps can be seen. Scalar Python: continuous
    motion asks this of every env at every step, where NumPy's per-call cost would dominate."""
    x, y, theta = float(pose[0]), float(pose[1]), float(pose[2])
    index = _cell_lookup(grid)
    lo_i, lo_j = int(index["lo"][0]), int(index["lo"][1])
    table = index["table"]
    n_i, n_j = table.shape
    ox, oy, step = float(grid.origin[0]), float(grid.origin[1]), float(grid.step)
    bi, bj = math.floor((x - ox) / step), math.floor((y - oy) / step)
    free = _free_test(grid)
    for ring in (1, 2):  # the four lattice points around, then the sixteen
        candidates = []
        for di in range(1 - ring, ring + 1):
            for dj in range(1 - ring, ring + 1):
                i, j = bi + di, bj + dj
                if 0 <= i - lo_i < n_i and 0 <= j - lo_j < n_j:
                    cell = int(table[i - lo_i, j - lo_j])
                    if cell >= 0:
                        cx, cy = ox + i * step, oy + j * step
                        candidates.append((math.hypot(cx - x, cy - y), cell, cx, cy))
        for d, cell, cx, cy in sorted(candidates):
            n = max(1, int(math.ceil(d / RASTER_RES)))
            if all(free(x + (cx - x) * k / n, y + (cy - y) * k / n) for k in range(1, n + 1)):
                return cell * grid.num_headings + grid.nearest_heading(theta)
    return -1


def _free_test(grid: Grid) -> Callable[[float, float], bool]:
    """A scalar (x, y) → free test equal to :meth:`Grid.point_is_free`, kept on the grid."""
    if "_free_test" not in grid.__dict__:
        raster = grid.floor & (grid.clearance > grid.radius)
        rows, cols = raster.shape
        x0, y0 = float(grid.raster_origin[0]), float(grid.raster_origin[1])
        flat = np.ascontiguousarray(raster, dtype=np.uint8).tobytes()  # one byte a pixel: fast scalar reads

        def free(x: float, y: float) -> bool:
            c, r = math.floor((x - x0) / RASTER_RES), math.floor((y - y0) / RASTER_RES)
            return 0 <= c < cols and 0 <= r < rows and flat[r * cols + c] == 1

        grid.__dict__["_free_test"] = free
    return grid.__dict__["_free_test"]


def _cell_lookup(grid: Grid) -> dict[str, np.ndarray]:
    """A dense (i, j) → cell table of ``grid`` (−1: no cell), kept on the grid."""
    if "_cell_table" not in grid.__dict__:
        lo = grid.cells.min(axis=0).astype(np.int64)
        hi = grid.cells.max(axis=0).astype(np.int64)
        table = np.full(tuple(hi - lo + 1), -1, dtype=np.int64)
        table[grid.cells[:, 0] - lo[0], grid.cells[:, 1] - lo[1]] = np.arange(grid.num_cells)
        grid.__dict__["_cell_table"] = {"lo": lo, "table": table}
    return grid.__dict__["_cell_table"]
