"""What one worker update costs, part by part: the rollout, the loss, the backward pass and the optimizer step of
``--algo a3c`` against ``--algo ppo``'s rollout and epochs, on a Task 2 and a Task 3 worker at 64² (fp32, one
thread, B = 16, 20 steps), with and without the auxiliary decoder. Run by `make bench` (experiments.bench).

Each figure is the mean over ``DISTNAV_BENCH_UPDATES`` updates (default 12) after 3 of warm-up, in this process;
the frames/s is the worker's own (one process, one core), not a run's (several workers share the cores). The
allocator table runs each worker in fresh processes with malloc's own settings and with distnav.allocator's.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import time
from unittest import mock

import torch

UPDATES = int(os.environ.get("DISTNAV_BENCH_UPDATES", "12"))
WARMUP = 3


def update_cost(task_name: str, algo: str, aux: bool, epochs: int = 2, minibatches: int = 2, resolution: int = 64,
                decoder_resolution: int | None = None, fused_replay: bool = True, precision: str = "fp32",
                **changes: object) -> dict[str, float]:
    """Milliseconds an update spends in each part (a3c: collect, loss, backward, step; ppo: collect, epochs) and
    the worker's frames/s, on the first region of ``task_name`` at ``resolution``² (the decoder's target at
    ``decoder_resolution``², None: the model's default; ``fused_replay=False``: PPO's replay runs its LSTM a cell a
    step, :meth:`~distnav.model.RegionHead.sequence`; ``precision="bf16"``: the forward passes under bf16 autocast
    and the models channels-last, as a worker of ``--precision bf16`` runs them); ``changes``: more TrainConfig
    fields (e.g. ``motion="continuous"``)."""
    from distnav.model import RegionHead, RegionModels
    from distnav.precision import autocast, memory_format
    from distnav.train.rollout import EnvBatch
    from distnav.train.shared_optim import make_optimizer
    from distnav.train.trainer import model_for
    from distnav.train.worker import WorkerSpec, make_envs, ppo_update, rollout_loss
    from experiments.bench_train import _setup

    torch.set_num_threads(1)
    task, cfg = _setup(resolution, 16, aux, precision, task_name)
    if decoder_resolution is not None:
        cfg = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, decoder_resolution=decoder_resolution))
    cfg = dataclasses.replace(cfg, algo=algo, ppo_epochs=epochs, ppo_minibatches=minibatches, **changes)
    cfg = dataclasses.replace(cfg, model=model_for(cfg.model, task, cfg.goals))  # the goal as such a run's heads see it
    region = task.region_names[0]
    spec = WorkerSpec(0, region, 0, region, task, cfg, time.time())
    shared = RegionModels(cfg.model, [region])
    local = RegionModels(cfg.model, [region]).to(memory_format=memory_format(precision))  # type: ignore[call-overload]
    optimizer = make_optimizer(cfg.optimizer, shared.parameters(), cfg.lr, cfg.optimizer_eps)
    batch = EnvBatch(make_envs(spec), spec.seed, local)
    sampler = torch.Generator().manual_seed(0)
    local_parts, shared_parts = local.region_modules(region), shared.region_modules(region)
    parts: dict[str, float] = {}

    def timed(name: str, start: float) -> float:
        now = time.perf_counter()
        parts[name] = parts.get(name, 0.0) + now - start
        return now

    sequence = functools.partialmethod(RegionHead.sequence, fused=fused_replay)
    with mock.patch.object(RegionHead, "sequence", sequence):
        for update in range(WARMUP + UPDATES):
            if update == WARMUP:
                parts.clear()
            start = time.perf_counter()
            if algo == "ppo":
                with autocast(precision):
                    with torch.no_grad():
                        rollout = batch.collect(local, region, cfg.n_steps, sampler, lambda *a: None, aux,
                                                keep_inputs=True)
                    start = timed("collect", start)
                    ppo_update(local, local_parts, shared_parts, optimizer, rollout, region, cfg, sampler)
                timed(f"{epochs} epochs × {minibatches} minibatches", start)
            else:
                with autocast(precision):
                    rollout = batch.collect(local, region, cfg.n_steps, sampler, lambda *a: None, aux)
                    start = timed("collect", start)
                    loss = rollout_loss(local, rollout, cfg)
                start = timed("loss", start)
                local.zero_grad()
                loss.total.backward()
                start = timed("backward", start)
                torch.nn.utils.clip_grad_norm_(local.parameters(), cfg.max_grad_norm)
                optimizer.step()
                timed("step", start)
    batch.close()
    total = sum(parts.values())
    return {**{k: 1000 * v / UPDATES for k, v in parts.items()},
            "frames/s": UPDATES * cfg.envs_per_worker * cfg.n_steps / total}


def main() -> None:
    print(f"\nOne worker's update, part by part (ms, mean of {UPDATES}; 64², B = 16, 20 steps, fp32, one thread):")
    print("| task | decoder | algo | parts (ms) | frames/s of the worker |\n|---|---|---|---|---|")
    for task_name in ("2", "3"):
        for aux in (True, False):
            for algo in ("a3c", "ppo"):
                cost = update_cost(task_name, algo, aux)
                print(f"| {task_name} | {'yes' if aux else 'no'} | {algo} | {cells(cost)} |", flush=True)
    print(f"\nPPO with Stable-Baselines3's settings (no decoder; 8 environments × 128 steps, 4 epochs × 4 minibatches "
          f"of 2 sequences): the replay's LSTM fused over each stretch without an episode end, against a cell a step "
          f"(ms, mean of {UPDATES}):")
    print("| task | replay's LSTM | parts (ms) | frames/s of the worker |\n|---|---|---|---|")
    for task_name in ("2", "3"):
        for fused in (False, True):
            cost = update_cost(task_name, "ppo", False, epochs=4, minibatches=4, n_steps=128, envs_per_worker=8,
                               fused_replay=fused)
            print(f"| {task_name} | {'fused' if fused else 'a cell a step'} | {cells(cost)} |", flush=True)
    mirror_table()
    allocator_table()
    bf16_table()


def cells(cost: dict[str, float]) -> str:
    """A row's last two cells: an update's parts (ms) and the worker's frames/s, from :func:`update_cost`."""
    parts = ", ".join(f"{k} {v:.0f}" for k, v in cost.items() if k != "frames/s")
    return f"{parts} | {cost['frames/s']:,.0f}"


