"""What the FOS-constrained planner needs of a Factor-of-Safety predictor.

The planner (:mod:`fosplan.planning.planner`) never imports the concrete FOS model
(curvature → Model 1 → Model 2 → loads → Model 3 of the paper, ``fosplan.models``): it
is written against the small protocol :class:`FOSFunction`:

``fos(t, q, qd, qdd) -> ndarray (T, 4)``
    Predicted FOS at every sample and on each of the 4 package edges. The value at a
    sample may depend on the TCP motion at that sample and, through Model 2 (the
    oscillation amplitude), on the motion over the previous ``history_s`` seconds.

Optional members refine what the planner can do with a model:

``at_rest(q[, q_reference]) -> ndarray (4,)``
    FOS of the package held still in the pose ``q``; ``q_reference``, when the method
    takes it, is the pose the package was picked up in (models that measure the tilt
    of the package from the start of the motion need it; the planner passes the path
    start). Used to tell an infeasible request ("the package cannot be held even at
    rest in the goal orientation") from one that only needs slowing down. Without it
    the planner evaluates the model on a stationary trajectory that starts in the
    path's first pose (zero joint velocity and acceleration) instead.
``history_s : float``
    How far back, s, the FOS at a sample depends on the motion (default
    :data:`DEFAULT_HISTORY_S`, the window of Model 2 in the paper). The SQP refinement
    uses it for the sparsity of its finite-difference Jacobian; the retime refinement
    spreads a slow-down over it.
``note : str``
    Something the plan's reason must say about the model (default empty), e.g. that it
    decides by another rule for this package (:func:`note_of`).
``refusal : str``
    Non-empty: the model cannot speak for this package (e.g. a package unlike any it
    was trained on), and the FOS strategies refuse it with this as the reason instead of
    planning (:func:`refusal_of`); the baselines ("fast", "uniform") add it to their
    reason.

Two analytic models whose safe sets are known in closed form, the ground truth of the
tests and benchmarks, are in :mod:`fosplan.planning.reference_fos`.
"""

from __future__ import annotations

import inspect
import logging
import numbers
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from fosplan.core import TcpMotion
from fosplan.core.checks import check_positive
from fosplan.core.constants import N_EDGES, PAPER_FOS_THRESHOLD
from fosplan.errors import ShapeError, ValidationError

__all__ = [
    "DEFAULT_HISTORY_S",
    "N_EDGES",
    "FOSFunction",
    "RestFOSFunction",
    "TcpModel",
    "evaluate_fos",
    "history_of",
    "note_of",
    "refusal_of",
    "rest_fos",
    "threshold_of",
]

logger = logging.getLogger(__name__)

#: Assumed dependence window of a model that does not declare ``history_s``, s: the
#: 0.08 s of TCP motion that Model 2 (oscillation amplitude) looks back over.
DEFAULT_HISTORY_S = 0.08

#: Spacing of the poses of a stationary evaluation (:func:`rest_fos` without
#: ``at_rest``), s: far apart so that no pose sees another in its history.
_REST_SPACING_S = 1.0


@runtime_checkable
class FOSFunction(Protocol):
    """A Factor-of-Safety predictor along a joint trajectory.

    Implementations may also provide ``at_rest(q)`` (see :class:`RestFOSFunction`), a
    float attribute ``history_s`` (s) and a float attribute ``threshold`` (the FOS the
    plan must keep, read by :func:`threshold_of`); all are optional.
    """

    def __call__(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                 qdd: np.ndarray) -> np.ndarray:
        """Predicted FOS per sample and edge.

        Parameters
        ----------
        t : ndarray, shape (T,)
            Sample times, s, strictly increasing.
        q, qd, qdd : ndarray, shape (T, 7)
            Joint positions (rad), velocities (rad/s), accelerations (rad/s^2).

        Returns
        -------
        ndarray, shape (T, 4)
            FOS (dimensionless, 1 = failure) at every sample on each package edge.
        """
        ...


