"""Benchmark of the virtual testbed: batches of 2-s transports, the training campaign.

Run as a script to print a table, or call :func:`run` to get the rows. An experiment is
a pickup (point cloud, mass estimate) plus the execution of a 2-s joint trajectory,
recorded until 0.5 s after it ends (3,000 integrator steps at 1.2 kHz). The campaign
rows time the training campaign (680 experiments of 0.6-3 s transports, pickups, point
clouds, the dataset's Parquet files): in this warm process (``run_campaign`` in as many
threads as the command runs, its pickups drawn again, and ``write_dataset``), and end to
end as ``fosplan simulate`` in a fresh process (imports, kernel loading and the campaign
moves' inverse kinematics included), with that process's stages as its ``--json``
summary times them. The execution rows run one batch in this thread, or one batch per
thread on two threads with a cell each (as the campaign runs its chunks). The start-up
floor rows time, in fresh processes, what ``fosplan simulate`` pays before its first
experiment whatever the experiments cost: the interpreter, the imports of the libraries
it cannot run without, and numba's start-up at its first cached kernel; at 1000
experiments/s the training campaign has 0.68 s for everything.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from timing import row, time_call  # benchmarks/timing.py

from fosplan.core.moves import joint_quintic
from fosplan.data import write_dataset
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, campaign, table_one
from fosplan.testbed.campaign import run_campaign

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

    # two threads, one cell (robot) each, as `fosplan simulate` runs its chunks
    cells = [cell, VirtualCell(Robot())]

    def execute_two_threads() -> None:
        with ThreadPoolExecutor(max_workers=2) as pool:
            list(pool.map(lambda c: c.execute_batch(
                picks, [shared[i % 20] for i in range(BATCH)], np.random.default_rng(1)),
                cells))

    def execute_derated() -> None:
        cell.execute_batch(picks, [shared[i % 20] for i in range(BATCH)], rng, derate=True)

    return [
        _row(f"testbed: 2-s transports, batch of {BATCH}", time_call(campaign_shared, repeats),
             BATCH),
        _row(f"testbed: 2-s transports, batch of {BATCH}, {BATCH} distinct paths",
             time_call(campaign_distinct, repeats), BATCH),
        _row(f"testbed: execute only (no pickup), batch of {BATCH}",
             time_call(execute_only, repeats), BATCH),
        _row(f"testbed: execute only, 2 threads x batch of {BATCH}",
             time_call(execute_two_threads, repeats), 2 * BATCH),
        _row(f"testbed: execute only, derated (vacuum bisection), batch of {BATCH}",
             time_call(execute_derated, repeats), BATCH),
        _row(f"testbed: {BATCH} pickups (cloud + mass)", time_call(pickups, repeats), BATCH),
        *_campaign_rows(repeats),
        *_floor_rows(repeats),
    ]


#: A fresh process that does only what ``fosplan simulate`` cannot do without: start the
#: interpreter, import the arrays, the Parquet writer, the robot's kinematics, the
#: kernel compiler and fosplan's testbed, and load one cached compiled kernel (numba
#: builds its CPU target at the first one). Prints the stages as JSON, then ends as
#: ``fosplan``'s console script does (:func:`fosplan.cli.root.main`): its live objects
#: frozen out of the collector's reach, so that the interpreter's last collections do not
#: walk numba's CPU target (0.35 s on 2026-12-18 without the freeze).
_FLOOR_SCRIPT = """
import gc, json, time
t0 = time.perf_counter()
import numpy, pyarrow.parquet, pinocchio
t1 = time.perf_counter()
import numba
t2 = time.perf_counter()
from fosplan.testbed.swing_kernel import hot_samples
t3 = time.perf_counter()
z = numpy.zeros((1, 2, 3))
hot_samples(z, z, z, z, numpy.zeros((3, 1)))
t4 = time.perf_counter()
print(json.dumps([t1 - t0, t2 - t1, t3 - t2, t4 - t3]))
gc.freeze()
"""


def _floor_rows(repeats: int) -> list[dict[str, object]]:
    """The start-up that bounds ``fosplan simulate`` whatever its experiments cost.

    At 1000 experiments/s the training campaign's 680 experiments have 0.68 s end to
    end; these rows time, in fresh processes, the part of it that no experiment
    causes: the interpreter and the imports of numpy, pyarrow.parquet and pinocchio,
    numba's import, fosplan's testbed package, and the first cached kernel (the
    interpreter stage is the wall time of the whole process less the stages it timed
    itself: start-up and exit).
    """
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run([sys.executable, "-c", _FLOOR_SCRIPT], check=True, capture_output=True,
                   env=env)  # warm-up: the kernel's cache file exists afterwards
    walls, stages = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", _FLOOR_SCRIPT], check=True,
                              capture_output=True, text=True, env=env)
        walls.append(time.perf_counter() - t)
        stages.append(json.loads(done.stdout.strip().splitlines()[-1]))
    name = "testbed: start-up floor of fosplan simulate, fresh process"
    rest = [w - sum(s) for w, s in zip(walls, stages, strict=True)]
    return [row(f"{name} (budget of 680 experiments at 1000/s: 0.68 s)", walls),
            row(f"{name}, stage: interpreter start and exit", rest),
            row(f"{name}, stage: import numpy, pyarrow.parquet, pinocchio",
                [s[0] for s in stages]),
            row(f"{name}, stage: import numba", [s[1] for s in stages]),
            row(f"{name}, stage: import fosplan.testbed", [s[2] for s in stages]),
            row(f"{name}, stage: first cached kernel (numba's CPU target)",
                [s[3] for s in stages])]


def _campaign_rows(repeats: int) -> list[dict[str, object]]:
    """The training campaign in this process and as ``fosplan simulate`` in a fresh one."""
    # as many threads as `fosplan simulate` runs by default (the CPU count)
    workers = os.cpu_count() or 1
    n = len(run_campaign("training", 0, workers=workers))  # warm-up: kernels, moves, caches
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "ds"

        def warm() -> None:
            # the pickups drawn by the last run would serve this one (same seed): draw
            # them again, as a campaign in a new process does
            campaign._PICKUPS.clear()
            recs = run_campaign("training", 0, workers=workers)
            shutil.rmtree(out, ignore_errors=True)
            write_dataset(out, recs)

        def cli() -> dict[str, float]:
            shutil.rmtree(out, ignore_errors=True)
            done = subprocess.run([sys.executable, "-m", "fosplan.cli", "simulate",
                                   "--campaign", "training", "--out", str(out), "--json"],
                                  check=True, capture_output=True, text=True,
                                  env={**os.environ, "OMP_NUM_THREADS": "1"})
            return json.loads(done.stdout.strip().splitlines()[-1])

        warm_times = time_call(warm, repeats)
        cli_times, stages = [], []
        for _ in range(repeats):
            t = time.perf_counter()
            summary = cli()
            cli_times.append(time.perf_counter() - t)
            stages.append((cli_times[-1] - summary["seconds"], summary["campaign_s"],
                           summary["write_s"]))
    name = f"fosplan simulate --campaign training ({n} experiments)"
    # the fresh process's stages, as the command's --json summary times them (the start:
    # the interpreter, the imports and the cell file, before the campaign's clock starts)
    parts = [row(f"testbed: {name}, {what}", [s[k] for s in stages])
             for k, what in enumerate(("stage: interpreter start and imports",
                                       "stage: campaign (moves' IK, kernel loading, "
                                       "pickups, executions)",
                                       "stage: dataset files"))]
    return [_row(f"testbed: training campaign ({n} experiments) + dataset, warm process, "
                 f"{workers} thread(s)", warm_times, n),
            _row(f"testbed: {name}, fresh process, OMP_NUM_THREADS=1", cli_times, n),
            *parts]


def main() -> None:
    """Print the benchmark table."""
    rows = run()
    width = max(len(str(r["benchmark"])) for r in rows)
    print(f"{'benchmark':<{width}}  {'median_s':>10}  {'min_s':>10}  {'exp/s':>8}  repeats")
    for r in rows:
        print(f"{r['benchmark']:<{width}}  {r['median_s']:>10.4f}  {r['min_s']:>10.4f}  "
              f"{r.get('experiments_per_s', float('nan')):>8.1f}  {r['repeats']}")


if __name__ == "__main__":
    main()
