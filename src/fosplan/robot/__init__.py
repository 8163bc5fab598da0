"""Robot model: KUKA LBR iiwa 7 R800 kinematics with a suction-gripper TCP.

``Robot`` loads the URDF shipped in this package (``iiwa7.urdf``) with pinocchio and
provides vectorised TCP pose, Jacobian, velocity and acceleration, and a joint-limit
respecting inverse kinematics that reports an unreachable pose as a typed result.
``check_executable`` (:mod:`fosplan.robot.executable`) checks the motion the robot runs
for a trajectory, between its samples.
"""

from __future__ import annotations

from fosplan.robot.executable import (
    EXECUTION_TOLERANCE,
    ExecutionCheck,
    check_executable,
    require_executable,
)
from fosplan.robot.ik import IKResult, IKStatus
from fosplan.robot.robot import (
    ACCELERATION_RAMP_TIME_S,
    DEFAULT_TCP_OFFSET_M,
    IIWA7_ACCELERATION_LIMITS_DEG_S2,
    Robot,
)

__all__ = [
    "ACCELERATION_RAMP_TIME_S",
    "DEFAULT_TCP_OFFSET_M",
    "EXECUTION_TOLERANCE",
    "IIWA7_ACCELERATION_LIMITS_DEG_S2",
    "ExecutionCheck",
    "IKResult",
    "IKStatus",
    "Robot",
    "check_executable",
    "require_executable",
]
