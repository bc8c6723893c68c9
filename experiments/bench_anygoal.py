"""Any-goal benchmarks: the cost of building Task 3's region graph, and navigator steps/s with planning on.

The navigator is a randomly initialised model of the paper's sizes with a kNN selector over the database
(speed does not depend on the weights), stepped over ``DISTNAV_BENCH_TASK``'s (default 3) fixed episodes in
lockstep, with and without the plan (the same heads told the goal directly). One thread, 64².
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

TASK = os.environ.get("DISTNAV_BENCH_TASK", "3")
RESOLUTION = int(os.environ.get("DISTNAV_BENCH_RES", "64"))


def graph_build_seconds(world, repeats: int = 3) -> float:
    """Seconds to build ``world``'s region graph from its lattice (the best of ``repeats``)."""
    from distnav.world.graph import build_graph

    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        build_graph(world)
        best = min(best, time.perf_counter() - start)
    return best


def planned_steps_per_second(world, models, selector, episodes: list[dict], batch: int, max_steps: int,
                             plan: bool) -> float:
    """Navigator steps/s over ``episodes`` (env steps included), ``batch`` in lockstep; ``plan``: any-goal's."""
    from distnav.nav.goals import GoalPlanner, GoalResolver
    from distnav.nav.navigator import Navigator
    from distnav.nav.trials import make_trial_envs, run_trials

    planner = GoalPlanner(world.graph, GoalResolver(world.graph, world)) if plan else None
    nav = Navigator(models, selector, planner=planner)
    envs = make_trial_envs(world, batch, max_steps)
    start = time.perf_counter()
    results = run_trials(nav, envs, len(episodes), progress=False, episodes=episodes)
    return sum(r.actions for r in results) / (time.perf_counter() - start)


def main() -> None:
    import torch

    from distnav.model import ModelConfig, RegionModels
    from distnav.nav.database import build_database, model_embed_fn
    from distnav.nav.episodes import sample_episodes
    from distnav.nav.selector import KNNSelector
    from distnav.world.world import World

    torch.set_num_threads(1)
    world = World.load(TASK, resolution=RESOLUTION)
    world.ensure_cache(progress=True)
    print(f"task {world.task.name}: {world.grid.num_cells} cells, {len(world.region_names)} regions, one thread")
    print(f"  region graph built in {1e3 * graph_build_seconds(world):8.1f} ms ({len(world.graph.doors)} doors)")
    torch.manual_seed(0)
    models = RegionModels(ModelConfig(resolution=RESOLUTION), world.region_names).eval()
    with tempfile.TemporaryDirectory() as tmp:
        db = build_database(world, model_embed_fn(models), Path(tmp) / "db.h5", progress=False)
    selector = KNNSelector(world.region_names).fit(db.embeddings, db.regions)
    episodes = sample_episodes(world, 100, seed=0)["episodes"]
    for batch, steps in ((1, 100), (100, 100)):
        rates = [planned_steps_per_second(world, models, selector, episodes[:batch if batch > 1 else 2], batch, steps,
                                          plan) for plan in (True, False)]
        print(f"  navigator, {batch:3d} in lockstep: {rates[0]:8,.0f} steps/s planning, {rates[1]:8,.0f} without "
              f"({rates[0] / rates[1]:.2f}×)")


if __name__ == "__main__":
    main()
