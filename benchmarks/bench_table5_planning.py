"""Planning latency over Table V's plans: every pickup of P11-P19 on tau1-tau6.

The issue's measure of the planner's tail: the 540 plans of Table V (10 pickups of each
of P11-P19 per path, seed 1 as in the demo's report, the embedded model, strategy
"optimized"), planned one after the other in this process after one warm-up plan per
path (the cell's case: the paths' time-optimal timings are cached while the path
objects live, numba's kernels are loaded). Reported: median, 95th percentile and
largest latency, the mean transport time of the plans and how they were refined.
"""

from __future__ import annotations

import time

import numpy as np

#: run.py writes these rows as their own section of results.md.
SECTION_TITLE = "Planning latency over Table V's 540 plans"
SECTION_TEXT = """
`benchmarks/bench_table5_planning.py`: the 540 plans of Table V (τ1-τ6 × P11-P19 × 10
pickups, seed 1, embedded model, strategy "optimized"), one process, one warm-up plan
per path first. The median column is the median latency; `p95_s` and `max_s` the 95th
percentile and the largest; `mean_duration_s` the mean transport time of the plans.
"""

REPEATS_PER_PACKAGE = 10


def run(repeats: int = 5) -> list[dict[str, object]]:
    """One row: the latencies of the 540 plans (``repeats`` is not used: one pass)."""
    from timing import row  # benchmarks/timing.py

    from fosplan.evaluation.table5 import EVALUATION_PACKAGES, package_pickups
    from fosplan.models.predictor import FOSPredictor, PackageState
    from fosplan.planning import joint_path, list_tasks, plan
    from fosplan.robot import Robot
    from fosplan.testbed import VirtualCell, table_one

    predictor = FOSPredictor.default()
    robot = Robot()
    cell = VirtualCell(robot)
    specs = table_one()
    latencies, durations, refined = [], [], {}
    for task in list_tasks():
        path = joint_path(robot, task).path
        states = [PackageState.from_observation(pk.observation)
                  for p in EVALUATION_PACKAGES
                  for pk in package_pickups(cell, specs[p], REPEATS_PER_PACKAGE, 1, p)]
        plan(robot, path, predictor.for_planning(states[-1]))  # warm-up
        for state in states:
            t0 = time.perf_counter()
            res = plan(robot, path, predictor.for_planning(state))
            latencies.append(time.perf_counter() - t0)
            if res.trajectory is not None:
                durations.append(res.trajectory.duration)
            key = res.refined_with or "none"
            refined[key] = refined.get(key, 0) + 1
    lat = np.asarray(latencies)
    return [row(f"Table V planning: {lat.size} plans (tau1-tau6 x P11-P19 x "
                f"{REPEATS_PER_PACKAGE} pickups, seed 1, embedded model)", latencies,
                p95_s=float(np.quantile(lat, 0.95)), max_s=float(lat.max()),
                mean_duration_s=float(np.mean(durations)),
                infeasible=int(lat.size - len(durations)),
                refined=" / ".join(f"{k} {v}" for k, v in sorted(refined.items())))]
