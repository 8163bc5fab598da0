"""Plans on generated paths the model never saw, executed on the virtual cell.

Usage::

    python benchmarks/unseen_paths.py [--model MODEL] [--fos-model margin] [--paths 20]
        [--seed 7] [--packages P11 ... P19] [--out unseen.json]

Draws ``--paths`` transport tasks with ``generated_tasks(n, seed)`` (another seed than the
training campaign's), plans each for one pickup of every evaluation package from its own
observation, executes every feasible plan once and counts the drops (the planner's
zero-drop rule on unseen paths).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

from fosplan.models.predictor import FOS_MODELS, FOSPredictor, PackageState
from fosplan.planning import joint_path, plan
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, table_one
from fosplan.testbed.campaign import generated_tasks


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=None)
    ap.add_argument("--fos-model", choices=FOS_MODELS, default=None)
    ap.add_argument("--paths", type=int, default=20)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--packages", nargs="+", default=[f"P{k}" for k in range(11, 20)])
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    robot = Robot()
    cell = VirtualCell(robot)
    predictor = FOSPredictor.load(args.model) if args.model else FOSPredictor.default()
    if args.fos_model:
        predictor = predictor.with_options(fos_model=args.fos_model)
    specs = table_one()
    tasks = generated_tasks(args.paths, args.seed, robot=robot)
    rows, pickups, trajs = [], [], []
    t0 = time.perf_counter()
    for k, task in enumerate(tasks):
        path = joint_path(robot, task).path
        for i, name in enumerate(args.packages):
            pick = cell.pickup(specs[name], np.random.default_rng([args.seed, k, i]))
            state = PackageState.from_observation(pick.observation)
            s0 = time.perf_counter()
            res = plan(robot, path, predictor.for_planning(state))
            rows.append({"task": task.name, "package": name, "ok": res.ok,
                         "duration_s": res.duration_s if res.ok else None,
                         "reason": res.reason, "planning_s": time.perf_counter() - s0})
            if res.ok:
                pickups.append(pick)
                trajs.append(res.trajectory)
    ex = cell.run_batch(pickups, trajs, args.seed) if pickups else []
    drops = int(sum(e.recording.dropped for e in ex))
    margins = [float(e.truth.margin) for e in ex]
    lat = np.array([r["planning_s"] for r in rows])
    summary = {"fos_model": predictor.fos_model, "paths": len(tasks),
               "plans": len(rows), "feasible": len(pickups), "executions": len(ex),
               "drops": drops, "smallest_true_margin": min(margins) if margins else None,
               "planning_median_s": float(np.median(lat)), "seconds": time.perf_counter() - t0}
    sys.stdout.write(json.dumps(summary) + "\n")
    if args.out:
        args.out.write_text(json.dumps({"summary": summary, "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
