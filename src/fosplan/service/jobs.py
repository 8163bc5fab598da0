"""The work a planning worker does for one request, from validated documents to JSON bytes.

Each job function runs in a worker (a process of the pool, or a thread of the service
process) against that worker's :class:`~fosplan.service.context.CellContext`, installed
by :func:`init_worker`. It takes plain, picklable data (the validated request documents
dumped to dicts) and returns a :class:`JobOutcome`: the response body already encoded as
JSON, or the message of an invalid request. Library errors never cross the process
boundary as exceptions.

Unrefined plans are answered in the quick lane (:func:`plan_quick`): the time-optimal
trajectory is timed and its FOS predicted; when it already meets the threshold (or the
strategy does not enforce one), :func:`fosplan.planning.plan` returns it without
refinement, and the plan is done here. Otherwise the outcome says ``refine`` and the
service sends the same request to the refinement lane (:func:`plan_full`). Both answers
are the result of :func:`fosplan.planning.plan` for the same inputs: the quick lane only
decides where it runs.
"""

from __future__ import annotations

import base64
import binascii
import logging
import math
import os
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np
import pydantic_core

from fosplan.core import PackageSpec, Trajectory
from fosplan.data.camera import CameraExtrinsics
from fosplan.data.observation import CALIBRATION_AGREEMENT_M, CALIBRATION_AGREEMENT_RAD
from fosplan.data.pointcloud import POINT_CLOUD_SUFFIXES, read_point_cloud
from fosplan.data.recording import PackageObservation
from fosplan.data.ros2 import joint_names_of, joint_trajectory_points
from fosplan.errors import FosplanError, ValidationError
from fosplan.models.fos import LOWER_BOUND_Z
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.planning import PlanResult, plan
from fosplan.service.context import CellContext

__all__ = [
    "JobOutcome",
    "MemoFOS",
    "context",
    "fos_profile",
    "init_worker",
    "plan_full",
    "plan_quick",
    "set_context",
    "worker_ready",
]

logger = logging.getLogger(__name__)

#: Strategies whose result is the timing itself (no FOS constraint, no refinement).
_UNCONSTRAINED: Final = ("fast", "uniform")
_CONTEXT: CellContext | None = None


@dataclass(frozen=True)
class JobOutcome:
    """What a job returns to the service.

    Attributes
    ----------
    kind : {"ok", "refine", "invalid"}
        ``ok``: ``body`` is the response; ``refine``: the plan needs a refinement, to be
        run in the refinement lane; ``invalid``: the request is invalid (``message``,
        ``field``).
    body : bytes
        The JSON response (``ok``).
    message : str
        The error message (``invalid``): field, value, bound and unit.
    field : str or None
        The offending field (``invalid``), when known.
    refined : bool
        ``ok`` of a plan that ran a refinement.
    """

    kind: Literal["ok", "refine", "invalid"]
    body: bytes = b""
    message: str = ""
    field: str | None = None
    refined: bool = False


def set_context(ctx: CellContext | None) -> None:
    """Install the context the job functions of this process use (threads share it)."""
    global _CONTEXT
    _CONTEXT = ctx


def context() -> CellContext:
    """The context installed by :func:`init_worker` or :func:`set_context`.

    Raises
    ------
    RuntimeError
        When none is installed (a job run outside a worker).
    """
    if _CONTEXT is None:
        raise RuntimeError("no planning context in this process: start it with init_worker")
    return _CONTEXT


def init_worker(model: str | None, config: str | None, niceness: int = 0) -> None:
    """Initializer of a worker process: one thread of BLAS, lower priority, the context.

    Parameters
    ----------
    model, config : str or None
        Model folder and cell config (see :meth:`CellContext.build`).
    niceness : int, default 0
        Added to the process's niceness (the refinement lane runs at +10 so that the
        quick lane's plans of a few milliseconds are not queued behind it for CPU).
    """
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    if niceness:
        try:
            os.nice(niceness)
        except OSError:  # not permitted: run at the same priority
            logger.warning("could not lower the priority of planning worker %d", os.getpid())
    set_context(CellContext.build(None if model is None else Path(model),
                                  None if config is None else Path(config)))


