"""Benchmark of the virtual testbed: batches of 2-s transports.

Run as a script to print a table, or call :func:`run` to get the rows. An experiment is
a pickup (point cloud, mass estimate) plus the execution of a 2-s joint trajectory,
recorded until 0.5 s after it ends (3,000 integrator steps at 1.2 kHz).
"""

from __future__ import annotations

import statistics

import numpy as np
from timing import row, time_call  # benchmarks/timing.py

from fosplan.core.moves import joint_quintic
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, table_one

BATCH = 200
DURATION_S = 2.0
Q_START_DEG = (0.0, 30.0, 0.0, -90.0, 0.0, 60.0, 0.0)
Q_GOAL_DEG = (60.0, 45.0, 0.0, -75.0, 0.0, 100.0, 90.0)


def _row(name: str, times: list[float], n: int) -> dict[str, object]:
    return row(name, times, experiments_per_s=n / statistics.median(times))


def run(repeats: int = 3) -> list[dict[str, object]]:
    """Time pickups and batched executions of 200 experiments.

    Parameters
    ----------
    repeats : int, default 3
        Timed repetitions of each benchmark (after one warm-up call).

    Returns
    -------
    list of dict
        Rows with ``benchmark``, ``median_s``, ``min_s`` (wall time of one batch, s),
        ``repeats`` and ``experiments_per_s``.
    """
    cell = VirtualCell(Robot())
    specs = list(table_one().values())
    q0 = np.deg2rad(Q_START_DEG)
    q1 = np.deg2rad(Q_GOAL_DEG)
    # 20 paths (goals shifted by up to 10 deg) run 10 times each, as the paper repeated
    # each trajectory 10 times (Table IV); and 200 distinct paths.
    shared = [joint_quintic(q0, q1 + np.deg2rad(0.5 * k), DURATION_S) for k in range(20)]
    distinct = [joint_quintic(q0, q1 + np.deg2rad(0.05 * k), DURATION_S) for k in range(BATCH)]
    rng = np.random.default_rng(0)

    def pickups() -> list:
        return [cell.pickup(specs[i % len(specs)], rng) for i in range(BATCH)]

    picks = pickups()

    def campaign_shared() -> None:
        cell.execute_batch(pickups(), [shared[i % 20] for i in range(BATCH)], rng)

    def campaign_distinct() -> None:
        cell.execute_batch(pickups(), distinct, rng)

    def execute_only() -> None:
        cell.execute_batch(picks, [shared[i % 20] for i in range(BATCH)], rng)

    def execute_derated() -> None:
        cell.execute_batch(picks, [shared[i % 20] for i in range(BATCH)], rng, derate=True)

    return [
        _row(f"testbed: 2-s transports, batch of {BATCH}", time_call(campaign_shared, repeats),
             BATCH),
        _row(f"testbed: 2-s transports, batch of {BATCH}, {BATCH} distinct paths",
             time_call(campaign_distinct, repeats), BATCH),
        _row(f"testbed: execute only (no pickup), batch of {BATCH}",
             time_call(execute_only, repeats), BATCH),
        _row(f"testbed: execute only, derated (vacuum bisection), batch of {BATCH}",
             time_call(execute_derated, repeats), BATCH),
        _row(f"testbed: {BATCH} pickups (cloud + mass)", time_call(pickups, repeats), BATCH),
    ]


def main() -> None:
    """Print the benchmark table."""
    rows = run()
    width = max(len(str(r["benchmark"])) for r in rows)
    print(f"{'benchmark':<{width}}  {'median_s':>10}  {'min_s':>10}  {'exp/s':>8}  repeats")
    for r in rows:
        print(f"{r['benchmark']:<{width}}  {r['median_s']:>10.4f}  {r['min_s']:>10.4f}  "
              f"{r['experiments_per_s']:>8.1f}  {r['repeats']}")


if __name__ == "__main__":
    main()
