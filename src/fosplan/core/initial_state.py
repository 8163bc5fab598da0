"""The package's initial curvature θ_j(0): one definition for every kind of recording.

Model 1 (Eq. 3) predicts θ_j^s = θ_j(0) + κ Δα_j from the curvature the package shows
at rest right after pickup. Real MoCap runs, testbed recordings, the testbed
calibration and the ``curvature`` command all take θ_j(0) here, from the same number
of frames, so a κ fitted on one kind of recording means the same on the other.
"""

from __future__ import annotations

from typing import Final

import numpy as np

from fosplan.errors import ShapeError, ValidationError

__all__ = ["THETA0_FRAMES", "initial_curvature"]

#: Valid frames per edge from which θ_j(0) is taken: 20 frames are 83 ms at the
#: 240 Hz of the MoCap recordings, long enough to average the marker noise (about
#: 0.01-0.03 rad frame to frame on the real runs) and short enough to end before the
#: first acceleration of a transport.
THETA0_FRAMES: Final = 20


def initial_curvature(theta: np.ndarray, ok: np.ndarray | None = None, *,
                      n_frames: int = THETA0_FRAMES) -> tuple[np.ndarray, np.ndarray]:
    """θ_j(0) and its spread: median and standard deviation of the first valid frames.

    Parameters
    ----------
    theta : ndarray, shape (T, J)
        Curvature per frame and edge, rad; NaN where not measured.
    ok : ndarray of bool, shape (T, J), optional
        Frames and edges whose estimate is valid; the finite ones by default (a
        non-finite value is never used, whatever ``ok`` says).
    n_frames : int, default :data:`THETA0_FRAMES`
        Valid frames taken from the start of the recording, per edge (>= 1).

    Returns
    -------
    theta0 : ndarray, shape (J,)
        Median of the first ``n_frames`` valid values of each edge, rad; NaN for an
        edge that is never valid.
    spread : ndarray, shape (J,)
        Their sample standard deviation, rad (0 from one frame, NaN from none).
    """
    th = np.asarray(theta, dtype=np.float64)
    if th.ndim != 2:
        raise ShapeError.expected("theta", th.shape, "(T, J)")
    if isinstance(n_frames, bool) or int(n_frames) != n_frames or n_frames < 1:
        raise ValidationError(f"n_frames = {n_frames!r} must be an integer >= 1")
    valid = np.isfinite(th)
    if ok is not None:
        m = np.asarray(ok, dtype=bool)
        if m.shape != th.shape:
            raise ShapeError.expected("ok", m.shape, str(th.shape))
        valid &= m
    theta0 = np.full(th.shape[1], np.nan)
    spread = np.full(th.shape[1], np.nan)
    for j in range(th.shape[1]):
        vals = th[valid[:, j], j][: int(n_frames)]
        if vals.size:
            theta0[j] = float(np.median(vals))
            spread[j] = float(np.std(vals, ddof=1)) if vals.size > 1 else 0.0
    return theta0, spread
