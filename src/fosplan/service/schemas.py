"""Request and response documents of the planning service (pydantic, in the OpenAPI schema).

The observation of a request is the ``observation.json`` document
(:class:`~fosplan.data.schemas.ObservationDocument`) with one change: the service opens
no file, so ``point_cloud`` holds the points themselves, as ``[[x, y, z], ...]`` (m) or
encoded (:class:`EncodedCloud`: base64 of little-endian float rows, a tenth of the
parsing time), and a file name there, a depth image or a checksum of a file are refused
with a message. ``POST /v1/plan/upload`` takes the cloud as a PLY or PCD file instead.

Every list is bounded (:data:`MAX_INLINE_POINTS`, :data:`MAX_JOINT_WAYPOINTS`,
:data:`MAX_FOS_SAMPLES`), every number finite; the physical ranges are checked by the
value types the requests become, with messages that name the unit.
"""

from __future__ import annotations

import enum
from typing import Annotated, Any, Final, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from fosplan.core.choices import Decision, FosModel, Strategy
from fosplan.core.package import MAX_NAME_LENGTH, NAME_PATTERN
from fosplan.data.schemas import ObservationDocument
from fosplan.planning.task import MAX_WAYPOINTS

__all__ = [
    "MAX_FOS_SAMPLES",
    "MAX_INLINE_POINTS",
    "MAX_JOINTS",
    "MAX_JOINT_WAYPOINTS",
    "CloudEncoding",
    "DecisionName",
    "EncodedCloud",
    "ErrorResponse",
    "FosModelName",
    "FosRequest",
    "FosResponse",
    "HealthResponse",
    "InlineObservation",
    "JointTrajectoryMessage",
    "JointTrajectoryPoint",
    "ModelResponse",
    "OutputForm",
    "PathInfo",
    "PathsResponse",
    "PlanOptions",
    "PlanRequest",
    "PlanResponse",
    "StrategyName",
    "TimeFromStart",
    "TrajectoryInput",
    "TrajectorySamples",
]

#: Most points of an inline cloud: 262 144 (2^18; about 16 MiB as JSON text, the body
#: limit; the virtual cell's pickup camera gives 4 000-10 000).
MAX_INLINE_POINTS: Final = 1 << 18
#: Most joint waypoints of an explicit path (a task file's own bound).
MAX_JOINT_WAYPOINTS: Final = MAX_WAYPOINTS
#: Most joints of a waypoint (the shipped iiwa 7 has 7).
MAX_JOINTS: Final = 16
#: Most samples of a trajectory sent to ``/v1/fos``: 30 000 (120 s at the planner's 4 ms).
MAX_FOS_SAMPLES: Final = 30_000
#: Largest base64 text of an encoded cloud, characters (MAX_INLINE_POINTS float64 rows).
_MAX_B64_CHARS: Final = 4 * ((MAX_INLINE_POINTS * 3 * 8 + 2) // 3)

_CONFIG: Final = ConfigDict(strict=True, extra="forbid", frozen=True, allow_inf_nan=False,
                            use_attribute_docstrings=True)
_OPEN: Final = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False,
                          use_attribute_docstrings=True)
#: Enums accept their values: the documents are validated from parsed JSON (strings).
_LAX: Final = Field(strict=False)
_NO_FILES: Final = ("the planning service opens no file: send the points inline in "
                    "point_cloud ([[x, y, z], ...] in m, or {encoding, data_b64}) or upload the "
                    "cloud file to POST /v1/plan/upload")


#: The planning choices of a request (:mod:`fosplan.core.choices`).
StrategyName = Strategy
FosModelName = FosModel
DecisionName = Decision


class OutputForm(enum.StrEnum):
    """How the trajectory is returned: arrays of samples, or a ROS 2 JointTrajectory."""

    samples = "samples"
    ros = "ros"


class CloudEncoding(enum.StrEnum):
    """Binary layout of an encoded cloud: rows of x, y, z, little endian."""

    float32_le = "float32-le"
    float64_le = "float64-le"


Point = Annotated[list[float], Field(min_length=3, max_length=3)]
JointVector = Annotated[list[float], Field(min_length=1, max_length=MAX_JOINTS)]
EdgeVector = Annotated[list[float], Field(min_length=4, max_length=4)]


class EncodedCloud(BaseModel):
    """A point cloud as base64 of N x 3 little-endian floats (x, y, z per row, m)."""

    model_config = _CONFIG

    encoding: Annotated[CloudEncoding, _LAX]
    """float32-le (12 bytes a point) or float64-le (24 bytes a point)."""
    data_b64: Annotated[str, Field(max_length=_MAX_B64_CHARS)]
    """Standard base64 (RFC 4648) of the rows; at most 262 144 points."""


