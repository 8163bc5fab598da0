"""Synthetic training points of Model 3: the proportional function and the pseudo FOS.

The paper's Sec. IV-C: P(C) = E · (C / s) with s the mean |C_f| of each feature
(:func:`feature_scale`), and the pseudo FOS F'(C') = P(C_f*) / P(C') of a synthetic point
C', C_f* the critical point nearest to it (:func:`pseudo_fos`). Model 3
(:class:`~fosplan.models.fos.FOSModel`) is trained on the critical points (label 1) and
these points.
"""

from __future__ import annotations

import logging

import numpy as np

from fosplan.core.checks import as_array, check_positive, readonly
from fosplan.errors import ValidationError
from fosplan.models.critical import FEATURE_NAMES, N_FEATURES
from fosplan.models.fos import FOS_MAX, check_features

logger = logging.getLogger(__name__)

__all__ = ["feature_scale", "proportional", "pseudo_fos"]


def feature_scale(critical: np.ndarray) -> np.ndarray:
    """Per-feature scale s of the proportional function: the mean |C_f| of each feature.

    Parameters
    ----------
    critical : ndarray, shape (n_c, 4)
        Critical points (Eq. 7), rad, rad, N, N.

    Returns
    -------
    ndarray, shape (4,)
        s, in rad, rad, N, N; 1 for a feature that is 0 at every critical point.

    Notes
    -----
    The mean magnitude rather than the standard deviation: the axial load sits near
    m·g at every critical point, so its spread is small and dividing by it would let
    L_a dominate P(C) regardless of E.
    """
    c = as_array("critical", critical, (None, N_FEATURES))
    if c.shape[0] < 1:
        raise ValidationError("critical holds no point; the scale needs at least one")
    s = np.abs(c).mean(axis=0)
    return readonly(np.where(s > 0, s, 1.0))


def proportional(x: np.ndarray, E: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """P(C) = E · (C / s), the proportional function of Sec. IV-C.

    Parameters
    ----------
    x : ndarray, shape (..., 4)
        Feature vectors, rad, rad, N, N.
    E : ndarray, shape (4,)
        Coefficients (> 0), in :data:`FEATURE_NAMES` order.
    scale : ndarray, shape (4,)
        s of :func:`feature_scale`.

    Returns
    -------
    ndarray, shape (...)
        P, dimensionless.
    """
    xa = check_features("x", x)
    e = as_array("E", E, (N_FEATURES,))
    s = as_array("scale", scale, (N_FEATURES,))
    return (xa / s) @ e


def pseudo_fos(
    points: np.ndarray,
    critical: np.ndarray,
    E: np.ndarray,
    scale: np.ndarray,
    *,
    fos_max: float = FOS_MAX,
) -> np.ndarray:
    """Pseudo FOS F'(C') = P(C_f*) / P(C') of synthetic points (Sec. IV-C).

    C_f* is the critical point nearest to C' in the scaled feature space C / s: the
    failure state that the waypoint most resembles. F' > 1 when C' is further from
    failure than C_f* along E, < 1 beyond it.

    Parameters
    ----------
    points : ndarray, shape (M, 4)
        Synthetic points C' (finite), rad, rad, N, N.
    critical : ndarray, shape (n_c, 4)
        Critical points C_f.
    E : ndarray, shape (4,)
        Coefficients (> 0).
    scale : ndarray, shape (4,)
        s of :func:`feature_scale` (> 0).
    fos_max : float
        Cap of F' (> 0); also the value where P(C') <= 0.

    Returns
    -------
    ndarray, shape (M,)
        F' in [0, fos_max].
    """
    p = as_array("points", points, (None, N_FEATURES))
    c = as_array("critical", critical, (None, N_FEATURES))
    if c.shape[0] < 1:
        raise ValidationError("critical holds no point; the pseudo FOS needs at least one")
    e = as_array("E", E, (N_FEATURES,))
    if (e <= 0).any():
        i = int(np.argmax(e <= 0))
        raise ValidationError(f"E[{i}] ({FEATURE_NAMES[i]}) = {e[i]:g} must be > 0")
    s = as_array("scale", scale, (N_FEATURES,))
    if (s <= 0).any():
        i = int(np.argmax(s <= 0))
        raise ValidationError(f"scale[{i}] ({FEATURE_NAMES[i]}) = {s[i]:g} must be > 0")
    cap = check_positive("fos_max", fos_max, unit="(FOS)")
    ps, cs = p / s, c / s
    d2 = (np.einsum("ij,ij->i", ps, ps)[:, None] + np.einsum("ij,ij->i", cs, cs)[None, :]
          - 2.0 * ps @ cs.T)
    nearest = np.argmin(d2, axis=1)
    num = cs[nearest] @ e  # P(C_f*)
    den = ps @ e  # P(C')
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(den > 1e-12 * np.abs(num), num / den, cap)
    return np.clip(f, 0.0, cap)


