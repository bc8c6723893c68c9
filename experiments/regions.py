"""Regions found from the geometry against the hand-drawn ones (issue #13), on every built-in task.

For Tasks 1, 2, 3 and the real environment: `distnav scene regions`' segmentation with its defaults,
and per hand-drawn region the IoU of cells with its best-matching found region, and which found
regions span two hand regions (under 90 % of their cells in one). Written to
``experiments/results/regions.json`` and a map per task (``regions_task<N>.png``); the report's
"Regions found from the geometry" section is generated from that JSON.

    python -m experiments.regions
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from distnav.io import atomic_write
from experiments.matrix import RESULTS

TASKS = ("1", "2", "3", "real")
OUT = RESULTS / "regions.json"


def measure(task: str, results: Path = RESULTS) -> dict:
    from distnav.world.segment import auto_regions, compare_regions
    from distnav.world.topdown import save_map
    from distnav.world.world import World

    world = World.load(task)
    found = auto_regions(world)
    compared = compare_regions(world.cell_region, found.labels, world.region_names, found.names)
    auto_world = World.load(dataclasses.replace(world.task, regions=found.regions))
    kinds = {}
    if world.task.scene.layout is not None:  # a procedural scene says what each of its spaces is
        from distnav.world.layout import parse_layout

        kinds = {sp.name: sp.kind for sp in parse_layout(world.task.scene.layout, task).spaces}
    for name, entry in compared["per_hand"].items():
        entry["kind"] = kinds.get(name)
    rooms = [v["iou"] for v in compared["per_hand"].values() if v["kind"] == "room"]
    figure = results / f"regions_task{task}.png"
    save_map(auto_world, figure, title=f"{world.task.name}: regions found from the geometry")
    return {
        "threshold_m": found.threshold,
        "found": {n: {"kind": k, "cells": int((found.labels == i).sum())}
                  for i, (n, k) in enumerate(zip(found.names, found.kinds))},
        "route": auto_world.route_regions,
        **compared,
        "mean_iou": float(np.mean([v["iou"] for v in compared["per_hand"].values()])),
        "mean_iou_rooms": float(np.mean(rooms)) if rooms else None,
        "figure": figure.name,
    }


def main(argv: list[str] | None = None) -> int:
    tasks = (argv if argv else None) or list(TASKS)
    data = json.loads(OUT.read_text()) if OUT.is_file() else {}
    for task in tasks:
        data[task] = measure(task)
        print(f"task {task}: {len(data[task]['found'])} regions, mean IoU {data[task]['mean_iou']:.3f}, "
              f"spanning two hand regions: {', '.join(data[task]['straddling']) or 'none'}", flush=True)
    text = json.dumps(data, indent=1) + "\n"
    atomic_write(OUT, lambda tmp: tmp.write_text(text))
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