class InlineObservation(ObservationDocument):
    """``observation.json`` with its cloud inline (the service opens no file)."""

    point_cloud: Annotated[
        Annotated[list[Point], Field(max_length=MAX_INLINE_POINTS)] | EncodedCloud | None,
        Field(default=None,
              description="Depth points of the envelope top at pickup, m, in "
                          "point_cloud_frame: [[x, y, z], ...] or an EncodedCloud; at most "
                          "262 144 points. A file name is refused.")]
    point_cloud_sha256: None = None
    """Not used: the points are in the request."""
    depth_image: None = None
    """Not accepted: the service opens no file."""
    depth_image_sha256: None = None
    """Not accepted: the service opens no file."""
    camera_intrinsics: None = None
    """Not accepted (no depth image)."""

    @field_validator("point_cloud", mode="before")
    @classmethod
    def _inline_only(cls, value: Any) -> Any:
        if isinstance(value, str):
            raise ValueError(f"point_cloud = {value[:60]!r} names a file; {_NO_FILES}")
        return value

    @field_validator("depth_image", "depth_image_sha256", "point_cloud_sha256",
                     "camera_intrinsics", mode="before")
    @classmethod
    def _no_file_keys(cls, value: Any) -> Any:
        if value is not None:
            raise ValueError(f"{_NO_FILES}; depth images, file checksums and intrinsics are "
                             "not accepted")
        return value


class PlanOptions(BaseModel):
    """What to plan: the path and the planner's options (everything but the observation)."""

    model_config = _OPEN

    path: Annotated[str | None, Field(default=None, max_length=MAX_NAME_LENGTH,
                                      pattern=NAME_PATTERN)]
    """A shipped path (GET /v1/paths: tau1..tau6); give this or waypoints."""
    waypoints: Annotated[list[JointVector] | None, Field(
        default=None, min_length=2, max_length=MAX_JOINT_WAYPOINTS)]
    """Joint waypoints, rad, 2 to 32 rows of one position per joint; the path is the cubic
    spline through them (knots by joint-space chord length). Give this or path."""
    strategy: Annotated[StrategyName, _LAX] = StrategyName.optimized
    """optimized (FOS-constrained), fast (robot limits), uniform (limits x scale), or one
    refinement: retime, sqp."""
    scale: Annotated[float | None, Field(default=None, gt=0, le=1)]
    """Limit scaling in (0, 1], with strategy uniform only."""
    threshold: Annotated[float | None, Field(default=None, gt=0, le=10)]
    """FOS threshold (dimensionless); default the cell config's, else the model's own."""
    allow_threshold_below_one: bool = False
    """Accept a threshold below 1 (a predicted FOS below 1 predicts a drop)."""
    fos_model: Annotated[FosModelName | None, _LAX] = None
    """paper (Model 3) or margin; default the model's own."""
    decision: Annotated[DecisionName | None, _LAX] = None
    """mean or lower-bound; default the model's own."""
    jerk_limit: bool = False
    """Follow the plan under the joint jerk limits (Ruckig) and re-check its FOS."""
    allow_outside_training: bool = False
    """Plan a package whose content is higher, or an edge distance shorter, than any
    training package's on the model anyway (listed in warnings) instead of refusing it."""
    output: Annotated[OutputForm, _LAX] = OutputForm.samples
    """samples (t, q, qd, qdd, fos arrays) or ros (a JointTrajectory message)."""
    joint_names: Annotated[list[Annotated[str, Field(min_length=1, max_length=64)]] | None,
                           Field(default=None, max_length=MAX_JOINTS)]
    """Joint names of the ROS output, one per joint; default the cell config's."""

    @model_validator(mode="after")
    def _consistent(self) -> PlanOptions:
        if (self.path is None) == (self.waypoints is None):
            raise ValueError("give exactly one of path (a shipped path name, GET /v1/paths) "
                             "and waypoints (joint positions, rad)")
        if self.strategy is StrategyName.uniform and self.scale is None:
            raise ValueError("strategy uniform needs scale, the limit factor in (0, 1]")
        if self.strategy is not StrategyName.uniform and self.scale is not None:
            raise ValueError(f"scale = {self.scale:g} applies to strategy uniform only, not "
                             f"{self.strategy.value}")
        if (self.threshold is not None and self.threshold < 1.0
                and not self.allow_threshold_below_one):
            raise ValueError(f"threshold = {self.threshold:g} is below 1: a predicted FOS below "
                             "1 predicts a drop; set allow_threshold_below_one to plan with it")
        if self.waypoints is not None and len({len(w) for w in self.waypoints}) != 1:
            raise ValueError("waypoints: every row needs one position per joint (rows of "
                             f"{sorted({len(w) for w in self.waypoints})} values)")
        return self


class PlanRequest(PlanOptions):
    """``POST /v1/plan``: an observed package and what to plan for it."""

    observation: InlineObservation
    """The package as observed at pickup, its cloud inline."""


