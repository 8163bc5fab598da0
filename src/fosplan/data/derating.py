"""Measured margins: the critical vacuum fraction of a transport (vacuum derating).

A cell measures how much margin a transport had by repeating it at reduced supply
vacuum: a bisection between ``upper`` (100 % of the supply vacuum) and ``lower``
(30 %) finds the critical fraction v*, the lowest fraction at which the same
trajectory with the same pickup still holds. The suction capacity scales with the
vacuum, so the run's Factor of Safety is about ``1 / v*``. The protocol on a real
cell is described in ``docs/campaigns.md`` ("Measured margins: vacuum derating").

:class:`VacuumDerating` is the value a recording carries; :func:`bisect_vacuum` is the
protocol itself, driving any trial function (a real cell's repeat, or the testbed's
re-evaluation) and returning that value.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

from fosplan.errors import ValidationError

__all__ = [
    "DEFAULT_DERATE_BOUNDS",
    "DEFAULT_DERATE_TOL",
    "DERATING_STATUSES",
    "VacuumDerating",
    "bisect_steps",
    "bisect_vacuum",
    "check_derate_settings",
]

logger = logging.getLogger(__name__)

#: Outcomes of a derating: ``"bracketed"`` (drops at ``lower``, holds at ``upper``: v*
#: bracketed to the tolerance), ``"drops_at_full"`` (drops even at ``upper``, normally
#: the full supply vacuum: FOS < 1 / upper, an upper bound only), ``"holds_at_min"``
#: (holds at ``lower``: FOS >= 1 / lower, a lower bound only).
DERATING_STATUSES: Final = ("bracketed", "drops_at_full", "holds_at_min")
#: Default bisection bounds, fractions of the supply vacuum: 30 % to 100 %.
DEFAULT_DERATE_BOUNDS: Final = (0.3, 1.0)
#: Default width of the final bracket, fraction of the supply vacuum.
DEFAULT_DERATE_TOL: Final = 0.01


def _fraction(name: str, value: object) -> float:
    if isinstance(value, bool):
        raise ValidationError(f"{name} = {value!r} must be a number in (0, 1]")
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValidationError(f"{name} = {value!r} must be a number in (0, 1]") from None
    if not (math.isfinite(v) and 0.0 < v <= 1.0):
        raise ValidationError(f"{name} = {v:g} (fraction of the supply vacuum) is outside "
                              "the valid range (0, 1]")
    return v


def check_derate_settings(bounds: tuple[float, float] | list[float],
                          tol: float) -> tuple[float, float, float]:
    """Validate derating bounds and tolerance; return ``(lower, upper, tol)``.

    Parameters
    ----------
    bounds : (float, float)
        ``(lower, upper)`` fractions of the supply vacuum, ``0 < lower < upper <= 1``.
    tol : float
        Width of the final bracket, fraction of the supply vacuum, in
        ``(0, upper - lower)``.

    Raises
    ------
    ValidationError
        Naming the value and its bound.
    """
    try:
        lo, hi = bounds
    except (TypeError, ValueError):
        raise ValidationError(f"derate_bounds = {bounds!r} must be a pair (lower, upper) of "
                              "fractions of the supply vacuum") from None
    lo, hi = _fraction("derate_bounds[0]", lo), _fraction("derate_bounds[1]", hi)
    if not lo < hi:
        raise ValidationError(f"derate_bounds = ({lo:g}, {hi:g}): the lower fraction must be "
                              "below the upper one")
    if isinstance(tol, bool):
        raise ValidationError(f"derate_tol = {tol!r} must be a number")
    try:
        t = float(tol)
    except (TypeError, ValueError):
        raise ValidationError(f"derate_tol = {tol!r} must be a number") from None
    if not (math.isfinite(t) and 0.0 < t < hi - lo):
        raise ValidationError(f"derate_tol = {t:g} (fraction of the supply vacuum) is outside "
                              f"the valid range (0, {hi - lo:g}) (upper - lower)")
    return lo, hi, t


def bisect_steps(lower: float, upper: float, tol: float) -> int:
    """Bisection steps that shrink ``[lower, upper]`` to a width <= ``tol``.

    ``ceil(log2((upper - lower) / tol))``: 7 for the defaults (0.7 / 2^7 = 0.0055).
    """
    return max(0, math.ceil(math.log2((upper - lower) / tol) - 1e-12))


@dataclass(frozen=True)
class VacuumDerating:
    """The measured margin of one transport: its critical vacuum fraction.

    Parameters
    ----------
    critical_fraction : float
        v*, fraction of the supply vacuum, in ``[lower, upper]``. ``"bracketed"``:
        the centre of the final bracket ``(a, b]`` (drops at a, holds at b, ``b - a <=
        tolerance``); ``"drops_at_full"``: ``upper``; ``"holds_at_min"``: ``lower``.
    status : {"bracketed", "drops_at_full", "holds_at_min"}
        See :data:`DERATING_STATUSES`.
    lower, upper : float
        The bisection bounds used, fractions of the supply vacuum, ``0 < lower <
        upper <= 1`` (default 0.3 and 1.0).
    tolerance : float, default 0.01
        The largest width of the final bracket, fraction of the supply vacuum, in
        ``(0, upper - lower)``.

    Raises
    ------
    ValidationError
        A fraction outside (0, 1], ``lower >= upper``, an unknown status, a
        ``critical_fraction`` outside ``[lower, upper]`` or, for the one-sided
        statuses, not equal to the bound they name.
    """

    critical_fraction: float
    status: str
    lower: float = DEFAULT_DERATE_BOUNDS[0]
    upper: float = DEFAULT_DERATE_BOUNDS[1]
    tolerance: float = DEFAULT_DERATE_TOL

    def __post_init__(self) -> None:
        if self.status not in DERATING_STATUSES:
            raise ValidationError(f"status = {self.status!r}; valid: "
                                  f"{', '.join(DERATING_STATUSES)}")
        lo, hi, tol = check_derate_settings((self.lower, self.upper), self.tolerance)
        v = _fraction("critical_fraction", self.critical_fraction)
        if not lo <= v <= hi:
            raise ValidationError.out_of_range("critical_fraction", v, lower=lo, upper=hi,
                                               unit="(fraction of the supply vacuum)")
        want = {"drops_at_full": hi, "holds_at_min": lo}.get(self.status)
        if want is not None and v != want:
            raise ValidationError(f"critical_fraction = {v:g} with status {self.status!r}: "
                                  f"it must equal the bound {want:g}")
        for name, value in (("critical_fraction", v), ("lower", lo), ("upper", hi),
                            ("tolerance", tol)):
            object.__setattr__(self, name, value)

    @property
    def fos(self) -> float:
        """``1 / critical_fraction``: the point estimate of the run's Factor of Safety."""
        return 1.0 / self.critical_fraction

    def log_fos_bounds(self) -> tuple[float, float]:
        """Interval of log FOS = log(1 / v_true) that the measurement guarantees.

        Returns
        -------
        (float, float)
            ``"bracketed"``: ``[log(1 / min(v* + tol/2, upper)), log(1 / max(v* - tol/2,
            lower))]`` (the final bracket, at most ``tol`` wide, contains the true
            critical fraction and is centred on v*); ``"drops_at_full"``: ``(-inf,
            log(1 / upper)]``, i.e. ``(-inf, 0]`` at full vacuum; ``"holds_at_min"``:
            ``[log(1 / lower), +inf)``.
        """
        v, half = self.critical_fraction, 0.5 * self.tolerance
        if self.status == "drops_at_full":
            return -math.inf, -math.log(self.upper)
        if self.status == "holds_at_min":
            return -math.log(self.lower), math.inf
        return -math.log(min(v + half, self.upper)), -math.log(max(v - half, self.lower))

    def to_dict(self) -> dict[str, float | str]:
        """JSON-ready form, read back by ``VacuumDerating(**d)``."""
        return {"critical_fraction": self.critical_fraction, "status": self.status,
                "lower": self.lower, "upper": self.upper, "tolerance": self.tolerance}


