"""Trajectory planning: timed joint motions and the FOS-constrained planner (Fig. 7)."""

from fosplan.planning.fos import (
    DEFAULT_HISTORY_S,
    FOSFunction,
    RestFOSFunction,
    evaluate_fos,
    rest_fos,
)
from fosplan.planning.jerk import JerkLimitResult, JerkStatus, jerk_limit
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
from fosplan.planning.planner import DEFAULT_THRESHOLD, STRATEGIES, PlanResult, PlanStatus, plan
from fosplan.planning.primitives import min_jerk_duration, min_jerk_move
from fosplan.planning.reference_fos import AccelerationFOS, LateralLoadFOS
from fosplan.planning.retime import RefineStatus, RetimeIteration, RetimeResult, retime
from fosplan.planning.sqp import SQPHorizon, SQPResult, sqp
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
    "DEFAULT_HISTORY_S",
    "DEFAULT_THRESHOLD",
    "STRATEGIES",
    "AccelerationFOS",
    "CartesianPath",
    "FOSFunction",
    "JerkLimitResult",
    "JerkStatus",
    "JointPath",
    "JointPathResult",
    "LateralLoadFOS",
    "LimitCheck",
    "PathProfile",
    "PathSample",
    "PathStatus",
    "PlanResult",
    "PlanStatus",
    "RefineStatus",
    "RestFOSFunction",
    "RetimeIteration",
    "RetimeResult",
    "SQPHorizon",
    "SQPResult",
    "TimingResult",
    "TimingStatus",
    "TransportTask",
    "check_limits",
    "evaluate_fos",
    "jerk_limit",
    "joint_path",
    "list_tasks",
    "load_task",
    "min_jerk_duration",
    "min_jerk_move",
    "plan",
    "resolve_task",
    "rest_fos",
    "retime",
    "sample_profile",
    "sqp",
    "time_optimal",
    "uniform",
]
