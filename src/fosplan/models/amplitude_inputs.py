"""The inputs of Model 2: control U and package state X of Eq. 4 of the paper.

:func:`control_features` builds U from n waypoints of the TCP motion, in one of two
feature sets (:data:`CONTROL_FEATURES`):

``"paper"``
    Eq. 4 exactly: pose, its first and second derivatives and the waypoint gap, 19
    values per waypoint (:data:`CONTROL_CHANNELS`), in the world (base) frame.
``"inertial"``
    The package's inertial load history in the tool frame, 12 values per waypoint
    (:data:`INERTIAL_CHANNELS`): the specific force R^T (a - g) (what an
    accelerometer on the tool reads: gravity and the inertial load per unit mass
    that bend the package), the angular velocity and the angular acceleration, each
    with its magnitude (|a| without gravity). The envelope responds to the load the
    package feels, not to where in the workspace the tool is, so these carry over
    between cells and workspaces; the default history of 8 waypoints 0.05 s apart
    spans 0.35 s, one swing period of the real recordings (about 3 Hz).

:func:`package_features` builds X = [m, θ_j(0), l_j] per edge
(:data:`PACKAGE_FEATURE_NAMES`). :func:`input_names` names the columns of both for the
library terms of :class:`~fosplan.models.amplitude.AmplitudeModel`.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.spatial.transform import Rotation

from fosplan.core import TcpMotion
from fosplan.core.checks import as_array, check_positive, kernel_input
from fosplan.core.compiled import NUMBA_AVAILABLE
from fosplan.core.constants import GRAVITY_BASE
from fosplan.errors import ShapeError, ValidationError

__all__ = [
    "CONTROL_CHANNELS",
    "CONTROL_FEATURES",
    "INERTIAL_CHANNELS",
    "INERTIAL_HISTORY",
    "N_CONTROL_PER_WAYPOINT",
    "PACKAGE_FEATURE_NAMES",
    "channels_of",
    "check_control_inputs",
    "control_feature_names",
    "control_features",
    "default_history",
    "input_names",
    "now_columns",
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
#: Per-waypoint channels of the ``"inertial"`` set, in order, all in the tool frame:
#: specific force f = R^T (a - g) (m/s^2) and |a| (m/s^2, without gravity); angular
#: velocity (rad/s) and its magnitude; angular acceleration (rad/s^2) and its magnitude.
INERTIAL_CHANNELS: tuple[str, ...] = (
    "fx", "fy", "fz", "a_norm",
    "wx", "wy", "wz", "w_norm",
    "dwx", "dwy", "dwz", "dw_norm",
)
# Whether the compiled U (fosplan.models.fos_kernels) can run.
_COMPILED = NUMBA_AVAILABLE
#: Control feature sets of Model 2.
CONTROL_FEATURES: tuple[str, ...] = ("paper", "inertial")
#: Default history of the ``"inertial"`` set: (waypoints, spacing in s), 0.35 s.
INERTIAL_HISTORY: tuple[int, float] = (8, 0.05)
#: The current waypoint's channels that the ``"tensored"`` library multiplies with each
#: other (slice of block 0): the rates and accelerations of Eq. 4, all inertial ones.
_NOW_CHANNELS: dict[str, slice] = {"paper": slice(6, 18), "inertial": slice(0, 12)}


def channels_of(features: str) -> tuple[str, ...]:
    """Per-waypoint channel names of a control feature set (:data:`CONTROL_FEATURES`)."""
    if features == "paper":
        return CONTROL_CHANNELS
    if features == "inertial":
        return INERTIAL_CHANNELS
    raise ValidationError(f"features = {features!r}; valid: "
                          f"{', '.join(map(repr, CONTROL_FEATURES))}")


def default_history(features: str) -> tuple[int, float]:
    """Default (waypoints, spacing in s) of a feature set: Eq. 4's 5 x 0.02 s, or
    :data:`INERTIAL_HISTORY`."""
    channels_of(features)
    return (5, 0.02) if features == "paper" else INERTIAL_HISTORY


def now_columns(features: str) -> slice:
    """Columns of U's first waypoint block that are rates and accelerations."""
    channels_of(features)
    return _NOW_CHANNELS[features]
