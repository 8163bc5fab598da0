"""Jerk-limited output: Ruckig segments following a planned trajectory, FOS re-checked.

Ground truth: Ruckig's motion is piecewise cubic with |jerk| <= the limit, so between
any two of its samples the change of acceleration over the interval (the mean jerk
there) is within the limit; the output starts and ends in the planned states; it never
runs ahead of the planned timing; a box average of a motion bounds its jerk by the
spread of its acceleration over the window.
"""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core import Trajectory
from fosplan.core.limits import JointLimits
from fosplan.errors import ValidationError
from fosplan.planning import JerkStatus, jerk_limit, joint_path, plan, time_optimal
from fosplan.planning.jerk import smoothing_window, windowed_peak_jerk
from fosplan.planning.limit_check import check_executed
from fosplan.robot import Robot


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


@pytest.fixture(scope="module")
def fast(robot: Robot) -> Trajectory:
    """The time-optimal tau1: joint accelerations step at every grid point."""
    path = joint_path(robot, "tau1").path
    timed = time_optimal(path, robot.limits)
    assert timed.success and timed.trajectory is not None
    return timed.trajectory


def _mean_jerk(traj: Trajectory) -> np.ndarray:
    """(T - 1, n): change of acceleration over each sample interval / its length."""
    return np.diff(traj.qdd, axis=0) / np.diff(traj.t)[:, None]


def test_the_output_obeys_every_limit_and_joins_the_planned_end_states(
        robot: Robot, fast: Trajectory) -> None:
    res = jerk_limit(fast, robot.limits)
    assert res.ok and res.trajectory is not None
    out = res.trajectory
    lim = robot.limits
    # the mean jerk over every sample interval is within the limit (round-off only)
    assert (np.abs(_mean_jerk(out)) <= lim.jerk * (1 + 1e-6) + 1e-9).all()
    lim.check(out.q, out.qd, out.qdd)
    assert check_executed(out, lim).executable
    np.testing.assert_allclose(out.q[0], fast.q[0], atol=1e-12)
    np.testing.assert_allclose(out.q[-1], fast.q[-1], atol=1e-9)
    for a in (out.qd[0], out.qd[-1], out.qdd[0], out.qdd[-1]):
        np.testing.assert_allclose(a, 0.0, atol=1e-9)
    # the time-optimal trajectory steps its accelerations: its jerk is far above the limit
    assert (res.peak_jerk_in / lim.jerk).max() > 5
    # the jerk limit costs time, never saves it
    assert res.added_s > 0
    assert res.duration_s == pytest.approx(out.duration)
    assert res.to_dict()["peak_jerk_ratio"] == pytest.approx((res.peak_jerk / lim.jerk).max())


def test_the_box_average_bounds_the_jerk_by_the_acceleration_spread() -> None:
    # one joint, rest to rest: qdd = a sin(w t) over one period, acceleration spread 2a
    a, w = 2.0, 2 * np.pi
    t = np.linspace(0.0, 1.0, 401)
    pos, vel, acc = a / w * t - a / w**2 * np.sin(w * t), a / w * (1 - np.cos(w * t)), \
        a * np.sin(w * t)
    traj = Trajectory(t, pos[:, None], vel[:, None], acc[:, None])
    jerk = np.array([20.0])
    assert smoothing_window(traj, jerk) == pytest.approx(2 * a / jerk[0], rel=1e-6)
    limits = JointLimits(np.array([-10.0]), np.array([10.0]), np.array([5.0]),
                         np.array([3.0]), jerk=jerk)
    res = jerk_limit(traj, limits)
    assert res.ok
    # the averaged reference lasts one window longer; Ruckig adds nothing where the
    # reference is already jerk-feasible
    assert res.duration_s == pytest.approx(traj.duration + 2 * a / jerk[0], abs=0.02)
    np.testing.assert_allclose(res.trajectory.q[-1], pos[-1], atol=1e-9)
    assert (np.abs(_mean_jerk(res.trajectory)) <= jerk * (1 + 1e-6)).all()


def test_windowed_peak_jerk_of_a_known_cubic() -> None:
    # q = c t^3: jerk 6c everywhere, reproduced exactly by the quintic interpolant
    c = 1.5
    t = np.linspace(0.0, 1.0, 21)
    traj = Trajectory(t, (c * t**3)[:, None], (3 * c * t**2)[:, None], (6 * c * t)[:, None])
    np.testing.assert_allclose(windowed_peak_jerk(traj), 6 * c, rtol=1e-9)
    np.testing.assert_allclose(traj.peak_jerk()[0], 6 * c, rtol=1e-9)


class _AccelerationFOS:
    """FOS falling with the largest joint acceleration: 2 - max|qdd| / a_ref."""

    threshold = 1.0

    def __init__(self, a_ref: float) -> None:
        self.a_ref = a_ref

    def __call__(self, t, q, qd, qdd):
        f = 2.0 - np.abs(qdd).max(axis=1) / self.a_ref
        return np.repeat(f[:, None], 4, axis=1)


def test_a_failed_fos_recheck_slows_down_until_the_threshold_holds(
        robot: Robot, fast: Trajectory) -> None:
    a_peak = float(np.abs(fast.qdd).max())
    # the planned motion has FOS 2 - a_peak / a_ref; the threshold sits just above the
    # FOS of the motion at 1.1 x the duration, so at least one slow-down is needed
    fos = _AccelerationFOS(a_ref=a_peak)
    threshold = 2.0 - 1.0 / 1.1**2 + 0.01
    res = jerk_limit(fast, robot.limits, fos=fos, threshold=threshold)
    assert res.ok and res.slowdown > 1.0
    assert res.min_fos >= threshold
    assert res.trajectory is not None and res.trajectory.fos is not None
    assert res.trajectory.fos.min() == pytest.approx(res.min_fos)
    # an unreachable threshold ends INFEASIBLE with the reason, no trajectory
    bad = jerk_limit(fast, robot.limits, fos=fos, threshold=1.99, max_slowdown=1.1)
    assert bad.status is JerkStatus.INFEASIBLE and bad.trajectory is None
    assert "keeps FOS < 1.99" in bad.reason


def test_bad_arguments_are_refused(robot: Robot, fast: Trajectory) -> None:
    lim = robot.limits
    no_jerk = JointLimits(lim.lower, lim.upper, lim.velocity, lim.acceleration, lim.names)
    with pytest.raises(ValidationError, match="no jerk limits"):
        jerk_limit(fast, no_jerk)
    with pytest.raises(ValidationError, match=r"jerk\[2\] = -1 rad/s\^3"):
        jerk_limit(fast, lim, jerk=[1, 1, -1, 1, 1, 1, 1])
    with pytest.raises(ValidationError, match="waypoint_dt"):
        jerk_limit(fast, lim, waypoint_dt=2.0)
    with pytest.raises(ValidationError, match="sample_dt"):
        jerk_limit(fast, lim, sample_dt=0.1)


def test_plan_returns_the_jerk_limited_trajectory(robot: Robot) -> None:
    fos = _AccelerationFOS(a_ref=1e3)  # never binding: FOS about 2
    res = plan(robot, "tau1", fos, strategy="optimized", jerk_limited=True)
    assert res.ok and res.jerk is not None and res.jerk.ok
    assert res.trajectory is res.jerk.trajectory
    assert res.duration_s == pytest.approx(res.jerk.duration_s)
    assert "jerk_limit" in res.to_dict()
    plain = plan(robot, "tau1", fos, strategy="optimized")
    assert plain.jerk is None and plain.duration_s < res.duration_s
