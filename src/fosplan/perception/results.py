"""Result types of the curvature estimate of Eq. 1: one edge, and the four edges of a cloud.

This module owns the value types every curvature estimator returns:

* :class:`EdgeStatus` -- the typed outcome of one edge (only OK carries an angle);
* :class:`EdgeCurvature` -- angle ``θ_j`` (rad), its standard error and the point
  counts of one edge, validated so that a NaN never comes with status OK and a
  finite angle never with another status;
* :class:`CurvatureEstimate` -- the four edges of one package from one cloud, with
  array views (shape (4,)) of the angles, errors, counts and statuses.
"""

from __future__ import annotations

import enum
import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from fosplan.core.checks import readonly
from fosplan.errors import ValidationError
from fosplan.perception.grasp import N_EDGES

__all__ = ["CurvatureEstimate", "EdgeCurvature", "EdgeStatus"]


class EdgeStatus(enum.StrEnum):
    """Outcome of the curvature estimate of one edge; only ``OK`` carries an angle."""

    OK = "ok"
    """The fit succeeded; ``theta_rad`` and ``stderr_rad`` are finite."""
    EMPTY_STRIP = "empty_strip"
    """No point of the cloud lies in the strip (check ``d_c``, ``d_f``, yaw, frame)."""
    TOO_FEW_POINTS = "too_few_points"
    """Fewer than ``min_points`` points lie in the strip."""
    WRONG_SIDE = "wrong_side"
    """More than half of the strip points lie higher than ``wrong_side_tol`` above
    the grasp plane: the package is expected *below* the cup (z axis flipped, or
    foreign points)."""
    DEGENERATE = "degenerate"
    """The points span less than ``min_span_fraction`` of the strip length along
    ``v_j``: the slope is not determined."""
    TOO_FEW_INLIERS = "too_few_inliers"
    """The robust fit kept fewer than ``min_points`` points, or fewer than
    ``min_inlier_fraction`` of the strip."""
    FIT_FAILED = "fit_failed"
    """The regression did not converge or found no consensus."""


