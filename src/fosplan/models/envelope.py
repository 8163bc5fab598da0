"""The envelope A(t) of the oscillation of the edge curvatures (Sec. IV-B, Fig. 6).

Model 2 (:class:`~fosplan.models.amplitude.AmplitudeModel`) predicts the envelope A of
the dynamic part θ_j - θ_j^s of each edge curvature rather than its phase;
:func:`amplitude_envelope` measures A from a recording by the Hilbert transform [20],
for the training rows.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy import signal

from fosplan.core.checks import check_positive
from fosplan.errors import ShapeError, ValidationError

__all__ = ["ENVELOPE_METHODS", "amplitude_envelope"]

logger = logging.getLogger(__name__)

#: Envelope estimators of :func:`amplitude_envelope`.
ENVELOPE_METHODS = ("hilbert", "peaks")


def _fill_short_gaps(x: np.ndarray, max_gap: int) -> np.ndarray:
    """Linearly interpolate interior NaN runs of at most ``max_gap`` samples (1-D)."""
    out = x.copy()
    bad = ~np.isfinite(out)
    if not bad.any() or max_gap <= 0:
        return out
    edges = np.diff(np.concatenate(([0], bad.astype(np.int8), [0])))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    idx = np.arange(len(out))
    for s, e in zip(starts, stops, strict=True):
        if s == 0 or e == len(out) or e - s > max_gap:
            continue  # leading/trailing NaN (before pickup, after a drop) or a long gap
        out[s:e] = np.interp(idx[s:e], [s - 1, e], [out[s - 1], out[e]])
    return out


def _valid_spans(x: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges [start, stop) of the runs of finite samples of ``x``."""
    ok = np.isfinite(x)
    edges = np.diff(np.concatenate(([0], ok.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _peak_envelope(seg: np.ndarray, distance: int) -> np.ndarray:
    """Linear interpolation through the local maxima of |seg| at least ``distance`` apart.

    Before the first and after the last maximum the envelope holds the nearest one.
    """
    mag = np.abs(seg)
    peaks, _ = signal.find_peaks(mag, distance=max(1, distance))
    if peaks.size == 0:
        return np.full(seg.shape, float(mag.max()) if mag.size else np.nan)
    return np.interp(np.arange(seg.size), peaks, mag[peaks])


def _envelope_1d(d: np.ndarray, pad: int, discard: int, max_gap: int,
                 method: str = "hilbert", distance: int = 1) -> np.ndarray:
    out = np.full(d.shape, np.nan)
    filled = _fill_short_gaps(d, max_gap)
    for s, e in _valid_spans(filled):
        if e - s <= 2 * discard + 1:
            continue  # too short to leave anything after discarding the edges
        seg = filled[s:e] - filled[s:e].mean()  # residual offset
        if method == "peaks":
            env = _peak_envelope(seg, distance)
        else:
            p = min(pad, e - s - 1)  # np.pad "reflect" needs pad < length
            padded = np.pad(seg, p, mode="reflect")
            env = np.abs(signal.hilbert(padded))[p : p + (e - s)]
        if discard:
            env[:discard] = np.nan
            env[-discard:] = np.nan
        out[s:e] = env
    return out


def amplitude_envelope(
    theta: np.ndarray,
    theta_static: np.ndarray | float,
    *,
    fs_hz: float = 240.0,
    pad_s: float = 0.5,
    discard_s: float = 0.1,
    max_gap_s: float = 0.05,
    method: str = "hilbert",
    max_frequency_hz: float = 6.0,
) -> np.ndarray:
    """Amplitude envelope A(t) of the dynamic curvature θ - θ^s (Sec. IV-B, Fig. 6).

    For each column, A = |H(θ - θ^s - mean)| where H is the analytic signal
    (:func:`scipy.signal.hilbert`). Edge effects are handled as follows:

    1. **Offset.** θ^s is subtracted, then the mean of the residual over each valid
       span (a Hilbert envelope of a signal with an offset measures the offset).
    2. **Gaps.** Interior NaN runs of at most ``max_gap_s`` (brief occlusions of a
       marker) are filled by linear interpolation in time before the transform, and
       the envelope is reported there. Longer gaps, and NaN at the start or end (no
       curvature before pickup, every frame from a drop on), split the signal into
       valid spans that are transformed separately; A is NaN outside them.
    3. **Padding.** Each span is reflect-padded by ``pad_s`` at both ends (less when the
       span is shorter) so that the FFT's implicit periodic continuation does not join
       the two ends (even reflection, numpy ``mode="reflect"``; an odd reflection
       shifts the padding by twice the end value when the span does not end at a
       zero crossing).
    4. **Discard.** The first and last ``discard_s`` of each span are still biased by
       the ends and are set to NaN; spans no longer than 2 ``discard_s`` are all NaN.

    ``method="peaks"`` replaces step 3 by the peak-interpolated envelope: the local
    maxima of |θ - θ^s - mean| at least 1 / (2 ``max_frequency_hz``) apart, joined by
    straight lines (held flat before the first and after the last). It needs no
    padding, but it rides on the largest excursion of every half period, so broadband
    marker noise raises it more than it raises the Hilbert envelope.

    Accuracy: for a 3 Hz sine decaying with τ = 1.5 s on an offset, A is within 5 % of
    the initial amplitude from 0.5 s after the start to 0.5 s before the end (the
    ripple left by the non-zero mean of a decaying oscillation; tested).

    Parameters
    ----------
    theta : ndarray, shape (T,) or (T, J)
        Measured curvature, rad, sampled at ``fs_hz``; NaN where not measured.
    theta_static : float or ndarray broadcastable to ``theta``
        Static curvature θ^s, rad (e.g. Model 1's prediction, shape (T, J) or (J,)).
    fs_hz : float, default 240
        Sampling rate, Hz.
    pad_s : float, default 0.5
        Reflect padding at both ends of each valid span, s (>= 0).
    discard_s : float, default 0.1
        Length marked NaN at both ends of each valid span, s (>= 0).
    max_gap_s : float, default 0.05
        Longest interior NaN gap that is interpolated, s (>= 0).
    method : {"hilbert", "peaks"}, default "hilbert"
        Hilbert envelope, or peak-interpolated envelope.
    max_frequency_hz : float, default 6
        ``"peaks"``: highest oscillation frequency resolved, Hz (peaks closer than half
        its period are merged).

    Returns
    -------
    ndarray, same shape as ``theta``
        A(t) >= 0, rad; NaN outside the valid spans and in their discarded ends.
    """
    fs = check_positive("fs_hz", fs_hz, unit="Hz")
    pad = round(check_positive("pad_s", pad_s, unit="s", strict=False) * fs)
    discard = round(check_positive("discard_s", discard_s, unit="s", strict=False) * fs)
    max_gap = round(check_positive("max_gap_s", max_gap_s, unit="s", strict=False) * fs)
    if method not in ENVELOPE_METHODS:
        raise ValidationError(f"method = {method!r}; valid: 'hilbert', 'peaks'")
    distance = round(fs / (2.0 * check_positive("max_frequency_hz", max_frequency_hz,
                                                 unit="Hz")))
    th = np.asarray(theta, dtype=np.float64)
    if th.ndim not in (1, 2) or th.shape[0] < 1:
        raise ShapeError.expected("theta", th.shape, "(T,) or (T, J)")
    if np.isinf(th).any():
        raise ValidationError("theta holds an infinite curvature (use NaN for a missing one)")
    ths = np.asarray(theta_static, dtype=np.float64)
    try:
        d = th - ths
    except ValueError:
        raise ShapeError(f"theta_static of shape {ths.shape} does not broadcast against "
                         f"theta {th.shape}") from None
    if d.shape != th.shape:
        raise ShapeError(f"theta_static of shape {ths.shape} would broadcast theta "
                         f"{th.shape} to {d.shape}")
    if not np.isfinite(ths).all():
        raise ValidationError("theta_static holds NaN or infinity")
    cols = d[:, None] if d.ndim == 1 else d
    out = np.column_stack([_envelope_1d(cols[:, j], pad, discard, max_gap, method, distance)
                           for j in range(cols.shape[1])])
    return out[:, 0] if d.ndim == 1 else out
