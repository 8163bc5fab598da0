"""One suite run over every CurvatureEstimator implementation, including a minimal one."""

from __future__ import annotations

import doctest
import math
import types

import numpy as np
import pytest
from sklearn.base import clone

from fosplan.perception import (
    CurvatureEstimate,
    CurvatureEstimator,
    EdgeStatus,
    GraspFrame,
    LineFit,
    RobustStripEstimator,
    StripGeometry,
    curvature,
    line_fit_on_inliers,
)

D_C, D_F = 0.03, 0.20
ANGLES = (0.07, 0.18, -0.04, 0.3)
STRIPS = StripGeometry(d_c=D_C, d_f=D_F)
GRASP = GraspFrame(center=np.zeros(3))


class PlainLeastSquares(CurvatureEstimator):
    """The smallest possible extension: ordinary least squares on the whole strip."""

    def _fit_line(self, w: np.ndarray, h: np.ndarray) -> LineFit:
        return line_fit_on_inliers(w, h, np.ones(w.size, dtype=bool))


IMPLEMENTATIONS = {
    "huber-irls": lambda: RobustStripEstimator(),
    "huber-sklearn": lambda: RobustStripEstimator(huber_solver="sklearn"),
    "ransac": lambda: RobustStripEstimator(method="ransac"),
    "plain-lsq": lambda: PlainLeastSquares(),
}


@pytest.fixture(params=list(IMPLEMENTATIONS), ids=list(IMPLEMENTATIONS))
def impl(request: pytest.FixtureRequest) -> CurvatureEstimator:
    return IMPLEMENTATIONS[request.param]()


@pytest.fixture(scope="module")
def clouds(surf: types.ModuleType) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(41)
    exact = surf.package_cloud(rng, [surf.tilted(a) for a in ANGLES], n=10_000)
    noisy = exact.copy()
    noisy[:, 2] += rng.normal(0.0, 1e-3, len(noisy))
    return {"exact": exact, "noisy": noisy}


def test_result_type_and_edge_order(impl: CurvatureEstimator, clouds: dict) -> None:
    est = impl.estimate(clouds["noisy"], GRASP, STRIPS)
    assert isinstance(est, CurvatureEstimate)
    assert [e.edge for e in est.edges] == [1, 2, 3, 4]
    assert est.theta.shape == est.stderr.shape == (4,)
    assert est.all_ok
    for e in est.edges:
        assert 0 < e.n_points <= e.n_candidates
        assert e.stderr_rad > 0


def test_exact_planes(impl: CurvatureEstimator, clouds: dict) -> None:
    est = impl.estimate(clouds["exact"], GRASP, STRIPS)
    np.testing.assert_allclose(est.theta, ANGLES, atol=1e-9)


def test_gaussian_noise_within_five_standard_errors(impl: CurvatureEstimator, clouds: dict) -> None:
    est = impl.estimate(clouds["noisy"], GRASP, STRIPS)
    # The reported standard error is honest: the truth lies within 5 of them.
    assert (np.abs(est.theta - ANGLES) < 5 * est.stderr).all()


def test_status_and_nan_go_together(impl: CurvatureEstimator, clouds: dict) -> None:
    sparse = clouds["noisy"][clouds["noisy"][:, 0] > 0.02]
    est = impl.estimate(sparse, GRASP, STRIPS)
    for e in est.edges:
        assert e.ok == math.isfinite(e.theta_rad) == (e.status is EdgeStatus.OK)


def test_deterministic_and_batch_consistent(impl: CurvatureEstimator, clouds: dict) -> None:
    a = impl.estimate(clouds["noisy"], GRASP, STRIPS)
    b = impl.estimate(clouds["noisy"], GRASP, STRIPS)
    np.testing.assert_array_equal(a.theta, b.theta)
    many = impl.estimate_many([clouds["noisy"], clouds["exact"]], GRASP, STRIPS)
    np.testing.assert_allclose(many[0].theta, a.theta, atol=1e-12)


def test_parameters_protocol(impl: CurvatureEstimator) -> None:
    params = impl.get_params()
    assert params["min_points"] == 8
    twin = clone(impl)
    assert type(twin) is type(impl) and twin.get_params() == params
    twin.set_params(min_points=5)
    assert twin.min_points == 5 and impl.min_points == 8
    with pytest.raises(ValueError, match="'bogus' is not a parameter"):
        twin.set_params(bogus=1)


def test_repr_shows_changed_parameters() -> None:
    assert repr(RobustStripEstimator()) == "RobustStripEstimator()"
    assert repr(RobustStripEstimator(method="ransac", min_points=4)) == (
        "RobustStripEstimator(method='ransac', min_points=4)"
    )


def test_base_class_is_abstract() -> None:
    with pytest.raises(TypeError, match="abstract"):
        CurvatureEstimator()  # type: ignore[abstract]

    class Incomplete(CurvatureEstimator):
        pass

    with pytest.raises(TypeError, match="_fit_line"):
        Incomplete()  # type: ignore[abstract]


def test_generator_random_state(surf: types.ModuleType, clouds: dict) -> None:
    est = RobustStripEstimator(method="ransac", random_state=np.random.default_rng(1))
    res = est.estimate(clouds["noisy"], GRASP, STRIPS)
    assert res.all_ok
    # θ_j of the tilted planes is ANGLES[j]. The cloud carries σ = 1 mm of Gaussian depth
    # noise, so a least-squares slope over a strip's points w has standard error
    # σ / sqrt(Σ (w - w̄)²), scaled by dθ/dk = cos²θ for θ = arctan(-k): about 1.1 mrad
    # over the ~300 points of a strip (computed here from the strip, not taken from the
    # estimator). |θ̂ - θ| < 5 of them fails by chance with probability < 1e-6 per edge.
    # RANSAC must keep (nearly) all of the strip as inliers for that bound to apply.
    for j, angle in enumerate(ANGLES):
        strip = clouds["noisy"][surf.strip_mask(clouds["noisy"], j, D_C, D_F)]
        assert res.edges[j].n_points >= 0.9 * len(strip)
        se = surf.slope_stderr(surf.along(strip, j), 1e-3) * math.cos(angle) ** 2
        assert abs(res.theta[j] - angle) < 5 * se, (j, res.theta[j], angle, se)
    # a Generator seeded alike draws the same RANSAC samples: the same angles
    twin = RobustStripEstimator(method="ransac", random_state=np.random.default_rng(1))
    np.testing.assert_array_equal(twin.estimate(clouds["noisy"], GRASP, STRIPS).theta, res.theta)


def test_docstring_examples_run() -> None:
    failures, tried = doctest.testmod(curvature, raise_on_error=False, verbose=False)
    assert tried > 0 and failures == 0
