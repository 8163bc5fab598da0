"""TOPP-RA's reachability analysis as a compiled kernel, for canonical linear constraints.

TOPP-RA (H. Pham and Q.-C. Pham, "A New Approach to Time-Optimal Path Parameterization
Based on Reachability Analysis", IEEE T-RO 34(3), 2018) times a path on a grid
``s_0 < ... < s_N`` with the state ``x_i = sd(s_i)^2`` and the control ``u_i = sdd`` of
stage ``i``, ``x_{i+1} = x_i + 2 Delta_i u_i``. Every constraint of the planner is
*canonical linear*: per stage, rows ``a u + b x + c <= 0`` and bounds on ``u`` and ``x``
(joint accelerations with interpolation, joint velocities as a bound on ``x``, the FOS
cuts of :mod:`fosplan.planning.retime`). The algorithm is

1. backward, the controllable sets ``K_N = {x_end}``, ``K_i = {x : some u satisfies the
   rows of stage i and x + 2 Delta_i u lies in K_{i+1}}``;
2. forward from ``x_0``, the largest ``u_i`` that keeps ``x_{i+1}`` in ``K_{i+1}``.

toppra 0.6.10 solves each step as a two-variable linear program with Seidel's algorithm
from Python, about 20 ms for the planner's 501 grid points, and the FOS re-timing solves
up to a few dozen times per plan. Here every step is solved in one compiled loop:
``K_i`` is the projection of the stage's polygon in ``(u, x)`` onto ``x``. Its top is
found by walking down from an upper bound to the first bound at which some ``u`` is
feasible (:func:`_x_range`); where the walk is in doubt, ``u`` is eliminated outright
(every pair of a lower and an upper bound on ``u`` gives one bound on ``x``, in product
form so that rows with a small ``u`` coefficient stay well conditioned). The forward
step is a bound on ``u`` alone. About 0.5 ms per solve against toppra's 14 ms
(``make bench``, anchors).

The kernel reads the constraint parameters that toppra's own constraint objects
compute (:func:`stage_rows` assembles them as toppra's ``seidelWrapper`` does), and it
follows toppra's forward pass in its numerical details (the ``x_{i+1}`` back-off by
``1e-8`` and the retries with ``x_i`` lowered), so that both give the same path
velocities (to 1e-14 on the shipped paths with joint limits, within the tests' 1e-8
with random cuts). toppra stays the reference: ``solver_wrapper="seidel"`` in
:func:`fosplan.planning.topp.solve_rest_to_rest`. The kernel is compiled on first use
and cached on disk by numba.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numba
import numpy as np

__all__ = ["OK", "UNCONTROLLABLE", "UNKNOWN", "reachability", "stage_rows"]

logger = logging.getLogger(__name__)

#: Return states of :func:`reachability` (toppra's ``Ok``, ``FailUncontrollable``,
#: ``ErrUnknown``).
OK, UNCONTROLLABLE, UNKNOWN = 0, 1, 2

#: Bounds of ``u`` and ``x`` when no constraint bounds them (toppra's seidel wrapper).
_VAR_BOUND = 1e8
#: toppra's forward-pass back-off of ``x_{i+1}`` and of ``x_i`` on a retry (1/s^2).
_TINY = 1e-8
#: toppra's tolerance on the start state against ``K_0`` (1/s^2).
_SMALL = 1e-5
#: toppra's number of retries of one forward step.
_MAX_TRIES = 10
#: Violation of a row (in its own units) still counted as satisfied, as toppra's LP does.
_ROW_TOL = 1e-10


def stage_rows(params: list[tuple[Any, ...]], identical: list[bool], n_stages: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rows ``A u + B x + C <= 0`` and bounds per grid point, from toppra's parameters.

    Parameters
    ----------
    params : list of tuple
        Per constraint, ``compute_constraint_params(path, grid)`` of a toppra canonical
        linear constraint: ``(a, b, c, F, g, ubound, xbound)``, with ``a, b, c`` of shape
        (N+1, m), ``F`` (k, m) or (N+1, k, m), ``g`` (k,) or (N+1, k), the bounds
        (N+1, 2) or None.
    identical : list of bool
        Whether ``F`` and ``g`` of each constraint are the same at every grid point.
    n_stages : int
        ``N + 1``, the number of grid points.

    Returns
    -------
    A, B, C : ndarray, shape (N+1, R)
        The rows ``F (a u + b x + c) - g <= 0`` of every constraint, side by side.
    low, high : ndarray, shape (N+1, 2)
        Bounds on ``(u, x)`` (``+-1e8`` where nothing bounds them).
    """
    A, B, C = [], [], []
    low = np.full((n_stages, 2), -_VAR_BOUND)
    high = np.full((n_stages, 2), _VAR_BOUND)
    for (a, b, c, F, g, ubound, xbound), same in zip(params, identical, strict=True):
        if a is not None:
            if same:
                A.append(a @ F.T)
                B.append(b @ F.T)
                C.append(c @ F.T - g)
            else:
                A.append(np.einsum("ikm,im->ik", F, a))
                B.append(np.einsum("ikm,im->ik", F, b))
                C.append(np.einsum("ikm,im->ik", F, c) - g)
        if ubound is not None:
            low[:, 0] = np.maximum(low[:, 0], ubound[:, 0])
            high[:, 0] = np.minimum(high[:, 0], ubound[:, 1])
        if xbound is not None:
            low[:, 1] = np.maximum(low[:, 1], xbound[:, 0])
            high[:, 1] = np.minimum(high[:, 1], xbound[:, 1])
    if not A:
        z = np.zeros((n_stages, 0))
        return z, z.copy(), z.copy(), low, high
    return (np.ascontiguousarray(np.hstack(A), dtype=np.float64),
            np.ascontiguousarray(np.hstack(B), dtype=np.float64),
            np.ascontiguousarray(np.hstack(C), dtype=np.float64), low, high)


