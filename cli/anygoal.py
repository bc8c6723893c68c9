"""`distnav episodes` and `distnav navigate`: any-goal navigation's evaluation set and a single walk."""

from __future__ import annotations

from pathlib import Path

import click

from distnav.nav import EPISODE_MIN_ACTIONS
from distnav.nav.settings import DEFAULTS
from .nav import run_dir_type
from .options import backend_option, motion_options, task_option


@click.command()
@task_option
@click.option("--count", type=click.IntRange(min=1), default=500, show_default=True, help="Episodes to draw.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the draw (the same seed, the same file).")
@click.option("--min-actions", type=click.IntRange(min=1), default=EPISODE_MIN_ACTIONS, show_default=True,
              help="Fewest actions between an episode's start and goal.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="The episodes file (JSON; gzipped when it ends in .gz).")
def episodes(task, count, seed, min_actions, out):
    """Draw a fixed set of start → goal episodes over the whole building (habitat-lab PointNav's fields, plus the
    regions and doors on each shortest path) for `distnav evaluate --episodes`."""
    from collections import Counter

    from distnav.nav.episodes import door_bucket, sample_episodes, write_episodes
    from distnav.world.world import World

    world = World.load(task)
    data = sample_episodes(world, count, seed, min_actions)
    write_episodes(data, out)
    buckets = Counter(door_bucket(e["num_doors"]) for e in data["episodes"])
    actions = [e["geodesic_actions"] for e in data["episodes"]]
    click.echo(f"wrote {out}: {count} episodes of {world.task.name} (seed {seed}), shortest paths "
               f"{min(actions)}–{max(actions)} actions; doors on them: "
               + ", ".join(f"{b}: {buckets[b]}" for b in ("0", "1", "2", "3+")))


@click.command()
@click.option("--run", "run_dir", type=run_dir_type, required=True, help="A trained run (after `distnav build-db`).")
@click.option("--from", "from_region", default=None, help="Start at this region's centre cell (facing +x).")
@click.option("--start", nargs=3, type=float, default=None, metavar="X Y THETA_DEG",
              help="Start pose: metres and degrees, global frame [default: the task's start].")
@click.option("--to", "to_region", default=None, help="A room goal: success on entering any cell of this region.")
@click.option("--goal", nargs=2, type=float, default=None, metavar="X Y", help="A pose goal: its cell, metres.")
@click.option("--goal-heading", type=float, default=None, metavar="THETA_DEG",
              help="With --goal: the heading the robot must end in, degrees.")
@click.option("--max-steps", type=click.IntRange(min=1), default=DEFAULTS.max_steps, show_default=True)
@click.option("--seed", type=int, default=DEFAULTS.seed, show_default=True, help="Seed of the sampled actions.")
@click.option("--greedy", is_flag=True, help="Take the most likely action instead of sampling.")
@click.option("--video", "video_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the walk as a video: the camera frame beside the map, the path, the region voted, the plan's "
                   "next door, the action (MP4 with the 'video' extra, else GIF; a name ending in .gif: GIF).")
@motion_options
@backend_option
def navigate(run_dir, from_region, start, to_region, goal, goal_heading, max_steps, seed, greedy, video_path, motion,
             actuation_noise, noise_multiplier, views, relocalise, backend):
    """Walk one episode with a run's navigator: print the plan over the region graph, each region entered, the
    result. A run trained with --goals any goes anywhere; a route-trained run takes --goal poses only."""
    import numpy as np

    from distnav.env import NavEnv
    from distnav.errors import ConfigError
    from distnav.nav.metrics import summarize
    from distnav.nav.navigator import Navigator
    from distnav.nav.plan import plan_route
    from distnav.nav.settings import check_relocalise
    from distnav.nav.trials import metres_to_goal, trial_result
    from distnav.runs import open_run

    check_relocalise(motion, relocalise)
    if (to_region is None) == (goal is None):
        raise ConfigError("navigate: give exactly one of --to REGION or --goal X Y")
    if from_region is not None and start is not None:
        raise ConfigError("navigate: give at most one of --from REGION or --start X Y THETA_DEG")
    trained = open_run(run_dir)
    world = trained.world
    env = NavEnv(world.task, world=world, backend=backend, max_episode_steps=max_steps, motion=motion,
                 actuation_noise=actuation_noise, noise_multiplier=noise_multiplier, views=views)
    if from_region is not None:
        x, y, _ = world.graph.regions[world.graph.region_index(from_region)].centre
        start_pose = (x, y, 0.0)
    elif start is not None:
        start_pose = (start[0], start[1], float(np.deg2rad(start[2])))
    else:
        start_pose = tuple(world.poses_xyt[world.start_pose])
    if to_region is not None:
        target, nav_goal = to_region, to_region
    else:
        heading = None if goal_heading is None else float(np.deg2rad(goal_heading))
        target = tuple(goal) if heading is None else (goal[0], goal[1], heading)
        nav_goal = list(goal) + ([] if goal_heading is None else [goal_heading])
    obs, info = env.reset(options={"pose": start_pose, "goal": target})
    nav = Navigator.from_run(trained, sample=not greedy, seed=seed, relocalise=relocalise)
    x, y, theta = info["pose"]
    nav.reset(goal=nav_goal, start=(x, y, float(np.rad2deg(theta))))
    graph = world.graph
    if nav.planner is not None:
        goal_region = nav.planner.resolver.resolve(nav_goal if isinstance(nav_goal, str) else nav_goal[:2]).region
        plan = plan_route(graph, graph.region_index(info["region"]), goal_region)
        click.echo(f"plan: {plan.describe(graph)} (doors {plan.doors}, ~{plan.cost:.0f} actions)")
    click.echo(f"start {info['region']} ({info['pose'][0]:.1f}, {info['pose'][1]:.1f}), goal {info['target']}: "
               f"{info['geodesic_distance']} actions at best")
    shortest, acting, steps = info["geodesic_distance"], None, 0
    poses, voted, taken, doors = [info["pose_index"]], [], [], []  # what the video draws
    path, belief = [np.asarray(info["pose"])], [np.asarray(info["pose"])]  # continuous motion: true and believed
    walked, where = 0.0, info["pose"][:2]  # metres the true pose moved (continuous motion: not the lattice path's)
    while True:
        action = nav.act(obs)
        belief[-1] = nav.pose[0].copy() if np.isfinite(nav.pose[0]).all() else belief[-1]
        steps += 1
        name = nav.region_names[int(nav.selected[0])]
        if nav.has_selector:
            voted.append(world.region_names.index(name))
        taken.append(int(action))
        doors.append(-1 if nav.plan_doors is None else int(nav.plan_doors[0]))
        if name != acting:
            door = "" if nav.planner is None or nav.planner.doors[0] < 0 else f", heading for door {nav.planner.doors[0]}"
            click.echo(f"  step {steps - 1:4d}: acting in {name} (robot in {info['region']}){door}")
            acting = name
        obs, _, terminated, truncated, info = env.step(action)
        poses.append(info["pose_index"])
        path.append(np.asarray(info["pose"]))
        belief.append(np.asarray(info["pose_estimate"]))
        walked += float(np.hypot(info["pose"][0] - where[0], info["pose"][1] - where[1]))
        where = info["pose"][:2]
        if terminated or truncated:
            break
    metres_to: dict[bytes, np.ndarray] = {}
    h = world.grid.num_headings
    trial = trial_result(world, info, poses, int(shortest), float(metres_to_goal(env, metres_to)[poses[0] // h]),
                         float(metres_to_goal(env, metres_to)[poses[-1] // h]), voted if nav.has_selector else None,
                         world.pose_region, taken, None if nav.plan_doors is None else doors,
                         walked if env.continuous else None, path if env.continuous else None,
                         belief if env.continuous else None)
    row = summarize([trial])
    click.echo(f"{'success' if trial.success else 'failure'}: {trial.actions} actions ({trial.shortest} at best, "
               f"SPL {row['spl']:.2f}; {trial.walked_metres:.1f} m walked, {trial.shortest_metres:.1f} m at best, "
               f"SPL (m) {row['spl_metres']:.2f}), {trial.collisions} hits, ended in {info['region']} "
               f"{trial.final_distance} actions from the goal")
    if env.continuous:  # what the navigator believed at the end, against where the robot was
        believed, true = nav.pose[0], np.asarray(info["pose"])
        click.echo(f"pose at the end: believed ({believed[0]:.2f}, {believed[1]:.2f}), true ({true[0]:.2f}, "
                   f"{true[1]:.2f}): {float(np.hypot(*(believed[:2] - true[:2]))):.2f} m apart"
                   f"{' (re-localised)' if relocalise else ' (dead reckoning)'}")
    if video_path is not None:
        from distnav.nav import video

        star = None if to_region is not None else world.grid.positions[world.goal_cell_of(np.asarray(goal))]
        title = f"{run_dir.name}: to {info['target']} (seed {seed}{', greedy' if greedy else ''})"
        written = video.write_episode(video_path, trial, world, title=title, goal=star, backend=backend)
        click.echo(f"wrote {written}", err=True)