def worker_ready() -> dict[str, Any]:
    """The worker's pid and what the service reports of its context (GET /v1/paths, model).

    Returns
    -------
    dict
        ``pid``, ``paths`` (list of path info dicts), ``model`` (ModelInfo fields),
        ``summary`` (the predictor's summary), ``threshold``, ``fos_model``.
    """
    ctx = context()
    m = ctx.model
    return {"pid": os.getpid(), "paths": ctx.path_info,
            "model": {"sha256": m.sha256, "kind": m.kind, "format_version": m.format_version,
                      "fosplan_version": m.fosplan_version, "source": m.source,
                      "report": m.report},
            "summary": dict(ctx.predictor.describe()),
            "threshold": float(ctx.predictor.active_threshold),
            "fos_model": ctx.predictor.fos_model}


class MemoFOS:
    """An FOS function that remembers its last evaluation (the planner's calling convention).

    The quick lane evaluates the time-optimal trajectory's FOS to decide where a plan
    runs, then plans; the planner evaluates the same samples (the timing cache returns
    the same arrays) and gets the remembered, bit-identical result instead of a second
    prediction. Only read-only inputs are remembered (the cached timings are), so an
    array changed in place is never answered from memory. Every other attribute is the
    wrapped function's.

    Parameters
    ----------
    fos : callable
        ``fos(t, q, qd, qdd) -> (T, 4)`` with ``threshold``, ``history_s``, ``at_rest``.
    """

    def __init__(self, fos: Any) -> None:
        self._fos = fos
        self._key: tuple[int, ...] | None = None
        self._inputs: tuple[np.ndarray, ...] = ()
        self._value: np.ndarray | None = None

    @property
    def threshold(self) -> float:
        return float(self._fos.threshold)

    @property
    def history_s(self) -> float:
        return float(self._fos.history_s)

    @property
    def note(self) -> str:
        return str(getattr(self._fos, "note", ""))

    @property
    def refusal(self) -> str:
        return str(getattr(self._fos, "refusal", ""))

    def at_rest(self, q: np.ndarray, q_reference: np.ndarray | None = None) -> np.ndarray:
        return self._fos.at_rest(q, q_reference)

    def __call__(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                 qdd: np.ndarray) -> np.ndarray:
        arrays = tuple(np.asarray(a) for a in (t, q, qd, qdd))
        key = tuple(id(a) for a in arrays)
        if (self._value is not None and key == self._key
                and all(a is b for a, b in zip(arrays, self._inputs, strict=True))):
            return self._value.copy()
        value = np.asarray(self._fos(t, q, qd, qdd))
        if not any(a.flags.writeable for a in arrays):  # only inputs nobody can change
            self._key, self._inputs, self._value = key, arrays, value.copy()
        return value


# -- requests to library objects ---------------------------------------------------


def _decode_cloud(value: Any) -> np.ndarray | None:
    """The inline cloud: a list of [x, y, z] or an encoded one, as an (N, 3) array, m."""
    if value is None:
        return None
    if isinstance(value, dict):
        dtype = np.dtype("<f4") if value["encoding"] == "float32-le" else np.dtype("<f8")
        try:
            raw = base64.b64decode(value["data_b64"], validate=True)
        except (binascii.Error, ValueError):
            raise ValidationError("point_cloud.data_b64 is not valid base64 (RFC 4648, "
                                  "standard alphabet)", field="point_cloud.data_b64") from None
        row = 3 * dtype.itemsize
        if len(raw) % row:
            raise ValidationError(f"point_cloud.data_b64 holds {len(raw)} bytes, not whole "
                                  f"rows of x, y, z ({row} bytes a point as {value['encoding']})",
                                  field="point_cloud.data_b64")
        pts = np.frombuffer(raw, dtype=dtype).reshape(-1, 3).astype(np.float64)
    else:
        pts = np.asarray(value, dtype=np.float64).reshape(-1, 3)
    if np.isinf(pts).any():
        raise ValidationError("point_cloud holds an infinite coordinate (NaN rows are allowed: "
                              "pixels without a return)", field="point_cloud")
    return pts


