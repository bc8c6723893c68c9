"""Pose error over long noisy walks: dead reckoning alone beside re-localisation with the run's own database.

A run's encoder and its embedding database (``distnav build-db``) on its task, under continuous motion
(distnav.world.motion) with the chosen noise model: ``--walks`` walks of ``--steps`` commands each, from random
starts, actions mostly forward (a robot that roams: 60 % forward, 20 % each turn), the camera rendered live where
the robot truly stands. At every step the robot's belief is dead-reckoned by its odometry, once alone and once
corrected by :class:`distnav_runtime.relocalise.Relocaliser` from the view it sees; the position and heading
errors against the true pose are recorded. Writes a JSON (``--out``) of the settings, the medians at the last
step and over the last fifth of the steps, and the machine.

    python -m experiments.relocalisation --run runs/reproduce/task2/sparse/regional-s2 --noise robot \\
        --out experiments/results/relocalisation/task2-robot.json
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch

from distnav.io import atomic_write


def dense_database(trained, backend: str = "auto", batch: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """(embeddings, poses) of every view of the denser view cache (distnav.world.views: positions ≤ 0.2 m apart,
    16 headings) by the run's encoder: its ``embeddings-dense.h5`` where `distnav build-db --dense-views` built one
    (checked against its checkpoint), else embedded here (the cache rendered first if missing)."""
    from tqdm import tqdm

    from distnav.nav.database import load_run_database

    if trained.folder.dense_embeddings.is_file():
        built = load_run_database(trained, "dense")
        return np.asarray(built.embeddings, dtype=np.float32), np.asarray(built.poses, dtype=np.float64)
    world = trained.world
    world.ensure_views(backend, progress=True)
    views = world.open_views(backend)
    out = np.zeros((len(views), trained.models.config.embedding_dim), dtype=np.float32)
    with torch.no_grad():
        for first in tqdm(range(0, len(views), batch), desc="embedding the dense views", unit="batch", leave=False):
            out[first:first + batch] = trained.models.embed(np.ascontiguousarray(views.images[first:first + batch]))
    return out, np.asarray(views.poses, dtype=np.float64)


def sweep_errors(run: Path, noise: str, multiplier: float, walks: int, steps: int, seed: int,
                 backend: str = "auto", views: str = "lattice", sweep=(None,)) -> list[dict]:
    """Per walk and step, the position (m) and heading (°) errors of dead reckoning and of re-localisation
    (``views``: the database of the run's lattice views, or of the denser views), for each of the relocaliser's
    ``sweep`` of settings (RelocaliseSettings; a dict: values replacing the database's defaults,
    distnav_runtime.relocalise.settings_for; None: those defaults) → one :func:`summarise` each, with the settings
    used. A walk (its commands, true poses, views and odometry) does not depend on the belief, so it is walked and
    embedded once and each setting's belief is replayed along it."""
    from distnav.env import NavEnv
    from distnav.nav.database import load_database
    from distnav.runs import RunDir, open_run
    from distnav.world.motion import dead_reckon
    from distnav_runtime.relocalise import Relocaliser, settings_for

    trained = open_run(run)
    if views == "dense":
        database = dense_database(trained, backend)
    else:
        loaded = load_database(RunDir(run).embeddings)
        database = (loaded.embeddings, loaded.poses)
    base = settings_for(database[1])  # the database's defaults, which the sweep's values replace
    sweep = [dataclasses.replace(base, **s) if isinstance(s, dict) else s for s in sweep]
    relocalisers = [Relocaliser(*database, settings) for settings in sweep]
    env = NavEnv(trained.world.task, world=trained.world, start="random", cache=False, backend=backend,
                 motion="continuous", actuation_noise=noise, noise_multiplier=multiplier, max_episode_steps=10 * steps)
    rng = np.random.default_rng(seed)
    errors = [{k: np.zeros((walks, steps)) for k in ("dr_m", "dr_deg", "rl_m", "rl_deg")} for _ in sweep]
    accepted = [0] * len(sweep)
    for w in range(walks):
        obs, info = env.reset(seed=seed + w)
        reckoned = tuple(info["pose"])
        corrected = [reckoned] * len(sweep)
        for t in range(steps):
            obs, _, terminated, truncated, info = env.step(int(rng.choice(3, p=[0.6, 0.2, 0.2])))
            dx, dy, dtheta = (float(v) for v in obs["last_action"])
            odometry = (dx, dy, dtheta)
            reckoned = dead_reckon(reckoned, odometry)
            with torch.no_grad():
                embedding = trained.models.embed(obs["image"][None]).numpy()[0]
            truth = info["pose"]
            for i, relocaliser in enumerate(relocalisers):
                fixed, moved = relocaliser.correct(embedding, np.asarray(dead_reckon(corrected[i], odometry)))
                corrected[i], accepted[i] = (float(fixed[0]), float(fixed[1]), float(fixed[2])), accepted[i] + int(moved)
                for name, pose in (("dr", reckoned), ("rl", corrected[i])):
                    errors[i][f"{name}_m"][w, t] = math.hypot(pose[0] - truth[0], pose[1] - truth[1])
                    errors[i][f"{name}_deg"][w, t] = abs(math.degrees(math.remainder(pose[2] - truth[2], 2 * math.pi)))
    env.close()
    return [summarise(e, a / (walks * steps)) | {"settings": dataclasses.asdict(r.settings)}
            for e, a, r in zip(errors, accepted, relocalisers)]


def summarise(errors: dict[str, np.ndarray], accepted_share: float) -> dict:
    """(walks, steps) error arrays → their medians at the last step and over the last fifth of the steps."""
    tail = max(1, next(iter(errors.values())).shape[1] // 5)
    summary = {f"{k}_median_last": float(np.median(v[:, -1])) for k, v in errors.items()}
    summary |= {f"{k}_median_last_fifth": float(np.median(v[:, -tail:])) for k, v in errors.items()}
    summary["accepted_share"] = accepted_share
    return summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.relocalisation", description=__doc__.split("\n\n")[0])
    p.add_argument("--run", type=Path, required=True, help="a run directory with its embedding database")
    p.add_argument("--noise", default="robot", help="actuation noise model (default robot)")
    p.add_argument("--noise-multiplier", type=float, default=1.0)
    p.add_argument("--walks", type=int, default=10)
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--views", choices=["lattice", "dense"], default="lattice",
                   help="the database: the run's (its lattice views, embeddings.h5) or the denser views "
                        "(distnav.world.views), embedded by the run's encoder")
    p.add_argument("--heading-weight", type=float, nargs="+", default=None,
                   help="the relocaliser's heading_weight; each option left out keeps the database's default "
                        "(distnav_runtime.relocalise.settings_for: a dense database's headings are 22.5° apart, not 90°)")
    p.add_argument("--weight", type=float, nargs="+", default=None,
                   help="the relocaliser's weight: how far a match moves the position")
    p.add_argument("--k", type=int, nargs="+", default=None, help="the matches a correction averages")
    p.add_argument("--gate-metres", type=float, nargs="+", default=None,
                   help="how far from the believed position a view may be to count as a candidate")
    p.add_argument("--max-spread-metres", type=float, nargs="+", default=None,
                   help="the matches' largest position spread that still moves the pose")
    p.add_argument("--temperature", type=float, nargs="+", default=None,
                   help="the softmax temperature over the matches' similarities")
    p.add_argument("--out", type=Path, required=True, help="the JSON to write")
    args = p.parse_args(argv)
    from distnav.runs import this_machine
    from distnav_runtime.relocalise import RelocaliseSettings

    given = {name: values for name in ("heading_weight", "weight", "k", "temperature", "gate_metres", "max_spread_metres")
             if (values := getattr(args, name)) is not None}
    wanted = [dict(zip(given, combination)) for combination in itertools.product(*given.values())]
    start = time.perf_counter()
    summaries = sweep_errors(args.run, args.noise, args.noise_multiplier, args.walks, args.steps, args.seed,
                             views=args.views, sweep=wanted)
    sweep = [RelocaliseSettings(**summary.pop("settings")) for summary in summaries]
    record = {"run": str(args.run), "noise": args.noise, "noise_multiplier": args.noise_multiplier,
              "walks": args.walks, "steps": args.steps, "seed": args.seed, "views": args.views}
    if len(sweep) == 1:  # one setting: the record as it always was
        record |= {"relocalise": dataclasses.asdict(sweep[0]), "errors": summaries[0]}
    else:  # several, walked together: one entry each
        record["sweep"] = [{"relocalise": dataclasses.asdict(s), "errors": e} for s, e in zip(sweep, summaries)]
    record |= {"seconds": round(time.perf_counter() - start, 1), "machine": this_machine()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(args.out, lambda tmp: tmp.write_text(json.dumps(record, indent=1) + "\n"))
    for entry in record.get("sweep", [record]):
        e = entry["errors"]
        changed = {k: v for k, v in entry["relocalise"].items() if v != getattr(RelocaliseSettings(), k)}
        # (against the lattice's defaults: a dense database's own defaults show as changed)
        print(f"{changed or 'defaults'}: position {e['rl_m_median_last']:.3f} m (last fifth "
              f"{e['rl_m_median_last_fifth']:.3f}), heading {e['rl_deg_median_last']:.1f} deg; dead reckoning "
              f"{e['dr_m_median_last']:.3f} m, {e['dr_deg_median_last']:.1f} deg")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
