"""Model 2: envelope A of the oscillation of the edge curvatures (Eq. 4-6 of the paper).

The package swings like a driven pendulum; Model 2 predicts the envelope A(t) of the
dynamic part θ_j - θ_j^s of each edge curvature rather than its phase, so that the
predicted dynamic curvature is θ̂_j = A + θ_j^s (Sec. IV-B).

Three pieces live here:

* :func:`amplitude_envelope` measures A from a recording (Hilbert transform [20]);
* :func:`control_features` and :func:`package_features` build the inputs U and X of
  Eq. 4 (n waypoints of the TCP motion; mass, initial curvature and edge length);
* :class:`AmplitudeModel` fits the sparse map A = Ξ Θ(X, U) of Eq. 5-6 with PySINDy's
  libraries and its STLSQ optimizer. This is a *static* regression Θ(X, U) -> A (no
  time derivative is identified), so the optimizer is fitted on the library matrix.
"""

from __future__ import annotations

import logging
import re
import warnings
from collections.abc import Sequence

import numpy as np
from scipy import signal
from scipy.spatial.transform import Rotation

from fosplan.core import TcpMotion
from fosplan.core._checks import as_array, check_positive
from fosplan.errors import NotFittedError, ShapeError, ValidationError

__all__ = [
    "CONTROL_CHANNELS",
    "N_CONTROL_PER_WAYPOINT",
    "PACKAGE_FEATURE_NAMES",
    "AmplitudeModel",
    "amplitude_envelope",
    "control_feature_names",
    "control_features",
    "package_features",
]

logger = logging.getLogger(__name__)

#: Per-waypoint channels of U in Eq. 4, in order (α, β, γ: extrinsic xyz Euler angles;
#: ``d``/``dd``: first/second time derivative; ``gap``: time since the previous waypoint).
CONTROL_CHANNELS: tuple[str, ...] = (
    "x", "y", "z", "alpha", "beta", "gamma",
    "dx", "dy", "dz", "dalpha", "dbeta", "dgamma",
    "ddx", "ddy", "ddz", "ddalpha", "ddbeta", "ddgamma",
    "gap",
)
#: Values per waypoint in U (19 in Eq. 4).
N_CONTROL_PER_WAYPOINT: int = len(CONTROL_CHANNELS)
#: Columns of X in Eq. 4 (per edge j): mass (kg), θ_j(0) (rad), edge length l_j (m).
PACKAGE_FEATURE_NAMES: tuple[str, ...] = ("m", "theta0", "l")


# --------------------------------------------------------------------------- envelope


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