@dataclass(frozen=True)
class EdgeCurvature:
    """Curvature estimate of one package edge.

    Parameters
    ----------
    edge : int
        Edge index ``j`` in 1..4 (directions +x, +y, -x, -y of the grasp frame,
        rotated by the strip yaw).
    theta_rad : float
        ``θ_j = arctan(-dh/dw)``, rad; > 0 when the surface drops going outward.
        NaN unless ``status`` is OK.
    stderr_rad : float
        Standard error of ``theta_rad``, rad (delta method from the slope's standard
        error, ``d arctan(k) / dk = 1 / (1 + k^2)``). NaN unless ``status`` is OK.
    n_points : int
        Points the final fit used (inliers); 0 when no fit was attempted.
    n_candidates : int
        Points that fell in the strip.
    status : EdgeStatus
        Outcome; callers must check it (or :attr:`ok`) before using ``theta_rad``.

    Raises
    ------
    ValidationError
        If the fields contradict each other (an OK status with a non-finite angle,
        a finite angle with a non-OK status, counts out of range).
    """

    edge: int
    theta_rad: float
    stderr_rad: float
    n_points: int
    n_candidates: int
    status: EdgeStatus

    def __post_init__(self) -> None:
        status = EdgeStatus(self.status)
        object.__setattr__(self, "status", status)
        if not (isinstance(self.edge, numbers.Integral) and 1 <= self.edge <= N_EDGES):
            raise ValidationError(f"edge = {self.edge!r} must be an integer in [1, {N_EDGES}]")
        for name in ("n_points", "n_candidates"):
            v = getattr(self, name)
            if not (isinstance(v, numbers.Integral) and v >= 0):
                raise ValidationError(f"{name} = {v!r} must be a non-negative integer")
            object.__setattr__(self, name, int(v))
        object.__setattr__(self, "edge", int(self.edge))
        if self.n_points > self.n_candidates:
            raise ValidationError(
                f"n_points = {self.n_points} exceeds n_candidates = {self.n_candidates}"
            )
        theta, se = float(self.theta_rad), float(self.stderr_rad)
        if status is EdgeStatus.OK:
            if not (math.isfinite(theta) and math.isfinite(se) and se >= 0):
                raise ValidationError(
                    f"edge {self.edge}: status ok needs a finite theta_rad and stderr_rad >= 0, "
                    f"got theta_rad = {theta:g} rad, stderr_rad = {se:g} rad"
                )
        elif not (math.isnan(theta) and math.isnan(se)):
            raise ValidationError(
                f"edge {self.edge}: status {status.value} must carry theta_rad = stderr_rad "
                f"= NaN, got {theta:g} rad and {se:g} rad"
            )
        object.__setattr__(self, "theta_rad", theta)
        object.__setattr__(self, "stderr_rad", se)

    @property
    def ok(self) -> bool:
        """True when ``status`` is OK, i.e. ``theta_rad`` may be used."""
        return self.status is EdgeStatus.OK

    @classmethod
    def failed(
        cls, edge: int, status: EdgeStatus, n_candidates: int, n_points: int = 0
    ) -> EdgeCurvature:
        """An edge without a valid angle (``theta_rad = stderr_rad = NaN``)."""
        return cls(edge, math.nan, math.nan, n_points, n_candidates, status)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record; non-finite numbers become ``None``."""
        return {
            "edge": self.edge,
            "theta_rad": self.theta_rad if self.ok else None,
            "stderr_rad": self.stderr_rad if self.ok else None,
            "n_points": self.n_points,
            "status": self.status.value,
        }


@dataclass(frozen=True)
class CurvatureEstimate:
    """Curvatures of the four edges of one package, from one point cloud.

    Parameters
    ----------
    edges : tuple of EdgeCurvature, length 4
        Edges 1..4 in order.
    n_dropped : int, default 0
        Rows of the input cloud dropped because a coordinate was NaN or infinite.
    """

    edges: tuple[EdgeCurvature, ...]
    n_dropped: int = 0

    def __post_init__(self) -> None:
        edges = tuple(self.edges)
        if len(edges) != N_EDGES or any(not isinstance(e, EdgeCurvature) for e in edges):
            raise ValidationError(f"edges must be {N_EDGES} EdgeCurvature values, got {edges!r}")
        idx = [e.edge for e in edges]
        if idx != list(range(1, N_EDGES + 1)):
            raise ValidationError(f"edges must be ordered 1..{N_EDGES}, got edge indices {idx}")
        if not (isinstance(self.n_dropped, numbers.Integral) and self.n_dropped >= 0):
            raise ValidationError(f"n_dropped = {self.n_dropped!r} must be a non-negative integer")
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "n_dropped", int(self.n_dropped))

    @property
    def theta(self) -> np.ndarray:
        """``θ_j``, shape (4,), rad, read-only; NaN where the edge is not OK."""
        return readonly([e.theta_rad for e in self.edges])

    @property
    def stderr(self) -> np.ndarray:
        """Standard errors of ``θ_j``, shape (4,), rad, read-only; NaN where not OK."""
        return readonly([e.stderr_rad for e in self.edges])

    @property
    def n_points(self) -> np.ndarray:
        """Inliers used per edge, shape (4,), int."""
        return np.array([e.n_points for e in self.edges], dtype=np.int64)

    @property
    def status(self) -> tuple[EdgeStatus, ...]:
        """Status per edge."""
        return tuple(e.status for e in self.edges)

    @property
    def ok(self) -> np.ndarray:
        """Which edges carry a valid angle, shape (4,), bool."""
        return np.array([e.ok for e in self.edges], dtype=bool)

    @property
    def all_ok(self) -> bool:
        """True when every edge has status OK."""
        return all(e.ok for e in self.edges)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record ``{"edges": [{"edge", "theta_rad", "stderr_rad", "n_points",
        "status"}, ...]}``; statuses are lowercase strings, missing angles ``None``."""
        return {"edges": [e.to_dict() for e in self.edges]}