#: Columns of X in Eq. 4 (per edge j): mass (kg), θ_j(0) (rad), edge length l_j (m).
PACKAGE_FEATURE_NAMES: tuple[str, ...] = ("m", "theta0", "l")


def control_feature_names(n: int, features: str = "paper") -> list[str]:
    """Names of the columns of :func:`control_features`, e.g. ``"dx[0]"``.

    ``[k]`` is the waypoint: 0 the current sample, k the one ``k`` steps earlier.
    """
    return [f"{c}[{k}]" for k in range(int(n)) for c in channels_of(features)]


def _at_waypoints(tt: np.ndarray, chans: np.ndarray, n: int, step: float,
                  gap: bool) -> np.ndarray:
    """Channels linearly interpolated at τ_k = t - k step (clamped to t[0]), k < n."""
    width = chans.shape[1] + int(gap)
    out = np.empty((tt.shape[0], width * n))
    last = tt.shape[0] - 1
    for k in range(n):
        tau = np.maximum(tt - k * step, tt[0])
        hi = np.clip(np.searchsorted(tt, tau, side="right"), 1, max(last, 1))
        lo = hi - 1
        if last == 0:
            vals = np.repeat(chans[:1], tt.shape[0], axis=0)
        else:
            w = ((tau - tt[lo]) / (tt[hi] - tt[lo]))[:, None]
            vals = chans[lo] * (1.0 - w) + chans[hi] * w
        c0 = width * k
        out[:, c0:c0 + chans.shape[1]] = vals
        if gap:
            out[:, c0 + chans.shape[1]] = tau - np.maximum(tt - (k + 1) * step, tt[0])
    return out


def _inertial_channels(tcp: TcpMotion, gravity: np.ndarray) -> np.ndarray:
    """The 12 :data:`INERTIAL_CHANNELS` per sample, shape (T, 12)."""
    rt = np.transpose(tcp.rotation, (0, 2, 1))            # base -> tool
    acc = tcp.linear_acceleration
    f = np.einsum("tij,tj->ti", rt, acc - gravity)
    w = np.einsum("tij,tj->ti", rt, tcp.angular_velocity)
    dw = np.einsum("tij,tj->ti", rt, tcp.angular_acceleration)
    norm = np.linalg.norm
    return np.hstack([f, norm(acc, axis=1)[:, None], w, norm(w, axis=1)[:, None],
                      dw, norm(dw, axis=1)[:, None]])


def control_features(
    t: np.ndarray, tcp: TcpMotion, *, n: int = 5, step_s: float = 0.02,
    features: str = "paper", gravity: np.ndarray | tuple[float, float, float] = GRAVITY_BASE,
) -> np.ndarray:
    """Control input U at every sample: ``n`` waypoints of the TCP motion.

    ``features="inertial"`` gives the tool-frame load history of the module docstring:
    12 columns per waypoint (:data:`INERTIAL_CHANNELS`), interpolated and clamped
    like the paper's set below, without the gap channel (the waypoints are evenly
    spaced). ``gravity`` is the gravity vector of the frame ``tcp`` is expressed in,
    m/s^2 (the base frame, z up, by default; ``(0, -9.80665, 0)`` for a y-up MoCap
    world). The rest of this docstring describes ``features="paper"``, Eq. 4:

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

    features : {"paper", "inertial"}, default "paper"
        Control feature set (:data:`CONTROL_FEATURES`).
    gravity : array_like, shape (3,), default :data:`~fosplan.core.constants.GRAVITY_BASE`
        Gravity in the frame of ``tcp``, m/s^2 (``"inertial"`` only).

    Returns
    -------
    ndarray, shape (T, 19 n) or (T, 12 n)
        U, one row per sample; column names from :func:`control_feature_names`.

    Notes
    -----
    The ``"paper"`` set is computed by the compiled
    :func:`fosplan.models.fos_kernels.paper_control`, which follows scipy's Euler angles,
    ``numpy.unwrap`` and ``numpy.gradient`` operation for operation; at a gimbal lock the
    numpy and scipy reference computes it (and scipy warns).
    """
    if not isinstance(tcp, TcpMotion):
        raise ValidationError(f"tcp must be a TcpMotion, got {type(tcp).__name__}")
    tt, step = check_control_inputs(t, len(tcp), n, step_s)
    g = np.asarray(gravity, dtype=np.float64)
    if g.shape != (3,) or not np.isfinite(g).all():
        raise ShapeError.expected("gravity", g.shape, "(3,) finite, m/s^2")
    if channels_of(features) is INERTIAL_CHANNELS:
        return _at_waypoints(tt, _inertial_channels(tcp, g), int(n), step, gap=False)
    return _paper_control(tt, tcp, int(n), step)