def bisect_vacuum(holds: Callable[[float], bool], *,
                  bounds: tuple[float, float] = DEFAULT_DERATE_BOUNDS,
                  tol: float = DEFAULT_DERATE_TOL) -> VacuumDerating:
    """Run the derating protocol with a trial function; return the measured margin.

    1. Try ``upper``: a drop gives ``"drops_at_full"``.
    2. Try ``lower``: a hold gives ``"holds_at_min"``.
    3. Otherwise bisect ``(a, b] = (lower, upper]`` :func:`bisect_steps` times, keeping
       ``a`` a dropping and ``b`` a holding fraction; v* = ``(a + b) / 2``.

    Holding must be monotone in the vacuum (holding at v implies holding at any v' >
    v), as it is when the capacity of every cup grows with the vacuum.

    Parameters
    ----------
    holds : callable
        ``holds(v) -> bool``: repeat the transport at fraction ``v`` of the supply
        vacuum, True when the package stayed on the gripper.
    bounds : (float, float), default (0.3, 1.0)
        ``(lower, upper)``, fractions of the supply vacuum.
    tol : float, default 0.01
        Largest width of the final bracket.

    Returns
    -------
    VacuumDerating
        After at most ``2 + bisect_steps(lower, upper, tol)`` trials (9 for the
        defaults).
    """
    lo, hi, t = check_derate_settings(bounds, tol)
    if not holds(hi):
        return VacuumDerating(hi, "drops_at_full", lo, hi, t)
    if holds(lo):
        return VacuumDerating(lo, "holds_at_min", lo, hi, t)
    a, b = lo, hi
    for _ in range(bisect_steps(lo, hi, t)):
        m = 0.5 * (a + b)
        if holds(m):
            b = m
        else:
            a = m
    return VacuumDerating(0.5 * (a + b), "bracketed", lo, hi, t)

