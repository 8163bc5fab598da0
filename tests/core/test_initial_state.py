"""θ_j(0): one definition for real runs, testbed recordings and the calibration."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core.initial_state import THETA0_FRAMES, initial_curvature
from fosplan.errors import ShapeError, ValidationError


def test_median_and_spread_of_the_first_valid_frames() -> None:
    th = np.full((30, 4), np.nan)
    th[5:, 0] = 0.2
    th[:, 1] = np.arange(30) * 0.01
    theta0, spread = initial_curvature(th, n_frames=3)
    assert theta0[0] == 0.2 and spread[0] == pytest.approx(0.0, abs=1e-15)
    assert theta0[1] == pytest.approx(0.01)              # median of 0, 0.01, 0.02
    assert spread[1] == pytest.approx(0.01)              # their sample std
    assert np.isnan(theta0[2:]).all() and np.isnan(spread[2:]).all()


def test_invalid_frames_are_skipped_even_when_finite() -> None:
    rng = np.random.default_rng(0)
    th = 0.3 + 0.01 * rng.standard_normal((100, 4))
    ok = np.ones_like(th, dtype=bool)
    th[:10, 2] = 5.0                                      # outliers flagged invalid
    ok[:10, 2] = False
    theta0, _ = initial_curvature(th, ok)
    assert theta0[2] == pytest.approx(np.median(th[10:10 + THETA0_FRAMES, 2]))


def test_default_frame_count_is_the_shared_constant() -> None:
    th = np.arange(200.0)[:, None].repeat(4, axis=1)
    theta0, _ = initial_curvature(th)
    np.testing.assert_allclose(theta0, np.median(np.arange(THETA0_FRAMES)))


def test_bad_input_is_refused() -> None:
    with pytest.raises(ShapeError):
        initial_curvature(np.zeros(5))
    with pytest.raises(ShapeError):
        initial_curvature(np.zeros((5, 4)), np.ones((5, 3), dtype=bool))
    with pytest.raises(ValidationError, match="n_frames"):
        initial_curvature(np.zeros((5, 4)), n_frames=0)


def test_recordings_and_mocap_series_use_it(tmp_path) -> None:
    """A testbed recording's θ(0) and a MoCap series' θ(0) are the same rule."""
    from fosplan.perception.mocap import CurvatureSeries

    rng = np.random.default_rng(1)
    th = 0.25 + 0.02 * rng.standard_normal((60, 4))
    ok = rng.random((60, 4)) > 0.2
    series = CurvatureSeries(name="s", t=np.arange(60) / 240, theta=th,
                             stderr=np.zeros_like(th), n_points=np.full((60, 4), 9), ok=ok,
                             tilt=np.zeros_like(th), tool_speed=np.zeros(60))
    a, sa = series.initial()
    b, sb = initial_curvature(np.where(ok, th, np.nan))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(sa, sb)