@numba.njit(cache=True)
def _u_bounds(ra, rb, rc, n, x):  # pragma: no cover
    """Largest lower and smallest upper bound on ``u`` of the rows at this ``x``, and rows.

    The rows with ``ra = 0`` are not looked at (the caller keeps ``x`` within their
    bounds). Returns ``(u_lo, p, u_hi, q)`` with ``p``, ``q`` the bounding rows (-1 if
    none).
    """
    u_lo, u_hi = -math.inf, math.inf
    p_lo, q_hi = -1, -1
    for k in range(n):
        a = ra[k]
        if a == 0.0:
            continue
        v = -(rb[k] * x + rc[k]) / a
        if a > 0.0:
            if v < u_hi:
                u_hi, q_hi = v, k
        elif v > u_lo:
            u_lo, p_lo = v, k
    return u_lo, p_lo, u_hi, q_hi


@numba.njit(cache=True)
def _feasible(u_lo, u_hi):  # pragma: no cover
    """``u_lo <= u_hi`` up to round-off (1e-12 of their size): in doubt, no."""
    return u_lo <= u_hi + 1e-12 * max(1.0, abs(u_lo), abs(u_hi))


@numba.njit(cache=True)
def _x_range(A, B, C, low, high, i, delta, k_lo, k_hi, ra, rb, rc, warm):  # pragma: no cover
    """Smallest and largest ``x`` of stage ``i`` from which ``K_{i+1}`` is reachable.

    ``(nan, nan)`` when the stage's polygon is empty. Lower bounds on ``u`` (rows with a
    negative ``u`` coefficient, the bound ``u >= low``, ``x + 2 delta u >= k_lo``) are
    paired with upper bounds; each pair, combined with positive weights, is a row in
    ``x`` alone, and the largest ``x`` is the smallest of their bounds (and of the rows
    in ``x`` alone). ``ra, rb, rc`` are work arrays of at least ``R + 4`` rows.

    The search for it starts from an upper bound of it (the rows in ``x`` alone, or the
    pair that bounded the previous stage, ``warm``, updated in place) and walks down:
    where no ``u`` is feasible at the current ``x``, the bounding lower and upper rows
    there form a pair whose bound lies below; where some ``u`` is feasible, the current
    bound is the largest ``x`` (every pair bound is an upper bound of it). Each step is
    one pass over the rows and lands on a pair bound, so the walk ends in a few steps on
    the same value as eliminating every pair, which is done where the walk is in doubt.
    The smallest ``x`` is ``max(0, x-only bounds)`` when some ``u`` is feasible there
    (``K_i`` is clipped at 0).
    """
    R = A.shape[1]
    x_lo, x_hi = low[i, 1], high[i, 1]
    if x_lo > x_hi:
        return math.nan, math.nan
    # the rows, the two u bounds and the two rows of the next stage's set
    n = R + 4
    for k in range(R):
        ra[k], rb[k], rc[k] = A[i, k], B[i, k], C[i, k]
    ra[R], rb[R], rc[R] = -1.0, 0.0, low[i, 0]
    ra[R + 1], rb[R + 1], rc[R + 1] = 1.0, 0.0, -high[i, 0]
    ra[R + 2], rb[R + 2], rc[R + 2] = -2.0 * delta, -1.0, k_lo
    ra[R + 3], rb[R + 3], rc[R + 3] = 2.0 * delta, 1.0, -k_hi
    infeasible = False
    for p in range(n):  # the rows in x alone
        if ra[p] == 0.0:
            bb, cc = rb[p], rc[p]
            if bb > 0.0:
                x_hi = min(x_hi, -cc / bb)
            elif bb < 0.0:
                x_lo = max(x_lo, -cc / bb)
            elif cc > _ROW_TOL:
                infeasible = True
    if infeasible:
        return math.nan, math.nan
    bottom = max(x_lo, 0.0)
    u_lo, _, u_hi, _ = _u_bounds(ra, rb, rc, n, bottom)
    if bottom <= x_hi and _feasible(u_lo, u_hi):
        top = x_hi
        p, q = warm[0], warm[1]
        if 0 <= p < n and 0 <= q < n and ra[p] < 0.0 and ra[q] > 0.0:
            bb = ra[q] * rb[p] - ra[p] * rb[q]
            if bb > 0.0:
                top = min(top, -(ra[q] * rc[p] - ra[p] * rc[q]) / bb)
        for _ in range(64):
            if top < bottom:
                break
            u_lo, p, u_hi, q = _u_bounds(ra, rb, rc, n, top)
            if _feasible(u_lo, u_hi):
                return bottom, top
            if p < 0 or q < 0:
                break
            bb = ra[q] * rb[p] - ra[p] * rb[q]
            if not bb > 0.0:
                break
            nxt = -(ra[q] * rc[p] - ra[p] * rc[q]) / bb
            if not nxt < top:
                break
            top = nxt
            warm[0], warm[1] = p, q
    # every pair
    best_p, best_q = -1, -1
    for p in range(n):
        ap = ra[p]
        if ap >= 0.0:
            continue
        # p bounds u from below; pair it with every upper bound q
        for q in range(n):
            aq = ra[q]
            if aq <= 0.0:
                continue
            bb = aq * rb[p] - ap * rb[q]
            cc = aq * rc[p] - ap * rc[q]
            if bb > 0.0:
                v = -cc / bb
                if v < x_hi:
                    x_hi = v
                    best_p, best_q = p, q
            elif bb < 0.0:
                x_lo = max(x_lo, -cc / bb)
            elif cc > _ROW_TOL * (aq - ap):
                infeasible = True
    if best_p >= 0:
        warm[0], warm[1] = best_p, best_q
    if infeasible or x_lo > x_hi + _ROW_TOL * max(1.0, abs(x_hi)):
        return math.nan, math.nan
    return min(x_lo, x_hi), x_hi


