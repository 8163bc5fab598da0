"""Time laws: the smoothed profile against its definition, and what it guarantees."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.errors import ValidationError
from fosplan.planning import PathProfile
from fosplan.planning.profile import SmoothedProfile


def _triangle() -> PathProfile:
    # s from 0 to 1: sd 0 -> 2 -> 0 at s = 0, 0.5, 1, so sdd = +-4 1/s^2 and T = 1 s
    return PathProfile(np.array([0.0, 0.5, 1.0]), np.array([0.0, 2.0, 0.0]))


def test_the_smoothed_law_is_the_window_mean_of_the_law() -> None:
    base, w = _triangle(), 0.05
    law = SmoothedProfile(base, w)
    assert law.duration == pytest.approx(base.duration + w)
    t = np.linspace(0.0, law.duration, 203)
    s, sd, sdd = law.evaluate(t)
    # definition: (1/w) int_{t-w}^{t} s, by the trapezoidal rule on 4001 points (the
    # integrand is piecewise quadratic: error ~ w^3 s'' / 4000^2, far below 1e-9)
    tau = t[:, None] - w + np.linspace(0.0, w, 4001)[None, :]
    inner = base.evaluate(tau.ravel())[0].reshape(tau.shape)
    np.testing.assert_allclose(s, np.trapezoid(inner, tau, axis=1) / w, atol=1e-9)
    # its derivatives are the means of the law's: (s(t) - s(t - w)) / w, (sd(t) - sd(t - w)) / w
    s1, sd1, _ = base.evaluate(t)
    s0, sd0, _ = base.evaluate(t - w)
    np.testing.assert_allclose(sd, (s1 - s0) / w, atol=1e-12)
    np.testing.assert_allclose(sdd, (sd1 - sd0) / w, atol=1e-12)
    # so the path acceleration ramps from +4 to -4 over w instead of jumping, and never
    # leaves the law's range; the law starts and ends at rest, on the path's ends
    assert np.abs(sdd).max() <= 4.0 + 1e-12
    mid = (t > 0.5) & (t < 0.5 + w)
    assert (np.abs(sdd[mid]) < 4.0).all()
    assert s[0] == 0.0 and s[-1] == 1.0 and (np.diff(s) >= 0).all()
    assert sd[0] == 0.0 and sd[-1] == 0.0 and sdd[0] == 0.0


def test_smoothing_needs_a_law_at_rest_and_a_positive_window() -> None:
    with pytest.raises(ValidationError, match="window_s = 0 s must be > 0 s"):
        SmoothedProfile(_triangle(), 0.0)
    moving = PathProfile(np.array([0.0, 1.0]), np.array([1.0, 1.0]))
    with pytest.raises(ValidationError, match="must start and end at rest"):
        SmoothedProfile(moving, 0.01)


def test_path_derivatives_in_one_pass_equal_scipys_per_order() -> None:
    from fosplan.errors import ShapeError
    from fosplan.planning import JointPath

    rng = np.random.default_rng(3)
    knots = np.concatenate([[0.0], np.sort(rng.random(9)), [1.0]])
    path = JointPath(knots, rng.normal(size=(11, 7)))
    # random positions, the knots themselves (interval boundaries) and the ends
    s = np.concatenate([rng.random(500), knots, [0.0, 1.0, 1.0 + 5e-10, -5e-10]])
    got = path.derivatives(s)
    for order in range(3):
        want = path(s, order)
        np.testing.assert_allclose(got[order], want, rtol=1e-12,
                                   atol=1e-12 * np.abs(want).max())
    with pytest.raises(ValidationError, match=r"s must lie in \[0, 1\]"):
        path.derivatives(np.array([0.5, 1.2]))
    with pytest.raises(ShapeError):
        path.derivatives(np.zeros((2, 2)))
