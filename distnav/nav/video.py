"""Episode videos: each step's camera frame beside the top-down map, for looking at many episodes at once.

Every frame shows, left, the camera image the policy saw (upscaled, nearest neighbour) and, right, the map:
the regions as faint filled areas in their colours (:data:`~distnav.world.topdown.REGION_COLOURS`), the path
so far drawn bold (each step in the colour of the region whose head acted), the robot with its heading, and,
for any-goal runs, the plan's next door (a marker at the door's centre from the region graph, with its id).
Under continuous motion the path is the true pose's, and a hollow circle, tied to the robot by a thin line,
is where the robot believed it was (its navigator's pose: dead-reckoned, re-localised where asked), with
the distance between the two in the strip.
A strip above names the episode, the step (k/N), the action taken, the region voted (its colour and name),
the plan's next door, and on the last frames the outcome.

The map is drawn once per world with matplotlib (:class:`EpisodeCanvas`); each frame is then drawn on it
with PIL. Writers: MP4 (H.264) through ``imageio-ffmpeg`` (the ``video`` extra:
``pip install -e '.[video]'``), else GIF through PIL; a path ending in ``.gif`` is always a GIF. Every file
is written through :func:`distnav.io.atomic_write`. The frames come from the world's observation cache
(``world.open_cache().images[pose]``), so an episode is drawn from its :class:`~distnav.nav.metrics.TrialResult`
alone: any policy evaluated by :func:`distnav.nav.trials.run_trials` (the training stack's navigator, an
exported bundle, the references) gets the same drawing.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence, cast

import numpy as np

from distnav.env import ACTION_NAMES
from distnav.errors import DistnavError
from distnav.io import atomic_write
from distnav.nav.episodes import read_episodes
from distnav.nav.evaluate import EvaluationReport, EvaluationRow
from distnav.nav.metrics import TrialResult
from distnav.world.grid import RASTER_RES
from distnav.world.topdown import REGION_COLOURS

REGION_ALPHA = 0.22
"""Opacity of the regions' filled areas: faint, so that the paths on top are what the eye follows."""
VIEW_SIZE = 256
"""Smallest side of the camera panel in pixels: the camera image is upscaled by a whole factor to at least this."""
MAP_HEIGHT = 384
"""Height of the map panel in pixels (its width follows the map's shape, between :data:`MAP_ASPECT` bounds)."""
MAP_ASPECT = (0.6, 2.5)
"""Narrowest and widest map panel, as width / height (a long building is letterboxed inside)."""
FONT_SIZE = 14
"""Text size of the strip above the panels, in pixels."""
FPS = 8
"""Frames (steps) per second of an MP4 and of a GIF."""
HOLD_SECONDS = 1.5
"""How long the last frame, with the outcome, stays on screen."""
GIF_MAX_FRAMES = 300
"""At most this many steps of a GIF are drawn (evenly spaced; the last always): a GIF keeps every frame in memory."""
UNSELECTED_COLOUR = "#333333"
"""The robot and path of a policy without a selector."""
DOOR_COLOUR = "#FF8C00"
"""The plan's next door."""
EVEN = 2
"""Frame sides are padded to a multiple of this: H.264 in yuv420p needs even sides."""


def _rgb(colour: str) -> tuple[int, int, int]:
    """'#4C72B0' → (76, 114, 176)."""
    colour = colour.lstrip("#")
    r, g, b = (int(colour[i:i + 2], 16) for i in (0, 2, 4))
    return r, g, b


def region_colour(region: int | None) -> str:
    """The colour of the world region ``region`` (−1 or None: :data:`UNSELECTED_COLOUR`)."""
    return UNSELECTED_COLOUR if region is None or region < 0 else REGION_COLOURS[region % len(REGION_COLOURS)]


