"""Joint limits of a serial robot."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fosplan.core.checks import as_array
from fosplan.errors import JointLimitError, ShapeError, ValidationError

__all__ = ["JointLimits"]


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Position, velocity and acceleration limits of ``n`` joints.

    Parameters
    ----------
    lower, upper : ndarray, shape (n,)
        Position limits, rad.
    velocity : ndarray, shape (n,)
        Symmetric velocity limits, rad/s (> 0).
    acceleration : ndarray, shape (n,)
        Symmetric acceleration limits, rad/s^2 (> 0).
    names : tuple of str, optional
        Joint names used in error messages.
    jerk : ndarray, shape (n,), optional
        Symmetric jerk limits, rad/s^3 (> 0), used by the jerk-limited output
        (:mod:`fosplan.planning.jerk`); None when the robot states none.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    names: tuple[str, ...] = ()
    jerk: np.ndarray | None = None

    def __post_init__(self) -> None:
        lower = as_array("lower", self.lower, (None,), unit="rad")
        n = lower.shape[0]
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", as_array("upper", self.upper, (n,), unit="rad"))
        rates = [("velocity", "rad/s"), ("acceleration", "rad/s^2")]
        if self.jerk is not None:
            rates.append(("jerk", "rad/s^3"))
        for name, unit in rates:
            a = as_array(name, getattr(self, name), (n,), unit=unit)
            if (a <= 0).any():
                i = int(np.argmax(a <= 0))
                raise ValidationError(f"{name}[{i}] = {a[i]:g} {unit} must be > 0 {unit}")
            object.__setattr__(self, name, a)
        if (self.upper <= self.lower).any():
            i = int(np.argmax(self.upper <= self.lower))
            raise ValidationError(
                f"upper[{i}] = {self.upper[i]:g} rad must exceed lower[{i}] = {self.lower[i]:g} rad"
            )
        names = tuple(self.names) or tuple(f"joint_{i + 1}" for i in range(n))
        if len(names) != n:
            raise ShapeError(f"names has {len(names)} entries, expected {n}")
        object.__setattr__(self, "names", names)

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.lower.shape[0])

    def scaled(self, factor: float) -> JointLimits:
        """Limits with velocity and acceleration scaled by ``factor`` in (0, 1]."""
        if not 0 < factor <= 1:
            raise ValidationError(f"scale factor = {factor:g} is outside (0, 1]")
        return JointLimits(
            self.lower, self.upper, self.velocity * factor, self.acceleration * factor, self.names,
            self.jerk,
        )

    def check(
        self,
        q: np.ndarray,
        qd: np.ndarray | None = None,
        qdd: np.ndarray | None = None,
        *,
        rtol: float = 1e-6,
    ) -> None:
        """Raise :class:`JointLimitError` if any sample exceeds a limit.

        Parameters
        ----------
        q, qd, qdd : ndarray, shape (T, n) or (n,)
            Positions (rad), velocities (rad/s), accelerations (rad/s^2).
        rtol : float
            Relative slack on each bound (numerical round-off of planners).
        """
        checks = [("position", q, self.lower, self.upper, "rad")]
        if qd is not None:
            checks.append(("velocity", qd, -self.velocity, self.velocity, "rad/s"))
        if qdd is not None:
            checks.append(("acceleration", qdd, -self.acceleration, self.acceleration, "rad/s^2"))
        for what, x, lo, hi, unit in checks:
            x = np.atleast_2d(np.asarray(x, dtype=np.float64))
            if x.shape[-1] != self.n:
                raise ShapeError.expected(what, x.shape, f"(T, {self.n})")
            slack = rtol * np.maximum(np.abs(lo), np.abs(hi))
            bad = (x < lo - slack) | (x > hi + slack)
            if bad.any():
                k, j = (int(i) for i in np.argwhere(bad)[0])
                raise JointLimitError(
                    f"sample {k}: joint {j + 1} ({self.names[j]}) violates {what} limits "
                    f"{lo[j]:.6g} <= {x[k, j]:.6g} <= {hi[j]:.6g} {unit}"
                )
