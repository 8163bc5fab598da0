"""The shipped iiwa 7 description: datasheet limits, axes, TCP offset, describe()."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from fosplan.core.limits import JointLimits
from fosplan.errors import ShapeError, ValidationError
from fosplan.robot import (
    ACCELERATION_RAMP_TIME_S,
    DEFAULT_TCP_OFFSET_M,
    IIWA7_ACCELERATION_LIMITS_DEG_S2,
    Robot,
)

# KUKA LBR iiwa 7 R800 datasheet values, typed in here independently of the URDF.
DATASHEET_POSITION_DEG = np.array([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0])
DATASHEET_VELOCITY_DEG_S = np.array([98.0, 98.0, 100.0, 130.0, 140.0, 180.0, 180.0])


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


def test_joint_count_and_names(robot: Robot) -> None:
    assert robot.n_joints == 7
    assert robot.joint_names == tuple(f"iiwa_joint_{i}" for i in range(1, 8))
    assert robot.limits.names == robot.joint_names


def test_position_and_velocity_limits_equal_datasheet(robot: Robot) -> None:
    lim = robot.limits
    assert isinstance(lim, JointLimits)
    # The URDF stores rad with 16 digits; 1e-9 deg is far below any rounding of the sheet.
    np.testing.assert_allclose(np.rad2deg(lim.upper), DATASHEET_POSITION_DEG, atol=1e-9)
    np.testing.assert_allclose(np.rad2deg(lim.lower), -DATASHEET_POSITION_DEG, atol=1e-9)
    np.testing.assert_allclose(np.rad2deg(lim.velocity), DATASHEET_VELOCITY_DEG_S, atol=1e-9)


def test_limits_are_read_from_the_parsed_urdf(robot: Robot) -> None:
    model = robot.pinocchio_model
    np.testing.assert_array_equal(robot.limits.lower, model.lowerPositionLimit)
    np.testing.assert_array_equal(robot.limits.upper, model.upperPositionLimit)
    np.testing.assert_array_equal(robot.limits.velocity, model.velocityLimit)


def test_acceleration_limits_are_velocity_over_ramp_time(robot: Robot) -> None:
    assert ACCELERATION_RAMP_TIME_S == 0.25
    np.testing.assert_allclose(
        IIWA7_ACCELERATION_LIMITS_DEG_S2, DATASHEET_VELOCITY_DEG_S / ACCELERATION_RAMP_TIME_S
    )
    np.testing.assert_allclose(
        robot.limits.acceleration, np.deg2rad(DATASHEET_VELOCITY_DEG_S) / 0.25, rtol=1e-12
    )


def test_acceleration_limits_can_be_overridden() -> None:
    acc = np.full(7, 5.0)
    robot = Robot(acceleration_limits=acc)
    np.testing.assert_array_equal(robot.limits.acceleration, acc)
    with pytest.raises(ShapeError, match="acceleration_limits"):
        Robot(acceleration_limits=np.ones(6))
    with pytest.raises(ValidationError, match=r"acceleration_limits\[2\] = -1 rad/s\^2"):
        Robot(acceleration_limits=[1, 1, -1, 1, 1, 1, 1])


def test_joint_axes_at_zero_configuration(robot: Robot) -> None:
    # Angular rows of the Jacobian at q = 0 are the joint axes in the base frame:
    # the iiwa alternation z, y, z, -y, z, y, z.
    J = robot.jacobian(np.zeros(7))
    z, y = [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]
    expected = np.array([z, y, z, [0.0, -1.0, 0.0], z, y, z]).T
    np.testing.assert_allclose(J[3:], expected, atol=1e-15)


def test_joint_heights_match_published_link_lengths(robot: Robot) -> None:
    # d1 = 0.340 m (base -> joint 2), d3 = 0.400 m (joint 2 -> 4), d5 = 0.400 m (4 -> 6),
    # flange 0.126 m (joint 6 -> flange).
    model = robot.pinocchio_model
    data = model.createData()
    pin.forwardKinematics(model, data, np.zeros(7))
    pin.updateFramePlacements(model, data)
    z = [data.oMi[j].translation[2] for j in range(1, 8)]
    assert z[1] == pytest.approx(0.340, abs=1e-12)
    assert z[3] - z[1] == pytest.approx(0.400, abs=1e-12)
    assert z[5] - z[3] == pytest.approx(0.400, abs=1e-12)
    flange = data.oMf[model.getFrameId("iiwa_flange")].translation
    np.testing.assert_allclose(flange, [0.0, 0.0, 0.340 + 0.400 + 0.400 + 0.126], atol=1e-12)


def test_inertials_are_physical(robot: Robot) -> None:
    # Approximate values, but every moving link must have positive mass and an inertia
    # satisfying the triangle inequality (a physically realisable body).
    model = robot.pinocchio_model
    masses = [model.inertias[j].mass for j in range(1, 8)]
    assert all(m > 0 for m in masses)
    assert 10.0 < sum(masses) < 25.0  # datasheet weight of the whole arm: 23.9 kg
    for j in range(1, 8):
        eig = np.linalg.eigvalsh(model.inertias[j].inertia)
        assert (eig > 0).all()
        assert eig[0] + eig[1] >= eig[2] - 1e-12


@pytest.mark.parametrize("offset", [0.0, 0.05, 0.25])
def test_tcp_offset_is_a_constructor_parameter(offset: float) -> None:
    robot = Robot(tcp_offset_m=offset)
    assert robot.tcp_offset_m == offset
    p, _ = robot.tcp_pose(np.zeros(7))
    np.testing.assert_allclose(p, [0.0, 0.0, 1.266 + offset], atol=1e-12)


def test_default_tcp_offset_and_iiwa7_constructor() -> None:
    assert DEFAULT_TCP_OFFSET_M == 0.10
    robot = Robot.iiwa7()
    assert robot.tcp_offset_m == 0.10
    assert Robot.iiwa7(tcp_offset_m=0.2).tcp_offset_m == 0.2


@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf"), "x"])
def test_bad_tcp_offset_raises(bad: object) -> None:
    with pytest.raises(ValidationError, match="tcp_offset_m"):
        Robot(tcp_offset_m=bad)  # type: ignore[arg-type]


def test_reach_is_sum_of_links(robot: Robot) -> None:
    assert robot.reach_m == pytest.approx(0.400 + 0.400 + 0.126 + 0.10, abs=1e-12)


def test_describe_is_json_and_in_datasheet_units(robot: Robot) -> None:
    info = json.loads(json.dumps(robot.describe()))
    assert info["n_joints"] == 7
    assert info["tcp_offset_m"] == pytest.approx(0.10)
    assert info["urdf"].endswith("iiwa7.urdf")
    joints = info["joints"]
    assert [j["name"] for j in joints] == list(robot.joint_names)
    np.testing.assert_allclose([j["upper_deg"] for j in joints], DATASHEET_POSITION_DEG)
    np.testing.assert_allclose([j["lower_deg"] for j in joints], -DATASHEET_POSITION_DEG)
    np.testing.assert_allclose([j["velocity_deg_s"] for j in joints], DATASHEET_VELOCITY_DEG_S)
    np.testing.assert_allclose(
        [j["acceleration_deg_s2"] for j in joints], IIWA7_ACCELERATION_LIMITS_DEG_S2
    )
    np.testing.assert_allclose([j["velocity_rad_s"] for j in joints], robot.limits.velocity)
    np.testing.assert_allclose(
        [j["acceleration_rad_s2"] for j in joints], robot.limits.acceleration
    )
