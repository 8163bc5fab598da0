"""Perception: package curvature at the suction cup from point clouds (Eq. 1 of the paper).

:func:`estimate_curvature` is the ordinary entry point; :class:`CurvatureEstimator`
is the extension point for new estimators.

Modules: :mod:`~fosplan.perception.grasp` (grasp frame, strip geometry),
:mod:`~fosplan.perception.results` (result types), :mod:`~fosplan.perception.base`
(the estimator base class), :mod:`~fosplan.perception.strip` and
:mod:`~fosplan.perception.surface` (the estimators), :mod:`~fosplan.perception.curvature`
(the functional entry points), :mod:`~fosplan.perception.pickup` and
:mod:`~fosplan.perception.mocap` (the depth-camera and motion-capture front ends).
"""

from __future__ import annotations

from fosplan.perception.base import CurvatureEstimator, LineFit, line_fit_on_inliers
from fosplan.perception.curvature import estimate_curvature, estimate_curvature_batch
from fosplan.perception.grasp import DEFAULT_HALF_WIDTH, N_EDGES, GraspFrame, StripGeometry
from fosplan.perception.pickup import pickup_curvature
from fosplan.perception.results import CurvatureEstimate, EdgeCurvature, EdgeStatus
from fosplan.perception.strip import METHODS, MIN_HUBER_POINTS, RobustStripEstimator

__all__ = [
    "DEFAULT_HALF_WIDTH",
    "METHODS",
    "MIN_HUBER_POINTS",
    "N_EDGES",
    "CurvatureEstimate",
    "CurvatureEstimator",
    "EdgeCurvature",
    "EdgeStatus",
    "GraspFrame",
    "LineFit",
    "RobustStripEstimator",
    "StripGeometry",
    "estimate_curvature",
    "estimate_curvature_batch",
    "line_fit_on_inliers",
    "pickup_curvature",
]
