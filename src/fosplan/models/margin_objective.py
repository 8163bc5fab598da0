"""The fit objective of the margin model: smooth minimum, interval loss and its start.

The margin model (:class:`~fosplan.models.margin.MarginModel`) predicts
``log FOS_{t,j} = b − φ_{t,j} · w`` with w >= 0 (φ the harm features of
:mod:`fosplan.models.margin_harm`) and the margin of experiment i as the minimum
ŷ_i = min_{t,j} log FOS_{t,j}. b and w minimise

    Σ_i d(ŷ_i, [lo_i, hi_i])^2 + ridge · |w|^2,

d the distance of ŷ_i to its label interval (0 inside, :func:`interval_residual`).
The minimum over waypoints is replaced by the smooth minimum
``−τ^-1 log Σ exp(−τ z)`` (:func:`smooth_min`), whose gradient is analytic
(:func:`margin_loss`); L-BFGS-B with the bounds w >= 0 starts from
:func:`initial_guess`, a non-negative least-squares fit on each experiment's worst row.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Final, NamedTuple

import numpy as np

from fosplan.core.checks import check_finite, check_positive
from fosplan.errors import ShapeError, ValidationError
from fosplan.models.margin_harm import N_MARGIN_FEATURES

__all__ = [
    "MarginDesign",
    "design_loss",
    "initial_guess",
    "interval_residual",
    "log_fos_bounds",
    "margin_loss",
    "smooth_min",
    "stack_design",
    "temperature",
]

logger = logging.getLogger(__name__)

# Rounds of "pick each experiment's worst row, refit by bounded least squares" of the
# initial guess.
_INIT_ROUNDS: Final = 4


def smooth_min(z: np.ndarray, softness: float) -> float:
    """Smooth minimum ``−τ^-1 log Σ exp(−τ z)`` of a vector (exact minimum for τ = inf).

    Parameters
    ----------
    z : ndarray, shape (R,)
        Values, here log FOS (R >= 1, finite).
    softness : float
        Temperature τ, in units of 1/z (> 0; ``math.inf`` for the exact minimum).

    Returns
    -------
    float
        A value in [min z − log(R) / τ, min z].
    """
    za = np.asarray(z, dtype=np.float64).ravel()
    if za.size == 0:
        raise ValidationError("smooth_min needs a non-empty vector")
    check_finite("z", za, unit="(log FOS)")
    tau = temperature(softness)
    lo = float(za.min())
    if tau == math.inf:
        return lo
    return lo - float(np.log(np.exp(-tau * (za - lo)).sum())) / tau


def temperature(softness: object) -> float:
    """Temperature τ of the smooth minimum as a float, 1/log FOS.

    Parameters
    ----------
    softness : float
        τ (> 0 and finite, or ``math.inf`` for the exact minimum).

    Returns
    -------
    float
        τ.

    Raises
    ------
    ValidationError
        When τ is not a number, not > 0, or NaN.
    """
    if isinstance(softness, (int, float, np.integer, np.floating)) and softness == math.inf:
        return math.inf
    return check_positive("softness", softness, unit="(1/log FOS)")


def interval_residual(y: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Signed distance of predictions to their label intervals: y − clip(y, lower, upper).

    Parameters
    ----------
    y, lower, upper : ndarray, shape (n,)
        Predicted log FOS and the interval bounds (±inf for censoring).

    Returns
    -------
    ndarray, shape (n,)
        0 inside the interval, > 0 above the upper bound (predicted safer than
        measured: the unsafe side), < 0 below the lower bound.
    """
    ya = np.asarray(y, dtype=np.float64)
    return ya - np.clip(ya, lower, upper)


class MarginDesign(NamedTuple):
    """Finite harm rows of all experiments, stacked.

    Attributes
    ----------
    phi : ndarray, shape (R, F)
        Harm rows of every experiment, one after the other.
    starts : ndarray of int, shape (n,)
        First row of each experiment.
    group : ndarray of int, shape (R,)
        Experiment of each row.
    lower, upper : ndarray, shape (n,)
        Label interval of each experiment's log FOS.
    """

    phi: np.ndarray
    starts: np.ndarray
    group: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


