"""What the jerk limit costs over Table V's paths, and whether it stays safe.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/jerk_limit.py [--repeats 3] [--seed 0] \
        [--config cell.toml] [--out jerk.json]

For every path tau1-tau6 and package P11-P19, ``--repeats`` pickups (Table V's seeded
pickups); each is planned ("optimized", the embedded model, its own observation),
followed under the cell's jerk limits with the FOS re-checked
(``plan(..., jerk_limited=True)``), and both trajectories are executed on the virtual
cell with that pickup. Prints, per path, the mean planned and jerk-limited durations,
the added time, the peak jerk over 1-ms windows against the limit before and after,
the largest TCP deviation from the planned path, the slow-downs the FOS re-check
needed, refusals and drops; writes the rows as JSON (``--out``).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

from fosplan.data.cell_config import read_cell_config
from fosplan.evaluation.table5 import EVALUATION_PACKAGES, execution_drops, package_pickups
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.planning import joint_path, list_tasks, plan
from fosplan.planning.jerk import windowed_peak_jerk
from fosplan.testbed import VirtualCell, table_one


def _tcp_deviation_m(robot, planned, limited) -> float:
    """Largest distance of the jerk-limited TCP from the planned TCP path, m."""
    dense = planned.sample(np.linspace(planned.t[0], planned.t[-1], 2000))[0]
    p_ref = robot.tcp_pose(dense)[0]
    p_out = robot.tcp_pose(limited.q)[0]
    d = np.linalg.norm(p_out[:, None, :] - p_ref[None, :, :], axis=-1).min(axis=1)
    return float(d.max())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--config", type=Path, default=None, help="cell.toml (default: shipped)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    cfg = read_cell_config(args.config)
    robot = cfg.build_robot()
    cell = VirtualCell(robot, gripper=cfg.gripper)
    predictor = FOSPredictor.default()
    specs = table_one()
    rows, t0 = [], time.perf_counter()
    for task in list_tasks():
        path = joint_path(robot, task).path
        row = {"task": task, "plans": 0, "refused": 0, "planned_s": [], "limited_s": [],
               "peak_in": [], "peak_out": [], "deviation_mm": [], "slowdowns": 0,
               "drops_planned": 0, "drops_limited": 0, "executions": 0}
        for name in EVALUATION_PACKAGES:
            picks = package_pickups(cell, specs[name], args.repeats, args.seed, name)
            for k, pick in enumerate(picks):
                f = predictor.for_planning(PackageState.from_observation(pick.observation,
                                                                         gripper=cfg.gripper))
                base = plan(robot, path, f)
                if not base.ok:
                    continue
                row["plans"] += 1
                res = plan(robot, path, f, jerk_limited=True)
                if not res.ok or res.jerk is None:
                    row["refused"] += 1
                    continue
                jl = res.jerk
                row["planned_s"].append(base.duration_s)
                row["limited_s"].append(res.duration_s)
                row["peak_in"].append(float(np.max(windowed_peak_jerk(base.trajectory)
                                                   / jl.jerk_limits)))
                row["peak_out"].append(float(np.max(jl.peak_jerk / jl.jerk_limits)))
                row["deviation_mm"].append(1e3 * _tcp_deviation_m(robot, base.trajectory,
                                                                   res.trajectory))
                row["slowdowns"] += int(jl.slowdown > 1.0)
                key = f"{task}:{name}:{k}"
                row["drops_planned"] += int(execution_drops(cell, [pick], [base.trajectory],
                                                            args.seed, key).sum())
                row["drops_limited"] += int(execution_drops(cell, [pick], [res.trajectory],
                                                            args.seed, key).sum())
                row["executions"] += 1
        rows.append(row)
        p, q = np.asarray(row["planned_s"]), np.asarray(row["limited_s"])
        print(f"{task}: {row['executions']} plans, planned {p.mean():.3f} s -> jerk-limited "
              f"{q.mean():.3f} s (+{(q - p).mean():.3f} s, +{100 * ((q - p) / p).mean():.1f} %); "
              f"peak jerk {np.max(row['peak_in']):.1f} -> {np.max(row['peak_out']):.3f} x "
              f"limit; TCP deviation max {np.max(row['deviation_mm']):.1f} mm; slowed "
              f"{row['slowdowns']}, refused {row['refused']}; drops {row['drops_planned']} "
              f"-> {row['drops_limited']}", flush=True)
    allp = np.concatenate([r["planned_s"] for r in rows])
    allq = np.concatenate([r["limited_s"] for r in rows])
    summary = {
        "cell": cfg.name, "repeats": args.repeats, "seed": args.seed,
        "executions": int(sum(r["executions"] for r in rows)),
        "refused": int(sum(r["refused"] for r in rows)),
        "mean_added_s": float((allq - allp).mean()),
        "mean_added_percent": float(100 * ((allq - allp) / allp).mean()),
        "max_peak_jerk_ratio_before": float(max(max(r["peak_in"]) for r in rows)),
        "max_peak_jerk_ratio_after": float(max(max(r["peak_out"]) for r in rows)),
        "max_tcp_deviation_mm": float(max(max(r["deviation_mm"]) for r in rows)),
        "drops_planned": int(sum(r["drops_planned"] for r in rows)),
        "drops_limited": int(sum(r["drops_limited"] for r in rows)),
        "slowdowns": int(sum(r["slowdowns"] for r in rows)),
        "seconds": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(summary, indent=1))
    if args.out is not None:
        args.out.write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