class TrajectoryInput(BaseModel):
    """A joint trajectory: T samples at strictly increasing times."""

    model_config = _CONFIG

    t: Annotated[list[float], Field(min_length=2, max_length=MAX_FOS_SAMPLES)]
    """Timestamps, s, strictly increasing, T values."""
    q: Annotated[list[JointVector], Field(min_length=2, max_length=MAX_FOS_SAMPLES)]
    """Joint positions, rad, T rows."""
    qd: Annotated[list[JointVector], Field(min_length=2, max_length=MAX_FOS_SAMPLES)]
    """Joint velocities, rad/s, T rows."""
    qdd: Annotated[list[JointVector], Field(min_length=2, max_length=MAX_FOS_SAMPLES)]
    """Joint accelerations, rad/s^2, T rows."""


class FosRequest(BaseModel):
    """``POST /v1/fos``: the predicted FOS profile of a given trajectory."""

    model_config = _OPEN

    observation: InlineObservation
    trajectory: TrajectoryInput
    threshold: Annotated[float | None, Field(default=None, gt=0, le=10)]
    """FOS threshold for ``safe`` (dimensionless); default as for /v1/plan."""
    fos_model: Annotated[FosModelName | None, _LAX] = None
    decision: Annotated[DecisionName | None, _LAX] = None


class TrajectorySamples(BaseModel):
    """A planned trajectory as arrays (T samples, n joints)."""

    t: list[float]
    """Time, s, from 0, every 4 ms (T)."""
    q: list[list[float]]
    """Joint positions, rad (T, n)."""
    qd: list[list[float]]
    """Joint velocities, rad/s (T, n)."""
    qdd: list[list[float]]
    """Joint accelerations, rad/s^2 (T, n)."""
    fos: list[list[float]]
    """Predicted FOS per sample and package edge 1-4 (T, 4)."""


class TimeFromStart(BaseModel):
    """``builtin_interfaces/Duration``."""

    sec: int
    nanosec: int


class JointTrajectoryPoint(BaseModel):
    """``trajectory_msgs/JointTrajectoryPoint``."""

    positions: list[float]
    velocities: list[float]
    accelerations: list[float]
    time_from_start: TimeFromStart


class JointTrajectoryMessage(BaseModel):
    """``trajectory_msgs/JointTrajectory`` (header left to the controller)."""

    joint_names: list[str]
    points: list[JointTrajectoryPoint]


class PlanResponse(BaseModel):
    """Result of ``POST /v1/plan``: a plan, or the reason there is none (still HTTP 200)."""

    status: Literal["ok", "infeasible"]
    """ok: a trajectory; infeasible: none keeps the FOS above the threshold (see reason)."""
    reason: str
    """What was done, or why there is no trajectory (value, bound, unit)."""
    path: str
    strategy: str
    threshold: float
    fos_model: str
    duration_s: float | None
    """Duration of the trajectory, s (None when infeasible)."""
    min_fos: float | None
    min_fos_time_s: float | None
    min_fos_edge: int | None
    """Edge 1-4 of the smallest FOS."""
    meets_threshold: bool
    planning_time_s: float
    """Wall time of the planner in the worker, s."""
    iterations: int
    refined_with: str
    """"retime", "sqp", "scaling" or "" (the time-optimal trajectory was safe)."""
    jerk_limit: dict[str, Any] | None = None
    warnings: list[str] = []
    model_sha256: str
    trajectory: TrajectorySamples | None = None
    """With output samples and status ok."""
    joint_trajectory: JointTrajectoryMessage | None = None
    """With output ros and status ok."""


class FosResponse(BaseModel):
    """Result of ``POST /v1/fos``."""

    t: list[float]
    fos: list[EdgeVector]
    """Predicted FOS per sample and edge 1-4 (T, 4), dimensionless."""
    min_fos: float
    min_fos_time_s: float
    min_fos_edge: int
    threshold: float
    safe: bool
    """min_fos >= threshold."""
    fos_model: str
    warnings: list[str] = []
    model_sha256: str


class PathInfo(BaseModel):
    """A shipped path."""

    name: str
    description: str
    duration_s: float
    """Time-optimal duration under the robot's limits, s."""
    start_q: list[float]
    """Joint positions at the start, rad."""
    goal_q: list[float]
    """Joint positions at the goal, rad."""


class PathsResponse(BaseModel):
    """``GET /v1/paths``."""

    paths: list[PathInfo]


class HealthResponse(BaseModel):
    """``GET /v1/health`` (no token needed)."""

    status: Literal["ok", "starting"]
    version: str


class ModelResponse(BaseModel):
    """``GET /v1/model``: the predictor the service plans with."""

    sha256: str
    """Digest of the artifact (its manifest's sha256, covering every file)."""
    kind: str
    format_version: int
    fosplan_version: str
    source: str
    """"embedded" or the model folder's name."""
    fos_model: str
    threshold: float
    """Active threshold (the cell config's, else the model's)."""
    summary: dict[str, Any]
    report: dict[str, Any]
    """Training report the artifact records."""


class ErrorResponse(BaseModel):
    """Every 4xx and 5xx answer."""

    message: str
    """What is wrong: the field, the value, the bound and the unit."""
    field: str | None = None
    status: int