def mirror_table() -> None:
    """A Task 3 any-goal worker at its defaults (PPO at Stable-Baselines3's settings, no decoder, the goal in the
    robot's frame) without and with ``--mirror-weight 1``, whose minibatches are each replayed a second time
    mirrored — in every epoch, or with ``--mirror-epochs 1`` in the first only."""
    print(f"\nA Task 3 any-goal worker (PPO, no decoder, the goal in the robot's frame), without and with "
          f"`--mirror-weight 1` (ms, mean of {UPDATES}):")
    print("| mirror weight | mirrored epochs | parts (ms) | frames/s of the worker |\n|---|---|---|---|")
    for weight, epochs in ((0.0, None), (1.0, None), (1.0, 1)):
        cost = update_cost("3", "ppo", False, epochs=4, minibatches=4, n_steps=128, envs_per_worker=8,
                           goals="any", mirror_weight=weight, mirror_epochs=epochs)
        print(f"| {weight:g} | {'–' if not weight else epochs or 'all 4'} | {cells(cost)} |", flush=True)


ANY_GOAL_WORKERS = {
    "A3C, the paper's update (as the any-goal runs of 2026-12-22 trained)": dict(algo="a3c", aux=False, goals="any"),
    "PPO at Stable-Baselines3's settings with the mirror loss (the any-goal default)": dict(
        algo="ppo", aux=False, epochs=4, minibatches=4, n_steps=128, envs_per_worker=8, goals="any", mirror_weight=1.0),
}
"""The Task 3 any-goal workers :func:`allocator_table` measures: :func:`update_cost`'s arguments."""
ROUNDS = 3
""":func:`allocator_table` measures each worker this many times with each allocator, alternating, and keeps the best."""


