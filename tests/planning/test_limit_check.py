"""The dense limit check: analytic peaks, and the compiled kernel against the numpy path."""

from __future__ import annotations

import numpy as np
import pytest

import fosplan.planning.limit_check as limit_check
from fosplan.errors import ValidationError
from fosplan.planning import JointPath, PathProfile, joint_path, time_optimal
from fosplan.planning.limit_check import check_limits
from fosplan.robot import Robot


def _both(monkeypatch: pytest.MonkeyPatch, *args, **kw):
    """check_limits with the compiled kernel, then with the numpy path."""
    fast = check_limits(*args, **kw)
    with monkeypatch.context() as m:
        m.setattr(limit_check, "_HAS_NUMBA", False)
        ref = check_limits(*args, **kw)
    return fast, ref


def _line(delta: np.ndarray) -> JointPath:
    # collinear knots: the not-a-knot spline is the line q0 + s delta, q'(s) = delta
    s = np.linspace(0.0, 1.0, 9)
    return JointPath(s, 0.1 + s[:, None] * delta[None, :])


@pytest.mark.parametrize("compiled", [True, False])
def test_peaks_of_a_line_under_a_triangle_law_are_analytic(
        compiled: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    # sd 0 -> 2 -> 0 at s = 0, 0.5, 1: sdd = +-4 1/s^2, so |qd| peaks at 2 |delta| and
    # |qdd| = |q' sdd| = 4 |delta| (q'' = 0 on a line), at every time
    robot = Robot()
    delta = np.array([0.5, -1.0, 0.25, 2.0, -0.75, 1.5, -0.1])
    law = PathProfile(np.array([0.0, 0.5, 1.0]), np.array([0.0, 2.0, 0.0]))
    monkeypatch.setattr(limit_check, "_HAS_NUMBA", compiled)
    got = check_limits(_line(delta), law, robot.limits, rate_hz=500.0)
    np.testing.assert_allclose(got.velocity_ratio * robot.limits.velocity, 2 * np.abs(delta),
                               rtol=1e-12)
    np.testing.assert_allclose(got.acceleration_ratio * robot.limits.acceleration,
                               4 * np.abs(delta), rtol=1e-9)
    # 501 dense times (the 3 grid times among them) and the 3 grid times from the left
    assert got.n_samples == 501 + 3


@pytest.mark.parametrize("task", ["tau1", "tau3", "tau5", "tau6"])
def test_the_compiled_check_is_the_numpy_check_bit_for_bit(
        task: str, monkeypatch: pytest.MonkeyPatch) -> None:
    robot = Robot()
    path = joint_path(robot, task).path
    timed = time_optimal(path, robot.limits)
    rng = np.random.default_rng(3)
    laws = [timed.profile, timed.profile.time_scaled(1.37)]
    for _ in range(3):  # rough laws: random grid velocities, at rest at both ends
        grid = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0.0, 1.0, 40)]))
        sd = np.concatenate([[0.0], rng.uniform(0.05, 2.0, 40), [0.0]])
        laws.append(PathProfile(grid, sd))
    for law in laws:
        extra = rng.uniform(0.0, law.duration, 17)
        for kw in ({}, {"times": extra}, {"rate_hz": 250.0}):
            fast, ref = _both(monkeypatch, path, law, robot.limits, **kw)
            assert np.array_equal(fast.velocity_ratio, ref.velocity_ratio)
            assert np.array_equal(fast.acceleration_ratio, ref.acceleration_ratio)
            assert fast.n_samples == ref.n_samples


def test_a_law_beyond_the_path_is_refused_as_before(monkeypatch: pytest.MonkeyPatch) -> None:
    # grid points up to s = 1.5: the path positions leave [0, 1]; the kernel hands over
    # to the numpy path, which names the range
    robot = Robot()
    law = PathProfile(np.array([0.0, 0.75, 1.5]), np.array([0.0, 1.0, 0.0]))
    for numba in (True, False):
        monkeypatch.setattr(limit_check, "_HAS_NUMBA", numba)
        with pytest.raises(ValidationError, match=r"s must lie in \[0, 1\]"):
            check_limits(_line(np.ones(7)), law, robot.limits)
