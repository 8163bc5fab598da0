"""The FOS-constrained transport planner: the three steps of Fig. 7 of the paper.

1. **Initial trajectory**: the time-optimal traversal of the joint path under the
   robot's joint limits (:func:`~fosplan.planning.timing.time_optimal`).
2. **Safety assessment**: the predicted FOS at every output sample and edge.
3. **Refinement**, only when some sample or edge is below the threshold: the
   time-optimal trajectory initialises an FOS-constrained refinement,
   :func:`~fosplan.planning.retime.retime` (TOPP-RA with FOS cuts, the path fixed) or
   :func:`~fosplan.planning.sqp.sqp` (the paper's linearised QPs, GOMP-style).

Strategies of :func:`plan`:

``"optimized"`` (default)
    Step 3 with ``retime`` (at most ``OPTIMIZED_RETIME_ITERATIONS`` cut iterations and
    ``OPTIMIZED_RELAX_ROUNDS`` relaxation round) *and* the largest uniform limit
    scaling whose FOS meets the threshold (a bisection, about 15 timings); the faster
    of the two feasible results is returned.
    The scaling search runs first, and the re-timing's cut iterations stop at a law
    ``GIVE_UP_RATIO`` (1.5) times longer than its plan, which the re-timing can no
    longer beat (on Table V's 540 plans this changes no plan and cuts the planning
    time's 95th percentile by a tenth).
    With the trained predictor the cutting planes can stall or settle on a slow law
    where the chain's FOS is not smooth in the time law (τ6), and a plain scaling is
    then faster; with a smooth FOS (the analytic models) retime wins. Measured in
    ``docs/planning.md``: on τ6 this halved the planning time and shortened the plans.
    ``retime`` is the default because, on the six shipped tasks with the analytic FOS
    of the tests, its durations differ from the SQP's by at most 2.3 % either way (and
    are within the 4 ms rounding of the exact optimum on a straight line) at 30-150
    times less planning time (``docs/planning.md``, "FOS-constrained refinement").
    Where the loads depend on the orientation the SQP can be a few per cent faster (it
    may turn the TCP within its tube); use ``"sqp"`` when seconds of planning are
    affordable.
``"retime"``, ``"sqp"``
    Step 3 with that refinement only.
``"fast"``
    Step 1 only: the time-optimal trajectory, its FOS reported, not enforced.
``"uniform"``
    :func:`~fosplan.planning.timing.uniform` with the limits scaled by ``scale``: the
    conservative baseline, its FOS reported, not enforced.

Guarantees. ``plan`` never returns None and never raises for an infeasible request:
an unreachable task, a package that cannot be held even at rest at the start or goal,
or a refinement that does not converge is a :class:`PlanResult` with status INFEASIBLE
and a reason that names the value, the bound and the unit. A result with status OK
carries a :class:`~fosplan.core.Trajectory` that was checked against every joint limit
at every sample (and, for TOPP-RA time laws, on a dense 1 kHz sample of the continuous
motion), whose executed motion (the quintic interpolant through the samples, which the
virtual cell runs) passes the robot's execution check within 0.1 % of the limits
(:func:`~fosplan.planning.limit_check.check_executed`; the cell refuses beyond 1 %),
with the FOS predicted on exactly those samples attached; for the strategies
"optimized", "retime" and "sqp" that FOS is >= the threshold at every sample and edge
(``meets_threshold`` is then True; for "fast" and "uniform" it says whether it is).
Invalid input (a bad strategy, threshold or scale, an FOS function that returns the
wrong shape or NaN) raises :class:`~fosplan.errors.ValidationError`.
"""

from __future__ import annotations

import enum
import logging
import math
import os
import threading
import time
import weakref
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from fosplan.core.checks import check_positive, readonly
from fosplan.core.choices import Strategy
from fosplan.core.constants import PAPER_FOS_THRESHOLD
from fosplan.core.limits import JointLimits
from fosplan.core.trajectory import Trajectory
from fosplan.errors import JointLimitError, ValidationError
from fosplan.planning.fos import (
    FOSFunction,
    evaluate_fos,
    note_of,
    refusal_of,
    rest_fos,
    threshold_of,
)
from fosplan.planning.jerk import JerkLimitResult, jerk_limit
from fosplan.planning.limit_check import check_executed
from fosplan.planning.paths import JointPath, TransportTask, joint_path
from fosplan.planning.retime import RefineStatus, RetimeResult, retime
from fosplan.planning.sqp import SQPResult, sqp
from fosplan.planning.timing import (
    DEFAULT_DT_S,
    GeometricPath,
    TimingResult,
    check_limits,
    time_optimal,
    uniform,
)
from fosplan.robot import Robot