def _uploaded_cloud(data: bytes, suffix: str) -> np.ndarray:
    """Parse an uploaded PLY or PCD file (written to a private temporary file first)."""
    if suffix not in POINT_CLOUD_SUFFIXES:
        raise ValidationError(f"cloud file type {suffix!r}: upload one of "
                              f"{', '.join(POINT_CLOUD_SUFFIXES)}", field="cloud")
    with tempfile.TemporaryDirectory(prefix="fosplan-upload-") as tmp:
        # the name is ours: nothing of the client's file name reaches the file system
        target = Path(tmp) / f"cloud{suffix}"
        target.write_bytes(data)
        try:
            return read_point_cloud(target)
        except FosplanError as exc:
            problem = getattr(exc, "problem", str(exc))
            raise ValidationError(f"cloud: {problem}", field="cloud") from None


def _transform(value: Any, name: str) -> CameraExtrinsics | None:
    return None if value is None else CameraExtrinsics.from_dict(value, field=name)


def _to_tcp(points: np.ndarray, obs: dict[str, Any], ctx: CellContext) -> np.ndarray:
    """The cloud in the TCP frame (the rule of ``read_observation``)."""
    frame = obs.get("point_cloud_frame", "tcp")
    camera = _transform(obs.get("camera_to_tcp"), "camera_to_tcp")
    base = _transform(obs.get("tcp_to_base"), "tcp_to_base")
    if camera is not None and frame != "camera":
        raise ValidationError(f"camera_to_tcp is given but point_cloud_frame = {frame!r}",
                              field="camera_to_tcp")
    if base is not None and frame != "base":
        raise ValidationError(f"tcp_to_base is given but point_cloud_frame = {frame!r}",
                              field="tcp_to_base")
    if frame == "camera":
        cell = ctx.cell.camera_to_tcp
        if camera is not None and cell is not None:
            dt, da = camera.difference(cell)
            if dt > CALIBRATION_AGREEMENT_M or da > CALIBRATION_AGREEMENT_RAD:
                raise ValidationError(
                    f"camera_to_tcp of the request and the cell config's differ by {dt:.3g} m "
                    f"and {da:.3g} rad (tolerance {CALIBRATION_AGREEMENT_M:g} m, "
                    f"{CALIBRATION_AGREEMENT_RAD:g} rad); drop one of them",
                    field="camera_to_tcp")
        hand_eye = camera if camera is not None else cell
        if hand_eye is None:
            raise ValidationError("point_cloud_frame = 'camera' but no camera_to_tcp is known: "
                                  "send it or set it in the cell config", field="camera_to_tcp")
        return hand_eye.apply(points)
    if frame == "base":
        if base is None:
            raise ValidationError("point_cloud_frame = 'base' needs tcp_to_base, the TCP pose "
                                  "at imaging", field="tcp_to_base")
        return base.inverse().apply(points)
    return points


def _observation(obs: dict[str, Any], cloud: np.ndarray | None,
                 ctx: CellContext) -> PackageObservation:
    version = int(obs.get("version", 3))
    if version < 3 and (obs.get("camera_to_tcp") is not None
                        or obs.get("tcp_to_base") is not None):
        raise ValidationError(f"camera_to_tcp and tcp_to_base need version 3 (got {version})",
                              field="version")
    package = {k: v for k, v in obs["package"].items() if v is not None}
    try:
        spec = PackageSpec.from_dict(package)
    except FosplanError as exc:
        inner = getattr(exc, "field", None)
        raise ValidationError(f"package: {exc}",
                              field=f"package.{inner}" if inner else "package") from None
    points = None if cloud is None else _to_tcp(cloud, obs, ctx)
    return PackageObservation(spec, float(obs["mass_estimate_kg"]), point_cloud=points,
                              point_cloud_frame="tcp")


