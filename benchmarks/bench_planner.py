"""Benchmark of the FOS-constrained planner: planning time per task and strategy.

The FOS function is the analytic :class:`~fosplan.planning.AccelerationFOS` with
``a_safe = 2.5 m/s^2`` (FOS >= 1.06 <=> |a_TCP| <= 2.5 m/s^2), which binds on every
shipped task (the time-optimal trajectories peak at 4.6-6.0 m/s^2). Each call of it
costs 1-3 ms (the TCP motion of 250-450 samples); the real model chain costs about
3 ms, so the "optimized" strategy is also timed with every FOS call padded to 3 ms
(:class:`PaddedFOS`). Every plan is given the prebuilt joint path, so the times are
those of :func:`~fosplan.planning.plan` proper (``joint_path`` is in
``bench_planning.py``).

Run as a script to print a table, or call :func:`run` to get the rows.
"""

from __future__ import annotations

import time

import numpy as np
from timing import row, time_call  # benchmarks/timing.py

from fosplan.planning import AccelerationFOS, joint_path, list_tasks, plan
from fosplan.robot import Robot

#: Safe TCP acceleration of the analytic FOS, m/s^2.
A_SAFE = 2.5
#: Cost of one call of the real FOS model chain, s (the target's assumption).
REAL_FOS_COST_S = 0.003
#: Strategies timed on every task, with their plan() keywords.
STRATEGIES = {
    "fast": {"strategy": "fast"},
    "uniform 0.5": {"strategy": "uniform", "scale": 0.5},
    "retime": {"strategy": "retime"},
    "optimized": {"strategy": "optimized"},
    "sqp": {"strategy": "sqp"},
}


