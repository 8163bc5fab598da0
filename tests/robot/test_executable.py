"""The execution check: the interpolant the robot runs, and derivatives that fit the positions."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core import JointLimits, Trajectory
from fosplan.core.moves import joint_quintic
from fosplan.errors import JointLimitError, ShapeError, ValidationError
from fosplan.planning import AccelerationFOS, joint_path, plan
from fosplan.planning.limit_check import PLANNER_TOLERANCE
from fosplan.robot import Robot
from fosplan.robot.executable import (
    EXECUTION_TOLERANCE,
    POSITION_TOLERANCE_RAD,
    check_executable,
    require_executable,
)

#: Two joints: +-3 rad, 1 rad/s, 2 rad/s^2.
LIM2 = JointLimits(-np.full(2, 3.0), np.full(2, 3.0), np.ones(2), np.full(2, 2.0))


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


def _jump(robot: Robot) -> Trajectory:
    """The case of the issue: 2 rad on joint 2 in 1 ms, at rest at both samples."""
    q = np.zeros((2, robot.n_joints))
    q[1, 0] = 2.0
    z = np.zeros_like(q)
    return Trajectory(np.array([0.0, 0.001]), q, z, z)


def test_a_2_rad_jump_in_1_ms_is_refused(robot: Robot) -> None:
    traj = _jump(robot)
    robot.limits.check(traj.q, traj.qd, traj.qdd)  # the samples alone pass
    report = check_executable(traj, robot.limits)
    assert not report.executable and not report.consistent and not report.within_limits
    # between the samples the interpolant needs 15/8 x 2 rad / 1 ms = 3750 rad/s
    assert report.velocity_ratio[0] * robot.limits.velocity[0] == pytest.approx(3750.0)
    with pytest.raises(ValidationError, match=r"joint 1 \(iiwa_joint_1\) qd disagrees") as info:
        require_executable(traj, robot.limits)
    message = str(info.value)
    # the value, the allowance and the unit are named, and the other problems counted
    assert "2000 rad/s" in message and "rad/s between them" in message
    assert "more problems" in message and "\n" not in message


def test_velocities_that_disagree_with_the_positions_are_refused() -> None:
    # q(t) = t^2 / 2 sampled every 0.1 s, exactly, then the same samples with the time
    # axis stretched by 10 % and qd, qdd left as they were (a common editing mistake)
    t = np.linspace(0.0, 1.0, 11)
    q = np.column_stack([0.5 * t**2, 0.25 * t**2])
    qd = np.column_stack([t, 0.5 * t])
    qdd = np.column_stack([np.ones_like(t), np.full_like(t, 0.5)])
    good = Trajectory(t, q, qd, qdd)
    assert check_executable(good, LIM2).executable
    stretched = Trajectory(1.1 * t, q, qd, qdd)
    report = check_executable(stretched, LIM2)
    assert not report.consistent and report.velocity_gap_ratio[0] > 1.0
    with pytest.raises(ValidationError, match="qd disagrees with the motion between samples"):
        require_executable(stretched, LIM2)


def test_accelerations_of_another_motion_are_refused() -> None:
    # the positions and velocities of a move at 1 rad/s^2, accelerations of 5 rad/s^2
    # (beyond what any motion within the 2 rad/s^2 limit can disagree by, 2 x 2 rad/s^2)
    t = np.linspace(0.0, 1.0, 11)
    q = np.column_stack([0.5 * t**2, np.zeros_like(t)])
    qd = np.column_stack([t, np.zeros_like(t)])
    qdd = np.column_stack([np.full_like(t, -4.0), np.zeros_like(t)])
    report = check_executable(Trajectory(t, q, qd, qdd), LIM2)
    assert report.acceleration_gap_ratio[0] > 1.0 and not report.consistent
    with pytest.raises(ValidationError, match="qdd disagrees"):
        require_executable(Trajectory(t, q, qd, qdd), LIM2)


def test_a_planned_trajectory_is_accepted(robot: Robot) -> None:
    fos = AccelerationFOS.with_safe_limit(robot, 2.5, threshold=1.06)
    for task in ("tau1", "tau6"):
        res = plan(robot, joint_path(robot, task).path, fos)
        assert res.ok, res.reason
        report = require_executable(res.trajectory, robot.limits)
        # the planner keeps its executed motion within its own, tenfold tighter tolerance
        assert report.worst_limit_ratio <= 1.0 + PLANNER_TOLERANCE
        assert report.consistent


def test_the_tolerance_is_one_percent_of_the_limit() -> None:
    # a quintic move of joint 1 whose peak acceleration is 10 sqrt(3) / 3 d / T^2
    # (5.7735 d / T^2): scaled to 1.005 and to 1.02 of the 2 rad/s^2 limit
    peak = 10.0 * np.sqrt(3.0) / 3.0
    for excess, ok in ((1.005, True), (1.02, False)):
        T = 1.0
        d = excess * 2.0 * T**2 / peak
        traj = joint_quintic(np.zeros(2), np.array([d, 0.0]), T, rate_hz=50.0)
        report = check_executable(traj, LIM2)
        assert report.acceleration_ratio[0] == pytest.approx(excess, rel=1e-9)
        assert report.executable is ok
    assert EXECUTION_TOLERANCE == 0.01
    with pytest.raises(JointLimitError, match=r"acceleration reaches .* rad/s\^2 at t = .* "
                                              r"above its limit 2 rad/s\^2 by 2 % "
                                              r"\(tolerance 1 %\)"):
        require_executable(traj, LIM2)


def test_positions_between_the_samples_are_checked() -> None:
    # at rest at 2.9 rad at both samples, but the velocity sample in between sends the
    # interpolant past the 3 rad limit: the samples pass, the motion does not
    t = np.array([0.0, 1.0, 2.0])
    q = np.array([[2.9, 0.0], [2.9, 0.0], [2.9, 0.0]])
    qd = np.array([[0.0, 0.0], [0.9, 0.0], [0.0, 0.0]])
    traj = Trajectory(t, q, qd, np.zeros_like(q))
    LIM2.check(traj.q, traj.qd, traj.qdd)
    report = check_executable(traj, LIM2, tolerance=10.0)
    assert report.position_excess_rad[0] > POSITION_TOLERANCE_RAD
    assert any("beyond its position limits [-3, 3] rad" in p for p in report.problems)


def test_bad_arguments(robot: Robot) -> None:
    traj = _jump(robot)
    with pytest.raises(ShapeError, match="has 7 joints; the limits describe 2"):
        check_executable(traj, LIM2)
    with pytest.raises(ValidationError, match="tolerance"):
        check_executable(traj, robot.limits, tolerance=-0.1)
    with pytest.raises(ValidationError, match="not a Trajectory"):
        check_executable("t.csv", robot.limits)  # type: ignore[arg-type]