__all__ = [
    "DEFAULT_THRESHOLD",
    "STRATEGIES",
    "PlanResult",
    "PlanStatus",
    "plan",
]

logger = logging.getLogger(__name__)

#: Default FOS threshold (the paper's safe threshold).
DEFAULT_THRESHOLD = PAPER_FOS_THRESHOLD

#: Valid values of ``strategy``.
STRATEGIES = tuple(s.value for s in Strategy)

#: Relative slack of the final limit checks (that of :meth:`JointLimits.check`).
_RTOL = 1e-6


class PlanStatus(enum.Enum):
    """Outcome of :func:`plan`."""

    #: A trajectory within the joint limits (and, for the FOS strategies, FOS >=
    #: threshold everywhere).
    OK = "ok"
    #: No such trajectory; ``reason`` says why.
    INFEASIBLE = "infeasible"


@dataclass(frozen=True, eq=False)
class PlanResult:
    """Result of :func:`plan`.

    Attributes
    ----------
    status : PlanStatus
    reason : str
        What was done, or why there is no trajectory (value, bound, unit).
    trajectory : Trajectory or None
        OK: samples every ``dt`` (s), at rest at both ends, checked against the joint
        limits, with the predicted FOS (T, 4) attached. None when INFEASIBLE.
    strategy : str
        The strategy asked for.
    threshold : float
        The FOS threshold.
    min_fos : float
        Smallest FOS of ``trajectory`` over samples and edges (NaN without one).
    min_fos_at : tuple of (float, int)
        Time (s) and edge index (0-3, the column of ``trajectory.fos``) of ``min_fos``;
        ``(nan, -1)`` without a trajectory. Messages and :meth:`to_dict`
        (``min_fos_edge``) name edges 1-4.
    duration_s : float
        Duration of ``trajectory``, s (NaN without one).
    planning_time_s : float
        Wall time of :func:`plan`, s (the joint path, when built here, included).
    iterations : int
        Refinement iterations: TOPP-RA solves (retime) or QP solves (sqp); 0 when the
        time-optimal trajectory was returned or for "fast" / "uniform".
    refined_with : str
        ``"retime"``, ``"sqp"`` or ``""`` (no refinement ran).
    meets_threshold : bool
        ``min_fos >= threshold`` (always True for an OK result of "optimized",
        "retime" or "sqp").
    refinement : RetimeResult or SQPResult or None
        The refinement's own result (iterations, horizons, FOS evaluations).
    jerk : JerkLimitResult or None
        With ``jerk_limited=True``: the jerk-limited following of the planned
        trajectory (then ``trajectory`` is its output, FOS re-checked); else None.
    """

    status: PlanStatus
    reason: str
    trajectory: Trajectory | None
    strategy: str
    threshold: float
    min_fos: float = math.nan
    min_fos_at: tuple[float, int] = (math.nan, -1)
    duration_s: float = math.nan
    planning_time_s: float = 0.0
    iterations: int = 0
    refined_with: str = ""
    meets_threshold: bool = False
    refinement: RetimeResult | SQPResult | None = None
    jerk: JerkLimitResult | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.status, PlanStatus):
            raise ValidationError(
                f"status = {self.status!r} must be one of {[s.name for s in PlanStatus]}")
        if (self.status is PlanStatus.OK) != (self.trajectory is not None):
            raise ValidationError("a PlanResult has a trajectory exactly when it is OK")
        if self.trajectory is not None and self.trajectory.fos is None:
            raise ValidationError("an OK PlanResult's trajectory must carry its FOS (T, 4)")

    @property
    def ok(self) -> bool:
        """True when a trajectory was planned."""
        return self.status is PlanStatus.OK

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (NaN becomes None; no arrays).

        Keys: ``status`` ("ok" or "infeasible"), ``reason``, ``strategy``,
        ``threshold``, ``duration_s``, ``min_fos``, ``min_fos_time_s``,
        ``min_fos_edge`` (the edge 1-4, as every message names edges; None without a
        trajectory; ``min_fos_at`` holds the 0-based column of ``trajectory.fos``),
        ``meets_threshold``, ``planning_time_s``, ``iterations``, ``refined_with``, and
        with a jerk limit ``jerk_limit`` (:meth:`JerkLimitResult.to_dict`).
        """
        def num(x: float) -> float | None:
            return None if not math.isfinite(x) else float(x)

        t_min, edge = self.min_fos_at
        extra = {} if self.jerk is None else {"jerk_limit": self.jerk.to_dict()}
        return extra | {
            "status": self.status.value, "reason": self.reason, "strategy": self.strategy,
            "threshold": float(self.threshold), "duration_s": num(self.duration_s),
            "min_fos": num(self.min_fos), "min_fos_time_s": num(t_min),
            "min_fos_edge": None if edge < 0 else int(edge) + 1,
            "meets_threshold": bool(self.meets_threshold),
            "planning_time_s": float(self.planning_time_s), "iterations": int(self.iterations),
            "refined_with": self.refined_with,
        }


def _is_path(x: object) -> bool:
    return (callable(x) and hasattr(x, "dof") and hasattr(x, "path_interval")
            and not isinstance(x, TransportTask | str | os.PathLike))


def plan(
    robot: Robot,
    task_or_path: TransportTask | str | os.PathLike[str] | JointPath | GeometricPath,
    fos: FOSFunction,
    *,
    strategy: str = "optimized",
    threshold: float | None = None,
    scale: float | None = None,
    dt: float = DEFAULT_DT_S,
    retime_options: Mapping[str, Any] | None = None,
    sqp_options: Mapping[str, Any] | None = None,
    jerk_limited: bool = False,
) -> PlanResult:
    """Plan a transport whose predicted FOS stays >= ``threshold`` (Fig. 7 of the paper).

    Parameters
    ----------
    robot : Robot
        Kinematics and joint limits (position rad, velocity rad/s, acceleration
        rad/s^2).
    task_or_path : TransportTask, str, path-like or JointPath
        A task (a shipped name such as ``"tau1"``, a task JSON file, a
        :class:`TransportTask`) whose joint path is built with
        :func:`~fosplan.planning.paths.joint_path`, or a joint path itself.
    fos : FOSFunction
        ``fos(t, q, qd, qdd) -> (T, 4)`` predicted FOS (optionally ``at_rest``,
        ``history_s``; :mod:`fosplan.planning.fos`).
    strategy : {"optimized", "retime", "sqp", "fast", "uniform"}, default "optimized"
        See the module docstring.
    threshold : float, optional
        Smallest FOS allowed at any sample and edge (> 0). Default: the threshold the
        FOS function carries (``fos.threshold``, e.g. a trained predictor's), else the
        paper's 1.06.
    scale : float, optional
        Limit scale in (0, 1] of the "uniform" strategy (required there, not allowed
        with the others).
    dt : float, default 0.004
        Output sample period, s.
    retime_options, sqp_options : mapping, optional
        Keyword arguments for :func:`~fosplan.planning.retime.retime` /
        :func:`~fosplan.planning.sqp.sqp` (``threshold``, ``initial`` and
        ``initial_fos`` are set here).
    jerk_limited : bool, default False
        Follow the planned trajectory under the robot's jerk limits
        (:func:`fosplan.planning.jerk.jerk_limit`, ``robot.limits.jerk``) and return
        that; for the FOS strategies its FOS is re-checked (slowed down until it meets
        the threshold, else INFEASIBLE).

    Returns
    -------
    PlanResult
        OK with the trajectory, or INFEASIBLE with the reason.

    Raises
    ------
    ValidationError
        Invalid strategy, threshold, scale, dt or options; an FOS function that is not
        callable or returns the wrong shape or non-finite values; an invalid task file.
    """
    t_start = time.perf_counter()
    if strategy not in STRATEGIES:
        raise ValidationError(f"strategy = {strategy!r} is not one of {list(STRATEGIES)}")
    threshold = (threshold_of(fos) if threshold is None
                 else check_positive("threshold", threshold, unit="(FOS)"))
    dt = check_positive("dt", dt, unit="s")
    note = note_of(fos)
    refusal = refusal_of(fos)
    if refusal and strategy in ("fast", "uniform"):  # the baselines plan; they say it
        note = f"{note}; {refusal}" if note else refusal
    if strategy == "uniform":
        if scale is None:
            raise ValidationError("strategy 'uniform' needs scale, the limit factor in (0, 1]")
        scale = check_positive("scale", scale, unit="(limit factor)")
        if scale > 1.0:
            raise ValidationError.out_of_range("scale", scale, lower=0.0, upper=1.0)
    elif scale is not None:
        raise ValidationError(
            f"scale = {scale!r} applies to strategy 'uniform' only, not {strategy!r}")
    if not callable(fos):
        raise ValidationError(f"fos = {fos!r} is not callable as fos(t, q, qd, qdd)")
    for name, opts in (("retime_options", retime_options), ("sqp_options", sqp_options)):
        if opts is not None and (not isinstance(opts, Mapping)
                                 or {"threshold", "initial", "initial_fos"} & set(opts)):
            raise ValidationError(
                f"{name} must be a mapping of keyword arguments other than 'threshold', "
                "'initial' and 'initial_fos' (plan sets those)")

    def finish(status: PlanStatus, reason: str, traj: Trajectory | None = None, *,
               iterations: int = 0, refined_with: str = "",
               refinement: RetimeResult | SQPResult | None = None,
               jerk: JerkLimitResult | None = None) -> PlanResult:
        if traj is not None and jerk_limited and jerk is None:
            checked_fos = strategy not in ("fast", "uniform")
            jerk = jerk_limit(traj, robot.limits, fos=fos if checked_fos else None,
                              threshold=threshold)
            if not jerk.ok or jerk.trajectory is None:
                return finish(PlanStatus.INFEASIBLE, f"{reason}; jerk limit: {jerk.reason}",
                              iterations=iterations, refined_with=refined_with,
                              refinement=refinement, jerk=jerk)
            traj = jerk.trajectory
            if traj.fos is None:
                traj = traj.with_fos(evaluate_fos(fos, traj.t, traj.q, traj.qd, traj.qdd))
            reason = f"{reason}; {jerk.reason}"
        elapsed = time.perf_counter() - t_start
        if note:
            reason = f"{reason}; {note}"
        level = logging.DEBUG if status is PlanStatus.OK else logging.INFO
        logger.log(level, "plan (%s): %s: %s", strategy, status.value, reason)
        if traj is None:
            return PlanResult(status, reason, None, strategy, threshold,
                              planning_time_s=elapsed, iterations=iterations,
                              refined_with=refined_with, refinement=refinement, jerk=jerk)
        executed = check_executed(traj, robot.limits)
        if not executed.executable:  # every timing checks it: a safety net, not a path
            return finish(PlanStatus.INFEASIBLE, f"the planned trajectory fails the "
                          f"execution check: {executed.problems[0]}",
                          iterations=iterations, refined_with=refined_with,
                          refinement=refinement, jerk=jerk)
        F = np.asarray(traj.fos)
        k, j = np.unravel_index(int(np.argmin(F)), F.shape)
        m = float(F[k, j])
        return PlanResult(status, reason, traj, strategy, threshold, m,
                          (float(traj.t[k]), int(j)), traj.duration, elapsed, iterations,
                          refined_with, m >= threshold, refinement, jerk)

    # The geometric path.
    if _is_path(task_or_path):
        path = task_or_path
        name = str(getattr(path, "name", "") or "path")
    else:
        res_path = joint_path(robot, task_or_path)  # raises on an invalid task
        if not res_path.success:
            return finish(PlanStatus.INFEASIBLE, f"no joint path: {res_path.reason}")
        path = res_path.path
        name = path.name
    limits = robot.limits
    if refusal and strategy not in ("fast", "uniform"):
        return finish(PlanStatus.INFEASIBLE, f"{name}: {refusal}")

    # Baselines.
    if strategy == "uniform":
        timed = uniform(path, limits, scale, dt=dt)  # type: ignore[arg-type]
        if not timed.success:
            return finish(PlanStatus.INFEASIBLE, f"uniform timing failed: {timed.reason}")
        traj = _with_fos(timed, fos)
        return finish(PlanStatus.OK, f"{name}: limits x {scale:g}: {_fos_note(traj, threshold)}",
                      traj)

    # Step 1: the time-optimal trajectory (computed once per path object and limits:
    # it does not depend on the package).
    fast = _time_optimal_cached(path, limits, dt)
    if not fast.success:
        return finish(PlanStatus.INFEASIBLE, f"time-optimal timing failed: {fast.reason}")
    # Step 2: its FOS at every output sample and edge.
    traj = _with_fos(fast, fos)
    if strategy == "fast":
        return finish(PlanStatus.OK, f"{name}: time-optimal: {_fos_note(traj, threshold)}",
                      traj)
    F = np.asarray(traj.fos)
    if F.min() >= threshold:
        return finish(PlanStatus.OK,
                      f"{name}: the time-optimal trajectory ({traj.duration:.4f} s) already "
                      f"has FOS >= {threshold:g} everywhere (min {F.min():.4g}); no refinement",
                      traj)

    # Can the package be held at all at the ends? (Rest to rest: it must be, there.)
    q_ends = np.vstack([path(0.0, 0), path(1.0, 0)])
    rest = rest_fos(fos, q_ends, q_ends[0])
    for k, where in ((1, "goal"), (0, "start")):
        if rest[k].min() < threshold:
            j = int(np.argmin(rest[k]))
            return finish(PlanStatus.INFEASIBLE,
                          f"{name}: the package cannot be held even at rest in the {where} "
                          f"orientation: FOS {rest[k, j]:.4g} < {threshold:g} on edge {j + 1}")

    # Step 3: refinement, initialised with the time-optimal trajectory.
    if strategy == "optimized":
        return _optimized(path, limits, fos, threshold, dt, fast, F, name,
                          dict(retime_options or {}), finish)
    if strategy == "retime":
        refinement: RetimeResult | SQPResult = retime(
            path, limits, fos, threshold=threshold, initial=fast, initial_fos=F,
            **dict(retime_options or {}))
    else:
        refinement = sqp(path, limits, fos, threshold=threshold, initial=fast,
                         **dict(sqp_options or {}))
    done = {"iterations": refinement.iterations, "refined_with": strategy,
            "refinement": refinement}
    if refinement.status is RefineStatus.INFEASIBLE or not refinement.success:
        return finish(PlanStatus.INFEASIBLE, f"{name}: {strategy}: {refinement.reason}"
                      if refinement.status is not RefineStatus.INFEASIBLE
                      else f"{name}: {refinement.reason}", **done)
    checked = _final_check(path, refinement, limits, fos, threshold)
    if not isinstance(checked, Trajectory):
        return finish(PlanStatus.INFEASIBLE, f"{name}: {strategy}: {checked}", **done)
    return finish(PlanStatus.OK, f"{name}: {strategy}: {refinement.reason}", checked, **done)


#: TOPP-RA solves of the retime half of "optimized" (the scaling search is its fallback
#: and its rival; ``retime_options={"max_iterations": ...}`` overrides it).
OPTIMIZED_RETIME_ITERATIONS = 10
#: Relaxation rounds of the retime half of "optimized" (``retime``'s own default is 2).
#: On Table V's 540 plans (embedded model, pickups of seeds 1 and 2, the two settings
#: interleaved in one process) a second round shortened the mean plan by 2.0 and 0.9 ms
#: (0.2 % and 0.1 %) and lengthened the planning time's 95th percentile by 12 % and
#: 18 % (docs/planning.md, "Relaxation rounds"); ``retime_options={"relax_rounds": 2}``
#: restores it.
OPTIMIZED_RELAX_ROUNDS = 1
#: "optimized" stops the re-timing's cut iterations at laws this many times longer than
#: the scaling search's plan (``retime(give_up_s=...)``): relaxation shortens a law by
#: 24 % at most over Table V's plans (a law 1.5 times longer would need a third), so such
#: a re-timing cannot win.
GIVE_UP_RATIO = 1.5


def _optimized(path: GeometricPath, limits: JointLimits, fos: FOSFunction, threshold: float,
               dt: float, fast: TimingResult, F: np.ndarray, name: str,
               retime_options: dict[str, Any], finish: Any) -> PlanResult:
    """Strategy "optimized": the faster of retime and the scaling search (both checked)."""
    # The scaling search first (cheap: its timings are cached per path): the re-timing
    # then stops where its laws grow so long that it cannot beat the scaling.
    scaled, why, n_eval = _scaling_search(path, limits, fos, threshold, dt)
    opts = {"max_iterations": OPTIMIZED_RETIME_ITERATIONS,
            "relax_rounds": OPTIMIZED_RELAX_ROUNDS,
            "give_up_s": (GIVE_UP_RATIO * scaled.duration if scaled is not None
                          else math.inf), **retime_options}
    refinement = retime(path, limits, fos, threshold=threshold, initial=fast, initial_fos=F,
                        **opts)
    iterations = refinement.iterations + n_eval
    if refinement.status is RefineStatus.INFEASIBLE:
        return finish(PlanStatus.INFEASIBLE, f"{name}: {refinement.reason}",
                      iterations=iterations, refined_with="retime", refinement=refinement)
    candidates: list[tuple[str, Trajectory, str]] = []
    notes = []
    if refinement.success:
        checked = _final_check(path, refinement, limits, fos, threshold)
        if isinstance(checked, Trajectory):
            candidates.append(("retime", checked, refinement.reason))
        else:
            notes.append(f"retime: {checked}")
    else:
        notes.append(f"retime: {refinement.reason}")
    if scaled is not None:  # uniform() checked the limits on a dense sample
        candidates.append(("scaling", scaled, why))
    else:
        notes.append(f"scaling: {why}")
    if not candidates:
        return finish(PlanStatus.INFEASIBLE, f"{name}: " + "; ".join(notes),
                      iterations=iterations, refined_with="scaling", refinement=refinement)
    method, traj, why = min(candidates, key=lambda c: c[1].duration)
    others = [f"{m} {t.duration:.4f} s" for m, t, _ in candidates if m != method] + notes
    return finish(PlanStatus.OK, f"{name}: {method}: {why}"
                  + (f" (also {'; '.join(others)})" if others else ""),
                  traj, iterations=iterations, refined_with=method, refinement=refinement)


#: Time-optimal timings by path object (weakly held: dropped with the path) and limits.
_FAST_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_FAST_LOCK = threading.Lock()


def _time_optimal_cached(path: GeometricPath, limits: JointLimits, dt: float,
                         factor: float = 1.0) -> TimingResult:
    """:func:`time_optimal` (``factor`` 1) or :func:`uniform` of ``path``, reused while
    the same path object lives.

    A cell plans the same few paths for every package; their time-optimal timing (two
    thirds of an unrefined plan's time) and the uniform scalings the scaling search
    tries (a fixed ladder and its bisections) depend on the path, the limits, ``dt``
    and the factor only. The results are immutable (read-only arrays), so sharing them
    is safe. Paths that cannot be weakly referenced are timed every time.
    """
    def timed_now() -> TimingResult:
        return (time_optimal(path, limits, dt=dt) if factor == 1.0
                else uniform(path, limits, factor, dt=dt))

    key = (limits.lower.tobytes(), limits.upper.tobytes(), limits.velocity.tobytes(),
           limits.acceleration.tobytes(), float(dt), float(factor))
    try:
        with _FAST_LOCK:
            hit = _FAST_CACHE.get(path, {}).get(key)
    except TypeError:  # not weakly referenceable
        return timed_now()
    if hit is not None:
        return hit
    timed = timed_now()
    with _FAST_LOCK:
        entries = _FAST_CACHE.setdefault(path, {})
        if len(entries) >= _CACHE_PER_PATH:  # bounded: drop the oldest entry
            entries.pop(next(iter(entries)))
        entries[key] = timed
    return timed


#: Timings kept per path (the ladder of 10 scalings and its bisections fit many times).
_CACHE_PER_PATH = 256


def _scaling_search(path: GeometricPath, limits: JointLimits, fos: FOSFunction,
                    threshold: float, dt: float, *, coarse: int = 10, refine: int = 5
                    ) -> tuple[Trajectory | None, str, int]:
    """The largest uniform limit scaling whose FOS meets ``threshold`` (a last resort).

    Scalings 1, 0.9, ... 0.1 (``coarse`` steps) are tried until one meets the threshold
    on every output sample and edge; the interval to the next faster scaling is then
    bisected ``refine`` times. FOS need not be monotone in the scaling, so only
    scalings actually checked are returned.
    """
    evals = 0
    best: Trajectory | None = None
    best_f = None
    faster = 1.0
    for f in np.linspace(1.0, 1.0 / coarse, coarse):
        timed = _time_optimal_cached(path, limits, dt, float(f))
        evals += 1
        if not timed.success:
            continue
        traj = _with_fos(timed, fos)
        if np.asarray(traj.fos).min() >= threshold:
            best, best_f = traj, float(f)
            break
        faster = float(f)
    if best is None:
        return (None, f"no uniform scaling down to {1.0 / coarse:g} meets FOS >= "
                f"{threshold:g}", evals)
    lo, hi = best_f, faster
    for _ in range(refine if hi > lo else 0):
        mid = 0.5 * (lo + hi)
        timed = _time_optimal_cached(path, limits, dt, mid)
        evals += 1
        if not timed.success:
            hi = mid
            continue
        traj = _with_fos(timed, fos)
        if np.asarray(traj.fos).min() >= threshold:
            best, lo = traj, mid
        else:
            hi = mid
    return (best, f"limits x {lo:.4g}: the largest uniform scaling found with FOS >= "
            f"{threshold:g}", evals)


def _with_fos(timed: TimingResult, fos: FOSFunction) -> Trajectory:
    """The timed trajectory with its predicted FOS attached."""
    traj = timed.trajectory
    if traj is None:  # callers check success first
        raise ValidationError(f"the timing has no trajectory: {timed.reason}")
    F = evaluate_fos(fos, traj.t, traj.q, traj.qd, traj.qdd)
    return traj.with_fos(readonly(F))


def _fos_note(traj: Trajectory, threshold: float) -> str:
    F = np.asarray(traj.fos)
    k, j = np.unravel_index(int(np.argmin(F)), F.shape)
    verdict = "meets" if F[k, j] >= threshold else "violates"
    return (f"{traj.duration:.4f} s, min FOS {F[k, j]:.4g} at t = {traj.t[k]:.3f} s on edge "
            f"{j + 1} ({verdict} the threshold {threshold:g})")


def _final_check(path: GeometricPath, res: RetimeResult | SQPResult, limits: JointLimits,
                 fos: FOSFunction, threshold: float) -> Trajectory | str:
    """Independent check of a refinement's output; the trajectory or why it fails.

    The FOS is predicted again on the output samples (not taken from the refinement),
    every sample is checked against the joint limits, for a TOPP-RA time law the
    continuous motion on a dense 1 kHz sample, and the motion the robot executes through
    the samples against the execution check (within 0.1 %).
    """
    traj = res.trajectory
    if traj is None:
        return "no trajectory"
    F = evaluate_fos(fos, traj.t, traj.q, traj.qd, traj.qdd)
    if F.min() < threshold:
        k, j = np.unravel_index(int(np.argmin(F)), F.shape)
        return (f"re-evaluated FOS {F[k, j]:.4g} < {threshold:g} at t = {traj.t[k]:.3f} s on "
                f"edge {j + 1}")
    try:
        limits.check(traj.q, traj.qd, traj.qdd, rtol=_RTOL)
    except JointLimitError as exc:
        return f"output samples exceed the joint limits: {exc}"
    if isinstance(res, RetimeResult) and res.profile is not None:
        chk = check_limits(path, res.profile, limits, times=traj.t)
        if not chk.passes(_RTOL):
            return (f"the dense 1 kHz limit check exceeds a limit by a ratio "
                    f"{chk.worst_ratio:.6g}")
    executed = check_executed(traj, limits)
    if not executed.executable:
        return f"the executed motion fails the execution check: {executed.problems[0]}"
    return Trajectory(traj.t, traj.q, traj.qd, traj.qdd, readonly(F), limits)
