"""The worker loop, pinned: a fixed seed gives the same updates and episodes as the loop gave before it was
split into a head scheduler and the A3C step (values recorded with the loop as it was; tolerance 1e-6).

The scenarios cover every way the loop picks a head and seeds its environments: one worker serving two
regions in turn, and a rebalancing worker lent to the region still learning (its environments seeded with
``seed + 7919·(head + 1)``)."""

from __future__ import annotations

import csv
import dataclasses
import multiprocessing as mp
import time

import pytest
import torch

from distnav.model import ModelConfig, RegionModels
from distnav.runs import load_checkpoint
from distnav.train_config import profile_config
from distnav.train.counters import RebalanceSignals, SharedCounters
from distnav.train.runlog import ROLLING
from distnav.train.shared_optim import SharedAdam
from distnav.train.worker import WorkerSpec, train_worker
from scenes import cached_tiny_task

HALVES = [{"name": "west", "box": [0, 0, 1.0, 1.2]}, {"name": "east", "box": [1.0, 0, 2.0, 1.2]}]
UPDATE_KEYS = ("region", "frames", "loss", "policy_loss", "value_loss", "entropy", "aux_loss", "grad_norm")
EPISODE_KEYS = ("worker", "region", "episode", "length", "return", "success", "collisions", "frames")


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    return cached_tiny_task(tmp_path_factory.mktemp("halves"), regions=HALVES)[0]


def run_loop(task, updates: int, rebalanced: bool, **changes) -> tuple[list[tuple], list[tuple], float]:
    """``updates`` updates of one in-process worker → (its updates, its episodes, Σ of the shared parameters)."""
    cfg = profile_config("paper", task="tiny", envs_per_worker=2, n_steps=5, max_episode_steps=15,
                         precision="fp32", tensorboard=False, rebalance=0.9 if rebalanced else None,
                         **{"seed": 3, **changes})
    cfg = dataclasses.replace(cfg, model=ModelConfig(resolution=32))
    torch.manual_seed(0)
    models = RegionModels(cfg.model, ["west", "east"])
    ctx = mp.get_context("spawn")
    serves = () if rebalanced else (0, 1)
    spec = WorkerSpec(0, "west", 0, "west", task, cfg, time.time(), serves)
    messages: list[tuple] = []
    done = lambda: sum(1 for m in messages if m[0] == "update") >= updates  # noqa: E731
    counters, signals = SharedCounters(ctx, 2, 1), RebalanceSignals(ctx, 2, 1)
    if rebalanced:
        signals.rolling[0], signals.rolling_n[0] = 1.0, ROLLING  # west is learnt
    train_worker(spec, models, SharedAdam(models.parameters(), lr=cfg.lr), counters, messages.append, done, signals)
    ups = [tuple(m[1][k] for k in UPDATE_KEYS) for m in messages if m[0] == "update"]
    eps = [tuple(m[1][k] for k in EPISODE_KEYS) for m in messages if m[0] == "episode"]
    return ups, eps, float(sum(p.detach().double().sum() for p in models.parameters()))


# Recorded with the worker loop before the head scheduler (commit fbaaf15).
SERVED_IN_TURN = ([('west', 10, 4.801140308380127, 3.2418487071990967, 14.62517261505127, 1.0986111164093018, 0.1077607050538063,
   1.4514955282211304),
  ('east', 20, 0.06632554531097412, -0.025838932022452354, 0.0003549645480234176, 1.09861159324646,
   0.10311509668827057, 0.04348326846957207),
  ('west', 30, 3.231231927871704, 2.1536777019500732, 9.788427352905273, 1.0985798835754395, 0.10969745367765427,
   0.8722581267356873),
  ('east', 40, 4.870408058166504, 3.2789719104766846, 14.932989120483398, 1.098573923110962, 0.10912320017814636,
   1.5138705968856812),
  ('west', 50, 0.06513844430446625, -0.033401742577552795, 0.0005526409368030727, 1.0983977317810059,
   0.10946889966726303, 0.03642946481704712),
  ('east', 60, 0.08828727900981903, -0.0231427364051342, 0.0002691304835025221, 1.0986032485961914,
   0.12238913029432297, 0.0720788761973381)],
 [(0, 'west', 1, 3, 9.98, 1, 0, 0), (0, 'east', 1, 2, -0.02, 0, 0, 10), (0, 'west', 2, 7, 9.94, 1, 2, 20),
  (0, 'east', 2, 6, 9.95, 1, 1, 30), (0, 'east', 3, 6, -0.06, 0, 0, 50), (0, 'east', 4, 15, -0.15, 0, 3, 50)],
 26.648540077715793)