@runtime_checkable
class RestFOSFunction(FOSFunction, Protocol):
    """An :class:`FOSFunction` that also knows the FOS of the package held still."""

    def at_rest(self, q: np.ndarray, q_reference: np.ndarray | None = None) -> np.ndarray:
        """FOS on each edge with the package held still in pose ``q``.

        Parameters
        ----------
        q : ndarray, shape (7,)
            Joint positions, rad.
        q_reference : ndarray, shape (7,), optional
            Pose the package was picked up in (the tilt reference). Implementations may
            omit this parameter.

        Returns
        -------
        ndarray, shape (4,)
        """
        ...


class TcpModel(Protocol):
    """What the analytic models need of a robot (``fosplan.robot.Robot``)."""

    def tcp_motion(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> TcpMotion: ...


# ------------------------------------------------------------------ helpers


def history_of(fos: FOSFunction) -> float:
    """The dependence window ``fos.history_s`` (s), or :data:`DEFAULT_HISTORY_S`.

    Raises
    ------
    ValidationError
        ``history_s`` is present but not a finite number >= 0 s.
    """
    value = getattr(fos, "history_s", None)
    if value is None:
        return DEFAULT_HISTORY_S
    return check_positive("history_s", value, unit="s", strict=False)


def threshold_of(fos: FOSFunction) -> float:
    """The threshold the FOS function carries (``fos.threshold``), or the paper's 1.06.

    A trained predictor knows the threshold it was calibrated for; the planner reads it
    from there, so the two cannot disagree.

    Raises
    ------
    ValidationError
        ``threshold`` is present but not a finite number > 0.
    """
    value = getattr(fos, "threshold", None)
    if value is None:
        return PAPER_FOS_THRESHOLD
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValidationError(f"the FOS function's threshold = {value!r} is not a number "
                              "(dimensionless FOS)")
    return check_positive("threshold", value, unit="(FOS)")


def _text_member(fos: FOSFunction, name: str) -> str:
    """``fos.<name>`` as a string ("" when absent or None).

    Raises
    ------
    ValidationError
        The member is present but not a string.
    """
    value = getattr(fos, name, None)
    if value is None:
        return ""
    if not isinstance(value, str):
        raise ValidationError(f"the FOS function's {name} = {value!r} is not a string")
    return value


def note_of(fos: FOSFunction) -> str:
    """What the FOS function asks the plan's reason to say (``fos.note``), or "".

    Raises
    ------
    ValidationError
        ``note`` is present but not a string.
    """
    return _text_member(fos, "note")


def refusal_of(fos: FOSFunction) -> str:
    """Why the FOS function cannot speak for its package (``fos.refusal``), or "".

    Raises
    ------
    ValidationError
        ``refusal`` is present but not a string.
    """
    return _text_member(fos, "refusal")


def evaluate_fos(fos: FOSFunction, t: ArrayLike, q: ArrayLike, qd: ArrayLike,
                 qdd: ArrayLike) -> np.ndarray:
    """Call ``fos`` and check what it returns.

    Parameters
    ----------
    fos : FOSFunction
    t : array_like, shape (T,)
        s.
    q, qd, qdd : array_like, shape (T, n)
        rad, rad/s, rad/s^2.

    Returns
    -------
    ndarray, shape (T, 4)
        A fresh float64 array.

    Raises
    ------
    ShapeError, ValidationError
        The model returned another shape, or NaN / infinity (a broken model is an
        error, not an infeasible plan).
    """
    t = np.asarray(t, dtype=np.float64)
    out = np.asarray(fos(t, np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64),
                         np.asarray(qdd, dtype=np.float64)), dtype=np.float64)
    if out.shape != (t.shape[0], N_EDGES):
        raise ShapeError.expected("the FOS function's result", out.shape,
                                  f"({t.shape[0]}, {N_EDGES}) (samples, edges)")
    bad = ~np.isfinite(out)
    if bad.any():
        k, j = (int(i) for i in np.argwhere(bad)[0])
        raise ValidationError(
            f"the FOS function returned {out[k, j]} at sample {k} (t = {t[k]:.6g} s), "
            f"edge {j + 1}; FOS values must be finite"
        )
    return np.array(out)