@numba.njit(cache=True)
def _u_max(A, B, C, low, high, i, delta, x, k_lo, k_hi):  # pragma: no cover
    """Largest ``u`` of stage ``i`` at state ``x`` with ``x + 2 delta u`` in ``[k_lo, k_hi]``.

    nan when no ``u`` satisfies the rows (beyond ``_ROW_TOL``).
    """
    if low[i, 1] > x or x > high[i, 1]:
        return math.nan
    u_lo, u_hi = low[i, 0], high[i, 0]
    for k in range(A.shape[1]):
        a = A[i, k]
        v = B[i, k] * x + C[i, k]
        if a > 0.0:
            u_hi = min(u_hi, -v / a)
        elif a < 0.0:
            u_lo = max(u_lo, -v / a)
        elif v > _ROW_TOL:
            return math.nan
    u_lo = max(u_lo, (k_lo - x) / (2.0 * delta))
    u_hi = min(u_hi, (k_hi - x) / (2.0 * delta))
    if u_lo > u_hi + _ROW_TOL * max(1.0, abs(u_hi)):
        return math.nan
    return u_hi


@numba.njit(cache=True)
def _reachability(A, B, C, low, high, deltas, x_start, x_end):  # pragma: no cover
    n_grid = A.shape[0]
    N = n_grid - 1
    K = np.zeros((n_grid, 2))
    xs = np.full(n_grid, math.nan)
    K[N, 0] = K[N, 1] = x_end
    n_rows = A.shape[1] + 4
    ra, rb, rc = np.empty(n_rows), np.empty(n_rows), np.empty(n_rows)
    warm = np.full(2, -1, dtype=np.int64)
    for i in range(N - 1, -1, -1):
        lo, hi = _x_range(A, B, C, low, high, i, deltas[i], K[i + 1, 0], K[i + 1, 1],
                          ra, rb, rc, warm)
        if math.isnan(lo) or math.isnan(hi):
            return xs, K, 1
        K[i, 0] = max(lo, 0.0)
        K[i, 1] = hi
    if x_start + _SMALL < K[0, 0] or K[0, 1] + _SMALL < x_start:
        return xs, K, 1
    xs[0] = x_start
    tries = 0
    i = 0
    while i < N:
        u = _u_max(A, B, C, low, high, i, deltas[i], xs[i], K[i + 1, 0], K[i + 1, 1])
        if math.isnan(u):
            if tries < _MAX_TRIES:
                xs[i] = max(xs[i] - _TINY, 0.999 * xs[i])
                tries += 1
                continue
            for k in range(i + 1, n_grid):
                xs[k] = math.nan
            return xs, K, 2
        tries = 0
        x_next = xs[i] + 2.0 * deltas[i] * u
        x_next = max(x_next - _TINY, 0.9999 * x_next)
        xs[i + 1] = min(K[i + 1, 1], max(K[i + 1, 0], x_next))
        i += 1
    return xs, K, 0


