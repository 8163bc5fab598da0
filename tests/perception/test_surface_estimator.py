"""SurfaceFitEstimator sits on the CurvatureEstimator base: protocol, input checks, truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn.base import clone

from fosplan.errors import ShapeError, ValidationError
from fosplan.perception import CurvatureEstimator, EdgeStatus, GraspFrame, StripGeometry
from fosplan.perception.surface import SurfaceFitEstimator

D_C, D_F = 0.02, 0.15
STRIPS = StripGeometry(d_c=D_C, d_f=D_F)
GRASP = GraspFrame(center=np.zeros(3))
ALPHA = 0.2  # rad, tilt of the plane about the grasp y axis


def _tilted_plane(n: int = 400) -> np.ndarray:
    """Plane h = -tan(ALPHA) x: θ = ALPHA on edge 1 (+x), -ALPHA on edge 3, 0 on 2 and 4."""
    xy = np.random.default_rng(3).uniform(-D_F, D_F, size=(n, 2))
    return np.c_[xy, -math.tan(ALPHA) * xy[:, 0]]


def test_is_a_curvature_estimator() -> None:
    assert issubclass(SurfaceFitEstimator, CurvatureEstimator)
    with pytest.raises(NotImplementedError, match="one surface per frame"):
        SurfaceFitEstimator()._fit_line(np.zeros(3), np.zeros(3))


def test_parameters_protocol() -> None:
    est = SurfaceFitEstimator()
    assert est.get_params() == {
        "epsilon": 1.35, "min_edge_points": 2, "min_points": 8,
        "min_reach_fraction": 0.5, "n_iter": 8,
    }
    twin = clone(est).set_params(min_points=9)
    assert twin.min_points == 9 and est.min_points == 8
    assert repr(twin) == "SurfaceFitEstimator(min_points=9)"
    with pytest.raises(ValidationError, match="'min_span_fraction' is not a parameter"):
        twin.set_params(min_span_fraction=0.5)


def test_plane_is_recovered_exactly() -> None:
    # A plane is a quadratic surface: the fit is exact up to round-off.
    est = SurfaceFitEstimator().estimate(_tilted_plane(), GRASP, STRIPS)
    assert est.all_ok
    np.testing.assert_allclose(est.theta, [ALPHA, 0.0, -ALPHA, 0.0], atol=1e-9)


def test_base_class_input_handling() -> None:
    cloud = _tilted_plane()
    with_nan = np.vstack([cloud, np.full((2, 3), np.nan)])
    est = SurfaceFitEstimator()
    ref = est.estimate(cloud, GRASP, STRIPS)
    by_pose = est.estimate(with_nan, GRASP.pose, STRIPS)
    assert by_pose.n_dropped == 2
    np.testing.assert_array_equal(by_pose.theta, ref.theta)
    many = est.estimate_many([cloud, cloud[:5]], [GRASP, GRASP.pose], STRIPS)
    np.testing.assert_array_equal(many[0].theta, ref.theta)
    assert set(many[1].status) <= {EdgeStatus.TOO_FEW_POINTS, EdgeStatus.EMPTY_STRIP}
    with pytest.raises(ShapeError, match=r"points has shape \(4, 2\)"):
        est.estimate(np.zeros((4, 2)), GRASP, STRIPS)
    with pytest.raises(ValidationError, match="min_points = 6 must be >= 7"):
        SurfaceFitEstimator(min_points=6).estimate(cloud, GRASP, STRIPS)


def test_points_on_one_line_fail_the_fit_rather_than_count_as_too_few() -> None:
    # 200 points along +x only: plenty beyond the cup, but y, xy and y^2 vanish, so the
    # quadratic surface is singular; edge 1 is FIT_FAILED, the empty sectors EMPTY_STRIP
    x = np.linspace(0.06, 0.24, 200)
    cloud = np.column_stack([x, np.zeros_like(x), -0.1 * x])
    est = SurfaceFitEstimator(min_reach_fraction=0.0).estimate(
        cloud, GraspFrame(center=np.zeros(3)), StripGeometry(d_c=0.05, d_f=0.25))
    assert est.edges[0].status is EdgeStatus.FIT_FAILED
    assert [e.status for e in est.edges[1:]] == [EdgeStatus.EMPTY_STRIP] * 3
    few = SurfaceFitEstimator(min_points=500).estimate(
        cloud, GraspFrame(center=np.zeros(3)), StripGeometry(d_c=0.05, d_f=0.25))
    assert few.edges[0].status is EdgeStatus.TOO_FEW_POINTS
