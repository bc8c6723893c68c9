"""Continuous motion's cost (distnav.world.motion): steps/s of one env under each motion and noise model, with
cached views, and the frames/s of a worker (A3C, no decoder, 64², B = 16, one thread) on the lattice beside
continuous motion under the robot model, on Tasks 1, 2 and 3. Run by `make bench` (experiments.bench).

The issue's bar (#43): training under continuous motion keeps at least half the lattice's frames/s. The
observation path is the observation cache's nearest lattice view (its error: at most half a cell's diagonal and
half a turn; docs/environment.md), or with ``views="dense"`` the nearest of the denser views (distnav.world.views:
at most 0.14 m and 11.25°; the last column, its cache built first if missing); ``DISTNAV_BENCH_STEPS`` sets the
env steps timed per row (default 4000).
"""

from __future__ import annotations

import os
import time

import numpy as np

STEPS = int(os.environ.get("DISTNAV_BENCH_STEPS", "4000"))
MOTIONS = [("lattice", "none", "lattice"), ("continuous", "none", "lattice"), ("continuous", "gaussian", "lattice"),
           ("continuous", "robot", "lattice"), ("continuous", "robot", "dense")]
"""(motion, actuation noise, views) of the env rows."""


def env_steps_per_second(task_name: str, motion: str, noise: str, views: str = "lattice", steps: int = STEPS) -> float:
    """Random-action steps/s of one NavEnv of ``task_name`` at 64² (cached views), resets included."""
    from distnav.config import load_task
    from distnav.env import NavEnv, load_world

    task = load_task(task_name, resolution=64)
    world = load_world(task)
    world.ensure_cache(progress=False)
    if views == "dense":
        world.ensure_views(progress=True)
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
        print(f"| {task_name} | " + " | ".join(f"{r:,.0f}" for r in rates) + " |", flush=True)
    print("\nOne worker's frames/s (A3C, no decoder, 64², B = 16, 20 steps, one thread):")
    print("| task | lattice | continuous (robot) | ratio | continuous (robot), dense views | ratio |\n"
          "|---|---|---|---|---|---|")
    for task_name in ("1", "2", "3"):
        lattice = update_cost(task_name, "a3c", False)["frames/s"]
        noisy = update_cost(task_name, "a3c", False, motion="continuous", actuation_noise="robot")["frames/s"]
        dense = update_cost(task_name, "a3c", False, motion="continuous", actuation_noise="robot",
                            views="dense")["frames/s"]
        print(f"| {task_name} | {lattice:,.0f} | {noisy:,.0f} | {noisy / lattice:.2f} | {dense:,.0f} | "
              f"{dense / lattice:.2f} |", flush=True)


if __name__ == "__main__":
    main()