def _predictor(ctx: CellContext, options: dict[str, Any]) -> FOSPredictor:
    decision = options.get("decision")
    z: float | str | None = "keep"
    if decision is not None:
        z = None if decision == "mean" else LOWER_BOUND_Z
    return ctx.predictor.with_options(
        threshold=options.get("threshold"), conservative_z=z,
        fos_model=options.get("fos_model"),
        allow_outside_training=bool(options.get("allow_outside_training", False)))


@dataclass
class _Inputs:
    predictor: FOSPredictor
    state: PackageState
    fos: MemoFOS
    path: Any
    path_name: str
    warnings: list[str] = field(default_factory=list)


def _inputs(ctx: CellContext, request: dict[str, Any], cloud: np.ndarray | None,
            with_path: bool = True) -> _Inputs:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        obs = _observation(request["observation"], cloud, ctx)
        predictor = _predictor(ctx, request)
        state = PackageState.from_observation(obs, gripper=ctx.cell.gripper)
    notes = [str(w.message) for w in caught]
    path, name = None, ""
    if with_path:
        if request.get("waypoints") is not None:
            path, name = ctx.waypoint_path(np.asarray(request["waypoints"], dtype=np.float64)), \
                "waypoints"
        else:
            name = request["path"]
            if name not in ctx.paths:
                raise ValidationError(f"path {name!r} is not a shipped path; choose one of "
                                      f"{', '.join(ctx.paths)} or send waypoints", field="path")
            path = ctx.paths[name]
    bound = predictor.for_planning(state)
    if bound.note:  # e.g. the decision changed for a package beyond the training range
        notes.append(bound.note)
    outside = predictor.outside_training(state)
    if outside and not with_path:  # a FOS profile is predicted all the same: say so
        notes.append(f"the package lies outside the training packages: {'; '.join(outside)}")
    return _Inputs(predictor, state, MemoFOS(bound), path, name, notes)


def _cloud_of(request: dict[str, Any], upload: tuple[bytes, str] | None) -> np.ndarray | None:
    if upload is not None:
        return _uploaded_cloud(*upload)
    return _decode_cloud(request["observation"].get("point_cloud"))


# -- responses ---------------------------------------------------------------------


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _dumps(doc: dict[str, Any]) -> bytes:
    # pydantic-core's serialiser: the shortest repr that reads back bit for bit, as
    # json.dumps writes, in a tenth of its time (0.9 ms against 7 ms for a 263-sample plan)
    return pydantic_core.to_json(doc, inf_nan_mode="strings")


def _plan_body(ctx: CellContext, request: dict[str, Any], inputs: _Inputs,
               res: PlanResult) -> bytes:
    doc = res.to_dict()
    doc.update(path=inputs.path_name, fos_model=inputs.predictor.fos_model,
               jerk_limit=doc.get("jerk_limit"), warnings=inputs.warnings,
               model_sha256=ctx.model.sha256, trajectory=None, joint_trajectory=None)
    traj = res.trajectory
    if traj is not None:
        if request.get("output", "samples") == "ros":
            names = request.get("joint_names")
            names = (ctx.cell.ros_joint_names(ctx.robot.n_joints) if names is None
                     else joint_names_of(list(names), ctx.robot.n_joints))
            doc["joint_trajectory"] = {"joint_names": list(names),
                                       "points": joint_trajectory_points(traj)}
        else:
            doc["trajectory"] = {"t": traj.t.tolist(), "q": traj.q.tolist(),
                                 "qd": traj.qd.tolist(), "qdd": traj.qdd.tolist(),
                                 "fos": np.asarray(traj.fos).tolist()}
    return _dumps(doc)


def _invalid(exc: FosplanError) -> JobOutcome:
    return JobOutcome("invalid", message=str(exc), field=getattr(exc, "field", None))


def _run_plan(ctx: CellContext, request: dict[str, Any], inputs: _Inputs) -> PlanResult:
    return plan(ctx.robot, inputs.path, inputs.fos, strategy=request.get("strategy", "optimized"),
                scale=request.get("scale"), jerk_limited=bool(request.get("jerk_limit")))