"""One worker serving west and east in turn (seed 3): its updates, episodes and Σ parameters after six."""

REBALANCED = ([('west', 10, 4.801140308380127, 3.2418487071990967, 14.62517261505127, 1.0986111164093018, 0.1077607050538063,
   1.4514955282211304),
  ('east', 20, 0.06632554531097412, -0.025838932022452354, 0.0003549645480234176, 1.09861159324646,
   0.10311509668827057, 0.04348326846957207),
  ('east', 30, 3.290440559387207, 2.1880993843078613, 10.056107521057129, 1.098584532737732, 0.10771617293357849,
   0.8824330568313599),
  ('east', 40, 0.07533002644777298, -0.03190851956605911, 0.0005158635322004557, 1.098606824874878,
   0.1181730255484581, 0.07114282995462418),
  ('west', 50, 0.064750537276268, -0.0287643913179636, 0.0004061433137394488, 1.0985689163208008, 0.10446000099182129,
   0.0394505150616169),
  ('east', 60, 0.06548084318637848, -0.03495264798402786, 0.0006345425499603152, 1.0986104011535645,
   0.11135613918304443, 0.04330561310052872)],
 [(0, 'west', 1, 3, 9.98, 1, 0, 0), (0, 'east', 1, 2, -0.02, 0, 0, 10), (0, 'east', 2, 5, 9.96, 1, 0, 20),
  (0, 'east', 3, 8, -0.08, 0, 3, 20)],
 -13.989801602108969)
"""A worker of west (learnt) lent to east three updates in four (seed 3)."""

EPISODE_BUDGET = ([('west', 10, 11.145773887634277, 7.613091468811035, 34.338722229003906, 1.09861159324646, 0.10979659110307693,
   1.8168593645095825),
  ('east', 20, 0.07246020436286926, -0.03164397552609444, 0.0005091297207400203, 1.0986113548278809,
   0.11503937840461731, 0.049556754529476166),
  ('east', 30, 6.454259872436523, 4.348059177398682, 19.984676361083984, 1.098557472229004, 0.11871833354234695,
   2.2345616817474365),
  ('east', 40, 0.07835735380649567, -0.02722259797155857, 0.0003912519314326346, 1.0983912944793701,
   0.11652474105358124, 0.057069022208452225),
  ('west', 50, 0.08677107095718384, -0.006442329380661249, 3.045531593670603e-05, 1.0985628366470337,
   0.1041959822177887, 0.04227013140916824),
  ('east', 60, 0.07730955630540848, -0.023254333063960075, 0.0002968170156236738, 1.0982109308242798,
   0.1115163192152977, 0.04874490574002266)],
 [(0, 'west', 1, 2, 9.99, 1, 0, 0), (0, 'west', 2, 3, 9.98, 1, 0, 0), (0, 'west', 3, 2, 9.99, 1, 0, 0),
  (0, 'east', 1, 6, 9.95, 1, 0, 20), (0, 'east', 2, 3, 9.98, 1, 1, 20), (0, 'east', 3, 15, -0.15, 0, 3, 30),
  (0, 'east', 4, 9, -0.09, 0, 1, 50), (0, 'east', 5, 2, -0.02, 0, 0, 50)],
 204.2292010638114)
