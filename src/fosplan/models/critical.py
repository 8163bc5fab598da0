"""Critical points C_f of failed transports (Eq. 7) and the trajectories near failure.

A critical point is the working stress at which a package left the gripper: the
component-wise maximum of the four Model 3 inputs over the window of length T before
the drop (Eq. 7)::

    C_f = [max θ_j(t), max A_j(t), max L_l,j(t), max L_a(t)],   t_f − T < t < t_f

with the maxima taken over the frames of the window and, for θ, A and L_l, over the
four edges j. The paper writes |t − t_f| < T; after the drop the package is no longer
held, so only frames *before* t_f are used. The four maxima may come from different
frames and edges: C_f is an upper envelope of what the grasp survived until just
before it failed, not one physical state.

The feature order is :data:`FEATURE_NAMES` everywhere in fosplan (the paper's
calibration E = [0.28, 1, 0.73, 1.04] is given in this order).
"""

from __future__ import annotations

import logging
from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np

from fosplan.core.checks import as_array, check_positive
from fosplan.errors import ShapeError, ValidationError

__all__ = [
    "FEATURE_NAMES",
    "FEATURE_UNITS",
    "N_FEATURES",
    "NearFailure",
    "critical_point",
    "near_failure",
    "waypoint_features",
]

logger = logging.getLogger(__name__)

#: Inputs of Model 3, in order: curvature θ_j (rad), oscillation amplitude A_j (rad),
#: lateral load L_l,j (N), axial load L_a (N).
FEATURE_NAMES: tuple[str, str, str, str] = ("theta", "amplitude", "lateral", "axial")
#: Units of :data:`FEATURE_NAMES`.
FEATURE_UNITS: tuple[str, str, str, str] = ("rad", "rad", "N", "N")
#: Length of a feature vector.
N_FEATURES: int = len(FEATURE_NAMES)


