"""The navigator (paper Fig. 6): the policy a user deploys, on a robot or in :mod:`distnav.nav.evaluate`.

Each step: the shared encoder embeds the camera image, the selector picks a region from the
embedding, and that region's head acts on (embedding, global goal, and — for heads trained with
``head_last_action`` — the displacement the last action made)::

    nav = Navigator.from_run("runs/task1/regional")
    nav.reset()
    last = None
    while not arrived:
        action = nav.act(image, goal, last)  # image (H, W, 3) uint8; goal (3,) x, y metres, θ radians
        last = odometry_of(action)           # (x_r, y_r, θ_r) it actually moved: zeros if blocked

Region switching rule (``switch_rule``):

* ``"reset"`` (default, paper-faithful) — every region head keeps its own LSTM state; when the
  selected region changes, the head switched *into* starts from a zero state, as it did at the start
  of every training episode in its region (the trainer starts episodes inside one region).
* ``"keep"`` — each head's state persists between its visits and only :meth:`reset` clears it.

Smoothing (``smooth_k``): the region acted on is the most frequent of the selector's last ``k``
answers (ties go to the most recent of the tied regions); ``k = 1`` follows the selector as is,
as in the paper. The navigator, :meth:`Navigator.from_run` and ``distnav evaluate`` default to
``k = 5`` (:data:`SMOOTH_K`, the one place the default is set): the selector's answers flicker in doorways, where a view from a region's last
cell already looks into the next one, and a head switched in one step early acted from a pose it
never trained in (docs/navigation.md, 'Navigating the whole route').

Any goal (a run trained with ``--goals any``): ``reset(goal=...)`` takes a region name or a pose (x, y in
metres, θ in degrees, as the task YAML writes it; or None: each step's ``goal``), and each region's head
is told the next door of the plan to the goal's region, re-planned when the robot leaves the plan
(:mod:`distnav.nav.goals`, :mod:`distnav.nav.plan`)::

    nav = Navigator.from_run("runs/task3/shaped/regional-noaux-any")
    nav.reset(goal="office_n2")
    action = nav.act(obs)             # a NavEnv observation (image, goal, last_action), or the three

A baseline run (``distnav train --regions none``) has a single head and no selector: the same API
acts with that head every step. :meth:`act_batch` steps ``B`` independent episodes at once (one
batched forward per step), which is how evaluation runs its trials.

The step rule itself is the robot side's (:class:`distnav_runtime.core.NavigatorCore`), over the torch models
here (:class:`TorchBackend`) and over an ONNX bundle there: one rule, two backends.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from distnav.errors import DistnavError
from distnav.model import RegionModels
from distnav.nav import RESET, SMOOTH_K
from distnav.nav.database import relocalisation_database
from distnav.nav.goals import GoalPlanner, GoalResolver
from distnav.nav.protocols import Selector
from distnav.nav.selector import load_selector
from distnav.runs import TrainedRun, encoder_digest, open_run
from distnav_runtime.core import NavigatorCore
from distnav_runtime.relocalise import Relocaliser
from distnav_runtime.rules import majority_recent  # noqa: F401 (re-exported)


class Navigator:
    """Encoder → selector → region head (see the module docstring)."""

    def __init__(
        self,
        models: RegionModels,
        selector: Selector | None = None,
        *,
        smooth_k: int = SMOOTH_K,
        switch_rule: str = RESET,
        sample: bool = True,
        seed: int = 0,
        planner: GoalPlanner | None = None,
        relocaliser: Relocaliser | None = None,
        mask_blocked: bool = False,
        temperature: float = 1.0,
    ):
        """models: a RegionModels; selector: a RegionSelector over region names the models have heads for
        (None: the models must have exactly one head). sample: draw actions from the policy (True) or
        take the most likely one. planner: any-goal navigation's plans (None: every head is told the goal).
        relocaliser: corrects each robot's dead-reckoned pose every step from the view it sees
        (distnav_runtime.relocalise; None: dead reckoning alone). mask_blocked: after a forward that moved the
        robot nowhere, forward is not chosen again (distnav_runtime.core, step 6). temperature: sampled actions
        come from softmax(logits / temperature)."""
        if selector is None and len(models.region_names) != 1:
            raise DistnavError(f"a navigator over {len(models.region_names)} region models needs a selector")
        self.models = models.eval()
        self.selector = selector
        self.backend = TorchBackend(self.models, selector)
        self.core = NavigatorCore(self.backend, smooth_k=smooth_k, switch_rule=switch_rule, planner=planner,
                                  relocaliser=relocaliser, mask_blocked=mask_blocked)
        self.head_names = list(self.backend.head_names)
        self.region_names = list(self.backend.region_names)
        self.smooth_k = self.core.smooth_k
        self.switch_rule = switch_rule
        self.sample = bool(sample)
        self.temperature = float(temperature)
        self.seed = int(seed)
        self.planner = planner
        self.relocaliser = relocaliser
        self.reset()

    run: TrainedRun
    """The trained run :meth:`from_run` built this navigator from (set only on the navigators it builds)."""

    # ---------------------------------------------------------------------------------------- construction
    @classmethod
    def from_run(
        cls,
        run: str | Path | TrainedRun,
        *,
        task: Any = None,
        smooth_k: int = SMOOTH_K,
        switch_rule: str = RESET,
        sample: bool = True,
        seed: int = 0,
        relocalise: bool = False,
        mask_blocked: bool | None = None,
        temperature: float = 1.0,
    ) -> "Navigator":
        """The navigator of a trained run: its checkpoint, and (several regions) its ``selector.pt``,
        checked to be fit on this checkpoint's encoder and scene. It acts on the majority of the
        selector's last :data:`SMOOTH_K` answers unless ``smooth_k`` says otherwise (1: the paper's
        per-frame choice). ``relocalise``: correct the dead-reckoned pose from the run's embedding database
        (``embeddings-dense.h5`` of its denser views where built, else ``embeddings.h5``; checked the same way) with
        that database's default settings (distnav_runtime.relocalise.settings_for). ``mask_blocked``: no forward
        right after a blocked one (None: as the run was trained, :attr:`TrainConfig.mask_blocked`)."""
        trained = run if isinstance(run, TrainedRun) else open_run(run, task)
        models = trained.models
        selector = None
        if len(models.region_names) > 1:
            selector = load_selector(
                trained.folder.selector,
                scene_hash=trained.checkpoint.task_hash,
                encoder_sha256=encoder_digest(models.encoder),
            )
        planner = None
        if trained.any_goal and selector is not None:
            graph = trained.folder.read_graph() if trained.folder.graph.is_file() else trained.world.graph
            planner = GoalPlanner(graph, GoalResolver(graph, trained.world))
        relocaliser = None
        if relocalise:
            database = relocalisation_database(trained)
            relocaliser = Relocaliser(database.embeddings, database.poses)
        nav = cls(models, selector, smooth_k=smooth_k, switch_rule=switch_rule, sample=sample, seed=seed,
                  planner=planner, relocaliser=relocaliser,
                  mask_blocked=trained.train.mask_blocked if mask_blocked is None else mask_blocked,
                  temperature=temperature)
        nav.run = trained
        return nav

    # ---------------------------------------------------------------------------------------- episodes
    def reset(self, batch: int = 1, seed: int | None = None, goal: Any = None, start: Any = None) -> None:
        """Start ``batch`` new episodes: no region selected, every head's LSTM state zero.
        ``seed`` reseeds the action sampler (default: the navigator's seed). ``goal`` (any-goal runs): a
        region name or a pose (x, y, θ degrees) for every episode, or None: the goal each step passes.
        ``start``: the robots' start poses (x, y metres, θ degrees; one, or one row per episode), from which
        the navigator dead-reckons each robot's pose with the odometry :meth:`act` is given — needed by heads
        trained with ``--goal-frame robot``, which read their goal relative to the robot."""
        self.batch = int(batch)
        pose = np.full((self.batch, 3), np.nan)
        if start is not None:
            rows = np.asarray(start, dtype=np.float64)
            rows = rows.reshape(-1, rows.shape[-1]) if rows.ndim else rows
            if rows.ndim != 2 or rows.shape[1] not in (2, 3) or len(rows) not in (1, self.batch):
                raise ValueError(f"start: expected (x, y[, θ]) or one such row per episode, got shape {np.shape(start)}")
            pose[:, :rows.shape[1]] = rows
            pose[:, 2] = np.deg2rad(rows[:, 2]) if rows.shape[1] == 3 else 0.0
        self.goal = None
        if isinstance(goal, str) and self.planner is None:
            raise DistnavError(f"a room goal ({goal!r}) needs a run trained with --goals any; give a pose instead")
        if goal is not None:
            if not isinstance(goal, str):
                values = [float(v) for v in np.asarray(goal, dtype=np.float64).ravel()]
                goal = values[:2] + [np.deg2rad(values[2]) if len(values) > 2 else 0.0]
            self.goal = goal
        if self.planner is not None:
            self.planner.reset(self.batch, goal)
        self.generator = torch.Generator().manual_seed(self.seed if seed is None else int(seed))
        self.core.reset(self.batch, pose)

    @property
    def pose(self) -> np.ndarray:
        """(B, 3) each robot's pose (x, y metres, θ radians), dead-reckoned from ``start`` (NaN: not given)."""
        return self.core.pose

    @property
    def hidden(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Each head's LSTM state (h, c), (B, hidden) float32."""
        return self.core.hidden

    @property
    def current(self) -> np.ndarray:
        """(B,) index into region_names of the region acting now (−1 before the first step)."""
        return self.core.current

    @property
    def raw(self) -> np.ndarray:
        """(B,) the selector's last answer, before smoothing."""
        return self.core.raw

    @property
    def has_selector(self) -> bool:
        """True when a selector picks the acting head (False for a baseline run's single head)."""
        return self.selector is not None

    @property
    def selected(self) -> np.ndarray:
        """(B,) index into ``region_names`` of the region whose head chose each row's last action."""
        return self.current

    @property
    def plan_doors(self) -> np.ndarray | None:
        """(B,) the door of the region graph each row's head was last told to cross (−1: the goal itself);
        None without a planner (a route-trained run). Read by evaluation after each :meth:`act_batch`."""
        return None if self.planner is None else self.planner.doors

    def act(self, image: Any, goal: Any = None, last_action: Any = None) -> int:
        """One robot's next action (0 forward, 1 left, 2 right) from its (H, W, 3) uint8 image and (3,)
        global goal (x, y metres, θ radians; None: the one :meth:`reset` was given). ``last_action`` is the
        displacement (x_r, y_r, θ_r) the previous action actually made, from the robot's odometry (zeros
        after a blocked forward; None: zeros, as at the start). Heads trained with ``head_last_action`` read
        it; the others ignore it, but it moves the navigator's dead-reckoned pose (``start`` of :meth:`reset`).
        ``image`` may be a NavEnv observation instead: its image, goal, last action."""
        if isinstance(image, dict):  # a NavEnv observation; what is given beside it wins
            goal = image["goal"] if goal is None else goal
            last_action = image.get("last_action") if last_action is None else last_action
            image = image["image"]
        if goal is None:
            if self.goal is None:
                raise ValueError("act() needs the goal: pass it, or give it to reset(goal=...)")
            goal = np.zeros(3) if isinstance(self.goal, str) else self.goal  # a room goal: the planner has it
        if self.batch != 1:
            raise ValueError(f"act() steps one robot, but reset() started {self.batch} episodes: use act_batch()")
        last = None if last_action is None else np.asarray(last_action, dtype=np.float32)[None]
        return int(self.act_batch(np.asarray(image)[None], np.asarray(goal, dtype=np.float32)[None],
                                  last_actions=last)[0])

    @torch.no_grad()
    def act_batch(self, images: np.ndarray, goals: np.ndarray, rows: np.ndarray | None = None,
                  last_actions: np.ndarray | None = None) -> np.ndarray:
        """Next actions of the episodes ``rows`` (default: all) from (n, H, W, 3) uint8 images, (n, 3) goals
        and, for heads that read it, (n, 3) last actions (see :meth:`act`)."""
        rows = np.arange(self.batch) if rows is None else np.asarray(rows, dtype=np.int64)
        logits, values = self.core.step(np.ascontiguousarray(images), goals, rows, last_actions)
        self.logits, self.values = logits, values
        """The acting heads' (n, A) logits and (n,) values of the last step's rows (for logging and parity)."""
        scores = torch.from_numpy(logits)
        if self.sample:
            chosen = torch.multinomial(F.softmax(scores / self.temperature, dim=-1), 1,
                                       generator=self.generator).squeeze(1)
        else:
            chosen = scores.argmax(dim=1)
        return chosen.numpy()


class TorchBackend:
    """The torch models and selector of a run as the :class:`~distnav_runtime.core.Backend` of the step rule."""

    def __init__(self, models: RegionModels, selector: Selector | None):
        self.models, self.selector = models, selector
        self.head_names = list(models.region_names)
        self.region_names = list(self.head_names) if selector is None else list(selector.region_names)
        self.hidden_dim = models.config.hidden_dim
        self.num_actions = models.config.num_actions
        self.robot_frame = models.config.goal_frame == "robot"

    def embed(self, images: np.ndarray) -> torch.Tensor:
        return self.models.embed(images)

    def features(self, embedding: torch.Tensor) -> np.ndarray:
        return embedding.float().numpy()

    def rows(self, embedding: torch.Tensor, index: np.ndarray) -> torch.Tensor:
        return embedding[torch.from_numpy(index)]

    def select(self, embedding: torch.Tensor, images: np.ndarray) -> np.ndarray | None:
        # Every selector gets both and reads what it classifies (the cnn kind the images).
        return None if self.selector is None else self.selector.predict(embedding, images)

    def act(self, head: int, embedding: torch.Tensor, goal: np.ndarray, last_action: np.ndarray | None,
            pose: np.ndarray, h: np.ndarray, c: np.ndarray):
        logits, value, (h_new, c_new) = self.models.act(
            self.head_names[head], embedding, torch.from_numpy(goal), (torch.from_numpy(h), torch.from_numpy(c)),
            None if last_action is None else torch.from_numpy(last_action),
            torch.from_numpy(pose) if self.robot_frame else None)
        return logits.numpy(), value.numpy(), h_new.numpy(), c_new.numpy()