def rest_fos(fos: FOSFunction, q: ArrayLike, q_reference: ArrayLike | None = None, *,
             batch: bool = False) -> np.ndarray:
    """FOS of the package held still in each of the poses ``q``.

    Uses ``fos.at_rest`` when the model has it (passing ``q_reference`` when the
    method takes a second parameter) and ``batch`` is False; otherwise one call of
    ``fos`` on a stationary trajectory: ``q_reference`` (if given) and then the poses,
    ``_REST_SPACING_S`` apart, with zero joint velocity and acceleration, so the TCP
    does not move at any sample. ``batch=True`` is for many poses (one model call
    instead of one ``at_rest`` call per pose).

    Parameters
    ----------
    fos : FOSFunction
    q : array_like, shape (K, n)
        Poses, rad.
    q_reference : array_like, shape (n,), optional
        Pose the package was picked up in (the path start), rad.
    batch : bool, default False
        Evaluate the stationary trajectory even when the model has ``at_rest``.

    Returns
    -------
    ndarray, shape (K, 4)
    """
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    ref = None if q_reference is None else np.asarray(q_reference, dtype=np.float64)
    at_rest = getattr(fos, "at_rest", None)
    if callable(at_rest) and not batch:
        with_ref = ref is not None and _takes_two(at_rest)
        rows = []
        for k, qk in enumerate(q):
            r = np.asarray(at_rest(qk, ref) if with_ref else at_rest(qk), dtype=np.float64)
            if r.shape != (N_EDGES,):
                raise ShapeError.expected("at_rest(q)", r.shape, f"({N_EDGES},)")
            if not np.isfinite(r).all():
                raise ValidationError(f"at_rest returned non-finite FOS {r.tolist()} for pose {k}")
            rows.append(r)
        return np.array(rows)
    poses = q if ref is None else np.vstack([ref[None, :], q])
    t = _REST_SPACING_S * np.arange(poses.shape[0], dtype=np.float64)
    zero = np.zeros_like(poses)
    out = evaluate_fos(fos, t, poses, zero, zero)
    return out if ref is None else out[1:]


def _takes_two(fn: object) -> bool:
    """True when ``fn`` accepts two positional arguments."""
    try:
        sig = inspect.signature(fn)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
    try:
        sig.bind(None, None)
    except TypeError:
        return False
    return True


def causal_window_max(t: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """``max x[k]`` over samples with ``t[i] - window_s <= t[k] <= t[i]``, per sample i.

    ``x`` has shape (T,) or (T, J); the maximum is taken per column.
    """
    if window_s <= 0 or t.shape[0] < 2:
        return x.copy()
    first = np.searchsorted(t, t - window_s - 1e-12, side="left")
    width = int((np.arange(t.shape[0]) - first).max()) + 1
    # Pad the front with -inf and take the maximum over the last `width` samples,
    # masking the ones older than the window (vectorised; O(T * width)).
    pad = np.concatenate([np.full((width - 1, *x.shape[1:]), -np.inf), x])
    win = np.lib.stride_tricks.sliding_window_view(pad, width, axis=0)  # (T, ..., width)
    age = np.arange(width - 1, -1, -1)  # samples back from i, per window column
    too_old = age[None, :] > (np.arange(t.shape[0]) - first)[:, None]  # (T, width)
    mask = too_old.reshape((t.shape[0], *(1,) * (x.ndim - 1), width))
    return np.where(mask, -np.inf, win).max(axis=-1)


# ------------------------------------------------------------------ analytic models
