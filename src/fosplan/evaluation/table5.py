"""The paper's headline (Table V): fast, conservative and FOS-optimized transport times.

For every path τ1-τ6 and package P11-P19:

* **fast**: the TOPP-RA time-optimal trajectory at the robot's limits;
* **conservative** (per path): the largest uniform scaling of every joint velocity and
  acceleration limit (of 1.0, 0.95, ... 0.1) at which none of P11-P19 drops in
  ``repeats`` executions each;
* **optimized** (per package and path): the FOS-constrained plan for that package's
  observation, executed ``repeats`` times;
* **oracle** (per package and path): the largest uniform scaling at which the testbed
  shows no drop in ``repeats`` executions, i.e. what a planner with perfect knowledge
  of the package could reach by scaling alone.

Each of the ``repeats`` executions of a package uses its own pickup (fresh packing,
cloud and mass estimate, seeded by package and repeat), the same pickups for every
strategy. As a cell would, the optimized trajectory is planned for every pickup from
that pickup's own observation and executed with it (``plan_per_pickup=True``, the
default); ``plan_per_pickup=False`` plans once per package and path, from the first
pickup's observation, and executes that one trajectory with every pickup. A row's
``optimized_s`` is the mean duration of its feasible plans, and its drops count the
executions of those plans.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from fosplan.core import PackageSpec, Trajectory
from fosplan.data.recording import PackageObservation
from fosplan.errors import ValidationError
from fosplan.evaluation.trials import seeded_drops, seeded_pickups
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.planning import joint_path, list_tasks, load_task, time_optimal, uniform
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, table_one
from fosplan.testbed.pickup import Pickup

__all__ = ["EVALUATION_PACKAGES", "PAPER_TABLE_V", "BackgroundPlanning", "table_five"]

logger = logging.getLogger(__name__)

EVALUATION_PACKAGES: Final = tuple(f"P{k}" for k in range(11, 20))
#: Sec. VI-D of the paper: optimized vs conservative improvement, mean ± s.d.
PAPER_TABLE_V: Final = {"improvement_percent_mean": 21.92, "improvement_percent_std": 6.75,
                        "optimized_drops": 0}
#: Uniform scalings searched for the conservative and oracle trajectories, fastest first.
FACTORS: Final = tuple(np.round(np.arange(1.0, 0.099, -0.05), 3).tolist())


def package_pickups(cell: VirtualCell, spec: PackageSpec, repeats: int, seed: int,
                    name: str) -> list[Pickup]:
    """The ``repeats`` pickups Table V plans and executes for package ``name``."""
    return seeded_pickups(cell, spec, repeats, seed, f"table5:{name}")


def execution_drops(cell: VirtualCell, pickups: list[Pickup], trajs: list[Trajectory],
                    seed: int, key: str) -> np.ndarray:
    """Drops (bool, shape (n,)) of executing ``trajs[i]`` with ``pickups[i]``."""
    return seeded_drops(cell, pickups, trajs, seed, f"run:{key}")


@dataclass(frozen=True)
class _Plan:
    """What Table V keeps of one plan (picklable, unlike the refinement internals)."""

    trajectory: Trajectory | None
    reason: str
    min_fos: float | None
    planning_time_s: float
    refined: bool


_WORKER: dict[str, Any] = {}


def stop_pool(pool: ProcessPoolExecutor, *, kill: bool = False) -> None:
    """Shut ``pool`` down: pending work is cancelled; with ``kill`` (the caller failed and
    wants no result) its running workers are terminated instead of awaited."""
    if kill:
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            proc.terminate()
    pool.shutdown(wait=True, cancel_futures=True)


#: Niceness added to two of the demo's side jobs (Model 1 on the real runs, the kernel
#: compilation): while the models train, the main process is the critical path and keeps
#: a core of its own. Table II keeps the normal priority: niced, it starved behind the
#: Table V workers while the report waited for it.
SIDE_JOB_NICENESS = 10


def lower_priority() -> None:
    """Worker initializer: lower this process's priority by :data:`SIDE_JOB_NICENESS`
    (a no-op where the OS has no ``nice``)."""
    try:
        os.nice(SIDE_JOB_NICENESS)
    except (AttributeError, OSError):  # not on this OS, or not permitted
        logger.debug("could not lower the priority of a side job")


def _worker_init(model_dir: str) -> None:
    # one BLAS thread per worker: the workers already use the cores
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    _WORKER["predictor"] = FOSPredictor.load(model_dir)
    _WORKER["robot"] = Robot()


def _plan_group(job: tuple[str, list[PackageObservation], str],
                predictor: FOSPredictor | None = None, robot: Robot | None = None
                ) -> list[_Plan]:
    """Plan ``task`` for each observation (in a worker, or here with ``predictor``)."""
    from fosplan.planning import plan

    task, observations, strategy = job
    predictor = predictor or _WORKER["predictor"]
    robot = robot or _WORKER["robot"]
    path = _task_path(robot, task)
    out = []
    for obs in observations:
        state = PackageState.from_observation(obs)
        t0 = time.perf_counter()
        res = plan(robot, path, predictor.for_planning(state), strategy=strategy)
        out.append(_Plan(res.trajectory, res.reason, res.min_fos if res.ok else None,
                         time.perf_counter() - t0, bool(res.refined_with)))
    return out


def _task_path(robot: Robot, task: str):
    jp = joint_path(robot, load_task(task))
    if jp.path is None:
        raise RuntimeError(f"{task}: {jp.reason}")
    return jp.path


class BackgroundPlanning:
    """Table V's optimized plans, computed in worker processes from the moment it starts.

    :func:`table_five` plans in its phase 2; the report starts the planning first with
    this class and computes its other tables meanwhile, then hands it to
    :func:`table_five` (``background=``), whose results are the same. Use it as a
    context manager (or call :meth:`close`): the worker processes and the temporary
    copy of the model end with it.

    Parameters
    ----------
    predictor, tasks, packages, repeats, seed, strategy, plan_per_pickup, prior
        As for :func:`table_five` (they must match the call it is handed to).
    workers : int
        Worker processes (>= 1).
    """

    def __init__(self, predictor: FOSPredictor, *, tasks: Sequence[str] | None = None,
                 packages: Sequence[str] = EVALUATION_PACKAGES, repeats: int = 10,
                 seed: int = 2, strategy: str = "optimized", plan_per_pickup: bool = True,
                 workers: int = 2, prior: str = "paper") -> None:
        if workers < 1:
            raise ValidationError(f"workers = {workers} must be >= 1")
        tasks = list(tasks or list_tasks())
        self.key = _planning_key(predictor, tasks, packages, repeats, seed, strategy,
                                 plan_per_pickup, prior)
        cell = VirtualCell(Robot(), prior=prior)
        specs = table_one()
        n_plans = repeats if plan_per_pickup else 1
        jobs = []
        for task in tasks:
            for p in packages:
                picks = package_pickups(cell, specs[p], repeats, seed, p)
                jobs.append((task, [picks[r].observation for r in range(n_plans)], strategy))
        self.n_jobs = len(jobs)
        self._tmp = tempfile.TemporaryDirectory(prefix="fosplan-table5-")
        model = Path(self._tmp.name) / "model"
        predictor.save(model)
        self._pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=_worker_init, initargs=(str(model),))
        self._futures = [self._pool.submit(_plan_group, job) for job in jobs]

    def results(self) -> Iterator[list[_Plan]]:
        """The plan groups in job order (path-major, then package), as they finish."""
        for fut in self._futures:
            yield fut.result()

    def close(self, *, kill: bool = False) -> None:
        """Stop the workers (pending plans are cancelled; with ``kill`` the running ones
        too) and remove the model copy."""
        stop_pool(self._pool, kill=kill)
        self._tmp.cleanup()

    def __enter__(self) -> BackgroundPlanning:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.close(kill=exc_type is not None)


def _planning_key(predictor: FOSPredictor, tasks: Sequence[str], packages: Sequence[str],
                  repeats: int, seed: int, strategy: str, plan_per_pickup: bool,
                  prior: str = "paper") -> tuple:
    return (tuple(tasks), tuple(packages), int(repeats), int(seed), strategy,
            bool(plan_per_pickup), float(predictor.active_threshold), predictor.conservative_z,
            predictor.fos_model, str(prior))


def table_five(
    predictor: FOSPredictor,
    *,
    tasks: Sequence[str] | None = None,
    packages: Sequence[str] = EVALUATION_PACKAGES,
    repeats: int = 10,
    seed: int = 2,
    strategy: str = "optimized",
    plan_per_pickup: bool = True,
    workers: int = 1,
    background: BackgroundPlanning | None = None,
    prior: str = "paper",
    progress: Callable[[str], None] = lambda msg: None,
) -> dict[str, Any]:
    """Measure Table V on the virtual cell (see the module docstring).

    Parameters
    ----------
    predictor : FOSPredictor
        Planning model (its threshold and decision rule are used as they are).
    tasks : sequence of str, optional
        Shipped task names (default: all, τ1-τ6).
    packages : sequence of str
        Table I package names (default P11-P19).
    repeats : int
        Pickups (and executions) per package and strategy.
    seed : int
        Seeds the pickups and every execution.
    strategy : str
        Planner strategy of the optimized trajectories.
    plan_per_pickup : bool
        Plan every pickup from its own observation (see the module docstring).
    workers : int
        Processes for the planning (1: in this process). The results do not depend
        on it beyond round-off (the workers run BLAS on one thread: the FOS may differ
        in its last digits); the planning latencies, measured inside each process, do.
    background : BackgroundPlanning, optional
        Plans already started for the same arguments (``workers`` is then unused).
    prior : str
        Cell prior of the virtual cell (:data:`fosplan.testbed.CELL_PRIORS`): "paper"
        (default) or "stress".
    progress : callable
        Called with a short message at each stage.

    Returns
    -------
    dict
        ``rows`` (one per path and package), ``tasks`` (fast and conservative per
        path), the improvement, the improvement ceilings (``fast``: every plan
        time-optimal, ``oracle``: every plan at the oracle's scaling; percent over
        the conservative scaling), the oracle gap, drops, infeasible plans and the
        planning latency over all plans (JSON-ready).
    """
    if repeats < 1:
        raise ValidationError(f"repeats = {repeats} must be >= 1")
    if workers < 1:
        raise ValidationError(f"workers = {workers} must be >= 1")
    robot = Robot()
    cell = VirtualCell(robot, prior=prior)
    specs = table_one()
    unknown = sorted(set(packages) - set(specs))
    if unknown:
        raise ValidationError(f"unknown package(s) {unknown}; Table I has {sorted(specs)}")
    tasks = list(tasks or list_tasks())
    picks = {p: package_pickups(cell, specs[p], repeats, seed, p) for p in packages}
    n_plans = repeats if plan_per_pickup else 1

    # Phase 1: per path, the fast trajectory and the conservative / oracle searches.
    searched: dict[str, dict[str, Any]] = {}
    for task in tasks:
        progress(f"{task}: fast timing and the conservative / oracle scaling search")
        path = _task_path(robot, task)
        fast = time_optimal(path, robot.limits).trajectory
        scaled: dict[float, Trajectory] = {}
        # Descend the factors; at each, execute the packages that still need it. A
        # package's oracle is the first (largest) factor where it never drops; the
        # path's conservative factor is the first where none of the packages drops.
        drops: dict[str, dict[float, int]] = {p: {} for p in packages}
        oracle: dict[str, float | None] = {p: None for p in packages}
        conservative = None
        for f in FACTORS:
            need = [p for p in packages if oracle[p] is None or conservative is None]
            if not need:
                break
            scaled[f] = uniform(path, robot.limits, f).trajectory
            pk = [x for p in need for x in picks[p]]
            d = execution_drops(cell, pk, [scaled[f]] * len(pk), seed, f"{task}:{f}").reshape(
                len(need), repeats)
            for p, row_d in zip(need, d, strict=True):
                drops[p][f] = int(row_d.sum())
                if oracle[p] is None and drops[p][f] == 0:
                    oracle[p] = f
            if conservative is None and all(drops[p].get(f, 0) == 0 for p in packages) \
                    and len(need) == len(packages):
                conservative = f
        searched[task] = {"fast": fast, "scaled": scaled, "drops": drops, "oracle": oracle,
                          "conservative": conservative}

    # Phase 2: the optimized plans, per path and package (optionally in processes).
    jobs = [(task, [picks[p][r].observation for r in range(n_plans)], strategy)
            for task in tasks for p in packages]
    progress(f"planning {len(jobs) * n_plans} optimized trajectories"
             + (f" in {workers} processes" if workers > 1 else ""))
    names = [f"{task} {p}" for task in tasks for p in packages]
    planned: list[list[_Plan]] = []

    def done(group: list[_Plan]) -> None:
        planned.append(group)
        n_ok = sum(r.trajectory is not None for r in group)
        progress(f"planned {names[len(planned) - 1]} ({len(planned)}/{len(jobs)}): "
                 f"{n_ok}/{len(group)} feasible, median "
                 f"{np.median([r.planning_time_s for r in group]):.2f} s")

    if background is not None:
        if background.key != _planning_key(predictor, tasks, packages, repeats, seed,
                                           strategy, plan_per_pickup, prior):
            raise ValidationError("background planning was started for other arguments "
                                  "than this table_five call")
        for group in background.results():
            done(group)
    elif workers == 1:
        for job in jobs:
            done(_plan_group(job, predictor, robot))
    else:
        with BackgroundPlanning(predictor, tasks=tasks, packages=packages, repeats=repeats,
                                seed=seed, strategy=strategy,
                                plan_per_pickup=plan_per_pickup, workers=workers,
                                prior=prior) as bg:
            for group in bg.results():
                done(group)

    # Phase 3: execute the plans with their pickups.
    rows: list[dict[str, Any]] = []
    latencies: list[float] = []
    unrefined: list[float] = []
    groups = iter(planned)
    for task in tasks:
        progress(f"{task}: executing the optimized trajectories")
        sr = searched[task]
        fast, scaled, conservative = sr["fast"], sr["scaled"], sr["conservative"]
        for p in packages:
            results = next(groups)
            latencies += [r.planning_time_s for r in results]
            unrefined += [r.planning_time_s for r in results if not r.refined]
            if plan_per_pickup:
                pairs = [(picks[p][r], res.trajectory) for r, res in enumerate(results)
                         if res.trajectory is not None]
            else:
                pairs = ([(pk, results[0].trajectory) for pk in picks[p]]
                         if results[0].trajectory is not None else [])
            ok = [res for res in results if res.trajectory is not None]
            bad = [res for res in results if res.trajectory is None]
            row: dict[str, Any] = {
                "task": task, "package": p, "fast_s": fast.duration,
                "conservative_s": scaled[conservative].duration if conservative else None,
                "status": ("ok" if not bad else "infeasible" if not ok else "partial"),
                "reason": bad[0].reason if bad else ok[0].reason,
                "plans": len(results), "infeasible_plans": len(bad),
                "refined_plans": sum(r.refined for r in results),
                "planning_time_s": float(np.median([r.planning_time_s for r in results])),
                "min_fos": min((r.min_fos for r in ok), default=None)}
            if pairs:
                d = execution_drops(cell, [a for a, _ in pairs], [b for _, b in pairs], seed,
                         f"{task}:{p}:opt")
                durations = [r.trajectory.duration for r in ok]
                row.update(optimized_s=float(np.mean(durations)),
                           optimized_min_s=float(np.min(durations)),
                           optimized_max_s=float(np.max(durations)),
                           optimized_drops=int(d.sum()), optimized_executions=len(pairs))
            else:
                row.update(optimized_s=None, optimized_min_s=None, optimized_max_s=None,
                           optimized_drops=None, optimized_executions=0)
            o = sr["oracle"][p]
            row["oracle_s"] = scaled[o].duration if o else None
            row["oracle_factor"] = o
            row["fast_drops"] = sr["drops"][p].get(1.0)
            rows.append(row)
    per_task = {task: {"fast_s": sr["fast"].duration,
                       "conservative_factor": sr["conservative"],
                       "conservative_s": (sr["scaled"][sr["conservative"]].duration
                                          if sr["conservative"] else None)}
                for task, sr in searched.items()}
    imp = [100.0 * (r["conservative_s"] - r["optimized_s"]) / r["conservative_s"]
           for r in rows if r["optimized_s"] is not None and r["conservative_s"]]
    gap = [100.0 * (r["optimized_s"] - r["oracle_s"]) / r["oracle_s"]
           for r in rows if r["optimized_s"] is not None and r["oracle_s"]]
    # what is reachable at all: no plan is faster than the time-optimal one, and the
    # oracle is the fastest safe uniform scaling
    ceiling = [100.0 * (r["conservative_s"] - r["fast_s"]) / r["conservative_s"]
               for r in rows if r["conservative_s"]]
    oracle_gain = [100.0 * (r["conservative_s"] - r["oracle_s"]) / r["conservative_s"]
                   for r in rows if r["conservative_s"] and r["oracle_s"]]
    lat = np.asarray(latencies)
    return {
        "strategy": strategy, "threshold": predictor.active_threshold,
        "fos_model": predictor.fos_model, "repeats": repeats,
        "seed": seed, "prior": prior, "rows": rows, "tasks": per_task,
        "improvement_percent": {"mean": float(np.mean(imp)) if imp else None,
                                "std": float(np.std(imp, ddof=1)) if len(imp) > 1 else None,
                                "n": len(imp)},
        "improvement_ceiling_percent": {
            "fast": float(np.mean(ceiling)) if ceiling else None,
            "oracle": float(np.mean(oracle_gain)) if oracle_gain else None},
        "oracle_gap_percent": {"mean": float(np.mean(gap)) if gap else None,
                               "max": float(np.max(gap)) if gap else None},
        "plan_per_pickup": plan_per_pickup,
        "optimized_drops": int(sum(r["optimized_drops"] or 0 for r in rows)),
        "optimized_executions": int(sum(r["optimized_executions"] for r in rows)),
        "infeasible": int(sum(r["infeasible_plans"] for r in rows)),
        "plans": int(sum(r["plans"] for r in rows)),
        "planning_latency_s": {"median": float(np.median(lat)),
                               "p95": float(np.quantile(lat, 0.95)), "n": int(lat.size),
                               "unrefined_median": (float(np.median(unrefined)) if unrefined
                                                    else None),
                               "unrefined_n": len(unrefined)},
        "paper": PAPER_TABLE_V,
    }
