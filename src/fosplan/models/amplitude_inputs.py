"""The inputs of Model 2: control U and package state X of Eq. 4 of the paper.

:func:`control_features` builds U from n waypoints of the TCP motion (19 values each,
:data:`CONTROL_CHANNELS`); :func:`package_features` builds X = [m, θ_j(0), l_j] per
edge (:data:`PACKAGE_FEATURE_NAMES`). :func:`input_names` names the columns of both
for the library terms of :class:`~fosplan.models.amplitude.AmplitudeModel`.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.spatial.transform import Rotation

from fosplan.core import TcpMotion
from fosplan.core.checks import as_array, check_positive
from fosplan.errors import ShapeError, ValidationError

__all__ = [
    "CONTROL_CHANNELS",
    "N_CONTROL_PER_WAYPOINT",
    "PACKAGE_FEATURE_NAMES",
    "control_feature_names",
    "control_features",
    "input_names",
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


def input_names(prefix: str, width: int) -> list[str]:
    """Names of the ``width`` columns of X (``prefix="x"``) or U (``prefix="u"``).

    Parameters
    ----------
    prefix : {"x", "u"}
        Which input.
    width : int
        Its number of columns.

    Returns
    -------
    list of str
        :data:`PACKAGE_FEATURE_NAMES` for an X of 3 columns, the
        :func:`control_feature_names` for a U of 19 n columns, otherwise
        ``prefix`` followed by the column index (``"x0"``, ``"u1"``, ...).
    """
    if prefix == "x" and width == len(PACKAGE_FEATURE_NAMES):
        return list(PACKAGE_FEATURE_NAMES)
    if prefix == "u" and width > 0 and width % N_CONTROL_PER_WAYPOINT == 0:
        return control_feature_names(width // N_CONTROL_PER_WAYPOINT)
    return [f"{prefix}{i}" for i in range(width)]
