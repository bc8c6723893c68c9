"""The run's budgets (distnav.train.budget): the one stop rule, and a rank's share of the frames between two
synchronisations, simulated with ranks of different speeds."""

from __future__ import annotations

import multiprocessing as mp

import pytest

from distnav.train.budget import Budget, FrameShare
from distnav.train_config import TrainConfig

CTX = mp.get_context("spawn")


def test_the_first_budget_reached_is_named():
    budget = Budget.of(TrainConfig(max_frames=1000, time_budget="2m", episodes=5))
    assert budget.reached({"frames": 999, "episodes": [5, 4]}, 119.0) is None
    assert budget.reached({"frames": 1000, "episodes": [0, 0]}, 0.0) == \
        "the frame budget is reached (1,000 ≥ 1,000 frames)"
    assert budget.reached({"frames": 0, "episodes": [0, 0]}, 120.0) == "the time budget is reached (2m00s ≥ 2m)"
    assert budget.reached({"frames": 0, "episodes": [5, 6]}, 0.0) == "every region has its 5 episodes"
    assert budget.reached({"frames": 0, "episodes": [5, 4]}, 0.0, heads=[0]) is not None  # a worker of head 0
    assert budget.reached({"frames": 0, "episodes": [5, 4]}, 0.0, heads=[1]) is None
    assert budget.heads_done([5, 4]) == [True, False] and Budget().heads_done([5, 4]) == []
    assert Budget().reached({"frames": 10**9, "episodes": [10**9]}, 1e9) is None  # no budget: never


def test_one_rank_may_train_up_to_the_frame_budget_itself():
    share = FrameShare(CTX, 1000, 1.0, 200)
    assert not share.used(999) and share.used(1000)
    assert not FrameShare(CTX, None, 1.0, 0).used(10**15)  # no frame budget: no share to use up


def test_each_rank_gets_its_workers_share_of_the_frames_left():
    shares = [FrameShare(CTX, 1000, f, 400) for f in (0.75, 0.25)]  # 3 workers and 1
    assert [s.limit.value for s in shares] == [400 + 450, 400 + 150]
    for s in shares:
        s.renew(999)
    assert [s.limit.value for s in shares] == [1000, 1000]  # the last frame: one update each, rounded up


@pytest.mark.parametrize("speeds", [(1, 1), (1, 3), (4, 1), (2, 7)])
@pytest.mark.parametrize("sync_every", [5, 40])
def test_ranks_of_any_speed_end_within_one_update_per_worker_of_the_budget(speeds, sync_every):
    """Two ranks of two workers; a worker's update takes ``speed`` ticks and counts 20 frames when it ends; a
    worker checks before each update (stop at the budget, wait while its rank's share is used); every
    ``sync_every`` ticks the ranks add up their frames. The run keeps its budget both ways."""
    budget, per_update, workers = 1000, 20, [2, 2]
    total = sum(workers)
    shares = [FrameShare(CTX, budget, w / total, 0) for w in workers]
    seen = [0, 0]  # each rank's count: the run's at the last synchronisation + its own since
    mine = [0, 0]  # each rank's frames since the last synchronisation
    busy = [[0] * w for w in workers]  # ticks left of each worker's update in flight (0: idle)
    stopped = [[False] * w for w in workers]
    for tick in range(1, 10_000):
        for r, speed in enumerate(speeds):
            for k in range(workers[r]):
                if busy[r][k]:
                    busy[r][k] -= 1
                    if not busy[r][k]:
                        seen[r] += per_update
                        mine[r] += per_update
                if busy[r][k] or stopped[r][k]:
                    continue
                if seen[r] >= budget:  # Budget.reached
                    stopped[r][k] = True
                elif not shares[r].used(seen[r]):
                    busy[r][k] = speed
        if tick % sync_every == 0:
            run_frames = seen[0] - mine[0] + sum(mine)
            seen, mine = [run_frames, run_frames], [0, 0]
            for share in shares:
                share.renew(run_frames)
        if all(all(s) for s in stopped):
            break
    frames = seen[0] - mine[0] + sum(mine)
    assert all(all(s) for s in stopped)
    assert budget <= frames <= budget + total * per_update
