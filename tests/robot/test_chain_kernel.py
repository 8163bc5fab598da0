"""The compiled chain recursion against pinocchio: the same TCP pose, twist and acceleration.

Ground truth is pinocchio's own forward kinematics (``kinematics="pinocchio"``), and the
derivative relations: the kernel's TCP velocity is the time derivative of its TCP
position along a smooth joint motion (central differences).
"""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.errors import ValidationError
from fosplan.robot import Robot

pytest.importorskip("numba")

FIELDS = ("position", "rotation", "linear_velocity", "angular_velocity",
          "linear_acceleration", "angular_acceleration")


@pytest.mark.parametrize("tcp_offset_m", [0.0, 0.10, 0.16])
def test_the_kernel_equals_pinocchio(tcp_offset_m: float) -> None:
    rng = np.random.default_rng(7)
    kernel = Robot(tcp_offset_m=tcp_offset_m, kinematics="kernel")
    ref = Robot(tcp_offset_m=tcp_offset_m, kinematics="pinocchio")
    lim = ref.limits
    Q = rng.uniform(lim.lower, lim.upper, (300, 7))
    V = rng.uniform(-lim.velocity, lim.velocity, (300, 7))
    A = rng.uniform(-lim.acceleration, lim.acceleration, (300, 7))
    a, b = kernel.tcp_motion(Q, V, A), ref.tcp_motion(Q, V, A)
    for name in FIELDS:
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-12,
                                   err_msg=name)


def test_the_kernel_velocity_is_the_derivative_of_its_position() -> None:
    robot = Robot(kinematics="kernel")
    t = np.linspace(0.0, 1.0, 2001)
    h = t[1] - t[0]
    w = np.linspace(0.5, 2.0, 7)
    Q = 0.6 * np.sin(w * t[:, None])
    V = 0.6 * w * np.cos(w * t[:, None])
    A = -0.6 * w**2 * np.sin(w * t[:, None])
    m = robot.tcp_motion(Q, V, A)
    dp = (m.position[2:] - m.position[:-2]) / (2 * h)
    dv = (m.linear_velocity[2:] - m.linear_velocity[:-2]) / (2 * h)
    # central differences: error of order h^2 * third derivative (h = 0.5 ms)
    np.testing.assert_allclose(dp, m.linear_velocity[1:-1], atol=1e-5)
    np.testing.assert_allclose(dv, m.linear_acceleration[1:-1], atol=1e-4)


def test_the_back_end_is_checked() -> None:
    with pytest.raises(ValidationError, match="kinematics = 'fast'"):
        Robot(kinematics="fast")


@pytest.mark.parametrize("kinematics", ["kernel", "pinocchio"])
def test_tcp_kinematics_are_the_arrays_of_tcp_motion(kinematics: str) -> None:
    rng = np.random.default_rng(11)
    robot = Robot(kinematics=kinematics)
    lim = robot.limits
    Q = rng.uniform(lim.lower, lim.upper, (20, 7))
    V = rng.uniform(-lim.velocity, lim.velocity, (20, 7))
    A = rng.uniform(-lim.acceleration, lim.acceleration, (20, 7))
    pos, rot, twist, acc = robot.tcp_kinematics(Q, V, A)
    m = robot.tcp_motion(Q, V, A)
    for got, name in ((pos, "position"), (rot, "rotation"), (twist[:, :3], "linear_velocity"),
                      (twist[:, 3:], "angular_velocity"), (acc[:, :3], "linear_acceleration"),
                      (acc[:, 3:], "angular_acceleration")):
        np.testing.assert_array_equal(got, getattr(m, name), err_msg=name)
    with pytest.raises(ValidationError, match="qd"):
        robot.tcp_kinematics(Q, V[:, :6], A)
