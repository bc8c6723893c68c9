"""Continuous motion's cost (distnav.world.motion): steps/s of one env under each motion and noise model, with
cached views, and the frames/s of a worker (A3C, no decoder, 64², B = 16, one thread) on the lattice beside
continuous motion under the robot model, on Tasks 1, 2 and 3. Run by `make bench` (experiments.bench).

The issue's bar (#43): training under continuous motion keeps at least half the lattice's frames/s. The
observation path is the observation cache's nearest lattice view (its error: at most half a cell's diagonal and
half a turn; docs/environment.md), or with ``views="dense"`` the nearest of the denser views (distnav.world.views:
at most 0.14 m and 11.25°; the last columns, where the task's dense views are rendered: "not built" otherwise);
``DISTNAV_BENCH_STEPS`` sets the env steps timed per row (default 4000).
"""

from __future__ import annotations

import os
import time

import numpy as np

STEPS = int(os.environ.get("DISTNAV_BENCH_STEPS", "4000"))
MOTIONS = [("lattice", "none", "lattice"), ("continuous", "none", "lattice"), ("continuous", "gaussian", "lattice"),
           ("continuous", "robot", "lattice"), ("continuous", "robot", "dense")]
"""(motion, actuation noise, views) of the env rows."""


def dense_views_built(world) -> bool:
    """Whether the task's denser views are rendered: a benchmark does not render them (Task 3's take a quarter of
    an hour or more here; `distnav scene build --task 3 --resolution 64 --dense-views` does)."""
    from distnav.world import cache as obs_cache
    from distnav.world.render import select_backend

    backend = select_backend("auto")
    return obs_cache.is_valid_cache(world.views_path(backend), world.views_hash(backend))


def env_steps_per_second(task_name: str, motion: str, noise: str, views: str = "lattice", steps: int = STEPS) -> float:
    """Random-action steps/s of one NavEnv of ``task_name`` at 64² (cached views), resets included."""
    from distnav.config import load_task
    from distnav.env import NavEnv, load_world

    task = load_task(task_name, resolution=64)
    world = load_world(task)
    world.ensure_cache(progress=False)
    if views == "dense" and not dense_views_built(world):
        return float("nan")
    env = NavEnv(task, world=world, start="random", motion=motion, actuation_noise=noise, views=views)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    actions = rng.choice(3, size=steps, p=[0.6, 0.2, 0.2])
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(int(action))
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def main() -> None:
    from experiments.bench_update import update_cost

    print(f"\nOne env's steps/s (random actions, cached 64² views, {STEPS:,} steps):")
    print("| task | " + " | ".join(f"{m} ({n}{', dense views' if v == 'dense' else ''})" for m, n, v in MOTIONS)
          + " |\n|---|" + "---|" * len(MOTIONS))
    for task_name in ("1", "2", "3"):
        rates = [env_steps_per_second(task_name, m, n, v) for m, n, v in MOTIONS]
        print(f"| {task_name} | " + " | ".join("not built" if r != r else f"{r:,.0f}" for r in rates) + " |",
              flush=True)
    print("\nOne worker's frames/s (A3C, no decoder, 64², B = 16, 20 steps, one thread):")
    print("| task | lattice | continuous (robot) | ratio | continuous (robot), dense views | ratio |\n"
          "|---|---|---|---|---|---|")
    for task_name in ("1", "2", "3"):
        lattice = update_cost(task_name, "a3c", False)["frames/s"]
        noisy = update_cost(task_name, "a3c", False, motion="continuous", actuation_noise="robot")["frames/s"]
        from distnav.env import load_world

        dense = (update_cost(task_name, "a3c", False, motion="continuous", actuation_noise="robot",
                             views="dense")["frames/s"] if dense_views_built(load_world(task_name, 64)) else None)
        said = "not built | –" if dense is None else f"{dense:,.0f} | {dense / lattice:.2f}"
        print(f"| {task_name} | {lattice:,.0f} | {noisy:,.0f} | {noisy / lattice:.2f} | {said} |", flush=True)


if __name__ == "__main__":
    main()