def check_control_inputs(t: np.ndarray, n_samples: int, n: int, step_s: float
                         ) -> tuple[np.ndarray, float]:
    """The checks of :func:`control_features` on its times and history.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Sample times, s, strictly increasing.
    n_samples : int
        Samples of the TCP motion (must be T).
    n : int
        Waypoints (>= 1).
    step_s : float
        Their spacing, s (> 0).

    Returns
    -------
    tt : ndarray, shape (T,)
        ``t`` as a read-only float64 array.
    step : float
        ``step_s``.
    """
    tt = as_array("t", t, (None,), unit="s")
    if n_samples != tt.shape[0]:
        raise ShapeError(f"tcp has {n_samples} samples but t has {tt.shape[0]}")
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValidationError(f"n = {n!r} waypoints must be an integer >= 1")
    step = check_positive("step_s", step_s, unit="s")
    if tt.shape[0] > 1 and (np.diff(tt) <= 0).any():
        raise ValidationError("t must be strictly increasing")
    return tt, step


def _paper_control(tt: np.ndarray, tcp: TcpMotion, n: int, step: float) -> np.ndarray:
    """U of the ``"paper"`` set by :func:`fosplan.models.fos_kernels.paper_control`; at a
    gimbal lock of the Euler angles (scipy warns there), or without numba, by the
    reference."""
    if not _COMPILED:
        return _paper_control_reference(tt, tcp, n, step)
    from fosplan.models.fos_kernels import paper_control

    ki = kernel_input  # read-only arrays and every argument given: one compiled variant
    u, singular = paper_control(ki(tt), ki(tcp.position), ki(tcp.rotation),
                                ki(tcp.linear_velocity), ki(tcp.linear_acceleration), n,
                                step, False)
    if singular:
        return _paper_control_reference(tt, tcp, n, step)
    return u


def _paper_control_reference(tt: np.ndarray, tcp: TcpMotion, n: int, step: float
                             ) -> np.ndarray:
    """U of the ``"paper"`` set in numpy and scipy: the reference of
    :func:`fosplan.models.fos_kernels.paper_control` (equal to it bit for bit on the
    tested motions)."""
    ang = np.unwrap(Rotation.from_matrix(tcp.rotation).as_euler("xyz"), axis=0)
    if tt.shape[0] > 1:
        dang = np.gradient(ang, tt, axis=0)
        ddang = np.gradient(dang, tt, axis=0)
    else:
        dang = ddang = np.zeros_like(ang)
    chans = np.hstack([tcp.position, ang, tcp.linear_velocity, dang,
                       tcp.linear_acceleration, ddang])  # (T, 18)
    return _at_waypoints(tt, chans, n, step, gap=True)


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


def input_names(prefix: str, width: int, features: str = "paper") -> list[str]:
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
        :func:`control_feature_names` of ``features`` for a U of a whole number of
        waypoints, otherwise
        ``prefix`` followed by the column index (``"x0"``, ``"u1"``, ...).
    """
    if prefix == "x" and width == len(PACKAGE_FEATURE_NAMES):
        return list(PACKAGE_FEATURE_NAMES)
    per = len(channels_of(features))
    if prefix == "u" and width > 0 and width % per == 0:
        return control_feature_names(width // per, features)
    return [f"{prefix}{i}" for i in range(width)]
