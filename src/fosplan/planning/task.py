"""Transport tasks: TCP waypoints, their JSON form and the tasks shipped with fosplan.

A :class:`TransportTask` is a list of TCP poses in the robot base frame: the first is
the start, the last the goal, any in between are via points. The geometric paths
through them are in :mod:`fosplan.planning.curves`; :func:`~fosplan.planning.paths.joint_path`
follows them with inverse kinematics.

The task file format (``docs/planning.md``)::

    {"name": "tau1",
     "description": "optional free text",
     "waypoints": [{"position_m": [x, y, z], "rpy_deg": [roll, pitch, yaw]}, ...]}

``rpy_deg`` are extrinsic x-y-z angles (``Rotation.from_euler("xyz", rpy, degrees=True)``)
of the TCP frame, whose z axis points out of the suction face.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from fosplan.core.checks import as_array, readonly
from fosplan.core.io import atomic_write
from fosplan.errors import FileFormatError, ShapeError, ValidationError

__all__ = [
    "MAX_TASK_FILE_BYTES",
    "MAX_WAYPOINTS",
    "POSITION_BOUND_M",
    "TransportTask",
    "list_tasks",
    "load_task",
    "resolve_task",
]

logger = logging.getLogger(__name__)

#: Largest |coordinate| a task position may have, m. The iiwa 7 reaches about 0.8 m
#: from its shoulder; a value beyond 2 m is a unit mistake (millimetres), not a pose.
POSITION_BOUND_M = 2.0

#: Most waypoints a task may have (start, via points, goal). The shipped tasks have 2 to
#: 4; every waypoint costs a Cartesian segment, its inverse kinematics and its share of
#: the joint path (a 1000-waypoint task took 110 s and 3.5 GB to plan).
MAX_WAYPOINTS = 32

#: Largest task file read, bytes (1 MiB: 32 waypoints take about 3 kB).
MAX_TASK_FILE_BYTES = 2**20

#: Largest |angle| in ``rpy_deg``, deg.
_ANGLE_BOUND_DEG = 360.0

#: Waypoint keys and what they hold (used in error messages).
_WAYPOINT_KEYS = {
    "position_m": "TCP position x, y, z in the base frame, m",
    "rpy_deg": "TCP orientation, extrinsic x-y-z angles, deg",
}
_TASK_KEYS = {"name", "description", "waypoints"}
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")

#: Two consecutive waypoints closer than this (m and rad) coincide.
_SAME_POSE = 1e-6

#: Where the shipped tasks live (package resource folder of fosplan.planning).
_TASK_FOLDER = "tasks"


def _as_rotations(field_name: str, R: np.ndarray, atol: float = 1e-6) -> np.ndarray:
    """Validate a stack of rotation matrices (K, 3, 3); return the nearest exact ones."""
    out = np.empty_like(R)
    for k, Rk in enumerate(R):
        err = float(np.abs(Rk.T @ Rk - np.eye(3)).max())
        if err > atol:
            raise ValidationError(
                f"{field_name}[{k}] is not a rotation matrix: max |R^T R - I| = {err:.3g} "
                f"exceeds {atol:g}"
            )
        det = float(np.linalg.det(Rk))
        if det < 0:
            raise ValidationError(
                f"{field_name}[{k}] is a reflection: det = {det:.6g}, expected +1"
            )
        u, _, vt = np.linalg.svd(Rk)
        out[k] = u @ vt
    return out


@dataclass(frozen=True, eq=False)
class TransportTask:
    """TCP waypoints of one transport, in the robot base frame.

    Parameters
    ----------
    name : str
        Task name (letters, digits, ``_``, ``-``, ``.``), e.g. ``"tau1"``.
    positions : ndarray, shape (K, 3)
        TCP origins, m, K >= 2: start, via points, goal (read-only).
    rotations : ndarray, shape (K, 3, 3)
        TCP orientations; columns are the TCP axes in the base frame (read-only,
        projected onto exact rotations).
    description : str, optional
        Free text (what the task is for).

    Raises
    ------
    ShapeError, ValidationError
        Wrong shapes, non-finite values, positions beyond ``POSITION_BOUND_M``, not a
        rotation, fewer than two waypoints or two consecutive waypoints that coincide.
    """

    name: str
    positions: np.ndarray
    rotations: np.ndarray
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME_RE.match(self.name):
            raise ValidationError(
                f"name = {self.name!r} must be a non-empty string of letters, digits, "
                "'_', '-' or '.'"
            )
        if not isinstance(self.description, str):
            raise ValidationError(f"description = {self.description!r} must be a string")
        p = as_array("positions", self.positions, (None, 3), unit="m")
        k = p.shape[0]
        if k < 2:
            raise ShapeError(
                f"positions has {k} waypoint(s); a task needs at least 2 (start and goal)"
            )
        if k > MAX_WAYPOINTS:
            raise ValidationError(
                f"positions has {k} waypoints; a task has at most {MAX_WAYPOINTS} (start, "
                "via points, goal)", field="waypoints")
        big = np.abs(p) > POSITION_BOUND_M
        if big.any():
            i, j = (int(x) for x in np.argwhere(big)[0])
            raise ValidationError.out_of_range(
                f"positions[{i}][{j}]", float(p[i, j]), lower=-POSITION_BOUND_M,
                upper=POSITION_BOUND_M, unit="m",
            )
        R = _as_rotations("rotations", np.array(as_array("rotations", self.rotations, (k, 3, 3))))
        for i in range(k - 1):
            dp = float(np.linalg.norm(p[i + 1] - p[i]))
            dth = float(Rotation.from_matrix(R[i].T @ R[i + 1]).magnitude())
            if dp < _SAME_POSE and dth < _SAME_POSE:
                raise ValidationError(
                    f"waypoints {i} and {i + 1} coincide (|dp| = {dp:.3g} m, rotation "
                    f"{dth:.3g} rad); consecutive waypoints must differ"
                )
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "rotations", readonly(R))

    # ------------------------------------------------------------------ properties

    @property
    def n_waypoints(self) -> int:
        """Number of waypoints K (start, via points, goal)."""
        return int(self.positions.shape[0])

    @property
    def rpy_deg(self) -> np.ndarray:
        """Orientations as extrinsic x-y-z angles, shape (K, 3), deg."""
        return Rotation.from_matrix(self.rotations).as_euler("xyz", degrees=True)

    @property
    def straight_distance_m(self) -> float:
        """Distance from the start to the goal TCP position, m."""
        return float(np.linalg.norm(self.positions[-1] - self.positions[0]))

    @property
    def rotation_angle_deg(self) -> float:
        """Angle of the rotation from the start to the goal orientation, deg."""
        rel = Rotation.from_matrix(self.rotations[0].T @ self.rotations[-1])
        return math.degrees(float(rel.magnitude()))

    def __repr__(self) -> str:
        return (
            f"TransportTask({self.name!r}, {self.n_waypoints} waypoints, "
            f"{self.straight_distance_m:.3f} m, {self.rotation_angle_deg:.1f} deg)"
        )

    # ------------------------------------------------------------------ JSON form

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TransportTask:
        """Build a task from its JSON form.

        Parameters
        ----------
        d : mapping
            ``{"name": str, ["description": str,] "waypoints": [{"position_m": [x, y, z],
            "rpy_deg": [r, p, y]}, ...]}`` with positions in m and extrinsic x-y-z angles
            in deg.

        Raises
        ------
        ValidationError
            The message names the offending key (``waypoints[2].rpy_deg[1]``), the
            value and the unit.
        """
        if not isinstance(d, Mapping):
            raise ValidationError(
                f"a task must be a JSON object with keys {sorted(_TASK_KEYS)}, got "
                f"{type(d).__name__}"
            )
        unknown = sorted(set(d) - _TASK_KEYS)
        if unknown:
            raise ValidationError(f"unknown task key(s) {unknown}; valid: {sorted(_TASK_KEYS)}")
        for key in ("name", "waypoints"):
            if key not in d:
                raise ValidationError(f"missing key {key!r}")
        name = d["name"]
        if not isinstance(name, str):
            raise ValidationError(f"name = {name!r} must be a string")
        description = d.get("description", "")
        if not isinstance(description, str):
            raise ValidationError(f"description = {description!r} must be a string")
        waypoints = d["waypoints"]
        if not isinstance(waypoints, list):
            raise ValidationError(
                f"waypoints must be a list of objects, got {type(waypoints).__name__}"
            )
        if len(waypoints) < 2:
            raise ValidationError(
                f"waypoints has {len(waypoints)} entr{'y' if len(waypoints) == 1 else 'ies'}; "
                "a task needs at least 2 (start and goal)"
            )
        if len(waypoints) > MAX_WAYPOINTS:
            raise ValidationError(
                f"waypoints has {len(waypoints)} entries; a task has at most "
                f"{MAX_WAYPOINTS} (start, via points, goal)", field="waypoints")
        positions, rpys = [], []
        for i, wp in enumerate(waypoints):
            where = f"waypoints[{i}]"
            if not isinstance(wp, Mapping):
                raise ValidationError(
                    f"{where} must be an object with keys {sorted(_WAYPOINT_KEYS)}, got "
                    f"{type(wp).__name__}"
                )
            extra = sorted(set(wp) - set(_WAYPOINT_KEYS))
            if extra:
                raise ValidationError(
                    f"{where}: unknown key(s) {extra}; a waypoint has exactly "
                    + ", ".join(f"{k!r} ({what})" for k, what in _WAYPOINT_KEYS.items())
                    + "; the unit is part of the key"
                )
            for key, what in _WAYPOINT_KEYS.items():
                if key not in wp:
                    raise ValidationError(f"{where}: missing key {key!r} ({what})")
            positions.append(_numbers(f"{where}.position_m", wp["position_m"], "m",
                                      POSITION_BOUND_M, "positions are in metres"))
            rpys.append(_numbers(f"{where}.rpy_deg", wp["rpy_deg"], "deg", _ANGLE_BOUND_DEG,
                                 "angles are in degrees"))
        rotations = Rotation.from_euler("xyz", np.array(rpys), degrees=True).as_matrix()
        return cls(name, np.array(positions), rotations, description)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form read by :meth:`from_dict` (floats round-trip exactly)."""
        d: dict[str, Any] = {"name": self.name}
        if self.description:
            d["description"] = self.description
        d["waypoints"] = [
            {"position_m": p.tolist(), "rpy_deg": r.tolist()}
            for p, r in zip(self.positions, self.rpy_deg, strict=True)
        ]
        return d

    @classmethod
    def read(cls, path: str | os.PathLike[str]) -> TransportTask:
        """Read a task JSON file.

        Raises
        ------
        FileFormatError
            Unreadable file, invalid JSON or any schema problem; the message names the
            file and the offending key, value and unit.
        """
        path = Path(path)
        try:
            size = path.stat().st_size
            if size > MAX_TASK_FILE_BYTES:
                raise FileFormatError(path, f"the task file has {size} bytes, more than the "
                                      f"{MAX_TASK_FILE_BYTES} bytes a task file may have")
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise FileFormatError(path, f"cannot read the task file: {exc}") from None
        return cls._from_text(text, path)

    @classmethod
    def _from_text(cls, text: str, source: str | os.PathLike[str]) -> TransportTask:
        try:
            d = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as exc:
            raise FileFormatError(source, f"not valid JSON: {exc}") from None
        try:
            return cls.from_dict(d)
        except ValidationError as exc:
            raise FileFormatError(source, str(exc)) from None

    def write(self, path: str | os.PathLike[str]) -> None:
        """Write :meth:`to_dict` as indented JSON, atomically."""
        text = json.dumps(self.to_dict(), indent=2, allow_nan=False)
        with atomic_write(path, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")


def _numbers(field_name: str, value: object, unit: str, bound: float, hint: str) -> list[float]:
    """Validate a JSON list of three finite numbers within ``[-bound, bound]`` ``unit``."""
    if not isinstance(value, list) or len(value) != 3:
        got = f"{len(value)} values" if isinstance(value, list) else type(value).__name__
        raise ValidationError(f"{field_name} = {value!r} must be a list of 3 numbers "
                              f"({unit}), got {got}")
    out = []
    for j, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, int | float):
            raise ValidationError(f"{field_name}[{j}] = {x!r} is not a number ({unit})")
        x = float(x)
        if not math.isfinite(x):
            raise ValidationError(f"{field_name}[{j}] = {x} {unit} is not finite")
        if abs(x) > bound:
            raise ValidationError(
                f"{field_name}[{j}] = {x:g} {unit} is outside the valid range "
                f"[{-bound:g}, {bound:g}] {unit} ({hint})"
            )
        out.append(x)
    return out