def _envelope_1d(d: np.ndarray, pad: int, discard: int, max_gap: int) -> np.ndarray:
    out = np.full(d.shape, np.nan)
    filled = _fill_short_gaps(d, max_gap)
    for s, e in _valid_spans(filled):
        if e - s <= 2 * discard + 1:
            continue  # too short to leave anything after discarding the edges
        seg = filled[s:e] - filled[s:e].mean()  # residual offset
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

    Returns
    -------
    ndarray, same shape as ``theta``
        A(t) >= 0, rad; NaN outside the valid spans and in their discarded ends.
    """
    fs = check_positive("fs_hz", fs_hz, unit="Hz")
    pad = round(check_positive("pad_s", pad_s, unit="s", strict=False) * fs)
    discard = round(check_positive("discard_s", discard_s, unit="s", strict=False) * fs)
    max_gap = round(check_positive("max_gap_s", max_gap_s, unit="s", strict=False) * fs)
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
    out = np.column_stack([_envelope_1d(cols[:, j], pad, discard, max_gap)
                           for j in range(cols.shape[1])])
    return out[:, 0] if d.ndim == 1 else out


# --------------------------------------------------------------------------- features


def control_feature_names(n: int) -> list[str]:
    """Names of the ``19 n`` columns of :func:`control_features`, e.g. ``"dx[0]"``.

    ``[k]`` is the waypoint: 0 the current sample, k the one ``k`` steps earlier.
    """
    return [f"{c}[{k}]" for k in range(int(n)) for c in CONTROL_CHANNELS]


def control_features(
    t: np.ndarray, tcp: TcpMotion, *, n: int = 5, step_s: float = 0.02
) -> np.ndarray:
    """Control input U of Eq. 4 at every sample: ``n`` waypoints of the TCP motion.

    Waypoint k (k = 0 .. n-1) of sample i is taken at τ_k = t_i - k ``step_s``: k = 0
    is the current sample and k increases back in time. Column block
    ``U[:, 19 k : 19 (k + 1)]`` holds, in the order of :data:`CONTROL_CHANNELS`:

    * x, y, z: TCP position, m; α, β, γ: extrinsic xyz Euler angles of the TCP
      rotation (``Rotation.as_euler("xyz")``), rad, unwrapped over time (continuous
      through ±π; undefined near gimbal lock |β| = π/2);
    * their first derivatives: ``tcp.linear_velocity`` (m/s) and the finite
      differences (:func:`numpy.gradient` on ``t``) of the unwrapped angles (rad/s; Euler
      angle rates, not the angular velocity ω);
    * their second derivatives: ``tcp.linear_acceleration`` (m/s^2) and the finite
      differences of the angle rates (rad/s^2);
    * gap: τ_k - τ_{k+1}, s, the time since the previous (earlier) waypoint.

    ``step_s`` need not be a multiple of the sample period (0.02 s at 240 Hz is 4.8
    samples): every channel is linearly interpolated in time at τ_k. Waypoints before
    the first sample are clamped to it, i.e. the starting condition is duplicated
    (Sec. VI-B of the paper); τ_{k+1} is clamped likewise, so ``gap`` is 0 for a
    duplicated waypoint and shorter than ``step_s`` for the first one after.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Sample times, s, strictly increasing.
    tcp : TcpMotion
        TCP motion at those samples (T samples).
    n : int, default 5
        Number of waypoints (>= 1).
    step_s : float, default 0.02
        Spacing of the waypoints, s (> 0).

    Returns
    -------
    ndarray, shape (T, 19 n)
        U, one row per sample; column names from :func:`control_feature_names`.
    """
    tt = as_array("t", t, (None,), unit="s")
    if not isinstance(tcp, TcpMotion):
        raise ValidationError(f"tcp must be a TcpMotion, got {type(tcp).__name__}")
    if len(tcp) != tt.shape[0]:
        raise ShapeError(f"tcp has {len(tcp)} samples but t has {tt.shape[0]}")
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValidationError(f"n = {n!r} waypoints must be an integer >= 1")
    step = check_positive("step_s", step_s, unit="s")
    if tt.shape[0] > 1 and (np.diff(tt) <= 0).any():
        raise ValidationError("t must be strictly increasing")
    ang = np.unwrap(Rotation.from_matrix(tcp.rotation).as_euler("xyz"), axis=0)
    if tt.shape[0] > 1:
        dang = np.gradient(ang, tt, axis=0)
        ddang = np.gradient(dang, tt, axis=0)
    else:
        dang = ddang = np.zeros_like(ang)
    chans = np.hstack([tcp.position, ang, tcp.linear_velocity, dang,
                       tcp.linear_acceleration, ddang])  # (T, 18)
    out = np.empty((tt.shape[0], N_CONTROL_PER_WAYPOINT * int(n)))
    last = tt.shape[0] - 1
    for k in range(int(n)):
        tau = np.maximum(tt - k * step, tt[0])
        tau_prev = np.maximum(tt - (k + 1) * step, tt[0])
        # linear interpolation of all 18 channels at tau (np.interp, vectorised)
        hi = np.clip(np.searchsorted(tt, tau, side="right"), 1, max(last, 1))
        lo = hi - 1
        if last == 0:
            vals = np.repeat(chans[:1], tt.shape[0], axis=0)
        else:
            w = ((tau - tt[lo]) / (tt[hi] - tt[lo]))[:, None]
            vals = chans[lo] * (1.0 - w) + chans[hi] * w
        c0 = N_CONTROL_PER_WAYPOINT * k
        out[:, c0:c0 + 18] = vals
        out[:, c0 + 18] = tau - tau_prev
    return out


def package_features(
    mass_kg: float | np.ndarray, theta0: np.ndarray, l_j: np.ndarray
) -> np.ndarray:
    """Package state X of Eq. 4: ``[m, θ_j(0), l_j]`` for each edge j.

    Parameters
    ----------
    mass_kg : float or ndarray
        Package mass, kg (> 0), e.g. ``observation.mass_estimate_kg``.
    theta0 : ndarray, shape (J,) or broadcastable
        Static curvature of each edge at pickup, rad.
    l_j : ndarray, shape (J,) or broadcastable
        Edge distance of each edge, m (> 0), e.g. ``spec.edge_distances_m``.

    Returns
    -------
    ndarray, shape (..., 3)
        The broadcast shape of the three inputs, with the columns of
        :data:`PACKAGE_FEATURE_NAMES` on the last axis.
    """
    try:
        m, th, ll = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64)
                                          for v in (mass_kg, theta0, l_j)))
    except ValueError:
        raise ShapeError(f"mass_kg {np.shape(mass_kg)}, theta0 {np.shape(theta0)} and l_j "
                         f"{np.shape(l_j)} do not broadcast together") from None
    for name, v, unit in (("mass_kg", m, "kg"), ("theta0", th, "rad"), ("l_j", ll, "m")):
        if not np.isfinite(v).all():
            raise ValidationError(f"{name} holds NaN or infinity ({unit})")
    if (m <= 0).any():
        raise ValidationError(f"mass_kg = {float(m.min()):g} kg must be > 0 kg")
    if (ll <= 0).any():
        raise ValidationError(f"l_j = {float(ll.min()):g} m must be > 0 m")
    return np.stack([m, th, ll], axis=-1)


# --------------------------------------------------------------------------- model


def _input_names(prefix: str, width: int) -> list[str]:
    if prefix == "x" and width == len(PACKAGE_FEATURE_NAMES):
        return list(PACKAGE_FEATURE_NAMES)
    if prefix == "u" and width > 0 and width % N_CONTROL_PER_WAYPOINT == 0:
        return control_feature_names(width // N_CONTROL_PER_WAYPOINT)
    return [f"{prefix}{i}" for i in range(width)]


class _Chain:
    """Θ = PolynomialLibrary(W) of W = base(Z): Eq. 5 literally (two PySINDy libraries)."""

    def __init__(self, base, poly) -> None:
        self.base, self.poly = base, poly

    def fit(self, z: np.ndarray) -> _Chain:
        self.base.fit(z)
        self.poly.fit(np.asarray(self.base.transform(z)))
        return self

    def get_feature_names(self, names: list[str] | None = None) -> list[str]:
        return self.poly.get_feature_names(self.base.get_feature_names(names))

    def transform(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(self.poly.transform(np.asarray(self.base.transform(z))))


class AmplitudeModel:
    """Model 2: sparse regression A = Ξ Θ(X, U) (Eq. 5-6), with PySINDy.

    Library (Eq. 5)
    ---------------
    Z = [X, U] enters in raw SI units, *not* standardised: sin of a z-score would have
    no physical meaning, and Eq. 5 applies sin to the quantities themselves. Two
    libraries, both assembled from PySINDy's:

    ``library="eq5"`` (Eq. 5 literally)
        W = [Z, sin(k Z) for k = 1..``fourier_frequencies``] (``IdentityLibrary() +
        FourierLibrary(include_cos=False)``) and Θ = ``PolynomialLibrary(degree)`` of
        W: 1, X, U, sin X, sin U and every pairwise product. With n = 5 waypoints Z
        has 98 columns and Θ about 19,500, too many to fit on a useful number of
        rows; use it with few waypoints.
    ``library="tensored"`` (default; the terms of Eq. 5 that scale with n linearly)
        A ``GeneralizedLibrary`` of 1, X and X⊗X (``PolynomialLibrary(2)`` on X); U and
        sin U (``IdentityLibrary``, ``FourierLibrary`` on U); sin X; the tensored
        products X⊗U and X⊗sin U (package state times motion, the terms through which
        mass and edge length scale the response); and, for ``degree=2``, the
        products of the current waypoint's rates and accelerations (the 12 channels
        dx..ddγ of waypoint 0) with each other, which let A grow with the size of the
        acceleration whatever its sign. U⊗U across waypoints is left out. With n = 5
        this is about 850 terms.

        Regression (Eq. 6)
    ------------------
    Each column of Θ is scaled to unit root-mean-square on the training rows before
    ``ps.STLSQ(threshold, alpha)`` is fitted on (Θ, A), so that λ compares terms of
    different units on one scale: a term is dropped when its RMS contribution to A is
    below λ (rad). Columns that are identically 0 are left out (coefficient 0).
    ``coef_`` is reported in the original units. No intercept is fitted apart from the
    library's constant term ``"1"``.

    Parameters
    ----------
    threshold : float or None, default 1e-3
        STLSQ λ, rad of RMS contribution (>= 0). ``None``: chosen from ``thresholds``
        by validation inside ``fit``: the largest λ whose mean-squared error on the
        held-out rows (``validation``, or a ``validation_fraction`` of the rows or of
        the ``groups``) is within ``selection_tolerance`` of the lowest; then refitted
        on all training rows.
    selection_tolerance : float, default 0.05
        Relative slack of that rule (>= 0; 0 picks the lowest validation MSE).
    thresholds : sequence of float, default (1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2)
        Grid for ``threshold=None``.
    alpha : float, default 0.01
        Ridge penalty of STLSQ (>= 0) per training row, on the RMS-scaled columns
        (STLSQ's ``alpha`` is ``alpha`` × rows, so the penalty does not change with
        ``max_samples``). The waypoints are 0.02 s apart, so their columns are nearly
        collinear; without the penalty STLSQ's ridge steps give large coefficients of
        opposite sign that no threshold removes (on the training campaign, 0.01
        lowered the validation MSE from 0.0118 to 0.0048 rad^2 at 56 instead of 777
        terms). STLSQ's final least-squares refit on the kept terms is unpenalised.
    library : {"tensored", "eq5"}, default "tensored"
        Library layout (above).
    degree : {1, 2}, default 2
        ``"eq5"``: degree of the polynomial over W. ``"tensored"``: 2 adds the
        products of the current waypoint's rates and accelerations.
    fourier_frequencies : int, default 1
        Harmonics k of sin(k Z) (>= 0; 0 drops the trigonometric terms).
    include_cos : bool, default False
        Add cos(k Z) as well (Eq. 5 has sin only).
    max_samples : int or None, default 10000
        Rows used by ``fit`` at most; more are subsampled without replacement
        (seeded by ``random_state``) to bound memory (the library matrix holds
        max_samples × n_terms float64 values).
    max_library_mb : float, default 1024
        ``fit`` raises ValidationError rather than build a larger library matrix.
    validation_fraction : float, default 0.2
        Held-out share for ``threshold=None``, in (0, 1).
    random_state : int or numpy.random.Generator, optional
        Seeds the subsampling and the validation split.

    Attributes
    ----------
    coef_ : ndarray, shape (n_terms,)
        Ξ in original units (rad per unit of the term).
    feature_names_ : list of str
        Names of the n_terms library terms (see :meth:`get_feature_names`).
    active_terms_ : list of str
        Names of the terms with a non-zero coefficient.
    threshold_ : float
        λ used for the final fit.
    validation_mse_ : dict or None
        Validation MSE (rad^2) per threshold when ``threshold=None``.
    n_features_x_, n_features_u_ : int
        Column counts of X and U seen in ``fit``.
    n_samples_ : int
        Rows used in the final fit.
    rmse_ : float
        Training root-mean-square error, rad.
    amplitude_max_ : float
        Largest envelope among the training rows, rad: the polynomial library
        extrapolates without bound outside the training motions, so
        :meth:`predict_clipped` limits predictions to [0, amplitude_max_].
    input_min_, input_max_ : ndarray, shape (n_features_x_ + n_features_u_,)
        Per-column range of [X, U] over the finite training rows: :meth:`predict_clipped`
        clamps its inputs to this box before evaluating the library.
    """

    def __init__(
        self,
        *,
        threshold: float | None = 1e-3,
        thresholds: Sequence[float] = (1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2),
        selection_tolerance: float = 0.05,
        alpha: float = 0.01,
        library: str = "tensored",
        degree: int = 2,
        fourier_frequencies: int = 1,
        include_cos: bool = False,
        max_samples: int | None = 10000,
        max_library_mb: float = 1024.0,
        validation_fraction: float = 0.2,
        random_state: int | np.random.Generator | None = None,
    ) -> None:
        self.threshold = threshold
        self.thresholds = thresholds
        self.selection_tolerance = selection_tolerance
        self.alpha = alpha
        self.library = library
        self.degree = degree
        self.fourier_frequencies = fourier_frequencies
        self.include_cos = include_cos
        self.max_samples = max_samples
        self.max_library_mb = max_library_mb
        self.validation_fraction = validation_fraction
        self.random_state = random_state

    # -- validation ---------------------------------------------------------------

    def _validate_params(self) -> None:
        if self.library not in ("tensored", "eq5"):
            raise ValidationError(f"library = {self.library!r}; valid: 'tensored', 'eq5'")
        if self.degree not in (1, 2):
            raise ValidationError(f"degree = {self.degree!r}; valid: 1, 2")
        f = self.fourier_frequencies
        if isinstance(f, bool) or not isinstance(f, int | np.integer) or f < 0:
            raise ValidationError(f"fourier_frequencies = {f!r} must be an integer >= 0")
        check_positive("alpha", self.alpha, unit="", strict=False)
        if self.threshold is None:
            grid = np.asarray(self.thresholds, dtype=np.float64)
            if grid.ndim != 1 or grid.size == 0 or not np.isfinite(grid).all() or (grid < 0).any():
                raise ValidationError(f"thresholds = {self.thresholds!r} must be a non-empty "
                                      "sequence of finite values >= 0 rad")
            check_positive("selection_tolerance", self.selection_tolerance, unit="",
                           strict=False)
            if not 0 < self.validation_fraction < 1:
                raise ValidationError(
                    f"validation_fraction = {self.validation_fraction:g} is outside (0, 1)")
        else:
            check_positive("threshold", self.threshold, unit="rad", strict=False)
        if self.max_samples is not None and (
                isinstance(self.max_samples, bool) or int(self.max_samples) < 1):
            raise ValidationError(f"max_samples = {self.max_samples!r} must be >= 1 or None")
        check_positive("max_library_mb", self.max_library_mb, unit="MB")

    def _check_inputs(self, x: np.ndarray, u: np.ndarray, n_x: int | None,
                      n_u: int | None) -> tuple[np.ndarray, np.ndarray]:
        xa = np.asarray(x, dtype=np.float64)
        ua = np.asarray(u, dtype=np.float64)
        if xa.ndim != 2 or (n_x is not None and xa.shape[1] != n_x):
            raise ShapeError.expected("X", xa.shape, f"(N, {n_x if n_x is not None else 'p'})"
                                      " package features [m, theta0, l] per row")
        if ua.ndim != 2 or (n_u is not None and ua.shape[1] != n_u):
            raise ShapeError.expected("U", ua.shape, f"(N, {n_u if n_u is not None else 'q'})"
                                      " control features per row")
        if xa.shape[0] != ua.shape[0]:
            raise ShapeError(f"X has {xa.shape[0]} rows but U has {ua.shape[0]}")
        for name, a in (("X", xa), ("U", ua)):
            bad = ~np.isfinite(a)
            if bad.any():
                i, j = (int(v) for v in np.argwhere(bad)[0])
                raise ValidationError(f"{name}[{i}, {j}] = {a[i, j]} is not finite "
                                      f"({int(bad.any(axis=1).sum())} bad row(s) of "
                                      f"{a.shape[0]}); drop those rows first")
        return xa, ua

    # -- library ------------------------------------------------------------------

    def _library(self, n_x: int, n_u: int):
        """The (unfitted) PySINDy library over Z = [X, U] for this configuration."""
        import pysindy as ps

        k = int(self.fourier_frequencies)
        cos = bool(self.include_cos)
        if self.library == "eq5":
            base = ps.IdentityLibrary()
            if k > 0:
                base = base + ps.FourierLibrary(n_frequencies=k, include_cos=cos)
            return _Chain(base, ps.PolynomialLibrary(degree=int(self.degree), include_bias=True))
        xs = list(range(n_x))
        us = list(range(n_x, n_x + n_u))
        # Current-waypoint rates and accelerations: columns 6..17 of the first block.
        now = [n_x + c for c in range(6, 18)] if n_u >= 18 else us
        libs = [ps.PolynomialLibrary(degree=2, include_bias=True),   # 1, X, X⊗X
                ps.IdentityLibrary(),                                # U
                ps.IdentityLibrary()]                                # X (tensor factor only)
        inputs = [xs, us, xs]
        exclude = [2]
        tensors = [[0, 1, 1]]                                        # X⊗U
        if k > 0:
            libs += [ps.FourierLibrary(n_frequencies=k, include_cos=cos),  # sin U
                     ps.FourierLibrary(n_frequencies=k, include_cos=cos)]  # sin X
            inputs += [us, xs]
            tensors = [[0, 1, 1, 0, 0], [0, 0, 1, 1, 0]]             # X⊗U, X⊗sin U
        if int(self.degree) == 2:
            libs.append(ps.PolynomialLibrary(degree=2, include_bias=False))  # u_now⊗u_now
            inputs.append(now)
            tensors = [[*row, 0] for row in tensors]
        return ps.GeneralizedLibrary(libs, tensor_array=tensors, inputs_per_library=inputs,
                                     exclude_libraries=exclude)

    def _build_library(self, z: np.ndarray, names: list[str]):
        lib = self._library(self.n_features_x_, z.shape[1] - self.n_features_x_)
        lib.fit(z[:1])
        all_names = list(lib.get_feature_names(names))
        # GeneralizedLibrary repeats a term that two sub-libraries both produce (the
        # linear u_now terms); keep the first copy of each name.
        seen: set[str] = set()
        cols = []
        for i, nm in enumerate(all_names):
            if nm not in seen:
                seen.add(nm)
                cols.append(i)
        return lib, np.asarray(cols), [all_names[i] for i in cols]

    def _theta(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(self._lib_.transform(z))[:, self._cols_]

    def _n_terms(self, n_x: int, n_u: int) -> int:
        lib = self._library(n_x, n_u)
        lib.fit(np.zeros((1, n_x + n_u)))
        return len(set(lib.get_feature_names()))

    def _compile_active(self, names: list[str], z_check: np.ndarray) -> None:
        """Evaluate the active terms directly from Z, checked against the library.

        Each PySINDy term name is a product of factors ``v``, ``v^p``, ``sin(k v)`` or
        ``cos(k v)`` of the named inputs. :meth:`predict` evaluates only the active
        terms: the distinct factors they use are computed once (a few dozen columns
        instead of the whole library) and every term is a product of a few of them.
        The compiled terms are compared with the library's own columns on
        ``z_check``; a mismatch (an unknown name pattern) falls back to the full
        library transform.
        """
        index = {n: i for i, n in enumerate(names)}
        pat = re.compile(r"(sin|cos)\((\d+) ([^\s()]+)\)|([^\s^]+)(?:\^(\d+))?")
        factors: list[tuple[int, str, int]] = []      # (input, "id" | "sin" | "cos", k)
        slot = {}
        terms: list[list[int]] = []
        ok = True
        for nm in self.active_terms_:
            cols: list[int] = []
            for m in ([] if nm == "1" else pat.finditer(nm)):
                var = m.group(3) if m.group(1) else m.group(4)
                if var not in index:
                    ok = False
                    break
                key = ((index[var], m.group(1), int(m.group(2))) if m.group(1)
                       else (index[var], "id", 1))
                if key not in slot:
                    slot[key] = len(factors) + 1   # column 0 is the constant 1
                    factors.append(key)
                cols.extend([slot[key]] * (1 if m.group(1) else int(m.group(5) or 1)))
            terms.append(cols)
        self._active_idx_ = np.flatnonzero(self.coef_)
        width = max((len(c) for c in terms), default=0)
        self._active_factor_specs_ = factors
        self._active_factors_ = np.array([c + [0] * (width - len(c)) for c in terms],
                                         dtype=np.int64).reshape(len(terms), width)
        self._active_coef_ = np.asarray(self.coef_)[self._active_idx_]
        self._active_compiled_ = ok
        if ok and z_check.size:
            fast = self._active_theta(z_check)
            full = self._theta(z_check)[:, self._active_idx_]
            ok = np.allclose(fast, full, rtol=1e-12, atol=1e-12)
        if not ok:
            logger.warning("Model 2: active terms could not be compiled; predict uses the "
                           "full library")
        self._active_compiled_ = ok

    def _active_theta(self, z: np.ndarray) -> np.ndarray:
        f = np.empty((z.shape[0], len(self._active_factor_specs_) + 1))
        f[:, 0] = 1.0
        for c, (i, fn, k) in enumerate(self._active_factor_specs_, start=1):
            v = z[:, i]
            f[:, c] = v if fn == "id" else (np.sin(k * v) if fn == "sin" else np.cos(k * v))
        if self._active_factors_.shape[1] == 0:
            return np.ones((z.shape[0], self._active_factors_.shape[0]))
        out = f[:, self._active_factors_[:, 0]]
        for s in range(1, self._active_factors_.shape[1]):
            out *= f[:, self._active_factors_[:, s]]
        return out

    def _stlsq(self, theta: np.ndarray, a: np.ndarray, lam: float) -> np.ndarray:
        import pysindy as ps

        rms = np.sqrt(np.mean(theta**2, axis=0))
        keep = rms > 1e-12 * max(float(rms.max()), 1.0)
        opt = ps.STLSQ(threshold=float(lam), alpha=float(self.alpha) * theta.shape[0])
        with warnings.catch_warnings():
            # A λ that removes every term is a legitimate point of the validation grid
            # (it scores as the zero model); say so in the log, not as a warning.
            warnings.filterwarnings("ignore", message="Sparsity parameter is too big",
                                    category=UserWarning)
            opt.fit(theta[:, keep] / rms[keep], a[:, None])
        coef = np.zeros(theta.shape[1])
        coef[keep] = np.asarray(opt.coef_).ravel() / rms[keep]
        if not coef.any():
            logger.info("Model 2: λ = %.3g removes every term", lam)
        return coef

    # -- API ----------------------------------------------------------------------

    def fit(self, X: np.ndarray, U: np.ndarray, A: np.ndarray,
            groups: np.ndarray | None = None,
            validation: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
            ) -> AmplitudeModel:
        """Fit Ξ on rows (X, U) -> A.

        Parameters
        ----------
        X : ndarray, shape (N, p)
            Package features, normally p = 3 (:func:`package_features`).
        U : ndarray, shape (N, q)
            Control features, normally q = 19 n (:func:`control_features`).
        A : ndarray, shape (N,)
            Measured envelope, rad (:func:`amplitude_envelope`). Rows where A is NaN
            (the discarded ends of the envelope, gaps) are dropped and counted in the
            log; NaN or infinity in X or U raises.
        groups : ndarray, shape (N,), optional
            Run label per row: with ``threshold=None`` the validation split holds out
            whole runs (frames of one run are strongly correlated).
        validation : tuple (X_val, U_val, A_val), optional
            Held-out rows (other experiments) on which ``threshold=None`` picks λ;
            the final fit then uses all the training rows and the held-out rows
            stay out of it. Without it, λ is picked on a split of the training rows.

        Returns
        -------
        self
        """
        self._validate_params()
        xa, ua = self._check_inputs(X, U, None, None)
        a = np.asarray(A, dtype=np.float64)
        if a.shape != (xa.shape[0],):
            raise ShapeError.expected("A", a.shape, f"({xa.shape[0]},)")
        if np.isinf(a).any():
            raise ValidationError("A holds an infinite amplitude")
        g = None
        if groups is not None:
            g = np.asarray(groups)
            if g.shape != a.shape:
                raise ShapeError.expected("groups", g.shape, f"({a.shape[0]},)")
        ok = np.isfinite(a)
        if not ok.all():
            logger.info("Model 2: dropping %d of %d rows where A is NaN", int((~ok).sum()), ok.size)
        z = np.hstack([xa, ua])[ok]
        a = a[ok]
        if z.shape[0]:
            self.input_min_, self.input_max_ = z.min(axis=0), z.max(axis=0)
        g = g[ok] if g is not None else None
        rng = np.random.default_rng(self.random_state)
        if self.max_samples is not None and a.size > int(self.max_samples):
            idx = np.sort(rng.choice(a.size, size=int(self.max_samples), replace=False))
            logger.info("Model 2: subsampling %d of %d rows (max_samples)", idx.size, a.size)
            z, a = z[idx], a[idx]
            g = g[idx] if g is not None else None
        n_terms = self._n_terms(xa.shape[1], ua.shape[1])
        mb = z.shape[0] * n_terms * 8 / 2**20
        if mb > self.max_library_mb:
            raise ValidationError(
                f"library matrix of {z.shape[0]} rows x {n_terms} terms needs {mb:.0f} MB > "
                f"max_library_mb = {self.max_library_mb:g} MB; lower max_samples, degree, "
                "fourier_frequencies or the number of waypoints")
        min_rows = 2 if self.threshold is not None else 4
        if a.size < min_rows:
            raise ValidationError(f"{a.size} finite row(s) of A; fit needs at least {min_rows}")
        names = _input_names("x", xa.shape[1]) + _input_names("u", ua.shape[1])
        self.n_features_x_, self.n_features_u_ = xa.shape[1], ua.shape[1]
        self._lib_, self._cols_, self.feature_names_ = self._build_library(z, names)
        theta = self._theta(z)

        self.validation_mse_ = None
        if self.threshold is None:
            if validation is not None:
                if len(validation) != 3:
                    raise ValidationError("validation must be a tuple (X_val, U_val, A_val)")
                xv, uv = self._check_inputs(validation[0], validation[1], xa.shape[1],
                                            ua.shape[1])
                av = np.asarray(validation[2], dtype=np.float64)
                if av.shape != (xv.shape[0],):
                    raise ShapeError.expected("A_val", av.shape, f"({xv.shape[0]},)")
                okv = np.isfinite(av)
                if not okv.any():
                    raise ValidationError("validation holds no finite amplitude")
                th_tr, a_tr = theta, a
                th_val, a_val = self._theta(np.hstack([xv, uv])[okv]), av[okv]
            else:
                val = self._split(a.size, g, rng)
                th_tr, a_tr, th_val, a_val = theta[~val], a[~val], theta[val], a[val]
            mse = {}
            for lam in np.asarray(self.thresholds, dtype=np.float64):
                c = self._stlsq(th_tr, a_tr, lam)
                mse[float(lam)] = float(np.mean((th_val @ c - a_val) ** 2))
            self.validation_mse_ = mse
            # The largest λ (sparsest model) whose validation MSE is within
            # selection_tolerance of the best: differences smaller than that are noise
            # of the split, and the sparser model generalises better (a "1-SE"-type rule).
            best = min(mse.values())
            self.threshold_ = max(k for k, v in mse.items()
                                  if v <= best * (1 + self.selection_tolerance))
            logger.info("Model 2: threshold %.3g chosen by validation (MSE %.3g rad^2)",
                        self.threshold_, mse[self.threshold_])
        else:
            self.threshold_ = float(self.threshold)
        self.coef_ = self._stlsq(theta, a, self.threshold_)
        self.active_terms_ = [n for n, c in zip(self.feature_names_, self.coef_, strict=True)
                              if c != 0]
        self.n_samples_ = int(a.size)
        self.amplitude_max_ = float(np.max(a))
        self.rmse_ = float(np.sqrt(np.mean((theta @ self.coef_ - a) ** 2)))
        self._compile_active(names, z[: min(64, z.shape[0])])
        if not self.active_terms_:
            logger.warning("Model 2: λ = %.3g removed every term; the model predicts 0 rad",
                           self.threshold_)
        logger.info("Model 2: %d of %d terms active, RMSE %.4g rad on %d rows",
                    len(self.active_terms_), len(self.coef_), self.rmse_, self.n_samples_)
        return self

    # -- persistence ----------------------------------------------------------------

    _INIT = ("threshold", "thresholds", "selection_tolerance", "alpha", "library", "degree",
             "fourier_frequencies", "include_cos", "max_samples", "max_library_mb",
             "validation_fraction")

    def to_artifact(self) -> tuple[dict, dict[str, np.ndarray]]:
        """JSON parameters and arrays from which :meth:`from_artifact` rebuilds the model.

        The library is not stored: it is rebuilt from the constructor parameters and
        the input count, and its term names must match the stored ones.
        """
        self._check_fitted()
        init = {k: getattr(self, k) for k in self._INIT}
        init["thresholds"] = [float(v) for v in init["thresholds"]]
        params = {"model": "AmplitudeModel", "init": init,
                  "n_features_x": self.n_features_x_, "n_features_u": self.n_features_u_,
                  "feature_names": list(self.feature_names_), "threshold": self.threshold_,
                  "rmse_rad": self.rmse_, "n_samples": self.n_samples_,
                  "amplitude_max_rad": self.amplitude_max_,
                  "validation_mse": (None if self.validation_mse_ is None else
                                     [[k, v] for k, v in self.validation_mse_.items()])}
        return params, {"coef": np.asarray(self.coef_, dtype=np.float64),
                        "cols": np.asarray(self._cols_, dtype=np.int64),
                        "input_min": np.asarray(self.input_min_, dtype=np.float64),
                        "input_max": np.asarray(self.input_max_, dtype=np.float64)}

    @classmethod
    def from_artifact(cls, params: dict, arrays: dict[str, np.ndarray]) -> AmplitudeModel:
        """Rebuild a fitted model from :meth:`to_artifact` output (identical predictions).

        Raises
        ------
        ArtifactError
            When a field is missing or the rebuilt library differs from the stored one.
        """
        from fosplan.errors import ArtifactError

        where = "<AmplitudeModel artifact>"
        try:
            if params.get("model") != "AmplitudeModel":
                raise ArtifactError(where, f"params describe {params.get('model')!r}, not an "
                                    "'AmplitudeModel'")
            model = cls(**dict(params["init"]))
            model._validate_params()
            n_x, n_u = int(params["n_features_x"]), int(params["n_features_u"])
            names = [str(v) for v in params["feature_names"]]
            coef = np.asarray(arrays["coef"], dtype=np.float64)
            cols = np.asarray(arrays["cols"], dtype=np.int64)
            box = (np.asarray(arrays["input_min"], dtype=np.float64),
                   np.asarray(arrays["input_max"], dtype=np.float64))
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(where, f"malformed AmplitudeModel params: {exc!r}") from None
        if coef.shape != (len(names),) or not np.isfinite(coef).all():
            raise ArtifactError(where, f"coef has shape {coef.shape}, expected ({len(names)},) "
                                "finite values")
        if any(b.shape != (n_x + n_u,) or not np.isfinite(b).all() for b in box) \
                or (box[0] > box[1]).any():
            raise ArtifactError(where, f"input_min / input_max must be finite, ordered and of "
                                f"shape ({n_x + n_u},)")
        model.input_min_, model.input_max_ = box
        model.n_features_x_, model.n_features_u_ = n_x, n_u
        inputs = _input_names("x", n_x) + _input_names("u", n_u)
        model._lib_, model._cols_, rebuilt = model._build_library(np.zeros((1, n_x + n_u)),
                                                                   inputs)
        if rebuilt != names or not np.array_equal(model._cols_, cols):
            raise ArtifactError(where, "the library rebuilt from the stored parameters differs "
                                "from the stored term names (another PySINDy version?)")
        model.feature_names_ = names
        model.coef_ = coef
        model.active_terms_ = [n for n, c in zip(names, coef, strict=True) if c != 0]
        model.threshold_ = float(params["threshold"])
        model.rmse_ = float(params["rmse_rad"])
        model.amplitude_max_ = float(params["amplitude_max_rad"])
        model.n_samples_ = int(params["n_samples"])
        vm = params.get("validation_mse")
        model.validation_mse_ = None if vm is None else {float(k): float(v) for k, v in vm}
        probe = np.random.default_rng(0).uniform(-1, 1, size=(16, n_x + n_u))
        model._compile_active(inputs, probe)
        return model

    def _split(self, n: int, g: np.ndarray | None, rng: np.random.Generator) -> np.ndarray:
        """Boolean mask of the validation rows."""
        if g is None:
            val = np.zeros(n, dtype=bool)
            val[rng.choice(n, size=max(1, round(self.validation_fraction * n)),
                           replace=False)] = True
            return val
        labels = np.unique(g)
        if labels.size < 2:
            raise ValidationError("groups holds one label; a group split needs >= 2 runs")
        k = min(labels.size - 1, max(1, round(self.validation_fraction * labels.size)))
        return np.isin(g, rng.choice(labels, size=k, replace=False))

    def _check_fitted(self) -> None:
        if not hasattr(self, "coef_"):
            raise NotFittedError("AmplitudeModel is not fitted yet; call fit(X, U, A) first")

    def get_feature_names(self) -> list[str]:
        """Names of the library terms Θ, in the order of ``coef_``."""
        self._check_fitted()
        return list(self.feature_names_)

    def predict(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Envelope Â = Ξ Θ(X, U) (Eq. 6).

        Parameters
        ----------
        X : ndarray, shape (N, n_features_x_)
            Package features.
        U : ndarray, shape (N, n_features_u_)
            Control features.

        Returns
        -------
        ndarray, shape (N,)
            Predicted envelope, rad (not clipped at 0).
        """
        self._check_fitted()
        xa, ua = self._check_inputs(X, U, self.n_features_x_, self.n_features_u_)
        z = np.hstack([xa, ua])
        if not self._active_compiled_:
            return self._theta(z) @ self.coef_
        return self._active_theta(z) @ self._active_coef_

    def predict_clipped(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """:meth:`predict` kept to the training domain: the envelope, rad, shape (N,).

        The library is polynomial and trigonometric in the raw inputs, so outside the
        box of the training rows it extrapolates without bound (on motions unlike any
        in training, e.g. poses and headings the campaign never visited, it predicts
        several radians). Each column of X and U is therefore clamped to its training
        range (``input_min_``, ``input_max_``) and the result to [0, amplitude_max_]:
        an envelope is >= 0 by definition and the largest one measured is the most the
        data support. Inside the box this equals ``clip(predict(X, U), 0, max)``.
        """
        self._check_fitted()
        xa, ua = self._check_inputs(X, U, self.n_features_x_, self.n_features_u_)
        z = np.clip(np.hstack([xa, ua]), self.input_min_, self.input_max_)
        n_x = self.n_features_x_
        return np.clip(self.predict(z[:, :n_x], z[:, n_x:]), 0.0, self.amplitude_max_)

    def score(self, X: np.ndarray, U: np.ndarray, A: np.ndarray) -> float:
        """Root-mean-square error of :meth:`predict` against ``A`` on its finite rows, rad."""
        a = np.asarray(A, dtype=np.float64)
        pred = self.predict(X, U)
        if a.shape != pred.shape:
            raise ShapeError.expected("A", a.shape, f"({pred.shape[0]},)")
        ok = np.isfinite(a)
        return float(np.sqrt(np.mean((pred[ok] - a[ok]) ** 2)))
