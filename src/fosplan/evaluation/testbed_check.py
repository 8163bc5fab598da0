"""Does the virtual cell behave like the paper's cell? Measured next to the paper's figures.

:func:`testbed_check` measures, on one cell prior and one seed:

* **packing spread** (Table VI): the minimum over the edges of the initial static
  curvature θ^s(0) of repeated pickups of every Table I package (the testbed's true
  value and the value the cell's depth cloud gives by Eq. 1);
* per path τ1-τ6 (Table V and Sec. VI-D): the drops of the fast (time-optimal)
  trajectory over P11-P19 x ``repeats`` pickups and its smallest true margin; the
  drops at every uniform scaling of the joint velocity and acceleration limits from
  1.0 down, to the *conservative* factor (the largest with no drop for any pickup) and
  two factors beyond it; the curve of drops against the factor for every package;
* per path, the share of pickups of P1-P19 that **cannot be held at rest** in some
  pose of the path (true static margin below 1, capacity variation off);
* the **rigid-vs-deformable contrast** (Sec. VI-E, Table VI): the Table VI
  package/path pairs at full speed, 20 pickups each, against their rigid twins.

Every execution of one pickup uses the same capacity draw at every factor (common
random numbers), so a drop curve measures the effect of speed, not of the draw.
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from collections.abc import Callable, Sequence
from typing import Any, Final

import numpy as np
from scipy import stats

from fosplan.core import GripperSpec, Trajectory
from fosplan.core.constants import PAPER_FOS_THRESHOLD
from fosplan.errors import ValidationError
from fosplan.evaluation.trials import seeded_pickups
from fosplan.perception import pickup_curvature
from fosplan.planning import joint_path, list_tasks, load_task, time_optimal, uniform
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, cell_prior, table_one
from fosplan.testbed.interface import SuctionModel

__all__ = ["CHECK_FACTORS", "PAPER_TESTBED", "testbed_check"]

logger = logging.getLogger(__name__)

#: Uniform limit scalings tried, fastest first (Table V's grid, extended below 0.1 for
#: paths as slow as the paper's τ5: 12.28 s conservative against 1.05 s fast).
CHECK_FACTORS: Final = (*np.round(np.arange(1.0, 0.099, -0.05), 3).tolist(), 0.08, 0.06,
                        0.05)
EVALUATION_PACKAGES: Final = tuple(f"P{k}" for k in range(11, 20))
#: The factor search stops after this many consecutive factors without a drop.
HOLD_RUN: Final = 3
#: What the paper reports (Table V durations in s; Table VI curvature in rad, mean ± s.d.
#: of the successful and failed groups; Sec. VI-E: 48 % of deformable, 0 % of rigid
#: failed). The report adds ``packing_spread_rad``: the pooled s.d. of the two Table VI
#: groups of each package, assuming groups of equal size.
PAPER_TESTBED: Final = {
    "table5": {"tau1": {"fast_s": 1.28, "conservative_s": 1.64},
               "tau2": {"fast_s": 0.89, "conservative_s": 0.93},
               "tau3": {"fast_s": 0.95, "conservative_s": 1.23},
               "tau4": {"fast_s": 0.85, "conservative_s": 2.85},
               "tau5": {"fast_s": 1.05, "conservative_s": 12.28},
               "tau6": {"fast_s": 0.91, "conservative_s": 1.16}},
    "table6": {"P8/tau4": {"success": (0.29, 0.049), "fail": (0.40, 0.007)},
               "P7/tau3": {"success": (0.30, 0.027), "fail": (0.41, 0.07)},
               "P19/tau6": {"success": (0.34, 0.018), "fail": (0.42, 0.013)}},
    "ablation": {"deformable_fail_share": 0.48, "rigid_fail_share": 0.0},
    "unholdable_share": 0.0,
}
#: Table VI's package / path pairs (Sec. VI-E).
TABLE_VI_PAIRS: Final = (("P8", "tau4"), ("P7", "tau3"), ("P19", "tau6"))


def _pooled(groups: Sequence[tuple[float, float]]) -> float:
    means = np.array([g[0] for g in groups])
    var = np.array([g[1] ** 2 for g in groups])
    return float(math.sqrt(var.mean() + means.var()))


def _pickups(cell: VirtualCell, name: str, n: int, seed: int, tag: str) -> list:
    return seeded_pickups(cell, table_one()[name], n, seed, f"testbed-check:{tag}:{name}")


def _holds(path, n: int) -> list[Trajectory]:
    """The robot held still at ``n`` poses evenly spread along the joint path."""
    s = np.linspace(*path.path_interval, n)
    z = np.zeros((2, path.dof))
    return [Trajectory(np.array([0.0, 0.1]), np.repeat(q[None], 2, axis=0), z, z)
            for q in path(s)]


def _spread(cell: VirtualCell, seed: int, n: int) -> dict[str, Any]:
    gripper = GripperSpec.paper_cell()
    out: dict[str, Any] = {}
    for name in table_one():
        picks = _pickups(cell, name, n, seed, "spread")
        true = np.array([p.instance.sag0_rad.min() for p in picks])
        seen = []
        for p in picks:
            est = pickup_curvature(p.observation.point_cloud, p.spec, gripper)
            seen.append(float(np.nanmin(est.theta)))
        seen_a = np.asarray(seen)
        out[name] = {"median_rad": float(np.median(true)), "sd_rad": float(true.std(ddof=1)),
                     "observed_median_rad": float(np.nanmedian(seen_a)),
                     "observed_sd_rad": float(np.nanstd(seen_a, ddof=1)), "pickups": n}
    return out


def testbed_check(
    *,
    prior: str = "paper",
    seed: int = 1,
    repeats: int = 10,
    tasks: Sequence[str] | None = None,
    hold_poses: int = 15,
    spread_pickups: int = 100,
    progress: Callable[[str], None] = lambda msg: None,
) -> dict[str, Any]:
    """Measure the virtual cell's behaviour against the paper's observations.

    Parameters
    ----------
    prior : str
        Cell prior (``"paper"``, ``"stress"``; :mod:`fosplan.testbed.priors`).
    seed : int
        Seeds every pickup and execution.
    repeats : int
        Pickups per package for the fast / conservative search and the rest check.
    tasks : sequence of str, optional
        Shipped task names (default τ1-τ6).
    hold_poses : int
        Poses along each path at which every pickup is held still.
    spread_pickups : int
        Pickups per package for the packing spread (Table VI has 20 per package; 100
        keep the sampling error of the s.d. near 7 %).
    progress : callable
        Called with a short message at each stage.

    Returns
    -------
    dict
        JSON-ready: ``prior``, ``seed``, ``repeats``, ``packing_spread_rad`` (per
        package), ``paths`` (per path: ``fast_s``, ``fast_drops``,
        ``fast_min_margin``, ``fast_unsafe``, ``conservative_factor``,
        ``conservative_s``, ``unholdable_share``, ``min_static_margin``, ``curve``),
        ``ablation`` (per Table VI pair), ``paper`` (:data:`PAPER_TESTBED`),
        ``elapsed_s``.
    """
    if isinstance(repeats, bool) or int(repeats) != repeats or repeats < 1:
        raise ValidationError(f"repeats = {repeats!r} must be a positive integer")
    if hold_poses < 2:
        raise ValidationError(f"hold_poses = {hold_poses} must be >= 2")
    world = cell_prior(prior)
    started = time.perf_counter()
    robot = Robot()
    cell = VirtualCell(robot, prior=world)
    # held still: the swing starts at static equilibrium, so 0.1 s without settling
    # measures the static demand; capacity variation off (the nominal margin)
    quiet = VirtualCell(robot, prior=world.package, suction=SuctionModel(
        **{**world.suction, "run_sd": 0.0, "cup_sd": 0.0}), settle_s=0.0)
    tasks = list(tasks or list_tasks())
    known = set(list_tasks())
    bad = [t for t in tasks if t not in known]
    if bad:
        raise ValidationError(f"unknown task(s) {bad}; shipped: {sorted(known)}")

    progress(f"packing spread: {spread_pickups} pickups of each Table I package")
    spread = _spread(cell, seed, spread_pickups)

    names = list(table_one())
    picks = {p: _pickups(cell, p, repeats, seed, "paths") for p in names}
    evals = [x for p in EVALUATION_PACKAGES for x in picks[p]]
    everyone = [x for p in names for x in picks[p]]
    root = np.random.SeedSequence([seed, *b"testbed-check:runs"])
    run_rngs = list(root.spawn(len(evals)))

    paths: dict[str, Any] = {}
    for task in tasks:
        t0 = time.perf_counter()
        path = joint_path(robot, load_task(task)).path
        if path is None:  # pragma: no cover - the shipped tasks are reachable
            raise ValidationError(f"{task}: the shipped path is not reachable")
        holds = _holds(path, hold_poses)
        runs = quiet.run_batch([x for x in everyone for _ in holds],
                               [h for _ in everyone for h in holds], seed)
        static = np.array([e.truth.margin for e in runs]).reshape(len(everyone), len(holds))
        worst = static.min(axis=1)
        curve: list[dict[str, Any]] = []
        held_run = 0
        for f in CHECK_FACTORS:
            tr = (time_optimal(path, robot.limits) if f == 1.0
                  else uniform(path, robot.limits, f)).trajectory
            rngs = [np.random.default_rng(s) for s in run_rngs]
            ex = cell.run_batch(evals, tr, rngs)
            dropped = np.array([e.recording.dropped for e in ex]).reshape(
                len(EVALUATION_PACKAGES), repeats)
            margin = np.array([e.truth.margin for e in ex])
            curve.append({"factor": f, "duration_s": tr.duration,
                          "drops": int(dropped.sum()),
                          "drops_by_package": dict(zip(EVALUATION_PACKAGES,
                                                       dropped.sum(axis=1).tolist(),
                                                       strict=True)),
                          "min_margin": float(margin.min())})
            held_run = 0 if dropped.any() else held_run + 1
            if held_run >= HOLD_RUN:
                break
        # the conservative factor: the largest from which every slower factor tried held
        # (a factor that holds while a slower one drops is not a safe speed)
        conservative = None
        for row in reversed(curve):
            if row["drops"]:
                break
            conservative = row
        first_hold = next((row for row in curve if not row["drops"]), None)
        fast = curve[0]
        paths[task] = {
            "fast_s": fast["duration_s"], "fast_drops": fast["drops"],
            "fast_min_margin": fast["min_margin"],
            "fast_unsafe": bool(fast["drops"] > 0 or fast["min_margin"] < PAPER_FOS_THRESHOLD),
            "conservative_factor": conservative["factor"] if conservative else None,
            "first_holding_factor": first_hold["factor"] if first_hold else None,
            "conservative_s": conservative["duration_s"] if conservative else None,
            "unholdable_share": float((worst < 1.0).mean()),
            "unholdable_pickups": int((worst < 1.0).sum()), "rest_pickups": len(everyone),
            "min_static_margin": float(worst.min()),
            "curve": curve,
            "monotone": {p: all(a["drops_by_package"][p] >= b["drops_by_package"][p]
                                for a, b in itertools.pairwise(curve))
                         for p in EVALUATION_PACKAGES},
            "paper": PAPER_TESTBED["table5"].get(task)}
        progress(f"{task}: fast {fast['drops']} drops (min margin {fast['min_margin']:.2f}), "
                 f"conservative x{paths[task]['conservative_factor']}, unholdable "
                 f"{paths[task]['unholdable_pickups']}/{len(everyone)} "
                 f"({time.perf_counter() - t0:.1f} s)")

    ablation: dict[str, Any] = {}
    for name, task in TABLE_VI_PAIRS:
        if task not in tasks:
            continue
        path = joint_path(robot, load_task(task)).path
        fast = time_optimal(path, robot.limits).trajectory
        pk = _pickups(cell, name, 20, seed, f"ablation:{task}")
        twins = [cell.rigid_twin(p, np.random.default_rng([seed, i])) for i, p in
                 enumerate(pk[:5])]
        ex = cell.run_batch(pk + twins, fast, seed)
        dropped = np.array([e.recording.dropped for e in ex])
        theta = np.array([p.instance.sag0_rad.min() for p in pk])
        d, ok = theta[dropped[:20]], theta[~dropped[:20]]
        row: dict[str, Any] = {
            "deformable_fail_share": float(dropped[:20].mean()),
            "rigid_fail_share": float(dropped[20:].mean()),
            "success_rad": ([float(ok.mean()), float(ok.std(ddof=1))] if ok.size > 1 else None),
            "fail_rad": ([float(d.mean()), float(d.std(ddof=1))] if d.size > 1 else None),
            "p_value": (float(stats.ttest_ind(ok, d, equal_var=False).pvalue)
                        if ok.size > 1 and d.size > 1 else None),
            "paper": PAPER_TESTBED["table6"][f"{name}/{task}"]}
        ablation[f"{name}/{task}"] = row
    progress("rigid-vs-deformable contrast done")
    paper = dict(PAPER_TESTBED)
    paper["packing_spread_rad"] = {
        k: round(_pooled(list(v.values())), 3)
        for k, v in ((k.split("/")[0], v) for k, v in PAPER_TESTBED["table6"].items())}
    return {"prior": world.to_dict(), "seed": seed, "repeats": repeats,
            "packing_spread_rad": spread, "paths": paths, "ablation": ablation,
            "paper": paper, "elapsed_s": time.perf_counter() - started}
