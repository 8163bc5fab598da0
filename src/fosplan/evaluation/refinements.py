"""The planner's two FOS-constrained refinements side by side: TOPP-RA retiming vs SQP.

For every path τ1-τ6 and package P11-P19, :func:`compare_refinements` plans the
transport with each strategy of :func:`fosplan.planning.plan` asked for (by default
``"retime"``, TOPP-RA with FOS cutting planes, and ``"sqp"``, the paper's linearised
QPs, GOMP-style) from the same observation, then executes every feasible plan
``repeats`` times on the virtual cell:

* the package is picked up ``repeats`` times with the pickups of Table V
  (:func:`fosplan.evaluation.table5.package_pickups`: same seeds, so the same packings,
  clouds and mass estimates as there);
* every strategy plans once per package and path, from the first pickup's observation
  (:meth:`PackageState.from_observation`), with the predictor's threshold;
* the i-th execution of a plan uses the i-th pickup; each strategy's executions draw
  their own random numbers (``execution_drops`` keyed by path, package and strategy).

Both refinements start from the time-optimal trajectory and return it unrefined when
it already meets the threshold, so on such plans every strategy gives the same
trajectory; the comparison that matters is on the plans that were refined. Durations
are therefore averaged over the plans feasible in *every* strategy (one set, so the
means are comparable), and the per-plan ratios to the reference strategy (the first
one, ``"retime"`` by default) over the plans refined and feasible in every strategy.

:func:`render_markdown` turns the result into a per-path table and summary lines.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Final, Protocol, runtime_checkable

import numpy as np

from fosplan.errors import ValidationError
from fosplan.evaluation.table5 import EVALUATION_PACKAGES, execution_drops, package_pickups
from fosplan.models.predictor import PackageState
from fosplan.planning import FOSFunction, joint_path, list_tasks, load_task, plan, time_optimal
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, table_one

__all__ = [
    "REFINING_STRATEGIES",
    "PlanningPredictor",
    "compare_refinements",
    "render_markdown",
]

logger = logging.getLogger(__name__)

#: Strategies of :func:`fosplan.planning.plan` that enforce FOS >= threshold and can be
#: compared here ("fast" and "uniform" do not enforce it).
REFINING_STRATEGIES: Final = ("retime", "sqp", "optimized")


@runtime_checkable
class PlanningPredictor(Protocol):
    """What :func:`compare_refinements` needs of an FOS predictor.

    :class:`fosplan.models.predictor.FOSPredictor` is one; any object with these two
    members is accepted (tests use analytic FOS functions this way).

    Attributes
    ----------
    threshold : float
        Smallest FOS a plan may have at any sample and edge (> 0).
    """

    threshold: float

    def for_planning(self, state: PackageState) -> FOSFunction:
        """The planner's FOS function ``fos(t, q, qd, qdd) -> (T, 4)`` for one package."""
        ...


def _names(field: str, value: object, valid: Sequence[str]) -> list[str]:
    """``value`` as a non-empty list of distinct names out of ``valid``."""
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise ValidationError(
            f"{field} = {value!r} must be a sequence of names out of {list(valid)}")
    names = list(value)
    if not names:
        raise ValidationError(f"{field} is empty; give at least one of {list(valid)}")
    for name in names:
        if name not in valid:
            raise ValidationError(f"{field}: {name!r} is not one of {list(valid)}")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValidationError(f"{field}: {dup} given more than once")
    return names