# -------------------------------------------------------------------------------------------- the map
def draw_ground(world, ax) -> None:
    """The ground of every map picture on the matplotlib axes ``ax`` (metres): free floor light, obstacles dark,
    each region a faint filled area (one lattice square per cell, :data:`REGION_ALPHA`), the exits outlined."""
    import matplotlib.colors as mcolors

    grid = world.grid
    rows, cols = grid.floor.shape
    extent = [grid.raster_origin[0], grid.raster_origin[0] + cols * RASTER_RES,
              grid.raster_origin[1], grid.raster_origin[1] + rows * RASTER_RES]
    background = np.ones((rows, cols, 3))
    background[grid.floor] = [0.96, 0.96, 0.96]
    background[grid.obstacles] = [0.45, 0.45, 0.45]
    ax.imshow(background, origin="lower", extent=extent, interpolation="nearest", zorder=0)
    # The regions: a lattice image of the cells (step × step squares), each in its region's colour.
    pos, step = grid.positions, grid.step
    low = pos.min(axis=0)
    index = np.round((pos - low) / step).astype(int)
    areas = np.zeros((index[:, 1].max() + 1, index[:, 0].max() + 1, 4))
    colours = np.array([mcolors.to_rgba(REGION_COLOURS[k % len(REGION_COLOURS)], REGION_ALPHA)
                        for k in range(len(world.region_names))])
    inside = world.cell_region >= 0
    areas[index[inside, 1], index[inside, 0]] = colours[world.cell_region[inside]]
    ax.imshow(areas, origin="lower", interpolation="nearest", zorder=1,
              extent=[low[0] - step / 2, low[0] + (areas.shape[1] - 0.5) * step,
                      low[1] - step / 2, low[1] + (areas.shape[0] - 0.5) * step])
    for k in range(len(world.region_names)):
        exits = world.exit_cells[k]
        if len(exits) and world.next_region[k] >= 0:
            ax.scatter(pos[exits, 0], pos[exits, 1], s=14, marker="s", facecolors="none", edgecolors="black",
                       lw=0.5, zorder=2)


class EpisodeCanvas:
    """One world's map as pixels, drawn once, and the frame layout of its videos (every episode of the world
    can share one: :func:`write_episodes` does).

    ``background``: (h, w, 3) uint8 map panel; :meth:`to_pixels` maps metres onto it."""

    def __init__(self, world, view_resolution: int | None = None):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure  # no pyplot: no global figure state, no GUI backend
        from matplotlib.transforms import Transform

        self.world = world
        res = int(view_resolution or world.task.agent.resolution)
        self.view_scale = max(1, -(-VIEW_SIZE // res))
        """Whole factor the camera image is upscaled by (nearest neighbour)."""
        self.view_size = res * self.view_scale
        grid = world.grid
        rows, cols = grid.floor.shape
        span = np.array([cols, rows], dtype=np.float64) * RASTER_RES
        height = MAP_HEIGHT
        width = int(round(height * float(np.clip(span[0] / max(span[1], 1e-6), *MAP_ASPECT))))
        dpi = 100
        fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        agg = FigureCanvasAgg(fig)  # (fig.canvas from here on)
        ax = fig.add_axes((0.01, 0.01, 0.98, 0.98))
        draw_ground(world, ax)
        pos = grid.positions
        for k, name in enumerate(world.region_names):  # name every region where its cells are
            sel = world.cell_region == k
            if sel.any():
                cx, cy = np.median(pos[sel], axis=0)
                ax.text(cx, cy, name, fontsize=7, ha="center", va="center", zorder=6,
                        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7})
        x0, y0 = grid.raster_origin[:2]
        ax.set_xlim(x0, x0 + span[0])
        ax.set_ylim(y0, y0 + span[1])
        ax.set_aspect("equal")
        ax.set_axis_off()
        agg.draw()
        self.background = np.asarray(agg.buffer_rgba())[:, :, :3].copy()
        self._transform = cast(Transform, ax.transData.frozen())  # a Transform's frozen copy is one
        self.header = 4 * _line_height() + 8
        """Height of the text strip above the panels, pixels (four lines)."""
        body = max(self.view_size, self.background.shape[0])
        width = self.view_size + self.background.shape[1]
        self.size = (width + (-width) % EVEN, self.header + body + (-(self.header + body)) % EVEN)
        """(width, height) of every frame, pixels, even (H.264)."""

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) metres → (n, 2) float pixel positions on :attr:`background` (x right, y down)."""
        px = self._transform.transform(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
        px[:, 1] = self.background.shape[0] - px[:, 1]  # matplotlib counts pixels up, PIL down
        return px


def _font():
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=FONT_SIZE)
    except TypeError:  # Pillow < 10.1: the fixed bitmap font only
        return ImageFont.load_default()


def _line_height() -> int:
    return FONT_SIZE + 4


# -------------------------------------------------------------------------------------------- the frames
@dataclass
class Frame:
    """One picture of an episode."""

    image: np.ndarray
    """(H, W, 3) uint8; (W, H) is the canvas's :attr:`EpisodeCanvas.size`."""
    step: int
    """The pose shown: 0 is the start, N the last."""
    seconds: float
    """How long it is shown (the last frame holds the outcome for :data:`HOLD_SECONDS`)."""