def plan_quick(request: dict[str, Any], upload: tuple[bytes, str] | None = None) -> JobOutcome:
    """Plan in the quick lane, or say that the plan needs the refinement lane.

    Parameters
    ----------
    request : dict
        A validated :class:`~fosplan.service.schemas.PlanRequest`, dumped
        (``model_dump(mode="json")``).
    upload : (bytes, str), optional
        An uploaded cloud file and its suffix (".ply" or ".pcd"), replacing the
        observation's inline cloud.

    Returns
    -------
    JobOutcome
        ``ok`` with the :class:`~fosplan.service.schemas.PlanResponse` JSON when no
        refinement runs (an unconstrained strategy, a time-optimal trajectory that meets
        the threshold, or a path that cannot be timed); ``refine`` otherwise;
        ``invalid`` for an invalid request.
    """
    ctx = context()
    try:
        inputs = _inputs(ctx, request, _cloud_of(request, upload))
        strategy = request.get("strategy", "optimized")
        if strategy not in _UNCONSTRAINED:
            probe = plan(ctx.robot, inputs.path, inputs.fos, strategy="fast")
            if probe.ok and probe.min_fos < probe.threshold:
                return JobOutcome("refine")
        res = _run_plan(ctx, request, inputs)
        return JobOutcome("ok", _plan_body(ctx, request, inputs, res),
                          refined=bool(res.refined_with))
    except FosplanError as exc:
        return _invalid(exc)


def plan_full(request: dict[str, Any], upload: tuple[bytes, str] | None = None) -> JobOutcome:
    """Plan with :func:`fosplan.planning.plan` whatever it takes (the refinement lane).

    Parameters and result as :func:`plan_quick`, never ``refine``.
    """
    ctx = context()
    try:
        inputs = _inputs(ctx, request, _cloud_of(request, upload))
        res = _run_plan(ctx, request, inputs)
        return JobOutcome("ok", _plan_body(ctx, request, inputs, res),
                          refined=bool(res.refined_with))
    except FosplanError as exc:
        return _invalid(exc)


def fos_profile(request: dict[str, Any]) -> JobOutcome:
    """The predicted FOS of a given trajectory (``POST /v1/fos``).

    Parameters
    ----------
    request : dict
        A validated :class:`~fosplan.service.schemas.FosRequest`, dumped.

    Returns
    -------
    JobOutcome
        ``ok`` with the :class:`~fosplan.service.schemas.FosResponse` JSON: the FOS
        (T, 4) of ``predictor.for_planning(state)`` at the trajectory's samples.
    """
    ctx = context()
    try:
        inputs = _inputs(ctx, request, _cloud_of(request, None), with_path=False)
        tr = request["trajectory"]
        traj = Trajectory(np.asarray(tr["t"], dtype=np.float64),
                          np.asarray(tr["q"], dtype=np.float64),
                          np.asarray(tr["qd"], dtype=np.float64),
                          np.asarray(tr["qdd"], dtype=np.float64))
        if traj.q.shape[1] != ctx.robot.n_joints:
            raise ValidationError(f"trajectory.q has {traj.q.shape[1]} joints; the robot has "
                                  f"{ctx.robot.n_joints}", field="trajectory.q")
        fos = np.asarray(inputs.fos(traj.t, traj.q, traj.qd, traj.qdd))
        if not np.isfinite(fos).all():
            raise ValidationError("the predicted FOS is not finite for this trajectory (a "
                                  "motion far outside the model's range)", field="trajectory")
        k, j = np.unravel_index(int(np.argmin(fos)), fos.shape)
        threshold = float(inputs.fos.threshold)
        doc = {"t": traj.t.tolist(), "fos": fos.tolist(), "min_fos": float(fos[k, j]),
               "min_fos_time_s": float(traj.t[k]), "min_fos_edge": int(j) + 1,
               "threshold": threshold, "safe": bool(fos[k, j] >= threshold),
               "fos_model": inputs.predictor.fos_model, "warnings": inputs.warnings,
               "model_sha256": ctx.model.sha256}
        return JobOutcome("ok", _dumps(doc))
    except FosplanError as exc:
        return _invalid(exc)