def reachability(A: np.ndarray, B: np.ndarray, C: np.ndarray, low: np.ndarray,
                 high: np.ndarray, grid: np.ndarray, *, sd_start: float = 0.0,
                 sd_end: float = 0.0) -> tuple[np.ndarray, int]:
    """Time-optimal path velocities on ``grid`` for the rows of :func:`stage_rows`.

    Parameters
    ----------
    A, B, C : ndarray, shape (N+1, R)
        Rows ``A u + B x + C <= 0`` per grid point (``u = sdd``, ``x = sd^2``, 1/s^2).
    low, high : ndarray, shape (N+1, 2)
        Bounds on ``(u, x)``.
    grid : ndarray, shape (N+1,)
        Grid points in ``s``, increasing.
    sd_start, sd_end : float, default 0
        Path velocity at the start and the end, 1/s (0 and 0: rest to rest).

    Returns
    -------
    sd : ndarray, shape (N+1,)
        Path velocities at the grid points, 1/s (nan where the solve failed).
    state : int
        :data:`OK`, :data:`UNCONTROLLABLE` (no timing meets the constraints from
        ``sd_start`` to ``sd_end``) or :data:`UNKNOWN` (the forward pass failed).
    """
    grid = np.asarray(grid, dtype=np.float64)
    xs, _, state = _reachability(np.ascontiguousarray(A), np.ascontiguousarray(B),
                                 np.ascontiguousarray(C), np.ascontiguousarray(low),
                                 np.ascontiguousarray(high), np.diff(grid),
                                 float(sd_start) ** 2, float(sd_end) ** 2)
    if state != OK:
        logger.debug("reachability: state %d", state)
    return np.sqrt(xs), int(state)
