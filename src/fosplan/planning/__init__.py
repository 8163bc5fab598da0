"""Trajectory planning: timed joint motions, FOS-constrained refinement (to come)."""

from fosplan.planning.paths import (
    CartesianPath,
    JointPath,
    JointPathResult,
    PathStatus,
    TransportTask,
    joint_path,
    list_tasks,
    load_task,
    resolve_task,
)
from fosplan.planning.primitives import min_jerk_duration, min_jerk_move
from fosplan.planning.timing import (
    LimitCheck,
    PathProfile,
    PathSample,
    TimingResult,
    TimingStatus,
    check_limits,
    sample_profile,
    time_optimal,
    uniform,
)

__all__ = [
    "CartesianPath",
    "JointPath",
    "JointPathResult",
    "LimitCheck",
    "PathProfile",
    "PathSample",
    "PathStatus",
    "TimingResult",
    "TimingStatus",
    "TransportTask",
    "check_limits",
    "joint_path",
    "list_tasks",
    "load_task",
    "min_jerk_duration",
    "min_jerk_move",
    "resolve_task",
    "sample_profile",
    "time_optimal",
    "uniform",
]
