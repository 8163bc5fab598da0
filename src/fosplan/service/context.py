"""What a planning worker keeps warm: the cell, the predictor and the shipped joint paths.

A :class:`CellContext` is built once per worker (process or thread pool) and lives as
long as it does. Its joint paths are the objects the planner keys its time-optimal
timing cache on (:func:`fosplan.planning.plan`), so keeping them alive keeps that cache
warm: :meth:`CellContext.warm` times every shipped path once at start. Paths built from
a request's joint waypoints are kept too, the last :data:`WAYPOINT_PATHS_KEPT` of them,
so a controller that repeats its own path also finds its timing cached.
"""

from __future__ import annotations

import hashlib
import logging
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np

from fosplan.core import PackageSpec
from fosplan.core.io import MAX_MANIFEST_BYTES, read_json_file
from fosplan.data.artifact import MANIFEST_FILE
from fosplan.data.cell_config import CellConfig, read_cell_config
from fosplan.errors import ValidationError
from fosplan.models.predictor import FOSPredictor, PackageState, default_model_dir
from fosplan.planning import JointPath, joint_path, list_tasks, load_task, plan
from fosplan.robot import Robot

__all__ = ["WAYPOINT_PATHS_KEPT", "CellContext", "ModelInfo"]

logger = logging.getLogger(__name__)

#: Joint paths from request waypoints kept per worker (with their cached timing).
WAYPOINT_PATHS_KEPT: Final = 64
#: The package the predictor is exercised with at start: Table I's middle one (1.4 kg,
#: l = 9 cm on the paper cell's cups; P15), at rest with flat edges. Only the code paths
#: are warmed: no plan depends on it.
_WARM_PACKAGE: Final = {"name": "warm-up", "mass_kg": 1.4, "envelope_m": [0.26, 0.22],
                        "content_m": [0.24, 0.2, 0.039], "edge_distances_m": 0.09}


@dataclass(frozen=True)
class ModelInfo:
    """The predictor's artifact as ``GET /v1/model`` reports it.

    Attributes
    ----------
    sha256 : str
        The manifest's digest of the whole artifact (64 hex digits).
    kind, format_version, fosplan_version : str, int, str
        From the manifest.
    source : str
        ``"embedded"`` or the model folder's name (not its full path).
    report : dict
        The training report the artifact records.
    """

    sha256: str
    kind: str
    format_version: int
    fosplan_version: str
    source: str
    report: dict[str, Any]

    @classmethod
    def read(cls, model_dir: Path | None) -> ModelInfo:
        """Read the manifest of ``model_dir`` (None: the embedded model)."""
        folder = default_model_dir() if model_dir is None else Path(model_dir)
        manifest = read_json_file(folder / MANIFEST_FILE, max_bytes=MAX_MANIFEST_BYTES)
        params = manifest.get("params") if isinstance(manifest, dict) else None
        report = params.get("report") if isinstance(params, dict) else None
        return cls(sha256=str(manifest.get("sha256", "")), kind=str(manifest.get("kind", "")),
                   format_version=int(manifest.get("format_version", 0)),
                   fosplan_version=str(manifest.get("fosplan_version", "")),
                   source="embedded" if model_dir is None else folder.name,
                   report=dict(report) if isinstance(report, dict) else {})


