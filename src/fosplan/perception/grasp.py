"""Grasp frame and the four edge strips along which Eq. 1 of the paper is evaluated.

Section IV-A of the paper measures the initial static curvature of a package along
four horizontal unit vectors ``v_j``, one per package edge, starting at the grasp
centre ``u``. This module holds the two value types that describe that geometry:

* :class:`GraspFrame` -- the grasp centre ``u`` and the grasp axes, expressed in the
  frame of the point cloud. Its z axis is the *vertical* of Eq. 1 and points up
  (against gravity, away from the package that hangs below the cup).
* :class:`StripGeometry` -- the distances ``d_c`` (grasp centre to the farthest edge
  of the suction cup) and ``d_f`` (grasp centre to the package edge), the yaw of the
  edge directions about the grasp z axis and the half-width of the strip of points
  kept across each direction.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from fosplan.core.checks import as_array, readonly
from fosplan.core.constants import N_EDGES
from fosplan.errors import ShapeError, ValidationError

__all__ = ["DEFAULT_HALF_WIDTH", "MAX_ABS_YAW_RAD", "N_EDGES", "GraspFrame", "StripGeometry",
           "as_grasp_frame"]

logger = logging.getLogger(__name__)

#: Default half-width of an edge strip across its direction v_j, m. 15 mm keeps a
#: 30 mm wide band: wide enough for a few hundred depth pixels at 1 m range, narrow
#: enough that the twist of the package across the band stays small.
DEFAULT_HALF_WIDTH = 0.015

#: Largest accepted ``|yaw_rad|`` of the edge directions, rad: one full turn either way.
#: A yaw beyond it is a unit or sign slip (degrees passed as radians), and far beyond
#: it ``cos`` and ``sin`` lose their significant digits (beyond about 4e16 rad,
#: 2**55, adjacent doubles lie more than 2π apart), so the edge directions are noise.
MAX_ABS_YAW_RAD = 2.0 * math.pi


def _identity() -> np.ndarray:
    return np.eye(3)


@dataclass(frozen=True, eq=False)
class GraspFrame:
    """Grasp centre ``u`` and grasp axes, expressed in the frame of the point cloud.

    Parameters
    ----------
    center : ndarray, shape (3,)
        Grasp centre ``u`` of the paper, m, in the frame the point cloud is given in.
    rotation : ndarray, shape (3, 3), default identity
        Orientation of the grasp frame: its columns are the grasp x, y and z axes
        expressed in the cloud's frame (so a point ``p`` has grasp coordinates
        ``rotation.T @ (p - center)``). The z axis must point **up** -- against
        gravity, away from the package, which hangs below the cup. It is the
        vertical direction of Eq. 1; x and y span the horizontal plane that holds
        the edge directions ``v_j``. Must be orthonormal within
        :attr:`ORTHONORMAL_TOL` and right-handed (determinant +1).

    Raises
    ------
    ShapeError
        If ``center`` or ``rotation`` has the wrong shape.
    ValidationError
        If a value is not finite, or ``rotation`` is not a proper rotation.
    """

    center: np.ndarray
    rotation: np.ndarray = field(default_factory=_identity)

    #: Largest accepted entry of ``|R^T R - I|``.
    ORTHONORMAL_TOL: ClassVar[float] = 1e-6

    def __post_init__(self) -> None:
        center = as_array("grasp center", self.center, (3,), unit="m")
        rot = as_array("grasp rotation", self.rotation, (3, 3))
        err = float(np.abs(rot.T @ rot - np.eye(3)).max())
        if err > self.ORTHONORMAL_TOL:
            raise ValidationError(
                f"grasp rotation is not orthonormal: max |R^T R - I| = {err:.3g} "
                f"exceeds {self.ORTHONORMAL_TOL:g}"
            )
        det = float(np.linalg.det(rot))
        if det < 0:
            raise ValidationError(
                f"grasp rotation has determinant {det:.6g}, expected +1 "
                "(a right-handed frame, not a reflection)"
            )
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "rotation", rot)

    @classmethod
    def from_pose(cls, pose: np.ndarray) -> GraspFrame:
        """Build a grasp frame from a homogeneous transform.

        Parameters
        ----------
        pose : ndarray, shape (4, 4)
            ``[[R, u], [0, 0, 0, 1]]`` with ``R`` the grasp rotation and ``u`` the
            grasp centre (m), both in the frame of the point cloud.

        Returns
        -------
        GraspFrame
        """
        t = as_array("grasp pose", pose, (4, 4))
        bottom = t[3]
        if not np.allclose(bottom, (0.0, 0.0, 0.0, 1.0), rtol=0.0, atol=1e-9):
            raise ValidationError(
                f"grasp pose has last row {bottom.tolist()}, expected [0, 0, 0, 1]"
            )
        return cls(center=t[:3, 3], rotation=t[:3, :3])

    @property
    def pose(self) -> np.ndarray:
        """Homogeneous transform ``[[R, u], [0, 0, 0, 1]]``, shape (4, 4), read-only."""
        t = np.eye(4)
        t[:3, :3] = self.rotation
        t[:3, 3] = self.center
        return readonly(t)

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """Express points given in the cloud's frame in the grasp frame.

        Parameters
        ----------
        points : ndarray, shape (N, 3)
            Points in the cloud's frame, m.

        Returns
        -------
        ndarray, shape (N, 3)
            ``rotation.T @ (p - center)`` for every row ``p``, m.
        """
        return (np.asarray(points, dtype=np.float64) - self.center) @ self.rotation


def as_grasp_frame(field: str, grasp: object) -> GraspFrame:
    """A grasp frame, given as itself or as its homogeneous pose.

    Parameters
    ----------
    field : str
        Name of the argument in the error message.
    grasp : GraspFrame or array_like, shape (4, 4)
        The frame, or ``[[R, u], [0, 0, 0, 1]]`` (see :meth:`GraspFrame.from_pose`).

    Returns
    -------
    GraspFrame

    Raises
    ------
    ShapeError
        If ``grasp`` is neither a frame nor (4, 4).
    ValidationError
        If the pose is not a proper rigid transform.
    """
    if isinstance(grasp, GraspFrame):
        return grasp
    a = np.asarray(grasp, dtype=np.float64)
    if a.shape == (4, 4):
        return GraspFrame.from_pose(a)
    raise ShapeError.expected(field, a.shape, "a GraspFrame or a (4, 4) pose")


def _per_edge(name: str, value: object) -> np.ndarray:
    """Broadcast a scalar or a length-4 sequence of distances (m) to shape (4,)."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} is not numeric: {exc}") from None
    if a.ndim == 0:
        a = np.full(N_EDGES, float(a))
    if a.shape != (N_EDGES,):
        raise ShapeError.expected(name, a.shape, f"() or ({N_EDGES},)")
    return as_array(name, a, (N_EDGES,), unit="m")


