"""Initial static curvature θ_j of a package at the suction cup (Eq. 1 of the paper).

Section IV-A of the paper estimates, from a point cloud of the package surface, one
curvature per package edge ``j = 1..4``: take the points along the horizontal edge
direction ``v_j`` between the suction cup (distance ``d_c`` from the grasp centre
``u``) and the package edge (distance ``d_f``), regress their vertical component
``H`` on their horizontal component ``W``,

    H = k W + B,   θ_j = arctan(k)                                    (Eq. 1)

and report the angle of the regression line.

Conventions of this implementation
----------------------------------
* **Coordinates.** Points are expressed in the grasp frame (:class:`GraspFrame`,
  z up, away from the package). For edge ``j`` the horizontal coordinate is the
  projection ``w = p . v_j`` and the vertical one is ``h = p . z``. The paper writes
  ``w = sqrt(p_x^2 + p_y^2)``, the horizontal distance from ``u``; on the line
  through ``u`` along ``v_j`` the two coincide, and within a narrow strip
  ``|p . (z x v_j)| <= half_width`` the projection is the better-defined choice:
  it does not count a sideways offset as outward distance (at ``w = 30 mm`` a point
  15 mm to the side would be placed 3.5 mm farther out) and it has a sign, so the
  strip of edge ``j`` cannot collect points of the opposite edge.
* **Angle, not slope.** The paper states both ``θ = arctan(k)`` and "θ is
  calculated as k". We return the angle ``arctan`` of the slope, in rad: it equals
  ``k`` to first order for the small slopes of most packages (error below 1 % for
  ``|k| < 0.17``, i.e. 10 deg), stays finite and monotone for steep, strongly
  sagging packages, and is a geometric quantity independent of how W and H are
  scaled.
* **Sign.** ``θ_j > 0`` when the surface *drops* going outward (sag, the usual
  state of a package hanging from a cup): ``θ_j = arctan(-k)`` with ``k = dh/dw``.
  An edge that curls up has ``θ_j < 0``.
* **Robustness.** Depth clouds hold flying pixels, points of the gripper and of the
  background; the regression is robust (:class:`RobustStripEstimator`), and the
  reported angle comes with a standard error and the number of inliers.
* **Typed failure.** An edge whose strip is empty, too sparse, too short, above the
  grasp plane or unfit gets a non-OK :class:`EdgeStatus` and ``theta_rad = NaN``.
  A NaN never comes with status OK and a finite angle never comes with a non-OK
  status (:class:`EdgeCurvature` enforces both): callers must check ``.ok`` or
  ``.status``. A cloud that lies *entirely* above the grasp plane is invalid input
  (the frame is flipped or the cloud belongs to something else) and raises
  :class:`~fosplan.errors.ValidationError`.

This module owns the functional entry points, :func:`estimate_curvature` and
:func:`estimate_curvature_batch`, and re-exports the public names of the curvature
estimate from the modules that define them:

* :mod:`fosplan.perception.results` -- :class:`EdgeStatus`, :class:`EdgeCurvature`,
  :class:`CurvatureEstimate`;
* :mod:`fosplan.perception.base` -- the extension point :class:`CurvatureEstimator`
  (its template method :meth:`~CurvatureEstimator.estimate` validates the cloud,
  drops non-finite rows, transforms to the grasp frame, cuts the strips and assigns
  statuses; a subclass implements only :meth:`~CurvatureEstimator._fit_line`, the
  line fit of one strip, returning a :class:`LineFit`) and
  :func:`line_fit_on_inliers`;
* :mod:`fosplan.perception.strip` -- :class:`RobustStripEstimator`, :data:`METHODS`,
  :data:`MIN_HUBER_POINTS`.

:class:`~fosplan.perception.surface.SurfaceFitEstimator` (sparse marker clouds) is
the other estimator on the same base class.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fosplan.errors import ValidationError
from fosplan.perception.base import CurvatureEstimator, LineFit, line_fit_on_inliers
from fosplan.perception.grasp import DEFAULT_HALF_WIDTH, GraspFrame, StripGeometry, as_grasp_frame
from fosplan.perception.results import CurvatureEstimate, EdgeCurvature, EdgeStatus
from fosplan.perception.strip import METHODS, MIN_HUBER_POINTS, RobustStripEstimator

__all__ = [
    "METHODS",
    "MIN_HUBER_POINTS",
    "CurvatureEstimate",
    "CurvatureEstimator",
    "EdgeCurvature",
    "EdgeStatus",
    "LineFit",
    "RobustStripEstimator",
    "estimate_curvature",
    "estimate_curvature_batch",
    "line_fit_on_inliers",
]


def _strip_estimator(
    d_c: float | np.ndarray,
    d_f: float | np.ndarray,
    yaw_rad: float,
    half_width: float,
    sector_half_angle_rad: float | None,
    method: str,
    min_points: int,
    random_state: int | np.random.Generator | None,
) -> tuple[RobustStripEstimator, StripGeometry]:
    """The estimator and strip geometry behind the keyword arguments of the entry points.

    Parameters
    ----------
    d_c, d_f, yaw_rad, half_width, sector_half_angle_rad, method, min_points, random_state
        As in :func:`estimate_curvature` (distances in m, angles in rad).

    Returns
    -------
    estimator : RobustStripEstimator
    strips : StripGeometry
    """
    est = RobustStripEstimator(method=method, min_points=min_points, random_state=random_state)
    strips = StripGeometry(d_c=d_c, d_f=d_f, yaw_rad=yaw_rad, half_width=half_width,
                           sector_half_angle_rad=sector_half_angle_rad)
    return est, strips


def estimate_curvature(
    points: np.ndarray,
    grasp_center: np.ndarray | GraspFrame,
    grasp_rotation: np.ndarray | None = None,
    *,
    d_c: float | np.ndarray,
    d_f: float | np.ndarray,
    yaw_rad: float = 0.0,
    half_width: float = DEFAULT_HALF_WIDTH,
    sector_half_angle_rad: float | None = None,
    method: str = "huber",
    min_points: int = 8,
    random_state: int | np.random.Generator | None = 0,
) -> CurvatureEstimate:
    """Initial static curvatures θ_1..θ_4 of a package from one point cloud (Eq. 1).

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        Package surface points, m, in any frame; rows with NaN or infinity are
        dropped and counted.
    grasp_center : ndarray, shape (3,) or (4, 4), or GraspFrame
        Grasp centre ``u``, m, in the frame of ``points``; or a full (4, 4) grasp
        pose / :class:`GraspFrame` (then ``grasp_rotation`` must be None).
    grasp_rotation : ndarray, shape (3, 3), optional
        Grasp axes as columns in the frame of ``points``, z pointing up (away from
        the package). None means identity.
    d_c : float or ndarray, shape (4,)
        Grasp centre to the farthest edge of the suction cup, m.
    d_f : float or ndarray, shape (4,)
        Grasp centre to the package edge, m, per edge or shared.
    yaw_rad : float, default 0
        Rotation of the edge directions (+x, +y, -x, -y) about the grasp z axis, rad.
    half_width : float, default 0.015
        Half-width of each strip across its direction, m.
    sector_half_angle_rad : float, optional
        Use sectors of this half-angle (rad) with the radial distance as ``w``
        instead of strips (see :class:`StripGeometry`); π/4 for sparse marker clouds.
    method : {"huber", "ransac"}, default "huber"
        Robust regression; see :class:`RobustStripEstimator`.
    min_points : int, default 8
        Minimum points (and inliers) per strip.
    random_state : int, Generator or None, default 0
        RANSAC seed.

    Returns
    -------
    CurvatureEstimate
        ``.theta`` (4,) rad, ``> 0`` for a surface dropping outward; check
        ``.all_ok`` / per-edge ``.status`` before use.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> xy = rng.uniform(-0.2, 0.2, size=(4000, 2))
    >>> r = np.abs(xy).max(axis=1)                       # distance along the nearest axis
    >>> z = -np.tan(0.1) * np.clip(r - 0.03, 0.0, None)  # 0.1 rad sag beyond the cup
    >>> est = estimate_curvature(np.c_[xy, z], np.zeros(3), d_c=0.03, d_f=0.2)
    >>> np.round(est.theta, 6).tolist(), est.all_ok
    ([0.1, 0.1, 0.1, 0.1], True)
    """
    if isinstance(grasp_center, GraspFrame) or np.shape(grasp_center) == (4, 4):
        if grasp_rotation is not None:
            raise ValidationError(
                "grasp_rotation must be None when grasp_center is a GraspFrame or a (4, 4) pose"
            )
        grasp = as_grasp_frame("grasp_center", grasp_center)
    else:
        rot = np.eye(3) if grasp_rotation is None else grasp_rotation
        grasp = GraspFrame(center=grasp_center, rotation=rot)
    est, strips = _strip_estimator(d_c, d_f, yaw_rad, half_width, sector_half_angle_rad,
                                   method, min_points, random_state)
    return est.estimate(points, grasp, strips)


def estimate_curvature_batch(
    clouds: Sequence[np.ndarray] | np.ndarray,
    grasps: GraspFrame | np.ndarray | Sequence[GraspFrame | np.ndarray],
    *,
    d_c: float | np.ndarray,
    d_f: float | np.ndarray,
    yaw_rad: float = 0.0,
    half_width: float = DEFAULT_HALF_WIDTH,
    sector_half_angle_rad: float | None = None,
    method: str = "huber",
    min_points: int = 8,
    random_state: int | np.random.Generator | None = 0,
) -> list[CurvatureEstimate]:
    """Curvatures of many small clouds in one vectorised call (motion-capture frames).

    Gives the same result as :func:`estimate_curvature` frame by frame; with
    ``method="huber"`` all strips of all frames are fitted together.

    Parameters
    ----------
    clouds : sequence of ndarray, shape (N_i, 3), or ndarray, shape (F, N, 3)
        One cloud per frame, m; missing markers may be NaN rows.
    grasps : GraspFrame, ndarray (4, 4), sequence of those, or ndarray (F, 4, 4)
        One grasp pose for all frames, or one per frame (z up).
    d_c, d_f, yaw_rad, half_width, sector_half_angle_rad, method, min_points, random_state
        As in :func:`estimate_curvature`.

    Returns
    -------
    list of CurvatureEstimate
        One per frame.
    """
    est, strips = _strip_estimator(d_c, d_f, yaw_rad, half_width, sector_half_angle_rad,
                                   method, min_points, random_state)
    return est.estimate_many(clouds, grasps, strips)
