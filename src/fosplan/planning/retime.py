"""FOS-constrained re-timing along a fixed path: TOPP-RA with FOS cuts (cutting planes).

The geometric path ``q(s)`` stays as it is; only the time law ``s(t)`` changes. In
TOPP-RA's variables at a path position ``s`` -- ``x = sd^2`` and ``u = sdd`` -- the
joint motion is ``qd = q'(s) sqrt(x)``, ``qdd = q''(s) x + q'(s) u``, and the TCP
acceleration is *linear* in ``(x, u)``. A predicted FOS at a sample is therefore a
function ``F(x, u)`` of two numbers (plus, through Model 2, of the recent past). The
safe set ``{F >= F*}`` contains the origin (the package held still, checked before) and
is, for the loads-driven models of the paper, star-shaped around it. It is
approximated from outside by linear *cuts* ``n_x x + n_u u <= beta`` added to TOPP-RA
as a per-stage second-order constraint, re-linearised along the iterations (Kelley's
cutting-plane method on TOPP-RA's stage LPs):

1. Start from the time-optimal trajectory (joint limits only) and predict the FOS on
   its output samples (every ``dt``, the same samples that are returned).
2. For every sample and edge with ``F < F* + band``: the gradient ``g = dF/d(x, u)`` by
   two forward differences (one model call each, perturbing every sample at once), the
   FOS at rest ``F_0`` in the same pose, and the root ``lambda*`` of ``F(lambda z) =
   F* + margin`` on the ray from rest ``z = 0`` through the sample's ``z = (x, u)``,
   from the model ``1/F(lambda z) - 1/F_0 = c lambda^p`` fitted to ``F_0``, ``F(z)``
   and the directional derivative ``g . z`` (exact for ``p = 1``, loads linear in the
   acceleration, and for ``p = 2``, the analytic test models). The cut is the tangent
   ``-g . z' <= -g . (lambda* z)``: the level line through the estimated boundary
   point. It contains the origin, so TOPP-RA stays feasible (rest to rest is always
   possible). The cut is put on the TOPP-RA stage whose interval holds the sample
   (exactly: ``x = x_i + 2 u_i (s - s_i)`` inside the interval) and, approximately, on
   the neighbouring stages up to half-way to the next sample, so that a stage between
   two output samples is constrained too; with a model that looks back ``history_s``,
   also on the stages of that window (scaled along their own ray). On the first
   iteration every sample is also probed at full acceleration and full braking,
   ``(x, +-max|sdd|)``: the switching points of a bang-bang law move when it slows
   down, and a stage that cruises now may brake in the next iterate. Cuts with nearly
   parallel normals are merged per stage (the tightest kept,
   :class:`~fosplan.planning.cuts.CutSet`).
3. Re-run TOPP-RA with all cuts so far, smooth over 8 ms and round to ``dt``, check
   the joint limits densely (1 kHz, the output samples and the motion the robot
   executes through them, with the slow-downs of
   :func:`~fosplan.planning.timing.time_optimal` if a limit is exceeded), predict the
   FOS again on the output samples. Stop when every sample and edge has ``F >= F*``.
4. *Relaxation*: cuts placed on the way can be conservative (they were linearised far
   from the boundary, or spread over a look-back window). While more than
   ``relax_slack`` of the samples of the feasible law have no active constraint (no
   joint near a limit, FOS clearly above the target), the cuts are rebuilt from scratch
   at it (their roots now lie at or beyond it) and TOPP-RA re-run with a few
   corrections; the faster law is kept only if it is feasible too (at most
   ``relax_rounds`` times). The fresh cuts at the feasible law have no look-back
   window (that conservatism is what the round removes); the corrections of an
   infeasible candidate have it, as in step 3: without it, a sample whose FOS is low
   because of the motion just before it gets cuts on its own stage only, which do not
   raise it, and the round stalls (Table V's 540 plans: 211 of 318 rounds ended below
   the threshold without it, 54 of 415 with it).

Guarantee: a SUCCESS result's FOS is the model's prediction on the returned samples
(not on the grid) and is >= ``threshold`` at every sample and edge; its joint velocity
and acceleration pass the dense check and the returned :class:`Trajectory` is checked
against the limits at every sample. Otherwise the status says why.

The cut set and the ray-root model are in :mod:`fosplan.planning.cuts`, the state of
one call (TOPP-RA solves, timed iterates, cut placement) in
:mod:`fosplan.planning.retimer`, the result types in :mod:`fosplan.planning.refinement`
(re-exported here).
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from fosplan.core.checks import check_positive, readonly
from fosplan.core.constants import PAPER_FOS_THRESHOLD
from fosplan.core.limits import JointLimits
from fosplan.core.trajectory import Trajectory
from fosplan.errors import JointLimitError, ShapeError, ValidationError
from fosplan.planning.fos import N_EDGES, FOSFunction, history_of
from fosplan.planning.limit_check import DEFAULT_CHECK_RATE_HZ
from fosplan.planning.profile import GeometricPath
from fosplan.planning.refinement import (
    RefinementOutcome,
    RefineStatus,
    RetimeIteration,
    RetimeResult,
    checked_start,
)
from fosplan.planning.retimer import Iterate, Retimer
from fosplan.planning.timing import TimingResult
from fosplan.planning.topp import SOLVERS

__all__ = [
    "DEFAULT_MAX_DURATION_S",
    "RefineStatus",
    "RefinementOutcome",
    "RetimeIteration",
    "RetimeResult",
    "retime",
]

logger = logging.getLogger(__name__)

#: Longest refined time law, s (the slowest shipped conservative scaling, ×0.1 of τ4,
#: takes 5.5 s; a law 10 times longer is a crawl, not a transport).
DEFAULT_MAX_DURATION_S = 60.0

#: Correction iterations of one relaxation round.
_RELAX_CORRECTIONS = 4


def retime(
    path: GeometricPath,
    limits: JointLimits,
    fos: FOSFunction,
    *,
    threshold: float = PAPER_FOS_THRESHOLD,
    initial: TimingResult | None = None,
    initial_fos: np.ndarray | None = None,
    margin: float = 0.002,
    band: float = 0.05,
    max_iterations: int = 20,
    relax_rounds: int = 2,
    relax_slack: float = 0.05,
    grid_points: int | None = None,
    cut_sectors: int = 2048,
    check_rate_hz: float = DEFAULT_CHECK_RATE_HZ,
    rtol: float = 1e-6,
    max_repairs: int = 5,
    max_duration_s: float = DEFAULT_MAX_DURATION_S,
    solver: str = "compiled",
    give_up_s: float = math.inf,
) -> RetimeResult:
    """Slow the time-optimal traversal of ``path`` down where the predicted FOS is too low.

    See the module docstring for the method. The path is not changed.

    Parameters
    ----------
    path : GeometricPath
        Joint path over ``s`` in [0, 1] (a :class:`~fosplan.planning.curves.JointPath`).
    limits : JointLimits
        Joint velocity (rad/s) and acceleration (rad/s^2) limits.
    fos : FOSFunction
        Predicted FOS (T, 4) of a joint trajectory.
    threshold : float, default 1.06
        Smallest FOS allowed at any sample and edge.
    initial : TimingResult, optional
        The time-optimal timing of ``path`` under ``limits`` (its grid, ``dt`` and
        samples are reused); computed with :func:`time_optimal` when omitted.
    initial_fos : ndarray, shape (T, 4), optional
        The FOS already predicted on ``initial``'s samples (saves one model call).
    margin : float, default 0.002
        Cuts aim at ``threshold + margin`` (absorbs the linearisation error, FOS).
    band : float, default 0.05
        Samples with FOS below ``threshold + margin + band`` get cuts (FOS).
    max_iterations : int, default 20
        Largest number of cut iterations (TOPP-RA solves) before giving up.
    relax_rounds : int, default 2
        Relaxation attempts once feasible (0: none).
    relax_slack : float, default 0.05
        Relax only while more than this fraction (in [0, 1]) of the samples has no
        active constraint.
    grid_points : int, optional
        TOPP-RA grid points, uniform in ``s`` (>= 3). Default: the grid of ``initial``.
    cut_sectors : int, default 2048
        Angular sectors of the cut pruning: per TOPP-RA stage, of the cuts whose normals
        fall in one sector only the tightest is kept (with many sectors only nearly
        parallel cuts merge).
    check_rate_hz, rtol, max_repairs
        The dense limit check, as in :func:`time_optimal`.
    max_duration_s : float, default ``DEFAULT_MAX_DURATION_S``
        Longest time law accepted, s: a longer one (the FOS cuts crawl where the
        package is held with almost no margin) ends the refinement NOT_CONVERGED with
        the slowest path position, instead of being sampled (its samples grow with it).
    solver : {"compiled", "seidel", "hotqpoases"}, default "compiled"
        The TOPP-RA solve of every iteration
        (:func:`~fosplan.planning.topp.solve_rest_to_rest`): the compiled reachability
        kernel, or toppra's own solver wrapper (the reference).
    give_up_s : float, default inf
        Stop the cut iterations (NOT_CONVERGED) as soon as a TOPP-RA law with cuts
        lasts longer than this, s. The cuts only slow the law down and the relaxation
        speeds it up by 24 % at most (measured over Table V's 540 plans with the demo's
        trained Model 3: 0 % in the median, 24 % on one τ2 plan, 0.744 s to 0.564 s),
        so a caller that already holds a feasible plan of duration ``D`` passes
        ``1.5 D``: the refinement stops where it can no longer win, instead of
        iterating on ever longer laws.

    Returns
    -------
    RetimeResult
        SUCCESS, INFEASIBLE (the package cannot be held at rest at some path position,
        so no slow-down can help) or NOT_CONVERGED (with the best iterate).

    Raises
    ------
    ValidationError
        Bad settings, a broken FOS function (wrong shape, NaN), an ``initial`` that
        did not succeed.
    """
    t_start = time.perf_counter()
    threshold = check_positive("threshold", threshold, unit="(FOS)")
    margin = check_positive("margin", margin, unit="(FOS)", strict=False)
    band = check_positive("band", band, unit="(FOS)", strict=False)
    relax_slack = check_positive("relax_slack", relax_slack, unit="(fraction)", strict=False)
    max_duration_s = check_positive("max_duration_s", max_duration_s, unit="s")
    if not isinstance(give_up_s, (int, float)) or isinstance(give_up_s, bool) \
            or not give_up_s > 0:  # inf allowed: no rival plan
        raise ValidationError(f"give_up_s = {give_up_s!r} s must be a number > 0 s")
    if relax_slack > 1.0:
        raise ValidationError.out_of_range("relax_slack", relax_slack, lower=0.0, upper=1.0)
    if solver not in SOLVERS:
        raise ValidationError(f"solver = {solver!r} is not one of {SOLVERS}")
    for name, value, low in (("max_iterations", max_iterations, 1),
                             ("relax_rounds", relax_rounds, 0),
                             ("cut_sectors", cut_sectors, 4),
                             ("max_repairs", max_repairs, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValidationError(f"{name} = {value!r} must be an integer >= {low}")
    initial = checked_start(path, limits, fos, initial, need_sample=True,
                            check_rate_hz=check_rate_hz, rtol=rtol, max_repairs=max_repairs)

    r = Retimer(path, limits, fos, _grid(path, initial, grid_points), dt=initial.dt,
                threshold=threshold, margin=margin, band=band, history_s=history_of(fos),
                check_rate_hz=check_rate_hz, rtol=rtol, max_repairs=max_repairs,
                sectors=cut_sectors, xs=max(float(np.max(initial.sample.sd**2)), 1e-9),
                us=max(float(np.max(np.abs(initial.sample.sdd))), 1e-9),
                max_duration_s=max_duration_s, solver=solver)
    history: list[RetimeIteration] = []

    def done(status: RefineStatus, reason: str, best: Iterate | None) -> RetimeResult:
        return _result(r, limits, status, reason, best, history, t_start)

    rest_min = float(r.f_rest.min())
    if rest_min < threshold:
        k, j = np.unravel_index(int(np.argmin(r.f_rest)), r.f_rest.shape)
        return done(RefineStatus.INFEASIBLE,
                    f"the package cannot be held even at rest at path position s = "
                    f"{r.s_rest[k]:.3g}: FOS {r.f_rest[k, j]:.4g} < {threshold:g} on edge "
                    f"{j + 1}; slowing down cannot help", None)

    # Step 1: the time-optimal trajectory and its FOS.
    first = _first_iterate(r, initial, initial_fos)
    history.append(RetimeIteration(first.duration, first.min_fos, 0, "initial"))
    if first.min_fos >= threshold:
        return done(RefineStatus.SUCCESS,
                    f"the time-optimal trajectory already has FOS >= {threshold:g} "
                    f"(min {first.min_fos:.4g})", first)

    # Steps 2 and 3: cuts until an iterate is feasible.
    target = threshold + margin
    feasible, best_bad, why = _cut_iterations(r, first, target=target, threshold=threshold,
                                              max_iterations=max_iterations, history=history,
                                              give_up_s=give_up_s)
    if feasible is None:
        return done(RefineStatus.NOT_CONVERGED, why, best_bad)

    # Step 4: relaxation.
    feasible = _relaxed(r, feasible, target=target, threshold=threshold, rounds=relax_rounds,
                        relax_slack=relax_slack, history=history)
    return done(RefineStatus.SUCCESS,
                f"FOS >= {threshold:g} at every sample and edge (min {feasible.min_fos:.4g}) "
                f"after {r.solves} TOPP-RA solves with FOS cuts: {feasible.duration:.4f} s "
                f"(time-optimal {first.duration:.4f} s, min FOS {first.min_fos:.4g})", feasible)


def _grid(path: GeometricPath, initial: TimingResult, grid_points: int | None) -> np.ndarray:
    """TOPP-RA grid points of the re-timing, shape (N,): the initial grid or a uniform one.

    Raises
    ------
    ValidationError
        ``grid_points`` is given and is not an integer >= 3.
    """
    if grid_points is None:
        return np.asarray(initial.profile.gridpoints)
    if isinstance(grid_points, bool) or not isinstance(grid_points, int) or grid_points < 3:
        raise ValidationError(f"grid_points = {grid_points!r} must be an integer >= 3")
    s0, s1 = (float(v) for v in path.path_interval)
    return np.linspace(s0, s1, grid_points)


def _first_iterate(r: Retimer, initial: TimingResult,
                   initial_fos: np.ndarray | None) -> Iterate:
    """The time-optimal timing as the first iterate, with its FOS (T, 4) predicted or given.

    Raises
    ------
    ShapeError
        ``initial_fos`` does not have one row per sample of ``initial`` and 4 columns.
    """
    if initial_fos is None:
        first_fos = r.evaluate(initial.sample)
    else:
        first_fos = np.array(initial_fos, dtype=np.float64)
        if first_fos.shape != (initial.sample.t.shape[0], N_EDGES):
            raise ShapeError.expected("initial_fos", first_fos.shape,
                                      f"({initial.sample.t.shape[0]}, {N_EDGES})")
    return Iterate(initial.profile, initial.sample, first_fos, initial.trajectory)


def _cut_iterations(r: Retimer, first: Iterate, *, target: float, threshold: float,
                    max_iterations: int, history: list[RetimeIteration],
                    give_up_s: float = math.inf) -> tuple[Iterate | None, Iterate, str]:
    """Cut iterations from ``first`` until an iterate has FOS >= ``threshold`` (steps 2-3).

    Every iteration adds cuts at the current iterate (probing the extremes on the
    first), re-runs TOPP-RA and times the result; each iterate is appended to
    ``history``.

    Returns
    -------
    feasible : Iterate or None
        The first iterate with FOS >= ``threshold``; None when there is none.
    best_bad : Iterate
        The infeasible iterate with the largest min FOS (``first`` if none is better).
    reason : str
        Why there is no feasible iterate ("" when there is one).
    """
    cuts = r.new_cuts()
    current, best_bad = first, first
    for k in range(max_iterations):
        r.add_cuts(current, cuts, target=target, extremes=k == 0)
        raw = r.solve(cuts)
        if isinstance(raw, str):
            return None, best_bad, f"TOPP-RA failed: {raw}"
        if raw.duration > give_up_s:
            return None, best_bad, (f"the law with {cuts.count} FOS cuts lasts "
                                    f"{raw.duration:.4g} s, more than give_up_s = "
                                    f"{give_up_s:.4g} s (a faster plan is at hand)")
        nxt = r.timed(raw)
        if isinstance(nxt, str):
            return None, best_bad, nxt
        history.append(RetimeIteration(nxt.duration, nxt.min_fos, cuts.count, "cut"))
        logger.debug("retime iteration %d: %.4f s, min FOS %.5f, %d cuts", r.solves,
                     nxt.duration, nxt.min_fos, cuts.count)
        current = nxt
        if nxt.min_fos >= threshold:
            return nxt, best_bad, ""
        if nxt.min_fos > best_bad.min_fos:
            best_bad = nxt
    return None, best_bad, (f"refinement did not reach FOS >= {threshold:g} within "
                            f"{max_iterations} TOPP-RA iteration(s) (best min FOS "
                            f"{best_bad.min_fos:.4g})")


def _relaxed(r: Retimer, feasible: Iterate, *, target: float, threshold: float, rounds: int,
             relax_slack: float, history: list[RetimeIteration]) -> Iterate:
    """The fastest feasible law found by relaxing the cuts at ``feasible`` (step 4).

    While the feasible law has more than ``relax_slack`` of its samples at which neither
    a joint limit nor the FOS is active (it could go faster there), the cuts are
    rebuilt at it; a faster feasible law replaces it, at most ``rounds`` times.
    """
    for _ in range(rounds):
        slack = r.slack_fraction(feasible, target)
        if slack <= relax_slack:
            break
        logger.debug("retime: %.1f %% of the samples have slack; relaxing", 100 * slack)
        cand = _relax_round(r, feasible, target=target, threshold=threshold, history=history)
        if (isinstance(cand, str) or cand.min_fos < threshold
                or cand.duration >= feasible.duration - 0.5 * r.dt):
            break
        feasible = cand
    return feasible


def _relax_round(r: Retimer, feasible: Iterate, *, target: float, threshold: float,
                 history: list[RetimeIteration]) -> Iterate | str:
    """One relaxation round: fresh cuts at ``feasible``, then a few corrections.

    The fresh cuts have no look-back window; the corrections have it (step 4 of the
    module docstring).

    Returns the last candidate (feasible or not) or why TOPP-RA or the timing failed;
    every candidate is appended to ``history``.
    """
    fresh = r.new_cuts()
    r.add_cuts(feasible, fresh, target=target, extremes=True, history=False)
    cand: Iterate | str = feasible
    for _ in range(_RELAX_CORRECTIONS + 1):
        raw = r.solve(fresh)
        cand = r.timed(raw) if not isinstance(raw, str) else raw
        if isinstance(cand, str):
            break
        history.append(RetimeIteration(cand.duration, cand.min_fos, fresh.count, "relax"))
        if cand.min_fos >= threshold:
            break
        r.add_cuts(cand, fresh, target=target)
    return cand


def _result(r: Retimer, limits: JointLimits, status: RefineStatus, reason: str,
            best: Iterate | None, history: list[RetimeIteration],
            t_start: float) -> RetimeResult:
    """The :class:`RetimeResult` of ``best``, logged.

    A SUCCESS whose output samples fail the joint limits becomes NOT_CONVERGED.
    """
    traj = None
    if best is not None:
        traj = (_to_trajectory(best, limits) if best.trajectory is None
                else best.trajectory.with_fos(readonly(best.fos)))
        if traj is None and status is RefineStatus.SUCCESS:
            status, reason = (RefineStatus.NOT_CONVERGED,
                              "the output samples exceed the joint limits")
    level = logging.DEBUG if status is RefineStatus.SUCCESS else logging.INFO
    logger.log(level, "retime: %s: %s", status.value, reason)
    return RetimeResult(status, reason, traj, None if best is None else best.profile,
                        math.nan if best is None else best.min_fos, r.solves,
                        r.evaluations, tuple(history), time.perf_counter() - t_start)


def _to_trajectory(it: Iterate, limits: JointLimits) -> Trajectory | None:
    """The samples of ``it`` as a Trajectory checked against ``limits`` (None if they fail)."""
    smp = it.sample
    try:
        return Trajectory(smp.t, smp.q, smp.qd, smp.qdd, readonly(it.fos), limits)
    except JointLimitError as exc:  # the dense check passed; kept as a result anyway
        logger.warning("retime: output samples exceed the limits: %s", exc)
        return None