@dataclass(frozen=True, eq=False)
class StripGeometry:
    """Where, around the grasp centre, the four edge strips of Eq. 1 lie.

    Edge ``j`` (1..4) looks along the horizontal unit vector ``v_j`` of the grasp
    frame: +x, +y, -x, -y for ``yaw_rad = 0``, all rotated by ``yaw_rad`` about the
    grasp z axis otherwise. Its strip holds the points whose along-edge coordinate
    ``w = p . v_j`` lies in ``[d_c, d_f]`` and whose across-edge coordinate
    ``|p . (z x v_j)|`` is at most ``half_width`` (``p`` in grasp coordinates).

    With ``sector_half_angle_rad`` set, edge ``j`` takes instead the *sector* of
    points whose horizontal direction is within that angle of ``v_j``, and ``w`` is
    the horizontal distance ``sqrt(p_x^2 + p_y^2)`` from the grasp centre, exactly
    as the paper writes Eq. 1. With a half-angle of π/4 the four sectors partition
    the plane, so every point serves one edge: the choice for sparse clouds such as
    motion-capture markers on a grid a few centimetres apart, where a narrow strip
    holds too few points.

    Parameters
    ----------
    d_c : float or ndarray, shape (4,)
        Distance from the grasp centre to the farthest edge of the suction cup, m
        (>= 0). A scalar applies to every edge.
    d_f : float or ndarray, shape (4,)
        Distance from the grasp centre to the package edge along ``v_j``, m; must
        exceed ``d_c`` on every edge. A scalar applies to every edge.
    yaw_rad : float, default 0
        Rotation of the four edge directions about the grasp z axis, rad, within
        ±:data:`MAX_ABS_YAW_RAD` (one turn).
    half_width : float, default :data:`DEFAULT_HALF_WIDTH`
        Half-width of each strip across its direction, m (> 0); unused for sectors.
    sector_half_angle_rad : float, optional
        Half-angle of sector-shaped regions, rad, in (0, π/2]; None (default) for
        strips.

    Raises
    ------
    ShapeError
        If ``d_c`` or ``d_f`` is neither a scalar nor of shape (4,).
    ValidationError
        If a value is not finite or out of its range.
    """

    d_c: np.ndarray
    d_f: np.ndarray
    yaw_rad: float = 0.0
    half_width: float = DEFAULT_HALF_WIDTH
    sector_half_angle_rad: float | None = None

    def __post_init__(self) -> None:
        d_c = _per_edge("d_c", self.d_c)
        d_f = _per_edge("d_f", self.d_f)
        if (d_c < 0).any():
            j = int(np.argmax(d_c < 0))
            raise ValidationError.out_of_range(f"d_c[edge {j + 1}]", d_c[j], lower=0.0, unit="m")
        if (d_f <= d_c).any():
            j = int(np.argmax(d_f <= d_c))
            raise ValidationError(
                f"d_f[edge {j + 1}] = {d_f[j]:g} m must exceed d_c[edge {j + 1}] = "
                f"{d_c[j]:g} m (the package edge lies beyond the suction cup)"
            )
        try:
            yaw = float(self.yaw_rad)
            hw = float(self.half_width)
        except (TypeError, ValueError):
            raise ValidationError(
                f"yaw_rad = {self.yaw_rad!r} and half_width = {self.half_width!r} must be numbers"
            ) from None
        if not math.isfinite(yaw):
            raise ValidationError(f"yaw_rad = {yaw:g} rad is not finite", field="yaw_rad")
        if abs(yaw) > MAX_ABS_YAW_RAD:
            raise ValidationError.out_of_range("yaw_rad", yaw, lower=-MAX_ABS_YAW_RAD,
                                               upper=MAX_ABS_YAW_RAD, unit="rad")
        if not (math.isfinite(hw) and hw > 0):
            raise ValidationError(f"half_width = {hw:g} m must be > 0 m")
        object.__setattr__(self, "d_c", d_c)
        object.__setattr__(self, "d_f", d_f)
        object.__setattr__(self, "yaw_rad", yaw)
        object.__setattr__(self, "half_width", hw)
        if self.sector_half_angle_rad is not None:
            sa = float(self.sector_half_angle_rad)
            if not (math.isfinite(sa) and 0 < sa <= 0.5 * np.pi):
                raise ValidationError.out_of_range(
                    "sector_half_angle_rad", sa, lower=0.0, upper=0.5 * np.pi, unit="rad"
                )
            object.__setattr__(self, "sector_half_angle_rad", sa)
        ang = yaw + 0.5 * np.pi * np.arange(N_EDGES)
        # Horizontal components of v_j and z x v_j, cached for the per-frame hot path.
        object.__setattr__(self, "_directions_xy", readonly(np.c_[np.cos(ang), np.sin(ang)]))
        object.__setattr__(self, "_across_xy", readonly(np.c_[-np.sin(ang), np.cos(ang)]))

    def select(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Along-edge coordinate and membership of every point for every edge.

        Parameters
        ----------
        xy : ndarray, shape (N, 2)
            Horizontal grasp coordinates, m.

        Returns
        -------
        w : ndarray, shape (N, 4)
            Along-edge coordinate, m: ``p . v_j`` for strips, ``|p_xy|`` for sectors.
        member : ndarray of bool, shape (N, 4)
            Whether the point lies in edge j's region between ``d_c`` and ``d_f``.
        """
        along = xy @ self._directions_xy.T  # (N, 4), m
        across = xy @ self._across_xy.T
        if self.sector_half_angle_rad is None:
            w = along
            inside = np.abs(across) <= self.half_width
        else:
            w = np.broadcast_to(np.hypot(xy[:, 0], xy[:, 1])[:, None], along.shape)
            # angle to v_j below the half-angle <=> along > 0 and |across| <= tan * along
            inside = (along > 0) & (np.abs(across) <= np.tan(self.sector_half_angle_rad) * along)
            if self.sector_half_angle_rad == 0.5 * np.pi:
                inside = along >= 0
        return w, inside & (w >= self.d_c) & (w <= self.d_f)

    @property
    def directions(self) -> np.ndarray:
        """Edge directions ``v_j`` in grasp coordinates, shape (4, 3), unit, read-only."""
        return readonly(np.c_[self._directions_xy, np.zeros(N_EDGES)])

    @property
    def across(self) -> np.ndarray:
        """Across-edge directions ``z x v_j`` in grasp coordinates, shape (4, 3), read-only."""
        return readonly(np.c_[self._across_xy, np.zeros(N_EDGES)])

    @property
    def length(self) -> np.ndarray:
        """Strip length ``d_f - d_c`` per edge, shape (4,), m, read-only."""
        return readonly(self.d_f - self.d_c)