def _constant_fos(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """An FOS of 10 everywhere, shape (T, 4): times a path without a package."""
    return np.full((np.asarray(t).shape[0], 4), 10.0)


@dataclass(eq=False)
class CellContext:
    """The robot cell, the predictor and the joint paths of one planning worker.

    Attributes
    ----------
    cell : CellConfig
        The cell config (robot, gripper, camera, threshold, joint names).
    robot : Robot
        Kinematics and joint limits.
    predictor : FOSPredictor
        The predictor with the cell config's threshold (if it sets one).
    paths : dict of str to JointPath
        The shipped paths' joint paths, by task name.
    path_info : list of dict
        Per shipped path: name, description, time-optimal duration (s), start and goal
        joint positions (rad).
    model : ModelInfo
        The predictor's artifact.
    """

    cell: CellConfig
    robot: Robot
    predictor: FOSPredictor
    paths: dict[str, JointPath]
    path_info: list[dict[str, Any]]
    model: ModelInfo
    _waypoint_paths: OrderedDict[bytes, JointPath] = field(default_factory=OrderedDict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @classmethod
    def build(cls, model: Path | None = None, config: Path | None = None) -> CellContext:
        """Load the cell, the predictor and the shipped paths, and warm the timing cache.

        Parameters
        ----------
        model : Path, optional
            Model folder; default the cell config's, else the embedded model.
        config : Path, optional
            Cell config; default the shipped iiwa 7 cell.

        Raises
        ------
        FosplanError
            An invalid cell config or model artifact, the embedded model with another
            gripper, a shipped path the robot cannot follow.
        """
        t0 = time.perf_counter()
        cfg = read_cell_config(config)
        robot = cfg.build_robot()
        model = model if model is not None else cfg.model
        if model is None:
            cfg.require_paper_gripper()
        predictor = FOSPredictor.load(model) if model is not None else FOSPredictor.default()
        if cfg.threshold is not None:
            predictor = predictor.with_options(threshold=cfg.threshold)
        paths: dict[str, JointPath] = {}
        info: list[dict[str, Any]] = []
        for name in list_tasks():
            task = load_task(name)
            res = joint_path(robot, task)
            if not res.success or res.path is None:
                raise ValidationError(f"shipped path {name}: no joint path for this robot: "
                                      f"{res.reason}", field="--config")
            paths[name] = res.path
            info.append({"name": name, "description": task.description,
                         "start_q": res.path(0.0, 0).tolist(),
                         "goal_q": res.path(1.0, 0).tolist()})
        ctx = cls(cfg, robot, predictor, paths, info, ModelInfo.read(model))
        ctx.warm()
        logger.info("planning context ready in %.2f s: %s, %d paths, model %s (%s)",
                    time.perf_counter() - t0, cfg.name, len(paths), ctx.model.source,
                    ctx.model.sha256[:12])
        return ctx

    def warm(self) -> None:
        """Time every shipped path once (the planner caches it) and run the predictor once."""
        for item in self.path_info:
            res = plan(self.robot, self.paths[item["name"]], _constant_fos, strategy="fast",
                       threshold=1.0)
            item["duration_s"] = float(res.duration_s)
        spec = PackageSpec.from_dict(_WARM_PACKAGE)
        state = PackageState.from_spec(spec, np.zeros(4))
        first = self.paths[self.path_info[0]["name"]]
        plan(self.robot, first, self.predictor.for_planning(state), strategy="fast")

    def waypoint_path(self, waypoints: np.ndarray) -> JointPath:
        """The joint path through ``waypoints``, reused while among the last ones asked for.

        Parameters
        ----------
        waypoints : ndarray, shape (M, n)
            Joint positions, rad, 2 <= M; the knots are their cumulative joint-space
            distance, normalised to [0, 1].

        Returns
        -------
        JointPath

        Raises
        ------
        ValidationError
            The wrong number of joints, or two consecutive waypoints that coincide.
        """
        w = np.ascontiguousarray(waypoints, dtype=np.float64)
        n = self.robot.n_joints
        if w.ndim != 2 or w.shape[1] != n:
            raise ValidationError(f"waypoints have {w.shape[-1] if w.ndim else 0} positions a "
                                  f"row; the robot has {n} joints", field="waypoints")
        key = hashlib.sha256(w.tobytes()).digest()
        with self._lock:
            hit = self._waypoint_paths.get(key)
            if hit is not None:
                self._waypoint_paths.move_to_end(key)
                return hit
        steps = np.linalg.norm(np.diff(w, axis=0), axis=1)
        if not np.all(steps > 1e-9):
            k = int(np.argmin(steps))
            raise ValidationError(f"waypoints {k + 1} and {k + 2} coincide (distance "
                                  f"{steps[k]:.3g} rad); every waypoint must move",
                                  field="waypoints")
        s = np.concatenate([[0.0], np.cumsum(steps)]) / steps.sum()
        path = JointPath(s, w, name="waypoints")
        with self._lock:
            self._waypoint_paths[key] = path
            while len(self._waypoint_paths) > WAYPOINT_PATHS_KEPT:
                self._waypoint_paths.popitem(last=False)
        return path
