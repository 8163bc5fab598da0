"""The one exception family of fosplan.

Invalid input raises one of these; an *infeasible* problem (a pose out of reach, a
package that cannot be held) is a typed result, never an exception. Messages name
the field, the offending value, the bound and the unit; where it is known, the field
is also carried as the attribute :attr:`FosplanError.field` (the command line reports
it in its JSON errors, ``docs/cli.md``).
"""

from __future__ import annotations

from pathlib import Path

__all__ = [
    "ArtifactError",
    "FileFormatError",
    "FosplanError",
    "JointLimitError",
    "NotFittedError",
    "ServiceBusyError",
    "ShapeError",
    "ValidationError",
]


class FosplanError(Exception):
    """Base class of every error fosplan raises on purpose.

    Attributes
    ----------
    field : str or None
        The argument, option or file field the error is about (``"--repeats"``,
        ``"d_c[edge 2]"``), or None when it is not known.
    """

    field: str | None = None


class ValidationError(FosplanError, ValueError):
    """A value is outside its valid domain (NaN, negative, out of bounds, unsorted).

    Parameters
    ----------
    *args
        The message (and any further arguments of :class:`Exception`).
    field : str or None, optional, keyword-only
        The argument or option the value belongs to, kept as :attr:`field`.
    """

    def __init__(self, *args: object, field: str | None = None) -> None:
        super().__init__(*args)
        self.field = field

    @classmethod
    def out_of_range(
        cls,
        field: str,
        value: float,
        *,
        lower: float | None = None,
        upper: float | None = None,
        unit: str = "",
    ) -> ValidationError:
        """Build the standard message ``field = value unit is outside [lower, upper] unit``."""
        u = f" {unit}" if unit else ""
        lo = "-inf" if lower is None else f"{lower:g}"
        hi = "inf" if upper is None else f"{upper:g}"
        return cls(f"{field} = {value:g}{u} is outside the valid range [{lo}, {hi}]{u}",
                   field=field)


class ShapeError(ValidationError):
    """An array has the wrong shape."""

    @classmethod
    def expected(cls, field: str, got: tuple[int, ...], want: str) -> ShapeError:
        """Build ``field has shape got, expected want``."""
        return cls(f"{field} has shape {tuple(got)}, expected {want}", field=field)


class JointLimitError(ValidationError):
    """A joint position, velocity or acceleration exceeds the robot's limits."""


class FileFormatError(FosplanError, ValueError):
    """A file is missing, truncated, malformed or of a foreign format."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class ArtifactError(FileFormatError):
    """A saved model artifact has another format version or was altered."""


class NotFittedError(FosplanError, ValueError, AttributeError):
    """An estimator was used before ``fit`` (scikit-learn's contract, made explicit)."""


class ServiceBusyError(FosplanError):
    """A service cannot answer now: overloaded, out of time, or a worker was lost.

    Parameters
    ----------
    message : str
        What happened and what to do.
    status : int, default 503
        The HTTP status it maps to: 503 (busy, retry later) or 504 (the request's
        deadline passed).
    """

    def __init__(self, message: str, status: int = 503) -> None:
        super().__init__(message)
        self.status = status
