"""How well each region head of an any-goal run does each of its jobs: crossing each of its doors, and reaching
cells inside its region — the question "where does it fail (region, door)?".

:func:`head_success` plays, for every region and every target of it (each door, and "inside": random cells),
``episodes`` region episodes from random starts in the region with that head alone (no selector: the region is
known), greedy or sampled, and counts the successes. It uses the training's own region envs (the run's profile:
its reward, leaving rule and region target) and its after-hit rule, so a number here is the head's, not the navigator's.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from distnav.env import NavEnv, Target
from distnav.train.rollout import mask_after_hit


@torch.no_grad()
def head_success(trained, episodes: int = 20, seed: int = 0, sample: bool = True, backend: str = "auto",
                 max_steps: int | None = None) -> dict[str, dict[str, float]]:
    """{region: {"door <id> → <region>" or "inside": success rate}} of a trained run (distnav.runs.TrainedRun)."""
    cfg, world, models = trained.train, trained.world, trained.models.eval()
    masked = cfg.mask_blocked
    options = {**cfg.env_options(), "goal": "random"}
    if max_steps is not None:
        options["max_episode_steps"] = max_steps
    generator = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    out: dict[str, dict[str, float]] = {}
    for name in models.region_names:
        env = NavEnv(world.task, region=name, world=world, backend=backend, **options)
        k = world.region_index(name)
        graph = world.graph
        jobs: list[tuple[str, Target | None]] = [
            (f"door {d} → {world.region_names[graph.doors[d].other(k)]}", env.door_target(d))
            for d in graph.regions[k].doors]
        jobs.append(("inside", None))
        out[name] = {}
        for label, target in jobs:
            wins = 0
            for i in range(episodes):
                goal: tuple[float, float] | Target
                if target is None:
                    cell = int(rng.choice(np.flatnonzero(world.cell_region == k)))
                    x, y = world.grid.positions[cell]
                    goal = (float(x), float(y))
                else:
                    goal = target
                obs, info = env.reset(seed=seed * 10_000 + i, options={"goal": goal})
                hidden = models.initial_hidden(1)
                stepped = False
                while True:
                    embedding = models.embed(obs["image"][None])
                    logits, _, hidden = models.act(name, embedding, obs["goal"][None], hidden, obs["last_action"][None],
                                                   np.asarray(info["pose_estimate"], np.float32)[None])
                    if masked:  # as the run trained and its navigator acts: no forward right after a blocked one
                        logits, _ = mask_after_hit(logits, obs["last_action"][None], np.array([stepped]))
                    stepped = True
                    if sample:
                        action = int(torch.multinomial(F.softmax(logits, -1), 1, generator=generator)[0, 0])
                    else:
                        action = int(logits.argmax(-1)[0])
                    obs, _, terminated, truncated, info = env.step(action)
                    if terminated or truncated:
                        break
                wins += int(info["is_success"])
            out[name][label] = wins / episodes
        env.close()
    return out