def outcome_text(trial: TrialResult) -> str:
    """'success: 23 actions (20 at best), 1 collision' or 'failure: 40 actions, 7 actions from the goal'."""
    hits = f"{trial.collisions} collision{'s' if trial.collisions != 1 else ''}"
    if trial.success:
        return f"success: {trial.actions} actions ({trial.shortest} at best), {hits}"
    return f"failure: {trial.actions} actions, {hits}, ended {trial.final_distance} actions from the goal"


def episode_frames(trial: TrialResult, world, images: Any, *, title: str = "",
                   goal: Sequence[float] | np.ndarray | None = None,
                   canvas: EpisodeCanvas | None = None, max_frames: int | None = None,
                   fps: float = FPS) -> Iterator[Frame]:
    """The frames of one episode, one per pose visited (0..N), drawn lazily (a long episode is never all in memory).

    images: the frames source, indexable by pose index → (H, W, 3) uint8 (the world's observation cache,
    ``world.open_cache().images``). goal: (x, y) metres of the goal's star (None: no star, e.g. a room goal).
    max_frames: draw only this many poses, evenly spaced, the last always (None: every pose)."""
    from PIL import Image, ImageDraw

    canvas = canvas or EpisodeCanvas(world)
    font = _font()
    poses = np.asarray(trial.poses, dtype=np.int64)
    steps = len(poses) - 1
    if steps < 0:
        raise DistnavError("the trial has no poses to draw (a TrialResult from run_trials records them)")
    true_xyt = world.poses_xyt[poses] if trial.path_xyt is None else np.asarray(trial.path_xyt)  # continuous: true
    xy = canvas.to_pixels(true_xyt[:, :2])
    heading = true_xyt[:, 2]
    believed = None if trial.believed_xyt is None else np.asarray(trial.believed_xyt)
    believed_px = None if believed is None else canvas.to_pixels(believed[:, :2])
    selected = None if trial.selected is None else np.asarray(trial.selected, dtype=np.int64)
    taken = np.asarray(trial.taken, dtype=np.int64)
    doors = None if trial.doors is None else np.asarray(trial.doors, dtype=np.int64)
    graph = world.graph if doors is not None else None
    keep = np.arange(steps + 1)
    if max_frames is not None and steps + 1 > max_frames:
        keep = np.unique(np.linspace(0, steps, max(2, int(max_frames))).round().astype(int))
    shown = set(keep.tolist())
    width, height = canvas.size
    mh, mw = canvas.background.shape[:2]
    map_top = canvas.header + (height - canvas.header - mh) // 2
    view_top = canvas.header + (height - canvas.header - canvas.view_size) // 2
    line = _line_height()

    # The path is drawn onto ``trail`` one segment a step (never redrawn); each frame copies it and adds the robot.
    trail = Image.fromarray(canvas.background)
    pen = ImageDraw.Draw(trail)
    sx, sy = xy[0]
    pen.ellipse([sx - 6, sy - 6, sx + 6, sy + 6], fill=(50, 205, 50), outline=(0, 0, 0))  # the start
    goal_px = None if goal is None else canvas.to_pixels(np.asarray(goal, dtype=np.float64)[:2])[0]

    def voted(k: int) -> int | None:
        """The world region whose head chose action k (the last one for the final pose)."""
        if selected is None or len(selected) == 0:
            return None
        return int(selected[min(k, len(selected) - 1)])

    for k in range(steps + 1):
        if k > 0:  # the move of action k - 1, in its region's colour, bold over a dark outline
            a, b = tuple(xy[k - 1]), tuple(xy[k])
            colour = _rgb(region_colour(voted(k - 1)))
            pen.line([a, b], fill=(20, 20, 20), width=6)
            pen.line([a, b], fill=colour, width=4)
            for p in (a, b):
                pen.ellipse([p[0] - 2, p[1] - 2, p[0] + 2, p[1] + 2], fill=colour)
        if k not in shown:
            continue
        panel = trail.copy()
        draw = ImageDraw.Draw(panel)
        if goal_px is not None:
            _star(draw, goal_px, 9)
        door = int(doors[k]) if doors is not None and k < len(doors) else -1
        if door >= 0 and graph is not None:  # (a door only with doors, and then the graph)
            dx, dy = canvas.to_pixels(np.asarray(graph.doors[door].centre, dtype=np.float64))[0]
            draw.polygon([(dx, dy - 8), (dx + 8, dy), (dx, dy + 8), (dx - 8, dy)], fill=_rgb(DOOR_COLOUR),
                         outline=(0, 0, 0))
            draw.text((dx + 10, dy - line // 2), f"door {door}", fill=(0, 0, 0), font=font)
        region = voted(k)
        colour = _rgb(region_colour(region))
        px, py = xy[k]
        if believed is not None and believed_px is not None:  # the believed pose: a hollow circle, tied to the true
            bx, by = believed_px[k]
            draw.line([px, py, bx, by], fill=(90, 90, 90), width=1)
            draw.line([bx, by, bx + 12 * np.cos(believed[k, 2]), by - 12 * np.sin(believed[k, 2])], fill=(90, 90, 90),
                      width=2)
            draw.ellipse([bx - 6, by - 6, bx + 6, by + 6], outline=(20, 20, 20), width=2)
        draw.line([px, py, px + 16 * np.cos(heading[k]), py - 16 * np.sin(heading[k])], fill=(0, 0, 0), width=3)
        draw.ellipse([px - 7, py - 7, px + 7, py + 7], fill=colour, outline=(0, 0, 0), width=2)

        frame = Image.new("RGB", (width, height), (255, 255, 255))
        view = Image.fromarray(np.ascontiguousarray(images[poses[k]]))
        # Pillow sets Image.NEAREST at import, unseen by its types (Image.Resampling: Pillow ≥ 9.1 only)
        frame.paste(view.resize((canvas.view_size, canvas.view_size), Image.NEAREST),  # type: ignore[attr-defined]
                    (0, view_top))
        frame.paste(panel, (canvas.view_size, map_top))
        text = ImageDraw.Draw(frame)
        text.text((6, 4), title, fill=(0, 0, 0), font=font)
        last = k == steps
        action = "none (the episode is over)" if last or k >= len(taken) else ACTION_NAMES[int(taken[k])]
        off = ("" if believed is None else
               f"    believed pose {float(np.hypot(*(believed[k, :2] - true_xyt[k, :2]))):.2f} m off (hollow circle)")
        text.text((6, 4 + line), f"step {k}/{steps}    action: {action}{off}", fill=(0, 0, 0), font=font)
        y3 = 4 + 2 * line
        if region is None:
            text.text((6, y3), "region voted: none (one model, no selector)", fill=(0, 0, 0), font=font)
        else:
            label = "region voted: "
            x = 6 + text.textlength(label, font=font)
            text.text((6, y3), label, fill=(0, 0, 0), font=font)
            text.rectangle([x, y3 + 2, x + FONT_SIZE, y3 + 2 + FONT_SIZE], fill=colour, outline=(0, 0, 0))
            name = world.region_names[region]
            x += FONT_SIZE + 6
            text.text((x, y3), name, fill=colour, font=font)
            if doors is not None and not last:
                x += text.textlength(name, font=font) + 24
                plan = f"next door: {door}" if door >= 0 else "next door: none (the goal's region)"
                text.text((x, y3), plan, fill=(0, 0, 0), font=font)
        if last:
            text.text((6, 4 + 3 * line), outcome_text(trial), font=font,
                      fill=(0, 140, 0) if trial.success else (200, 0, 0))
        yield Frame(np.asarray(frame), k, HOLD_SECONDS if last else 1.0 / fps)


def _star(draw, centre, radius: float) -> None:
    """A gold five-pointed star (the goal)."""
    cx, cy = centre
    angles = np.pi / 2 + np.arange(10) * np.pi / 5
    radii = np.where(np.arange(10) % 2 == 0, radius, radius * 0.45)
    draw.polygon([(cx + r * np.cos(a), cy - r * np.sin(a)) for a, r in zip(angles, radii)], fill=(255, 215, 0),
                 outline=(0, 0, 0))


# -------------------------------------------------------------------------------------------- the writers
def mp4_available() -> bool:
    """Whether ``imageio-ffmpeg`` (the ``video`` extra) can be imported: MP4, else GIF."""
    try:
        import imageio_ffmpeg  # noqa: F401  (optional: the ``video`` extra)
    except ImportError:
        return False
    return True


VIDEO_KINDS = ("mp4", "gif")
"""What :func:`write_frames` writes."""


def video_kind(path: str | Path) -> str:
    """'gif' for a name ending in .gif, else 'mp4'."""
    return "gif" if Path(path).suffix.lower() == ".gif" else "mp4"


def video_path(path: str | Path) -> Path:
    """The file a video asked for as ``path`` is written to: ``path`` itself, or, where MP4 cannot be written
    (no ``imageio-ffmpeg``), the same name ending in ``.gif``."""
    path = Path(path)
    if video_kind(path) == "gif" or mp4_available():
        return path
    return path.with_suffix(".gif")


def write_frames(path: Path, frames: Iterator[Frame], size: tuple[int, int], fps: float = FPS,
                 kind: str | None = None) -> Path:
    """Write ``frames`` (each ``size`` = (width, height)) to ``path`` atomically as ``kind`` (None:
    :func:`video_kind` of the name): 'gif' through PIL, 'mp4' (H.264, yuv420p) through imageio-ffmpeg. The
    last frame stays for its :attr:`Frame.seconds` (an MP4 repeats it)."""
    path = Path(path)
    kind = kind or video_kind(path)
    if kind not in VIDEO_KINDS:
        raise DistnavError(f"{path}: unknown video kind {kind!r} (one of {', '.join(VIDEO_KINDS)})")
    if kind == "gif":
        def write(tmp: Path) -> None:
            from PIL import Image

            pictures, durations = [], []
            for f in frames:
                pictures.append(Image.fromarray(f.image))
                durations.append(int(round(1000 * f.seconds)))
            if not pictures:
                raise DistnavError(f"{path}: no frames to write")
            pictures[0].save(tmp, format="GIF", save_all=True, append_images=pictures[1:], duration=durations,
                             loop=0)
    else:
        def write(tmp: Path) -> None:
            import imageio_ffmpeg  # optional (the ``video`` extra); video_path() falls back to GIF without it

            writer = imageio_ffmpeg.write_frames(str(tmp), size, fps=fps, macro_block_size=EVEN, quality=7,
                                                 ffmpeg_log_level="error")
            writer.send(None)  # start ffmpeg
            try:
                for f in frames:
                    image = np.ascontiguousarray(f.image)
                    for _ in range(max(1, int(round(f.seconds * fps)))):
                        writer.send(image)
            finally:
                writer.close()

    atomic_write(path, write, what="episode video")
    return path


def write_episode(path: str | Path, trial: TrialResult, world, images: Any = None, *, title: str = "",
                  goal: Sequence[float] | np.ndarray | None = None, canvas: EpisodeCanvas | None = None,
                  fps: float = FPS, backend: str = "auto", kind: str | None = None) -> Path:
    """Write one episode as a video (see the module docstring) and return the path written: ``path``, or the
    same name ending in ``.gif`` without imageio-ffmpeg (:func:`video_path`).

    images: the frames source (pose index → (H, W, 3) uint8; None: ``world.open_cache(backend).images``).
    goal: (x, y) metres of the goal's star (None: none). kind: 'gif' writes a GIF whatever the name (None: by
    the name). A GIF draws at most :data:`GIF_MAX_FRAMES` poses."""
    path = Path(path) if kind == "gif" else video_path(path)
    kind = kind if kind == "gif" else video_kind(path)
    if images is None:
        images = world.open_cache(backend).images
    canvas = canvas or EpisodeCanvas(world, int(np.shape(images[int(trial.poses[0])])[0]))
    limit = GIF_MAX_FRAMES if kind == "gif" else None
    frames = episode_frames(trial, world, images, title=title, goal=goal, canvas=canvas, max_frames=limit, fps=fps)
    return write_frames(path, frames, canvas.size, fps, kind)


def choose_episodes(trials: Sequence[TrialResult], count: int, failures_first: bool = False) -> list[int]:
    """Indices of the first ``count`` trials, in order; ``failures_first``: the failed trials first (in order),
    then the successful ones."""
    order = list(range(len(trials)))
    if failures_first:
        order = [i for i in order if not trials[i].success] + [i for i in order if trials[i].success]
    return order[:max(0, int(count))]


def episode_file_name(index: int, trial: TrialResult, suffix: str = ".mp4") -> str:
    """'episode-0003-failure.mp4': the trial's index and outcome (names sort in trial order)."""
    return f"episode-{index:04d}-{'success' if trial.success else 'failure'}{suffix}"


def write_episodes(folder: str | Path, trials: Sequence[TrialResult], world, indices: Sequence[int],
                   images: Any = None, *, name: str = "", goals: Sequence[Sequence[float] | None] | None = None,
                   fps: float = FPS, backend: str = "auto") -> list[Path]:
    """Write the trials ``indices`` of ``trials`` (all on ``world``) into ``folder`` as
    :func:`episode_file_name` files (MP4, or GIF without imageio-ffmpeg); → the paths, in ``indices``' order.

    name: the policy's name, in each video's title. goals[i]: trial i's goal (x, y) metres (None: the task's
    goal for every trial). The map is drawn once for them all."""
    folder = Path(folder)
    suffix = ".mp4" if mp4_available() else ".gif"
    if images is None:
        images = world.open_cache(backend).images
    written: list[Path] = []
    canvas = None
    for i in indices:
        trial = trials[i]
        if canvas is None:
            canvas = EpisodeCanvas(world, int(np.shape(images[int(trial.poses[0])])[0]))
        goal = world_goal(world) if goals is None else goals[i]
        title = f"{name + ': ' if name else ''}episode {i} ({'success' if trial.success else 'failure'})"
        written.append(write_episode(folder / episode_file_name(i, trial, suffix), trial, world, images,
                                     title=title, goal=goal, canvas=canvas, fps=fps))
    return written


def safe_name(name: str) -> str:
    """A row's name as a folder name: 'runs/task1/shaped/regional' → 'runs_task1_shaped_regional'."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", str(name)).strip("_") or "run"


def row_goals(report: EvaluationReport, row: EvaluationRow) -> list[tuple[float, float]] | None:
    """Each trial's goal (x, y) metres where the report played an episodes file; None: the task's goal."""
    episodes = report.settings.get("episodes")
    if not episodes:
        return None
    return [tuple(e["goal_position"]) for e in read_episodes(episodes, row.world)]


def write_report_videos(report: EvaluationReport, folder: str | Path, count: int, failures_first: bool = False,
                        backend: str = "auto") -> list[Path]:
    """``distnav evaluate --video-dir``: the first ``count`` episodes (``failures_first``: the failed ones first)
    of every run row of ``report``, each run in its own sub-folder of ``folder`` named after the row."""
    rows = [r for r in report.rows if r.kind == "run"]
    if not rows:
        raise DistnavError("no run to draw videos of: the evaluation has only reference rows")
    written: list[Path] = []
    for row in rows:
        indices = choose_episodes(row.trials, count, failures_first)
        written += write_episodes(Path(folder) / safe_name(row.name), row.trials, row.world, indices,
                                  name=row.name, goals=row_goals(report, row), backend=backend)
    return written


def write_report_episode(report: EvaluationReport, path: str | Path, row_name: str | None = None,
                         backend: str = "auto", kind: str | None = None) -> Path:
    """One trial of a run (its first successful one, else its first; ``row_name``: that row, default the first
    run's): ``distnav evaluate --gif``. → the path written."""
    runs = [r for r in report.rows if r.kind == "run"]
    row = report.row(row_name) if row_name else (runs[0] if runs else report.rows[0])
    index = next((i for i, t in enumerate(row.trials) if t.success), 0)
    goals = row_goals(report, row)
    trial = row.trials[index]
    goal = world_goal(row.world) if goals is None else goals[index]
    title = f"{row.name}: trial {index} ({'success' if trial.success else 'failure'})"
    return write_episode(path, trial, row.world, title=title, goal=goal, backend=backend, kind=kind)


def world_goal(world) -> np.ndarray:
    """(2,) metres: the task's goal cell."""
    return world.grid.positions[world.goal_cell]