def stack_design(phi: Sequence[np.ndarray], lower: np.ndarray, upper: np.ndarray
                 ) -> MarginDesign:
    """Stack the harm rows of the experiments with their label intervals.

    Parameters
    ----------
    phi : sequence of ndarray, each shape (R_i, F)
        Finite harm rows of each experiment (R_i >= 1).
    lower, upper : ndarray, shape (n,)
        Validated label interval of each experiment's log FOS (:func:`log_fos_bounds`).

    Returns
    -------
    MarginDesign
    """
    counts = np.array([p.shape[0] for p in phi], dtype=np.intp)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)
    group = np.repeat(np.arange(len(phi), dtype=np.intp), counts)
    return MarginDesign(np.ascontiguousarray(np.concatenate(phi, axis=0)), starts, group,
                        lower, upper)


def design_loss(params: np.ndarray, d: MarginDesign, softness: float, ridge: float
                ) -> tuple[float, np.ndarray, np.ndarray]:
    """Objective, gradient and experiment log FOS on a stacked design (no checks).

    Parameters
    ----------
    params : ndarray, shape (1 + F,)
        [b, w_1, ..., w_F], log FOS and log FOS per feature unit.
    d : MarginDesign
        The stacked experiments (:func:`stack_design`).
    softness : float
        Temperature τ, 1/log FOS (> 0, or ``math.inf`` for the exact minimum).
    ridge : float
        Weight of |w|^2 (>= 0).

    Returns
    -------
    value : float
        The objective of :func:`margin_loss`.
    grad : ndarray, shape (1 + F,)
        Its gradient.
    log_fos : ndarray, shape (n,)
        The (smooth) minimum log FOS of each experiment.
    """
    b, w = params[0], params[1:]
    z = b - d.phi @ w
    zmin = np.minimum.reduceat(z, d.starts)
    gap = z - zmin[d.group]                     # >= 0, 0 at each experiment's minimum
    if softness == math.inf:
        e = (gap == 0.0).astype(np.float64)
        s = zmin
        total = np.add.reduceat(e, d.starts)
    else:
        e = np.exp(-softness * gap)
        total = np.add.reduceat(e, d.starts)      # >= 1
        s = zmin - np.log(total) / softness
    r = interval_residual(s, d.lower, d.upper)
    p = e / total[d.group]                      # softmax weights, sum 1 per experiment
    pbar = np.add.reduceat(p[:, None] * d.phi, d.starts, axis=0)   # (n, F) = -ds/dw
    value = float(r @ r + ridge * (w @ w))
    grad = np.empty_like(params)
    grad[0] = 2.0 * r.sum()
    grad[1:] = -2.0 * (pbar.T @ r) + 2.0 * ridge * w
    return value, grad, s


def margin_loss(
    params: np.ndarray, phi: Sequence[np.ndarray], lower: np.ndarray, upper: np.ndarray,
    *, softness: float, ridge: float = 0.0,
) -> tuple[float, np.ndarray]:
    """Fit objective of :class:`MarginModel` and its analytic gradient.

    ``L(b, w) = Σ_i d(s_i, [lo_i, hi_i])^2 + ridge · |w|^2`` with s_i the smooth
    minimum (:func:`smooth_min`) over the rows r of experiment i of
    ``z_r = b − φ_r · w``. With p_r the softmax weights exp(−τ z_r) / Σ exp(−τ z),
    ``ds_i/db = 1`` and ``ds_i/dw = −Σ_r p_r φ_r``.

    Parameters
    ----------
    params : ndarray, shape (1 + F,)
        [b, w_1, ..., w_F]: intercept (log FOS) and weights (log FOS per feature unit).
    phi : sequence of ndarray, each shape (R_i, F)
        Finite harm rows of each experiment (R_i >= 1), e.g. the finite rows of
        :func:`~fosplan.models.margin_harm.margin_features` reshaped to (-1, F).
    lower, upper : ndarray, shape (n,)
        Label interval of each experiment's log FOS (±inf for censoring).
    softness : float
        Temperature τ, 1/log FOS (> 0; ``math.inf``: exact minimum, a subgradient).
    ridge : float
        Weight of |w|^2 (>= 0).

    Returns
    -------
    value : float
    grad : ndarray, shape (1 + F,)
    """
    if len(phi) == 0:
        raise ValidationError("phi is empty; margin_loss needs at least one experiment")
    rows = [np.asarray(p, dtype=np.float64) for p in phi]
    f = rows[0].shape[-1] if rows[0].ndim == 2 else -1
    for i, p in enumerate(rows):
        if p.ndim != 2 or p.shape[0] < 1 or p.shape[1] != f:
            raise ShapeError.expected(f"phi[{i}]", p.shape, f"(R >= 1, {f})")
        if not np.isfinite(p).all():
            raise ValidationError(f"phi[{i}] holds NaN or infinity; pass finite rows only")
    theta = np.asarray(params, dtype=np.float64)
    if theta.shape != (1 + f,):
        raise ShapeError.expected("params", theta.shape, f"({1 + f},) = [b, w_1..w_{f}]")
    n = len(rows)
    lo, hi = log_fos_bounds(lower, upper, n)
    tau = temperature(softness)
    lam = check_positive("ridge", ridge, unit="(per squared weight)", strict=False)
    value, grad, _ = design_loss(theta, stack_design(rows, lo, hi), tau, lam)
    return value, grad