class PaddedFOS:
    """An FOS function whose every call takes at least ``cost_s`` seconds (wall time).

    Wraps ``fos`` (same values, same ``at_rest`` and ``history_s``) and sleeps for the
    rest of ``cost_s`` after it returns: an estimate of the planning time with a slower
    model, assuming the planner's own work does not change.
    """

    def __init__(self, fos: AccelerationFOS, cost_s: float) -> None:
        self.fos, self.cost_s = fos, cost_s
        self.history_s = fos.history_s
        self.calls = 0

    def __call__(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                 qdd: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        out = self.fos(t, q, qd, qdd)
        self.calls += 1
        rest = self.cost_s - (time.perf_counter() - t0)
        if rest > 0:
            time.sleep(rest)
        return out

    def at_rest(self, q: np.ndarray) -> np.ndarray:
        return self.fos.at_rest(q)


def run(repeats: int = 5, *, sqp_repeats: int = 1) -> list[dict[str, object]]:
    """Time :func:`plan` on every shipped task with every strategy.

    Parameters
    ----------
    repeats : int, default 5
        Timed repetitions of each benchmark (after one warm-up call).
    sqp_repeats : int, default 1
        Repetitions of the (slow: seconds) SQP rows.

    Returns
    -------
    list of dict
        One row per task and strategy: ``benchmark``, ``median_s`` and ``min_s`` (wall
        time of one plan, s), ``repeats``, and notes: ``duration_s`` (s), ``min_fos``,
        ``iterations`` (TOPP-RA or QP solves), ``status``. Then per task the
        "optimized" strategy with the FOS padded to 3 ms per call (``fos_calls``), and
        one row for a plan whose time-optimal trajectory is already safe; and the
        "optimized" strategy with the embedded predictor per task and package
        (:func:`_trained_model_rows`).
    """
    robot = Robot()
    fos = AccelerationFOS.with_safe_limit(robot, A_SAFE)
    rows: list[dict[str, object]] = []
    for name in list_tasks():
        result = joint_path(robot, name)
        if not result.success:
            raise RuntimeError(f"shipped task {name} has no joint path: {result.reason}")
        path = result.path
        for label, kw in STRATEGIES.items():
            res = plan(robot, path, fos, **kw)
            n = sqp_repeats if label == "sqp" else repeats
            rows.append(row(f"planner: {label} {name} (analytic FOS, a_safe {A_SAFE:g} m/s^2)",
                            time_call(lambda k=kw, p=path: plan(robot, p, fos, **k), n),
                            duration_s=res.duration_s, min_fos=res.min_fos,
                            iterations=res.iterations, status=res.status.value))
        padded = PaddedFOS(fos, REAL_FOS_COST_S)
        res = plan(robot, path, padded)
        calls = padded.calls
        rows.append(row(f"planner: optimized {name} (FOS padded to "
                        f"{REAL_FOS_COST_S * 1000:g} ms per call)",
                        time_call(lambda p=path, m=padded: plan(robot, p, m), repeats),
                        duration_s=res.duration_s, fos_calls=calls))
    rows += _trained_model_rows(robot, max(1, repeats // 2))
    safe = AccelerationFOS.with_safe_limit(robot, 20.0)
    path = joint_path(robot, "tau1").path
    for label, model in (("analytic", safe), ("padded", PaddedFOS(safe, REAL_FOS_COST_S))):
        res = plan(robot, path, model)
        rows.append(row(f"planner: optimized tau1, time-optimal already safe ({label} FOS)",
                        time_call(lambda m=model: plan(robot, path, m), repeats),
                        duration_s=res.duration_s, iterations=res.iterations))
    return rows


#: Packages planned with the embedded model: light and short, middle, heavy and long.
TRAINED_PACKAGES = ("P11", "P15", "P19")


def _trained_model_rows(robot: Robot, repeats: int) -> list[dict[str, object]]:
    """``optimized`` with the embedded predictor (GPR mean), per task and package.

    The package is the first Table V pickup (seed 2) of each of ``TRAINED_PACKAGES``;
    the last row is the median over all of these plans.
    """
    from fosplan.evaluation.table5 import package_pickups
    from fosplan.models.predictor import FOSPredictor, PackageState
    from fosplan.testbed import VirtualCell, table_one

    predictor = FOSPredictor.default()
    cell = VirtualCell(robot)
    states = {p: PackageState.from_observation(
        package_pickups(cell, table_one()[p], 1, 2, p)[0].observation) for p in TRAINED_PACKAGES}
    rows, medians = [], []
    for name in list_tasks():
        path = joint_path(robot, name).path
        for p, state in states.items():
            fos = predictor.for_planning(state)
            res = plan(robot, path, fos)
            times = time_call(lambda f=fos, q=path: plan(robot, q, f), repeats)
            medians.append(float(np.median(times)))
            rows.append(row(f"planner: optimized {name} {p} (embedded model, GPR mean)", times,
                            duration_s=res.duration_s, min_fos=res.min_fos,
                            refined_with=res.refined_with or "-", status=res.status.value))
    rows.append(row(f"planner: optimized, embedded model, median over {len(medians)} plans "
                    f"(tau1-tau6 x {', '.join(TRAINED_PACKAGES)})", medians,
                    p95_s=float(np.quantile(medians, 0.95))))
    # Table V's 54 (package, path) plans, first pickups, each timed once.
    from fosplan.evaluation.table5 import EVALUATION_PACKAGES

    once, unrefined = [], []
    for name in list_tasks():
        path = joint_path(robot, name).path
        for p in EVALUATION_PACKAGES:
            state = PackageState.from_observation(
                package_pickups(cell, table_one()[p], 1, 2, p)[0].observation)
            t0 = time.perf_counter()
            res = plan(robot, path, predictor.for_planning(state))
            once.append(time.perf_counter() - t0)
            if not res.refined_with:
                unrefined.append(once[-1])
    rows.append(row(f"planner: optimized, embedded model, {len(once)} plans (tau1-tau6 x "
                    "P11-P19, first pickups, once each)", once,
                    p95_s=float(np.quantile(once, 0.95)), unrefined=len(unrefined),
                    unrefined_median_s=float(np.median(unrefined)) if unrefined else None))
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