def list_tasks() -> tuple[str, ...]:
    """Names of the tasks shipped with fosplan (``fosplan/planning/tasks/*.json``), sorted."""
    folder = resources.files("fosplan.planning").joinpath(_TASK_FOLDER)
    names = [p.name[: -len(".json")] for p in folder.iterdir() if p.name.endswith(".json")]
    return tuple(sorted(names, key=lambda n: (len(n), n)))


def load_task(name: str) -> TransportTask:
    """A shipped task by name (``"tau1"`` ... ``"tau6"``; see :func:`list_tasks`).

    Raises
    ------
    ValidationError
        Unknown name (the message lists the shipped ones).
    FileFormatError
        The shipped file is broken (an installation problem).
    """
    names = list_tasks()
    if name not in names:
        raise ValidationError(f"task = {name!r} is not a shipped task; valid: {', '.join(names)}")
    source = resources.files("fosplan.planning").joinpath(_TASK_FOLDER, f"{name}.json")
    task = TransportTask._from_text(source.read_text(encoding="utf-8"), str(source))
    if task.name != name:
        raise FileFormatError(str(source), f"holds task {task.name!r}, expected {name!r}")
    return task


def resolve_task(task: TransportTask | str | os.PathLike[str]) -> TransportTask:
    """A task given as a :class:`TransportTask`, a shipped name or a path to a JSON file.

    A string that names a shipped task wins over a file of that name in the working
    directory; anything else is read as a path.

    Raises
    ------
    ValidationError
        Neither a shipped name nor an existing file.
    FileFormatError
        The file is not a valid task.
    """
    if isinstance(task, TransportTask):
        return task
    if isinstance(task, str) and task in list_tasks():
        return load_task(task)
    if not isinstance(task, str | os.PathLike):
        raise ValidationError(
            f"task = {task!r} must be a TransportTask, a shipped task name or a path"
        )
    path = Path(task)
    if not path.is_file():
        raise ValidationError(
            f"task = {str(task)!r} is neither a shipped task ({', '.join(list_tasks())}) nor "
            "an existing JSON file"
        )
    return TransportTask.read(path)