def _count(field: str, value: object, lower: int) -> int:
    """``value`` as an int >= ``lower``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValidationError(f"{field} = {value!r} must be an integer >= {lower}")
    if value < lower:
        raise ValidationError.out_of_range(field, int(value), lower=lower)
    return int(value)


def _num(x: float | None) -> float | None:
    """JSON-ready number: None for None and non-finite values."""
    return None if x is None or not math.isfinite(x) else float(x)


def compare_refinements(
    predictor: PlanningPredictor,
    *,
    tasks: Sequence[str] | None = None,
    packages: Sequence[str] = EVALUATION_PACKAGES,
    repeats: int = 10,
    seed: int = 2,
    strategies: Sequence[str] = ("retime", "sqp"),
    sqp_options: Mapping[str, Any] | None = None,
    progress: Callable[[str], None] = lambda msg: None,
) -> dict[str, Any]:
    """Plan every path and package with each refinement and execute the plans.

    See the module docstring for the protocol.

    Parameters
    ----------
    predictor : PlanningPredictor
        An :class:`~fosplan.models.predictor.FOSPredictor` or any object with
        ``for_planning(state) -> FOSFunction`` and ``threshold`` (FOS, > 0).
    tasks : sequence of str, optional
        Shipped task names (default: all of :func:`fosplan.planning.list_tasks`).
    packages : sequence of str, default P11-P19
        Package names of :func:`fosplan.testbed.table_one`.
    repeats : int, default 10
        Pickups per package, and executions of each feasible plan (>= 1).
    seed : int, default 2
        Seeds the pickups (as Table V does) and the executions (>= 0).
    strategies : sequence of str, default ("retime", "sqp")
        Strategies of :func:`fosplan.planning.plan` out of
        :data:`REFINING_STRATEGIES`; the first is the reference of the ratios.
    sqp_options : mapping, optional
        Keyword arguments of :func:`fosplan.planning.sqp` (passed to every
        :func:`~fosplan.planning.plan` call, used by ``"sqp"`` only).
    progress : callable, optional
        Called with a short message at each path and package.

    Returns
    -------
    dict
        JSON-ready (no NaN: missing numbers are None):

        ``strategies``, ``reference`` (the first strategy), ``threshold`` (FOS),
        ``repeats``, ``seed``, ``tasks``, ``packages``, ``wall_time_s`` (s);
        ``rows``: one per path and package, with ``task``, ``package``, ``fast_s``
        (the time-optimal duration, s) and ``strategies``, a dict per strategy of the
        :meth:`PlanResult.to_dict <fosplan.planning.PlanResult.to_dict>` keys plus
        ``refined`` (a refinement ran), ``drops`` and ``executions`` (None and 0 for
        an infeasible plan);
        ``common_feasible`` / ``common_refined``: how many rows are feasible (and
        refined) in every strategy;
        ``summary``: per strategy ``plans``, ``ok``, ``infeasible``, ``refined`` (a
        refinement ran) and ``refined_ok`` (and gave a plan), ``mean_duration_s``
        (over the common feasible rows, s), ``duration_ratio`` and
        ``planning_time_ratio`` (mean of this strategy's value over the reference's,
        per common refined row; None without one), ``min_fos``, ``planning_time_s``
        (``median``, ``p95``, ``max`` over all plans, s), ``iterations`` (total),
        ``drops`` and ``executions``.

    Notes
    -----
    Planning times are wall times of :func:`~fosplan.planning.plan` in this process;
    the first refinement of a process also pays one-off costs (importing CVXPY for
    the SQP), so warm the strategies up first when the times matter
    (``benchmarks/compare_refinements.py`` does). A plan may be shorter than
    ``fast_s``: the SQP may leave the geometric path within its tube.

    Raises
    ------
    ValidationError
        An unknown task, package or strategy, a name given twice, ``repeats < 1``,
        ``seed < 0``, or a predictor without ``for_planning`` and a positive
        ``threshold``.
    """
    started = time.perf_counter()
    if not callable(getattr(predictor, "for_planning", None)):
        raise ValidationError(
            f"predictor = {predictor!r} has no for_planning(state) method (an FOSPredictor "
            "or an object with for_planning(state) -> FOSFunction and threshold)")
    threshold = getattr(predictor, "active_threshold", getattr(predictor, "threshold", None))
    if (isinstance(threshold, bool) or not isinstance(threshold, int | float)
            or not math.isfinite(threshold) or threshold <= 0):
        raise ValidationError(
            f"predictor.threshold = {threshold!r} must be a finite FOS > 0")
    threshold = float(threshold)
    strategies = _names("strategies", strategies, REFINING_STRATEGIES)
    tasks = _names("tasks", list_tasks() if tasks is None else tasks, list_tasks())
    specs = table_one()
    packages = _names("packages", packages, tuple(specs))
    repeats = _count("repeats", repeats, 1)
    seed = _count("seed", seed, 0)
    if sqp_options is not None and not isinstance(sqp_options, Mapping):
        raise ValidationError(
            f"sqp_options = {sqp_options!r} must be a mapping of keyword arguments of sqp()")
    if not callable(progress):
        raise ValidationError(f"progress = {progress!r} is not callable as progress(message)")

    robot = Robot()
    cell = VirtualCell(robot)
    picks = {p: package_pickups(cell, specs[p], repeats, seed, p) for p in packages}
    states = {p: PackageState.from_observation(picks[p][0].observation) for p in packages}
    rows: list[dict[str, Any]] = []
    for task in tasks:
        progress(f"{task}: joint path and time-optimal timing")
        jp = joint_path(robot, load_task(task))
        if jp.path is None:  # a shipped task: a broken installation, not a result
            raise RuntimeError(f"{task}: {jp.reason}")
        path = jp.path
        fast = time_optimal(path, robot.limits)
        if fast.trajectory is None:
            raise RuntimeError(f"{task}: time-optimal timing failed: {fast.reason}")
        for p in packages:
            progress(f"{task} {p}: planning with {', '.join(strategies)}")
            fos = predictor.for_planning(states[p])
            entries: dict[str, dict[str, Any]] = {}
            for s in strategies:
                res = plan(robot, path, fos, strategy=s, threshold=threshold,
                           sqp_options=sqp_options)
                entry = res.to_dict()
                entry["refined"] = bool(res.refined_with)
                if res.trajectory is not None:
                    d = execution_drops(cell, picks[p], [res.trajectory] * repeats, seed,
                             f"refinements:{task}:{p}:{s}")
                    entry.update(drops=int(d.sum()), executions=repeats)
                else:
                    entry.update(drops=None, executions=0)
                logger.info("%s %s %s: %s, %s s, min FOS %s, planned in %.3f s, drops %s/%d",
                            task, p, s, entry["status"], entry["duration_s"],
                            entry["min_fos"], res.planning_time_s, entry["drops"],
                            entry["executions"])
                entries[s] = entry
            rows.append({"task": task, "package": p, "fast_s": float(fast.trajectory.duration),
                         "strategies": entries})
    return {"strategies": strategies, "reference": strategies[0], "threshold": threshold,
            "repeats": repeats, "seed": seed, "tasks": tasks, "packages": packages,
            "rows": rows, **_summarise(rows, strategies),
            "wall_time_s": time.perf_counter() - started}


def _summarise(rows: list[dict[str, Any]], strategies: list[str]) -> dict[str, Any]:
    """``common_feasible``, ``common_refined`` and ``summary`` of :func:`compare_refinements`."""
    ref = strategies[0]
    common = [r for r in rows
              if all(r["strategies"][s]["status"] == "ok" for s in strategies)]
    refined = [r for r in common if all(r["strategies"][s]["refined"] for s in strategies)]
    summary: dict[str, Any] = {}
    for s in strategies:
        es = [r["strategies"][s] for r in rows]
        ok = [e for e in es if e["status"] == "ok"]
        lat = np.array([e["planning_time_s"] for e in es])

        def ratio(key: str, s: str = s) -> float | None:
            if not refined:
                return None
            return float(np.mean([r["strategies"][s][key] / r["strategies"][ref][key]
                                  for r in refined]))

        summary[s] = {
            "plans": len(es), "ok": len(ok), "infeasible": len(es) - len(ok),
            "refined": sum(e["refined"] for e in es),
            "refined_ok": sum(e["refined"] for e in ok),
            "mean_duration_s": (float(np.mean([r["strategies"][s]["duration_s"]
                                               for r in common])) if common else None),
            "duration_ratio": ratio("duration_s"),
            "planning_time_ratio": ratio("planning_time_s"),
            "min_fos": _num(min((e["min_fos"] for e in ok), default=None)),
            "planning_time_s": {"median": float(np.median(lat)),
                                "p95": float(np.quantile(lat, 0.95)),
                                "max": float(lat.max())},
            "iterations": int(sum(e["iterations"] for e in es)),
            "drops": int(sum(e["drops"] or 0 for e in es)),
            "executions": int(sum(e["executions"] for e in es)),
        }
    return {"common_feasible": len(common), "common_refined": len(refined), "summary": summary}


def _fmt(x: float | None, spec: str) -> str:
    return "–" if x is None else format(x, spec)


def render_markdown(result: Mapping[str, Any]) -> str:
    """Markdown of a :func:`compare_refinements` result: a per-path table and a summary.

    Each row gives, per strategy, the duration (s; ``*`` marks a refined plan), the
    smallest predicted FOS, the planning time (ms) and the drops out of the executions;
    an infeasible plan shows "infeasible" and dashes.

    Parameters
    ----------
    result : mapping
        What :func:`compare_refinements` returned (or its JSON, read back).

    Returns
    -------
    str
        Ends with a newline.

    Raises
    ------
    ValidationError
        ``result`` lacks one of the keys :func:`compare_refinements` writes.
    """
    need = ("strategies", "reference", "threshold", "repeats", "seed", "rows", "summary",
            "common_feasible", "common_refined")
    missing = [k for k in need if k not in result]
    if missing:
        raise ValidationError(
            f"result lacks {missing}; pass what compare_refinements returned")
    strategies = list(result["strategies"])
    ref = result["reference"]
    lines = [
        f"FOS threshold {result['threshold']:g}; each feasible plan executed "
        f"{result['repeats']} times on the virtual cell (seed {result['seed']}). "
        "Duration in s (`*`: refined; unmarked: the time-optimal trajectory already met "
        "the threshold), smallest predicted FOS, planning time in ms, drops / executions.",
        "",
    ]
    head = ["path", "package", "time-optimal s"]
    for s in strategies:
        head += [f"{s} s", f"{s} min FOS", f"{s} ms", f"{s} drops"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in result["rows"]:
        cells = [r["task"], r["package"], f"{r['fast_s']:.3f}"]
        for s in strategies:
            e = r["strategies"][s]
            ms = f"{1000.0 * e['planning_time_s']:.0f}"
            if e["status"] != "ok":
                cells += ["infeasible", "–", ms, "–"]
                continue
            cells += [f"{e['duration_s']:.3f}" + ("*" if e["refined"] else ""),
                      f"{e['min_fos']:.3f}", ms, f"{e['drops']}/{e['executions']}"]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", f"Summary ({result['common_feasible']} rows feasible in every strategy, "
              f"{result['common_refined']} of them refined in every strategy):", ""]
    for s in strategies:
        m = result["summary"][s]
        lat = m["planning_time_s"]
        ratios = ("" if s == ref else
                  f"; mean per-plan ratio to {ref} over the {result['common_refined']} "
                  f"common refined rows: duration {_fmt(m['duration_ratio'], '.4f')}, "
                  f"planning time {_fmt(m['planning_time_ratio'], '.1f')}")
        lines.append(
            f"- **{s}**: {m['plans']} plans, {m['infeasible']} infeasible, {m['refined']} "
            f"refined ({m['refined_ok']} of them feasible); mean duration "
            f"{_fmt(m['mean_duration_s'], '.4f')} s over the {result['common_feasible']} "
            f"common feasible rows{ratios}; min predicted FOS {_fmt(m['min_fos'], '.4f')}; "
            f"planning time median {1000.0 * lat['median']:.0f} ms, "
            f"p95 {1000.0 * lat['p95']:.0f} ms; drops {m['drops']}/{m['executions']}")
    return "\n".join(lines) + "\n"
