"""The common part of the planning steps' typed results: a status enum and its check.

Infeasible is a result, not an exception: :func:`~fosplan.planning.paths.joint_path`,
:func:`~fosplan.planning.timing.time_optimal`, :func:`~fosplan.planning.retime.retime`
and :func:`~fosplan.planning.sqp.sqp` return frozen dataclasses whose ``status`` is a
member of an enum with a ``SUCCESS`` member. :class:`Outcome` validates that field and
derives ``success`` from it; :class:`TimedOutcome` adds the duration of the result's
``trajectory``.
"""

from __future__ import annotations

import enum
import math
from typing import Any, ClassVar

from fosplan.core.trajectory import Trajectory
from fosplan.errors import ValidationError

__all__ = ["Outcome", "TimedOutcome"]


class Outcome:
    """Base of a typed result with a ``status`` field (no fields of its own).

    Subclasses are frozen dataclasses with a field ``status`` and set the class
    attribute ``STATUS_TYPE`` to the enum of that field, which has a ``SUCCESS``
    member. A subclass that checks more in ``__post_init__`` calls this one first.
    """

    #: The enum of ``status``.
    STATUS_TYPE: ClassVar[type[enum.Enum]]
    status: Any

    def __post_init__(self) -> None:
        kind = self.STATUS_TYPE
        if not isinstance(self.status, kind):
            raise ValidationError(
                f"status = {self.status!r} must be one of {[s.name for s in kind]}")

    @property
    def success(self) -> bool:
        """True when ``status`` is ``SUCCESS``."""
        return self.status is self.STATUS_TYPE["SUCCESS"]


class TimedOutcome(Outcome):
    """An :class:`Outcome` with a ``trajectory`` field (Trajectory or None)."""

    trajectory: Trajectory | None

    @property
    def duration_s(self) -> float:
        """Duration of the trajectory, s (NaN without one)."""
        return math.nan if self.trajectory is None else self.trajectory.duration