def log_fos_bounds(lower: object, upper: object, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Validated label intervals of n experiments' log FOS.

    Parameters
    ----------
    lower, upper : array_like, shape (n,)
        Bounds of each experiment's log FOS; ``lower`` finite or -inf, ``upper``
        finite or +inf, no NaN, lower <= upper.
    n : int
        Number of experiments.

    Returns
    -------
    lower, upper : ndarray, shape (n,)
        Read-only float64 copies.

    Raises
    ------
    ShapeError, ValidationError
        Naming the first offending experiment.
    """
    out = []
    for name, v in (("lower", lower), ("upper", upper)):
        try:
            a = np.array(v, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValidationError(f"{name} is not numeric: {exc}") from None
        if a.shape != (n,):
            raise ShapeError.expected(name, a.shape, f"({n},), one log FOS bound per "
                                      "experiment")
        bad = np.flatnonzero(np.isnan(a) | (a == (np.inf if name == "lower" else -np.inf)))
        if bad.size:
            i = int(bad[0])
            raise ValidationError(f"{name}[{i}] = {a[i]} (log FOS) is not a valid bound; "
                                  f"{name} must be finite or "
                                  f"{'-inf' if name == 'lower' else '+inf'}")
        a.setflags(write=False)
        out.append(a)
    lo, hi = out
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        i = int(bad[0])
        raise ValidationError(f"lower > upper for experiment {i}: [{lo[i]:g}, {hi[i]:g}] "
                              "(log FOS) is not an interval")
    return lo, hi



def initial_guess(d: MarginDesign, informative: np.ndarray) -> np.ndarray:
    """[b, w] by bounded least squares (w >= 0) of each experiment's worst row on its label.

    The target of an experiment is the midpoint of a finite interval or its finite
    bound; the worst row is first the one of largest standardized harm, then the
    minimum under the current guess, for a few rounds.

    Parameters
    ----------
    d : MarginDesign
        The stacked experiments.
    informative : ndarray of bool, shape (n,)
        Experiments with at least one finite bound.

    Returns
    -------
    ndarray, shape (1 + F,)
        [b, w_1, ..., w_F] with w >= 0.
    """
    from scipy.optimize import lsq_linear

    lo, hi = d.lower[informative], d.upper[informative]
    target = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi),
                      np.where(np.isfinite(lo), lo, hi))
    scale = d.phi.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    score = d.phi @ (1.0 / scale)                     # standardized harm, larger is worse
    idx = np.flatnonzero(informative)
    params = np.zeros(1 + N_MARGIN_FEATURES)
    for r in range(_INIT_ROUNDS):
        if r > 0:
            score = d.phi @ params[1:]                # harm under the current guess
        worst = _segment_argmax(score, d)[idx]
        a = np.hstack([np.ones((idx.size, 1)), -d.phi[worst] / scale])
        res = lsq_linear(a, target, bounds=([-np.inf] + [0.0] * N_MARGIN_FEATURES,
                                            [np.inf] * (1 + N_MARGIN_FEATURES)))
        params = np.concatenate([[res.x[0]], np.maximum(res.x[1:], 0.0) / scale])
    return params


def _segment_argmax(score: np.ndarray, d: MarginDesign) -> np.ndarray:
    """Row index (n,) of the largest ``score`` within each experiment (first on ties)."""
    top = score == np.maximum.reduceat(score, d.starts)[d.group]
    rows = np.flatnonzero(top)
    _, first = np.unique(d.group[rows], return_index=True)
    return rows[first]
