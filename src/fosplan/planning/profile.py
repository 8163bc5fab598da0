"""Time laws ``s(t)`` over a geometric path and the joint motion they give.

A :class:`PathProfile` is toppra's ``ParametrizeConstAccel`` law: path velocities at
grid points and a constant path acceleration ``sdd`` between them, so ``sd^2`` is
linear in ``s`` there. :func:`sample_profile` evaluates the joint motion
``q(s)``, ``q'(s) sd`` and ``q''(s) sd^2 + q'(s) sdd`` of a :class:`GeometricPath`
traversed with a profile (:class:`PathSample`). The timing
(:mod:`fosplan.planning.timing`) and the FOS refinements change only the profile; the
path stays as it is.

A :class:`SmoothedProfile` is a profile averaged over a sliding window of a few output
periods: its path acceleration ramps where the profile's jumps. The robot runs the
quintic Hermite interpolant through the output samples, whose acceleration is
continuous; through samples of a law whose acceleration jumps between them it
overshoots by up to 75 % of the limit (a full reversal just after a sample), through
samples of the smoothed law by about 1 % (``docs/planning.md``, "The executed motion").
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from fosplan.core.checks import as_array, check_increasing, check_positive, readonly
from fosplan.core.compiled import NUMBA_AVAILABLE
from fosplan.core.limits import JointLimits
from fosplan.core.trajectory import Trajectory
from fosplan.errors import ShapeError, ValidationError

__all__ = [
    "GeometricPath",
    "PathProfile",
    "PathSample",
    "SmoothedProfile",
    "TimeLaw",
    "sample_profile",
]

logger = logging.getLogger(__name__)

#: The compiled sampler can run (:mod:`fosplan.planning.motion_kernel` needs numba).
_HAS_NUMBA = NUMBA_AVAILABLE


class GeometricPath(Protocol):
    """What the timing needs of a path (toppra's ``AbstractGeometricPath`` interface)."""

    def __call__(self, s: ArrayLike, order: int = 0) -> np.ndarray: ...

    @property
    def dof(self) -> int: ...

    @property
    def path_interval(self) -> np.ndarray: ...


class TimeLaw(Protocol):
    """What :func:`sample_profile` needs of a time law (:class:`PathProfile`,
    :class:`SmoothedProfile`)."""

    @property
    def duration(self) -> float: ...

    def evaluate(self, t: ArrayLike, *, side: str = "right"
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


# ------------------------------------------------------------------------ profile


@dataclass(frozen=True, eq=False)
class PathProfile:
    """Rest-to-rest time law ``s(t)``: path velocities at grid points, constant ``sdd`` between.

    This is the law of toppra's ``ParametrizeConstAccel``: on grid interval ``i``
    the path acceleration is ``u_i = (sd_{i+1}^2 - sd_i^2) / (2 (s_{i+1} - s_i))`` and
    the interval lasts ``2 (s_{i+1} - s_i) / (sd_i + sd_{i+1})``.

    Parameters
    ----------
    gridpoints : ndarray, shape (N,)
        Path positions, strictly increasing (N >= 2).
    sd : ndarray, shape (N,)
        Path velocities at the grid points, 1/s (>= 0; no two neighbours both 0).
    """

    gridpoints: np.ndarray
    sd: np.ndarray
    times: np.ndarray = field(init=False)
    sdd: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        s = as_array("gridpoints", self.gridpoints, (None,))
        if s.shape[0] < 2:
            raise ShapeError(f"gridpoints has {s.shape[0]} point(s), expected at least 2")
        check_increasing("gridpoints", s, symbol="s")
        ds = np.diff(s)
        sd = as_array("sd", self.sd, s.shape, unit="1/s")
        if (sd < 0).any():
            k = int(np.argmax(sd < 0))
            raise ValidationError(f"sd[{k}] = {sd[k]:g} 1/s must be >= 0 1/s")
        pair = sd[1:] + sd[:-1]
        if (pair <= 0).any():
            k = int(np.argmax(pair <= 0))
            raise ValidationError(
                f"sd[{k}] and sd[{k + 1}] are both 0 1/s: the path would stop forever there"
            )
        dt = 2.0 * ds / pair
        object.__setattr__(self, "gridpoints", s)
        object.__setattr__(self, "sd", sd)
        object.__setattr__(self, "times", readonly(np.concatenate([[0.0], np.cumsum(dt)])))
        object.__setattr__(self, "sdd", readonly(0.5 * (sd[1:] ** 2 - sd[:-1] ** 2) / ds))

    @property
    def duration(self) -> float:
        """Time from the first to the last grid point, s."""
        return float(self.times[-1])

    def time_scaled(self, c: float) -> PathProfile:
        """The same path ``c`` times slower (``c > 0``): ``sd / c``, duration ``c T``."""
        c = check_positive("c", c, unit="(time scale)")
        return PathProfile(self.gridpoints, self.sd / c)

    def evaluate(self, t: ArrayLike, *, side: str = "right"
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Path position, velocity and acceleration at times ``t``.

        Parameters
        ----------
        t : ndarray, shape (K,)
            Times in [0, duration], s (clipped to it).
        side : {"right", "left"}
            At a grid time, use the interval after (``"right"``) or before it
            (``"left"``); ``sdd`` jumps there.

        Returns
        -------
        s : ndarray, shape (K,)
        sd : ndarray, shape (K,)
            1/s.
        sdd : ndarray, shape (K,)
            1/s^2.
        """
        if side not in ("right", "left"):
            raise ValidationError(f"side = {side!r} must be 'right' or 'left'")
        ts = np.clip(np.atleast_1d(np.asarray(t, dtype=np.float64)), 0.0, self.duration)
        n_int = self.sdd.shape[0]
        i = np.clip(np.searchsorted(self.times, ts, side=side) - 1, 0, n_int - 1)
        tau = ts - self.times[i]
        u = self.sdd[i]
        s = self.gridpoints[i] + self.sd[i] * tau + 0.5 * u * tau**2
        sd = np.maximum(self.sd[i] + u * tau, 0.0)
        end = ts >= self.duration  # the last grid point exactly (no round-off in s, sd)
        s[end], sd[end] = self.gridpoints[-1], self.sd[-1]
        return np.minimum(s, self.gridpoints[-1]), sd, u.copy()


@dataclass(frozen=True, eq=False)
class SmoothedProfile:
    """A rest-to-rest time law averaged over a sliding window: ``s(t)`` without jumps in ``sdd``.

    ``s~(t) = (1/w) int_{t-w}^{t} s(tau) dtau``, with ``s`` held at its first grid
    point before 0 and at its last after the duration ``T`` of ``base``. Then

    - ``s~' = (s(t) - s(t - w)) / w``, the mean path velocity over the window (>= 0:
      the path is traversed forward);
    - ``s~'' = (s'(t) - s'(t - w)) / w``, the mean path acceleration: continuous,
      piecewise linear, never beyond the base law's extremes;
    - the law starts at rest at 0 and ends at rest at ``T + w``, on the same path.

    The joint motion ``q(s~)`` stays on the path; its velocity ``q'(s~) s~'`` and
    acceleration ``q''(s~) s~'^2 + q'(s~) s~''`` are those of the base law averaged
    over the window up to the path's change within it (second order in ``w``).

    Parameters
    ----------
    base : PathProfile
        The law to smooth, at rest at both ends (``sd[0] = sd[-1] = 0``).
    window_s : float
        Window length ``w``, s (> 0).
    """

    base: PathProfile
    window_s: float
    _S: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.base, PathProfile):
            raise ValidationError(f"base is a {type(self.base).__name__}, not a PathProfile")
        w = check_positive("window_s", self.window_s, unit="s")
        if self.base.sd[0] != 0.0 or self.base.sd[-1] != 0.0:
            raise ValidationError(
                f"the base law must start and end at rest: sd[0] = {self.base.sd[0]:g} 1/s, "
                f"sd[-1] = {self.base.sd[-1]:g} 1/s")
        b = self.base
        dt = np.diff(b.times)
        # S at the grid times: the integral of s from 0, each stage in closed form
        pieces = b.gridpoints[:-1] * dt + b.sd[:-1] * dt**2 / 2 + b.sdd * dt**3 / 6
        object.__setattr__(self, "window_s", w)
        object.__setattr__(self, "_S", readonly(np.concatenate([[0.0], np.cumsum(pieces)])))

    @property
    def duration(self) -> float:
        """Time from rest to rest, ``T + w``, s."""
        return self.base.duration + self.window_s

    def _integral(self, t: np.ndarray) -> np.ndarray:
        """``S(t) = int_0^t s(tau) dtau`` with ``s`` held outside [0, T], s (times 1)."""
        b, T = self.base, self.base.duration
        out = np.empty_like(t)
        before, after = t <= 0.0, t >= T
        out[before] = b.gridpoints[0] * t[before]
        out[after] = self._S[-1] + b.gridpoints[-1] * (t[after] - T)
        inside = ~before & ~after
        i = np.clip(np.searchsorted(b.times, t[inside], side="right") - 1, 0,
                    b.sdd.shape[0] - 1)
        d = t[inside] - b.times[i]
        out[inside] = (self._S[i] + b.gridpoints[i] * d + b.sd[i] * d**2 / 2
                       + b.sdd[i] * d**3 / 6)
        return out

    def evaluate(self, t: ArrayLike, *, side: str = "right"
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Path position, velocity and acceleration of the smoothed law at times ``t``.

        Parameters
        ----------
        t : ndarray, shape (K,)
            Times in [0, duration], s (clipped to it).
        side : {"right", "left"}
            Accepted for the :class:`TimeLaw` interface; the smoothed acceleration is
            continuous, so both sides agree.

        Returns
        -------
        s : ndarray, shape (K,)
        sd : ndarray, shape (K,)
            1/s.
        sdd : ndarray, shape (K,)
            1/s^2.
        """
        if side not in ("right", "left"):
            raise ValidationError(f"side = {side!r} must be 'right' or 'left'")
        w, b = self.window_s, self.base
        ts = np.clip(np.atleast_1d(np.asarray(t, dtype=np.float64)), 0.0, self.duration)
        s1, sd1, _ = b.evaluate(ts)  # the base clips to [0, T]: at rest outside
        s0, sd0, _ = b.evaluate(ts - w)
        s = (self._integral(ts) - self._integral(ts - w)) / w
        s = np.clip(s, b.gridpoints[0], b.gridpoints[-1])
        end = ts >= self.duration
        s[end] = b.gridpoints[-1]
        return s, np.maximum((s1 - s0) / w, 0.0), (sd1 - sd0) / w


@dataclass(frozen=True, eq=False)
class PathSample:
    """A path traversed with a profile, sampled at given times.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Times, s.
    s, sd, sdd : ndarray, shape (K,)
        Path position, velocity (1/s) and acceleration (1/s^2).
    q, qd, qdd : ndarray, shape (K, n)
        Joint positions (rad), velocities (rad/s) and accelerations (rad/s^2):
        ``q(s)``, ``q'(s) sd`` and ``q''(s) sd^2 + q'(s) sdd``.
    """

    t: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    sdd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    def trajectory(self, limits: JointLimits | None = None) -> Trajectory:
        """The samples as a :class:`~fosplan.core.Trajectory` (checked against ``limits``)."""
        return Trajectory(self.t, self.q, self.qd, self.qdd, limits=limits)


def sample_profile(path: GeometricPath, profile: TimeLaw, times: ArrayLike, *,
                   side: str = "right") -> PathSample:
    """Evaluate the joint motion of ``path`` traversed with ``profile`` at ``times``.

    Parameters
    ----------
    path : GeometricPath
        For example a :class:`~fosplan.planning.paths.JointPath`.
    profile : PathProfile or SmoothedProfile
        Time law over the path's ``s``.
    times : ndarray, shape (K,)
        Times in [0, ``profile.duration``], s.
    side : {"right", "left"}
        Which interval's ``sdd`` to use at a grid time (see :meth:`PathProfile.evaluate`).

    Returns
    -------
    PathSample
    """
    t = np.clip(np.atleast_1d(np.asarray(times, dtype=np.float64)), 0.0, profile.duration)
    fast = _compiled_sample(path, profile, t, side)
    if fast is not None:
        return PathSample(t, *fast)
    s, sd, sdd = profile.evaluate(t, side=side)
    derivatives = getattr(path, "derivatives", None)  # one pass (a JointPath)
    q, dq, ddq = derivatives(s) if derivatives is not None else (path(s, 0), path(s, 1),
                                                                 path(s, 2))
    return PathSample(t, s, sd, sdd, q, dq * sd[:, None],
                      ddq * (sd**2)[:, None] + dq * sdd[:, None])


def _compiled_sample(path: GeometricPath, profile: TimeLaw, t: np.ndarray, side: str
                     ) -> tuple[np.ndarray, ...] | None:
    """:func:`sample_profile`'s arrays by the compiled kernel (the same values bit for bit,
    :mod:`fosplan.planning.motion_kernel`), or None where it does not apply: a path
    without spline pieces (not a :class:`~fosplan.planning.curves.JointPath`), another
    kind of law, no numba, or a path position outside [0, 1] (the numpy path raises)."""
    pieces = getattr(path, "spline_pieces", None)
    if not _HAS_NUMBA or pieces is None or side not in ("right", "left") or t.ndim != 1:
        return None
    if isinstance(profile, SmoothedProfile):
        b, integral, w = profile.base, profile._S, profile.window_s
    elif isinstance(profile, PathProfile):
        b, integral, w = profile, None, 0.0
    else:
        return None
    from fosplan.planning.motion_kernel import sample_motion

    return sample_motion(b.gridpoints, b.sd, b.sdd, b.times, integral, w, *pieces, t,
                         side == "right")