"""West and east in turn with 2 episodes each (seed 5): once west has its 2, the worker serves east alone."""


def close(got, expected) -> bool:
    """Equal, floats within 1e-4 relative: the same code on another CPU's kernels (a Zen 1 EPYC against the
    machine that recorded them) drifts by ~1e-5 over the recorded updates; a change of the loop moves them by far more."""
    if isinstance(expected, (list, tuple)):
        return len(got) == len(expected) and all(close(g, e) for g, e in zip(got, expected))
    if isinstance(expected, float):
        return got == pytest.approx(expected, rel=1e-4, abs=1e-6)
    return got == expected


@pytest.mark.parametrize("expected, rebalanced, changes", [
    (SERVED_IN_TURN, False, {}), (REBALANCED, True, {}), (EPISODE_BUDGET, False, {"episodes": 2, "seed": 5})],
    ids=["served-in-turn", "rebalanced", "episode-budget"])
def test_the_worker_loop_repeats_the_recorded_run(task, expected, rebalanced, changes):
    updates, episodes, parameters = run_loop(task, 6, rebalanced, **changes)
    assert [u[0] for u in updates] == [u[0] for u in expected[0]]  # the head order first: the clearest message
    assert close(updates, expected[0]), updates
    assert close(episodes, expected[1]), episodes
    assert close(parameters, expected[2])


TRAINED = (100, [50, 50], [4, 6],
 [('0', 'west', '1', '3', '9.98', '1', '0', '0'), ('0', 'east', '1', '2', '-0.02', '0', '0', '10'),
  ('0', 'west', '2', '7', '9.94', '1', '2', '20'), ('0', 'east', '2', '6', '9.95', '1', '1', '30'),
  ('0', 'east', '3', '6', '-0.06', '0', '0', '50'), ('0', 'east', '4', '15', '-0.15', '0', '3', '50'),
  ('0', 'west', '3', '15', '-0.15', '0', '3', '60'), ('0', 'east', '5', '2', '-0.02', '0', '0', '70'),
  ('0', 'east', '6', '3', '-0.03', '0', '0', '70'), ('0', 'west', '4', '15', '-0.15', '0', '4', '80')],
 219.7544240011511)
"""``distnav train`` of the halves, one worker serving both, 100 frames (seed 3): frames, head frames, episodes
per head, episodes.csv's rows (wall time aside) and Σ of the checkpoint's weights (recorded at fbaaf15)."""


def test_a_training_run_repeats_the_recorded_run(task, tmp_path):
    from distnav.train.trainer import train

    cfg = profile_config("paper", task=task.source, out=str(tmp_path / "run"), envs_per_worker=2, n_steps=5,
                         max_episode_steps=15, workers=1, max_frames=100, seed=3, precision="fp32",
                         tensorboard=False, progress_interval=60.0)
    result = train(cfg)
    with open(tmp_path / "run" / "episodes.csv", newline="") as f:
        rows = [tuple(row[k] for k in EPISODE_KEYS) for row in csv.DictReader(f)]
    checkpoint = load_checkpoint(result.checkpoint)
    weights = float(sum(p.double().sum() for p in checkpoint.models.state_dict().values()))
    got = (result.frames, checkpoint.counters["head_frames"], checkpoint.counters["episodes"], rows, weights)
    assert close(got, TRAINED), got


def test_a_workers_reports_leave_once_an_update():
    from distnav.train.worker import Outbox

    class Channel(list):
        put = list.append

    channel = Channel()
    outbox = Outbox(channel)
    for message in [("episode", 1), ("episode", 2), ("update", 3), ("episode", 4)]:
        outbox.put(message)
    assert channel == [("batch", [("episode", 1), ("episode", 2), ("update", 3)])]  # the update sends what waited
    outbox.flush()  # the worker's last words, before "done"
    assert channel[1:] == [("batch", [("episode", 4)])]
    outbox.flush()
    assert len(channel) == 2
