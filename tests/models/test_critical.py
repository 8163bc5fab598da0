"""Eq. 7: critical points before a drop, and the experiments near failure."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.errors import ShapeError, ValidationError
from fosplan.models.critical import (
    FEATURE_NAMES,
    critical_point,
    near_failure,
    waypoint_features,
)

FS = 240.0
T_DROP = 1.5
WINDOW = 0.25


def _recording() -> dict[str, np.ndarray]:
    """2 s at 240 Hz, drop at 1.5 s; known peaks inside and (larger) outside the window."""
    t = np.arange(0, 2.0, 1 / FS)
    n = t.size
    theta = np.full((n, 4), 0.1)
    amp = np.full((n, 4), 0.01)
    lat = np.zeros((n, 4))
    ax = np.full(n, 9.81)

    def at(s: float) -> int:
        return int(np.argmin(np.abs(t - s)))

    # Inside 1.25 s < t < 1.5 s: the maxima Eq. 7 must find, on different edges.
    theta[at(1.30), 1] = 0.40
    amp[at(1.45), 2] = 0.20
    lat[at(1.35), 0] = 5.0
    ax[at(1.40)] = 15.0
    # Outside: larger values before the window, and after the drop.
    theta[at(1.00), 0] = 0.9
    amp[at(1.10), 3] = 0.9
    lat[at(0.50), 2] = 50.0
    ax[at(1.20)] = 90.0
    after = t >= T_DROP
    theta[after] = np.nan  # no curvature once the package is gone
    amp[after] = np.nan
    lat[at(1.60), 1] = 70.0
    ax[at(1.70)] = 99.0
    return {"t": t, "theta": theta, "amplitude": amp, "lateral": lat, "axial": ax}


def test_feature_order_is_the_papers() -> None:
    assert FEATURE_NAMES == ("theta", "amplitude", "lateral", "axial")


def test_critical_point_takes_the_window_maxima_over_edges() -> None:
    rec = _recording()
    c = critical_point(**rec, drop_time_s=T_DROP, window_s=WINDOW)
    np.testing.assert_array_equal(c, [0.40, 0.20, 5.0, 15.0])
    assert c.shape == (4,)


def test_wider_window_reaches_the_earlier_peaks() -> None:
    rec = _recording()
    c = critical_point(**rec, drop_time_s=T_DROP, window_s=0.45)  # 1.05 s < t < 1.5 s
    np.testing.assert_array_equal(c, [0.40, 0.9, 5.0, 90.0])


def test_window_is_open_at_both_ends() -> None:
    t = np.array([1.0, 1.1, 1.2, 1.3])
    theta = np.array([[9.0], [1.0], [2.0], [8.0]])  # peaks exactly at t_f - T and at t_f
    c = critical_point(t, theta, theta, theta, theta[:, 0], drop_time_s=1.3, window_s=0.3)
    np.testing.assert_array_equal(c, [2.0, 2.0, 2.0, 2.0])


def test_non_finite_entries_are_skipped_component_wise() -> None:
    rec = _recording()
    inside = (rec["t"] > T_DROP - WINDOW) & (rec["t"] < T_DROP)
    i = int(np.flatnonzero(inside)[3])
    rec["theta"][i, 3] = np.inf  # a numerical glitch must not become the maximum
    rec["amplitude"][inside, :2] = np.nan
    c = critical_point(**rec, drop_time_s=T_DROP, window_s=WINDOW)
    np.testing.assert_array_equal(c, [0.40, 0.20, 5.0, 15.0])


def test_window_without_finite_feature_names_it() -> None:
    rec = _recording()
    inside = (rec["t"] > T_DROP - WINDOW) & (rec["t"] < T_DROP)
    rec["amplitude"][inside] = np.nan
    with pytest.raises(ValidationError, match=r"amplitude \(rad\) has no finite value"):
        critical_point(**rec, drop_time_s=T_DROP, window_s=WINDOW)


def test_empty_window_is_an_error() -> None:
    rec = _recording()
    with pytest.raises(ValidationError, match="no frame in the window"):
        critical_point(**rec, drop_time_s=-1.0, window_s=WINDOW)


@pytest.mark.parametrize("window", [0.0, -0.1, float("nan")])
def test_bad_window_is_rejected(window: float) -> None:
    with pytest.raises(ValidationError, match="window_s"):
        critical_point(**_recording(), drop_time_s=T_DROP, window_s=window)


def test_shape_mismatch_is_rejected() -> None:
    rec = _recording()
    rec["lateral"] = rec["lateral"][:, :3]
    with pytest.raises(ShapeError, match="one shape"):
        critical_point(**rec, drop_time_s=T_DROP, window_s=WINDOW)
    rec = _recording()
    rec["axial"] = rec["axial"][:-1]
    with pytest.raises(ShapeError):
        critical_point(**rec, drop_time_s=T_DROP, window_s=WINDOW)


def test_waypoint_features_stack_per_edge_with_shared_axial_load() -> None:
    th = np.arange(8.0).reshape(2, 4)
    x = waypoint_features(th, th + 10, th + 20, np.array([5.0, 6.0]))
    assert x.shape == (2, 4, 4)
    np.testing.assert_array_equal(x[1, 2], [6.0, 16.0, 26.0, 6.0])
    np.testing.assert_array_equal(x[..., 3], [[5.0] * 4, [6.0] * 4])


def test_near_failure_picks_the_boundary_of_each_group() -> None:
    groups = ["A", "A", "A", "A", "B", "B", "C", "C", "C"]
    speed = [0.4, 0.6, 0.8, 1.0, 0.5, 1.0, 0.3, 0.7, 0.9]
    dropped = [False, False, True, True, False, False, False, True, True]
    sel = near_failure(groups, speed, dropped)
    # A: fastest success 0.6 (index 1), slowest failure 0.8 (index 2); B has no
    # failure; C: success 0.3 (6), failure 0.7 (7).
    np.testing.assert_array_equal(sel.survived, [1, 6])
    np.testing.assert_array_equal(sel.failed, [2, 7])
    assert sel.groups == ("A", "C")
    both = near_failure(groups, speed, dropped, per_group=2)
    np.testing.assert_array_equal(both.survived, [0, 1, 6])
    np.testing.assert_array_equal(both.failed, [2, 3, 7, 8])
    assert not sel.failed.flags.writeable


def test_near_failure_accepts_tuple_groups_and_rejects_bad_input() -> None:
    groups = [("P11", 1), ("P11", 1), ("P12", 1)]
    sel = near_failure(groups, [1.0, 2.0, 1.0], np.array([0, 1, 1]))
    np.testing.assert_array_equal(sel.failed, [1])
    with pytest.raises(ShapeError, match="dropped"):
        near_failure(groups, [1.0, 2.0, 1.0], [True, False])
    with pytest.raises(ValidationError, match="booleans"):
        near_failure(groups, [1.0, 2.0, 1.0], [0, 2, 1])
    with pytest.raises(ValidationError, match="per_group"):
        near_failure(groups, [1.0, 2.0, 1.0], [True, False, True], per_group=0)
    with pytest.raises(ValidationError, match="not finite"):
        near_failure(groups, [1.0, np.nan, 1.0], [True, False, True])
