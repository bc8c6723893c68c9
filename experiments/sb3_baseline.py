"""Stable-Baselines3's PPO on distnav's Gymnasium env at the any-goal study's frames: a peer from outside.

One SB3 PPO per task, trained on ``gym.make("distnav/Nav-v0", task=T, goal="random")`` with the episode options
of the study's goal-conditioned A3C baseline (random starts, random goals, the 'shaped' profile's reward: what
``distnav train --regions none --goals any`` trains on), on the same cores, to the same frame budget; then
evaluated over the task's fixed episodes and on its route by the trial loop every other row goes through, its
row merged into experiments/results/anygoal/task<T>-{episodes,route}.json, which the any-goal report is
written from (experiments/report/anygoal.py).

The learner is SB3's as it comes for images: ``MultiInputPolicy`` (NatureCNN on the image, the goal and the last
action beside it, no memory) with the RL Zoo's Atari PPO hyperparameters (:data:`HYPERPARAMETERS`, linear
learning-rate and clip schedules over the budget). One input is distnav's: the goal in the robot's frame as
distance and bearing (:class:`distnav.wrappers.RobotFrameGoal`), the input distnav's any-goal heads read — from
the paper's global goal a policy without memory cannot tell where the goal lies.

    python -m experiments.sb3_baseline --tasks 1 2       # 1,000,000 frames a task, then 200 episodes each
    python -m experiments.sb3_baseline --tasks 3         # 2,500,000 frames, then 500 episodes
    python -m experiments.sb3_baseline --tasks 3 --stages evaluate report   # evaluate what is trained

Training resumes from its last checkpoint (every :data:`SAVE_EVERY` frames, and on Ctrl-C); a run with its
budget is kept. Each run folder holds ``model.zip``, ``state.json`` (frames and seconds trained) and
``config.json`` (seed, budget, hyperparameters, env options, versions, machine).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from distnav.errors import DistnavError
from distnav.io import atomic_write
from experiments.anygoal import EPISODES, EPISODE_SEED, RUNS, episodes_file
from experiments.commands import distnav
from experiments.common import RESOLUTION, exit_status, run_stages
from experiments.report.anygoal import KINDS, actions_suffix, results_json, write_report

STAGES = ("train", "evaluate", "report")
BUDGETS = {"1": 1_000_000, "2": 1_000_000, "3": 2_500_000}
"""Frames a task's run trains: the budgets the issue sets the any-goal runs (Tasks 1 and 2: 1M; Task 3: 2.5M)."""
ENVS = 8
HYPERPARAMETERS = {"n_steps": 128, "n_epochs": 4, "batch_size": 256, "learning_rate": 2.5e-4, "clip_range": 0.1,
                   "ent_coef": 0.01, "vf_coef": 0.5}
"""The RL Zoo's PPO for Atari (rl-baselines3-zoo hyperparams/ppo.yml, ``atari``: 8 envs, learning rate and clip
range decayed linearly to 0 over the budget); the rest at SB3's defaults (γ 0.99, GAE λ 0.95)."""
SAVE_EVERY = 100_000
"""Frames between checkpoints."""
LABEL = "sb3-ppo-polar"
"""The run folder's name before its seed: runs/anygoal/task<T>/shaped/sb3-ppo-polar-s<seed>."""


def run_dir(task: str, seed: int) -> Path:
    return RUNS / f"task{task}" / "shaped" / f"{LABEL}-s{seed}"


def env_options() -> dict:
    """The NavEnv options of the study's goal-conditioned A3C baseline (``--regions none --goals any``, 'shaped')."""
    from distnav.train_config import TrainConfig

    return TrainConfig(goals="any", baseline_start="random").env_options()


def make_env(world, **options):
    from distnav.env import NavEnv
    from distnav.wrappers import RobotFrameGoal

    return RobotFrameGoal(NavEnv(world.task, world=world, **options))


def load_world(task: str, resolution: int):
    from distnav.env import load_world as load

    return load(task, resolution)


def _linear(start: float):
    return lambda remaining: remaining * start  # SB3 passes the share of the budget left (1 → 0)


def _read_state(out: Path) -> dict:
    path = out / "state.json"
    return json.loads(path.read_text()) if path.is_file() else {"frames": 0, "trained_s": 0.0}