def allocator_table() -> None:
    """Each Task 3 any-goal worker (:data:`ANY_GOAL_WORKERS`) with malloc's own settings (``DISTNAV_ALLOCATOR=system``,
    as every worker ran before distnav.allocator) against the freed memory kept (every worker's now), each
    measured in a fresh process, :data:`ROUNDS` times alternating, the best of each."""
    from distnav.allocator import ALLOCATOR_ENV

    print(f"\nA Task 3 any-goal worker with malloc's own settings (`{ALLOCATOR_ENV}=system`) and with its freed memory "
          f"kept (distnav.allocator, every worker's default), each in a fresh process (ms, mean of {UPDATES}; the best of {ROUNDS} alternating):")
    print("| worker | allocator | parts (ms) | frames/s of the worker | against malloc's own |\n|---|---|---|---|---|")
    for label, kwargs in ANY_GOAL_WORKERS.items():
        best: dict[str, dict[str, float]] = {}
        for _ in range(ROUNDS):  # alternating, the best of each: the machine's speed drifts within minutes
            for allocator in ("system", "kept"):
                cost = _update_cost_in_a_process(allocator, kwargs)
                if allocator not in best or cost["frames/s"] > best[allocator]["frames/s"]:
                    best[allocator] = cost
        for allocator, cost in best.items():
            print(f"| {label} | {allocator} | {cells(cost)} | {cost['frames/s'] / best['system']['frames/s']:.2f}× |",
                  flush=True)


def _update_cost_in_a_process(allocator: str, kwargs: dict) -> dict[str, float]:
    """:func:`update_cost` of Task 3 with ``kwargs`` in a fresh interpreter whose ``DISTNAV_ALLOCATOR`` is
    ``allocator`` (malloc's settings are the process's, fixed at its first use)."""
    import json
    import subprocess
    import sys

    from distnav.allocator import ALLOCATOR_ENV

    code = ("import json, sys; from distnav.allocator import keep_freed_memory; keep_freed_memory(); "
            "from experiments.bench_update import update_cost; "
            "print(json.dumps(update_cost('3', **json.loads(sys.argv[1]))))")
    env = {**os.environ, ALLOCATOR_ENV: allocator}
    out = subprocess.run([sys.executable, "-c", code, json.dumps(kwargs)], env=env, capture_output=True, text=True,
                         check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def bf16_table() -> None:
    """A Task 3 worker of each algo (no decoder, as an any-goal run trains) in fp32 and in ``--precision bf16``."""
    from distnav.precision import cpu_has_bf16_engines

    print(f"\nA Task 3 worker without the decoder, fp32 against `--precision bf16` (ms, mean of {UPDATES}; this CPU "
          f"{'has' if cpu_has_bf16_engines() else 'has no'} bf16 matrix engines, so `--precision auto` "
          f"{'probes' if cpu_has_bf16_engines() else 'picks fp32'}):")
    print("| algo | precision | parts (ms) | frames/s of the worker |\n|---|---|---|---|")
    for algo in ("a3c", "ppo"):
        for precision in ("fp32", "bf16"):
            if algo == "ppo":  # Stable-Baselines3's settings, the any-goal default
                cost = update_cost("3", algo, False, epochs=4, minibatches=4, precision=precision, n_steps=128,
                                   envs_per_worker=8)
            else:
                cost = update_cost("3", algo, False, precision=precision)
            print(f"| {algo} | {precision} | {cells(cost)} |", flush=True)


if __name__ == "__main__":
    main()
