"""Benchmark of fosplan.planning: joint path (IK walk + spline) and TOPP-RA per shipped task.

Run as a script to print a table, or call :func:`run` to get the rows.
"""

from __future__ import annotations

from timing import row, time_call  # benchmarks/timing.py

from fosplan.planning import joint_path, list_tasks, load_task, time_optimal
from fosplan.robot import Robot


def run(repeats: int = 5) -> list[dict[str, object]]:
    """Time :func:`joint_path` and :func:`time_optimal` on every shipped task.

    Parameters
    ----------
    repeats : int, default 5
        Timed repetitions of each benchmark (after one warm-up call).

    Returns
    -------
    list of dict
        Two rows per task: ``benchmark`` (name), ``median_s`` and ``min_s`` (wall time of
        one call, s), ``repeats``, and notes: the number of spline knots for the joint
        path; the trajectory duration (s) and the dense-check time scale for TOPP-RA.
    """
    robot = Robot()
    rows: list[dict[str, object]] = []
    for name in list_tasks():
        task = load_task(name)
        result = joint_path(robot, task)
        if not result.success:
            raise RuntimeError(f"shipped task {name} has no joint path: {result.reason}")
        path = result.path
        rows.append(row(f"planning: joint_path {name} (IK walk + spline)",
                        time_call(lambda t=task: joint_path(robot, t), repeats),
                        knots=len(path.s)))
        timed = time_optimal(path, robot.limits)
        rows.append(row(f"planning: time_optimal {name} (TOPP-RA, 501 grid points, 1 kHz check)",
                        time_call(lambda p=path: time_optimal(p, robot.limits), repeats),
                        duration_s=timed.duration_s, repair_scale=timed.repair_scale))
    return rows


def main() -> None:
    """Print the benchmark table."""
    rows = run()
    width = max(len(str(r["benchmark"])) for r in rows)
    print(f"{'benchmark':<{width}}  {'median_s':>10}  {'min_s':>10}  repeats  notes")
    for r in rows:
        notes = ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}"
                          for k, v in r.items()
                          if k not in ("benchmark", "median_s", "min_s", "repeats"))
        print(f"{r['benchmark']:<{width}}  {r['median_s']:>10.4f}  {r['min_s']:>10.4f}  "
              f"{r['repeats']:>7}  {notes}")


if __name__ == "__main__":
    main()