def _save(model, out: Path, trained_s: float) -> None:
    """model.zip and state.json, each written to a temporary file and renamed: a kill never leaves half of one."""
    tmp = out / "model.tmp.zip"
    model.save(tmp)
    os.replace(tmp, out / "model.zip")
    state = json.dumps({"frames": int(model.num_timesteps), "trained_s": round(trained_s, 1)}) + "\n"
    atomic_write(out / "state.json", lambda path: path.write_text(state))


def train(task: str, args) -> Path:
    """Train (or resume, or keep) the task's run; → its folder."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv
    from tqdm import tqdm

    from distnav.runs import this_machine

    out, budget = run_dir(task, args.seed), args.budget or BUDGETS[task]
    state = _read_state(out)
    if state["frames"] >= budget:
        print(f"{out}: trained to {state['frames']:,} frames, kept", flush=True)
        return out
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(args.threads)
    world = load_world(task, args.resolution)
    world.ensure_cache("auto", progress=True)
    options = env_options()
    venv = DummyVecEnv([lambda: make_env(world, **options) for _ in range(args.envs)])
    import stable_baselines3

    config = {"task": task, "seed": args.seed, "budget_frames": budget, "envs": args.envs, "threads": args.threads,
              "resolution": args.resolution, "policy": "MultiInputPolicy", "hyperparameters": HYPERPARAMETERS,
              "schedules": "learning_rate and clip_range linear to 0 over the budget", "env_options": options,
              "goal_input": "RobotFrameGoal (distance and bearing from the believed pose)",
              "stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__, "machine": this_machine()}
    atomic_write(out / "config.json", lambda path: path.write_text(json.dumps(config, indent=2) + "\n"))
    params = {**HYPERPARAMETERS, "learning_rate": _linear(HYPERPARAMETERS["learning_rate"]),
              "clip_range": _linear(HYPERPARAMETERS["clip_range"])}
    if (out / "model.zip").is_file():
        model = PPO.load(out / "model.zip", env=venv, device="cpu", custom_objects=params)
        print(f"{out}: resuming at {model.num_timesteps:,} frames", flush=True)
    else:
        model = PPO("MultiInputPolicy", venv, seed=args.seed, device="cpu", verbose=0, **params)
    start, before = time.monotonic(), float(state["trained_s"])
    bar = tqdm(total=budget, initial=model.num_timesteps, desc=f"SB3 PPO, task {task}", unit="frame",
               unit_scale=True, dynamic_ncols=True)

    class Progress(BaseCallback):
        saved = model.num_timesteps

        def _on_step(self) -> bool:
            bar.update(self.model.num_timesteps - bar.n)
            return True

        def _on_rollout_end(self) -> None:
            if self.model.num_timesteps - self.saved >= SAVE_EVERY:
                _save(self.model, out, before + time.monotonic() - start)
                self.saved = self.model.num_timesteps

    try:
        model.learn(budget - model.num_timesteps, callback=Progress(), reset_num_timesteps=False)
    except KeyboardInterrupt:  # saved below, before this line is printed
        raise DistnavError(f"{out}: interrupted at {model.num_timesteps:,} frames and saved; the same command "
                           "resumes it") from None
    finally:  # a finished, failed or interrupted run keeps what it learnt
        _save(model, out, before + time.monotonic() - start)
        bar.close()
    print(f"{out}: {model.num_timesteps:,} frames in {(before + time.monotonic() - start) / 60:.1f} min", flush=True)
    return out


class SB3Policy:
    """A trained SB3 model as a :class:`distnav.nav.protocols.Policy` of the trial loop (no selector, no memory)."""

    has_selector = False
    region_names: list[str] = []
    selected = None

    def __init__(self, model, greedy: bool = False):
        self.model, self.greedy = model, greedy

    def reset(self, batch: int, seed: int | None = None, *, start=None) -> None:
        import torch

        torch.manual_seed(0 if seed is None else seed)  # SB3 samples its actions with torch's generator

    def act_batch(self, images, goals, rows, last_actions=None) -> np.ndarray:
        obs = {"image": images, "goal": goals, "last_action": last_actions}
        return self.model.predict(obs, deterministic=self.greedy)[0]


def evaluation_settings(task: str, kind: str, greedy: bool):
    """The settings experiments.anygoal evaluates its runs by (kind 'episodes': the task's fixed episodes;
    'route': from the task's start), so the rows share a table."""
    from distnav.nav.settings import EvaluationSettings

    if kind == "episodes":
        return EvaluationSettings(trials=EPISODES[task], episodes=str(episodes_file(task)), sample=not greedy)
    return EvaluationSettings(sample=not greedy)


def evaluate(task: str, args) -> None:
    import torch
    from stable_baselines3 import PPO

    from distnav.nav.episodes import read_episodes
    from distnav.nav.evaluate import EvaluationReport, _evaluate_policy
    from experiments.reproduce import merge_results

    out = run_dir(task, args.seed)
    if not (out / "model.zip").is_file():
        raise DistnavError(f"{out}: no model.zip (train it first: --stages train)")
    torch.set_num_threads(args.threads)
    state, config = _read_state(out), json.loads((out / "config.json").read_text())
    world = load_world(task, config["resolution"])
    world.ensure_cache("auto", progress=True)
    episodes_path = episodes_file(task)
    if not episodes_path.is_file():
        distnav("episodes", "--task", task, "--count", str(EPISODES[task]), "--seed", str(EPISODE_SEED),
                "--out", str(episodes_path))
    policy = SB3Policy(PPO.load(out / "model.zip", device="cpu"), greedy=args.greedy)
    for kind in KINDS:
        settings = evaluation_settings(task, kind, args.greedy)
        episodes = read_episodes(episodes_path, world) if kind == "episodes" else None
        envs = [make_env(world, max_episode_steps=settings.max_steps, start=settings.starts)
                for _ in range(min(settings.batch, settings.trials))]
        row = _evaluate_policy(policy, LABEL, "run", world, len(envs), settings.trials, settings.max_steps,
                               settings.seed, "auto", True, run_dir=str(out), envs=envs, episodes=episodes)
        row.budget = {"time_budget": None, "max_frames": config["budget_frames"], "episodes": None,
                      "trained_frames": state["frames"], "trained_s": state["trained_s"]}
        row.record = {"train_options": [f"Stable-Baselines3 {config['stable_baselines3']} PPO, {config['policy']}, "
                                        f"RL Zoo Atari hyperparameters, {config['envs']} envs, goal as distance and "
                                        "bearing (RobotFrameGoal)"],
                      "profile": "shaped", "goals": "any", "seed": config["seed"], "precision": "fp32",
                      "frames": state["frames"], "kept_frames": state["frames"],
                      "train_minutes": round(state["trained_s"] / 60, 1), "machine": config["machine"]}
        path = results_json(task, kind, actions_suffix(args.greedy))
        fresh = EvaluationReport(world.task.name, settings.recorded(), [row]).to_json()
        old = json.loads(path.read_text()) if path.is_file() else {}
        if old.get("settings") == fresh["settings"]:
            fresh["references"] = old.get("references", {})  # the oracle's and random's rows stand
        merged = merge_results(path, fresh)
        print(f"{path}: {LABEL} {merged['runs'][str(out)]['successes']}/{settings.trials}", flush=True)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m experiments.sb3_baseline", description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", nargs="+", default=["1"], choices=sorted(BUDGETS))
    p.add_argument("--budget", type=int, default=None, help="Frames a run trains [default: the task's, BUDGETS]")
    p.add_argument("--seed", type=int, default=1, help="Training seed")
    p.add_argument("--envs", type=int, default=ENVS, help="Environments stepped together (the Zoo's 8)")
    p.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="torch threads (the cores)")
    p.add_argument("--resolution", type=int, default=RESOLUTION)
    p.add_argument("--greedy", action="store_true", help="Evaluate with each step's most likely action")
    p.add_argument("--stages", nargs="+", default=list(STAGES), choices=STAGES)
    args = p.parse_args(argv)
    if args.budget is not None and args.budget <= 0:
        p.error(f"--budget: must be a positive frame count, got {args.budget}")
    if args.envs <= 0:
        p.error(f"--envs: must be positive, got {args.envs}")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)

    def work() -> None:
        for task in args.tasks:
            run_stages(args.stages, {"train": lambda: train(task, args), "evaluate": lambda: evaluate(task, args)})
        if "report" in args.stages:
            write_report()

    try:
        return exit_status("experiments.sb3_baseline", work)
    except DistnavError as err:  # one line naming the run folder or file, as the CLI's errors do
        print(f"experiments.sb3_baseline: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