def _per_edge(name: str, value: object, n: int, unit: str) -> np.ndarray:
    """A (T, J) float array that may hold NaN (no measurement); ±inf counts as missing."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} is not numeric ({unit}): {exc}") from None
    if a.ndim != 2 or a.shape[0] != n:
        raise ShapeError.expected(name, a.shape, f"({n}, J)")
    return a


def waypoint_features(
    theta: np.ndarray, amplitude: np.ndarray, lateral: np.ndarray, axial: np.ndarray
) -> np.ndarray:
    """Stack the per-edge Model 3 inputs of ``T`` waypoints into one feature array.

    Parameters
    ----------
    theta : ndarray, shape (T, J)
        Curvature θ_j of each edge, rad (the predicted dynamic curvature θ̂_j).
    amplitude : ndarray, shape (T, J)
        Oscillation amplitude A_j, rad.
    lateral : ndarray, shape (T, J)
        Lateral load L_l,j toward each edge, N.
    axial : ndarray, shape (T,)
        Axial load L_a, N (the same for every edge).

    Returns
    -------
    ndarray, shape (T, J, 4)
        ``x[t, j] = [θ_j, A_j, L_l,j, L_a]`` in :data:`FEATURE_NAMES` order, the input
        of :meth:`fosplan.models.fos.FOSModel.predict`. NaN entries are passed on.
    """
    ax = np.asarray(axial, dtype=np.float64)
    if ax.ndim != 1:
        raise ShapeError.expected("axial", ax.shape, "(T,)")
    n = ax.shape[0]
    th = _per_edge("theta", theta, n, "rad")
    amp = _per_edge("amplitude", amplitude, n, "rad")
    lat = _per_edge("lateral", lateral, n, "N")
    if not th.shape == amp.shape == lat.shape:
        raise ShapeError(
            f"theta {th.shape}, amplitude {amp.shape} and lateral {lat.shape} must have "
            "one shape (T, J)"
        )
    return np.stack([th, amp, lat, np.broadcast_to(ax[:, None], th.shape)], axis=-1)


def critical_point(
    t: np.ndarray,
    theta: np.ndarray,
    amplitude: np.ndarray,
    lateral: np.ndarray,
    axial: np.ndarray,
    drop_time_s: float,
    window_s: float,
) -> np.ndarray:
    """Critical point C_f of one failed transport (Eq. 7).

    Parameters
    ----------
    t : ndarray, shape (T,)
        Frame times, s (finite, any order).
    theta : ndarray, shape (T, J)
        Curvature θ_j of each edge, rad; NaN where not measured.
    amplitude : ndarray, shape (T, J)
        Oscillation amplitude A_j of each edge, rad; NaN where not available.
    lateral : ndarray, shape (T, J)
        Lateral load L_l,j toward each edge, N.
    axial : ndarray, shape (T,)
        Axial load L_a, N.
    drop_time_s : float
        t_f, when the package left the gripper, s.
    window_s : float
        T of Eq. 7, s (> 0).

    Returns
    -------
    ndarray, shape (4,)
        ``[max θ, max A, max L_l, max L_a]`` over the frames with
        ``t_f − T < t < t_f`` (and over the edges for θ, A, L_l), in rad, rad, N, N.
        Non-finite entries (NaN, ±inf) are skipped, component by component.

    Raises
    ------
    ValidationError
        When the window holds no frame, or no finite value of some feature.
    """
    tt = as_array("t", t, (None,), unit="s")
    n = tt.shape[0]
    feats = waypoint_features(theta, amplitude, lateral, np.asarray(axial, dtype=np.float64))
    if feats.shape[0] != n:
        raise ShapeError.expected("axial", (feats.shape[0],), f"({n},) like t")
    try:
        tf = float(drop_time_s)
    except (TypeError, ValueError):
        raise ValidationError(f"drop_time_s = {drop_time_s!r} is not a number (s)") from None
    if not np.isfinite(tf):
        raise ValidationError(f"drop_time_s = {tf} s is not finite")
    win = check_positive("window_s", window_s, unit="s")
    in_window = (tt > tf - win) & (tt < tf)  # Eq. 7, before the drop only
    if not in_window.any():
        raise ValidationError(
            f"no frame in the window {tf - win:g} s < t < {tf:g} s (window_s = {win:g} s "
            f"before drop_time_s = {tf:g} s); frames span [{tt.min(initial=np.nan):g}, "
            f"{tt.max(initial=np.nan):g}] s"
        )
    window = feats[in_window]  # (k, J, 4)
    out = np.empty(N_FEATURES)
    for i, (name, unit) in enumerate(zip(FEATURE_NAMES, FEATURE_UNITS, strict=True)):
        vals = window[..., i]
        vals = vals[np.isfinite(vals)]
        if vals.size == 0:
            raise ValidationError(
                f"{name} ({unit}) has no finite value in the window {tf - win:g} s < t < "
                f"{tf:g} s ({int(in_window.sum())} frames); widen window_s = {win:g} s"
            )
        out[i] = vals.max()
    logger.debug("critical point over %d frames before t_f = %.3f s: %s",
                 int(in_window.sum()), tf, np.round(out, 4).tolist())
    return out


@dataclass(frozen=True)
class NearFailure:
    """Experiments on the boundary between success and failure (see :func:`near_failure`).

    Attributes
    ----------
    failed : ndarray of int, shape (n_f,)
        Indices of the slowest failed experiments of each boundary group: their
        critical points (Eq. 7) train Model 3. Sorted ascending, read-only.
    survived : ndarray of int, shape (n_s,)
        Indices of the fastest successful experiments of each boundary group: the
        trajectories that narrowly avoided failure (synthetic data and calibration).
        Sorted ascending, read-only.
    groups : tuple
        The boundary groups (those holding both a success and a failure), in order of
        first appearance.
    """

    failed: np.ndarray
    survived: np.ndarray
    groups: tuple[Hashable, ...]


def near_failure(
    groups: Sequence[Hashable],
    speed: np.ndarray,
    dropped: np.ndarray,
    *,
    per_group: int = 1,
) -> NearFailure:
    """Pick the experiments nearest to the success/failure boundary.

    Experiments are grouped by ``groups`` (for example one label per package and
    path) and ordered within a group by ``speed`` (any scalar that makes a
    transport more aggressive: a speed scaling, a peak acceleration). A group is a
    *boundary group* when it holds at least one success and one failure; there, a
    small change of speed changes the outcome (the paper's "critical trajectories",
    Sec. VI-B). From each boundary group this returns the ``per_group`` slowest
    failures and the ``per_group`` fastest successes. Groups where every run
    succeeded or every run failed contribute nothing.

    Parameters
    ----------
    groups : sequence of hashable, length N
        Group label of each experiment, e.g. ``("P11", "path-3")``.
    speed : ndarray, shape (N,)
        Aggressiveness of each experiment (finite; larger is faster).
    dropped : ndarray of bool, shape (N,)
        Outcome: True when the package left the gripper.
    per_group : int
        How many failures and how many successes to take per boundary group (>= 1).

    Returns
    -------
    NearFailure
        Indices into the N experiments.
    """
    labels = list(groups)
    n = len(labels)
    sp = as_array("speed", speed, (n,))
    dr = np.asarray(dropped)
    if dr.shape != (n,):
        raise ShapeError.expected("dropped", dr.shape, f"({n},) like groups")
    if dr.dtype != np.bool_:
        if not np.isin(dr, (0, 1)).all():
            raise ValidationError(f"dropped must be booleans, got values {np.unique(dr)[:5]}")
        dr = dr.astype(bool)
    if int(per_group) != per_group or per_group < 1:
        raise ValidationError(f"per_group = {per_group!r} must be an integer >= 1")
    k = int(per_group)
    members: dict[Hashable, list[int]] = {}
    try:
        for i, g in enumerate(labels):
            members.setdefault(g, []).append(i)
    except TypeError:
        raise ValidationError("every group label must be hashable (e.g. a str or tuple)") from None
    failed: list[int] = []
    survived: list[int] = []
    boundary: list[Hashable] = []
    for g, idx in members.items():
        ix = np.asarray(idx)
        f, s = ix[dr[ix]], ix[~dr[ix]]
        if f.size == 0 or s.size == 0:
            continue
        boundary.append(g)
        # Stable sorts: ties keep the input order, so the result is deterministic.
        failed.extend(f[np.argsort(sp[f], kind="stable")][:k].tolist())
        survived.extend(s[np.argsort(-sp[s], kind="stable")][:k].tolist())
    logger.info("near failure: %d of %d groups hold both outcomes; %d failures, %d "
                "successes picked", len(boundary), len(members), len(failed), len(survived))
    return NearFailure(failed=_readonly_index(failed), survived=_readonly_index(survived),
                       groups=tuple(boundary))


def _readonly_index(idx: list[int]) -> np.ndarray:
    out = np.sort(np.asarray(idx, dtype=np.int64))
    out.setflags(write=False)
    return out
