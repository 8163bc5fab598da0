"""FOS predictor evaluations that execute trajectories on the virtual cell.

* :func:`table_four`: the paper's Table IV. For packages P7, P8, P19 and three paths,
  one trajectory per FOS band (predicted FOS < 1, between 1 and the threshold, at or
  above it), each executed ``repeats`` times: success counts per cell.
* :func:`conservative_study` (beyond the paper): on packages outside the training
  range, the fastest trajectory that the GPR *mean* calls safe, and the fastest that
  its *lower confidence bound* calls safe, each executed ``repeats`` times.

Trajectories of a path are its TOPP-RA time-optimal timing with every joint velocity
and acceleration limit scaled by one factor (:func:`fosplan.planning.uniform`); the
predicted FOS of each factor uses a nominal pickup of the package (seeded), and every
repeat picks the package up afresh (new packing, new cloud, new mass estimate).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from fosplan.core import PackageSpec, Trajectory
from fosplan.errors import ValidationError
from fosplan.models.fos import LOWER_BOUND_Z
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.planning import joint_path, load_task, uniform
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, table_one
from fosplan.testbed.catalogue import table_spec

__all__ = [
    "PAPER_TABLE_IV",
    "PAPER_TABLE_VI",
    "FactorPrediction",
    "conservative_study",
    "predict_factors",
    "table_four",
    "table_six",
]

logger = logging.getLogger(__name__)

#: Table IV of the paper: successes out of 10 per package and FOS band, pooled over its
#: paths, for comparison only ("<1", "1-thr", ">=thr").
PAPER_TABLE_IV: Final = {
    "note": "the paper reports, for P7, P8 and P19, failures below FOS 1 and successes "
            "above the threshold; see Sec. VI-C",
}
#: Uniform limit scalings tried, slowest first.
FACTORS: Final = tuple(np.round(np.linspace(0.1, 1.0, 46), 3).tolist())
BANDS: Final = ("below_1", "between", "above_threshold")


@dataclass(frozen=True, eq=False)
class FactorPrediction:
    """Predicted minimum FOS (mean and lower bound) of a path at each limit scaling."""

    task: str
    factors: np.ndarray
    durations_s: np.ndarray
    min_mean: np.ndarray
    min_lower: np.ndarray
    trajectories: tuple[Trajectory, ...]


def predict_factors(predictor: FOSPredictor, state: PackageState, task: str, robot: Robot,
                    factors: Sequence[float] = FACTORS, z: float | None = LOWER_BOUND_Z
                    ) -> FactorPrediction:
    """Time ``task`` at every factor and predict its minimum FOS (mean and mean − z·std).

    With ``z=None`` only the mean is predicted (a third of the cost) and the lower
    bound is NaN.
    """
    jp = joint_path(robot, load_task(task))
    if jp.path is None:
        raise ValidationError(f"task {task!r} has no joint path: {jp.reason}")
    trajs, durs, mean, lower = [], [], [], []
    for f in factors:
        res = uniform(jp.path, robot.limits, float(f))
        if res.trajectory is None:
            raise ValidationError(f"task {task!r} at factor {f}: {res.reason}")
        traj = res.trajectory
        p = predictor.predict(state, traj, return_std=z is not None)
        trajs.append(traj)
        durs.append(traj.duration)
        mean.append(float(p.mean.min()))
        lower.append(float((p.mean - z * p.std).min()) if z is not None else np.nan)
    return FactorPrediction(task, np.asarray(factors, dtype=np.float64), np.asarray(durs),
                            np.asarray(mean), np.asarray(lower), tuple(trajs))


def _execute(cell: VirtualCell, spec: PackageSpec, traj: Trajectory, repeats: int,
             seed: int, key: str) -> list[dict[str, Any]]:
    root = np.random.SeedSequence([seed, *key.encode()])
    rngs = [np.random.default_rng(s) for s in root.spawn(2 * repeats)]
    pickups = [cell.pickup(spec, rngs[2 * i]) for i in range(repeats)]
    runs = cell.run_batch(pickups, [traj] * repeats, [rngs[2 * i + 1] for i in range(repeats)])
    return [{"dropped": e.recording.dropped, "drop_time_s": e.recording.drop_time_s}
            for e in runs]


def _nominal_state(cell: VirtualCell, spec: PackageSpec, seed: int) -> PackageState:
    pick = cell.pickup(spec, np.random.default_rng([seed, 7]))
    return PackageState.from_observation(pick.observation)


def table_four(
    predictor: FOSPredictor,
    *,
    packages: Sequence[str] = ("P7", "P8", "P19"),
    tasks: Sequence[str] = ("tau1", "tau3", "tau5"),
    repeats: int = 10,
    seed: int = 0,
    progress: Callable[[int, int], None] = lambda done, total: None,
) -> dict[str, Any]:
    """Table IV: successes of trajectories chosen in each predicted-FOS band.

    For each package and path, the factor whose predicted minimum FOS (GPR mean, the
    paper's rule) lies in each band and is nearest the band's middle (< 1: the fastest
    factor below 1; between: the factor nearest (1 + threshold) / 2; above: the fastest
    factor at or above the threshold) is executed ``repeats`` times. A band no factor
    reaches (e.g. a path too gentle to fall below 1 even at the robot's limits) is
    reported as ``None``.
    """
    robot = Robot()
    cell = VirtualCell(robot)
    specs = table_one()
    thr = predictor.active_threshold
    cells: list[dict[str, Any]] = []
    total = len(packages) * len(tasks)
    for k, (name, task) in enumerate((p, t) for p in packages for t in tasks):
        spec = specs[name]
        state = _nominal_state(cell, spec, seed)
        fp = predict_factors(predictor, state, task, robot, z=None)  # bands use the mean
        chosen = {
            "below_1": np.flatnonzero(fp.min_mean < 1.0),
            "between": np.flatnonzero((fp.min_mean >= 1.0) & (fp.min_mean < thr)),
            "above_threshold": np.flatnonzero(fp.min_mean >= thr),
        }
        row: dict[str, Any] = {"package": name, "task": task}
        for band, idx in chosen.items():
            if idx.size == 0:
                row[band] = None
                continue
            if band == "between":
                i = int(idx[np.argmin(np.abs(fp.min_mean[idx] - (1 + thr) / 2))])
            else:
                i = int(idx.max())  # the fastest factor in the band
            runs = _execute(cell, spec, fp.trajectories[i], repeats, seed, f"{name}:{task}:{band}")
            row[band] = {"factor": float(fp.factors[i]), "duration_s": float(fp.durations_s[i]),
                         "predicted_min_fos": float(fp.min_mean[i]),
                         "successes": sum(not r["dropped"] for r in runs), "repeats": repeats}
        cells.append(row)
        progress(k + 1, total)
    summary = {}
    for band in BANDS:
        got = [c[band] for c in cells if c[band] is not None]
        summary[band] = {"trajectories": len(got),
                         "successes": sum(g["successes"] for g in got),
                         "executions": sum(g["repeats"] for g in got)}
    return {"threshold": thr, "cells": cells, "summary": summary, "repeats": repeats,
            "seed": seed}


def out_of_range_packages() -> dict[str, PackageSpec]:
    """Packages outside the training range of Table I: 2.2 kg, and l_j = 12 cm."""
    from fosplan.core import GripperSpec

    g = GripperSpec.paper_cell()
    return {"2.2kg-10.25cm": table_spec("X1", 2.2, 0.1025, g),
            "1.4kg-12cm": table_spec("X2", 1.4, 0.12, g),
            "2.2kg-12cm": table_spec("X3", 2.2, 0.12, g)}


def conservative_study(
    predictor: FOSPredictor,
    *,
    packages: dict[str, PackageSpec] | None = None,
    tasks: Sequence[str] = ("tau1", "tau3", "tau5"),
    repeats: int = 10,
    z: float = LOWER_BOUND_Z,
    seed: int = 0,
    progress: Callable[[int, int], None] = lambda done, total: None,
) -> dict[str, Any]:
    """Mean versus lower confidence bound on packages outside the training range.

    For every package and path, the fastest factor whose predicted minimum FOS is at or
    above the threshold by the GPR mean, and the fastest by mean − z·std, are each
    executed ``repeats`` times.
    """
    robot = Robot()
    cell = VirtualCell(robot)
    packages = packages or out_of_range_packages()
    thr = predictor.active_threshold
    rows = []
    total = len(packages) * len(tasks)
    k = 0
    for name, spec in packages.items():
        state = _nominal_state(cell, spec, seed)
        for task in tasks:
            fp = predict_factors(predictor, state, task, robot, z=z)
            row: dict[str, Any] = {"package": name, "task": task}
            for rule, values in (("mean", fp.min_mean), ("lower_bound", fp.min_lower)):
                ok = np.flatnonzero(values >= thr)
                if ok.size == 0:
                    row[rule] = None
                    continue
                i = int(ok.max())
                runs = _execute(cell, spec, fp.trajectories[i], repeats, seed,
                                f"{name}:{task}:{rule}")
                row[rule] = {"factor": float(fp.factors[i]),
                             "duration_s": float(fp.durations_s[i]),
                             "predicted_min_fos": float(values[i]),
                             "drops": sum(r["dropped"] for r in runs), "repeats": repeats}
            rows.append(row)
            k += 1
            progress(k, total)
    summary = {}
    for rule in ("mean", "lower_bound"):
        got = [r[rule] for r in rows if r[rule] is not None]
        summary[rule] = {"trajectories": len(got), "drops": sum(g["drops"] for g in got),
                         "executions": sum(g["repeats"] for g in got),
                         "mean_duration_s": float(np.mean([g["duration_s"] for g in got]))
                         if got else None,
                         "no_safe_factor": sum(r[rule] is None for r in rows)}
    return {"threshold": thr, "z": z, "rows": rows, "summary": summary, "repeats": repeats}


#: Table VI of the paper: minimum initial curvature (rad) of successful and failed
#: executions at critical speed, for comparison only.
PAPER_TABLE_VI: Final = (
    {"package": "P8", "task": "tau4", "success": "0.29±0.049", "fail": "0.40±0.007",
     "p_value": 6.45e-6},
    {"package": "P7", "task": "tau3", "success": "0.30±0.027", "fail": "0.41±0.07",
     "p_value": 3.81e-4},
    {"package": "P19", "task": "tau6", "success": "0.34±0.018", "fail": "0.42±0.013",
     "p_value": 1.63e-8},
)


def table_six(
    *,
    groups: Sequence[tuple[str, str]] = (("P8", "tau4"), ("P7", "tau3"), ("P19", "tau6")),
    deformable: int = 20,
    rigid: int = 5,
    seed: int = 0,
    probe: int = 10,
) -> dict[str, Any]:
    """Table VI, the curvature ablation: deformable vs rigid at critical speed.

    For each (package, path), the critical speed is the uniform limit scaling whose
    drop rate over ``probe`` fresh pickups is nearest 50 % (searched over the
    factors of :data:`FACTORS`, coarsened ×3). There, ``deformable`` fresh pickups of
    the package and ``rigid`` pickups of a rigid box of the same mass and size are
    executed; the minimum over the edges of θ^s(0), measured from each pickup cloud by
    Eq. 1, is compared between successes and failures with Welch's t-test.
    """
    from scipy import stats

    from fosplan.core import GripperSpec
    from fosplan.perception.pickup import pickup_curvature

    robot = Robot()
    cell = VirtualCell(robot)
    specs = table_one()
    gripper = GripperSpec.paper_cell()
    rows = []
    for name, task in groups:
        spec = specs[name]
        jp = joint_path(robot, load_task(task))
        if jp.path is None:
            raise ValidationError(f"task {task!r} has no joint path: {jp.reason}")
        factors = FACTORS[::3]
        trajs = {f: uniform(jp.path, robot.limits, f).trajectory for f in factors}
        rates = {}
        for f in factors:
            runs = _execute(cell, spec, trajs[f], probe, seed, f"vi:{name}:{task}:{f}")
            rates[f] = sum(r["dropped"] for r in runs) / probe
        crit = min(factors, key=lambda f: (abs(rates[f] - 0.5), -f))
        root = np.random.SeedSequence([seed, *f"vi-run:{name}:{task}".encode()])
        rngs = [np.random.default_rng(s) for s in root.spawn(2 * (deformable + rigid))]
        picks = ([cell.pickup(spec, rngs[i]) for i in range(deformable)]
                 + [cell.pickup(spec, rngs[deformable + i], rigid=True) for i in range(rigid)])
        execs = cell.run_batch(picks, trajs[crit], rngs[deformable + rigid:])
        theta_min = np.array([float(np.nanmin(pickup_curvature(p.point_cloud, spec,
                                                                gripper).theta))
                              for p in picks[:deformable]])
        dropped = np.array([e.recording.dropped for e in execs])
        ok, fail = theta_min[~dropped[:deformable]], theta_min[dropped[:deformable]]
        p_value = (float(stats.ttest_ind(ok, fail, equal_var=False).pvalue)
                   if ok.size > 1 and fail.size > 1 else None)
        rows.append({
            "package": name, "task": task, "critical_factor": float(crit),
            "probe_drop_rate": rates[crit],
            "deformable_drops": int(dropped[:deformable].sum()), "deformable": deformable,
            "rigid_drops": int(dropped[deformable:].sum()), "rigid": rigid,
            "success_rad": [float(ok.mean()), float(ok.std(ddof=1))] if ok.size > 1 else None,
            "fail_rad": [float(fail.mean()), float(fail.std(ddof=1))] if fail.size > 1
            else None,
            "p_value": p_value})
    return {"rows": rows, "paper": list(PAPER_TABLE_VI), "seed": seed}
